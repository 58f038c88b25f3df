"""The benchmark's results file: writing it, reading it back, and cutting it into tables."""

from __future__ import annotations

import json
import os
import platform
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from asap.control import CONTROLLERS
from asapbook.report import Table
from asapbook.stats import bootstrap_median, holm, mcnemar, wilson_interval

from .protocol import CONDITIONS, GRIDS, TUNING_CONDITIONS, TUNING_STEPS
from .tasks import BUDGETS, PLANTS, STEP_BUDGET, TEST_SEED, TUNING_SEED, Settings, Task

__all__ = [
    "DETERMINISTIC_FIELDS",
    "RESULT_KEYS",
    "TIMING_FIELDS",
    "Result",
    "budget_curve",
    "grouped",
    "headline",
    "is_blocked",
    "load_results",
    "missing_runs",
    "paired_tests",
    "pick_reruns",
    "results_payload",
    "same_result",
    "select",
    "success_at",
    "success_rate",
    "summarise",
    "with_task_fields",
    "write_results",
]


@dataclass
class Result:
    """Metrics of one run (task x controller x condition)."""

    task: int
    plant: str
    family: str
    controller: str
    condition: str
    success: bool
    steps: int
    final_error: float  # largest distance of a servoed point to its target at the end [m]
    path_length: float  # sum over grippers of the distance their centre travelled [m]
    max_stretch: float  # largest edge strain over the run (> 0: stretched)
    max_compression: float  # largest edge compression over the run (> 0: compressed)
    step_time_us: float  # median controller compute time per step [us]
    sensed_nodes: int
    run_time_s: float = 0.0  # process time of the whole run, plant and controller [s]
    blocked: bool = False  # the strain limit stopped the robot
    unsettled: int = 0  # control steps whose settle of the plant did not converge
    split: str = "test"
    params: dict = field(default_factory=dict)


#: Keys a results file must have (checked by :func:`write_results` and :func:`load_results`).
RESULT_KEYS = (
    "settings", "success_tol", "budgets", "conditions", "plants", "controllers", "tuning_setup",
    "sweeps", "chosen", "results", "table",
)  # fmt: skip

DETERMINISTIC_FIELDS = (
    "success", "steps", "final_error", "path_length", "max_stretch", "max_compression", "sensed_nodes",
    "blocked", "unsettled",
)  # fmt: skip
"""Result fields that a re-run must reproduce (timings are not among them)."""
TIMING_FIELDS = ("step_time_us", "run_time_s")
"""Result fields that are measured times (they differ from run to run and machine to machine)."""

_RESULT_FIELDS = {f.name: f.type for f in fields(Result)}


def _is_number(v: object) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_list_of(typ: type) -> Callable[[object], bool]:
    return lambda v: (
        isinstance(v, list) and all(isinstance(x, typ) and not isinstance(x, bool) for x in v)
    )


#: What the top-level entries of a results file must be (besides the settings and the runs).
_PAYLOAD_TYPES = {
    "success_tol": ("a number", _is_number),
    "budgets": ("a list of step counts", _is_list_of(int)),
    "conditions": ("a dict of sensing conditions", lambda v: isinstance(v, dict)),
    "plants": ("a list of plant names", _is_list_of(str)),
    "controllers": ("a list of controller names", _is_list_of(str)),
    "sweeps": ("a dict of tuning sweeps by plant", lambda v: isinstance(v, dict)),
    "chosen": ("a dict of chosen parameters by plant", lambda v: isinstance(v, dict)),
    "table": ("a list of headline rows", lambda v: isinstance(v, list)),
}


def success_at(result: dict, budget: int = STEP_BUDGET) -> bool:
    """Whether a run succeeded within ``budget`` steps (it stops at success: ``steps`` is when)."""
    return bool(result["success"]) and int(result["steps"]) <= budget


def summarise(results: list[dict], budgets: Sequence[int] = BUDGETS) -> list[dict]:
    """Headline rows: success within each budget and median steps (over successes) per plant x
    controller x condition."""
    rows = []
    keys = sorted({(r["plant"], r["controller"], r["condition"]) for r in results})
    for plant, ctrl, cond in keys:
        sel = [
            r
            for r in results
            if (r["plant"], r["controller"], r["condition"]) == (plant, ctrl, cond)
        ]
        ok = [r for r in sel if r["success"]]
        row = {"plant": plant, "controller": ctrl, "condition": cond, "tasks": len(sel)}
        for b in budgets:
            row[f"success_{b}"] = float(np.mean([success_at(r, b) for r in sel]))
        row.update(
            median_steps=float(np.median([r["steps"] for r in ok])) if ok else float("nan"),
            median_final_error_mm=float(1e3 * np.median([r["final_error"] for r in sel])),
            median_step_time_us=float(np.median([r["step_time_us"] for r in sel])),
            sensed_nodes=int(np.median([r["sensed_nodes"] for r in sel])),
        )
        rows.append(row)
    return rows


