"""Reading the stored benchmark: selections, groups, completeness, tables, re-run picks.

The functions under test (end of :mod:`asap.benchmark`) only read result
dictionaries, so most tests build small result lists by hand and compare with
values counted by hand. One test checks the meaning of "blocked" against the
record of the simulation itself.
"""

from __future__ import annotations

import json
from dataclasses import asdict, replace
from itertools import product

import numpy as np
import pytest

import asap
from asap import benchmark as B


def run(plant="arap", task=0, controller="asap", condition="clean", success=True, steps=10, **kw):
    r = dict(
        plant=plant,
        task=task,
        family="ends",
        controller=controller,
        condition=condition,
        success=success,
        steps=steps,
        final_error=5e-4,
        path_length=0.1,
        max_stretch=0.0,
        max_compression=0.0,
        step_time_us=30.0,
        sensed_nodes=1,
        params={},
    )
    r.update(kw)
    return r


def fake_task(i, plant, servoed=(10,), curvature=0.0):
    return B.Task(
        i,
        plant,
        "ends" if i % 2 == 0 else "pose",
        curvature,
        list(servoed),
        [0, 39],
        None,
        [],
        [[0.0, 0.0], [0.9, 0.0]],
        [[0.2 + 0.1 * j, 0.01] for j in range(len(servoed))],
    )


def full_grid(tasks):
    return [
        run(p, t.id, c, cond, steps=5 + t.id)
        for p, ts in tasks.items()
        for t in ts
        for c in B.CONTROLLERS
        for cond in B.CONDITIONS
    ]


TASKS = {
    "arap": [fake_task(0, "arap"), fake_task(1, "arap", (5, 20), 1.2)],
    "elastic": [fake_task(0, "elastic", (5, 12, 30)), fake_task(1, "elastic")],
}


def test_select_matches_scalars_and_collections():
    runs = [
        run(controller=c, condition=d) for c in ("asap", "dr", "oracle") for d in ("clean", "noise")
    ]
    assert len(B.select(runs, controller="dr")) == 2
    assert len(B.select(runs, controller=("asap", "oracle"), condition="noise")) == 2
    assert B.select(runs, controller="broyden") == []
    assert B.select(runs) == runs


def test_grouped_counts_and_order():
    runs = [
        run(plant=p, controller=c)
        for p, c in [("elastic", "dr"), ("arap", "dr"), ("arap", "asap"), ("arap", "dr")]
    ]
    g = B.grouped(runs, ("plant", "controller"))
    assert list(g) == [("arap", "asap"), ("arap", "dr"), ("elastic", "dr")]
    assert [len(v) for v in g.values()] == [1, 2, 1]


def test_success_rate_counts():
    runs = [run(success=s) for s in (True, False, True, True)]
    assert B.success_rate(runs) == 0.75
    assert np.isnan(B.success_rate([]))


def test_blocked_means_failed_before_the_budget():
    assert not B.is_blocked(run(success=True, steps=12))
    assert not B.is_blocked(run(success=False, steps=B.STEP_BUDGET))
    assert B.is_blocked(run(success=False, steps=12))
    assert B.is_blocked(run(success=False, steps=20), step_budget=50)
    assert not B.is_blocked(run(success=False, steps=50), step_budget=50)


def test_blocked_agrees_with_the_simulation_record():
    """A run of the benchmark that the strain limit stops, and one that it does not:
    is_blocked on the stored metrics says what Record.blocked says."""
    rest = asap.arc_rod(B.SETTINGS.n, B.SETTINGS.length, 0.0)
    n = B.SETTINGS.n
    # grippers at both ends; two servoed nodes 0.49 m apart along the rod asked to be 0.9 m
    # apart: the controller pulls, and the force-limited robot must stop
    far = B.Task(
        0, "arap", "ends", 0.0, [10, 29], [0, n - 1], None, [], [], [[0.0, 0.1], [0.9, 0.1]]
    )
    near_target = rest[[10, 29]] + [[0.0, 0.01], [0.0, 0.01]]
    near = replace(far, targets=near_target.tolist())
    runs = [B.replay(t, "asap", "clean") for t in (far, near)]
    results = [asdict(r) for r, _ in runs]
    records = [rec for _, rec in runs]
    assert [rec.blocked for rec in records] == [True, False]
    assert [B.is_blocked(r) for r in results] == [True, False]
    assert not results[0]["success"] and results[0]["steps"] < B.STEP_BUDGET


