"""The 3-D ASAP model of asap.space against the planar model, rigid motions and sympy."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as la
import sympy as sym

import asap
from asap.space import (
    ASAPModel3D,
    asap_energy_3d,
    asap_matrix_3d,
    gripper_jacobian_3d,
    gripper_poses_jacobian_3d,
    servo_jacobian_3d,
    similarity_basis_3d,
    skew,
    triad_fit_3d,
    twist_matrix_3d,
)


def embed(c2: np.ndarray) -> np.ndarray:
    return np.c_[c2, np.zeros(len(c2))]


def rotation(axis, angle: float) -> np.ndarray:
    return la.expm(angle * skew(np.asarray(axis, float) / np.linalg.norm(axis)))


def plane_dofs(nodes) -> np.ndarray:
    """x, y coordinates of ``nodes`` in the 3-D stacking."""
    return np.array([3 * i + k for i in nodes for k in (0, 1)])


def helix(n: int = 14) -> np.ndarray:
    t = np.linspace(0.0, 3.0, n)
    return np.c_[0.3 * np.cos(t), 0.3 * np.sin(t), 0.1 * t]


R0 = rotation([1.0, -2.0, 0.5], 0.9)
STRAIGHT = embed(asap.straight_rod(13, 1.0)) @ R0.T  # a straight rod in a general direction


# ------------------------------------------------------------------ planar reduction


@pytest.mark.parametrize("closed", [False, True])
def test_the_in_plane_block_of_A3_is_the_planar_A(closed):
    c2 = asap.ring_rod(12, 1.0) if closed else asap.arc_rod(12, 1.0, 1.0)
    A3 = asap_matrix_3d(embed(c2), closed=closed).toarray()
    A2 = asap.asap_matrix(c2, closed=closed).toarray()
    xy, z = plane_dofs(range(12)), np.arange(2, 36, 3)
    np.testing.assert_allclose(A3[np.ix_(xy, xy)], A2, atol=1e-12)
    assert abs(A3[np.ix_(xy, z)]).max() < 1e-12  # in-plane and out-of-plane decouple
    # a curved planar rod has no out-of-plane stiffness at all (the hinges)
    assert abs(A3[np.ix_(z, z)]).max() < 1e-12


def test_a_straight_rod_reproduces_the_planar_jacobian_for_position_grippers():
    n, gripped, servoed = 12, [0, 5, 11], [3, 8]
    J3 = servo_jacobian_3d(ASAPModel3D(embed(asap.straight_rod(n, 1.0))), gripped, servoed)
    J2 = asap.servo_jacobian(asap.ASAPModel(asap.straight_rod(n, 1.0)), gripped, servoed)
    np.testing.assert_allclose(
        J3[np.ix_(plane_dofs(range(2)), plane_dofs(range(3)))], J2, atol=1e-10
    )
    # in-plane gripper motion moves nothing out of the plane, and conversely
    z_rows, z_cols = np.arange(2, 6, 3), np.arange(2, 9, 3)
    assert abs(J3[np.ix_(z_rows, plane_dofs(range(3)))]).max() < 1e-12
    assert abs(J3[np.ix_(plane_dofs(range(2)), z_cols)]).max() < 1e-12
    # and a straight rod is isotropic: A3 = A_1 (x) I_3, J3 = J_1 (x) I_3
    np.testing.assert_allclose(J3[np.ix_(z_rows, z_cols)], J2[0::2, 0::2], atol=1e-10)


def test_a_straight_rod_reproduces_law_13_with_pose_grippers():
    n, pairs, servoed = 14, [(0, 1), (12, 13)], [4, 9]
    c2 = asap.straight_rod(n, 1.0, angle=0.4)
    gripped = [i for p in pairs for i in p]
    J2 = asap.servo_jacobian(asap.ASAPModel(c2), gripped, servoed)
    poses = np.array([asap.gripper_pose(c2[i], c2[j]) for i, j in pairs])
    lengths = [np.linalg.norm(c2[j] - c2[i]) for i, j in pairs]
    Jsp2 = J2 @ asap.gripper_poses_jacobian(poses, lengths)
    c3 = embed(c2)
    J3 = servo_jacobian_3d(ASAPModel3D(c3), gripped, servoed)
    Jgp3 = gripper_poses_jacobian_3d(np.array([[c3[i], c3[j]] for i, j in pairs]))
    Jsp3 = J3 @ Jgp3
    planar_twist = np.array([0, 1, 5, 6, 7, 11])  # v_x, v_y, omega_z of each gripper
    np.testing.assert_allclose(Jsp3[np.ix_(plane_dofs(range(2)), planar_twist)], Jsp2, atol=1e-10)
    assert abs(Jsp3[np.arange(2, 6, 3)][:, planar_twist]).max() < 1e-12
    # law (13): the same command in the plane
    e = np.array([0.01, -0.02, 0.005, 0.01])
    e3 = np.zeros(6)
    e3[plane_dofs(range(2))] = e
    v2 = -np.linalg.pinv(Jsp2) @ e
    v3 = -np.linalg.pinv(Jsp3) @ e3
    np.testing.assert_allclose(v3[planar_twist], v2, atol=1e-10)
    assert abs(np.delete(v3, planar_twist)).max() < 1e-10


def test_the_gripper_block_is_eq_12_in_the_plane():
    for beta in (0.0, 0.7, -2.5):
        lg = 0.08
        g = asap.gripped_nodes_from_pose([0.3, -0.1, beta], lg)
        B3 = gripper_jacobian_3d(np.r_[g[0], 0.0], np.r_[g[1], 0.0])
        B2 = asap.gripper_jacobian(beta, lg)
        np.testing.assert_allclose(B3[np.ix_([0, 1, 3, 4], [0, 1, 5])], B2, atol=1e-15)
        assert abs(B3[np.ix_([2, 5], [0, 1, 5])]).max() == 0.0  # no out-of-plane motion


def test_the_gripper_block_is_the_derivative_of_a_rigid_motion():
    g = np.array([[0.1, 0.2, -0.3], [0.15, 0.18, -0.26]])
    c = g.mean(axis=0)
    v, w = np.array([0.3, -0.2, 0.1]), np.array([0.5, 1.0, -0.7])
    h = 1e-6

    def moved(t):
        return c + t * v + (g - c) @ rotation(w, t * np.linalg.norm(w)).T

    fd = (moved(h) - moved(-h)).ravel() / (2 * h)
    np.testing.assert_allclose(gripper_jacobian_3d(*g) @ np.r_[v, w], fd, atol=1e-8)
    # the spin about the gripper's own axis moves neither node
    np.testing.assert_allclose(gripper_jacobian_3d(*g) @ np.r_[0, 0, 0, g[1] - g[0]], 0, atol=1e-15)


# ------------------------------------------------------------------ rigid motions, scaling


def _held_and_servoed():
    model = ASAPModel3D(STRAIGHT)
    gripped, servoed = [0, 1, 12], [4, 7, 10]
    return model, gripped, servoed, servo_jacobian_3d(model, gripped, servoed)


def test_a_translation_of_the_grippers_translates_the_servoed_nodes():
    _, gripped, servoed, J = _held_and_servoed()
    for t in (np.array([1.0, 0, 0]), np.array([0.2, -0.5, 0.9])):
        np.testing.assert_allclose(
            J @ np.tile(t, len(gripped)), np.tile(t, len(servoed)), atol=1e-10
        )


@pytest.mark.parametrize("axis", [[1, 0, 0], [0, 1, 0], [0, 0, 1], [0.3, -1.0, 2.0]])
def test_a_small_rotation_of_the_grippers_rotates_the_servoed_nodes(axis):
    model, gripped, servoed, J = _held_and_servoed()
    c = model.rest
    w = np.asarray(axis, float) / np.linalg.norm(axis)
    h = 1e-5

    def servoed_after(t):
        return J @ (c[gripped] @ rotation(w, t).T).ravel()

    fd = (servoed_after(h) - servoed_after(-h)) / (2 * h)
    np.testing.assert_allclose(fd, np.cross(w, c[servoed]).ravel(), atol=1e-8)
    # and for a straight rod a finite rotation is exact (J commutes with any linear map)
    R = rotation(w, 1.2)
    np.testing.assert_allclose(servoed_after(1.2), (c[servoed] @ R.T).ravel(), atol=1e-10)


def test_a_uniform_scaling_of_the_grippers_scales_the_servoed_nodes():
    model, gripped, servoed, J = _held_and_servoed()
    c = model.rest
    for lam in (0.5, 1.3):
        np.testing.assert_allclose(
            J @ (lam * c[gripped]).ravel(), lam * c[servoed].ravel(), atol=1e-10
        )


@pytest.mark.parametrize(
    "rest,closed",
    [
        (helix(), False),
        (embed(asap.arc_rod(12, 1.0, 2.0)) @ R0.T, False),
        (embed(asap.ring_rod(10, 1.0)), True),
    ],
)
def test_similarities_have_zero_energy_and_curved_rods_have_hinges(rest, closed):
    A = asap_matrix_3d(rest, closed).toarray()
    N = similarity_basis_3d(rest, closed)
    assert abs(A @ N).max() < 1e-11
    assert abs(A - A.T).max() < 1e-14 and np.linalg.eigvalsh(A).max() < 1e-12
    n = len(rest)
    null = int(np.sum(np.linalg.eigvalsh(-A) < 1e-10))
    # n + 4 zero-energy motions: the 7 similarities and n - 3 hinges (open: 3n - 2(n - 2);
    # the planar ring: its 4 in-plane similarities and all n out-of-plane motions)
    assert null == n + 4


def test_the_hinge_is_a_zero_energy_motion():
    c = helix(10)
    j = 4  # rotate nodes j+2, ... about the line through c_j, c_{j+1}, to first order
    axis = (c[j + 1] - c[j]) / np.linalg.norm(c[j + 1] - c[j])
    v = np.zeros_like(c)
    v[j + 2 :] = np.cross(axis, c[j + 2 :] - c[j])
    A = asap_matrix_3d(c)
    assert abs(A @ v.ravel()).max() < 1e-12 and np.linalg.norm(v) > 0.1
    # not a similarity of the whole rod: it is one of the n - 3 hinges
    N = similarity_basis_3d(c)
    assert np.linalg.lstsq(N, v.ravel(), rcond=None)[1][0] > 1e-3


def test_a_straight_rod_has_only_the_six_similarities_that_move_it():
    A = asap_matrix_3d(STRAIGHT).toarray()
    assert int(np.sum(np.linalg.eigvalsh(-A) < 1e-10)) == 6
    assert np.linalg.matrix_rank(similarity_basis_3d(STRAIGHT), tol=1e-9) == 6
    assert (ASAPModel3D(STRAIGHT).triad_ranks == 3).all()


def test_energy_from_the_triad_fits_is_minus_half_qAq():
    rng = np.random.default_rng(3)
    for rest, closed in ((helix(), False), (STRAIGHT, False), (helix(9), True)):
        q = rest + 0.1 * rng.standard_normal(rest.shape)
        A = asap_matrix_3d(rest, closed)
        assert asap_energy_3d(q, rest, closed) == pytest.approx(
            -0.5 * q.ravel() @ (A @ q.ravel()), rel=1e-10
        )
        g = -(A @ q.ravel())
        h = 1e-6
        e = rng.standard_normal(q.size)
        fd = (
            asap_energy_3d(q.ravel() + h * e, rest, closed)
            - asap_energy_3d(q.ravel() - h * e, rest, closed)
        ) / (2 * h)
        assert fd == pytest.approx(g @ e, rel=1e-6, abs=1e-9)
        np.testing.assert_allclose(ASAPModel3D(rest, closed).forces(q).ravel(), A @ q.ravel())


def test_a_finite_rotation_of_a_curved_triad_pays_the_linearisation():
    c = np.array([[0.0, 0.0, 0.0], [1.0, 0.4, 0.0], [2.0, 0.0, 0.0]])  # in the plane z = 0
    p = c - c.mean(axis=0)
    Pi = asap_matrix_3d(c).toarray() + np.kron(np.eye(3) - 1 / 3, np.eye(3))
    # about the triad's normal: exact, the planar similarity
    for phi in (0.3, 2.0):
        assert asap_energy_3d(c @ rotation([0, 0, 1], phi).T, c) < 1e-24
    # about an axis u with a part u_t in the triad's plane: 1/2 (1 - cos phi)^2 |(I - Pi) f_u|^2
    for u in ([1.0, 0, 0], [0.3, 0.8, 0.5]):
        u = np.asarray(u) / np.linalg.norm(u)
        ut = np.r_[u[:2], 0.0]
        f = ((p @ ut)[:, None] * ut).ravel()
        ref = 0.5 * f @ (np.eye(9) - Pi) @ f
        for phi in (0.1, 0.5, 1.5):
            E = asap_energy_3d(c @ rotation(u, phi).T, c)
            assert E == pytest.approx((1 - np.cos(phi)) ** 2 * ref, rel=1e-9)
            assert E <= 0.5 * (1 - np.cos(phi)) ** 2 * np.sum(p * p)
    # a straight triad is fitted exactly, at any angle
    s = np.array([[0.0, 0, 0], [0.5, 0.2, 0.1], [1.0, 0.4, 0.2]])
    assert asap_energy_3d(s @ rotation([0.2, 1.0, -0.4], 1.0).T, s) < 1e-24


def test_the_fit_recovers_a_first_order_similarity():
    c = helix(6)
    s, w = 1.2, np.array([0.01, -0.02, 0.03])
    q = c @ (s * np.eye(3) + skew(w)).T + np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(triad_fit_3d(q, c), np.tile(np.r_[s, w], (4, 1)), atol=1e-12)


# ------------------------------------------------------------------ rest-shape invariance


def test_rotating_the_rest_shape_rotates_A3_and_the_jacobian():
    R = rotation([0.4, 0.1, -1.0], 2.1)
    A = asap_matrix_3d(helix()).toarray()
    Ar = asap_matrix_3d(helix() @ R.T).toarray()
    Rn = np.kron(np.eye(len(helix())), R)
    np.testing.assert_allclose(Ar, Rn @ A @ Rn.T, atol=1e-12)
    gripped, servoed = [0, 6, 12], [3, 9]
    J = servo_jacobian_3d(ASAPModel3D(STRAIGHT), gripped, servoed)
    Jr = servo_jacobian_3d(ASAPModel3D(STRAIGHT @ R.T), gripped, servoed)
    np.testing.assert_allclose(Jr, np.kron(np.eye(2), R) @ J @ np.kron(np.eye(3), R).T, atol=1e-10)


# ------------------------------------------------------------------ degenerate and bad input


@pytest.mark.parametrize(
    "rest,closed,gripped",
    [
        (embed(asap.arc_rod(12, 1.0, 1.0)), False, [0, 1, 10, 11]),
        (embed(asap.arc_rod(12, 1.0, 1.0)) @ R0.T, False, [0, 1, 10, 11]),
        (helix(), False, [0, 1, 2, 11, 12, 13]),
        (embed(asap.ring_rod(12, 1.0)), True, [0, 1, 6, 7]),
    ],
)
def test_curved_rest_shapes_are_refused_with_the_folding_explained(rest, closed, gripped):
    model = ASAPModel3D(rest, closed)
    with pytest.raises(ValueError, match="fold at no energy"):
        servo_jacobian_3d(model, gripped, [4])


def test_a_straight_rod_in_space_with_a_folded_triad_is_still_pinned():
    c = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0], [1, 0, 0], [0, 0, 0]], float) @ R0.T
    model = ASAPModel3D(c)
    assert (model.triad_ranks == 3).all()
    J = servo_jacobian_3d(model, [0, 2], [4])
    assert np.all(np.isfinite(J))


@pytest.mark.parametrize(
    "rest,match",
    [
        (np.array([[0.0, 0, 0], [1, 0, np.nan], [2, 0, 0]]), "NaN"),
        (asap.straight_rod(5, 1.0), "asap.ASAPModel"),
        (np.zeros((2, 3)) + [[0, 0, 0], [1, 0, 0]], "at least 3 nodes"),
        (np.array([[0.0, 0, 0], [1, 0, 0], [1, 0, 0], [2, 0, 0]]), "same place"),
        (np.zeros((4, 4)), r"shape \(k, 3\)"),
        ("rod", "string"),
        (np.ones((3, 3)) * 1j, "complex"),
    ],
)
def test_bad_rest_shapes_are_refused(rest, match):
    with pytest.raises(ValueError, match=match):
        ASAPModel3D(rest)


def test_a_ring_refuses_its_closing_duplicate_and_bad_flags():
    ring = embed(asap.ring_rod(8, 1.0))
    with pytest.raises(ValueError, match="same place"):
        ASAPModel3D(np.vstack([ring, ring[:1]]), closed=True)
    with pytest.raises(ValueError, match="True or False"):
        ASAPModel3D(ring, closed="yes")


def test_bad_node_lists_and_models_are_refused():
    model = ASAPModel3D(STRAIGHT)
    with pytest.raises(ValueError, match="rotate or scale"):
        servo_jacobian_3d(model, [0], [5])
    with pytest.raises(ValueError, match="node 12 is also"):
        servo_jacobian_3d(model, [0, 12], [12])
    with pytest.raises(ValueError, match="out of range"):
        servo_jacobian_3d(model, [0, 13], [5])
    with pytest.raises(ValueError, match="ASAPModel3D"):
        servo_jacobian_3d(asap.ASAPModel(asap.straight_rod(13, 1.0)), [0, 12], [5])
    with pytest.raises(ValueError, match="same place"):
        gripper_jacobian_3d([0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match="asap.ASAPModel"):
        gripper_jacobian_3d([0, 0], [1, 0])
    with pytest.raises(ValueError, match=r"\(n_e, 2, 3\)"):
        gripper_poses_jacobian_3d(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="shape q"):
        model.energy(np.zeros((12, 3)))


def test_the_model_keeps_its_arrays_read_only():
    import copy

    model = ASAPModel3D(STRAIGHT)
    for m in (model, copy.deepcopy(model)):
        assert not m.rest.flags.writeable and not m.A.data.flags.writeable
    assert repr(model) == "ASAPModel3D(n=13, closed=False)"


# ------------------------------------------------------------------ sympy: the quadratic form


@pytest.mark.parametrize(
    "triad,free_w",
    [
        ([[0, 0, 0], [1, 1, 0], [3, 0, 1]], [0, 1, 2]),  # a general triad: s and all of omega
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [1, 2]),  # straight along x: omega_x moves nothing
    ],
)
def test_eliminating_the_linearised_similarity_gives_the_quadratic_form(triad, free_w):
    c = sym.Matrix(triad).applyfunc(sym.Rational)
    q = sym.Matrix(3, 3, sym.symbols("q0:9"))
    s, w = sym.Symbol("s"), sym.Matrix(sym.symbols("w0:3"))
    theta = [s] + [w[i] for i in free_w]
    w = w.subs({w[i]: 0 for i in range(3) if i not in free_w})
    cbar = c - sym.ones(3, 1) * (sym.ones(1, 3) * c) / 3
    qbar = q - sym.ones(3, 1) * (sym.ones(1, 3) * q) / 3
    E = sym.Integer(0)
    for i in range(3):
        r = qbar[i, :].T - s * cbar[i, :].T - w.cross(cbar[i, :].T)
        E += r.dot(r) / 2
    E = sym.expand(E)
    best = sym.solve([sym.diff(E, t) for t in theta], theta, dict=True)[0]
    Emin = sym.expand(E.subs(best))
    H = sym.hessian(Emin, list(q))  # E = 1/2 q^T H q, so A_k = -H
    A = asap_matrix_3d(np.array(triad, float)).toarray()
    np.testing.assert_allclose(np.array(H, dtype=float), -A, atol=1e-12)


# ------------------------------------------------------------------ the twist term


def hinge(c: np.ndarray, j: int) -> np.ndarray:
    """The first-order fold of nodes j+2, ... about the line through c_j, c_{j+1}."""
    axis = (c[j + 1] - c[j]) / np.linalg.norm(c[j + 1] - c[j])
    v = np.zeros_like(c)
    v[j + 2 :] = np.cross(axis, c[j + 2 :] - c[j])
    return v.ravel()


def test_twist_zero_is_the_papers_model_and_any_positive_twist_pins_the_hinges():
    c = helix(12)
    assert abs(asap_matrix_3d(c, twist=0.0) - asap_matrix_3d(c)).max() == 0.0
    A = asap_matrix_3d(c, twist=1.0).toarray()
    assert abs(A - A.T).max() < 1e-13 and np.linalg.eigvalsh(A).max() < 1e-11
    # the seven similarities stay free, and nothing else: 3n - 7 stiff motions
    assert abs(A @ similarity_basis_3d(c)).max() < 1e-11
    ev = np.linalg.eigvalsh(-A)
    assert int(np.sum(ev < 1e-10 * ev.max())) == 7
    # a fold about the chord (j, j+1) turns triad j by one radian about its edge and
    # leaves triad j-1: the twist term, its only cost, is that pair's weight l^2
    T = twist_matrix_3d(c)

    def size(k):
        p = c[k : k + 3] - c[k : k + 3].mean(axis=0)
        return float(np.sum(p**2))

    for j in range(1, len(c) - 2):
        v = hinge(c, j)
        assert abs(asap_matrix_3d(c) @ v).max() < 1e-12
        assert np.isclose(v @ T @ v, 0.5 * (size(j - 1) + size(j)), rtol=1e-9)
        assert np.isclose(-0.5 * v @ A @ v, 0.5 * v @ T @ v, rtol=1e-9)
    # the fold about the first segment turns the whole rod: a rotation, free
    assert abs(T @ hinge(c, 0)).max() < 1e-12


def test_the_twist_term_is_the_relative_rotation_of_consecutive_triads_about_their_edge():
    # independent of the model's assembly: fit each triad's rotation to a random motion
    # with numpy's least squares and sum the squared relative turns about the shared edges
    rng = np.random.default_rng(7)
    c = helix(9)
    v = rng.normal(size=c.shape) * 1e-2
    omegas, sizes = [], []
    for k in range(len(c) - 2):
        p = c[k : k + 3] - c[k : k + 3].mean(axis=0)
        dq = v[k : k + 3] - v[k : k + 3].mean(axis=0)
        G = np.concatenate([p.reshape(-1, 1), -np.vstack([skew(pi) for pi in p])], axis=1)
        theta = np.linalg.lstsq(G, dq.ravel(), rcond=None)[0]
        omegas.append(theta[1:])
        sizes.append(np.sum(p**2))
    e = 0.0
    for k in range(len(c) - 3):
        u = (c[k + 2] - c[k + 1]) / np.linalg.norm(c[k + 2] - c[k + 1])
        e += 0.5 * 0.5 * (sizes[k] + sizes[k + 1]) * (u @ (omegas[k + 1] - omegas[k])) ** 2
    x = v.ravel()
    assert np.isclose(0.5 * x @ twist_matrix_3d(c) @ x, e, rtol=1e-10)
    m = ASAPModel3D(c, twist=2.5)
    q = c + v
    assert np.isclose(m.energy(q), asap_energy_3d(q, c) + 2.5 * e, rtol=1e-9)
    assert np.isclose(m.energy(q), -0.5 * x @ m.A @ x, rtol=1e-8)


def test_the_twist_term_keeps_the_planar_reduction_and_straight_rods():
    t = np.linspace(0.0, 2.0, 12)
    arc = np.c_[np.cos(t), np.sin(t), np.zeros(12)]
    model = ASAPModel3D(arc, twist=1.0)
    ip = plane_dofs(range(12))
    planar = asap.ASAPModel(arc[:, :2]).A
    planar = planar.toarray() if hasattr(planar, "toarray") else np.asarray(planar)
    assert abs(model.A.toarray()[np.ix_(ip, ip)] - planar).max() < 1e-13
    # the curved planar rest is now pinned by two pose-like pairs of nodes, and its
    # in-plane Jacobian is the planar one
    grips, servo = [0, 1, 10, 11], [5]
    J = servo_jacobian_3d(model, grips, servo)
    Jp = asap.servo_jacobian(asap.ASAPModel(arc[:, :2]), grips, servo)
    cols = np.array([3 * i + k for i in range(4) for k in (0, 1)])
    assert abs(J[np.ix_([0, 1], cols)] - Jp).max() < 1e-12
    with pytest.raises(ValueError, match="fold at no energy"):
        servo_jacobian_3d(ASAPModel3D(arc), grips, servo)
    # a straight rod: the term is zero
    assert abs(twist_matrix_3d(STRAIGHT)).max() < 1e-12


def test_the_twist_jacobian_does_not_change_when_the_rod_is_scaled_or_turned():
    c = helix(12)
    grips, servo = [0, 1, 10, 11], [4, 7]
    J = servo_jacobian_3d(ASAPModel3D(c, twist=1.0), grips, servo)
    assert abs(servo_jacobian_3d(ASAPModel3D(3.0 * c, twist=1.0), grips, servo) - J).max() < 1e-10
    R = rotation([0.3, 1.0, -0.4], 1.1)
    Jr = servo_jacobian_3d(ASAPModel3D(c @ R.T, twist=1.0), grips, servo)
    Rs, Rg = np.kron(np.eye(len(servo)), R), np.kron(np.eye(len(grips)), R)
    assert abs(Jr - Rs @ J @ Rg.T).max() < 1e-10


@pytest.mark.parametrize("bad", [-1.0, float("nan"), float("inf"), True, "1", None])
def test_a_bad_twist_is_refused_with_a_sentence(bad):
    with pytest.raises(ValueError, match="twist must be"):
        ASAPModel3D(helix(6), twist=bad)
    with pytest.raises(ValueError, match="twist must be"):
        asap_matrix_3d(helix(6), twist=bad)


def test_the_twist_term_wraps_on_a_ring():
    t = np.linspace(0.0, 2 * np.pi, 10, endpoint=False)
    ring = np.c_[np.cos(t), np.sin(t), 0.2 * np.sin(2 * t)]
    A = asap_matrix_3d(ring, closed=True, twist=1.0).toarray()
    assert abs(A @ similarity_basis_3d(ring, closed=True)).max() < 1e-11
    ev = np.linalg.eigvalsh(-A)
    assert int(np.sum(ev < 1e-10 * ev.max())) == 7
    assert repr(ASAPModel3D(ring, closed=True, twist=0.5)) == (
        "ASAPModel3D(n=10, closed=True, twist=0.5)"
    )


def test_the_jacobian_neither_depends_on_nor_moves_the_global_random_state():
    model = ASAPModel3D(helix(), twist=1.0)
    # the legacy global generator is what the estimator draws from
    np.random.seed(7)  # noqa: NPY002
    expected_draw = np.random.random()  # noqa: NPY002
    np.random.seed(7)  # noqa: NPY002
    J1 = servo_jacobian_3d(model, [0, 1, 13], [5, 9])
    # the caller's sequence goes on undisturbed
    assert np.random.random() == expected_draw  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    J2 = servo_jacobian_3d(model, [0, 1, 13], [5, 9])
    assert np.array_equal(J1, J2)
