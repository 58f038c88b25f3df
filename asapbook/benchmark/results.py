"""The benchmark's results file: writing it, reading it back, and cutting it into tables."""

from __future__ import annotations

import json
import math
import os
import platform
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field, fields

import numpy as np

from asap.control import CONTROLLERS as LIBRARY_CONTROLLERS
from asap.prediction import REASONS as PREDICTION_REASONS
from asapbook.report import Table
from asapbook.stats import bootstrap_median, holm, mcnemar, wilson_interval

from .declared import DEPLOYED, DEPLOYED_PARTS
from .protocol import CONDITIONS, CONTROLLERS, GRIDS, TUNING_CONDITIONS, TUNING_STEPS
from .tasks import (
    BUDGETS,
    EXTERNAL_FAMILIES,
    FAMILIES,
    PLANTS,
    STEP_BUDGET,
    TEST_SEED,
    TUNING_SEED,
    Settings,
    Task,
    _is_finite,
    _is_int,
    _is_number,
    _read_json,
)

#: The controllers a benchmark run may have: the library's (:data:`asap.CONTROLLERS`) and the
#: deployed one (``asapbook.benchmark.declared.DEPLOYED``).
BENCHMARK_CONTROLLERS = (*LIBRARY_CONTROLLERS, DEPLOYED)

