"""Reading the stored benchmark: the results file, selections, tables, statistics, re-runs.

Most functions under test only read result dictionaries, so the tests build small
result lists by hand and compare with numbers worked out by hand: success within a
budget, textbook 95 % Wilson intervals for k successes in 10 trials, exact McNemar
p-values of hand-made discordant tables and their Holm adjustment. The last tests
run ``scripts/check_reproducibility.py`` on a tiny benchmark made here.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import json
import math
import re
import warnings
from itertools import product
from pathlib import Path

import numpy as np
import pytest

import asap
from asapbook import benchmark as B

ROOT = Path(__file__).resolve().parents[2]
SHORT = dataclasses.replace(B.SETTINGS, loop=B.SETTINGS.loop.replace(steps=40))

#: 95 % Wilson score intervals for k successes of 10, to four decimals, worked out by hand:
#: (p + z^2/2n +- z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n) with z = 1.96, e.g. for 8/10
#: (0.8 + 0.19207 +- 1.96 * 0.16001) / 1.38415 = 0.7167 +- 0.2266.
WILSON_10 = {0: (0.0, 0.2775), 5: (0.2366, 0.7634), 8: (0.4902, 0.9433), 10: (0.7225, 1.0)}


def run(plant="arap", task=0, controller="asap", condition="clean", success=True, steps=10, **kw):
    """A stored run, with every field a results file holds."""
    r = dict(
        task=task,
        plant=plant,
        family="line-ends",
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
        run_time_s=0.5,
        blocked=False,
        unsettled=0,
        split="test",
        params={},
    )
    r.update(kw)
    return r


def fake_task(i, plant, servoed=(10,), curvature=0.0, split="test"):
    return B.Task(
        i,
        plant,
        "line-ends",
        curvature,
        list(servoed),
        [0, 39],
        None,
        [],
        [[[0.0, 0.0], [0.9, 0.0]]],
        [[0.2 + 0.1 * j, 0.01] for j in range(len(servoed))],
        split,
    )


TASKS = {
    "arap": [fake_task(0, "arap"), fake_task(1, "arap", (5, 20), 1.2)],
    "elastic": [fake_task(0, "elastic", (5, 12, 30)), fake_task(1, "elastic")],
}


def full_grid(tasks, controllers=B.CONTROLLERS, conditions=B.CONDITIONS):
    return [
        run(p, t.id, c, cond, steps=5 + t.id)
        for p, ts in tasks.items()
        for t in ts
        for c in controllers
        for cond in conditions
    ]


def key(r):
    return (r["plant"], r["task"], r["controller"], r["condition"])


# --------------------------------------------------------------------------
# counting
# --------------------------------------------------------------------------


def test_success_at_counts_only_successes_within_the_budget():
    assert B.success_at(run(success=True, steps=300), 300)
    assert not B.success_at(run(success=True, steps=301), 300)
    assert B.success_at(run(success=True, steps=301), 1200)
    assert not B.success_at(run(success=False, steps=12), 1200)
    assert B.success_at(run(success=True, steps=B.STEP_BUDGET))  # default: the whole budget
    assert not B.success_at(run(success=True, steps=B.STEP_BUDGET + 1))


def test_summarise_counts_a_hand_made_list():
    results = [
        run("arap", 0, "asap", "clean", True, 10, final_error=1e-4, step_time_us=5.0),
        run("arap", 1, "asap", "clean", True, 500, final_error=3e-4, step_time_us=7.0),
        run("arap", 2, "asap", "clean", False, 1200, final_error=5e-2, step_time_us=6.0),
        run("arap", 0, "asap", "noise", False, 1200, final_error=2e-3),
        run("elastic", 0, "arap", "clean", True, 8, final_error=2e-4, sensed_nodes=40),
    ]
    rows = B.summarise(results)
    assert [(r["plant"], r["controller"], r["condition"]) for r in rows] == [
        ("arap", "asap", "clean"),
        ("arap", "asap", "noise"),
        ("elastic", "arap", "clean"),
    ]
    a, n, e = rows
    assert a["tasks"] == 3
    assert a["success_300"] == pytest.approx(1 / 3) and a["success_1200"] == pytest.approx(2 / 3)
    assert a["median_steps"] == 255.0  # over the successes: median(10, 500)
    assert a["median_final_error_mm"] == pytest.approx(0.3)  # over all runs, in mm
    assert a["median_step_time_us"] == 6.0 and a["sensed_nodes"] == 1
    assert n["success_300"] == n["success_1200"] == 0.0 and math.isnan(n["median_steps"])
    assert e["success_300"] == 1.0 and e["sensed_nodes"] == 40
    assert set(B.summarise(results, budgets=(50,))[0]) >= {"success_50"}


def test_select_grouped_and_success_rate():
    runs = [
        run(controller=c, condition=d, success=(c != "dr"))
        for c in ("asap", "dr", "oracle")
        for d in ("clean", "noise")
    ]
    assert len(B.select(runs, controller="dr")) == 2
    assert len(B.select(runs, controller=("asap", "oracle"), condition="noise")) == 2
    assert B.select(runs, controller={"asap"}, condition=["clean"]) == [runs[0]]
    assert B.select(runs, controller="broyden") == [] and B.select(runs) == runs
    g = B.grouped(runs[::-1], ("controller",))
    assert list(g) == [("asap",), ("dr",), ("oracle",)] and [len(v) for v in g.values()] == [2] * 3
    assert B.success_rate(runs) == pytest.approx(4 / 6)
    assert B.success_rate(B.select(runs, controller="dr")) == 0.0
    assert math.isnan(B.success_rate([]))


def test_blocked_means_the_strain_limit_ended_a_failed_run():
    assert B.is_blocked(run(success=False, steps=12, blocked=True))
    assert not B.is_blocked(run(success=False, steps=12, blocked=False))  # e.g. a short budget
    assert not B.is_blocked(run(success=True, steps=12, blocked=True))


def test_blocked_agrees_with_the_simulation_record():
    """A run that the strain limit stops, and one it does not: is_blocked on the stored
    metrics says what Record.blocked says."""
    n = B.SETTINGS.n
    rest = asap.arc_rod(n, B.SETTINGS.length, 0.0)
    # grippers at both ends; two servoed nodes 0.49 m apart along the rod asked to be 0.9 m
    # apart: the controller pulls, and the force-limited robot must stop
    far = B.Task(
        0,
        "arap",
        "line-ends",
        0.0,
        [10, 29],
        [0, n - 1],
        None,
        [],
        [[[0, 0], [1, 0]]],
        [[0.0, 0.1], [0.9, 0.1]],
    )
    near = dataclasses.replace(far, targets=(rest[[10, 29]] + 0.01).tolist())
    runs = [B.replay(t, "asap", "clean") for t in (far, near)]
    results = [dataclasses.asdict(r) for r, _ in runs]
    assert [rec.blocked for _, rec in runs] == [True, False]
    assert [B.is_blocked(r) for r in results] == [True, False]
    assert not results[0]["success"] and results[0]["steps"] < B.STEP_BUDGET


def test_missing_runs_finds_gaps_duplicates_and_strangers():
    runs = full_grid(TASKS)
    assert len(runs) == 4 * len(B.CONTROLLERS) * len(B.CONDITIONS)
    assert B.missing_runs(runs, TASKS) == ([], [])
    gone = runs.pop(7)
    assert B.missing_runs(runs, TASKS) == ([key(gone)], [])
    runs.append(dict(runs[0]))
    runs.append(run("arap", 5, "asap", "clean"))  # a task that is not in the suite
    missing, extra = B.missing_runs(runs, TASKS)
    assert missing == [key(gone)] and extra == [key(runs[0]), ("arap", 5, "asap", "clean")]
    # a subset of controllers and conditions: the others are strangers
    small = full_grid(TASKS, ("asap", "dr"), ("clean",))
    assert B.missing_runs(small, TASKS, ("asap", "dr"), ("clean",)) == ([], [])
    missing, extra = B.missing_runs(small, TASKS, ("asap",), ("clean",))
    assert missing == [] and len(extra) == 4 and {k[2] for k in extra} == {"dr"}


def test_with_task_fields_joins_the_task_of_the_same_split():
    runs = [run("arap", 1), run("elastic", 0), run("elastic", 1)]
    out = B.with_task_fields(runs, TASKS)
    assert [(r["n_servoed"], r["curved"]) for r in out] == [(2, True), (3, False), (1, False)]
    assert "n_servoed" not in runs[0]  # the input is not changed
    # the tuning suite numbers its tasks from 0 too: a test run joins its test task,
    # wherever the tuning tasks are in the list
    tuning = [
        fake_task(0, "arap", (5, 10, 15, 20), 0.7, "tuning"),
        fake_task(1, "arap", (7,), 0.0, "tuning"),
    ]
    for order in (TASKS["arap"] + tuning, tuning + TASKS["arap"]):
        out = B.with_task_fields([run("arap", 0), run("arap", 1)], {"arap": order})
        assert [(r["n_servoed"], r["curved"]) for r in out] == [(1, False), (2, True)]


def test_pick_reruns_is_seeded_cheap_and_covers_every_plant_and_controller():
    tasks = {p: [fake_task(0, p), fake_task(1, p)] for p in B.PLANTS}
    runs = full_grid(tasks)
    for r, s in zip(runs, np.random.default_rng(3).integers(1, 300, len(runs))):
        r["steps"] = int(s)
    picks = B.pick_reruns(runs, 10, seed=4, max_steps=150)
    assert picks == B.pick_reruns(runs, 10, seed=4, max_steps=150)
    assert picks != B.pick_reruns(runs, 10, seed=5, max_steps=150)
    # the seed orders the groups too (ties are broken at random), not only the run in a group
    firsts = {
        (r["plant"], r["controller"], r["condition"])
        for s in range(10)
        for r in B.pick_reruns(runs, 1, seed=s, max_steps=150)
    }
    assert len(firsts) > 1
    assert len(picks) == 10 and all(p["steps"] <= 150 for p in picks)
    assert all(any(p is r for r in runs) for p in picks)  # stored runs, not copies
    groups = [(p["plant"], p["controller"], p["condition"]) for p in picks]
    assert len(set(groups)) == 10  # never the same group twice while others are left
    # 7 picks are enough to see every controller, every plant and every condition
    first = groups[: len(B.CONTROLLERS)]
    assert {g[1] for g in first} == set(B.CONTROLLERS)
    assert {g[0] for g in first} == set(B.PLANTS)
    assert {g[2] for g in first} == set(B.CONDITIONS)
    # more picks than cheap groups: one run of each group
    cheap = {(r["plant"], r["controller"], r["condition"]) for r in runs if r["steps"] <= 150}
    every = B.pick_reruns(runs, 1000, seed=0, max_steps=150)
    assert len(every) == len(cheap) and {g[:1] + g[2:4] for g in map(key, every)} <= cheap
    assert B.pick_reruns(runs, 3, max_steps=0) == []


# --------------------------------------------------------------------------
# tables and tests
# --------------------------------------------------------------------------


def headline_runs():
    """arap, clean: asap 5 of 10 within 300 steps and 8 of 10 within 1200; DR 10 of 10 at
    40 steps; the oracle none. Noise runs (all fast successes) must not count."""
    runs = []
    for t in range(10):
        # the slow successes first: a median of the first few would not be 100
        steps, ok = (600, True) if t < 3 else (100, True) if t < 8 else (1200, False)
        runs.append(run("arap", t, "asap", "clean", ok, steps))
        runs.append(run("arap", t, "asap", "noise", True, 10))
        runs.append(run("arap", t, "dr", "clean", True, 40))
        runs.append(run("arap", t, "oracle", "clean", False, 1200))
    return runs


def cell(k, n=10):
    lo, hi = WILSON_10[k]
    return f"{100 * k // n} % [{round(100 * lo)}–{round(100 * hi)}]"


def test_headline_cells_counted_by_hand():
    table = B.headline(
        headline_runs(),
        plants=("arap", "elastic"),
        controllers=("asap", "broyden", "dr", "oracle"),
        plant_labels={"arap": "ARAP rod"},
        controller_labels={"dr": "DR"},
    )
    assert table.header == [
        "plant",
        "controller",
        "success ≤ 300 steps",
        "success ≤ 1200 steps",
        "median steps",
        "tasks",
    ]
    assert [r[:2] for r in table.rows] == [
        ["ARAP rod", "asap"],
        ["ARAP rod", "DR"],
        ["ARAP rod", "oracle"],
    ]
    asap_row, dr_row, oracle_row = table.rows
    assert asap_row[2:4] == ["50 % [24–76]", "80 % [49–94]"] == [cell(5), cell(8)]
    assert dr_row[2:] == ["100 % [72–100]", "100 % [72–100]", "40 [40–40]", "10"]
    assert oracle_row[2:] == ["0 % [0–28]", "0 % [0–28]", "–", "10"]
    # asap's successes: five at 100 steps and three at 600, median 100. A resampled median
    # of 8 is the mean of its 4th and 5th values: 100 if X >= 5 of the 8 draws are 100s,
    # 350 if X = 4, 600 if X <= 3, X ~ Bin(8, 5/8): P(X >= 5) = 0.651, P(X <= 3) = 0.137.
    # Both exceed 2.5 % by far, so the 95 % percentile interval is [100, 600].
    assert asap_row[4] == "100 [100–600]"
    assert asap_row[5] == "10"
    # another condition, another count; a single budget gives one success column
    noise = B.headline(headline_runs(), plants=("arap",), condition="noise", budgets=(300,))
    assert noise.rows == [["arap", "asap", "100 % [72–100]", "10 [10–10]", "10"]]


def test_budget_curve_has_textbook_wilson_bands():
    curve = B.budget_curve(
        B.select(headline_runs(), controller="asap", condition="clean"), (50, 300, 1200)
    )
    assert curve["n"] == 10
    assert list(curve["budget"]) == [50, 300, 1200]
    assert curve["rate"] == pytest.approx([0.0, 0.5, 0.8])
    assert curve["lo"] == pytest.approx([WILSON_10[k][0] for k in (0, 5, 8)], abs=5e-5)
    assert curve["hi"] == pytest.approx([WILSON_10[k][1] for k in (0, 5, 8)], abs=5e-5)
    full = B.budget_curve(B.select(headline_runs(), controller="dr"), (1200,))
    assert full["rate"][0] == 1.0 and full["lo"][0] == pytest.approx(0.7225, abs=5e-5)
    assert full["hi"][0] == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(ValueError, match="at least one run"):
        B.budget_curve([], (300,))


def paired_runs():
    """Ten arap tasks, clean. asap against DR: 6 tasks only asap solves, 1 only DR solves
    (b10 = 6, b01 = 1); against Broyden: 8 only asap (b10 = 8, b01 = 0); against the
    oracle: 2 each way. DR solves task 9 only after 500 steps."""
    asap_ok = [True] * 8 + [False] * 2
    dr_ok = [False] * 6 + [True, True, False, True]
    broyden_ok = [False] * 8 + [False, False]
    oracle_ok = [False, False, True, True, True, True, True, True, True, True]
    runs = []
    for t in range(10):
        runs.append(run(task=t, controller="asap", success=asap_ok[t], steps=50))
        runs.append(run(task=t, controller="dr", success=dr_ok[t], steps=500 if t == 9 else 50))
        runs.append(run(task=t, controller="broyden", success=broyden_ok[t], steps=1200))
        runs.append(run(task=t, controller="oracle", success=oracle_ok[t], steps=80))
        runs.append(run("elastic", t, "asap", success=False, steps=1200))  # other plant: ignored
    return runs


def test_paired_tests_by_hand():
    pairs = [
        ("arap", "clean", "asap", "dr"),
        ("arap", "clean", "asap", "broyden"),
        ("arap", "clean", "asap", "oracle"),
        ("arap", "clean", "broyden", "asap"),  # the same as the second, the other way round
    ]
    rows = B.paired_tests(paired_runs(), pairs)
    assert [(r["b10"], r["b01"], r["n"]) for r in rows] == [
        (6, 1, 10),
        (8, 0, 10),
        (2, 2, 10),
        (0, 8, 10),
    ]
    # exact two-sided binomial p-values with p = 1/2 on the discordant tasks:
    # 6 of 7: 2 (1 + 7) / 2^7; 8 of 8: 2 / 2^8; 2 of 4: 1
    p = [16 / 128, 2 / 256, 1.0, 2 / 256]
    assert [r["p"] for r in rows] == pytest.approx(p, rel=1e-12)
    # Holm over the four: sorted 2/256, 2/256, 1/8, 1 times 4, 3, 2, 1, running maximum
    holm = [max(4 * 2 / 256, 2 * 1 / 8), 4 * 2 / 256, 1.0, 4 * 2 / 256]
    assert holm == [0.25, 0.03125, 1.0, 0.03125]
    assert [r["p_holm"] for r in rows] == pytest.approx(holm, rel=1e-12)
    assert [r["verdict"] for r in rows] == [
        "no detectable difference",
        "asap",
        "no detectable difference",
        "asap",
    ]
    assert (rows[0]["rate_a"], rows[0]["rate_b"]) == (0.8, 0.3)
    assert (rows[1]["rate_a"], rows[1]["rate_b"]) == (0.8, 0.0)
    # within 300 steps DR does not solve task 9: the table becomes b10 = 6, b01 = 0
    short = B.paired_tests(paired_runs(), pairs[:1], budget=300)
    assert (short[0]["b10"], short[0]["b01"]) == (6, 0)
    assert short[0]["p"] == pytest.approx(2 / 64) and short[0]["p_holm"] == short[0]["p"]
    assert short[0]["verdict"] == "asap"  # 1/32 < 0.05 with one test
    assert B.paired_tests(paired_runs(), pairs[:1], budget=300, alpha=0.01)[0]["verdict"] == (
        "no detectable difference"
    )
    assert B.paired_tests(paired_runs(), []) == []


def test_paired_tests_refuse_runs_on_different_tasks():
    runs = [r for r in paired_runs() if not (r["controller"] == "dr" and r["task"] == 3)]
    with pytest.raises(ValueError, match="asap and dr were not run on the same arap tasks"):
        B.paired_tests(runs, [("arap", "clean", "asap", "dr")])
    with pytest.raises(ValueError, match="not run on the same"):
        B.paired_tests(paired_runs(), [("arap", "noise", "asap", "dr")])  # no such runs


# --------------------------------------------------------------------------
# the results file
# --------------------------------------------------------------------------


def payload(runs=None, controllers=("asap", "dr")):
    runs = full_grid(TASKS, controllers) if runs is None else runs
    chosen = {p: {c: {"gain": 1.0} for c in controllers} for p in TASKS}
    sweeps = {
        p: {
            c: {"gain": [{"value": 1.0, "success_rate": 1.0, "median_final_error": 1e-4}]}
            for c in controllers
        }
        for p in TASKS
    }
    return B.results_payload(
        SHORT,
        sweeps,
        chosen,
        runs,
        12.5,
        tuning_tasks=3,
        plants=list(TASKS),
        controllers=list(controllers),
        tuning_time_s=2.5,
    )


def test_results_payload_holds_what_it_was_given():
    runs = full_grid(TASKS, ("asap", "dr"))
    p = payload(runs)
    assert set(B.RESULT_KEYS) <= set(p)
    assert p["results"] is runs and p["table"] == B.summarise(runs)
    assert B.Settings.from_dict(p["settings"]) == SHORT and p["success_tol"] == SHORT.loop.tol
    assert p["budgets"] == list(B.BUDGETS) and p["conditions"] == B.CONDITIONS
    assert p["plants"] == ["arap", "elastic"] and p["controllers"] == ["asap", "dr"]
    assert p["tuning_setup"] == {
        "tasks": 3,
        "seeds": {"tuning": B.TUNING_SEED, "test": B.TEST_SEED},
        "conditions": list(B.TUNING_CONDITIONS),
        "steps": B.TUNING_STEPS,
        "grids": {
            "asap": {"gain": [0.5, 1.0, 2.0]},
            "dr": {"gain": [0.5, 1.0, 2.0], "k": [1.0, 2.0, 5.0, 10.0]},
        },
    }
    assert (p["wall_time_s"], p["tuning_time_s"]) == (12.5, 2.5)
    assert p["machine"]["numpy"] == np.__version__


def test_write_then_load_results_round_trips(tmp_path):
    p = payload()
    path = tmp_path / "results.json"
    B.write_results(p, str(path))
    back = B.load_results(str(path))
    assert back == json.loads(json.dumps(p))
    assert back["results"] == p["results"] and back["chosen"] == p["chosen"]
    assert B.Settings.from_dict(back["settings"]) == SHORT


def damaged(change):
    p = json.loads(json.dumps(payload()))
    change(p)
    return p


@pytest.mark.parametrize("missing", B.RESULT_KEYS)
def test_load_results_names_a_missing_key(tmp_path, missing):
    path = tmp_path / "results.json"
    path.write_text(json.dumps(damaged(lambda p: p.pop(missing))))
    with pytest.raises(ValueError, match=f"is not a benchmark results file: it lacks {missing}$"):
        B.load_results(str(path))


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda p: p.update(plants="arap"), "'plants' must be a list of plant names"),
        (lambda p: p.update(controllers=["asap", 3]), "'controllers' must be a list of controller"),
        (lambda p: p.update(budgets=[300.0, 1200]), "'budgets' must be a list of step counts"),
        (lambda p: p.update(success_tol="1e-3"), "'success_tol' must be a number"),
        (lambda p: p.update(chosen=[]), "'chosen' must be a dict"),
        (lambda p: p.update(sweeps=None), "'sweeps' must be a dict"),
        (lambda p: p.update(conditions=["clean"]), "'conditions' must be a dict"),
        (lambda p: p.update(table={}), "'table' must be a list"),
        (lambda p: p.update(results={}), "'results' must be a list"),
        (lambda p: p["tuning_setup"].pop("seeds"), "'tuning_setup' must give"),
        (lambda p: p["results"][0].pop("steps"), "run 0 must have the keys"),
        (lambda p: p["results"][1].update(extra=1), "run 1 must have the keys"),
        (lambda p: p["results"][2].update(steps="12"), "run 2 has a non-integer 'steps'"),
        (lambda p: p["results"][2].update(task=True), "run 2 has a non-integer 'task'"),
        (lambda p: p["results"][0].update(success=1), "run 0 has a non-boolean 'success'"),
        (lambda p: p["results"][0].update(blocked=None), "run 0 has a non-boolean 'blocked'"),
        (lambda p: p["results"][1].update(unsettled=0.5), "run 1 has a non-integer 'unsettled'"),
        (lambda p: p["results"][3].update(final_error=None), "run 3 has a non-numeric 'final_"),
        (lambda p: p["results"][2].update(run_time_s="1 s"), "run 2 has a non-numeric 'run_time"),
        (lambda p: p["settings"].pop("EA"), "benchmark settings must be a dict"),
        (lambda p: p["settings"]["loop"].update(steps=2.5), "steps must be a whole number"),
    ],
)
def test_load_results_names_a_wrong_type(tmp_path, damage, message):
    path = tmp_path / "results.json"
    path.write_text(json.dumps(damaged(damage)))
    with pytest.raises(ValueError, match=re.escape(message)):
        B.load_results(str(path))


def test_write_results_checks_before_writing(tmp_path):
    path = tmp_path / "results.json"
    with pytest.raises(ValueError, match="it lacks table"):
        B.write_results(damaged(lambda p: p.pop("table")), str(path))
    assert not path.exists()
    with pytest.raises(ValueError, match="a JSON object was expected"):
        B.write_results([], str(path))


def test_same_result_compares_every_deterministic_field_and_nothing_else():
    assert set(B.DETERMINISTIC_FIELDS) <= {f.name for f in dataclasses.fields(B.Result)}
    assert not set(B.TIMING_FIELDS) & set(B.DETERMINISTIC_FIELDS)
    assert set(B.TIMING_FIELDS) <= {f.name for f in dataclasses.fields(B.Result)}
    a = run(steps=12, final_error=1e-4, path_length=0.3, max_stretch=0.01, sensed_nodes=2)
    assert B.same_result(a, dict(a, step_time_us=99.0, run_time_s=5.0))  # timings may differ
    assert B.same_result(a, dict(a, final_error=1e-4 * (1 + 1e-9)))  # round-off
    changes = {
        "success": False,
        "steps": 13,
        "final_error": 2e-4,
        "path_length": 0.31,
        "max_stretch": 0.02,
        "max_compression": 0.001,
        "sensed_nodes": 40,
        "blocked": True,
        "unsettled": 3,
    }
    # the fields of the arrival rule are compared where both runs have them
    # (tests/asapbook/test_benchmark_declared.py)
    assert set(changes) == set(B.DETERMINISTIC_FIELDS) - set(B.LATER_FIELDS)
    for k, v in changes.items():
        assert not B.same_result(a, dict(a, **{k: v})), k


def test_a_stored_run_survives_json_and_reruns_the_same():
    """What the re-run check relies on: a Result written to JSON and read back is
    same_result as a fresh run, and a changed metric is noticed."""
    task = B.Task(
        0, "arap", "line-pose", 0.5, [12, 25], None, [[38, 39]], [0, 1], [[[0, 0, 0]]], []
    )
    task.targets = (task.rest()[[12, 25]] + [[0.0, 0.02], [0.01, 0.03]]).tolist()
    for controller, params in product(["asap-adaptive", "dr"], [{"gain": 2.0}]):
        stored = json.loads(
            json.dumps(dataclasses.asdict(B.run_one(task, controller, "noise", SHORT, params)))
        )
        fresh = dataclasses.asdict(B.run_one(task, controller, "noise", SHORT, stored["params"]))
        assert B.same_result(stored, fresh) and stored["params"] == params
        assert not B.same_result(stored, {**fresh, "final_error": fresh["final_error"] * 1.01})


# --------------------------------------------------------------------------
# scripts/check_reproducibility.py
# --------------------------------------------------------------------------


def load_script():
    spec = importlib.util.spec_from_file_location(
        "check_reproducibility", ROOT / "scripts" / "check_reproducibility.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def small_benchmark():
    """A tiny benchmark: one plant, two controllers, two test tasks and one tuning task."""
    with warnings.catch_warnings():  # this process's BLAS threads: fine for a tiny benchmark
        warnings.filterwarnings("ignore", "run_suite runs in this process", RuntimeWarning)
        tuning, test, stored = B.run_suite(
            2, 1, workers=1, settings=SHORT, log=None, plants=["arap"], controllers=["asap", "dr"]
        )
    return tuning, test, json.loads(json.dumps(stored))


def write_benchmark(folder: Path, small_benchmark, change=None) -> Path:
    """The files scripts/run_benchmark.py writes: the task suites and results.json."""
    tuning, test, stored = small_benchmark
    folder.mkdir(exist_ok=True)
    for plant in test:
        B.save_tasks(tuning[plant] + test[plant], str(folder / f"tasks_{plant}.json"))
    stored = json.loads(json.dumps(stored))
    if change is not None:
        change(stored)
    B.write_results(stored, str(folder / "results.json"))
    return folder


def test_check_reproducibility_reproduces_a_small_benchmark(tmp_path, small_benchmark, capsys):
    script = load_script()
    folder = write_benchmark(tmp_path / "bench", small_benchmark)
    assert len(small_benchmark[2]["results"]) == 2 * 2 * len(B.CONDITIONS)
    assert script.main(["--data", str(folder), "--runs", "4"]) == 0
    out = capsys.readouterr().out
    assert "re-running 4 of 12 stored runs" in out
    assert "4 of 4 runs reproduced in every deterministic field (100.0 %)" in out


def test_check_reproducibility_fails_on_a_changed_run(tmp_path, small_benchmark, capsys):
    script = load_script()

    def slower(stored):  # every asap run under noise "took" one step more (or less, at the budget)
        budget = stored["settings"]["loop"]["steps"]
        for r in stored["results"]:
            if (r["controller"], r["condition"]) == ("asap", "noise"):
                r["steps"] += 1 if r["steps"] < budget else -1

    folder = write_benchmark(tmp_path / "bench", small_benchmark, slower)
    # six (plant, controller, condition) groups: --runs 6 re-makes one run of each
    assert script.main(["--data", str(folder), "--runs", "6", "--max-steps", "1000"]) == 1
    out = capsys.readouterr().out
    assert "5 of 6 runs reproduced" in out
    assert len(re.findall("DIFFERENT: arap task [01] asap noise", out)) == 1


def test_check_reproducibility_explains_missing_or_bad_files(tmp_path, small_benchmark, capsys):
    script = load_script()
    assert script.main(["--data", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err
    assert "no results file at" in err and "run_benchmark.py" in err
    folder = write_benchmark(tmp_path / "bench", small_benchmark)
    (folder / "tasks_arap.json").unlink()
    assert script.main(["--data", str(folder)]) == 2
    assert "no task file" in capsys.readouterr().err
    old = json.loads((folder / "results.json").read_text())
    del old["tuning_setup"]  # a results file of the old layout
    (folder / "results.json").write_text(json.dumps(old))
    assert script.main(["--data", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "cannot be checked" in err and "it lacks tuning_setup" in err
    write_benchmark(folder, small_benchmark)
    assert script.main(["--data", str(folder), "--max-steps", "0"]) == 2
    assert "no stored run of at most 0 steps" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        script.main(["--runs", "0"])
