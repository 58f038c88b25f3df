"""Choosing a grasp offline (asap.grasp)."""

import inspect

import numpy as np
import pytest

import asap
from asap.grasp import REACH_TOL, GraspScore, predict_grasps, score_grasps


@pytest.fixture(scope="module")
def task():
    """Targets the ARAP rod reaches with grippers at nodes 6 and 24 (pushed 5 cm apart sideways).

    The rod is a micrometre off straight, as the book's: pushed along its chord, a perfectly
    straight rod buckles to a side that only round-off chooses."""
    rest = asap.imperfect_rest(asap.straight_rod(30, 1.0))
    rig = asap.Rig(gripped=(6, 24))
    plant = asap.ARAPRod(rest, rig)
    goal = rig.state(rest) + [[0.0, 0.05], [-0.05, -0.05]]
    for t in np.linspace(0, 1, 11)[1:]:
        q = plant.equilibrium(rig.positions((1 - t) * rig.state(rest) + t * goal, rest))
    return rest, [15], q[[15]].copy(), rig


def test_chosen_grasp_drives_the_rod_to_the_targets(task):
    rest, servoed, targets, _ = task
    rig = asap.choose_grasp(rest, servoed, targets, stride=4, keep=1)
    assert rig.law == 11 and len(rig.gripped) == 2 and 15 not in rig.gripped
    ctrl = asap.ShapeController(rest, servoed, rig)
    rec = asap.simulate(ctrl, asap.ARAPRod(rest, rig), targets, steps=1500)
    assert rec.converged, rec.point_errors()[-1]


def test_scores_are_sorted_and_the_worst_rate_of_a_reachable_grasp(task):
    rest, servoed, targets, generating = task
    cands = [generating, asap.Rig(gripped=(0, 29)), asap.Rig(gripped=(3, 27))]
    scores = score_grasps(rest, servoed, targets, cands)
    assert [isinstance(s, GraspScore) for s in scores] == [True] * 3
    assert {s.rig for s in scores} == set(cands)
    vals = [s.score for s in scores]
    assert vals == sorted(vals, reverse=True)
    gen = next(s for s in scores if s.rig == generating)
    # the generating grasp reaches the targets on the model rod (the ARAP rod made them)
    assert gen.residual <= REACH_TOL and np.isfinite(gen.score)


def test_a_target_reached_only_by_stretching_the_rod_scores_minus_infinity():
    rest = asap.straight_rod(20, 1.0)
    # node 0 anchored, one gripper at the end: the middle node 0.6 m from the anchor needs the
    # rod (1 m) stretched by a fifth; the model rod reaches it only so
    rig = asap.Rig(gripped=(19,), anchored=(0,))
    far = np.array([[0.6, 0.0]])
    (s,) = score_grasps(rest, [10], far, [rig])
    assert s.residual <= REACH_TOL and s.strain > 0.1 and s.score == -np.inf
    (loose,) = score_grasps(rest, [10], far, [rig], max_strain=0.5)
    assert np.isfinite(loose.score) and loose.strain == s.strain


def test_a_target_out_of_reach_scores_minus_infinity():
    rest = asap.straight_rod(20, 1.0)
    rig = asap.Rig(gripped=(19,), anchored=(0,))
    # one gripper cannot bend the rod into an S through these two points
    s_shape = [[0.26, 0.2], [0.79, -0.2]]
    (s,) = score_grasps(rest, [5, 15], s_shape, [rig], max_strain=100.0)
    assert s.residual > REACH_TOL and s.score == -np.inf


def test_pose_grippers_and_given_candidates(task):
    rest, servoed, targets, _ = task
    pose = asap.choose_grasp(rest, servoed, targets, kind="pose", stride=7, keep=1)
    assert pose.law == 13 and all(b == a + 1 for a, b in pose.grippers)
    given = [asap.Rig(gripped=(0, 29)), asap.Rig(gripped=(4, 25))]
    assert asap.choose_grasp(rest, servoed, targets, candidates=given) in given


def test_a_ring_gets_a_closed_grasp():
    n = 24
    rest = asap.ring_rod(n, radius=0.16)
    targets = rest[[6]] * 0.98
    rig = asap.choose_grasp(rest, [6], targets, closed=True, stride=6, keep=1)
    assert rig.closed and 6 not in rig.gripped


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(kind="gripper"), "kind"),
        (dict(count=0), "count"),
        (dict(stride=0), "stride"),
        (dict(anchored=[99]), "anchored"),
        (dict(max_strain=-0.1), "max_strain"),
    ],
)
def test_bad_arguments_are_named(task, kw, message):
    rest, servoed, targets, _ = task
    with pytest.raises(ValueError, match=message):
        asap.choose_grasp(rest, servoed, targets, **kw)


def test_bad_task_is_named(task):
    rest, _, targets, _ = task
    with pytest.raises(ValueError, match="servoed"):
        asap.choose_grasp(rest, [40], targets)
    with pytest.raises(ValueError, match="targets"):
        asap.choose_grasp(rest, [15], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="servoed must be a list"):
        asap.choose_grasp(rest, "15", targets)


def test_no_candidate_left_is_an_error(task):
    rest, servoed, targets, _ = task
    with pytest.raises(ValueError, match="no candidate"):
        asap.choose_grasp(rest, servoed, targets, candidates=[asap.Rig(gripped=(15, 29))])


def test_inputs_are_not_modified(task):
    rest, servoed, targets, _ = task
    r, t = rest.copy(), targets.copy()
    asap.choose_grasp(r, list(servoed), t, candidates=[asap.Rig(gripped=(0, 29))])
    assert np.array_equal(r, rest) and np.array_equal(t, targets)


def test_the_best_grasps_are_predicted_and_ranked(task):
    rest, servoed, targets, generating = task
    far = asap.Rig(gripped=(0, 3))  # both grippers at one end: it cannot bend the middle so
    ranked = predict_grasps(rest, servoed, targets, [far, generating])
    assert [r for r, _ in ranked] == [generating, far]
    (_, best), (_, worst) = ranked
    assert best.arrives is True and best.score > 0 and worst.score < best.score


def test_no_plant_is_ever_given_to_the_chooser(task):
    rest, servoed, targets, generating = task
    for fn in (asap.choose_grasp, score_grasps, predict_grasps):
        assert "plant" not in inspect.signature(fn).parameters
    with pytest.raises(ValueError, match="without the rod itself"):
        asap.choose_grasp(rest, servoed, targets, model=asap.ARAPRod(rest, generating))
    with pytest.raises(ValueError, match="settings"):
        asap.choose_grasp(rest, servoed, targets, settings=5)
