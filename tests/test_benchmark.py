"""The benchmark's machinery (:mod:`asap.benchmark`): tasks, runs and tables.

Tasks must be reproducible from their seed and reachable by construction;
a run must give the same numbers twice; the summary and the choice of a
swept parameter must count what they claim to count.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import asap
from asap import benchmark as B

N = B.SETTINGS.n
SHORT = dataclasses.replace(
    B.SETTINGS, loop=B.SETTINGS.loop.replace(steps=40)
)  # same rods, fewer steps


@pytest.fixture(scope="module")
def arap_tasks():
    return B.generate_tasks(20, "arap", seed=0)


@pytest.fixture(scope="module")
def elastic_tasks():
    return B.generate_tasks(3, "elastic", seed=0)


def task_dict(t: B.Task) -> dict:
    return dataclasses.asdict(t)


# --------------------------------------------------------------------------
# task generation
# --------------------------------------------------------------------------


def test_generation_is_deterministic(arap_tasks, elastic_tasks):
    # the same seed gives the same tasks (a shorter list is a prefix of a longer one)
    again = B.generate_tasks(4, "arap", seed=0)
    assert [task_dict(t) for t in again] == [task_dict(t) for t in arap_tasks[:4]]
    assert [task_dict(t) for t in B.generate_tasks(2, "elastic", seed=0)] == [
        task_dict(t) for t in elastic_tasks[:2]
    ]
    # another seed gives other tasks
    other = B.generate_tasks(2, "arap", seed=1)
    assert all(task_dict(a) != task_dict(b) for a, b in zip(other, arap_tasks[:2]))
    assert not np.allclose(other[0].targets[0], arap_tasks[0].targets[0])


def drive_fresh_plant(task: B.Task, moves: int = 40) -> np.ndarray:
    """Rebuild the plant at rest and move its grippers in ``moves`` equal steps, on a
    straight line in gripper space, to ``goal_state``; return the final shape."""
    rest = task.rest()
    plant = B.make_plant(task.plant, rest, task.constrained)
    anchors = rest[task.anchored]
    if task.grippers is None:
        start = rest[task.gripped]
    else:
        i, j = task.grippers[0]
        start = asap.gripper_pose(rest[i], rest[j])[None]
        grip = float(np.hypot(*(rest[j] - rest[i])))
    goal = np.asarray(task.goal_state)
    q = rest
    for s in np.arange(1, moves + 1) / moves:
        state = (1 - s) * start + s * goal
        held = state if task.grippers is None else asap.gripped_nodes_from_pose(state[0], grip)
        q = plant.equilibrium(np.vstack([held, anchors]) if len(anchors) else held)
        assert plant.converged
    return q


def test_targets_are_reachable_by_construction(arap_tasks, elastic_tasks):
    for task in arap_tasks[:4] + elastic_tasks[:2]:
        q = drive_fresh_plant(task)
        assert np.allclose(q[task.servoed], task.targets, atol=1e-9), task.id
        # the goal shape is a shape-servoing task, not a pulled or crushed rod
        rest = task.rest()
        strain = np.hypot(*np.diff(q, axis=0).T) / np.hypot(*np.diff(rest, axis=0).T) - 1
        assert np.abs(strain).max() <= B.MAX_TASK_STRAIN
        # and the servoed points do have to move
        assert np.linalg.norm(np.asarray(task.targets) - rest[task.servoed]) > 1e-3


def test_twenty_tasks_hold_the_announced_mix(arap_tasks):
    tasks = arap_tasks
    assert [t.id for t in tasks] == list(range(20))
    assert {t.plant for t in tasks} == {"arap"}
    families = [t.family for t in tasks]
    assert families.count("ends") == families.count("pose") == 10
    assert {len(t.servoed) for t in tasks} == {1, 2, 3}
    curv = np.array([t.curvature for t in tasks])
    assert np.any(curv == 0.0) and np.any(curv != 0.0)
    assert np.all(np.abs(curv) <= 2.0)
    for t in tasks:
        if t.family == "ends":  # law (11): position grippers at both ends
            assert t.gripped == [0, N - 1] and t.grippers is None and t.anchored == []
            assert np.asarray(t.goal_state).shape == (2, 2)
            chord = np.hypot(*(t.rest()[-1] - t.rest()[0]))
            assert np.hypot(*np.subtract(*t.goal_state)) <= 0.97 * chord
        else:  # law (13): a pose gripper at one end, the other end anchored
            assert t.gripped is None and t.grippers == [[N - 2, N - 1]] and t.anchored == [0, 1]
            assert np.asarray(t.goal_state).shape == (1, 3)
        assert t.servoed == sorted(t.servoed)
        assert min(np.diff(t.servoed), default=99) >= 3
        assert not set(t.servoed) & set(t.constrained)
        assert np.asarray(t.targets).shape == (len(t.servoed), 2)


def test_save_and_load_round_trip(arap_tasks, tmp_path):
    path = tmp_path / "tasks.json"
    B.save_tasks(arap_tasks[:5], str(path))
    back = B.load_tasks(str(path))
    assert [task_dict(t) for t in back] == [task_dict(t) for t in arap_tasks[:5]]
    assert all(isinstance(t, B.Task) for t in back)
    assert np.array_equal(back[1].rest(), arap_tasks[1].rest())


def test_imperfect_rest_moves_interior_nodes_sideways_by_the_amplitude():
    for curvature in (0.0, 1.5):
        rest = asap.arc_rod(N, 1.0, curvature)
        bent = asap.imperfect_rest(rest, 1e-6)
        d = bent - rest
        assert np.all(d[[0, -1]] == 0.0)
        # sideways: perpendicular to the polyline's tangent at each interior node
        tangent = rest[2:] - rest[:-2]
        assert np.abs(np.sum(d[1:-1] * tangent, axis=1)).max() < 1e-12 * np.abs(tangent).max()
        off = np.hypot(d[:, 0], d[:, 1])
        assert 1e-7 < off.max() < 5e-6 and np.median(off[1:-1]) < 1.5e-6  # Gaussian, sigma 1 um
        assert np.any(d[1:-1] @ np.array([0.0, 1.0]) > 0) and np.any(
            d[1:-1] @ np.array([0.0, 1.0]) < 0
        )
        assert np.array_equal(bent, asap.imperfect_rest(rest, 1e-6))  # seeded
    assert np.array_equal(asap.imperfect_rest(rest, 0.0), rest)
    with pytest.raises(ValueError, match="amplitude"):
        asap.imperfect_rest(rest, -1e-6)
    # the tasks' rods rest there
    task = B.Task(0, "arap", "ends", 1.5, [5], [0, N - 1], None, [], [], [])
    assert np.array_equal(task.rest(), asap.imperfect_rest(asap.arc_rod(N, 1.0, 1.5)))


def test_imperfection_picks_the_side_a_pushed_straight_rod_buckles_to():
    # a straight rod pushed end to end: without the imperfection the side would come from
    # round-off; with it, a nudge of 1e-12 m (far above round-off) does not change the side
    rest = asap.arc_rod(N, 1.0, 0.0)
    goal = np.array([[0.0, 0.0], [0.9, 0.0]])
    sides = set()
    for eps in (0.0, 1e-12, -1e-12):
        plant = B.make_plant("elastic", asap.imperfect_rest(rest), [0, N - 1])
        plant.shape = plant.shape + eps * np.c_[np.zeros(N), np.sin(np.pi * np.arange(N) / (N - 1))]
        for s in np.linspace(0.0, 1.0, 11)[1:]:
            q = plant.equilibrium((1 - s) * rest[[0, N - 1]] + s * goal)
        sides.add(bool(q[N // 2, 1] > 0))
    assert len(sides) == 1


def test_unknown_plant_raises():
    with pytest.raises(ValueError, match="unknown plant"):
        B.make_plant("fem", asap.straight_rod(10, 1.0), [0, 9])


# --------------------------------------------------------------------------
# runs
# --------------------------------------------------------------------------


def test_run_one_is_deterministic(arap_tasks):
    task = arap_tasks[3]
    for ctrl, cond in (("asap", "clean"), ("broyden", "delay"), ("arap", "noise")):
        a = dataclasses.asdict(B.run_one(task, ctrl, cond, SHORT))
        b = dataclasses.asdict(B.run_one(task, ctrl, cond, SHORT))
        assert B.same_result(a, b), (ctrl, cond)
        for k in B.DETERMINISTIC_FIELDS:
            assert a[k] == b[k]  # bit for bit, not only within the tolerance
    # the noise is drawn from the run's seed: another seed, another run
    a = dataclasses.asdict(B.run_one(task, "asap", "noise", SHORT, seed=0))
    b = dataclasses.asdict(B.run_one(task, "asap", "noise", SHORT, seed=1))
    assert a["final_error"] != b["final_error"] and not B.same_result(a, b)


def test_run_one_measures_what_it_says(arap_tasks):
    task = next(t for t in arap_tasks if t.family == "ends")
    r = B.run_one(task, "oracle", "clean", SHORT)
    # independently: the same closed loop through asap.simulate
    rest = task.rest()
    plant = B.make_plant("arap", rest, task.constrained)
    ctrl = asap.make_controller(
        "oracle", rest, task.servoed, gripped=task.gripped, anchored=task.anchored, plant=plant
    )
    rec = asap.simulate(ctrl, plant, np.asarray(task.targets), SHORT.loop)
    assert r.steps == rec.steps and r.success == rec.converged
    final = np.hypot(*(rec.shapes[-1][task.servoed] - np.asarray(task.targets)).T).max()
    assert r.final_error == pytest.approx(final, rel=1e-12)
    path = sum(np.hypot(*(rec.grippers[k + 1] - rec.grippers[k]).T).sum() for k in range(rec.steps))
    assert r.path_length == pytest.approx(path, rel=1e-12)
    assert r.sensed_nodes == N and r.step_time_us > 0
    assert B.run_one(
        task, "asap", "clean", dataclasses.replace(SHORT, loop=SHORT.loop.replace(steps=2))
    ).sensed_nodes == len(task.servoed)


def test_same_result_compares_only_the_deterministic_fields():
    a = dict(
        success=True,
        steps=12,
        final_error=1e-4,
        path_length=0.3,
        max_stretch=0.01,
        max_compression=0.0,
        sensed_nodes=2,
        step_time_us=12.0,
    )
    assert B.same_result(a, dict(a, step_time_us=99.0))  # timings may differ
    assert B.same_result(a, dict(a, final_error=1e-4 * (1 + 1e-9)))
    for k, v in (
        ("success", False),
        ("steps", 13),
        ("final_error", 2e-4),
        ("path_length", 0.31),
        ("max_stretch", 0.02),
        ("max_compression", 0.001),
        ("sensed_nodes", 40),
    ):
        assert not B.same_result(a, dict(a, **{k: v})), k


# --------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------


def _r(plant, ctrl, cond, success, steps, err, us=10.0, sensed=2):
    return dict(
        plant=plant,
        controller=ctrl,
        condition=cond,
        success=success,
        steps=steps,
        final_error=err,
        step_time_us=us,
        sensed_nodes=sensed,
    )


def test_summarise_counts_a_hand_made_list():
    results = [
        _r("arap", "asap", "clean", True, 10, 1e-4, us=5.0),
        _r("arap", "asap", "clean", True, 30, 3e-4, us=7.0),
        _r("arap", "asap", "clean", False, 300, 5e-2, us=6.0),
        _r("arap", "asap", "noise", False, 300, 2e-3),
        _r("elastic", "arap", "clean", True, 8, 2e-4, us=100.0, sensed=40),
        _r("arap", "dr", "clean", True, 20, 1e-4),
        _r("arap", "dr", "clean", False, 300, 1e-2),
    ]
    rows = B.summarise(results)
    keys = [(r["plant"], r["controller"], r["condition"]) for r in rows]
    assert keys == [
        ("arap", "asap", "clean"),
        ("arap", "asap", "noise"),
        ("arap", "dr", "clean"),
        ("elastic", "arap", "clean"),
    ]
    by = dict(zip(keys, rows))
    a = by[("arap", "asap", "clean")]
    assert a["tasks"] == 3
    assert a["success_rate"] == pytest.approx(2 / 3)
    assert a["median_steps"] == 20.0  # over the successes only: median(10, 30)
    assert a["median_final_error_mm"] == pytest.approx(0.3)  # over all runs, in mm
    assert a["median_step_time_us"] == 6.0 and a["sensed_nodes"] == 2
    n = by[("arap", "asap", "noise")]
    assert n["tasks"] == 1 and n["success_rate"] == 0.0 and math.isnan(n["median_steps"])
    d = by[("arap", "dr", "clean")]
    assert d["success_rate"] == 0.5 and d["median_steps"] == 20.0
    assert d["median_final_error_mm"] == pytest.approx(1e3 * np.median([1e-4, 1e-2]))
    e = by[("elastic", "arap", "clean")]
    assert e["tasks"] == 1 and e["success_rate"] == 1.0 and e["sensed_nodes"] == 40


def test_sweep_row_and_best_value():
    rows = [
        B.sweep_row(
            1.0, [dict(success=True, final_error=1e-4), dict(success=False, final_error=5e-2)]
        ),
        B.sweep_row(
            2.0, [dict(success=True, final_error=3e-4), dict(success=True, final_error=9e-4)]
        ),
        B.sweep_row(
            5.0, [dict(success=True, final_error=2e-4), dict(success=True, final_error=4e-4)]
        ),
    ]
    assert rows[0] == {
        "value": 1.0,
        "success_rate": 0.5,
        "median_final_error": pytest.approx(0.02505),
    }
    assert rows[1]["success_rate"] == 1.0 and rows[1]["median_final_error"] == pytest.approx(6e-4)
    # highest success rate wins; among equal rates the lower median final error
    assert B.best_value(rows) == 5.0
    assert B.best_value(rows[:2]) == 2.0
    assert B.best_value(list(reversed(rows))) == 5.0
    # a lower error does not beat a higher success rate
    assert (
        B.best_value(
            [
                dict(value=0.1, success_rate=0.8, median_final_error=1e-6),
                dict(value=0.2, success_rate=0.9, median_final_error=1e-2),
            ]
        )
        == 0.2
    )
