"""The planar elastic rod plant (:class:`asap.elastic.ElasticRod`) against beam theory.

Before the elastic rod is used to judge controllers, its mechanics are checked
against results that owe nothing to the code: Euler-Bernoulli cantilevers
(tip load and self weight), uniform stretching, stress-free curved rest
shapes and rigid motions, the elastica of a buckled column (complete elliptic
integrals), and finite differences of its energy, gradient, Hessian and
equilibrium.

A note on the discrete clamp: a clamp is two held nodes (0, 1). The bending
energy of node i covers the half edges on either side of it, so the first
bending hinge (node 1) starts half an edge from node 0 and the rod behaves
as a cantilever clamped at x = h/2, of length ``L - h/2``. Against the
nominal length L the error is therefore first order in h (the tip deflection
is low by ``3h/(2L)``, the self-weight deflection by ``2h/L``); against
``L - h/2`` it is second order. Both statements are tested.

Three former limitations of the Newton solver are tested as removed: a small
load on a fine rod is not ignored, a saddle reached in one Newton step is
examined, and the negative-curvature threshold does not hide the buckling of
a stiff column just above its critical load.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.special import ellipe, ellipk

from asap import ARAPRod, ElasticRod, straight_rod

L, EI = 1.0, 1.0
EA_STIFF = 1e6  # nearly inextensible: EA L^2 / EI = 1e6


def arc(n: int, turn: float, length: float = 1.0) -> np.ndarray:
    t = np.linspace(0.0, turn, n)
    r = length / turn
    return np.c_[r * np.sin(t), r * (1.0 - np.cos(t))]


def rot(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def cantilever_tip_load(n: int, P: float):
    """Straight cantilever clamped at nodes (0, 1), a downward force P at the free end."""
    c = straight_rod(n, L)
    f = np.zeros((n, 2))
    f[-1, 1] = -P
    rod = ElasticRod(c, [0, 1], EA=EA_STIFF, EI=EI, forces=f)
    q = rod.equilibrium(c[[0, 1]])
    assert rod.converged
    return c, q


def cantilever_weight(n: int, w: float):
    c = straight_rod(n, L)
    rod = ElasticRod(c, [0, 1], EA=EA_STIFF, EI=EI, weight=w)
    q = rod.equilibrium(c[[0, 1]])
    assert rod.converged
    return c, q


def dense_reduced_hessian(rod: ElasticRod, q: np.ndarray, clamp: bool = False) -> np.ndarray:
    """The free-coordinate Hessian the Newton solver factorises, unpacked from banded storage
    and converted from the plant's relative units to the caller's (N/m)."""
    *_, aux = rod._energy_grad(rod._state(q))
    H = rod._hessian(aux, clamp)
    asm = rod._asm
    nf, bw = asm.nf, asm.bw
    out = np.zeros((nf, nf))
    for j in range(nf):
        for i in range(max(0, j - bw), j + 1):
            out[i, j] = out[j, i] = H[bw + i - j, j]
    return out * rod._eunit / rod._unit**2


# --------------------------------------------------------------------------
# small-deflection cantilevers
# --------------------------------------------------------------------------

SIZES = (26, 51, 101, 201)  # h = 1/25, 1/50, 1/100, 1/200: h halves each time


def test_cantilever_tip_load_converges_to_beam_theory():
    P = 3e-3  # tip deflection P L^3 / (3 EI) = 1 mm: small deflection
    exact = P * L**3 / (3 * EI)
    err = []
    for n in SIZES:
        _, q = cantilever_tip_load(n, P)
        err.append(-q[-1, 1] / exact - 1.0)
    err = np.array(err)
    # first order in h: the error halves when h halves
    ratios = err[:-1] / err[1:]
    assert np.all((ratios > 1.8) & (ratios < 2.2)), ratios
    assert abs(err[-1]) < 0.01, err
    # the leading error is the clamp's half edge: 3h/2 (relative)
    h = L / (np.array(SIZES) - 1)
    assert np.allclose(err, -1.5 * h / L, rtol=0.05), (err, -1.5 * h)


def test_cantilever_tip_load_second_order_with_effective_clamp():
    """Against a cantilever of length L - h/2 (clamped mid-way along the clamped edge)
    the tip deflection, the tip slope and the whole deflection curve converge as h^2."""
    P = 3e-3
    dev = []
    for n in SIZES:
        c, q = cantilever_tip_load(n, P)
        h = L / (n - 1)
        Le = L - h / 2
        tip = -q[-1, 1]
        slope = -(q[-1, 1] - q[-2, 1]) / (q[-1, 0] - q[-2, 0])  # slope of the last edge
        x = c[:, 0] - h / 2  # distance from the effective clamp
        curve = P * x**2 * (3 * Le - x) / (6 * EI)  # w(x) = P x^2 (3L - x) / (6 EI)
        # the last edge's slope is the beam slope at its midpoint, x = Le - h/2
        xm = Le - h / 2
        slope_exact = P * xm * (2 * Le - xm) / (2 * EI)
        dev.append(
            (
                abs(tip / (P * Le**3 / (3 * EI)) - 1),
                abs(slope / slope_exact - 1),
                np.abs(-q[1:, 1] - curve[1:]).max() / (P * Le**3 / (3 * EI)),
            )
        )
    dev = np.array(dev)
    ratios = dev[:-1, [0, 2]] / dev[1:, [0, 2]]
    assert np.all(ratios > 3.3), ratios  # tip and curve: second order, about 4 per halving of h
    assert np.all(dev[-1] < 2e-5), dev[-1]
    # the slope of the last edge matches the beam slope at the edge's midpoint,
    # w'(L_e - h/2), far better than second order: within 1e-6 at every n (the
    # O(h^2) errors of the deflection at its two nodes cancel)
    assert np.all(dev[:, 1] < 1e-6), dev[:, 1]
    # the nominal closed forms of the brief, at n = 201: tip slope P L^2/(2 EI) and the
    # deflection curve w(x) = P x^2 (3L - x)/(6 EI), within 1 % of the tip deflection
    c, q = cantilever_tip_load(201, P)
    tip_slope = -(q[-1, 1] - q[-2, 1]) / (q[-1, 0] - q[-2, 0])
    assert abs(tip_slope / (P * L**2 / (2 * EI)) - 1) < 0.01
    x = c[:, 0]
    w = P * x**2 * (3 * L - x) / (6 * EI)
    assert np.abs(-q[:, 1] - w).max() < 0.01 * P * L**3 / (3 * EI)


def test_cantilever_under_its_own_weight():
    w = 3e-3  # N/m; tip deflection w L^4 / (8 EI) = 0.375 mm
    exact = w * L**4 / (8 * EI)
    err = []
    for n in SIZES:
        _, q = cantilever_weight(n, w)
        err.append(-q[-1, 1] / exact - 1.0)
    err = np.array(err)
    ratios = err[:-1] / err[1:]
    assert np.all((ratios > 1.8) & (ratios < 2.2)), ratios
    assert abs(err[-1]) < 0.01, err
    # Richardson extrapolation of the two finest grids removes the first-order term
    extrapolated = 2 * err[-1] - err[-2]
    assert abs(extrapolated) < 1e-4, extrapolated
    # and against a cantilever of length L - h/2 the error is second order
    dev = []
    for n in SIZES:
        h = L / (n - 1)
        _, q = cantilever_weight(n, w)
        dev.append(abs(-q[-1, 1] / (w * (L - h / 2) ** 4 / (8 * EI)) - 1))
    assert np.all(np.array(dev[:-1]) / np.array(dev[1:]) > 3.3), dev


def test_small_loads_on_fine_rods_are_not_ignored():
    w = 3e-3
    _, q = cantilever_weight(401, w)
    assert -q[-1, 1] > 0.5 * w * L**4 / (8 * EI)


# --------------------------------------------------------------------------
# stretching, stress-free rest shapes, rigid motions
# --------------------------------------------------------------------------


@pytest.mark.parametrize("angle", [0.0, 0.7])
def test_pure_stretching_axial_force(angle):
    n, EA, d = 21, 1e4, 1e-3
    c = straight_rod(n, L, angle=angle, origin=(0.3, -0.2))
    axis = np.array([np.cos(angle), np.sin(angle)])
    rod = ElasticRod(c, [0, n - 1], EA=EA, EI=EI)
    p = c[[0, n - 1]] + np.array([-d / 2 * axis, d / 2 * axis])  # ends pulled apart by d
    q = rod.equilibrium(p)
    assert rod.converged and not rod.buckled
    N = EA * d / L
    g = rod.gradient()
    # the reaction the grippers must apply is the axial force N, along the axis
    assert np.allclose(g[-1], N * axis, rtol=1e-8, atol=1e-9 * N)
    assert np.allclose(g[0], -N * axis, rtol=1e-8, atol=1e-9 * N)
    assert np.abs(g[1:-1]).max() <= rod.tol
    # no bending: every node stays on the line, uniformly stretched
    off = (q - p[0]) @ np.array([-axis[1], axis[0]])
    assert np.abs(off).max() < 1e-12
    s = (q - p[0]) @ axis
    assert np.allclose(s, np.linspace(0.0, L + d, n), atol=1e-12)
    assert rod.energy() == pytest.approx(0.5 * EA * d**2 / L, rel=1e-8)


@pytest.mark.parametrize("closed", [False, True])
def test_curved_rest_shape_is_stress_free_and_moves_rigidly(closed):
    n = 30
    if closed:  # a ring: a circle, clamped at one place
        t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        c = 0.16 * np.c_[np.cos(t), np.sin(t)] + [0.1, 0.2]
        cons = [0, 1]
    else:  # an arc of 1.5 rad, clamped at both ends
        c = arc(n, 1.5)
        cons = [0, 1, n - 2, n - 1]
    rod = ElasticRod(c, cons, closed=closed, EA=1e4, EI=EI, weight=0.0)
    assert rod.energy(c) == pytest.approx(0.0, abs=1e-20)
    assert np.abs(rod.gradient(c)).max() < 1e-9
    q = rod.equilibrium(c[cons])
    assert np.abs(q - c).max() < 1e-12
    # a rigid motion of all constrained nodes: the rigidly moved rest shape
    R, t0 = rot(0.7), np.array([0.25, -0.4])
    moved = c @ R.T + t0
    q = rod.equilibrium(moved[cons])
    assert rod.converged
    assert np.abs(q - moved).max() < 1e-9
    assert rod.energy() < 1e-16


@pytest.mark.parametrize("turn", [1.0, -1.5])
def test_curved_cantilever_matches_castigliano(turn):
    """A cantilever whose rest shape is an arc (so its rest curvature is not zero), a
    vertical tip load P: by Castigliano's theorem (bending only, small deflection) the
    vertical tip deflection is (P / EI) * integral of (x_tip - x(s))^2 ds over the rod.
    A curved beam's response has a first-order geometric nonlinearity (loads +P and
    -P differ), so the linear part (d(P) - d(-P)) / 2 is compared; the clamp is at
    s = h/2 as for the straight rod. Second-order convergence."""
    P = 3e-3
    r = L / turn
    dev = []
    for n in (51, 101, 201):
        h = L / (n - 1)
        x = lambda s: r * np.sin(s / r)
        exact = P / EI * quad(lambda s: (x(L) - x(s)) ** 2, h / 2, L, epsabs=1e-14)[0]
        c = arc(n, turn)
        tips = []
        for sgn in (1.0, -1.0):
            f = np.zeros((n, 2))
            f[-1, 1] = -sgn * P
            rod = ElasticRod(c, [0, 1], EA=EA_STIFF, EI=EI, forces=f)
            tips.append(rod.equilibrium(c[[0, 1]])[-1, 1] - c[-1, 1])
            assert rod.converged
        dev.append(abs(-(tips[0] - tips[1]) / 2 / exact - 1))
    assert dev[0] / dev[1] > 3.3 and dev[1] / dev[2] > 3.3, dev
    assert dev[-1] < 3e-5, dev


# --------------------------------------------------------------------------
# derivatives by finite differences
# --------------------------------------------------------------------------


def _random_rod(closed: bool, seed: int):
    rng = np.random.default_rng(seed)
    n = 9
    if closed:
        t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        c = 0.3 * np.c_[np.cos(t), np.sin(t)]
    else:
        c = arc(n, 1.2)
    c = c + rng.normal(0.0, 0.01, c.shape)
    f = rng.normal(0.0, 0.3, (n, 2))
    rod = ElasticRod(c, [0, 1], closed=closed, EA=50.0, EI=0.7, weight=0.4, forces=f)
    q = c + rng.normal(0.0, 0.03, c.shape)
    return rod, q


@pytest.mark.parametrize("closed", [False, True])
def test_gradient_matches_finite_differences_of_the_energy(closed):
    rod, q = _random_rod(closed, 3)
    g = rod.gradient(q).ravel()
    x = q.ravel()
    eps = 1e-6
    fd = np.array(
        [
            (rod.energy((x + eps * e).reshape(-1, 2)) - rod.energy((x - eps * e).reshape(-1, 2)))
            / (2 * eps)
            for e in np.eye(x.size)
        ]
    )
    assert np.allclose(g, fd, rtol=1e-6, atol=1e-7 * np.abs(g).max())


@pytest.mark.parametrize("closed", [False, True])
def test_hessian_matches_finite_differences_of_the_gradient(closed):
    rod, q = _random_rod(closed, 4)
    H = dense_reduced_hessian(rod, q)
    fdof = rod._fdof
    x = q.ravel()
    eps = 1e-6
    cols = []
    for j in fdof:
        e = np.zeros_like(x)
        e[j] = eps
        gp = rod.gradient((x + e).reshape(-1, 2)).ravel()[fdof]
        gm = rod.gradient((x - e).reshape(-1, 2)).ravel()[fdof]
        cols.append((gp - gm) / (2 * eps))
    Hfd = np.array(cols).T
    assert np.allclose(H, Hfd, rtol=1e-5, atol=1e-6 * np.abs(Hfd).max())
    # the fallback Hessian (used where the exact one is indefinite) is positive semidefinite
    Hc = dense_reduced_hessian(rod, q, clamp=True)
    assert np.allclose(Hc, Hc.T)
    assert np.linalg.eigvalsh(Hc).min() >= -1e-10 * np.abs(Hc).max()


def test_equilibrium_jacobian_matches_finite_differences():
    n = 12
    c = arc(n, 1.0)
    cons = [0, 1, n - 1]  # a clamp and a position gripper
    rod = ElasticRod(c, cons, EA=1e3, EI=EI, weight=0.5)
    p0 = c[cons] + np.array([[0.0, 0.0], [0.0, 0.0], [-0.15, 0.1]])
    rod.equilibrium(p0)
    assert rod.converged
    saved = rod.shape.copy()
    J = rod.equilibrium_jacobian()
    assert J.shape == (2 * n, 2 * len(cons))
    eps = 1e-6
    flat = p0.ravel()
    cols = []
    for j in range(flat.size):
        out = []
        for sgn in (1.0, -1.0):
            st = flat.copy()
            st[j] += sgn * eps
            rod.shape = saved.copy()  # same warm start for every solve
            out.append(rod.equilibrium(st.reshape(-1, 2)).ravel())
        cols.append((out[0] - out[1]) / (2 * eps))
    Jfd = np.array(cols).T
    assert np.allclose(J, Jfd, rtol=1e-5, atol=1e-6 * np.abs(J).max())
    # the constrained rows are the identity
    assert np.allclose(J[np.r_[0:4, 2 * (n - 1) : 2 * n]], np.eye(6))


# --------------------------------------------------------------------------
# buckling
# --------------------------------------------------------------------------


def elastica_pinned_midspan(shortening: float) -> float:
    """Midspan deflection / L of a pinned-pinned elastica whose ends are brought
    together by ``shortening`` L: chord / L = 2E(k)/K(k) - 1, deflection = 2k/lambda,
    lambda = sqrt(P/EI) = 2 K(k)/L, with m = k^2 (Timoshenko & Gere, Sect. 2.7)."""
    m = brentq(lambda m: 2 * ellipe(m) / ellipk(m) - 1 - (1 - shortening), 1e-14, 0.999)
    return 2 * np.sqrt(m) / (2 * ellipk(m))


@pytest.mark.parametrize("shortening", [0.05, 0.2])
def test_axial_compression_buckles_into_the_elastica(shortening):
    n = 41
    c = straight_rod(n, L)
    rod = ElasticRod(c, [0, n - 1], EA=EA_STIFF, EI=EI)
    p = np.array([[0.0, 0.0], [L * (1 - shortening), 0.0]])
    q = rod.equilibrium(p)  # exactly along the axis: the straight shape is a saddle
    assert rod.converged and rod.buckled
    assert abs(rod.length() / L - 1) < 1e-3  # nearly inextensible
    mid = abs(q[n // 2, 1])
    exact = elastica_pinned_midspan(shortening) * L
    assert mid == pytest.approx(exact, rel=2e-3), (mid, exact)
    # the paper's ARAP rod buckles into nearly the same shape
    arap = ARAPRod(c, [0, n - 1])
    qa = arap.equilibrium(p)
    assert arap.buckled
    if np.sign(qa[n // 2, 1]) != np.sign(q[n // 2, 1]):
        qa[:, 1] *= -1  # the two solvers may buckle to opposite sides
    diff = np.abs(qa - q).max()
    print(
        f"shortening {shortening}: max |q_elastic - q_ARAP| = {diff * 1e3:.3f} mm, midspan {mid:.4f} m"
    )
    assert diff < 2e-3 * L


def test_escape_side_does_not_hang_on_round_off():
    # the sign of the escape direction (the side the rod buckles to): its largest entry
    # positive, the first of those within 1e-6 of the largest magnitude, so a mode whose
    # largest entries tie with opposite signs (an antisymmetric mode) gets the same sign
    # whichever of them round-off makes a hair larger
    from asap.plants._newton import fix_sign

    v = np.array([0.1, -0.5, 0.3, 0.5, -0.2])
    for eps in (0.0, 1e-12, -1e-12):
        w = v.copy()
        w[3] += eps
        assert fix_sign(w)[1] == pytest.approx(0.5)  # entry 1 comes first
        assert fix_sign(-w)[1] == pytest.approx(0.5)
    u = np.array([0.2, -0.9, 0.4])
    assert np.array_equal(fix_sign(u), -u) and np.array_equal(
        fix_sign(-u), -u
    )  # no tie: largest positive
    assert np.array_equal(
        fix_sign(np.array([0.3, 0.6, -0.5999])), [0.3, 0.6, -0.5999]
    )  # 2e-4 apart: no tie


EA_COLUMN = 1e4


def column(n: int, P: float):
    c = straight_rod(n, L)
    f = np.zeros((n, 2))
    f[-1, 0] = -P  # a compressive force along the axis at the free end
    return c, ElasticRod(c, [0, 1], EA=EA_COLUMN, EI=EI, forces=f)


def euler_load(n: int) -> float:
    Le = L - 0.5 * L / (n - 1)  # effective length of the discrete clamp
    return np.pi**2 * EI / (4 * Le**2)


def elastica_cantilever_tip(P: float, Le: float) -> float:
    """Lateral tip deflection of a clamped-free elastica under an axial end load P:
    K(k) = Le sqrt(P/EI), deflection 2k / sqrt(P/EI) (Timoshenko & Gere, Sect. 2.7)."""
    lam = np.sqrt(P / EI)
    m = brentq(lambda m: ellipk(m) - Le * lam, 0.0, 1 - 1e-12)
    return 2 * np.sqrt(m) / lam


def test_euler_column_below_and_above_the_critical_load():
    n = 41
    Pcr = euler_load(n)
    Le = L - 0.5 * L / (n - 1)
    for fac in (0.9, 1.2):
        c, rod = column(n, fac * Pcr)
        imperfect = c.copy()
        imperfect[:, 1] = 1e-3 * (1 - np.cos(np.pi * c[:, 0] / (2 * L)))
        rod.shape = imperfect
        q = rod.equilibrium(c[[0, 1]])
        assert rod.converged
        if fac < 1:  # stable: the imperfection dies out
            assert abs(q[-1, 1]) < 1e-7
        else:  # unstable: the column settles on the post-buckled elastica
            assert abs(q[-1, 1]) == pytest.approx(elastica_cantilever_tip(fac * Pcr, Le), rel=3e-3)
        assert abs(rod.length() / L - 1) < 1e-3


def test_perfect_column_buckles_within_two_solves():
    """Starting from the perfectly straight rod, a solve that starts at the straight
    (saddle) equilibrium detects the negative curvature and buckles."""
    n = 41
    P = 1.2 * euler_load(n)
    c, rod = column(n, P)
    rod.equilibrium(c[[0, 1]])
    first = rod.buckled
    q = rod.equilibrium(c[[0, 1]])
    assert rod.converged and (first or rod.buckled)
    assert abs(q[-1, 1]) == pytest.approx(
        elastica_cantilever_tip(P, L - 0.5 * L / (n - 1)), rel=3e-3
    )


def test_perfect_column_buckles_in_one_solve():
    n = 41
    c, rod = column(n, 1.5 * euler_load(n))
    q = rod.equilibrium(c[[0, 1]])
    assert rod.buckled and abs(q[-1, 1]) > 0.1


def test_stiff_column_just_above_the_critical_load_buckles():
    n = 41
    c = straight_rod(n, L)
    f = np.zeros((n, 2))
    f[-1, 0] = -1.05 * euler_load(n)
    rod = ElasticRod(c, [0, 1], EA=EA_STIFF, EI=EI, forces=f)
    rod.equilibrium(c[[0, 1]])
    first = rod.buckled
    q = rod.equilibrium(c[[0, 1]])  # a second solve, from the saddle
    assert (first or rod.buckled) and abs(q[-1, 1]) > 0.1


# --------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kw",
    [
        dict(EA=0.0),
        dict(EA=-1.0),
        dict(EA=np.inf),
        dict(EI=0.0),
        dict(EI=-2.0),
        dict(EI=np.nan),
        dict(weight=np.nan),
        dict(weight=np.inf),
        dict(forces=np.zeros((9, 2))),
        dict(forces=np.zeros((10, 3))),
        dict(forces=np.full((10, 2), np.nan)),
    ],
)
def test_bad_parameters_raise(kw):
    c = straight_rod(10, L)
    with pytest.raises(ValueError):
        ElasticRod(c, [0, 1], **kw)


def test_bad_constraints_and_positions_raise():
    c = straight_rod(10, L)
    with pytest.raises(ValueError):
        ElasticRod(c, [0])  # one node cannot pin the rod
    with pytest.raises(ValueError):
        ElasticRod(c, [0, 10])  # out of range
    with pytest.raises(ValueError):
        ElasticRod(np.zeros((10, 2)), [0, 1])  # degenerate rest shape
    rod = ElasticRod(c, [0, 9])
    with pytest.raises(ValueError):
        rod.equilibrium(np.zeros((3, 2)))
    with pytest.raises(ValueError):
        rod.equilibrium([[0.0, 0.0], [np.nan, 0.0]])
    with pytest.raises(ValueError):
        ElasticRod(c[:5], [0, 1], closed=True).energy(np.zeros((4, 2)))
