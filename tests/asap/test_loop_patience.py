"""The benchmark's no-progress rule (``LoopSettings.patience``).

A run runs out of patience once none of the last ``patience`` steps was within ``tol``
and the smallest ``||e||`` among them is above ``(1 - patience_drop)`` times the
smallest before them. The expectations are computed, by brute force, from the error
trace of the same noisy run left to its whole budget: the robot moves the same whatever
the rule, so a run with the rule is that trace cut where the rule says.
"""

from __future__ import annotations

import numpy as np
import pytest

import asap

N, BUDGET = 12, 400
REST = asap.straight_rod(N, 1.0)
RIG = asap.Rig.both_ends(N)
TARGET = REST[[N // 2]] + [[0.0, 0.03]]
NOISY = {"dt": 0.1, "steps": BUDGET, "noise": 1e-3, "seed": 3}


def run(**settings) -> asap.Record:
    """The noisy run: 1 mm sensing noise, the rod's middle node servoed."""
    ctrl = asap.ShapeController(REST, [N // 2], RIG)
    return asap.simulate(ctrl, asap.ARAPRod(REST, RIG), TARGET, **{**NOISY, **settings})


def norms(rec: asap.Record) -> np.ndarray:
    return np.array([np.linalg.norm(e) for e in rec.errors])


def brute_force_stop(trace: np.ndarray, tol: float, window: int, drop: float) -> int | None:
    """The first step at which the rule holds, straight from its definition."""
    for k in range(window, len(trace)):
        recent, before = trace[k - window + 1 : k + 1], trace[: k - window + 1]
        if np.all(recent > tol) and recent.min() > (1 - drop) * before.min():
            return k
    return None


@pytest.fixture(scope="module")
def trace() -> np.ndarray:
    rec = run(tol=0.0)
    assert rec.steps == BUDGET
    return norms(rec)


@pytest.mark.parametrize(
    ("tol", "window", "drop"),
    [(1e-6, 20, 0.05), (1e-6, 50, 0.01), (1e-6, 60, 0.2), (2e-4, 20, 0.05), (3e-4, 10, 0.05)],
)
def test_the_run_stops_where_the_rule_first_holds_on_the_whole_trace(trace, tol, window, drop):
    # settle longer than the budget: the run never arrives, only the rule can stop it
    rec = run(tol=tol, settle=BUDGET + 1, patience=window, patience_drop=drop)
    expected = brute_force_stop(trace, tol, window, drop)
    assert expected is not None and expected < BUDGET  # the case exercises the rule
    assert rec.outcome == "out of patience" and rec.out_of_patience and not rec.converged
    assert rec.steps == expected
    assert np.array_equal(norms(rec), trace[: expected + 1])
    assert rec.reason.startswith(f"out of patience after {expected} steps at ")


def test_a_touch_of_the_tolerance_in_the_window_keeps_the_run_going(trace):
    # a tolerance the hovering error dips below now and then
    tol, window = 2e-4, 20
    rec = run(tol=tol, settle=BUDGET + 1, patience=window, patience_drop=0.05)
    k = rec.steps
    if rec.out_of_patience:
        assert np.all(trace[k - window + 1 : k + 1] > tol)
    # every earlier step whose window touched the tolerance did not stop the run
    touched = [j for j in range(window, k) if np.any(trace[j - window + 1 : j + 1] <= tol)]
    assert touched  # the case exercises the exemption
    assert k == brute_force_stop(trace, tol, window, 0.05)
    # the same run with a tolerance it never touches runs out of patience earlier
    assert run(tol=1e-6, settle=BUDGET + 1, patience=window).steps < k


def test_without_patience_the_run_is_unchanged(trace):
    rec = run(tol=1e-6, settle=BUDGET + 1)
    assert rec.steps == BUDGET and rec.outcome == "out of budget"
    assert np.array_equal(norms(rec), trace)


def test_an_arriving_run_arrives_before_its_patience_runs_out():
    rec = run(tol=3e-3, patience=20)
    assert rec.converged and rec.outcome == "arrived" and not rec.out_of_patience


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"patience": 0}, "patience"),
        ({"patience": 2.0}, "patience"),
        ({"patience": True}, "patience"),
        ({"patience_drop": 1.0}, "patience_drop"),
        ({"patience_drop": 0.0}, "patience_drop"),
        ({"patience_drop": float("nan")}, "patience_drop"),
    ],
)
def test_bad_patience_settings_are_refused(changes, match):
    with pytest.raises(ValueError, match=match):
        asap.LoopSettings(**changes)


def test_patience_is_stored_only_when_set():
    assert "patience" not in asap.LoopSettings().to_dict()
    assert "patience_drop" not in asap.LoopSettings().to_dict()
    s = asap.LoopSettings(patience=100, patience_drop=0.1)
    d = s.to_dict()
    assert d["patience"] == 100 and d["patience_drop"] == 0.1
    assert asap.LoopSettings.from_dict(d) == s
