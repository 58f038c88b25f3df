"""Tests of MuJoCo's rod as a plant (asap.plants.MujocoRod): protocol, validation, closed loop.

The validation numbers themselves are printed by scripts/validate_mujoco.py.
"""

import importlib.util
import subprocess
import sys

import numpy as np
import pytest

import asap

HAS_MUJOCO = importlib.util.find_spec("mujoco") is not None
needs_mujoco = pytest.mark.skipif(
    not HAS_MUJOCO, reason="MuJoCo is not installed (pip install asap[mujoco])"
)

N, L = 40, 0.8


def polygon_arc(n, length, phi):
    """Regular polygon of n - 1 sides of length length / (n - 1) turning phi in all."""
    l = length / (n - 1)
    ang = phi / (n - 2) * np.arange(n - 1)
    return np.vstack([[0.0, 0.0], np.cumsum(l * np.c_[np.cos(ang), np.sin(ang)], axis=0)])


def rigid(q, angle, shift):
    c, s = np.cos(angle), np.sin(angle)
    return q @ np.array([[c, -s], [s, c]]).T + np.asarray(shift)


# -- import behaviour (needs no MuJoCo) --------------------------------------------------
def test_import_asap_does_not_import_mujoco():
    code = "import sys, asap, asap.plants; assert 'mujoco' not in sys.modules, 'imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_missing_mujoco_gives_an_import_error_naming_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)  # makes "import mujoco" fail
    monkeypatch.delitem(sys.modules, "asap.plants.mujoco_rod", raising=False)
    with pytest.raises(ImportError, match=r"pip install asap\[mujoco\]"):
        asap.plants.MujocoRod  # noqa: B018


def test_plants_module_has_no_other_lazy_names():
    with pytest.raises(AttributeError, match="NoSuchRod"):
        asap.plants.NoSuchRod  # noqa: B018


# -- the plant protocol ------------------------------------------------------------------
@pytest.fixture
def clamped():
    rest = asap.straight_rod(N, L)
    rig = asap.Rig.clamped(N)
    return rest, rig, asap.plants.MujocoRod(rest, rig)


@needs_mujoco
def test_follows_the_plant_protocol(clamped):
    rest, rig, rod = clamped
    assert isinstance(rod, asap.Plant)
    assert rod.n == N and rod.closed is False
    assert rod.constrained == list(rig.constrained)
    assert not rod.rest.flags.writeable
    np.testing.assert_array_equal(rod.rest, rest)
    assert rod.length() == pytest.approx(L) and rod.rest_length() == pytest.approx(L)
    np.testing.assert_allclose(rod.scales(), 1.0)
    p = rig.positions(rig.state(rest) + [-0.05, 0.1, 0.4], rest)
    q = rod.equilibrium(p)
    assert q.shape == (N, 2) and rod.converged and rod.steps >= 1 and rod.settle_time > 0
    np.testing.assert_array_equal(q[rod.constrained], p)  # held exactly (mocap bodies)
    np.testing.assert_array_equal(rod.shape, q)
    rod.reset()
    np.testing.assert_array_equal(rod.shape, rest)


@needs_mujoco
def test_the_shape_setter_is_the_next_warm_start(clamped):
    rest, rig, rod = clamped
    p = rig.positions(rig.state(rest) + [-0.05, 0.1, 0.4], rest)
    q = rod.equilibrium(p)
    cold = rod.steps
    rod.shape = q
    again = rod.equilibrium(p)
    assert rod.steps < cold
    np.testing.assert_allclose(again, q, atol=5 * rod.tol)


@needs_mujoco
def test_a_plain_list_of_constrained_nodes_in_any_order():
    # a micrometre off straight: a perfectly straight rod pushed end to end stays on its saddle
    rest = asap.imperfect_rest(asap.straight_rod(N, L))
    rod = asap.plants.MujocoRod(rest, [N - 1, 0])
    q = rod.equilibrium([[0.75, 0.1], [0.0, 0.0]])
    np.testing.assert_array_equal(q[[N - 1, 0]], [[0.75, 0.1], [0.0, 0.0]])


