"""The benchmark's arrival rule (``LoopSettings.settle``) and what a run records of it.

A run arrives once the true ``||e||`` has stayed within ``tol`` on ``settle`` consecutive
control steps; ``settle = 1`` is the first crossing. The expectations are computed from
the error trace of a noisy run that never stops early (``tol = 0``): the robot moves the
same whatever the tolerance (no stall detector), so a run with a tolerance is that trace
cut where the rule says.
"""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

import asap

N, BUDGET = 12, 150
REST = asap.straight_rod(N, 1.0)
RIG = asap.Rig.both_ends(N)
TARGET = REST[[N // 2]] + [[0.0, 0.03]]
NOISY = {"dt": 0.1, "steps": BUDGET, "noise": 1e-3, "seed": 3}


def run(**settings) -> asap.Record:
    """The noisy run: a sensed shape with 1 mm noise, the rod's middle node servoed."""
    ctrl = asap.ShapeController(REST, [N // 2], RIG)
    return asap.simulate(ctrl, asap.ARAPRod(REST, RIG), TARGET, **{**NOISY, **settings})


def norms(rec: asap.Record) -> np.ndarray:
    """``||e||`` of every sample, as the loop computes it (one error vector at a time)."""
    return np.array([np.linalg.norm(e) for e in rec.errors])


def first_settled(trace: np.ndarray, tol: float, window: int) -> int | None:
    """The first step ending ``window`` consecutive steps within ``tol``, or None."""
    for k in range(window - 1, len(trace)):
        if np.all(trace[k - window + 1 : k + 1] <= tol):
            return k
    return None


def longest_run(trace: np.ndarray, tol: float) -> int:
    within = np.concatenate([[False], trace <= tol, [False]])
    edges = np.flatnonzero(np.diff(within.astype(int)))
    return int((edges[1::2] - edges[0::2]).max()) if edges.size else 0


def share(trace: np.ndarray, tol: float) -> float | None:
    """Of the samples from the first one within ``tol`` on, the share within ``tol``."""
    hits = np.flatnonzero(trace <= tol)
    return None if hits.size == 0 else float(np.mean(trace[hits[0] :] <= tol))


@pytest.fixture(scope="module")
def trace() -> np.ndarray:
    """The whole budget's error trace (``tol = 0`` never stops the run)."""
    rec = run(tol=0.0)
    assert rec.steps == BUDGET and not rec.converged
    assert rec.arrived_at is None and rec.hover_share is None
    return norms(rec)


@pytest.mark.parametrize("tol", [3e-4, 5e-4, 2e-3])
def test_settle_one_stops_at_the_first_crossing_exactly(trace, tol):
    crossing = int(np.flatnonzero(trace <= tol)[0])
    for rec in (run(tol=tol), run(tol=tol, settle=1)):
        assert rec.converged and rec.outcome == "arrived"
        assert rec.steps == crossing and rec.arrived_at == crossing
        assert np.array_equal(norms(rec), trace[: crossing + 1])
        assert rec.reason.startswith(f"arrived after {crossing} steps, ")
        assert rec.hover_share == 1.0
    assert np.array_equal(run(tol=tol).errors, run(tol=tol, settle=1).errors)
    assert "settle" not in asap.LoopSettings(settle=1).to_dict()


@pytest.mark.parametrize("window", [3, 5, 10])
def test_a_run_arrives_after_settle_steps_within_tol(trace, window):
    tol = 4e-4
    expected = first_settled(trace, tol, window)
    crossing = int(np.flatnonzero(trace <= tol)[0])
    assert expected is not None and expected > crossing  # the window waits past the crossing
    rec = run(tol=tol, settle=window)
    got = norms(rec)
    assert rec.converged and rec.outcome == "arrived"
    assert rec.steps == expected >= crossing
    assert rec.arrived_at == expected - window + 1
    assert np.all(got[-window:] <= tol)
    assert np.array_equal(got, trace[: expected + 1])
    assert rec.t[-1] == pytest.approx(NOISY["dt"] * expected)
    assert rec.reason.startswith(f"arrived at step {rec.arrived_at} and stayed within")
    assert rec.hover_share == pytest.approx(share(got, tol))


def test_a_brief_crossing_is_no_arrival(trace):
    tol = 1.5e-4
    assert np.any(trace <= tol)
    window = longest_run(trace, tol) + 1
    assert window > 1
    rec = run(tol=tol, settle=window)
    assert not rec.converged and rec.outcome == "out of budget"
    assert rec.arrived_at is None and rec.steps == BUDGET
    assert np.array_equal(norms(rec), trace)
    assert rec.hover_share == pytest.approx(share(trace, tol))
    assert 0.0 < rec.hover_share < 1.0
    momentary = run(tol=tol)  # the first crossing would have counted as an arrival
    assert momentary.converged and momentary.steps < BUDGET


def test_the_sweep_answers_from_the_same_run(trace):
    tol, window = 4e-4, 5
    sweep = (1e-4, 2e-4, tol, 6e-4, 1e-3, 5e-3)
    rec = run(tol=tol, settle=window, sweep=sweep)
    assert tuple(rec.settled_at) == sweep
    for s in sweep:
        k = first_settled(trace, s, window)
        expected = k if k is not None and k <= rec.steps else None
        assert rec.settled_at[s] == expected, s
        if s >= tol:
            assert expected is not None and expected <= rec.steps
    assert rec.settled_at[tol] == rec.steps
    # what a run stopping at that tolerance reports (the robot moves the same up to there)
    for s in (6e-4, 1e-3):
        assert run(tol=s, settle=window).steps == rec.settled_at[s]
    # the sweep does not change the run
    assert np.array_equal(rec.errors, run(tol=tol, settle=window).errors)
    with pytest.raises(TypeError):
        rec.settled_at[1e-3] = 0  # type: ignore[index]
    assert run(tol=tol).settled_at == {}


def test_a_sweep_below_tol_is_answered_only_if_it_settled_before_the_stop(trace):
    window = 3
    rec = run(tol=2e-3, settle=window, sweep=(1e-4,))
    assert first_settled(trace[: rec.steps + 1], 1e-4, window) is None
    assert rec.settled_at[1e-4] is None  # the run had stopped first
    full = run(tol=0.0, settle=window, sweep=(1e-4, 2e-3))
    assert full.settled_at[2e-3] == rec.steps
    assert full.settled_at[1e-4] == first_settled(trace, 1e-4, window)


def test_hover_share_is_none_without_a_crossing(trace):
    tol = 1e-6
    assert not np.any(trace <= tol)
    rec = run(tol=tol, settle=4)
    assert rec.hover_share is None and rec.arrived_at is None


def test_stages_count_their_steps_from_the_start():
    rest = REST
    a = asap.simulate(
        asap.ShapeController(rest, [6], RIG),
        asap.ARAPRod(rest, RIG),
        TARGET,
        dt=0.1,
        steps=200,
        settle=4,
        sweep=(1e-3,),
    )
    b = asap.simulate(
        asap.ShapeController(rest, [6], RIG),
        asap.ARAPRod(rest, RIG),
        rest[[6]] + [[0.0, 0.05]],
        dt=0.1,
        steps=200,
        settle=4,
        sweep=(1e-3,),
        initial=a.shapes[-1],
    )
    assert a.converged and b.converged
    staged = asap.concat_records([a, b])
    assert staged.steps == a.steps + b.steps
    assert staged.arrived_at == a.steps + b.arrived_at == staged.steps - 3
    assert staged.settled_at[1e-3] == a.steps + b.settled_at[1e-3]
    assert staged.hover_share == b.hover_share


@pytest.mark.parametrize("how", ["copy", "deepcopy", "pickle"])
def test_a_copy_keeps_the_arrival(how):
    rec = run(tol=4e-4, settle=5, sweep=[1e-3, 2e-4])
    c = {
        "copy": copy.copy,
        "deepcopy": copy.deepcopy,
        "pickle": lambda r: pickle.loads(pickle.dumps(r)),
    }[how](rec)
    assert (c.arrived_at, c.hover_share, dict(c.settled_at)) == (
        rec.arrived_at,
        rec.hover_share,
        dict(rec.settled_at),
    )
    assert c.settings == rec.settings and pickle.loads(pickle.dumps(rec.settings)) == rec.settings


def test_settings_round_trip_and_keep_older_dicts():
    s = asap.LoopSettings(settle=7, sweep=[2e-3, 3e-3])
    assert s.settle == 7 and s.sweep == (2e-3, 3e-3)
    d = s.to_dict()
    assert d["settle"] == 7 and d["sweep"] == [2e-3, 3e-3]
    assert asap.LoopSettings.from_dict(d) == s
    assert s.replace(settle=2).sweep == s.sweep
    assert asap.LoopSettings(sweep=np.array([1e-3])).sweep == (1e-3,)
    assert isinstance(asap.LoopSettings(settle=np.int64(3)).settle, int)
    plain = asap.LoopSettings().to_dict()
    assert "settle" not in plain and "sweep" not in plain
    hash(s)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("settle", 0, r"settle .* must be >= 1"),
        ("settle", -2, r"settle .* must be >= 1"),
        ("settle", 2.0, r"settle .* must be a whole number"),
        ("settle", True, r"settle .* must be an integer"),
        ("settle", "3", r"settle .* must be an integer"),
        ("settle", None, r"settle .* must be an integer"),
        ("sweep", 0.002, "sweep must be a sequence of tolerances"),
        ("sweep", "0.002", "sweep must be a sequence of tolerances"),
        ("sweep", None, "sweep must be a sequence of tolerances"),
        ("sweep", {0.002}, "sweep must be a sequence of tolerances"),
        ("sweep", (0.0,), "every entry of sweep .* must be a positive finite"),
        ("sweep", (-1e-3,), "every entry of sweep .* must be a positive finite"),
        ("sweep", (float("nan"),), "every entry of sweep .* must be a positive finite"),
        ("sweep", (2e-3, float("inf")), "every entry of sweep .* must be a positive finite"),
        ("sweep", ("a",), "every entry of sweep .* must be a number"),
        ("sweep", (True,), "every entry of sweep .* must be a number"),
        ("sweep", (2e-3, 2e-3), "more than once"),
    ],
)
def test_bad_arrival_settings_are_refused(field, value, message):
    with pytest.raises(ValueError, match=message):
        asap.LoopSettings(**{field: value})
    with pytest.raises(ValueError, match=message):  # the same check through simulate
        run(steps=2, **{field: value})