def results_payload(
    settings: Settings,
    sweeps: dict,
    chosen: dict,
    results: list[dict],
    wall_time_s: float,
    tuning_tasks: int,
    plants: Sequence[str] = PLANTS,
    controllers: Sequence[str] = CONTROLLERS,
    tuning_time_s: float = float("nan"),
    compute_time_s: float = float("nan"),
) -> dict:
    """The JSON object of a results file: settings, the tuning set-up and sweeps, every test run, the
    headline.

    ``wall_time_s`` is the whole run's wall time, ``tuning_time_s`` the part until the tuning
    ended (the suites drawn, the parameters tuned) and ``compute_time_s`` the seconds the jobs
    computed, summed over the jobs (about the wall time on one worker)."""
    return {
        "settings": settings.to_dict(),
        "success_tol": settings.loop.tol,
        "budgets": list(BUDGETS),
        "conditions": CONDITIONS,
        "plants": list(plants),
        "controllers": list(controllers),
        "tuning_setup": {
            "tasks": tuning_tasks,
            "seeds": {"tuning": TUNING_SEED, "test": TEST_SEED},
            "conditions": list(TUNING_CONDITIONS),
            "steps": TUNING_STEPS,
            "grids": {c: {k: list(v) for k, v in GRIDS[c].items()} for c in controllers},
        },
        "sweeps": sweeps,
        "chosen": chosen,
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "cpus": os.cpu_count(),
        },
        "wall_time_s": wall_time_s,
        "tuning_time_s": tuning_time_s,
        "compute_time_s": compute_time_s,
        "results": results,
        "table": summarise(results),
    }


def write_results(payload: dict, path: str) -> None:
    """Write a results payload (:func:`results_payload`) as JSON, after checking it."""
    _check_payload(payload, path)
    with open(path, "w") as fh:
        json.dump(payload, fh)


def _check_payload(payload: object, path: str) -> None:
    if not isinstance(payload, dict):
        raise ValueError(f"{path} is not a benchmark results file: a JSON object was expected")
    missing = [k for k in RESULT_KEYS if k not in payload]
    if missing:
        raise ValueError(f"{path} is not a benchmark results file: it lacks {', '.join(missing)}")
    for key, (what, ok) in _PAYLOAD_TYPES.items():
        if not ok(payload[key]):
            raise ValueError(f"{path}: {key!r} must be {what}, got {payload[key]!r:.80}")
    Settings.from_dict(payload["settings"])
    if not isinstance(payload["results"], list):
        raise ValueError(f"{path}: 'results' must be a list of runs")
    for i, r in enumerate(payload["results"]):
        if not isinstance(r, dict) or set(r) != set(_RESULT_FIELDS):
            got = sorted(r) if isinstance(r, dict) else type(r).__name__
            raise ValueError(
                f"{path}: run {i} must have the keys {sorted(_RESULT_FIELDS)}, got {got}"
            )
        for key in ("success", "blocked"):
            if not isinstance(r[key], bool):
                raise ValueError(f"{path}: run {i} has a non-boolean {key!r}")
        for key in ("task", "steps", "sensed_nodes", "unsettled"):
            if isinstance(r[key], bool) or not isinstance(r[key], int):
                raise ValueError(f"{path}: run {i} has a non-integer {key!r}")
        for key in ("final_error", "path_length", "max_stretch", "max_compression", *TIMING_FIELDS):
            if isinstance(r[key], bool) or not isinstance(r[key], (int, float)):
                raise ValueError(f"{path}: run {i} has a non-numeric {key!r}")
    sw = payload["tuning_setup"]
    if not isinstance(sw, dict) or set(sw) != {"tasks", "seeds", "conditions", "steps", "grids"}:
        raise ValueError(
            f"{path}: 'tuning_setup' must give the tuning tasks, seeds, conditions, steps and grids"
        )


def load_results(path: str) -> dict:
    """The stored benchmark: the JSON object written by :func:`write_results`, checked.

    Raises
    ------
    ValueError
        If a key is missing or has the wrong type, or a run has the wrong keys or
        types; the message names the file and the key.
    """
    with open(path) as fh:
        payload = json.load(fh)
    _check_payload(payload, path)
    return payload