def test_missing_runs_finds_gaps_duplicates_and_strangers():
    runs = full_grid(TASKS)
    assert B.missing_runs(runs, TASKS) == ([], [])
    gone = runs.pop(7)
    key = (gone["plant"], gone["task"], gone["controller"], gone["condition"])
    assert B.missing_runs(runs, TASKS) == ([key], [])
    runs.append(dict(runs[0]))
    runs.append(run("arap", 5, "asap", "clean"))  # a task that is not in the suite
    missing, extra = B.missing_runs(runs, TASKS)
    first = (runs[0]["plant"], runs[0]["task"], runs[0]["controller"], runs[0]["condition"])
    assert missing == [key] and extra == [first, ("arap", 5, "asap", "clean")]


def test_with_task_fields_joins_the_task():
    runs = [run("arap", 1), run("elastic", 0), run("elastic", 1)]
    out = B.with_task_fields(runs, TASKS)
    assert [(r["n_servoed"], r["curved"]) for r in out] == [(2, True), (3, False), (1, False)]
    assert "n_servoed" not in runs[0]  # the input is not changed


def test_same_task_tolerates_rounding_only():
    a = fake_task(1, "arap", (5, 20), 1.2)
    assert B.same_task(a, fake_task(1, "arap", (5, 20), 1.2))
    b = fake_task(1, "arap", (5, 20), 1.2)
    b.targets[1][0] += 1e-12
    assert B.same_task(a, b)
    b.targets[1][0] += 1e-6
    assert not B.same_task(a, b)
    assert not B.same_task(a, fake_task(1, "arap", (5, 21), 1.2))
    assert not B.same_task(a, fake_task(1, "arap", (5, 20), 1.2 + 1e-6))
    assert not B.same_task(a, fake_task(1, "arap", (5, 20, 30), 1.2))
    # the stored form: a JSON round trip gives the same task
    c = B.Task(**json.loads(json.dumps(asdict(a))))
    assert B.same_task(a, c)


def test_pick_reruns_is_seeded_cheap_and_spread():
    runs = full_grid(TASKS)
    for r, s in zip(runs, np.random.default_rng(3).integers(1, 300, len(runs))):
        r["steps"] = int(s)
    picks = B.pick_reruns(runs, 6, seed=4, max_steps=150)
    assert picks == B.pick_reruns(runs, 6, seed=4, max_steps=150)
    assert len(picks) == 6 and all(p["steps"] <= 150 for p in picks)
    groups = [(p["plant"], p["controller"], p["condition"]) for p in picks]
    assert len(set(groups)) == 6  # never the same group twice while others are left
    # five picks are enough to cover every controller, both plants and all conditions
    first = groups[:5]
    assert {g[1] for g in first} == set(B.CONTROLLERS)
    assert {g[0] for g in first} == set(B.PLANTS)
    assert {g[2] for g in first} == set(B.CONDITIONS)
    # more picks than cheap groups: one run per group, all of them
    cheap = {(r["plant"], r["controller"], r["condition"]) for r in runs if r["steps"] <= 150}
    assert len(B.pick_reruns(runs, 1000, seed=0, max_steps=150)) == len(cheap)
    assert B.pick_reruns(runs, 3, max_steps=0) == []


def test_headline_table_cells_counted_by_hand():
    runs = []
    for task, (ok, steps) in enumerate([(True, 10), (True, 20), (False, 300)]):
        runs.append(run("arap", task, "asap", "clean", success=ok, steps=steps))
        runs.append(run("arap", task, "asap", "noise", success=False, steps=300))
    runs.append(run("arap", 0, "arap", "clean", success=True, steps=7))
    text = B.headline_table(
        runs,
        plants=("arap",),
        controllers=("asap", "arap"),
        conditions=("clean", "noise"),
        plant_labels={"arap": "ARAP rod"},
        controller_labels={"arap": "online ARAP"},
    )
    lines = text.to_markdown().splitlines()
    assert lines[0] == "| plant | controller | clean | noise | tasks |"
    assert lines[2] == "| ARAP rod | asap | 67 % (15) | 0 % (–) | 3 |"
    assert lines[3] == "| ARAP rod | online ARAP | 100 % (7) | – | 1 |"
    assert len(lines) == 4


