"""asapbook.experiments.prediction: the offline predictor scored against the loops."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import asap
from asapbook import benchmark as B
from asapbook.experiments import prediction as P
from asapbook.experiments import validity_map as V

ROOT = Path(__file__).resolve().parents[2]


def row(
    arrived, predicted, score, plant="arap", law=11, criterion=None, reason=None, blocked=False
):
    reason = reason or ("arrives" if predicted else "stalls")
    return {
        "arrived": arrived, "predicted": predicted, "score": score, "plant": plant, "law": law,
        "plant_criterion": criterion, "reason": reason, "blocked": blocked,
    }  # fmt: skip


def test_metrics_count_what_they_say():
    rows = [
        row(True, True, 1.0),  # hit
        row(True, True, 0.5),  # hit
        row(True, False, -0.2),  # miss: an arrival predicted to fail
        row(False, False, -1.0),  # hit
        row(False, True, 0.1),  # miss: a failure predicted to arrive
        row(True, None, 0.0, reason="undecided"),  # undecided: a miss
    ]
    m = P.metrics(rows)
    assert (m["n"], m["arrived"], m["agree"], m["undecided"]) == (6, 4, 3, 1)
    assert m["sensitivity"] == pytest.approx(2 / 4) and m["specificity"] == pytest.approx(1 / 2)
    assert m["balanced_accuracy"] == pytest.approx(0.5)
    # AUC by hand: arrivals' scores 1, 0.5, -0.2, 0 against failures' -1, 0.1:
    # pairs won 2 + 2 + 1 + 1 = 6 of 8
    assert m["auc"] == pytest.approx(6 / 8)
    # always-arrives agrees on the 4 arrivals; the prediction wins on task 3 (a failure),
    # loses on tasks 2 and 5 (arrivals it missed)
    assert m["always_agree"] == 4
    assert (m["vs_always"]["b10"], m["vs_always"]["b01"]) == (1, 2)


def test_the_plant_criterion_is_compared_where_it_is_defined():
    rows = [row(True, True, 1.0, criterion=False), row(False, False, -1.0), row(True, True, 1.0)]
    m = P.metrics(rows)
    assert m["criterion_n"] == 1 and m["criterion_agree"] == 0
    assert m["vs_criterion"]["b10"] == 1


def test_goal_verdicts_need_both_the_rate_and_the_test():
    rng = np.random.default_rng(0)
    rows = []
    for plant, hits in (("arap", 196), ("elastic", 185)):
        for k in range(200):
            arrived = k >= 60  # 140 arrivals: always-arrives agrees on 70 %
            ok = k < hits
            rows.append(row(arrived, arrived if ok else not arrived, rng.normal(), plant))
    v = P.goal_verdicts(rows)
    assert v["rods"]["arap"]["met"] and v["rods"]["arap"]["p_above_goal"] < 0.05
    # 92.5 % agreement: above the goal's 90 %, not shown to exceed it
    assert v["rods"]["elastic"]["agreement"] == pytest.approx(0.925)
    assert v["rods"]["elastic"]["met"] and v["rods"]["elastic"]["p_above_goal"] > 0.05
    worse = [dict(r, predicted=True) for r in rows if r["plant"] == "arap"]
    assert not P.goal_verdicts(worse)["rods"]["arap"]["met"]  # no better than always-arrives


def test_reasons_are_counted_with_the_outcomes_that_bear_them_out():
    rows = [
        row(False, False, -1.0, reason="strain", blocked=True),
        row(True, False, -1.0, reason="strain"),
        row(True, True, 1.0),
        row(False, False, -1.0, reason="stalls"),
    ]
    counts = {c["reason"]: c for c in P.reason_counts(rows)}
    assert set(counts) == set(asap.prediction.REASONS)
    assert (counts["strain"]["given"], counts["strain"]["confirmed"]) == (2, 1)
    # three agreements: one by the strain limit, one arrival, one stall
    assert counts["strain"]["of_agreements"] == pytest.approx(1 / 3)
    assert counts["undecided"]["given"] == 0


def test_the_prediction_gets_the_nominal_rest_not_the_rods():
    task = B.load_tasks(str(ROOT / "data" / "benchmark" / "tasks_elastic.json"))[0]
    nominal = P.nominal_rest("benchmark", task)
    np.testing.assert_array_equal(nominal, asap.arc_rod(40, 1.0, task.curvature))
    assert 0 < np.abs(nominal - task.rest(B.SETTINGS)).max() < 1e-5
    ring = P.nominal_rest("validity", V.Case(0, "ring", (10,), -0.05, 0.0))
    np.testing.assert_allclose(np.hypot(*ring.T), V.LENGTH / (2 * np.pi))


def test_a_stored_case_is_predicted_and_compared():
    cases = json.loads((ROOT / "data" / "validity" / "cases.json").read_text())["cases"]
    case = next(c for c in cases if c["plant"] == "elastic" and c["setup"] == "ends" and c["valid"])
    out = P.validity_job((case, "cases"))
    assert out["arrived"] == case["converged"] and out["reason"] in asap.prediction.REASONS
    assert out["predicted"] in (True, False, None) and out["law"] == 11
    assert out["plant_criterion"] == V.predicts_on_slice(case)