def same_result(a: dict, b: dict, rtol: float = 1e-6, atol: float = 1e-9) -> bool:
    """Whether two results agree on every deterministic field."""
    for k in DETERMINISTIC_FIELDS:
        x, y = a[k], b[k]
        if isinstance(x, float) or isinstance(y, float):
            if not np.isclose(x, y, rtol=rtol, atol=atol):
                return False
        elif x != y:
            return False
    return True


def select(results: Iterable[dict], **where) -> list[dict]:
    """The runs whose fields equal the given values (a tuple, list or set means any of them).

    ``select(runs, plant="arap", controller=("asap", "dr"))``.
    """

    def ok(r):
        for key, val in where.items():
            if isinstance(val, (tuple, list, set, frozenset)):
                if r[key] not in val:
                    return False
            elif r[key] != val:
                return False
        return True

    return [r for r in results if ok(r)]


def grouped(results: Iterable[dict], keys: Sequence[str]) -> dict[tuple, list[dict]]:
    """The runs grouped by the values of ``keys`` (a dict keyed by tuples, sorted)."""
    out: dict[tuple, list[dict]] = {}
    for r in results:
        out.setdefault(tuple(r[k] for k in keys), []).append(r)
    return dict(sorted(out.items(), key=lambda kv: tuple(map(str, kv[0]))))


def success_rate(results: Sequence[dict]) -> float:
    """Fraction of successful runs (NaN for no runs)."""
    return float(np.mean([bool(r["success"]) for r in results])) if len(results) else float("nan")


def is_blocked(result: dict) -> bool:
    """Whether a run ended early without success because the strain limit stopped the robot.

    A run ends on success, at the step budget, or when no part of the commanded
    gripper motion keeps the rod within ``max_strain`` (see :func:`asap.simulate`);
    the run's ``blocked`` field records the last.
    """
    return bool(result["blocked"]) and not result["success"]


def missing_runs(
    results: Sequence[dict], tasks: dict, controllers=CONTROLLERS, conditions=CONDITIONS
) -> tuple[list, list]:
    """``(missing, extra)``: the (plant, task, controller, condition) keys that a results list
    lacks, and those it holds more than once or should not hold at all.

    ``tasks`` maps each plant to its task list; every task must have been run once
    with every controller under every condition.
    """
    counts: dict[tuple, int] = {}
    for r in results:
        key = (r["plant"], r["task"], r["controller"], r["condition"])
        counts[key] = counts.get(key, 0) + 1
    expected = [
        (p, t.id, c, cond)
        for p, ts in tasks.items()
        for t in ts
        for c in controllers
        for cond in conditions
    ]
    missing = [k for k in expected if k not in counts]
    duplicated = sorted(k for k, v in counts.items() if v > 1)
    unexpected = set(counts) - set(expected)
    return missing, duplicated + sorted(unexpected)


def with_task_fields(results: Iterable[dict], tasks: dict[str, list[Task]]) -> list[dict]:
    """Copies of the runs with their task's ``n_servoed`` (1-4) and ``curved`` (bool) added.

    A run is joined to the task of its plant, split and id (the tuning and the test
    suite number their tasks from 0 alike; a run without a ``split`` is a test run).
    """
    index = {(p, t.split, t.id): t for p, ts in tasks.items() for t in ts}
    out = []
    for r in results:
        t = index[(r["plant"], r.get("split", "test"), r["task"])]
        out.append({**r, "n_servoed": len(t.servoed), "curved": abs(t.curvature) > 1e-12})
    return out


def pick_reruns(
    results: Sequence[dict], count: int, seed: int = 0, max_steps: int = 60
) -> list[dict]:
    """A seeded choice of ``count`` cheap runs (at most ``max_steps`` steps) spread over plants,
    controllers and conditions.

    The runs are grouped by (plant, controller, condition); each pick takes a
    random run of the group that adds the most plants, controllers and
    conditions not picked yet (ties broken in a seeded random order), until
    every value has been picked once, and then starts another round.
    """
    rng = np.random.default_rng(seed)
    groups = grouped(
        [r for r in results if r["steps"] <= max_steps], ("plant", "controller", "condition")
    )
    keys = list(groups)
    rank = dict(zip(keys, rng.permutation(len(keys))))
    values = [{k[i] for k in keys} for i in range(3)]
    seen: list[set] = [set(), set(), set()]
    picks: list[dict] = []
    while len(picks) < count and keys:
        best = max(keys, key=lambda k: (sum(v not in s for v, s in zip(k, seen)), -rank[k]))
        keys.remove(best)
        runs = groups[best]
        picks.append(runs[int(rng.integers(len(runs)))])
        for v, s in zip(best, seen):
            s.add(v)
        if seen == values:
            seen = [set(), set(), set()]  # every value picked once: a new round
    return picks


