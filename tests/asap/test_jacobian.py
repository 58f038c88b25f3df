"""The servo Jacobian (9) and the gripper Jacobian (12) against independent computations."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

import asap
from tests.conftest import (
    Rest,
    arc_points,
    central_difference,
    dofs,
    minimised_equilibrium,
    open_rests,
    polyline_points,
    ref_similarity_map,
    rests,
    ring_rests,
    rot,
    seeds,
)

NO_SHRINK = (Phase.explicit, Phase.reuse, Phase.generate)

# --------------------------------------------------------------------------
# eq. (9) = derivative of the ASAP equilibrium (computed by minimising eq. (1))
# --------------------------------------------------------------------------


def _grips(n: int) -> dict[str, list[int]]:
    return {
        "two ends": [0, n - 1],
        "three nodes": [0, n // 2, n - 1],
        "end pairs": [0, 1, n - 2, n - 1],
        "interior": [2, n - 3],
        "pair and anchor": [n - 2, n - 1, 0],
    }


def _fd_jacobian(c, closed, gripped, servoed, h):
    """Forward differences of the minimised equilibrium about the rest shape.

    At the rest positions of the gripped nodes the equilibrium is the rest
    shape itself (zero energy), and the equilibrium is linear in q_g, so a
    one-sided difference with a large step has no truncation error.
    """
    qg0 = c[gripped].ravel()
    cols = []
    for j in range(qg0.size):
        qg = qg0.copy()
        qg[j] += h
        cols.append(
            (minimised_equilibrium(c, gripped, qg, closed)[servoed] - c[servoed]).ravel() / h
        )
    return np.column_stack(cols)


@pytest.mark.parametrize(
    "grip", ["two ends", "three nodes", "end pairs", "interior", "pair and anchor"]
)
@settings(max_examples=5, phases=NO_SHRINK)  # each example runs many minimisations: do not shrink
@given(r=open_rests(6, 10) | ring_rests(6, 10), seed=seeds)
def test_servo_jacobian_is_derivative_of_minimised_equilibrium(r: Rest, grip, seed):
    gripped = _grips(r.n)[grip]
    rng = np.random.default_rng(seed)
    others = [i for i in range(r.n) if i not in gripped]
    servoed = [int(i) for i in rng.choice(others, size=min(3, len(others)), replace=False)]
    M = asap.ASAPModel(r.c, closed=r.closed)
    A = M.A
    J = asap.servo_jacobian(M, gripped, servoed)
    assert J.shape == (2 * len(servoed), 2 * len(gripped))
    h = 0.05 * np.ptp(r.c, axis=0).max()
    J_fd = _fd_jacobian(r.c, r.closed, gripped, servoed, h)
    np.testing.assert_allclose(J, J_fd, atol=1e-6)
    # the plain dense matrix (Schur-complement route) gives the same J
    np.testing.assert_allclose(
        asap.schur_servo_jacobian(A.toarray(), gripped, servoed), J_fd, atol=1e-6
    )


@given(r=rests(4, 30), seed=seeds)
def test_two_gripped_nodes_move_the_rod_by_a_similarity(r: Rest, seed):
    """With any two gripped nodes the equilibrium is the similarity of the rest
    shape through them (zero energy): a closed form for J_sg."""
    rng = np.random.default_rng(seed)
    i, j = (int(v) for v in rng.choice(r.n, size=2, replace=False))
    servoed = [k for k in range(r.n) if k not in (i, j)]
    rng.shuffle(servoed)
    expected = ref_similarity_map(r.c, i, j)[dofs(servoed)]
    M = asap.ASAPModel(r.c, closed=r.closed)
    A = M.A
    np.testing.assert_allclose(asap.servo_jacobian(M, [i, j], servoed), expected, atol=1e-7)
    np.testing.assert_allclose(
        asap.schur_servo_jacobian(A.toarray(), [i, j], servoed), expected, atol=1e-7
    )


def _moderate_rest(kind: str, n: int) -> tuple[np.ndarray, bool]:
    rng = np.random.default_rng(n)
    if kind == "arc":
        return arc_points(n, 1.0, 2.5, 0.3, (0.5, -1.0)), False
    if kind == "polyline":
        return polyline_points(
            rng.uniform(-0.3, 0.3, n - 2), rng.uniform(0.5, 1.5, n - 1), 0.0, (0, 0)
        ), False
    phi = 2 * np.pi * np.arange(n) / n
    return np.stack([np.cos(phi), 0.6 * np.sin(phi)], axis=1), True  # an elliptic ring


@pytest.mark.parametrize("n", [30, 120, 300])
@pytest.mark.parametrize("kind", ["arc", "polyline", "ring"])
def test_factor_route_agrees_with_schur_route(kind, n):
    c, closed = _moderate_rest(kind, n)
    M = asap.ASAPModel(c, closed=closed)
    A = M.A
    setups = [
        ([0, n - 1], [n // 3, n // 2, 2 * n // 3]),
        ([0, 1, n - 2, n - 1], list(range(3, n - 3, 7))),
        ([n // 4, n // 2, 3 * n // 4], [1, n // 3, n - 2]),
        ([n - 2, n - 1, 0], [n // 2]),
    ]
    for gripped, servoed in setups:
        J_factor = asap.servo_jacobian(M, gripped, servoed)
        J_dense = asap.schur_servo_jacobian(A.toarray(), gripped, servoed)
        J_sparse = asap.schur_servo_jacobian(
            sp.csr_matrix(A), gripped, servoed
        )  # no factor attached
        scale = max(1.0, np.abs(J_factor).max())
        np.testing.assert_allclose(J_dense, J_factor, atol=1e-7 * scale)
        np.testing.assert_allclose(J_sparse, J_factor, atol=1e-7 * scale)


def _interpolation(n: int, servoed) -> np.ndarray:
    w = np.asarray(servoed, float) / (n - 1)
    J = np.zeros((2 * len(w), 4))
    J[0::2, 0] = J[1::2, 1] = 1 - w
    J[0::2, 2] = J[1::2, 3] = w
    return J


@pytest.mark.parametrize("n", [3, 4, 11, 60, 400, 20000])
def test_straight_rod_held_at_both_ends_interpolates_linearly(n):
    c = asap.straight_rod(n, 1.3, angle=0.7, origin=(0.2, -0.4))
    servoed = sorted({1, n // 3, n // 2, n - 2} - {0, n - 1}) or [1]
    if n > 100:
        servoed = sorted(set(servoed) | set(range(1, n - 1, max(1, n // 50))))
    M = asap.ASAPModel(c)
    A = M.A
    J = asap.servo_jacobian(M, [0, n - 1], servoed)
    np.testing.assert_allclose(J, _interpolation(n, servoed), atol=1e-6)
    if n <= 400:
        J_dense = asap.schur_servo_jacobian(A.toarray(), [0, n - 1], servoed)
        np.testing.assert_allclose(J_dense, _interpolation(n, servoed), atol=1e-6)


def test_long_rod_with_three_grips_reproduces_similarities():
    """n = 20000, three gripped nodes on an arc: moving the grip by a similarity
    (translation, rotation or scaling) must move every servoed node by the same
    similarity, to 1e-6 (the factor route; the Schur complement of a matrix
    this size has lost all its digits)."""
    n = 20000
    c = arc_points(n, 1.0, 1.0, 0.0, (0.0, 0.0))
    gripped = [0, n // 2, n - 1]
    servoed = [1, n // 4, 3 * n // 4, n - 2]
    J = asap.servo_jacobian(asap.ASAPModel(c), gripped, servoed)
    N = asap.null_space_basis(c)
    np.testing.assert_allclose(J @ N[dofs(gripped)], N[dofs(servoed)], atol=1e-6)


@given(
    r=rests(6, 20),
    theta=st.floats(-np.pi, np.pi),
    t=st.tuples(st.floats(-10, 10), st.floats(-10, 10)),
    lam=st.floats(0.05, 20.0),
)
def test_jacobian_covariance_under_similarities_of_the_rest(r: Rest, theta, t, lam):
    n = r.n
    gripped, servoed = [0, n // 2, n - 1], [1, n // 3, n - 2]
    servoed = [s for s in dict.fromkeys(servoed) if s not in gripped]
    J = asap.servo_jacobian(asap.ASAPModel(r.c, closed=r.closed), gripped, servoed)
    R = rot(theta)
    moved = r.c @ R.T + np.asarray(t)
    J_moved = asap.servo_jacobian(asap.ASAPModel(moved, closed=r.closed), gripped, servoed)
    Rs, Rg = np.kron(np.eye(len(servoed)), R), np.kron(np.eye(len(gripped)), R)
    np.testing.assert_allclose(J_moved, Rs @ J @ Rg.T, atol=1e-8)
    translated = r.c + np.asarray(t)
    J_tr = asap.servo_jacobian(asap.ASAPModel(translated, closed=r.closed), gripped, servoed)
    np.testing.assert_allclose(J_tr, J, atol=1e-8)
    J_scaled = asap.servo_jacobian(asap.ASAPModel(lam * r.c, closed=r.closed), gripped, servoed)
    np.testing.assert_allclose(J_scaled, J, atol=1e-8)


@given(r=rests(6, 20), seed=seeds)
def test_rows_follow_servoed_and_columns_follow_gripped(r: Rest, seed):
    rng = np.random.default_rng(seed)
    nodes = rng.permutation(r.n)
    gripped, servoed = [int(v) for v in nodes[:3]], [int(v) for v in nodes[3:6]]
    M = asap.ASAPModel(r.c, closed=r.closed)
    J = asap.servo_jacobian(M, gripped, servoed)
    ps, pg = rng.permutation(3), rng.permutation(3)
    J_perm = asap.servo_jacobian(M, [gripped[i] for i in pg], [servoed[i] for i in ps])
    np.testing.assert_allclose(J_perm, J[dofs(ps)][:, dofs(pg)], atol=1e-10)


@given(r=rests(6, 20), seed=seeds)
def test_jacobian_reproduces_rigid_motions_of_the_grip(r: Rest, seed):
    """Moving every gripped node by the same similarity moves the servoed nodes by it (null space of A)."""
    rng = np.random.default_rng(seed)
    nodes = rng.permutation(r.n)
    gripped, servoed = [int(v) for v in nodes[:3]], [int(v) for v in nodes[3:]]
    J = asap.servo_jacobian(asap.ASAPModel(r.c, closed=r.closed), gripped, servoed)
    N = asap.null_space_basis(r.c, closed=r.closed)
    np.testing.assert_allclose(
        J @ N[dofs(gripped)], N[dofs(servoed)], atol=1e-8 * (1 + np.abs(N).max())
    )


# --------------------------------------------------------------------------
# partition and pinning
# --------------------------------------------------------------------------


def test_partition_keeps_given_order_and_sorts_free_nodes():
    g, s, f = asap.partition(7, [5, 0], [3, 1])
    np.testing.assert_array_equal(g, [10, 11, 0, 1])
    np.testing.assert_array_equal(s, [6, 7, 2, 3])
    np.testing.assert_array_equal(f, [4, 5, 8, 9, 12, 13])
    g, s, f = asap.partition(4, [0, 3], [1, 2])
    assert f.size == 0


def test_check_pinned():
    c = arc_points(10, 1.0, 2.0, 0.0, (0, 0))
    asap.check_pinned(c, [0, 9])
    asap.check_pinned(c, [3, 4, 8])
    with pytest.raises(ValueError, match="pin"):
        asap.check_pinned(c, [4])
    with pytest.raises(ValueError, match="pin"):
        asap.check_pinned(c, [])
    # two nodes at the same rest place (a rod whose path crosses itself) do not pin either
    loop = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0], [-1, 0]], dtype=float)
    with pytest.raises(ValueError, match="pin"):
        asap.check_pinned(loop, [0, 4])
    asap.check_pinned(loop, [0, 1, 4])


# --------------------------------------------------------------------------
# gripper Jacobian (12) and gripper pose
# --------------------------------------------------------------------------


@given(beta=st.floats(-10, 10), lg=st.floats(1e-3, 10.0))
def test_gripper_jacobian_closed_form(beta, lg):
    J = asap.gripper_jacobian(beta, lg)
    h = lg / 2
    expected = np.array(
        [
            [1, 0, h * np.sin(beta)],
            [0, 1, -h * np.cos(beta)],
            [1, 0, -h * np.sin(beta)],
            [0, 1, h * np.cos(beta)],
        ]
    )
    np.testing.assert_allclose(J, expected, atol=1e-14 * (1 + lg))


@given(
    x=st.floats(-10, 10),
    y=st.floats(-10, 10),
    beta=st.floats(-np.pi, np.pi),
    lg=st.floats(1e-2, 10.0),
)
def test_gripper_jacobian_is_derivative_of_gripped_nodes(x, y, beta, lg):
    pose = np.array([x, y, beta])
    J_fd = central_difference(lambda p: asap.gripped_nodes_from_pose(p, lg), pose, 1e-6)
    np.testing.assert_allclose(asap.gripper_jacobian(beta, lg), J_fd, atol=1e-7 * (1 + lg))


@given(
    x=st.floats(-10, 10),
    y=st.floats(-10, 10),
    beta=st.floats(-np.pi + 1e-9, np.pi),
    lg=st.floats(1e-2, 10.0),
)
def test_gripper_pose_and_gripped_nodes_are_inverses(x, y, beta, lg):
    pose = np.array([x, y, beta])
    g = asap.gripped_nodes_from_pose(pose, lg)
    assert g.shape == (2, 2)
    assert np.hypot(*(g[1] - g[0])) == pytest.approx(lg, rel=1e-12)
    back = asap.gripper_pose(g[0], g[1])
    np.testing.assert_allclose(back[:2], pose[:2], atol=1e-12 * (1 + abs(x) + abs(y) + lg))
    # angles compared on the circle
    assert np.cos(back[2] - beta) == pytest.approx(1.0, abs=1e-12)
    assert -np.pi <= back[2] <= np.pi


@given(g=st.lists(st.floats(-10, 10), min_size=4, max_size=4))
def test_gripped_nodes_from_gripper_pose_round_trip(g):
    g1, g2 = np.array(g[:2]), np.array(g[2:])
    lg = np.hypot(*(g2 - g1))
    if lg < 1e-3:
        return
    pose = asap.gripper_pose(g1, g2)
    np.testing.assert_allclose(pose[:2], (g1 + g2) / 2, atol=1e-12)
    assert pose[2] == pytest.approx(np.arctan2(*(g2 - g1)[::-1]))
    np.testing.assert_allclose(
        asap.gripped_nodes_from_pose(pose, lg), np.vstack([g1, g2]), atol=1e-10
    )


@given(q=st.lists(st.floats(-10, 10), min_size=4, max_size=4))
def test_point_pose_and_its_jacobian(q):
    qi, qj = np.array(q[:2]), np.array(q[2:])
    if np.hypot(*(qj - qi)) < 1e-2:
        return
    pose = asap.point_pose(qi, qj)
    np.testing.assert_allclose(pose[:2], (qi + qj) / 2, atol=1e-12)
    assert np.cos(pose[2]) * np.hypot(*(qj - qi)) == pytest.approx(qj[0] - qi[0], abs=1e-10)
    assert np.sin(pose[2]) * np.hypot(*(qj - qi)) == pytest.approx(qj[1] - qi[1], abs=1e-10)
    J = asap.point_pose_jacobian(qi, qj)
    assert J.shape == (3, 4)

    def unwrapped(x):  # the angle taken continuously through the atan2 cut at +-pi
        p = asap.point_pose(x[:2], x[2:])
        p[2] = pose[2] + np.angle(np.exp(1j * (p[2] - pose[2])))
        return p

    J_fd = central_difference(unwrapped, np.concatenate([qi, qj]), 1e-7)
    np.testing.assert_allclose(J, J_fd, atol=1e-6 * (1 + np.abs(J).max()))


@given(a=st.floats(-1e3, 1e3))
def test_wrap_angle(a):
    w = float(asap.wrap_angle(a))
    assert -np.pi <= w < np.pi
    assert np.cos(w) == pytest.approx(np.cos(a), abs=1e-9)
    assert np.sin(w) == pytest.approx(np.sin(a), abs=1e-9)
    if -np.pi <= a < np.pi:
        assert w == pytest.approx(a, abs=1e-12)


def test_wrap_angle_arrays_and_edges():
    np.testing.assert_allclose(
        asap.wrap_angle([np.pi, -np.pi, 3 * np.pi / 2, 0.0]), [-np.pi, -np.pi, -np.pi / 2, 0.0]
    )


def test_gripper_pose_examples():
    np.testing.assert_allclose(asap.gripper_pose([0, 0], [0, 2]), [0, 1, np.pi / 2])
    np.testing.assert_allclose(asap.gripper_pose([1, 1], [0, 1]), [0.5, 1, np.pi])
    np.testing.assert_allclose(
        asap.gripped_nodes_from_pose([0, 1, np.pi / 2], 2.0), [[0, 0], [0, 2]], atol=1e-15
    )
