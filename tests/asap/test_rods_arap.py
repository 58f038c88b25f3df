"""The simulated ARAP rod (Sect. V-A) against independent computations.

:class:`asap.ARAPRod` is the quasi-static plant of the paper's simulation:
with the gripped and anchored nodes held, the free nodes settle where the
triad ARAP energy (eq. (1) fitted with rotations) is smallest. Its Newton
solver is checked here against a generic quasi-Newton minimisation
(``scipy.optimize``) of :func:`asap.arap_energy`, against second-order
conditions computed by finite differences, against rigid motions (zero
energy, s_k = 1 of eq. (14)) and against the first buckling mode of an
inextensible rod.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize

import asap
from tests.conftest import (
    arc_points,
    dofs,
    polyline_points,
    ref_energies,
    ref_similarity_map,
    ring_points,
    rot,
)

# --------------------------------------------------------------------------
# independent references
# --------------------------------------------------------------------------


def minimise_arap(c, held, positions, closed=False, x0=None):
    """Minimise the ARAP energy over the free nodes with scipy (L-BFGS-B, then BFGS).

    Uses only :func:`asap.arap_energy` and :func:`asap.arap_gradient`; starts
    from ``x0`` (default the rest shape) with the held nodes placed.
    """
    n = len(c)
    held = list(held)
    free = np.setdiff1d(np.arange(n), held)
    fd = dofs(free)
    q0 = (np.array(c, dtype=float) if x0 is None else np.array(x0, dtype=float)).copy()
    q0[held] = np.asarray(positions, dtype=float).reshape(-1, 2)

    def full(u):
        x = q0.ravel().copy()
        x[fd] = u
        return x.reshape(-1, 2)

    def fun(u):
        x = full(u)
        return asap.arap_energy(x, c, closed), asap.arap_gradient(x, c, closed).ravel()[fd]

    opts = {"gtol": 1e-13, "ftol": 1e-17, "maxiter": 50000, "maxcor": 50}
    res = minimize(fun, q0.ravel()[fd], jac=True, method="L-BFGS-B", options=opts)
    res = minimize(fun, res.x, jac=True, method="BFGS", options={"gtol": 1e-12, "maxiter": 20000})
    x = full(res.x)
    grad = np.abs(asap.arap_gradient(x, c, closed).ravel()[fd]).max()
    assert grad < 1e-8, (
        f"the reference minimisation did not converge (gradient {grad:.1e}): {res.message}"
    )
    return x


def fd_hessian(q, c, free, closed=False, h=1e-6):
    """Hessian of the ARAP energy over the free coordinates, central differences of its gradient."""
    fd = dofs(free)
    x0 = np.asarray(q, dtype=float).ravel()
    cols = []
    for j in fd:
        xp, xm = x0.copy(), x0.copy()
        xp[j] += h
        xm[j] -= h
        gp = asap.arap_gradient(xp.reshape(-1, 2), c, closed).ravel()[fd]
        gm = asap.arap_gradient(xm.reshape(-1, 2), c, closed).ravel()[fd]
        cols.append((gp - gm) / (2 * h))
    H = np.column_stack(cols)
    return 0.5 * (H + H.T)


def minimise_on_axis(c, ends):
    """The rod kept straight on the x axis, ends at ``ends``: the ARAP energy minimised over the x of the free nodes."""
    n = len(c)
    x0 = np.linspace(ends[0, 0], ends[1, 0], n)

    def fun(u):
        q = np.column_stack([np.concatenate([[x0[0]], u, [x0[-1]]]), np.zeros(n)])
        return asap.arap_energy(q, c), asap.arap_gradient(q, c)[1:-1, 0]

    res = minimize(fun, x0[1:-1], jac=True, method="BFGS", options={"gtol": 1e-12})
    return np.column_stack([np.concatenate([[x0[0]], res.x, [x0[-1]]]), np.zeros(n)])


def free_of(n, held):
    return np.setdiff1d(np.arange(n), list(held))


def rigidly(points, theta, t, about=None):
    """Rotate ``points`` by ``theta`` about ``about`` (default their centroid) and translate by ``t``."""
    p = np.asarray(points, dtype=float)
    o = p.mean(axis=0) if about is None else np.asarray(about, dtype=float)
    return (p - o) @ rot(theta).T + o + np.asarray(t, dtype=float)


def curved_rest(kind: str, n: int) -> np.ndarray:
    if kind == "arc":
        return arc_points(n, 1.0, 1.3, 0.4, (0.2, -0.1))
    rng = np.random.default_rng(
        n
    )  # a random polyline: turns up to 0.3 rad, lengths 0.5..1.5 (x 1/n)
    turns = rng.uniform(-0.3, 0.3, n - 2)
    lengths = rng.uniform(0.5, 1.5, n - 1) / n
    return polyline_points(turns, lengths, -0.7, (0.0, 0.3))


def grip_case(name: str, c: np.ndarray, rng):
    """Constrained nodes and their (deformed) positions for a named grip."""
    n = len(c)
    if name == "two ends":
        held = [0, n - 1]
        pos = rigidly(c[held], rng.uniform(-0.6, 0.6), rng.uniform(-0.2, 0.2, 2))
        pos += rng.normal(0.0, 0.05, pos.shape)
    elif name == "pose pairs":
        held = [0, 1, n - 2, n - 1]  # two grippers, each holding two adjacent nodes
        pos = np.vstack(
            [
                rigidly(c[[0, 1]], rng.uniform(-0.4, 0.4), rng.normal(0.0, 0.04, 2)),
                rigidly(c[[n - 2, n - 1]], rng.uniform(-0.4, 0.4), rng.normal(0.0, 0.04, 2)),
            ]
        )
    elif name == "pair and anchor":
        held = [n - 2, n - 1, 0]  # one pose gripper, one anchored node left at rest
        pos = np.vstack(
            [rigidly(c[[n - 2, n - 1]], rng.uniform(-0.5, 0.5), rng.normal(0.0, 0.05, 2)), c[[0]]]
        )
    elif name == "interior":
        held = [2, n // 2, n - 3]
        pos = c[held] + rng.normal(0.0, 0.04, (3, 2))
    else:  # pragma: no cover
        raise KeyError(name)
    return held, pos


GRIPS = ["two ends", "pose pairs", "pair and anchor", "interior"]

# --------------------------------------------------------------------------
# the equilibrium is a minimiser of the ARAP energy
# --------------------------------------------------------------------------


@pytest.mark.parametrize("n", [8, 13, 20])
@pytest.mark.parametrize("grip", GRIPS)
@pytest.mark.parametrize("kind", ["arc", "polyline"])
def test_equilibrium_is_a_minimiser_of_the_arap_energy(n, grip, kind):
    c = curved_rest(kind, n)
    rng = np.random.default_rng(1000 * n + 10 * GRIPS.index(grip) + (kind == "arc"))
    held, pos = grip_case(grip, c, rng)
    rod = asap.ARAPRod(c, held)
    q = rod.equilibrium(pos)
    assert rod.converged
    free = free_of(n, held)
    np.testing.assert_array_equal(q[held], pos)  # constrained nodes exactly where they were put
    # first-order condition: zero gradient on the free nodes, at the plant's own tolerance
    g = asap.arap_gradient(q, c)
    assert np.abs(g[free]).max() <= max(rod.tol, 1e-14)
    # the same start as the plant (rest shape moved by the ASAP response), generic minimiser
    start = asap.ASAPRod(c, held).equilibrium(pos)
    q_ref = minimise_arap(c, held, pos, x0=start)
    E, E_ref = asap.arap_energy(q, c), asap.arap_energy(q_ref, c)
    assert E <= E_ref + 1e-13
    np.testing.assert_allclose(q, q_ref, atol=1e-6)
    # second-order condition: a minimum, not a saddle
    lam = np.linalg.eigvalsh(fd_hessian(q, c, free))
    assert lam.min() > 0.0


def test_random_perturbations_do_not_lower_the_energy():
    c = curved_rest("arc", 15)
    rng = np.random.default_rng(7)
    held, pos = grip_case("two ends", c, rng)
    rod = asap.ARAPRod(c, held)
    q = rod.equilibrium(pos)
    E = rod.energy()
    free = free_of(len(c), held)
    for scale in (1e-2, 1e-3, 1e-4):
        for _ in range(20):
            qp = q.copy()
            qp[free] += rng.normal(0.0, scale, (free.size, 2))
            assert asap.arap_energy(qp, c) > E


# --------------------------------------------------------------------------
# energy, scales, length
# --------------------------------------------------------------------------


@pytest.mark.parametrize("closed", [False, True])
def test_energy_equals_arap_energy_and_kabsch_reference(closed):
    rng = np.random.default_rng(11)
    c = ring_points(14, 0.5, 0.2, 3, (0.1, 0.2)) if closed else curved_rest("polyline", 14)
    rod = asap.ARAPRod(c, [0, 7], closed=closed)
    for _ in range(5):
        q = c + rng.normal(0.0, 0.03, c.shape)
        E = rod.energy(q)
        assert E == pytest.approx(asap.arap_energy(q, c, closed), rel=1e-10, abs=1e-15)
        # Procrustes rotation from an SVD (conftest), no closed-form angle
        assert E == pytest.approx(ref_energies(q, c, closed)[1], rel=1e-9, abs=1e-15)
    q = rod.equilibrium(c[[0, 7]] + [[0.02, -0.03], [-0.04, 0.01]])
    assert rod.energy() == pytest.approx(asap.arap_energy(q, c, closed), rel=1e-10, abs=1e-15)
    assert rod.energy() > 0


def test_scales_and_length_of_the_current_shape():
    c = curved_rest("arc", 17)
    rng = np.random.default_rng(5)
    held, pos = grip_case("pose pairs", c, rng)
    rod = asap.ARAPRod(c, held)
    q = rod.equilibrium(pos)
    # the plant computes the rest shape's part once: the same numbers as the function, exactly
    np.testing.assert_array_equal(rod.scales(), asap.triad_scales(q, c))
    assert rod.length() == asap.rod_length(q)
    ring = asap.arc_rod(16, 1.0, 2 * np.pi * 15 / 16)
    closed = asap.ARAPRod(ring, [0, 8], closed=True)
    closed.shape = ring + 0.01 * rng.standard_normal(ring.shape)
    np.testing.assert_array_equal(closed.scales(), asap.triad_scales(closed.shape, ring, True))
    assert closed.length() == asap.rod_length(closed.shape, True)
    np.testing.assert_allclose(rod.scales(), ref_energies(q, c)[2], rtol=1e-9)  # least-squares fit
    seg = np.diff(q, axis=0)
    assert rod.length() == pytest.approx(float(np.sum(np.sqrt((seg**2).sum(axis=1)))), rel=1e-13)
    # the polyline of chords of an arc of length 1 swept by 1.3 rad: (n - 1) 2 r sin(1.3 / (2 (n - 1)))
    r, m = 1.0 / 1.3, 16
    assert rod.rest_length() == pytest.approx(m * 2 * r * np.sin(1.3 / (2 * m)), rel=1e-12)
    assert rod.rest_length() == pytest.approx(
        float(np.sum(np.linalg.norm(np.diff(c, axis=0), axis=1)))
    )


@pytest.mark.parametrize("theta", [0.3, -1.2, 2.8])
@pytest.mark.parametrize("grip", ["two ends", "pose pairs", "interior", "ring"])
def test_rigid_motion_of_the_grip_moves_the_rest_shape_rigidly(theta, grip):
    closed = grip == "ring"
    n = 16
    c = ring_points(n, 0.4, 0.25, 9, (0.0, 0.0)) if closed else curved_rest("polyline", n)
    held = {
        "two ends": [0, n - 1],
        "pose pairs": [0, 1, n - 2, n - 1],
        "interior": [3, 9],
        "ring": [0, 5, 11],
    }[grip]
    t = np.array([0.35, -0.2])
    o = np.array([0.1, 0.05])
    expected = rigidly(c, theta, t, about=o)
    rod = asap.ARAPRod(c, held, closed=closed)
    q = rod.equilibrium(expected[held])
    assert rod.converged
    np.testing.assert_allclose(q, expected, atol=1e-10)
    np.testing.assert_allclose(rod.scales(), 1.0, atol=1e-10)
    assert abs(rod.energy()) < 1e-14
    assert rod.length() == pytest.approx(rod.rest_length(), rel=1e-10)


# --------------------------------------------------------------------------
# warm start along a control sequence
# --------------------------------------------------------------------------


def test_warm_started_steps_converge_in_few_iterations():
    n = 30
    c = asap.straight_rod(n, 1.0)
    rod = asap.ARAPRod(c, [0, n - 1])
    p = c[[0, n - 1]].copy()
    dt = 0.05
    iters, free = [], free_of(n, [0, n - 1])
    for k in range(120):
        # gripper velocities of about 0.1 m/s: first the ends approach (the rod bends), then they wander
        v = np.array(
            [[0.08, 0.03 * np.sin(k / 9)], [-0.08 + 0.1 * np.cos(k / 13), 0.06 * np.sin(k / 7)]]
        )
        p = p + dt * v
        q = rod.equilibrium(p)
        assert rod.converged
        assert np.abs(asap.arap_gradient(q, c)[free]).max() <= rod.tol
        iters.append(rod.iterations)
    assert np.mean(iters) <= 5
    # the ends came closer than the rod is long: it is bent, not squeezed
    assert np.linalg.norm(p[1] - p[0]) < 0.9
    assert rod.length() == pytest.approx(1.0, abs=0.01)


def test_reset_returns_to_rest_and_repeats_the_cold_solve():
    c = curved_rest("arc", 12)
    rng = np.random.default_rng(3)
    held, pos = grip_case("two ends", c, rng)
    rod = asap.ARAPRod(c, held)
    q1 = rod.equilibrium(pos)
    rod.equilibrium(pos + 0.05)
    rod.reset()
    np.testing.assert_array_equal(rod.shape, c)
    np.testing.assert_allclose(rod.equilibrium(pos), q1, atol=1e-12)


# --------------------------------------------------------------------------
# buckling: a saddle in exact symmetry
# --------------------------------------------------------------------------


def test_axially_compressed_straight_rod_buckles():
    n, L, gap = 21, 1.0, 0.9
    c = asap.straight_rod(n, L)
    ends = np.array([[0.05, 0.0], [0.05 + gap, 0.0]])  # pushed together exactly along the axis
    free = free_of(n, [0, n - 1])
    # the straight compressed rod (the energy minimised along the axis) is an equilibrium:
    # by symmetry no force pushes it sideways ...
    straight = minimise_on_axis(c, ends)
    assert np.abs(asap.arap_gradient(straight, c)[free]).max() < 1e-8
    # ... but a saddle: its Hessian has a negative eigenvalue
    assert np.linalg.eigvalsh(fd_hessian(straight, c, free)).min() < 0
    rod = asap.ARAPRod(c, [0, n - 1])
    q = rod.equilibrium(ends)
    assert rod.converged and rod.buckled
    assert np.abs(asap.arap_gradient(q, c)[free]).max() <= rod.tol
    assert np.linalg.eigvalsh(fd_hessian(q, c, free)).min() > 0  # now a minimum
    assert rod.energy() < asap.arap_energy(straight, c)
    assert rod.length() == pytest.approx(L, abs=0.005)
    # first buckling mode of an inextensible pinned rod, y = a sin(pi x / gap):
    # length = gap (1 + (pi a / (2 gap))^2) = L  =>  a = (2 gap / pi) sqrt(L / gap - 1)
    a = 2 * gap / np.pi * np.sqrt(L / gap - 1.0)
    mid = q[n // 2, 1]
    assert abs(mid) == pytest.approx(a, rel=0.05)
    np.testing.assert_allclose(q[:, 1], q[::-1, 1], atol=1e-6)  # symmetric mode
    # deterministic: a fresh plant gives the identical shape
    np.testing.assert_array_equal(asap.ARAPRod(c, [0, n - 1]).equilibrium(ends), q)


def test_clamped_rod_compressed_along_its_axis_buckles():
    n = 20
    c = asap.straight_rod(n, 1.0)
    held = [0, 1, n - 2, n - 1]
    pos = c[held] + [[0.04, 0.0], [0.04, 0.0], [-0.04, 0.0], [-0.04, 0.0]]
    rod = asap.ARAPRod(c, held)
    q = rod.equilibrium(pos)
    free = free_of(n, held)
    assert rod.converged and rod.buckled
    assert abs(q[n // 2, 1]) > 0.05
    assert np.linalg.eigvalsh(fd_hessian(q, c, free)).min() > 0
    np.testing.assert_array_equal(asap.ARAPRod(c, held).equilibrium(pos), q)


def test_released_buckled_rod_straightens():
    n = 21
    c = asap.straight_rod(n, 1.0)
    rod = asap.ARAPRod(c, [0, n - 1])
    rod.equilibrium([[0.0, 0.0], [0.85, 0.0]])
    q = rod.equilibrium(c[[0, n - 1]])
    assert rod.converged and not rod.buckled
    np.testing.assert_allclose(q, c, atol=1e-8)


# --------------------------------------------------------------------------
# rings and anchored nodes
# --------------------------------------------------------------------------


@pytest.mark.parametrize("n", [10, 16])
def test_ring_equilibrium_is_a_minimiser(n):
    c = ring_points(n, 0.3, 0.2, n, (0.2, 0.1))
    rng = np.random.default_rng(n)
    held = [0, n // 3, (2 * n) // 3]
    pos = c[held] + rng.normal(0.0, 0.03, (3, 2))
    rod = asap.ARAPRod(c, held, closed=True)
    q = rod.equilibrium(pos)
    assert rod.converged
    free = free_of(n, held)
    assert np.abs(asap.arap_gradient(q, c, True)[free]).max() <= rod.tol
    q_ref = minimise_arap(
        c, held, pos, closed=True, x0=asap.ASAPRod(c, held, closed=True).equilibrium(pos)
    )
    assert rod.energy() <= asap.arap_energy(q_ref, c, True) + 1e-13
    np.testing.assert_allclose(q, q_ref, atol=1e-6)
    assert np.linalg.eigvalsh(fd_hessian(q, c, free, closed=True)).min() > 0
    # the ring's length includes the closing segment
    closing = np.linalg.norm(q[0] - q[-1])
    assert rod.length() == pytest.approx(asap.rod_length(q[:], False) + closing, rel=1e-13)


def test_anchored_nodes_stay_and_the_rest_follows_the_gripper():
    n = 18
    c = asap.straight_rod(n, 0.9, angle=0.3)
    anchored = [0, 1]
    held = [n - 2, n - 1] + anchored  # a pose gripper at one end, the other end clamped
    rod = asap.ARAPRod(c, held)
    pair = c[[n - 2, n - 1]]
    for k in range(1, 11):
        pos = np.vstack([rigidly(pair, 0.06 * k, [-0.01 * k, 0.015 * k]), c[anchored]])
        q = rod.equilibrium(pos)
        assert rod.converged
        np.testing.assert_array_equal(q[anchored], c[anchored])
        np.testing.assert_array_equal(q[[n - 2, n - 1]], pos[:2])
    free = free_of(n, held)
    q_ref = minimise_arap(c, held, pos, x0=q)
    np.testing.assert_allclose(q, q_ref, atol=1e-6)
    assert np.linalg.eigvalsh(fd_hessian(q, c, free)).min() > 0
    np.testing.assert_array_equal(rod.constrained, held)
    np.testing.assert_array_equal(rod.free, free)


# --------------------------------------------------------------------------
# bad inputs
# --------------------------------------------------------------------------


def test_bad_inputs_raise_value_error():
    n = 10
    c = asap.straight_rod(n, 1.0)
    with pytest.raises(ValueError, match="pin"):
        asap.ARAPRod(c, [4])  # one node leaves rotations and scalings free
    with pytest.raises(ValueError):
        asap.ARAPRod(c, [])
    with pytest.raises(ValueError):
        asap.ARAPRod(c, [0, n])  # out of range
    with pytest.raises(ValueError):
        asap.ARAPRod(c, [0, 0])  # repeated
    with pytest.raises(ValueError):
        asap.ARAPRod(np.vstack([c[:3], c[2:]]), [0, n - 1])  # zero-length rest segment
    rod = asap.ARAPRod(c, [0, n - 1])
    good = c[[0, n - 1]] + 0.01
    bad = [
        c[[0, 1, n - 1]],  # three points for two nodes
        c[[0]],
        np.zeros((2, 3)),
        np.zeros((2, 2, 1)),
        np.array([[0.0, np.nan], [1.0, 0.0]]),
        np.array([[0.0, 0.0], [np.inf, 0.0]]),
        "not points",
    ]
    for p in bad:
        with pytest.raises(ValueError):
            rod.equilibrium(p)
    np.testing.assert_array_equal(rod.shape, c)  # a rejected call leaves the plant untouched
    rod.equilibrium(good.ravel())  # the flat stacking [x1, y1, x2, y2] is accepted
    np.testing.assert_array_equal(rod.shape[[0, n - 1]], good)
    with pytest.raises(ValueError):
        rod.energy(np.zeros((n - 1, 2)))


# --------------------------------------------------------------------------
# ASAP against ARAP (Sect. IV)
# --------------------------------------------------------------------------


def test_small_deformations_asap_and_arap_equilibria_agree_to_second_order():
    """A straight rod held at both ends, its middle node pushed sideways by d:
    the two equilibria differ by O(d^2) while the displacement is O(d)."""
    n = 21
    c = asap.straight_rod(n, 1.0)
    held = [0, n // 2, n - 1]
    diffs = []
    for d in (0.02, 0.01, 0.005):
        pos = c[held].copy()
        pos[1, 1] += d
        qa = asap.ASAPRod(c, held).equilibrium(pos)
        qr = asap.ARAPRod(c, held).equilibrium(pos)
        diffs.append(np.abs(qa - qr).max())
        assert diffs[-1] < 0.01 * d  # relative to the imposed displacement
    ratios = np.array(diffs[:-1]) / np.array(diffs[1:])
    assert np.all((ratios > 3.0) & (ratios < 5.5))  # halving d divides the gap by about 4


def test_asap_rod_shrinks_where_the_arap_rod_keeps_its_length():
    n = 21
    c = asap.straight_rod(n, 1.0)
    # two grippers bend the straight rod into a half circle of its own length
    target = arc_points(n, 1.0, np.pi, 0.0, (0.0, 0.0))
    held = [0, 1, n - 2, n - 1]
    qa = asap.ASAPRod(c, held).equilibrium(target[held])
    rod = asap.ARAPRod(c, held)
    qr = rod.equilibrium(target[held])
    assert rod.converged
    La, Lr = asap.rod_length(qa), rod.length()
    assert La < 0.95  # ASAP: similar triads may shrink (s_k < 1)
    assert Lr == pytest.approx(1.0, abs=0.002)  # ARAP: rotations keep the triads' size
    assert asap.triad_scales(qa, c).min() < 0.9
    assert rod.scales().min() > 0.995
    np.testing.assert_allclose(qr, target, atol=0.002)  # ARAP reproduces the half circle
    # pushing the ends together: the ASAP rod is the similarity through them (closed form) and
    # its length is the end distance; the ARAP rod buckles and keeps its length
    ends = np.array([[0.0, 0.0], [0.8, 0.0]])
    J = ref_similarity_map(c, 0, n - 1)
    q_sim = (J @ ends.ravel()).reshape(-1, 2)
    np.testing.assert_allclose(asap.ASAPRod(c, [0, n - 1]).equilibrium(ends), q_sim, atol=1e-10)
    assert asap.rod_length(q_sim) == pytest.approx(0.8, rel=1e-12)
    rod = asap.ARAPRod(c, [0, n - 1])
    rod.equilibrium(ends)
    assert rod.buckled
    assert rod.length() == pytest.approx(1.0, abs=0.005)