def _tasks_key(r: dict) -> tuple:
    return (r["plant"], r["condition"], r["task"])


def headline(
    results: Sequence[dict],
    plants: Sequence[str] = PLANTS,
    controllers: Sequence[str] = CONTROLLERS,
    condition: str = "clean",
    budgets: Sequence[int] = BUDGETS,
    plant_labels: dict | None = None,
    controller_labels: dict | None = None,
) -> Table:
    """The headline: success within each budget with its 95 % Wilson interval, and the median steps of
    the successes with a bootstrap 95 % interval, per plant and controller, for one condition."""
    plant_labels, controller_labels = plant_labels or {}, controller_labels or {}
    rows = []
    for p in plants:
        for c in controllers:
            sel = select(results, plant=p, controller=c, condition=condition)
            if not sel:
                continue
            cells = [plant_labels.get(p, p), controller_labels.get(c, c)]
            for b in budgets:
                k = sum(success_at(r, b) for r in sel)
                lo, hi = wilson_interval(k, len(sel))
                cells.append(f"{100 * k / len(sel):.0f} % [{100 * lo:.0f}–{100 * hi:.0f}]")
            ok = [r["steps"] for r in sel if success_at(r, budgets[-1])]
            if ok:
                m, lo, hi = bootstrap_median(ok, seed=len(ok))
                cells.append(f"{m:.0f} [{lo:.0f}–{hi:.0f}]")
            else:
                cells.append("–")
            cells.append(str(len(sel)))
            rows.append(cells)
    header = [
        "plant",
        "controller",
        *[f"success ≤ {b} steps" for b in budgets],
        "median steps",
        "tasks",
    ]
    return Table(rows, header, "ll" + "r" * (len(budgets) + 2))


def budget_curve(results: Sequence[dict], budgets: Sequence[int]) -> dict:
    """Success within each budget, with 95 % Wilson bands: ``{"budget", "rate", "lo", "hi", "n"}`` arrays."""
    n = len(results)
    if n == 0:
        raise ValueError("budget_curve needs at least one run")
    rate, lo, hi = [], [], []
    for b in budgets:
        k = sum(success_at(r, b) for r in results)
        a, z = wilson_interval(k, n)
        rate.append(k / n)
        lo.append(a)
        hi.append(z)
    return {
        "budget": np.asarray(budgets),
        "rate": np.array(rate),
        "lo": np.array(lo),
        "hi": np.array(hi),
        "n": n,
    }


def paired_tests(
    results: Sequence[dict], pairs: Sequence[tuple], budget: int = STEP_BUDGET, alpha: float = 0.05
) -> list[dict]:
    """Exact McNemar tests of pairs of controllers on the same tasks, Holm-adjusted over the family.

    ``pairs`` lists ``(plant, condition, controller_a, controller_b)``. Each test pairs
    the two controllers' runs task by task (success within ``budget``). Returns one
    row per pair: the rates, the discordant counts ``b10`` (a succeeded, b did not)
    and ``b01``, the p-value, the Holm-adjusted p-value over all the pairs given, and
    ``verdict``: ``"a"`` or ``"b"`` (the one that succeeds more, significant at
    ``alpha`` after adjustment) or ``"no detectable difference"``.
    """
    rows = []
    for plant, cond, a, b in pairs:
        ra = {
            _tasks_key(r): success_at(r, budget)
            for r in select(results, plant=plant, condition=cond, controller=a)
        }
        rb = {
            _tasks_key(r): success_at(r, budget)
            for r in select(results, plant=plant, condition=cond, controller=b)
        }
        keys = sorted(set(ra) & set(rb))
        if not keys or len(keys) != len(ra) or len(keys) != len(rb):
            raise ValueError(f"{a} and {b} were not run on the same {plant} tasks under {cond}")
        t = mcnemar([ra[k] for k in keys], [rb[k] for k in keys])
        rows.append({
            "plant": plant, "condition": cond, "a": a, "b": b, "n": t["n"],
            "rate_a": float(np.mean([ra[k] for k in keys])), "rate_b": float(np.mean([rb[k] for k in keys])),
            "b10": t["b10"], "b01": t["b01"], "p": t["p"],
        })  # fmt: skip
    adj = holm([r["p"] for r in rows]) if rows else []
    for r, q in zip(rows, adj):
        r["p_holm"] = float(q)
        if q < alpha:
            r["verdict"] = r["a"] if r["b10"] > r["b01"] else r["b"]
        else:
            r["verdict"] = "no detectable difference"
    return rows