__all__ = [
    "BENCHMARK_CONTROLLERS",
    "DETERMINISTIC_FIELDS",
    "LATER_FIELDS",
    "OPTIONAL_KEYS",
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
    "run_budget",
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
    """Metrics of one run (task x controller x condition).

    The last four fields came with the arrival rule (``asap.LoopSettings.settle``) and
    the deployed controller; a run stored before them lacks them (:data:`LATER_FIELDS`).

    Attributes
    ----------
    success : bool
        The run arrived: the true ``||e_s||`` within the loop's ``tol`` on ``settle``
        consecutive steps (:attr:`asap.Record.converged`).
    steps : int
        The control steps taken; for a success, the step that completed the settling
        window (the time to success in steps).
    arrived_at : int or None
        For a success, the window's first step (``steps - settle + 1``); None otherwise.
    hover_share : float or None
        :attr:`asap.Record.hover_share`: the share of the steps from the first one within
        ``tol`` to the end that were within it; None if none was.
    settled : list
        ``[tolerance, step or None]`` for each tolerance of the loop's ``sweep``, in its
        order (:attr:`asap.Record.settled_at`: the step that completed a window within it).
    choice : str or None
        For the deployed controller (``asapbook.benchmark.declared.DEPLOYED``), the
        controller it deployed on the task, ``"asap"`` or ``"asap-adaptive"``; None for
        every other controller.
    """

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
    arrived_at: int | None = None
    hover_share: float | None = None
    settled: list = field(default_factory=list)
    choice: str | None = None


#: Keys a results file must have (checked by :func:`write_results` and :func:`load_results`).
RESULT_KEYS = (
    "settings", "success_tol", "budgets", "conditions", "plants", "controllers", "tuning_setup",
    "sweeps", "chosen", "results", "table",
)  # fmt: skip

LATER_FIELDS = ("arrived_at", "hover_share", "settled", "choice")
"""Result fields that runs stored before the arrival rule lack (a file's runs have all of
them or none): :func:`same_result` compares one only when both runs have it."""
DETERMINISTIC_FIELDS = (
    "success", "steps", "final_error", "path_length", "max_stretch", "max_compression", "sensed_nodes",
    "blocked", "unsettled", *LATER_FIELDS,
)  # fmt: skip
"""Result fields that a re-run must reproduce (timings are not among them); those of
:data:`LATER_FIELDS` where both runs have them."""
TIMING_FIELDS = ("step_time_us", "run_time_s")
"""Result fields that are measured times (they differ from run to run and machine to machine)."""

_RESULT_FIELDS = {f.name: f.type for f in fields(Result)}
#: the fields every stored run has
_BASE_FIELDS = tuple(k for k in _RESULT_FIELDS if k not in LATER_FIELDS)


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


def success_at(result: dict, budget: int = STEP_BUDGET, tol: float | None = None) -> bool:
    """Whether a run succeeded within ``budget`` steps.

    A run stops when it arrives, so ``steps`` is when: under the arrival rule
    (``asap.LoopSettings.settle`` = W > 1) it is the step that completed the
    window of W consecutive steps within the tolerance, and a success within
    ``budget`` is a window completed by step ``budget`` (``steps <= budget``), the
    run a budget of ``budget`` steps would have made a success. The window's
    first step (``arrived_at``) is not the criterion: a run whose window started
    before ``budget`` but completed after it did not arrive within it. With W = 1
    (the runs stored before the rule) the two are the same step.

    Parameters
    ----------
    result : dict
        A run (:class:`Result` as a dict).
    budget : int, optional
        The step budget.
    tol : float, optional
        A tolerance of the run's sweep (``asap.LoopSettings.sweep``) to judge it by
        instead of its own: success is a window within ``tol`` completed by step
        ``budget`` (its ``settled`` step). None (the default): the run's own tolerance.

    Returns
    -------
    bool

    Raises
    ------
    ValueError
        If ``tol`` is not a tolerance the run's ``settled`` lists.
    """
    if tol is None:
        return bool(result["success"]) and int(result["steps"]) <= budget
    for swept, step in result.get("settled", ()):
        if math.isclose(swept, tol, rel_tol=1e-12, abs_tol=0.0):
            return step is not None and int(step) <= budget
    listed = [t for t, _ in result.get("settled", ())]
    raise ValueError(
        f"the run{_run_label(result)} was not judged at the tolerance {tol!r}: its sweep "
        f"lists {listed or 'none'}"
    )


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
    grids: dict[str, dict[str, Sequence[float]]] = GRIDS,
    external: dict | None = None,
    choices: dict | None = None,
) -> dict:
    """The JSON object of a results file: settings, the tuning set-up and sweeps, every test run, the
    headline.

    Parameters
    ----------
    settings : Settings
        Rods and loop (the loop's arrival rule ``settle`` and tolerance ``sweep``
        among them, stored when they are not the defaults).
    sweeps, chosen : dict
        What :func:`asapbook.benchmark.tune` returned (``chosen`` with the deployed
        controller's parameters, if it ran).
    results : list of dict
        Every test run.
    wall_time_s : float
        The whole run's wall time [s].
    tuning_tasks : int
        Tuning tasks per plant.
    plants, controllers : sequence of str, optional
        What ran.
    tuning_time_s : float, optional
        The wall time until the tuning ended (the suites drawn, the parameters tuned).
    compute_time_s : float, optional
        The seconds the jobs computed, summed over the jobs (about the wall time on
        one worker).
    grids : dict, optional
        The tuning grids used (default the first benchmark's ``GRIDS``); the deployed
        controller, tuned as its parts are, has an empty one.
    external : dict, optional
        Other labs' tasks run beside the test suite: ``{"family", "tasks", "first_id",
        "conditions"}`` (their family, how many per plant, the id of the first, the
        sensing conditions they ran under); left out when None.
    choices : dict, optional
        The deployed controller's choice on each task: plant to rows ``{"task",
        "choice", "reason", "time_s"}`` (the controller deployed, the prediction's
        reason, its process time [s]); left out when None.

    Returns
    -------
    dict
    """
    out = {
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
            "grids": {
                c: {} if c == DEPLOYED else {k: list(v) for k, v in grids[c].items()}
                for c in controllers
            },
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
    if external is not None:
        out["external"] = external
    if choices is not None:
        out["choices"] = choices
    return out


def write_results(payload: dict, path: str) -> None:
    """Write a results payload (:func:`results_payload`) as JSON, after checking it whole
    (as :func:`load_results` does; nothing is written if a check fails)."""
    _check_payload(payload, path)
    with open(path, "w") as fh:
        json.dump(payload, fh)


#: Top-level entries a results file may have besides :data:`RESULT_KEYS`.
OPTIONAL_KEYS = (
    "machine", "wall_time_s", "tuning_time_s", "compute_time_s", "external", "choices",
)  # fmt: skip
_TIME_KEYS = ("wall_time_s", "tuning_time_s", "compute_time_s")
#: The keys of the optional ``external`` entry (other labs' tasks) and of a row of ``choices``.
_EXTERNAL_KEYS = ("family", "tasks", "first_id", "conditions")
#: Keys an ``external`` entry may add: the controllers run on the tasks and their budget.
_EXTERNAL_OPTIONAL = ("controllers", "steps")
_CHOICE_KEYS = ("task", "choice", "reason", "time_s")

#: The keys of a row of the headline table (:func:`summarise`), besides one
#: ``success_<budget>`` per budget.
_TABLE_KEYS = (
    "plant", "controller", "condition", "tasks", "median_steps", "median_final_error_mm",
    "median_step_time_us", "sensed_nodes",
)  # fmt: skip

_RUN_BOOLS = ("success", "blocked")
_RUN_INTS = ("task", "steps", "sensed_nodes", "unsettled")
_RUN_NUMBERS = ("final_error", "path_length", "max_stretch", "max_compression", *TIMING_FIELDS)
_RUN_STRINGS = ("plant", "family", "controller", "condition", "split")


def _names(v: object, valid: Sequence[str]) -> bool:
    return (
        isinstance(v, list)
        and bool(v)
        and all(isinstance(x, str) and x in valid for x in v)
        and len(set(v)) == len(v)
    )


def _run_label(r: dict) -> str:
    """``(arap test task 3, asap, clean)``, from whatever of those a run holds as strings."""
    parts = [r.get(k) for k in ("plant", "split")]
    words = " ".join(str(x) for x in parts if isinstance(x, str))
    task = r.get("task")
    if _is_int(task):
        words = f"{words} task {task}".strip()
    rest = [r.get(k) for k in ("controller", "condition")]
    words = ", ".join([w for w in [words] if w] + [x for x in rest if isinstance(x, str)])
    return f" ({words})" if words else ""


def _check_run(r: object, i: int, path: str, ctx: dict) -> tuple:
    """One run of a results file, checked whole; returns its key (plant, split, task, ...)."""
    if not isinstance(r, dict) or set(r) not in (set(_BASE_FIELDS), set(_RESULT_FIELDS)):
        got = sorted(r) if isinstance(r, dict) else type(r).__name__
        raise ValueError(
            f"{path}: run {i} must have the keys {sorted(_BASE_FIELDS)}, and all or none of "
            f"{list(LATER_FIELDS)}, got {got}"
        )
    label = _run_label(r)
    for key in _RUN_BOOLS:
        if not isinstance(r[key], bool):
            raise ValueError(f"{path}: run {i} has a non-boolean {key!r}{label}")
    for key in _RUN_INTS:
        if not _is_int(r[key]):
            raise ValueError(f"{path}: run {i} has a non-integer {key!r}{label}")
    for key in _RUN_NUMBERS:
        if not _is_number(r[key]):
            raise ValueError(f"{path}: run {i} has a non-numeric {key!r}{label}")
        if not math.isfinite(r[key]) or r[key] < 0:
            raise ValueError(
                f"{path}: run {i} has {key!r} = {r[key]!r}{label}: a finite number >= 0 was expected"
            )
    for key in _RUN_STRINGS:
        if not isinstance(r[key], str):
            raise ValueError(f"{path}: run {i} has a non-string {key!r}{label}")
    for key, valid in (
        ("plant", ctx["plants"]), ("controller", ctx["controllers"]),
        ("condition", ctx["conditions"]), ("family", FAMILIES + EXTERNAL_FAMILIES),
        ("split", ("tuning", "test")),
    ):  # fmt: skip
        if r[key] not in valid:
            raise ValueError(
                f"{path}: run {i} has {key!r} = {r[key]!r}{label}, not one of the file's "
                f"{', '.join(map(str, valid))}"
            )
    bounds = {
        "task": (0, None), "steps": (0, ctx["steps"]), "sensed_nodes": (1, ctx["n"]),
        "unsettled": (0, r["steps"]),
    }  # fmt: skip
    for key, (lo, hi) in bounds.items():
        if r[key] < lo or (hi is not None and r[key] > hi):
            where = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"
            raise ValueError(f"{path}: run {i} has {key!r} = {r[key]}{label}: it must be {where}")
    if r["max_compression"] > 1:
        raise ValueError(
            f"{path}: run {i} has 'max_compression' = {r['max_compression']!r}{label}: an edge "
            "cannot shrink by more than its length (at most 1)"
        )
    if not isinstance(r["params"], dict) or not all(
        isinstance(k, str) and _is_finite(v) for k, v in r["params"].items()
    ):
        raise ValueError(
            f"{path}: run {i} has 'params' = {r['params']!r:.80}{label}: a dict of parameter "
            "names to finite numbers was expected"
        )
    if r["success"] and r["final_error"] > ctx["tol"] * (1 + 1e-9):
        raise ValueError(
            f"{path}: run {i}{label} is a success with 'final_error' = {r['final_error']!r} m, "
            f"above the success tolerance {ctx['tol']!r} m: a run stops only when it is within it"
        )
    if r["success"] and r["blocked"]:
        raise ValueError(
            f"{path}: run {i}{label} is both a success and 'blocked': a blocked run ended "
            "without reaching its targets"
        )
    if "arrived_at" in r:
        _check_arrival(r, f"{path}: run {i}", label, ctx)
    elif r["controller"] == DEPLOYED:
        raise ValueError(
            f"{path}: run {i}{label} of the deployed controller lacks {list(LATER_FIELDS)}: "
            "its 'choice' says which controller it deployed"
        )
    return (r["plant"], r["split"], r["task"], r["controller"], r["condition"])


def _check_arrival(r: dict, where: str, label: str, ctx: dict) -> None:
    """The fields of a run that came with the arrival rule and the deployed controller."""
    steps, settle, success = r["steps"], ctx["settle"], r["success"]
    at = r["arrived_at"]
    if at is not None and not _is_int(at):
        raise ValueError(f"{where} has a non-integer 'arrived_at'{label}: an integer or None")
    if success != (at is not None) or (success and at != steps - settle + 1):
        expect = f"{steps - settle + 1} (steps - settle + 1)" if success else "None"
        raise ValueError(
            f"{where} has 'arrived_at' = {at!r}{label}: a {'success' if success else 'failure'} "
            f"of {steps} steps under settle = {settle} arrived at {expect}"
        )
    share = r["hover_share"]
    if share is not None and not (_is_finite(share) and 0 <= share <= 1):
        raise ValueError(
            f"{where} has 'hover_share' = {share!r}{label}: a number in [0, 1] or None was expected"
        )
    if success and share is None:
        raise ValueError(
            f"{where} has 'hover_share' = None{label}: a success was within its tolerance"
        )
    settled = r["settled"]
    ok = isinstance(settled, list) and all(
        isinstance(pair, list)
        and len(pair) == 2
        and _is_finite(pair[0])
        and (pair[1] is None or (_is_int(pair[1]) and 0 <= pair[1] <= steps))
        for pair in settled
    )
    if not ok:
        raise ValueError(
            f"{where} has 'settled' = {settled!r:.80}{label}: a list of [tolerance, step or "
            f"None] pairs, each step in [0, {steps}], was expected"
        )
    tols = [t for t, _ in settled]
    if tols != list(ctx["sweep"]):
        raise ValueError(
            f"{where} has 'settled' at the tolerances {tols}{label}, not the settings' sweep "
            f"{list(ctx['sweep'])}"
        )
    if success and any(k is None for t, k in settled if t >= ctx["tol"]):
        raise ValueError(
            f"{where} has 'settled' = {settled!r:.80}{label}: a success settled within every "
            "tolerance of the sweep above its own"
        )
    choice = r["choice"]
    if r["controller"] == DEPLOYED:
        if choice not in DEPLOYED_PARTS:
            raise ValueError(
                f"{where} has 'choice' = {choice!r:.40}{label}: the deployed controller deploys "
                f"one of {', '.join(DEPLOYED_PARTS)}"
            )
        parts = tuple(f"{c}." for c in DEPLOYED_PARTS)
        if not all(k.startswith(parts) for k in r["params"]):
            raise ValueError(
                f"{where} has 'params' = {r['params']!r:.80}{label}: the deployed controller's "
                f"parameters are its parts', named {', '.join(p + '<name>' for p in parts)}"
            )
    elif choice is not None:
        raise ValueError(
            f"{where} has 'choice' = {choice!r:.40}{label}: only the deployed controller "
            f"({DEPLOYED}) chooses, every other run has None"
        )


def _check_payload(payload: object, path: str) -> None:
    """A results payload checked whole: every key, type, range and their consistency."""
    if not isinstance(payload, dict):
        raise ValueError(f"{path} is not a benchmark results file: a JSON object was expected")
    missing = [k for k in RESULT_KEYS if k not in payload]
    if missing:
        raise ValueError(f"{path} is not a benchmark results file: it lacks {', '.join(missing)}")
    unknown = sorted(set(payload) - set(RESULT_KEYS) - set(OPTIONAL_KEYS))
    if unknown:
        raise ValueError(
            f"{path}: unknown top-level key(s) {unknown}: a results file has "
            f"{', '.join(RESULT_KEYS + OPTIONAL_KEYS)}"
        )
    for key, (what, ok) in _PAYLOAD_TYPES.items():
        if not ok(payload[key]):
            raise ValueError(f"{path}: {key!r} must be {what}, got {payload[key]!r:.80}")
    try:
        settings = Settings.from_dict(payload["settings"])
    except ValueError as exc:
        raise ValueError(f"{path}: 'settings': {exc}") from exc
    tol = payload["success_tol"]
    if not _is_finite(tol) or tol != settings.loop.tol:
        raise ValueError(
            f"{path}: 'success_tol' = {tol!r} must be the settings' loop tolerance "
            f"{settings.loop.tol!r}"
        )
    budgets = payload["budgets"]
    if not budgets or any(b < 1 for b in budgets) or budgets != sorted(set(budgets)):
        raise ValueError(
            f"{path}: 'budgets' must be increasing positive step counts, got {budgets}"
        )
    for key, valid in (("plants", PLANTS), ("controllers", BENCHMARK_CONTROLLERS)):
        if not _names(payload[key], valid):
            raise ValueError(
                f"{path}: {key!r} must name some of {', '.join(valid)}, each once, got "
                f"{payload[key]!r:.80}"
            )
    for name, cond in payload["conditions"].items():
        ok = (
            isinstance(cond, dict)
            and set(cond) == {"noise", "delay"}
            and _is_finite(cond["noise"])
            and cond["noise"] >= 0
            and _is_int(cond["delay"])
            and cond["delay"] >= 0
        )
        if not ok:
            raise ValueError(
                f"{path}: condition {name!r} must be {{'noise': a finite number >= 0, 'delay': "
                f"an integer >= 0}}, got {cond!r:.80}"
            )
    _check_tuning(payload, path)
    for key in _TIME_KEYS:
        if key in payload:
            v = payload[key]
            if not _is_number(v) or not (v != v or (math.isfinite(v) and v >= 0)):
                raise ValueError(f"{path}: {key!r} must be a number of seconds >= 0 (or NaN)")
    if "machine" in payload and not isinstance(payload["machine"], dict):
        raise ValueError(f"{path}: 'machine' must be a dict describing the machine")
    if not isinstance(payload["results"], list):
        raise ValueError(f"{path}: 'results' must be a list of runs")
    ctx = {
        "plants": payload["plants"], "controllers": payload["controllers"],
        "conditions": list(payload["conditions"]), "steps": settings.loop.steps,
        "n": settings.n, "tol": tol, "settle": settings.loop.settle, "sweep": settings.loop.sweep,
    }  # fmt: skip
    seen: dict = {}
    for i, r in enumerate(payload["results"]):
        key = _check_run(r, i, path, ctx)
        if key in seen:
            raise ValueError(
                f"{path}: run {i}{_run_label(r)} repeats run {seen[key]}: each task is run once "
                "with each controller under each condition"
            )
        seen[key] = i
    _check_external(payload, path)
    _check_choices(payload, path)
    _check_table(payload, path)


def _check_external(payload: dict, path: str) -> None:
    """The optional ``external`` entry: other labs' tasks, their ids apart from the suite's."""
    if "external" not in payload:
        return
    ext = payload["external"]
    ok = (
        isinstance(ext, dict)
        and set(_EXTERNAL_KEYS) <= set(ext) <= set(_EXTERNAL_KEYS + _EXTERNAL_OPTIONAL)
        and ext["family"] in EXTERNAL_FAMILIES
        and ("controllers" not in ext or _names(ext["controllers"], payload["controllers"]))
        and ("steps" not in ext or (_is_int(ext["steps"]) and ext["steps"] >= 1))
        and _is_int(ext["tasks"]) and ext["tasks"] >= 1
        and _is_int(ext["first_id"]) and ext["first_id"] >= 0
        and _names(ext["conditions"], list(payload["conditions"]))
    )  # fmt: skip
    if not ok:
        raise ValueError(
            f"{path}: 'external' must be {{'family': one of {', '.join(EXTERNAL_FAMILIES)}, "
            "'tasks': a count >= 1, 'first_id': an integer >= 0, 'conditions': some of the "
            "file's conditions, and optionally 'controllers': some of the file's controllers, "
            f"'steps': a budget >= 1}}, got {ext!r:.120}"
        )
    lo, hi = ext["first_id"], ext["first_id"] + ext["tasks"]
    for i, r in enumerate(payload["results"]):
        mine = r["family"] == ext["family"]
        if mine and not (lo <= r["task"] < hi and r["condition"] in ext["conditions"]):
            raise ValueError(
                f"{path}: run {i}{_run_label(r)} is of the family {ext['family']!r}, whose "
                f"tasks are {lo}..{hi - 1} under {', '.join(ext['conditions'])}"
            )
        if mine and r["controller"] not in ext.get("controllers", payload["controllers"]):
            raise ValueError(
                f"{path}: run {i}{_run_label(r)} is of the family {ext['family']!r}, which "
                f"runs with {', '.join(ext['controllers'])} only"
            )
        if mine and r["steps"] > ext.get("steps", r["steps"]):
            raise ValueError(
                f"{path}: run {i}{_run_label(r)} took {r['steps']} steps, beyond the "
                f"{ext['steps']}-step budget of the {ext['family']!r} tasks"
            )
        if not mine and r["task"] >= lo:
            raise ValueError(
                f"{path}: run {i}{_run_label(r)} has the id {r['task']}, at or above the first id "
                f"of the {ext['family']!r} tasks ({lo}): their ids must not clash"
            )


def _check_choices(payload: dict, path: str) -> None:
    """The optional ``choices`` entry: the deployed controller's choice on each of its tasks."""
    if "choices" not in payload:
        return
    choices = payload["choices"]
    if (
        DEPLOYED not in payload["controllers"]
        or not isinstance(choices, dict)
        or not set(choices) <= set(payload["plants"])
    ):
        raise ValueError(
            f"{path}: 'choices' must map the file's plants to the deployed controller's "
            f"choices, and the file must run it ({DEPLOYED})"
        )
    made: dict = {}
    for p, rows in choices.items():
        for k, row in enumerate(rows if isinstance(rows, list) else [None]):
            ok = (
                isinstance(row, dict)
                and set(row) == set(_CHOICE_KEYS)
                and _is_int(row["task"]) and row["task"] >= 0
                and row["choice"] in DEPLOYED_PARTS
                and row["reason"] in PREDICTION_REASONS
                and _is_finite(row["time_s"]) and row["time_s"] >= 0
            )  # fmt: skip
            if not ok:
                raise ValueError(
                    f"{path}: 'choices' {p!r} row {k} must be {{'task': an id, 'choice': one of "
                    f"{', '.join(DEPLOYED_PARTS)}, 'reason': one of {', '.join(PREDICTION_REASONS)}, "
                    f"'time_s': seconds >= 0}}, got {row!r:.120}"
                )
            if (p, row["task"]) in made:
                raise ValueError(f"{path}: 'choices' {p!r} gives task {row['task']} twice")
            made[p, row["task"]] = row["choice"]
    for i, r in enumerate(payload["results"]):
        if r["controller"] != DEPLOYED:
            continue
        key = (r["plant"], r["task"])
        if made.get(key) != r["choice"]:
            what = f"the choice {made[key]!r}" if key in made else "no choice"
            raise ValueError(
                f"{path}: run {i}{_run_label(r)} deployed {r['choice']!r}, but 'choices' gives "
                f"{what} for its task"
            )


def _check_tuning(payload: dict, path: str) -> None:
    """The tuning set-up, the sweeps and the chosen parameters of a results file."""
    plants, controllers = payload["plants"], payload["controllers"]
    sw = payload["tuning_setup"]
    if not isinstance(sw, dict) or set(sw) != {"tasks", "seeds", "conditions", "steps", "grids"}:
        raise ValueError(
            f"{path}: 'tuning_setup' must give the tuning tasks, seeds, conditions, steps and grids"
        )
    seeds = sw["seeds"]
    ok = (
        _is_int(sw["tasks"]) and sw["tasks"] >= 0
        and isinstance(seeds, dict) and set(seeds) == {"tuning", "test"}
        and all(_is_int(v) and v >= 0 for v in seeds.values())
        and _is_int(sw["steps"]) and sw["steps"] >= 1
        and isinstance(sw["conditions"], list)
        and all(c in payload["conditions"] for c in sw["conditions"])
    )  # fmt: skip
    if not ok:
        raise ValueError(
            f"{path}: 'tuning_setup' must hold a count of tasks (>= 0), the seeds "
            "{'tuning', 'test'} (integers >= 0), a step budget (>= 1) and conditions of the file"
        )
    grids = sw["grids"]
    if not isinstance(grids, dict) or set(grids) != set(controllers):
        raise ValueError(f"{path}: 'tuning_setup' grids must give one grid per controller")
    for c, grid in grids.items():
        if not isinstance(grid, dict) or not all(
            isinstance(v, list) and v and all(_is_finite(x) for x in v) for v in grid.values()
        ):
            raise ValueError(
                f"{path}: the tuning grid of {c!r} must map parameters to lists of finite numbers"
            )
    for key in ("sweeps", "chosen"):
        if not set(payload[key]) <= set(plants):
            raise ValueError(
                f"{path}: {key!r} names a plant the file does not: {sorted(payload[key])}"
            )
    for p, by_controller in payload["chosen"].items():
        if not isinstance(by_controller, dict) or not set(by_controller) <= set(controllers):
            raise ValueError(
                f"{path}: 'chosen' of {p!r} must map the file's controllers to parameters"
            )
        for c, params in by_controller.items():
            if not isinstance(params, dict) or not all(
                isinstance(k, str) and _is_finite(v) for k, v in params.items()
            ):
                raise ValueError(
                    f"{path}: 'chosen' {p!r} {c!r} must map parameter names to finite numbers"
                )
    for p, by_controller in payload["sweeps"].items():
        if not isinstance(by_controller, dict) or not set(by_controller) <= set(controllers):
            raise ValueError(f"{path}: 'sweeps' of {p!r} must map the file's controllers to sweeps")
        for c, by_param in by_controller.items():
            if not isinstance(by_param, dict):
                raise ValueError(f"{path}: 'sweeps' {p!r} {c!r} must map parameters to rows")
            for name, rows in by_param.items():
                for k, row in enumerate(rows if isinstance(rows, list) else [None]):
                    ok = (
                        isinstance(row, dict)
                        and set(row) == {"value", "success_rate", "median_final_error"}
                        and _is_finite(row["value"])
                        and _is_finite(row["success_rate"])
                        and 0 <= row["success_rate"] <= 1
                        and _is_finite(row["median_final_error"])
                        and row["median_final_error"] >= 0
                    )
                    if not ok:
                        raise ValueError(
                            f"{path}: 'sweeps' {p!r} {c!r} {name!r} row {k} must be "
                            "{'value', 'success_rate' in [0, 1], 'median_final_error' >= 0}, "
                            f"finite numbers; got {row!r:.80}"
                        )


def _check_table(payload: dict, path: str) -> None:
    """The headline table: rows of the right keys and ranges, one per group of runs, counted right."""
    counts: dict[tuple, int] = {}
    for r in payload["results"]:
        k = (r["plant"], r["controller"], r["condition"])
        counts[k] = counts.get(k, 0) + 1
    keys = set(_TABLE_KEYS) | {f"success_{b}" for b in payload["budgets"]}
    seen = set()
    for k, row in enumerate(payload["table"]):
        if not isinstance(row, dict) or set(row) != keys:
            got = sorted(row) if isinstance(row, dict) else type(row).__name__
            raise ValueError(
                f"{path}: 'table' row {k} must have the keys {sorted(keys)}, got {got}"
            )
        group = (row["plant"], row["controller"], row["condition"])
        if group not in counts or group in seen:
            raise ValueError(
                f"{path}: 'table' row {k} is for {group}, which is no group of runs of the file "
                "(or a second row for one)"
            )
        seen.add(group)
        if row["tasks"] != counts[group]:
            raise ValueError(
                f"{path}: 'table' row {k} ({', '.join(group)}) counts {row['tasks']!r} tasks, "
                f"but the file holds {counts[group]} runs of that group"
            )
        rates = [row[f"success_{b}"] for b in payload["budgets"]]
        numbers = [row["median_final_error_mm"], row["median_step_time_us"], row["sensed_nodes"]]
        ok = (
            all(_is_finite(x) and 0 <= x <= 1 for x in rates)
            and all(_is_finite(x) and x >= 0 for x in numbers)
            and _is_number(row["median_steps"])
            and (row["median_steps"] != row["median_steps"] or row["median_steps"] >= 0)
        )
        if not ok:
            raise ValueError(
                f"{path}: 'table' row {k} ({', '.join(map(str, group))}) holds a value out of "
                "range: success rates in [0, 1], medians >= 0"
            )
    if seen != set(counts):
        raise ValueError(
            f"{path}: 'table' lacks a row for {sorted(set(counts) - seen)[0]}: one row per group "
            "of runs"
        )


def load_results(path: str) -> dict:
    """The stored benchmark: the JSON object written by :func:`write_results`, checked whole.

    The file must be bounded (size, depth, valid JSON, no key given twice: see
    :func:`asapbook.benchmark.tasks.load_tasks`), and its content consistent: the
    keys of :data:`RESULT_KEYS` (and the optional ``OPTIONAL_KEYS``, no
    other), valid settings, a success tolerance equal to theirs, increasing
    budgets, plants and controllers the benchmark knows, sensing conditions and a
    tuning set-up of the right form, sweeps and chosen parameters of those plants
    and controllers; every run with exactly the fields of :class:`Result`, of the
    right types (integers, booleans and strings where they belong), finite and in
    range (steps within the budget, nodes sensed on the rod, unsettled steps at
    most the steps, no negative metric), of a plant, controller and condition of
    the file, a success within the tolerance and never blocked, no run twice; and
    one table row per group of runs, counting them.

    Runs stored before the arrival rule lack :data:`LATER_FIELDS`; a run has all of
    them or none. Where they are, they are checked against the run and the
    settings: ``arrived_at`` is ``steps - settle + 1`` for a success and None
    otherwise, ``hover_share`` is in [0, 1] (not None for a success), ``settled``
    pairs the settings' ``sweep`` tolerances, in order, with steps within the run
    (every tolerance above the run's own settled, for a success), and ``choice``
    names a part of the deployed controller for its runs and is None for every
    other. The optional ``external`` entry (other labs' tasks: their family,
    count, first id and conditions) must match the runs of that family, whose ids
    no other run reaches; the optional ``choices`` entry (the deployed controller's
    choice on each task) must agree with its runs.

    Raises
    ------
    ValueError
        If any check fails; the message names the file, the run (its number,
        task, controller and condition) or table row, and the key.
    """
    payload = _read_json(path, "a benchmark results file")
    _check_payload(payload, path)
    return payload


def same_result(a: dict, b: dict, rtol: float = 1e-6, atol: float = 1e-9) -> bool:
    """Whether two results agree on every deterministic field (:data:`DETERMINISTIC_FIELDS`).

    Numbers agree to ``rtol`` and ``atol``, everything else exactly. A field of
    :data:`LATER_FIELDS` is compared only when both runs have it: a run stored before
    the arrival rule agrees with its re-run on the fields it has, and two runs of the
    rule's time are compared on all of them.
    """
    for k in DETERMINISTIC_FIELDS:
        if k in LATER_FIELDS and (k not in a or k not in b):
            continue
        if not _same_value(a[k], b[k], rtol, atol):
            return False
    return True


def _same_value(x: object, y: object, rtol: float, atol: float) -> bool:
    if isinstance(x, (list, tuple)) or isinstance(y, (list, tuple)):
        return (
            isinstance(x, (list, tuple))
            and isinstance(y, (list, tuple))
            and len(x) == len(y)
            and all(_same_value(u, v, rtol, atol) for u, v in zip(x, y))
        )
    if x is None or y is None:
        return x is None and y is None
    if isinstance(x, float) or isinstance(y, float):
        return bool(np.isclose(x, y, rtol=rtol, atol=atol))
    return x == y


def run_budget(payload: dict, result: dict) -> int | None:
    """The step budget a stored run was made with, where it is not the loop's.

    Other labs' tasks may run with a budget of their own (``payload["external"]["steps"]``);
    re-making one of their runs needs it (``run_one(..., steps=...)``).

    Parameters
    ----------
    payload : dict
        A results file's content (:func:`load_results`).
    result : dict
        One of its runs.

    Returns
    -------
    int or None
        The external budget for a run of the external family that has one; None (the
        loop's budget) otherwise.
    """
    ext = payload.get("external")
    if ext is not None and result["family"] == ext["family"]:
        return ext.get("steps")
    return None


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


def budget_curve(results: Sequence[dict], budgets: Sequence[int], tol: float | None = None) -> dict:
    """Success within each budget, with 95 % Wilson bands: ``{"budget", "rate", "lo", "hi", "n"}`` arrays.

    ``tol``: a tolerance of the runs' sweep to judge them by (:func:`success_at`)."""
    n = len(results)
    if n == 0:
        raise ValueError("budget_curve needs at least one run")
    rate, lo, hi = [], [], []
    for b in budgets:
        k = sum(success_at(r, b, tol) for r in results)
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
