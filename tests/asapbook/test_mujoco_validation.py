"""Tests of the validation of MuJoCo's rod (asapbook.experiments.mujoco_validation).

The tolerances: a settle of MujocoRod stops on the first step that moves no node
more than ``tol``; the steps shrink geometrically, so the shape it stops at is within
a few ``tol`` of its equilibrium (settling_precision measures 4 to 5 ``tol`` on the
default motions). 10 ``tol`` is therefore the bound for a shape whose exact
equilibrium is known (a rigidly moved stress-free rest, the discrete arc of a pure
end moment). The 1 mm against ElasticRod at L = 0.8 m is the MuJoCo issue's target.
"""

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("mujoco")

import asap
from asapbook.experiments import mujoco_validation as mv


def test_importing_the_module_does_not_import_mujoco():
    code = (
        "import sys, asap, asapbook.experiments, asapbook.experiments.mujoco_validation; "
        "assert 'mujoco' not in sys.modules, 'mujoco imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_the_constants_are_the_rod_of_the_issue():
    assert (mv.N, mv.L, mv.EI, mv.EA) == (40, 0.8, 1.0, 1e4)


# -- the motions ---------------------------------------------------------------------------
def test_position_motions_walk_to_the_goals_and_buckle_the_rod():
    motions = mv.position_motions(increments=4)
    assert len(motions) == len(mv.POSITION_GOALS)
    for m, goal in zip(motions, mv.POSITION_GOALS, strict=True):
        assert len(m.positions) == 4 and m.rig.constrained == (0, mv.N - 1)
        np.testing.assert_allclose(m.positions[-1], goal)
        # the ends come closer than the rod's length: it must bend
        assert np.linalg.norm(np.subtract(*goal)) < mv.L - 0.05
        # the first increment is a quarter of the way
        np.testing.assert_allclose(
            m.positions[0], m.rest[[0, -1]] + 0.25 * (goal - m.rest[[0, -1]])
        )
    assert 0 < np.abs(motions[0].rest[:, 1]).max() < 1e-5  # a micrometre off straight


def test_pose_motions_move_the_gripper_state():
    motions = mv.pose_motions(n=12, increments=2, moves=[(0.0, 0.1, 0.3)])
    m = motions[0]
    end = m.rig.state(np.vstack([m.rest[:10], m.positions[-1][:2]]))
    np.testing.assert_allclose(end, m.rig.state(m.rest) + [0.0, 0.1, 0.3], atol=1e-12)
    np.testing.assert_array_equal(m.positions[-1][2:], m.rest[[0, 1]])  # the clamp stays


def test_polygon_arc_is_the_regular_polygon_inscribed_in_a_circle():
    n, length, phi = 12, 0.8, 2.0
    arc = mv.polygon_arc(phi, n, length)
    theta, l = phi / (n - 2), length / (n - 1)
    # built independently: vertices on a circle of radius R, the first edge along +x
    R = l / (2 * np.sin(theta / 2))
    a0 = -np.pi / 2 - theta / 2
    ang = a0 + theta * np.arange(n)
    expected = R * np.c_[np.cos(ang) - np.cos(a0), np.sin(ang) - np.sin(a0)]
    np.testing.assert_allclose(arc, expected, atol=1e-14)


# -- 1. against ElasticRod -----------------------------------------------------------------
def test_against_elastic_meets_one_millimetre_at_the_issues_size():
    out = mv.against_elastic()
    assert set(out) == {"position", "pose"}
    assert out["position"].equilibria == len(mv.POSITION_GOALS) * mv.INCREMENTS
    assert out["pose"].equilibria == len(mv.POSE_MOTIONS) * mv.INCREMENTS
    for a in out.values():
        assert a.largest <= 1e-3
        assert 0 < a.median <= a.largest
        assert a.mean_steps >= 1


def test_against_elastic_agrees_better_on_a_finer_rod():
    # the plants differ in the bending discretisation (2 tan(phi / 2) against phi
    # per interior node), which vanishes as the turning per node does
    coarse = mv.against_elastic(10, 3, pose_moves=mv.POSE_MOTIONS[:1])
    fine = mv.against_elastic(40, 3, pose_moves=mv.POSE_MOTIONS[:1])
    assert fine["position"].largest < 0.5 * coarse["position"].largest


def test_against_elastic_is_deterministic():
    kwargs = {"position_goals": mv.POSITION_GOALS[:1], "pose_moves": mv.POSE_MOTIONS[:1]}
    assert mv.against_elastic(12, 2, **kwargs) == mv.against_elastic(12, 2, **kwargs)


# -- 2. curved rest ------------------------------------------------------------------------
@pytest.mark.parametrize("tol", [1e-6, 1e-10])
def test_a_curved_rest_stays_the_moved_rest(tol):
    out = mv.curved_rest(n=20, tol=tol)
    assert [c.turning for c in out] == list(mv.TURNINGS)
    for c in out:
        rest = asap.arc_rod(20, mv.L, c.turning)
        assert c.held <= 10 * tol and c.moved <= 10 * tol
        for (angle, shift), q in zip(mv.RIGID_MOTIONS, c.shapes, strict=True):
            cs, sn = np.cos(angle), np.sin(angle)
            moved = rest @ np.array([[cs, sn], [-sn, cs]]) + shift
            assert np.linalg.norm(q - moved, axis=1).max() <= 10 * tol
            assert np.abs(q - rest).max() > 0.04  # it did move


# -- 3. end moment -------------------------------------------------------------------------
def test_a_pure_end_moment_gives_the_arc():
    n, tol = 20, 1e-6
    out = mv.end_moment(n, phis=(1.0, 4.0), increments=5, tol=tol)
    for e in out:
        theta, l = e.phi / (n - 2), mv.L / (n - 1)
        R = l / (2 * np.sin(theta / 2))
        a0 = -np.pi / 2 - theta / 2
        ang = a0 + theta * np.arange(n)
        arc = R * np.c_[np.cos(ang) - np.cos(a0), np.sin(ang) - np.sin(a0)]
        assert np.linalg.norm(e.shape - arc, axis=1).max() <= 10 * tol
        assert e.mujoco <= 10 * tol and e.elastic <= 1e-9  # ElasticRod: a Newton solution
        assert np.abs(arc[:, 1]).max() > 0.1  # bent, far from the straight rest


# -- 4. settling precision -----------------------------------------------------------------
def test_settling_precision_follows_tol():
    tols = (1e-4, 1e-6, 1e-8)
    out = mv.settling_precision(tols, n=20, increments=3, moves=mv.POSE_MOTIONS[1:3])
    assert [p.tol for p in out] == list(tols)
    own = [p.to_mujoco for p in out]
    assert own[0] > own[1] > own[2] > 0
    for p in out:
        assert p.to_mujoco <= 10 * p.tol
    steps = [p.mean_steps for p in out]
    assert steps[0] < steps[1] < steps[2]
    # ElasticRod is another discretisation: the distance to it stops following tol
    assert out[-1].to_elastic > 100 * out[-1].to_mujoco


# -- 5. instability ------------------------------------------------------------------------
def test_an_unstable_simulation_raises_and_writes_no_log(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    out = mv.unstable_raises()
    assert out.raised and "unstable" in out.message
    assert out.warnings and "unstable" in out.warnings[0]
    assert not list(tmp_path.iterdir())  # MuJoCo's warning went to the handler, not a log


def test_a_stable_rod_does_not_raise():
    out = mv.unstable_raises(EI=1.0, n=10)
    assert not out.raised and out.message == "" and out.warnings == ()


# -- 6. cost -------------------------------------------------------------------------------
def test_settle_cost_reports_every_settle():
    out = mv.settle_cost(steps=5, n=10)
    assert set(out) == {"position", "pose"}
    for c in out.values():
        assert c.settles == 5 and c.max_steps >= c.mean_steps >= 1
        assert np.isfinite([c.median_ms, c.mean_ms, c.elastic_median_ms]).all()


def test_the_control_like_sequences():
    rest = asap.straight_rod(10, mv.L)
    seq = mv.position_sequence(rest, steps=120, dt=0.05)
    assert len(seq) == 120
    np.testing.assert_allclose(seq[99][1] - rest[-1], [-0.25, 0.0], atol=1e-12)  # t = 5 s
    rig = asap.Rig.clamped(10)
    pose = mv.pose_sequence(rest, rig, steps=3)
    assert len(pose) == 3 and pose[0].shape == (4, 2)


# -- bad arguments -------------------------------------------------------------------------
@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: mv.against_elastic(n=2), "n must be"),
        (lambda: mv.against_elastic(n=12.0), "n must be"),
        (lambda: mv.against_elastic(increments=0), "increments"),
        (lambda: mv.against_elastic(tol=-1.0), "tol"),
        (lambda: mv.against_elastic(position_goals=[[0.0, 0.0]]), r"goals\[0\]"),
        (lambda: mv.against_elastic(pose_moves=[(0.0, 0.1)]), r"moves\[0\]"),
        (lambda: mv.curved_rest(turnings=[]), "turnings"),
        (lambda: mv.curved_rest(turnings=[float("nan")]), r"turnings\[0\]"),
        (lambda: mv.curved_rest(motions=[(0.1,)]), r"motions\[0\]"),
        (lambda: mv.curved_rest(motions=[(0.1, (0.0, 0.0, 1.0))]), r"motions\[0\] shift"),
        (lambda: mv.end_moment(phis="1"), "phis"),
        (lambda: mv.end_moment(increments=-1), "increments"),
        (lambda: mv.settling_precision(tols=(1e-4, 0.0)), r"tols\[1\]"),
        (lambda: mv.settling_precision(reference_tol=1e-6), "reference_tol"),
        (lambda: mv.unstable_raises(EI=0.0), "EI"),
        (lambda: mv.settle_cost(steps=0), "steps"),
        (lambda: mv.polygon_arc(float("inf")), "phi"),
        (lambda: mv.polygon_arc(1.0, length=0.0), "length"),
        (lambda: mv.position_sequence(np.zeros((4, 3))), "rest"),
        (lambda: mv.pose_sequence(mv.polygon_arc(1.0), asap.Rig.both_ends(mv.N)), "rig"),
        (lambda: mv.pose_sequence(mv.polygon_arc(1.0), asap.Rig.clamped(mv.N), dt=0.0), "dt"),
    ],
)
def test_bad_arguments_raise_value_errors_naming_them(call, match):
    with pytest.raises(ValueError, match=match):
        call()
