"""Bad and extreme input for the plants and the servo Jacobian.

Each case here once misbehaved: a plant returned a non-finite or meaningless
shape without raising, an answer changed when the whole problem was moved or
expressed in other units, a numeric parameter was accepted or truncated
silently, the servo Jacobian built dense intermediates far larger than its
output, or long and closed rods never reached their tolerance (or solved a
dense Hessian). The tests assert the error type and that the message names
the argument or the problem, or the invariance, convergence and memory bound.
No test measures time; memory is measured with ``tracemalloc`` (deterministic
allocation sizes).
"""

from __future__ import annotations

import tracemalloc
import warnings

import numpy as np
import pytest
import scipy.linalg as la
from hypothesis import given, settings
from hypothesis import strategies as st

import asap
from asap.plants._newton import BandedAssembler, fix_sign, ring_order
from tests.conftest import arc_points, dofs, polyline_points, ring_points, rot, seeds


def peak_memory(fn, *args, **kwargs):
    """``(result, peak bytes traced while fn ran)``."""
    tracemalloc.start()
    try:
        out = fn(*args, **kwargs)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return out, peak


PLANTS = [asap.ARAPRod, asap.ElasticRod]

# --------------------------------------------------------------------------
# 1. a plant raises instead of returning garbage
# --------------------------------------------------------------------------


@pytest.mark.parametrize("plant", PLANTS)
def test_ends_held_at_one_point_give_a_finite_loop(plant):
    # the linear prediction collapses the rod to a point (zero-length edges): the plant
    # starts from its previous shape instead and closes the rod into a teardrop loop
    c = asap.straight_rod(20, 1.0)
    rod = plant(c, [0, 19])
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        q = rod.equilibrium([[0.5, 0.0], [0.5, 0.0]])
    assert rod.converged and np.all(np.isfinite(q))
    edges = np.hypot(*np.diff(q, axis=0).T)
    np.testing.assert_allclose(edges, 1.0 / 19, rtol=0.02)  # nearly inextensible
    assert np.ptp(q[:, 1]) > 0.2  # a loop, not a segment folded onto itself
    np.testing.assert_array_equal(q[[0, 19]], [[0.5, 0.0], [0.5, 0.0]])


@pytest.mark.parametrize("plant", PLANTS)
def test_positions_beyond_floating_point_reach_raise(plant):
    c = asap.straight_rod(20, 1.0)
    rod = plant(c, [0, 19])
    with pytest.raises(ValueError, match="constrained_positions.*floating point"):
        rod.equilibrium([[0.0, 0.0], [1e200, 0.0]])
    np.testing.assert_array_equal(rod.shape, c)  # the plant is left as it was
    # far, but within reach: solved (a rod stretched a million times is a valid problem)
    q = rod.equilibrium([[0.0, 0.0], [1e6, 0.0]])
    assert rod.converged and np.all(np.isfinite(q))


@pytest.mark.parametrize(
    "kw, what",
    [
        (dict(EA=1e300), "EA and EI"),
        (dict(EI=1e300), "EA and EI"),
        (dict(EA=1e-300), "EA and EI"),
        (dict(EA=1e4, EI=1e-12), "EA and EI"),
    ],
)
def test_stiffness_ratios_beyond_round_off_raise(kw, what):
    with pytest.raises(ValueError, match=what + ".*round-off"):
        asap.ElasticRod(asap.straight_rod(20, 1.0), [0, 19], **kw)


def test_consistently_huge_stiffnesses_are_fine():
    # only the ratio EA h^2 / EI matters: both 1e300 times larger is the same rod
    c = asap.straight_rod(20, 1.0)
    p = [[0.0, 0.0], [0.8, 0.3]]
    q1 = asap.ElasticRod(c, [0, 19], EA=1e4, EI=1.0).equilibrium(p)
    q2 = asap.ElasticRod(c, [0, 19], EA=1e304, EI=1e300).equilibrium(p)
    np.testing.assert_allclose(q2, q1, atol=1e-12)


