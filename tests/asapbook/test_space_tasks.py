"""Reachable tasks in space (asapbook.experiments.space_tasks) and their runs."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from asap.space import rotate_about
from asapbook.experiments import space_tasks as S

needs_mujoco = pytest.mark.skipif(
    importlib.util.find_spec("mujoco") is None,
    reason="MuJoCo is not installed (pip install asap[mujoco])",
)


@pytest.mark.parametrize("family", S.SPACE_FAMILIES)
def test_every_rest_shape_has_equal_edges_and_about_a_metre_of_arc(family):
    rest = S.space_rest(family)
    edges = np.linalg.norm(np.diff(rest, axis=0), axis=1)
    assert rest.shape == (S.N, 3)
    np.testing.assert_allclose(edges, edges[0], rtol=1e-12)
    assert 0.99 < edges.sum() <= 1.0 + 1e-12  # chords of 1 m of arc
    assert (np.ptp(rest[:, 2]) > 0.1) == (family == "helix-pose")  # only the helix leaves z = 0


def test_an_unknown_family_is_refused():
    with pytest.raises(ValueError, match="unknown family 'coil'"):
        S.space_rest("coil")


@needs_mujoco
@pytest.mark.parametrize("family", S.SPACE_FAMILIES)
def test_the_targets_are_an_equilibrium_the_rod_reaches_from_rest(family):
    (task,) = S.draw_space_tasks(1, family, seed=11)
    assert S.draw_space_tasks(1, family, seed=11) == [task]  # seeded
    assert task.family == family and task.pose == (family != "ends")
    # drive a fresh rod from rest along the task's move, in DRIVE_MOVES equal parts
    rest = S.space_rest(family)
    rod = S._plant(rest, task.gripped + task.anchored, task.pose)
    start, move = rest[task.gripped], np.array(task.move)
    for s in np.linspace(0.0, 1.0, S.DRIVE_MOVES + 1)[1:]:
        if task.pose:  # each gripper turned about the midpoint of its two nodes, then moved
            held = np.concatenate([
                rotate_about(pair, pair.mean(axis=0), s * m[3:]) + s * m[:3]
                for pair, m in zip(start.reshape(-1, 2, 3), move, strict=True)
            ])  # fmt: skip
        else:
            held = start + s * move
        q = rod.equilibrium(np.vstack([held, rest[task.anchored]]) if task.anchored else held)
    assert rod.converged
    np.testing.assert_allclose(held, task.goal, atol=1e-12)
    np.testing.assert_allclose(q[task.servoed], task.targets, atol=1e-6)
    assert np.linalg.norm(np.array(task.targets) - rest[task.servoed]) > 1e-3  # not trivial


@needs_mujoco
def test_a_task_already_at_its_targets_arrives_after_the_settling_window():
    (task,) = S.draw_space_tasks(1, "ends", seed=5)
    rest = S.space_rest("ends")
    at_rest = dataclasses.replace(task, targets=rest[task.servoed].tolist())
    run = S.run_space_task(at_rest)
    assert run["success"] and run["outcome"] == "arrived"
    assert (run["arrived_at"], run["steps"]) == (0, S.SETTLE - 1)
    assert run["initial_error"] == 0.0


@needs_mujoco
def test_a_drawn_task_runs_to_its_outcome():
    (task,) = S.draw_space_tasks(1, "helix-pose", seed=2)
    run = S.run_space_task(task)
    assert set(run) >= {"success", "outcome", "steps", "final_error", "initial_error"}
    assert "targets" not in run and "move" not in run
    assert run["initial_error"] > S.TOL
    if run["success"]:
        assert run["final_error"] <= S.TOL and run["steps"] == run["arrived_at"] + S.SETTLE - 1
    else:
        assert run["steps"] == S.STEPS


STORED = Path(__file__).resolve().parents[2] / "data" / "space" / "results.json"


@needs_mujoco
def test_the_stored_runs_are_reproduced():
    payload = json.loads(STORED.read_text())
    assert payload["families"] == list(S.SPACE_FAMILIES)
    assert payload["loop"] == {"dt": S.DT, "steps": S.STEPS, "tol": S.TOL, "settle": S.SETTLE,
                               "max_speed": S.MAX_SPEED, "max_rate": S.MAX_RATE}  # fmt: skip
    tasks = {(t["family"], t["id"]): t for t in payload["tasks"]}
    runs = payload["runs"]
    assert len(runs) == len(tasks) and {(r["family"], r["id"]) for r in runs} == set(tasks)
    # the cheapest stored run of every family, made again: the same outcome, step for step
    for family in S.SPACE_FAMILIES:
        kept = min((r for r in runs if r["family"] == family), key=lambda r: (r["steps"], r["id"]))
        fresh = S.run_space_task(S.SpaceTask(**tasks[family, kept["id"]]))
        for key in ("success", "outcome", "steps", "arrived_at", "unsettled"):
            assert fresh[key] == kept[key], (family, key)
        assert abs(fresh["final_error"] - kept["final_error"]) <= 1e-9
    # the first tasks of each family are drawn again from the stored seed
    for family in S.SPACE_FAMILIES:
        (again,) = S.draw_space_tasks(1, family, payload["seed"])
        assert again == S.SpaceTask(**tasks[family, 0])