@needs_mujoco
def test_the_mjcf_holds_the_stiffness_mapping(clamped):
    rest, rig, rod = clamped
    xml = rod.xml
    young = 1.0 / (np.pi * 0.005**4 / 4)
    assert f'young="{young:.17g}"' in xml
    assert 'integrator="discrete"' in xml and "<flex " in xml and "rod_twist_0" in xml
    assert xml.count("<spatial ") == N - 1 and xml.count('mocap="true"') == len(rig.constrained)
    assert rod.model.nmocap == len(rig.constrained)


@needs_mujoco
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"EI": 0.0}, "EI"),
        ({"EA": float("nan")}, "EA"),
        ({"radius": -1.0}, "radius"),
        ({"tol": 0.0}, "tol"),
        ({"max_steps": 0}, "max_steps"),
        ({"max_steps": 2.5}, "max_steps"),
        ({"regularization": -1.0}, "regularization"),
        ({"refresh_after": 0}, "refresh_after"),
        ({"keep_within": 1.5}, "keep_within"),
        ({"timestep": 1e-9}, "vertex mass"),
        ({"closed": True}, "closed"),
    ],
)
def test_bad_arguments_raise_value_errors(kwargs, match):
    closed = kwargs.pop("closed", False)
    n = 12
    rest = asap.arc_rod(n, 1.0, 2 * np.pi * (n - 1) / n) if closed else asap.straight_rod(n, 1.0)
    with pytest.raises(ValueError, match=match):
        asap.plants.MujocoRod(rest, [0, n // 2], closed, **kwargs)


@needs_mujoco
def test_bad_positions_raise_a_value_error(clamped):
    _, _, rod = clamped
    with pytest.raises(ValueError, match="constrained_positions"):
        rod.equilibrium(np.zeros((3, 2)))


# -- validation ----------------------------------------------------------------------------
@needs_mujoco
def test_equilibria_match_the_elastic_rod_for_position_grippers():
    rest = asap.imperfect_rest(asap.straight_rod(N, L), 1e-6, seed=3)
    rig = asap.Rig.both_ends(N)
    ends = rest[[0, -1]]
    for goal in ([[0.0, 0.1], [0.65, -0.1]], [[0.1, 0.05], [0.7, 0.1]]):
        mj = asap.plants.MujocoRod(rest, rig)
        el = asap.ElasticRod(rest, rig)
        worst = 0.0
        for s in np.linspace(0.1, 1.0, 10):
            p = ends + s * (np.array(goal) - ends)
            worst = max(worst, np.linalg.norm(mj.equilibrium(p) - el.equilibrium(p), axis=1).max())
        assert worst <= 1e-3
        assert np.abs(mj.shape[:, 1]).max() > 0.1  # bent (buckled), not a trivial case


@needs_mujoco
def test_equilibria_match_the_elastic_rod_for_a_pose_gripper(clamped):
    rest, rig, _ = clamped
    for d in ([0.0, 0.1, 0.3], [-0.3, 0.3, 2.0], [0.0, -0.2, -1.0]):
        mj = asap.plants.MujocoRod(rest, rig)
        el = asap.ElasticRod(rest, rig)
        worst = 0.0
        for s in np.linspace(0.1, 1.0, 10):
            p = rig.positions(rig.state(rest) + s * np.array(d), rest)
            worst = max(worst, np.linalg.norm(mj.equilibrium(p) - el.equilibrium(p), axis=1).max())
        assert worst <= 1e-3


@needs_mujoco
def test_stretching_matches_EA():
    rest = asap.straight_rod(N, L)
    for EA in (1e3, 1e4):
        mj = asap.plants.MujocoRod(rest, [0, N - 1], EA=EA)
        q = mj.equilibrium([[0.0, 0.0], [L + 1e-3, 0.0]])
        # a straight rod pulled 1 mm: uniform strain, length L + 1 mm, tension EA * 1e-3 / L
        np.testing.assert_allclose(np.diff(q[:, 0]), (L + 1e-3) / (N - 1), atol=1e-7)
        np.testing.assert_array_equal(q[:, 1], 0.0)


@needs_mujoco
@pytest.mark.parametrize("turning", [1.0, 3.0])
def test_a_curved_rest_stays_stress_free(turning):
    rest = asap.arc_rod(N, L, turning)
    held = asap.plants.MujocoRod(rest, asap.Rig.both_ends(N))
    assert np.abs(held.equilibrium(rest[[0, -1]]) - rest).max() <= 1e-12
    rig = asap.Rig.pose_ends(N)
    rod = asap.plants.MujocoRod(rest, rig)
    for angle, shift in ((0.3, (0.1, -0.05)), (-2.5, (0.0, 0.4))):
        moved = rigid(rest, angle, shift)
        rod.reset()
        q = rod.equilibrium(moved[list(rig.constrained)])
        assert np.linalg.norm(q - moved, axis=1).max() <= 1e-9


@needs_mujoco
@pytest.mark.parametrize("phi", [1.0, 4.0])
def test_a_pure_end_moment_gives_a_circular_arc(phi):
    straight = asap.straight_rod(N, L)
    rig = asap.Rig.pose_ends(N)
    rod = asap.plants.MujocoRod(straight, rig)
    for s in np.linspace(0.1, 1.0, 10):
        q = rod.equilibrium(rig.positions(rig.state(polygon_arc(N, L, s * phi)), straight))
    arc = polygon_arc(N, L, phi)
    assert np.linalg.norm(q - arc, axis=1).max() <= 1e-7
    # the arc is bent: its middle is far from the chord
    assert np.abs(arc[N // 2, 1]) > 0.05


@needs_mujoco
def test_settling_precision_follows_tol(clamped):
    rest, rig, _ = clamped
    seq = [rig.positions(rig.state(rest) + s * np.array([0.0, -0.2, -1.0]), rest) for s in (0.5, 1)]
    tight = asap.plants.MujocoRod(rest, rig, tol=1e-11, max_steps=100000)
    for p in seq:
        ref = tight.equilibrium(p)
    errors = []
    for tol in (1e-4, 1e-6, 1e-8):
        rod = asap.plants.MujocoRod(rest, rig, tol=tol, max_steps=100000)
        for p in seq:
            q = rod.equilibrium(p)
        errors.append(np.linalg.norm(q - ref, axis=1).max())
        assert errors[-1] <= 20 * tol
    assert errors[0] > errors[1] > errors[2]


@needs_mujoco
def test_an_unstable_simulation_raises_instead_of_resetting(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warning to MUJOCO_LOG.TXT here
    rest = asap.straight_rod(20, L)
    rig = asap.Rig.clamped(20)
    rod = asap.plants.MujocoRod(rest, rig, EI=1e30)
    before = rod.shape.copy()
    with pytest.raises(asap.PlantError, match="unstable"):
        rod.equilibrium(rig.positions(rig.state(rest) + [0.05, 0.1, 0.5], rest))
    assert not rod.converged
    np.testing.assert_array_equal(rod.shape, before)


@needs_mujoco
def test_an_unsettled_rod_raises_or_reports(clamped):
    rest, rig, _ = clamped
    p = rig.positions(rig.state(rest) + [-0.05, 0.1, 0.4], rest)
    with pytest.raises(asap.PlantError, match="did not settle"):
        asap.plants.MujocoRod(rest, rig, max_steps=1).equilibrium(p)
    rod = asap.plants.MujocoRod(rest, rig, max_steps=1, strict=False)
    q = rod.equilibrium(p)
    assert not rod.converged and rod.steps == 1 and rod.last_move > rod.tol
    assert np.all(np.isfinite(q))


@needs_mujoco
def test_deterministic_bit_for_bit(clamped):
    rest, rig, _ = clamped
    runs = []
    for _ in range(2):
        rod = asap.plants.MujocoRod(rest, rig)
        runs.append(
            [
                rod.equilibrium(
                    rig.positions(rig.state(rest) + s * np.array([-0.1, 0.2, 1.0]), rest)
                )
                for s in (0.3, 0.6, 1.0)
            ]
        )
    for a, b in zip(*runs):
        assert np.array_equal(a, b)


@needs_mujoco
def test_regularization_sets_the_constants_mj_setconst_would(clamped):
    import mujoco

    rest, rig, _ = clamped
    rod = asap.plants.MujocoRod(rest, rig)
    mu = np.linspace(3.0, 700.0, rod.free.size)
    rod._set_regularization(mu)
    m = rod.model
    mine = m.body_subtreemass.copy(), m.dof_M0.copy()
    mujoco.mj_setConst(m, mujoco.MjData(m))
    np.testing.assert_allclose(mine[0], m.body_subtreemass, rtol=1e-14)
    np.testing.assert_array_equal(mine[1], m.dof_M0)
    assert m.dof_M0[rod._slides].tolist() == np.repeat(mu, 2).tolist()


def taut_arc_motions(k=10):
    """Ends of an arc (turning 1.5 rad) pulled 0.1 % past its length, turning 0.3 rad."""
    rest = polygon_arc(N, L, 1.5)
    chord = np.linalg.norm(rest[-1] - rest[0])
    out = []
    for s in np.linspace(0.0, 1.0, k + 1)[1:]:
        c, a = chord + (1.001 * L - chord) * min(1.0, 2.0 * s), 0.3 * s
        out.append(np.array([[0.0, 0.0], [c * np.cos(a), c * np.sin(a)]]))
    return rest, asap.Rig.both_ends(N), out


@needs_mujoco
def test_settles_agree_with_mj_setconst_bit_for_bit(monkeypatch):
    import mujoco

    from asap.plants import mujoco_rod

    rest, rig, motions = taut_arc_motions()
    mine = asap.plants.MujocoRod(rest, rig, EA=4e5)
    shapes = [mine.equilibrium(p) for p in motions]

    def with_setconst(self, mu):
        self._model.body_mass[self._free_body] = mu * self.timestep**2
        mujoco.mj_setConst(self._model, mujoco.MjData(self._model))
        self._mu = mu.copy()

    monkeypatch.setattr(mujoco_rod.MujocoRod, "_set_regularization", with_setconst)
    theirs = asap.plants.MujocoRod(rest, rig, EA=4e5)
    for p, q in zip(motions, shapes):
        assert np.array_equal(theirs.equilibrium(p), q)


@needs_mujoco
def test_a_slow_settle_warm_starts_the_next_from_mujocos_jacobian():
    rest, rig, motions = taut_arc_motions()
    tight = asap.plants.MujocoRod(rest, rig, EA=4e5, tol=1e-12, max_steps=400000)
    refs = [tight.equilibrium(p) for p in motions]
    runs = {}
    for refresh in (None, 30):
        rod = asap.plants.MujocoRod(rest, rig, EA=4e5, refresh_after=refresh)
        steps, errors = [], []
        for p, ref in zip(motions, refs):
            q = rod.equilibrium(p)
            steps.append(rod.steps)
            errors.append(np.abs(q - ref).max())
            if refresh is not None and rod.steps > refresh:
                # the cache is MuJoCo's equilibrium Jacobian at the settled shape
                np.testing.assert_array_equal(rod._warm, rod.equilibrium_jacobian())
        runs[refresh] = steps, errors
        assert (rod._warm is None) == (refresh is None)
        rod.reset()
        assert rod._warm is None
    (cold, cold_err), (warm, warm_err) = runs[None], runs[30]
    slow = next(i for i, s in enumerate(cold) if s > 30)  # the first slow settle
    assert cold[: slow + 1] == warm[: slow + 1]  # ASAP's start until then
    assert sum(warm[slow + 1 :]) < 0.7 * sum(cold[slow + 1 :])
    assert max(warm_err) <= 1.1 * max(cold_err) and max(warm_err) < 1e-4


@needs_mujoco
def test_a_cached_jacobian_that_predicts_badly_is_dropped():
    rest, rig, motions = taut_arc_motions()
    rod = asap.plants.MujocoRod(rest, rig, EA=4e5, refresh_after=90, keep_within=1)
    cached = False
    for p in motions:
        had = rod._warm is not None
        rod.equilibrium(p)
        if had and 1 < rod.steps <= 90:
            assert rod._warm is None
            cached = True
    assert cached  # the case happened


# -- the equilibrium Jacobian ------------------------------------------------------------
@needs_mujoco
@pytest.mark.parametrize("grasp", ["ends", "clamped"])
def test_equilibrium_jacobian_is_the_derivative_of_tight_settles(grasp):
    rest = polygon_arc(N, L, 1.0)
    rig = asap.Rig.both_ends(N) if grasp == "ends" else asap.Rig.clamped(N)
    rod = asap.plants.MujocoRod(rest, rig, EA=4e5, tol=1e-12, max_steps=200000)
    move = np.array([-0.15, 0.1]) if grasp == "ends" else np.array([-0.15, 0.1, 0.8])
    p = rig.positions(rig.state(rest) + move, rest)
    q = rod.equilibrium(p)
    J = rod.equilibrium_jacobian()
    assert J.shape == (2 * N, 2 * len(rod.constrained))
    # the constrained nodes' rows are the identity, in the order of rod.constrained
    cons = np.ravel([[2 * k, 2 * k + 1] for k in rod.constrained])
    assert np.array_equal(J[cons], np.eye(2 * len(rod.constrained)))
    ref = asap.plants.fd_equilibrium_jacobian(
        rod, q, p.ravel(), lambda x: x.reshape(-1, 2), lambda s: s.ravel(), h=1e-5
    )
    assert np.abs(J - ref).max() <= 1e-4 * np.abs(ref).max()
    # no settle ran: the shape is where it was
    assert np.array_equal(rod.shape, q)


@needs_mujoco
def test_the_oracle_reads_mujocos_equilibrium_jacobian(clamped):
    rest, rig, rod = clamped
    state = rig.state(rest) + np.array([-0.1, 0.1, 0.6])
    rod.equilibrium(rig.positions(state, rest))
    servoed = [10, 25]
    ctrl = asap.make_controller("oracle", rest, servoed, rig, plant=rod)
    ctrl.observe(rod.shape, state)
    Jc = rod.equilibrium_jacobian()[np.ravel([[2 * k, 2 * k + 1] for k in servoed])]
    cols = np.ravel([[2 * k, 2 * k + 1] for k, i in enumerate(rod.constrained) if i in rig.held])
    pose = np.reshape(state, (-1, 3))
    expected = Jc[:, cols] @ asap.gripper_poses_jacobian(pose, ctrl.source.grip_lengths)
    assert np.allclose(ctrl.source.jacobian(None, state), expected, rtol=1e-12, atol=1e-12)


# -- closed loop ---------------------------------------------------------------------------
@needs_mujoco
def test_closed_loop_law_11_converges():
    rest = asap.imperfect_rest(asap.straight_rod(N, L), 1e-6, seed=1)
    rig = asap.Rig.both_ends(N)
    servoed = [13, 26]
    goal = asap.ElasticRod(rest, rig).equilibrium(
        rig.positions(rig.state(rest) + [[0.05, 0.05], [-0.1, 0.1]], rest)
    )
    ctrl = asap.make_controller("asap", rest, servoed, rig)
    rec = asap.simulate(
        ctrl,
        asap.plants.MujocoRod(rest, rig),
        goal[servoed],
        asap.LoopSettings(dt=0.1, steps=400, tol=1e-4, max_speed=0.1),
    )
    assert rec.converged and rec.residual <= 1e-4 and rec.plant_converged.all()


@needs_mujoco
def test_closed_loop_law_13_converges(clamped):
    rest, rig, _ = clamped
    servoed = [20, 30]
    goal = asap.ElasticRod(rest, rig).equilibrium(
        rig.positions(rig.state(rest) + [-0.02, 0.08, 0.2], rest)
    )
    ctrl = asap.make_controller("asap", rest, servoed, rig)
    rec = asap.simulate(
        ctrl,
        asap.plants.MujocoRod(rest, rig),
        goal[servoed],
        asap.LoopSettings(dt=0.1, steps=400, tol=1e-4, max_speed=0.1, max_rate=0.5),
    )
    assert rec.converged and rec.residual <= 1e-4 and rec.plant_converged.all()


@needs_mujoco
def test_a_benchmark_run_caps_mujocos_settles_and_a_drive_does_not():
    from asapbook import benchmark as B

    rest, rig = asap.straight_rod(12, 0.5), asap.Rig.both_ends(12)
    settings = B.Settings(n=12, length=0.5, settle_steps=7)
    default = asap.plants.MujocoRod(rest, rig).max_steps
    assert default > 7
    assert B.make_plant("mujoco", rest, rig, settings).max_steps == default  # drives
    assert B.make_plant("mujoco", rest, rig, settings, run=True).max_steps == 7
    assert B.make_plant("elastic", rest, rig, settings, run=True).EA == settings.EA
    with pytest.raises(ValueError, match="run must be True or False"):
        B.make_plant("mujoco", rest, rig, settings, run="yes")


@needs_mujoco
def test_a_run_counts_its_unsettled_steps():
    from asapbook import benchmark as B

    n = 20
    task = B.Task(0, "mujoco", "line-ends", 0.0, [7, 13], [0, n - 1], None, [], [[[0, 0]]], [])
    rest = task.rest(B.Settings(n=n, length=0.5))
    task.targets = (rest[[7, 13]] + [[0.01, 0.04], [-0.01, 0.05]]).tolist()
    short = B.Settings(n=n, length=0.5).loop.replace(steps=6)
    counts = {}
    for cap in (1, 5000):
        settings = B.Settings(n=n, length=0.5, settle_steps=cap, loop=short)
        result, rec = B.replay(task, "asap", "clean", settings)
        assert result.unsettled == int(np.count_nonzero(~rec.plant_converged))
        counts[cap] = result.unsettled
    assert counts[1] >= 1  # one MuJoCo step does not settle the first move
    assert counts[5000] == 0


@needs_mujoco
@pytest.mark.parametrize(
    "grasp", ["pose", "ends", "two poses", "interior"], ids=lambda g: g.replace(" ", "-")
)
def test_grouped_differences_equal_one_joint_at_a_time(grasp):
    rest, rig = {
        "pose": (asap.arc_rod(N, L, 1.0), asap.Rig((), ((N - 2, N - 1),), (0, 1))),
        "ends": (asap.straight_rod(N, L), asap.Rig.both_ends(N)),
        "two poses": (asap.arc_rod(30, L, 2.0), asap.Rig((), ((0, 1), (28, 29)), ())),
        "interior": (asap.straight_rod(25, 0.5), asap.Rig((5, 20), (), ())),
    }[grasp]
    # not strict: a straight rod whose ends the wiggle brings together stands on its saddle,
    # and the differences at that shape are what is compared
    rod = asap.plants.MujocoRod(rest, rig, EA=4e5, strict=False)
    start = rig.state(rest)
    wiggle = 0.03 * np.sin(np.arange(start.size) + 1.0).reshape(start.shape)
    rod.equilibrium(rig.positions(start + wiggle, rest))
    H, B = rod._stiffness()
    qpos, mocap = rod._data.qpos.copy(), rod._data.mocap_pos.copy()
    h = rod._fd_steps()
    ref = np.empty_like(H)
    for j in range(rod.model.nv):
        x = qpos.copy()
        x[j] += h[j]
        fp = rod._forces(x, mocap)
        x[j] = qpos[j] - h[j]
        ref[:, j] = (rod._forces(x, mocap) - fp) / (2.0 * h[j])
    ref = 0.5 * (ref + ref.T)
    # equal but for round-off: MuJoCo's forces carry ~1e-16 relative noise from every joint
    assert np.abs(H - ref).max() <= 1e-10 * np.abs(ref).max()
    assert len(rod._fd_groups()) < rod.model.nv / 3  # the point of grouping