@pytest.mark.parametrize("plant", PLANTS)
def test_strict_plant_raises_plant_error_and_keeps_its_shape(plant):
    c = arc_points(30, 1.0, 1.0, 0.0, (0.0, 0.0))
    p = c[[0, 29]] + [[0.1, 0.2], [-0.3, 0.1]]
    rod = plant(c, [0, 29], max_iter=1)
    with pytest.raises(asap.PlantError, match="did not reach the equilibrium.*max_iter = 1"):
        rod.equilibrium(p)
    assert not rod.converged
    np.testing.assert_array_equal(rod.shape, c)
    # non-strict: the finite iterate of lowest energy, reported as unconverged
    loose = plant(c, [0, 29], max_iter=1, strict=False)
    q = loose.equilibrium(p)
    assert not loose.converged and np.all(np.isfinite(q))
    start = asap.ASAPRod(c, [0, 29]).equilibrium(p)  # where the solve started
    assert loose.energy() < loose.energy(start)
    np.testing.assert_array_equal(loose.shape, q)
    # and the same problem with enough iterations converges (it is not an impossible one)
    assert plant(c, [0, 29]).equilibrium(p) is not None


def test_unreachable_energy_raises_value_error():
    # a load so large relative to the bending stiffness that the energy overflows
    c = asap.straight_rod(10, 1.0)
    with pytest.raises(ValueError, match="weight and forces"):
        asap.ElasticRod(c, [0, 1], weight=1e308, EI=1e-300, EA=1e-300)


def test_linear_plant_raises_on_overflow():
    c = asap.straight_rod(20, 1.0)
    rod = asap.ASAPRod(c, [5, 10])  # nodes 0..4 and 11..19 are extrapolated
    with pytest.raises(asap.PlantError, match="overflow"):
        rod.equilibrium([[-1e308, 0.0], [1e308, 0.0]])


# --------------------------------------------------------------------------
# 2. a rigid motion or a change of units changes nothing
# --------------------------------------------------------------------------

scales = st.floats(-3.0, 3.0).map(lambda e: 10.0**e)  # x 1e-3 ... x 1e3
angles = st.floats(-np.pi, np.pi)
shifts = st.tuples(st.floats(-1e4, 1e4), st.floats(-1e4, 1e4))  # in rod lengths


def similar(points, theta, lam, shift):
    return lam * (np.asarray(points, dtype=float) @ rot(theta).T) + np.asarray(shift)


