"""The declared benchmark's analysis (:mod:`asapbook.benchmark.verdicts`) on made-up runs
whose outcomes are set task by task, so that every count, verdict and rate is known."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

from asapbook import benchmark as B
from asapbook.benchmark import declared as D
from asapbook.benchmark import verdicts as V
from asapbook.stats import mcnemar, wilson_interval

N = 200  # tasks per rod, as in the benchmark


def run(plant, task, controller, condition, ok, *, settled=(None, None), steps=None,
        family="line-ends", choice=None):  # fmt: skip
    """A stored run of the declared rule: success ``ok`` (arrived by step 100)."""
    steps = steps if steps is not None else (100 if ok else 1200)
    return {
        "plant": plant, "task": task, "controller": controller, "condition": condition,
        "family": family, "success": ok, "steps": steps,
        "settled": [[tol, s] for tol, s in zip(D.SWEEP, settled, strict=True)],
        "choice": choice,
    }  # fmt: skip


def landscape(rates: dict[str, int], plants=B.PLANTS, conds=D.PRIMARY_CONDITIONS, seed=0):
    """Runs in which controller c succeeds on the first ``rates[c]`` tasks of a random
    order shared by all controllers (so that their successes nest)."""
    rng = np.random.default_rng(seed)
    runs = []
    for p in plants:
        for cond in conds:
            order = rng.permutation(N)
            for c, k in rates.items():
                for rank, task in enumerate(order):
                    runs.append(run(p, int(task), c, cond, rank < k))
    return runs


def test_outcomes_are_in_task_order_and_judge_a_budget_and_a_swept_tolerance():
    runs = [
        run("arap", 2, "asap", "clean", True, steps=350, settled=(340, 330)),
        run("arap", 0, "asap", "clean", False, settled=(900, 800)),
        run("arap", 1, "asap", "clean", True, settled=(100, 100)),
        run("arap", 1, "asap", "noise", False),
        run("arap", 1000, "asap", "clean", True, family="yu2023"),
    ]
    ids, ok = V.outcomes(runs, "arap", "asap", "clean")
    assert ids.tolist() == [0, 1, 2] and ok.tolist() == [False, True, True]
    assert V.outcomes(runs, "arap", "asap", "clean", budget=300)[1].tolist() == [False, True, False]
    assert V.outcomes(runs, "arap", "asap", "clean", tol=0.003)[1].tolist() == [True, True, True]
    assert V.outcomes(runs, "arap", "asap", "clean", 850, 0.002)[1].tolist() == [False, True, True]
    assert V.outcomes(runs, "arap", "asap", "clean", families=("yu2023",))[0].tolist() == [1000]
    with pytest.raises(ValueError, match="no run of oracle"):
        V.outcomes(runs, "arap", "oracle", "clean")
    with pytest.raises(ValueError, match="ran twice"):
        V.outcomes(runs + runs[:1], "arap", "asap", "clean")


def test_the_family_table_holds_the_declared_tests_with_holm_over_the_primary_ones():
    rates = {"asap": 100, "asap-adaptive": 180, "broyden": 50, "broyden-safe": 150,
             "oracle": 185, D.DEPLOYED: 185}  # fmt: skip
    runs = landscape(rates)
    rows = V.family_table(runs)
    assert len(rows) == len(D.PRIMARY) + len(V.SECONDARY)
    primary = [r for r in rows if r.kind == "primary"]
    assert len(primary) == 30
    # nested successes: deployed vs ASAP has 85 discordant tasks, all the deployed one's
    row = next(r for r in primary if r.label == f"arap, clean: {D.DEPLOYED} vs asap")
    assert (row.b10, row.b01, row.n) == (85, 0, N)
    assert math.isclose(row.p, mcnemar([True] * 85, [False] * 85)["p"])
    # every rod and condition has its own task order: 30 distinct, informative tests
    assert {r.family_size for r in primary} == {30}
    assert all(r.holm_p is not None and r.holm_p >= r.p for r in primary)
    assert row.verdict == f"{D.DEPLOYED} succeeds more"
    ni = next(r for r in primary if r.label == f"mujoco, noise: {D.DEPLOYED} not worse than oracle")
    assert (ni.b10, ni.b01) == (0, 0) and ni.verdict == f"{D.DEPLOYED} non-inferior to oracle"
    # no discordant task of 200: Tango's statistic is sqrt(n m / (1 - m)), kept in the family
    assert math.isclose(ni.p, norm.sf(math.sqrt(N * D.MARGIN / (1 - D.MARGIN))), rel_tol=1e-6)
    assert ni.holm_p <= 30 * ni.p < D.ALPHA
    assert all(r.kind == "secondary" and "secondary" in r.note for r in rows[30:])


def test_the_deployed_goal_needs_both_halves():
    names = {D.DEPLOYED: "deployed", "asap": "ASAP", "oracle": "oracle"}
    good = {"asap": 100, "asap-adaptive": 185, "broyden": 50, "broyden-safe": 150,
            "oracle": 185, D.DEPLOYED: 185}  # fmt: skip
    goal = V.deployed_goal(V.family_table(landscape(good), names=names), names)
    assert set(goal) == {(p, c) for p in B.PLANTS for c in D.PRIMARY_CONDITIONS}
    assert all(g["met"] and g["above_asap"] for g in goal.values())
    assert all(set(g["non_inferior"]) == {"asap-adaptive", "broyden-safe", "oracle"}
               for g in goal.values())  # fmt: skip
    # far below the oracle: non-inferiority not shown, the goal missed
    bad = dict(good, oracle=200, **{D.DEPLOYED: 120})
    goal = V.deployed_goal(V.family_table(landscape(bad), names=names), names)
    assert not any(g["met"] for g in goal.values())
    assert not any(g["non_inferior"]["oracle"] for g in goal.values())


def test_the_tolerance_sweep_counts_each_tolerance_with_its_wilson_interval():
    runs = [
        run("elastic", k, "oracle", "noise", k < 3, settled=(1100 if k < 6 else None, 200))
        for k in range(10)
    ]
    sweep = V.tolerance_sweep(runs, "elastic", "oracle", "noise")
    assert [s["tol"] for s in sweep] == list(V.TOLERANCES) == [0.001, 0.002, 0.003]
    assert [s["successes"] for s in sweep] == [3, 6, 10]
    assert sweep[0]["lo"], sweep[0]["hi"] == wilson_interval(3, 10)
    assert [s["successes"] for s in V.tolerance_sweep(runs, "elastic", "oracle", "noise", 1000)] \
        == [3, 0, 10]  # fmt: skip


def test_verdict_changes_set_the_first_verdict_beside_the_second():
    # first benchmark: ASAP far better than Broyden under noise on the ARAP rod; second: equal
    first = landscape({"asap": 150, "asap-adaptive": 150, "broyden": 50, "oracle": 150},
                      plants=["arap"])  # fmt: skip
    family = [(p, c, a, b) for p, c, a, b in V.FIRST_PAIRS if p == "arap"]
    second = landscape({"asap": 150, "asap-adaptive": 150, "broyden": 150, "broyden-safe": 150,
                        "oracle": 150, D.DEPLOYED: 150})  # fmt: skip
    rows = V.family_table(second)
    chosen = {"arap": {c: {"gain": 1.0} for c in ("asap", "asap-adaptive", "broyden", "oracle")}}
    moved = {**chosen["arap"], "broyden": {"gain": 2.0}}
    out = V.verdict_changes(first, family, rows, chosen, {"arap": moved}, pairs=family)
    assert len(out) == 6
    b = next(r for r in out if r["b"] == "broyden" and r["condition"] == "noise")
    assert b["first"] == "asap" and b["second"] == "no detectable difference" and b["changed"]
    assert not b["same_params"] and b["first_rates"] == (0.75, 0.25)
    o = next(r for r in out if r["b"] == "oracle" and r["condition"] == "clean")
    assert o["same_params"] and not o["changed"] and o["second_p"] is None  # identical
    with pytest.raises(ValueError, match="no test"):
        V.verdict_changes(first, family[:1], rows, chosen, chosen, pairs=family)


def _loop_run(**settings):
    """A run of the asap loop, stored as the benchmark stores one (its end only)."""
    import asap

    n = 12
    rest = asap.straight_rod(n, 1.0)
    rig = asap.Rig.both_ends(n)
    ctrl = asap.ShapeController(rest, [n // 2], rig)
    base = {"dt": 0.1, "steps": 300, "noise": 1e-3, "seed": 3}
    rec = asap.simulate(ctrl, asap.ARAPRod(rest, rig), rest[[n // 2]] + [[0.0, 0.03]],
                        **{**base, **settings})  # fmt: skip
    return rec, {"success": bool(rec.converged), "blocked": bool(rec.blocked),
                 "steps": rec.steps}  # fmt: skip


@pytest.mark.parametrize(
    ("settings", "outcome"),
    [
        ({"tol": 3e-3, "patience": 20}, "arrived"),
        ({"tol": 1e-6, "patience": 20}, "out of patience"),
        ({"tol": 1e-6}, "out of budget"),
        ({"tol": 1e-6, "patience": 400}, "out of budget"),
    ],
)
def test_a_run_ended_without_progress_is_told_from_its_stored_fields(settings, outcome):
    rec, stored = _loop_run(**settings)
    assert rec.outcome == outcome
    assert V.ended_without_progress(stored, budget=300) == (outcome == "out of patience")


def test_a_blocked_run_did_not_end_for_want_of_progress():
    stored = {"success": False, "blocked": True, "steps": 12}
    assert not V.ended_without_progress(stored, budget=300)
    assert V.ended_without_progress({**stored, "blocked": False}, budget=300)
    assert not V.ended_without_progress({**stored, "blocked": False, "steps": 300}, budget=300)


def _before(rows, chosen):
    return {"fields": ["plant", "task", "controller", "condition", "success", "steps"],
            "runs": rows, "chosen": chosen}  # fmt: skip


def test_rule_cost_counts_the_arrivals_the_rule_stopped_and_what_breaks_the_cut():
    params = {"arap": {"asap": {"gain": 1.0}}}
    now = [
        {"plant": "arap", "task": 0, "controller": "asap", "condition": "clean",
         "success": True, "steps": 300, "blocked": False},  # arrived in both, same step
        {"plant": "arap", "task": 1, "controller": "asap", "condition": "clean",
         "success": False, "steps": 250, "blocked": False},  # stopped; arrived at 900 before
        {"plant": "arap", "task": 2, "controller": "asap", "condition": "clean",
         "success": False, "steps": 400, "blocked": False},  # stopped; failed before too
        {"plant": "arap", "task": 3, "controller": "asap", "condition": "clean",
         "success": False, "steps": 1200, "blocked": False},  # out of budget in both
        {"plant": "arap", "task": 4, "controller": "asap", "condition": "clean",
         "success": True, "steps": 500, "blocked": False},  # arrives only now: breaks the cut
    ]  # fmt: skip
    before = _before(
        [["arap", 0, "asap", "clean", True, 300], ["arap", 1, "asap", "clean", True, 900],
         ["arap", 2, "asap", "clean", False, 1200], ["arap", 3, "asap", "clean", False, 1200],
         ["arap", 4, "asap", "clean", False, 1200]],
        params,
    )  # fmt: skip
    (g,) = V.rule_cost(now, before, params, budget=1200)
    assert (g["tasks"], g["arrived_before"], g["arrived"]) == (5, 2, 2)
    assert (g["lost"], g["stopped"], g["broken"]) == (1, 2, 1)
    assert g["same_params"] is True
    # retuned: nothing is attributed to the rule
    (g,) = V.rule_cost(now, before, {"arap": {"asap": {"gain": 2.0}}}, budget=1200)
    assert g["same_params"] is False and g["lost"] is None and g["broken"] == 0
    assert (g["arrived_before"], g["arrived"], g["stopped"]) == (2, 2, 2)


def test_rule_cost_refuses_a_run_without_counterpart_or_a_bad_file():
    params = {"arap": {"asap": {"gain": 1.0}}}
    with pytest.raises(ValueError, match="no counterpart"):
        V.rule_cost([], _before([["arap", 0, "asap", "clean", True, 3]], params), params)
    with pytest.raises(ValueError, match="fields"):
        V.rule_cost([], {"runs": []}, params)