def _payload(runs):
    sweeps = {"arap": {"dr_k": [], "broyden_alpha": []}}
    return B.results_payload(
        B.SETTINGS, sweeps, {"arap": {"k": 5.0, "alpha": 0.1}}, runs, 1.0, sweep_tasks=20
    )


def test_write_then_load_results_round_trips(tmp_path):
    runs = full_grid(TASKS)
    payload = _payload(runs)
    path = tmp_path / "results.json"
    B.write_results(payload, str(path))
    back = B.load_results(str(path))
    assert back["results"] == runs
    assert B.Settings.from_dict(back["settings"]) == B.SETTINGS
    assert back["sweep_setup"] == {
        "tasks": 20,
        "k_values": list(B.K_VALUES),
        "alpha_values": list(B.ALPHA_VALUES),
    }


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda p: p.pop("sweeps") and p.pop("table"), "lacks sweeps, table"),
        (lambda p: p["results"][0].pop("steps"), "run 0 must have the keys"),
        (lambda p: p["results"][1].update(extra=1), "run 1 must have the keys"),
        (lambda p: p["results"][2].update(steps="12"), "run 2 has a non-integer 'steps'"),
        (lambda p: p["results"][0].update(success=1), "non-boolean 'success'"),
        (lambda p: p["results"][0].update(final_error=None), "non-numeric 'final_error'"),
        (lambda p: p["settings"].pop("EA"), "benchmark settings must be a dict"),
        (lambda p: p["settings"]["loop"].update(steps=2.5), "steps must be a whole number"),
        (lambda p: p.update(results={}), "'results' must be a list"),
    ],
)
def test_load_results_checks_the_schema(tmp_path, damage, message):
    payload = json.loads(json.dumps(_payload(full_grid(TASKS))))
    damage(payload)
    path = tmp_path / "results.json"
    path.write_text(json.dumps(payload))
    with pytest.raises(ValueError, match=message):
        B.load_results(str(path))


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda d: d.pop("servoed"), "missing \\['servoed'\\]"),
        (lambda d: d.update(colour="red"), "unknown \\['colour'\\]"),
        (lambda d: d.update(id="3"), "'id' has the wrong type"),
        (lambda d: d.update(plant="fem"), "unknown plant"),
    ],
)
def test_load_tasks_checks_every_task(tmp_path, damage, message):
    path = tmp_path / "tasks.json"
    B.save_tasks(TASKS["arap"], str(path))
    data = json.loads(path.read_text())
    damage(data[1])
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="task 1: .*" + message):
        B.load_tasks(str(path))


@pytest.mark.parametrize("plant,controller", list(product(["arap"], ["asap", "dr"])))
def test_a_stored_run_survives_json_and_reruns_the_same(plant, controller):
    """What the chapter's re-run check relies on: a Result written to JSON and read
    back is ``same_result`` as a fresh run, and a changed metric is noticed."""
    task = B.Task(0, plant, "ends", 0.0, [20], [0, 39], None, [], [], [[0.5, 0.05]])
    stored = json.loads(
        json.dumps(
            asdict(
                B.run_one(
                    task, controller, "noise", params={"k": 5.0} if controller == "dr" else {}
                )
            )
        )
    )
    fresh = asdict(B.run_one(task, controller, "noise", params=stored["params"]))
    assert B.same_result(stored, fresh)
    assert not B.same_result(stored, {**fresh, "steps": fresh["steps"] + 1})
    assert not B.same_result(stored, {**fresh, "final_error": fresh["final_error"] * 1.01})


def test_replay_returns_the_record_of_the_same_run():
    task = B.Task(1, "arap", "pose", 0.5, [12, 25], None, [[38, 39]], [0, 1], [], [])
    rest = task.rest()
    task.targets = (rest[[12, 25]] + [[0.0, 0.02], [0.01, 0.03]]).tolist()
    result, rec = B.replay(task, "dr", "delay", params={"k": 2.0})
    again = B.run_one(task, "dr", "delay", params={"k": 2.0})
    assert B.same_result(asdict(result), asdict(again))
    assert rec.steps == result.steps and rec.converged == result.success
    # the metrics are those of the record: final error (eq. 17) and the gripper path
    assert np.isclose(rec.point_errors()[-1].max(), result.final_error, rtol=1e-12)
    centre = rec.grippers[:, :2]
    assert np.isclose(np.hypot(*np.diff(centre, axis=0).T).sum(), result.path_length, rtol=1e-12)