def curved(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    turns = rng.uniform(-0.25, 0.25, n - 2)
    lengths = rng.uniform(0.7, 1.3, n - 1)
    lengths /= lengths.sum()  # length 1
    return polyline_points(turns, lengths, rng.uniform(-np.pi, np.pi), (0.0, 0.0))


def grip_motion(c: np.ndarray, held, seed: int) -> np.ndarray:
    """The held nodes moved by a moderate rigid motion and a smaller perturbation."""
    rng = np.random.default_rng(seed + 1)
    o = c[held].mean(axis=0)
    p = (c[held] - o) @ rot(rng.uniform(-0.5, 0.5)).T + o + rng.uniform(-0.1, 0.1, 2)
    return p + rng.normal(0.0, 0.03, p.shape)


@settings(max_examples=25)
@given(seed=seeds, theta=angles, lam=scales, shift=shifts, closed=st.booleans())
def test_servo_jacobian_is_covariant_under_similarities(seed, theta, lam, shift, closed):
    n = 12 + seed % 12
    c = ring_points(n, 0.3, 0.2, seed, (0.0, 0.0)) if closed else curved(n, seed)
    gripped, servoed = [0, n // 2, n - 1], [2, n // 3, n - 3]
    J = asap.servo_jacobian(asap.ASAPModel(c, closed=closed), gripped, servoed)
    size = float(np.ptp(c, axis=0).max())
    moved = similar(c, theta, lam, np.asarray(shift) * size * lam)
    J2 = asap.servo_jacobian(asap.ASAPModel(moved, closed=closed), gripped, servoed)
    R = rot(theta)
    Rs, Rg = np.kron(np.eye(len(servoed)), R), np.kron(np.eye(len(gripped)), R)
    np.testing.assert_allclose(J2, Rs @ J @ Rg.T, atol=1e-8 * max(1.0, np.abs(J).max()))


@settings(max_examples=25)
@given(seed=seeds, theta=angles, lam=scales, shift=shifts, pairs=st.booleans())
def test_arap_equilibrium_is_covariant_under_similarities(seed, theta, lam, shift, pairs):
    n = 15 + seed % 20
    c = curved(n, seed)
    held = [0, 1, n - 2, n - 1] if pairs else [0, n - 1]
    p = grip_motion(c, held, seed)
    rod = asap.ARAPRod(c, held)
    q = rod.equilibrium(p)
    t = np.asarray(shift) * lam  # up to 1e4 rod lengths (the rod is 1 long)
    moved = asap.ARAPRod(similar(c, theta, lam, t), held)
    q2 = moved.equilibrium(similar(p, theta, lam, t))
    assert rod.converged and moved.converged
    # the same shape, to the round-off of coordinates 1e4 rod lengths from the origin
    err = np.abs(similar(q, theta, lam, t) - q2).max() / lam
    assert err < 1e-8, err
    assert moved.energy() == pytest.approx(lam**2 * rod.energy(), rel=1e-6, abs=1e-12 * lam**2)


@settings(max_examples=20)
@given(seed=seeds, theta=angles, lam=scales, force=scales, shift=shifts)
def test_elastic_equilibrium_is_covariant_under_similarities_and_units(
    seed, theta, lam, force, shift
):
    # lengths x lam, forces x force: EA is a force, EI a force x length^2; nodal forces
    # turn with the problem
    n = 15 + seed % 20
    c = curved(n, seed)
    held = [0, 1, n - 1]
    p = grip_motion(c, held, seed)
    f = np.random.default_rng(seed + 2).normal(0.0, 2.0, (n, 2))
    rod = asap.ElasticRod(c, held, EA=3e3, EI=1.0, forces=f)
    q = rod.equilibrium(p)
    t = np.asarray(shift) * lam
    moved = asap.ElasticRod(
        similar(c, theta, lam, t),
        held,
        EA=3e3 * force,
        EI=1.0 * force * lam**2,
        forces=force * f @ rot(theta).T,
    )
    q2 = moved.equilibrium(similar(p, theta, lam, t))
    assert rod.converged and moved.converged
    err = np.abs(similar(q, theta, lam, t) - q2).max() / lam
    assert err < 1e-8, err


@settings(max_examples=15)
@given(seed=seeds, lam=scales, force=scales, shift=shifts)
def test_elastic_equilibrium_under_gravity_is_free_of_units_and_place(seed, lam, force, shift):
    # gravity acts along -y: translations and changes of units only; weight is a force
    # per length
    n = 15 + seed % 20
    c = curved(n, seed)
    held = [0, 1]  # a cantilever
    rod = asap.ElasticRod(c, held, EA=1e4, EI=1.0, weight=5.0)
    q = rod.equilibrium(c[held])
    t = np.asarray(shift) * lam
    moved = asap.ElasticRod(
        lam * c + t, held, EA=1e4 * force, EI=force * lam**2, weight=5.0 * force / lam
    )
    q2 = moved.equilibrium(lam * c[held] + t)
    assert rod.converged and moved.converged
    assert np.abs(lam * q + t - q2).max() / lam < 1e-8


def servo_run(c, rig, servoed, target, lam, steps):
    """A closed-loop run on the ARAP rod, its tolerance in the problem's units."""
    ctrl = asap.ShapeController(c, servoed, rig)
    return asap.simulate(ctrl, asap.ARAPRod(c, rig), target, dt=0.1, steps=steps, tol=1e-4 * lam)


def servo_problem(seed: int, pose: bool):
    """A curved rod of length 1, end grippers, two servoed nodes and a reachable target."""
    n = 16
    c = curved(n, seed)
    rig = asap.Rig.pose_ends(n) if pose else asap.Rig.both_ends(n)
    servoed = [5, 10]
    rng = np.random.default_rng(seed + 3)
    reach = [0.05, 0.05, 0.2] if pose else [0.05, 0.05]
    goal = rig.state(c) + rng.uniform(-1.0, 1.0, (2, rig.gripper_dof)) * reach
    return c, rig, servoed, asap.ARAPRod(c, rig).equilibrium(rig.positions(goal, c))[servoed]


@settings(max_examples=8)
@given(seed=seeds, theta=angles, lam=scales, shift=shifts)
def test_a_closed_loop_run_is_free_of_units_place_and_orientation(seed, theta, lam, shift):
    # law (11), position grippers: the moved run is the same run, step for step, and
    # succeeds exactly when the original does (a budget both may or may not meet)
    c, rig, servoed, target = servo_problem(seed, pose=False)
    rec = servo_run(c, rig, servoed, target, 1.0, 150)
    t = np.asarray(shift) * lam  # up to 1e4 rod lengths
    moved = servo_run(
        similar(c, theta, lam, t), rig, servoed, similar(target, theta, lam, t), lam, 150
    )
    assert moved.converged == rec.converged and moved.steps == rec.steps
    np.testing.assert_allclose(
        moved.error_norm / lam, rec.error_norm, atol=1e-7 * rec.error_norm[0]
    )
    np.testing.assert_allclose(
        similar(rec.shapes[-1], theta, lam, t), moved.shapes[-1], rtol=0, atol=1e-7 * lam
    )


@settings(max_examples=6)
@given(seed=seeds, theta=angles, lam=scales, shift=shifts)
def test_a_pose_gripper_run_succeeds_whatever_the_units_place_and_orientation(
    seed, theta, lam, shift
):
    # law (13), two pose grippers (6 commands, 4 features): a rigid motion gives the same
    # run step for step; a change of units gives another run (the minimum-norm J_sp^+
    # weighs m/s against rad/s), but it succeeds as the original does
    c, rig, servoed, target = servo_problem(seed, pose=True)
    rec = servo_run(c, rig, servoed, target, 1.0, 300)
    t = np.asarray(shift)
    rigid = servo_run(
        similar(c, theta, 1.0, t), rig, servoed, similar(target, theta, 1.0, t), 1.0, 300
    )
    assert rigid.converged == rec.converged and rigid.steps == rec.steps
    np.testing.assert_allclose(rigid.error_norm, rec.error_norm, atol=1e-7 * rec.error_norm[0])
    t = t * lam
    scaled = servo_run(
        similar(c, theta, lam, t), rig, servoed, similar(target, theta, lam, t), lam, 300
    )
    assert rec.converged and scaled.converged


def test_far_away_arap_rod_gives_the_same_shape():
    # the case: one problem shifted by 100 m .. 5 km (a gently curved rest, so no
    # exactly symmetric buckling decides the answer)
    c = arc_points(60, 1.0, 0.6, 0.0, (0.0, 0.0))
    p = c[[0, 59]] + [[0.15, 0.02], [-0.2, 0.05]]  # pushed together: a strongly bent rod
    q0 = asap.ARAPRod(c, [0, 59]).equilibrium(p)
    for shift in (100.0, 1e3, 2.5e3, 5e3):
        d = np.array([shift, -0.7 * shift])
        rod = asap.ARAPRod(c + d, [0, 59])
        q = rod.equilibrium(p + d) - d
        assert rod.converged
        assert np.abs(q - q0).max() < 1e-9, shift


# --------------------------------------------------------------------------
# 3. numeric parameters are checked
# --------------------------------------------------------------------------

BAD_TOL = [np.inf, -1.0, 0.0, np.nan, 1e-10 + 1j, "1e-10", True, None]
BAD_MAX_ITER = [0, -5, 2.7, 10.0, 1j, "10", True, None]
BAD_STRICT = [1, 0, "yes", None]


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("tol", BAD_TOL)
def test_bad_tol_raises(plant, tol):
    with pytest.raises(ValueError, match="tol"):
        plant(asap.straight_rod(10, 1.0), [0, 9], tol=tol)


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("max_iter", BAD_MAX_ITER)
def test_bad_max_iter_raises(plant, max_iter):
    with pytest.raises(ValueError, match="max_iter"):
        plant(asap.straight_rod(10, 1.0), [0, 9], max_iter=max_iter)


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("strict", BAD_STRICT)
def test_bad_strict_raises(plant, strict):
    with pytest.raises(ValueError, match="strict"):
        plant(asap.straight_rod(10, 1.0), [0, 9], strict=strict)


@pytest.mark.parametrize("plant", PLANTS + [asap.ASAPRod])
def test_closed_must_be_a_bool(plant):
    with pytest.raises(ValueError, match="closed"):
        plant(asap.straight_rod(10, 1.0), [0, 9], closed="no")


@pytest.mark.parametrize(
    "kw, name",
    [
        (dict(EA=1e4 + 1j), "EA"),
        (dict(EI=1j), "EI"),
        (dict(weight=2j), "weight"),
        (dict(EA="1e4"), "EA"),
        (dict(EI=np.array([1.0, 2.0])), "EI"),
        (dict(weight=True), "weight"),
        (dict(forces=np.zeros((10, 2), dtype=complex)), "forces"),
    ],
)
def test_bad_elastic_parameters_name_the_argument(kw, name):
    with pytest.raises(ValueError, match=name):
        asap.ElasticRod(asap.straight_rod(10, 1.0), [0, 9], **kw)


@pytest.mark.parametrize("plant", PLANTS)
def test_good_parameters_are_kept(plant):
    rod = plant(asap.straight_rod(10, 1.0), [0, 9], tol=1e-8, max_iter=np.int64(7), strict=False)
    assert rod.max_iter == 7 and isinstance(rod.max_iter, int) and rod.strict is False


@pytest.mark.parametrize("plant", PLANTS)
def test_a_tolerance_below_round_off_stops_at_the_round_off_floor(plant):
    # tol = 1e-300 cannot be reached: the solver recognises the round-off floor of the
    # gradient and stops there, converged, instead of running to max_iter
    c = arc_points(40, 1.0, 1.2, 0.0, (3.0, -2.0))
    rod = plant(c, [0, 39], tol=1e-300, max_iter=60)
    rod.equilibrium(c[[0, 39]] + [[0.05, 0.0], [-0.1, 0.05]])
    assert rod.converged and rod.iterations < 20
    ref = plant(c, [0, 39])
    ref.equilibrium(c[[0, 39]] + [[0.05, 0.0], [-0.1, 0.05]])
    np.testing.assert_allclose(rod.shape, ref.shape, atol=1e-9)


# --------------------------------------------------------------------------
# 4. the servo Jacobian stays O(n) in memory, or refuses up front
# --------------------------------------------------------------------------


def test_all_but_one_gripped_is_cheap_and_right():
    n = 8000
    t = np.linspace(0.0, 1.0, n)
    c = np.c_[np.sin(t), 1.0 - np.cos(t)]
    model = asap.ASAPModel(c)
    s = [n // 2]
    g = [i for i in range(n) if i != n // 2]
    J, peak = peak_memory(asap.servo_jacobian, model, g, s)
    assert J.shape == (2, 2 * (n - 1))
    assert peak < 64 * 2**20, peak  # the dense 4n x 2n_g right-hand side was 4 GB
    # no free node: eq. (9) is -A_ss^-1 A_sg exactly, the plain route is cheap here
    J_plain = asap.schur_servo_jacobian(model.A, g, s)
    np.testing.assert_allclose(J, J_plain, atol=1e-9 * np.abs(J_plain).max())
    # only the gripped neighbours that share a triad with the servoed node act on it
    acting = np.flatnonzero(np.abs(J).max(axis=0) > 0) // 2
    assert set(np.asarray(g)[acting]) <= {n // 2 - 2, n // 2 - 1, n // 2 + 1, n // 2 + 2}


@pytest.mark.parametrize("closed", [False, True])
def test_many_gripped_few_servoed_agrees_with_the_schur_route(closed):
    # more gripped than servoed coordinates (the transposed solve), with free nodes left
    n = 240
    c = ring_points(n, 0.4, 0.1, 3, (0.0, 0.0)) if closed else arc_points(n, 1.0, 1.5, 0.0, (0, 0))
    g = [i for i in range(n) if i % 4 != 1]
    s = [1, 41, 121]
    model = asap.ASAPModel(c, closed=closed)
    J = asap.servo_jacobian(model, g, s)
    J_plain = asap.schur_servo_jacobian(model.A.toarray(), g, s)
    np.testing.assert_allclose(J, J_plain, atol=1e-8 * np.abs(J_plain).max())


def test_many_servoed_stays_linear_in_memory():
    # every free node servoed: the output is 2 n_s x 4; the rest of the memory is O(n)
    peaks = {}
    for n in (5000, 20000):
        c = arc_points(n, 1.0, 1.0, 0.0, (0.0, 0.0))
        s = list(range(1, n - 1))
        J, peak = peak_memory(asap.servo_jacobian, asap.ASAPModel(c), [0, n - 1], s)
        N = asap.null_space_basis(c)
        exact = N[dofs(s)] @ np.linalg.inv(N[dofs([0, n - 1])])
        np.testing.assert_allclose(J, exact, atol=1e-7)
        peaks[n] = peak
        assert peak < 4000 * n, peak  # bytes per node
    assert peaks[20000] < 5 * peaks[5000]


def test_a_plain_matrix_with_many_servoed_nodes_is_refused_up_front():
    n = 100_000
    t = np.linspace(0.0, 1.0, n)
    A = asap.asap_matrix(np.c_[np.sin(t), 1.0 - np.cos(t)])
    servoed = list(np.linspace(1, n - 2, 1000).astype(int))
    with pytest.raises(ValueError, match=r"GiB.*asap\.ASAPModel") as info:
        peak_memory(asap.schur_servo_jacobian, A, [0, n - 1], servoed)
    assert "memory" in str(info.value)


def test_an_output_too_large_is_refused(monkeypatch):
    import asap.jacobian as jac

    monkeypatch.setattr(jac, "MAX_JACOBIAN_BYTES", 1000)
    model = asap.ASAPModel(asap.straight_rod(50, 1.0))
    with pytest.raises(ValueError, match="dense 40 x 8 array"):
        asap.servo_jacobian(model, [0, 1, 48, 49], list(range(10, 30)))


# --------------------------------------------------------------------------
# 5. long and closed rods: converged, banded, linear memory
# --------------------------------------------------------------------------


def test_ring_order_keeps_neighbours_close():
    for n in (5, 6, 101, 4000):
        order = ring_order(n)
        assert sorted(order) == list(range(n))
        rank = np.empty(n, dtype=int)
        rank[order] = np.arange(n)
        gaps = np.abs(rank - rank[(np.arange(n) + 1) % n])
        assert gaps.max() <= 2


def test_ring_hessian_is_banded_and_memory_is_linear():
    peaks = {}
    for n in (1000, 4000):
        phi = 2 * np.pi * np.arange(n) / n
        c = 0.2 * np.c_[np.cos(phi), np.sin(phi)]
        held = [0, n // 3, (2 * n) // 3]
        rod = asap.ARAPRod(c, held, closed=True)
        assert rod._asm.bw <= 12  # the dense Hessian was 2n x 2n
        p = c[held].copy()
        for _ in range(3):
            p = p + 0.004 * np.array([[1.0, 0.3], [-0.5, 0.2], [0.1, -0.4]])
            _, peak = peak_memory(rod.equilibrium, p)
            assert rod.converged
        peaks[n] = peak
        free = np.setdiff1d(np.arange(n), held)
        g = rod.gradient()[free]
        assert np.abs(g).max() <= rod.tol
    assert peaks[4000] < 2e3 * 4000  # bytes per node; the dense Hessian alone was 1.1 GB
    assert peaks[4000] < 6 * peaks[1000]  # about linear


def test_long_far_away_rod_converges():
    # n = 4000, 1 km from the origin: the warm-started steps of a control loop converge
    # (they used to run to max_iter on round-off)
    n = 4000
    c = asap.straight_rod(n, 1.0, origin=(1000.0, 500.0))
    c = asap.imperfect_rest(c, 1e-6)
    rod = asap.ARAPRod(c, [0, n - 1])
    p = c[[0, n - 1]].copy()
    for k in range(6):
        p = p + [[0.002, 0.001 * np.cos(k)], [-0.002, 0.002]]
        rod.equilibrium(p)
        assert rod.converged and rod.iterations <= 40


def test_negative_mode_matches_a_dense_eigensolver():
    rng = np.random.default_rng(5)
    nf, bw = 80, 5
    asm = BandedAssembler([np.arange(bw + 1)[None]], np.arange(bw + 1), nf)
    asm.bw = bw  # a random symmetric banded matrix with a few negative eigenvalues
    H = np.zeros((bw + 1, nf))
    H[-1] = rng.uniform(0.5, 2.0, nf)
    H[:-1] = rng.normal(0.0, 0.3, (bw, nf))
    for k in range(1, bw + 1):
        H[bw - k, :k] = 0.0  # outside the matrix
    D = np.zeros((nf, nf))
    for j in range(nf):
        for i in range(max(0, j - bw), j + 1):
            D[i, j] = D[j, i] = H[bw + i - j, j]
    w, V = np.linalg.eigh(D)
    assert w[0] < -0.1 and w[1] - w[0] > 1e-3
    lam, v = asm.negative_mode(H, -1e-9)
    assert lam == pytest.approx(w[0], rel=1e-9)
    np.testing.assert_allclose(v, fix_sign(V[:, 0]), atol=1e-8)
    np.testing.assert_allclose(asm.matvec(H, v), D @ v, atol=1e-12)
    # nothing below a threshold under the lowest eigenvalue
    assert asm.negative_mode(H, w[0] - 1e-6) is None
    assert la.eigvalsh(D + (1e-6 - w[0]) * np.eye(nf)).min() > 0
