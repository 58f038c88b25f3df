"""The benchmark's results file: writing it, reading it back, and cutting it into tables."""

from __future__ import annotations

import json
import os
import platform
from collections.abc import Iterable, Sequence
from dataclasses import fields

import numpy as np

from ..control import CONTROLLERS
from ..report import Table
from .run import ALPHA_VALUES, CONDITIONS, K_VALUES, Result
from .tasks import PLANTS, STEP_BUDGET, Settings, Task

__all__ = [
    "DETERMINISTIC_FIELDS",
    "RESULT_KEYS",
    "grouped",
    "headline_table",
    "is_blocked",
    "load_results",
    "missing_runs",
    "pick_reruns",
    "results_payload",
    "same_result",
    "select",
    "success_rate",
    "summarise",
    "with_task_fields",
    "write_results",
]

#: Keys a results file must have (checked by :func:`write_results` and :func:`load_results`).
RESULT_KEYS = (
    "settings", "success_tol", "conditions", "controllers", "sweep_setup", "sweeps", "chosen",
    "results", "table",
)  # fmt: skip

DETERMINISTIC_FIELDS = (
    "success", "steps", "final_error", "path_length", "max_stretch", "max_compression", "sensed_nodes",
)  # fmt: skip
"""Result fields that a re-run must reproduce (timings are not among them)."""

_RESULT_FIELDS = {f.name: f.type for f in fields(Result)}


def summarise(results: list[dict]) -> list[dict]:
    """Headline rows: success rate and median steps (over successes) per plant x controller x condition."""
    rows = []
    keys = sorted({(r["plant"], r["controller"], r["condition"]) for r in results})
    for plant, ctrl, cond in keys:
        sel = [
            r
            for r in results
            if (r["plant"], r["controller"], r["condition"]) == (plant, ctrl, cond)
        ]
        ok = [r for r in sel if r["success"]]
        rows.append(
            {
                "plant": plant,
                "controller": ctrl,
                "condition": cond,
                "tasks": len(sel),
                "success_rate": float(np.mean([r["success"] for r in sel])),
                "median_steps": float(np.median([r["steps"] for r in ok])) if ok else float("nan"),
                "median_final_error_mm": float(1e3 * np.median([r["final_error"] for r in sel])),
                "median_step_time_us": float(np.median([r["step_time_us"] for r in sel])),
                "sensed_nodes": int(np.median([r["sensed_nodes"] for r in sel])),
            }
        )
    return rows


def results_payload(
    settings: Settings,
    sweeps: dict,
    chosen: dict,
    results: list[dict],
    wall_time_s: float,
    sweep_tasks: int,
) -> dict:
    """The JSON object of a results file: settings, tuning grids and sweeps, every run, the headline."""
    return {
        "settings": settings.to_dict(),
        "success_tol": settings.loop.tol,
        "conditions": CONDITIONS,
        "controllers": list(CONTROLLERS),
        "sweep_setup": {
            "tasks": sweep_tasks,
            "k_values": list(K_VALUES),
            "alpha_values": list(ALPHA_VALUES),
        },
        "sweeps": sweeps,
        "chosen": chosen,
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "cpus": os.cpu_count(),
        },
        "wall_time_s": wall_time_s,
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
    Settings.from_dict(payload["settings"])
    if not isinstance(payload["results"], list):
        raise ValueError(f"{path}: 'results' must be a list of runs")
    for i, r in enumerate(payload["results"]):
        if not isinstance(r, dict) or set(r) != set(_RESULT_FIELDS):
            got = sorted(r) if isinstance(r, dict) else type(r).__name__
            raise ValueError(
                f"{path}: run {i} must have the keys {sorted(_RESULT_FIELDS)}, got {got}"
            )
        for key in ("success",):
            if not isinstance(r[key], bool):
                raise ValueError(f"{path}: run {i} has a non-boolean {key!r}")
        for key in ("task", "steps", "sensed_nodes"):
            if isinstance(r[key], bool) or not isinstance(r[key], int):
                raise ValueError(f"{path}: run {i} has a non-integer {key!r}")
        for key in ("final_error", "path_length", "max_stretch", "max_compression", "step_time_us"):
            if isinstance(r[key], bool) or not isinstance(r[key], (int, float)):
                raise ValueError(f"{path}: run {i} has a non-numeric {key!r}")
    sw = payload["sweep_setup"]
    if not isinstance(sw, dict) or set(sw) != {"tasks", "k_values", "alpha_values"}:
        raise ValueError(f"{path}: 'sweep_setup' must give the tuning tasks and grids")


def load_results(path: str) -> dict:
    """The stored benchmark: the JSON object written by :func:`write_results`, checked.

    Raises
    ------
    ValueError
        If a key is missing or a run has the wrong keys or types.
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


def is_blocked(result: dict, step_budget: int = STEP_BUDGET) -> bool:
    """Whether a run ended early without success: the strain limit stopped the robot.

    A run ends on success, at the step budget, or when no part of the commanded
    gripper motion keeps the rod within ``max_strain`` (see :func:`asap.simulate`);
    only the last ends early without success.
    """
    return (not result["success"]) and result["steps"] < step_budget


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
    """Copies of the runs with their task's ``n_servoed`` (1-3) and ``curved`` (bool) added."""
    index = {(p, t.id): t for p, ts in tasks.items() for t in ts}
    out = []
    for r in results:
        t = index[(r["plant"], r["task"])]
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


def headline_table(
    results: Sequence[dict],
    plants=PLANTS,
    controllers=CONTROLLERS,
    conditions=tuple(CONDITIONS),
    plant_labels=None,
    controller_labels=None,
) -> Table:
    """The headline table (:class:`asap.report.Table`): one row per plant x controller, one column per
    condition, each cell ``success % (median steps of the successful runs)``, and the
    number of tasks; the optional label dicts rename plants and controllers."""
    plant_labels, controller_labels = plant_labels or {}, controller_labels or {}
    rows = []
    for p in plants:
        for c in controllers:
            cells = [plant_labels.get(p, p), controller_labels.get(c, c)]
            for cond in conditions:
                sel = select(results, plant=p, controller=c, condition=cond)
                ok = [r["steps"] for r in sel if r["success"]]
                med = f"{np.median(ok):.0f}" if ok else "–"
                cells.append(f"{100 * success_rate(sel):.0f} % ({med})" if sel else "–")
            cells.append(str(len(select(results, plant=p, controller=c, condition=conditions[0]))))
            rows.append(cells)
    return Table(
        rows, ["plant", "controller", *conditions, "tasks"], "ll" + "r" * (len(conditions) + 1)
    )
