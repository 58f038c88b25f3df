"""Running the benchmark: one task with one controller under one sensing condition, and a whole suite."""

from __future__ import annotations

import json
import os
import sys
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, replace

import numpy as np

from asap._checks import as_choice, as_count, as_flag, as_names, as_optional_count
from asap.control import CONTROLLERS as LIBRARY_CONTROLLERS
from asap.control import make_controller
from asap.loop import LoopSettings, Record, simulate
from asap.prediction import PREDICT_LOOP, Prediction, choose_controller
from asapbook.runner import BLAS_THREAD_VARIABLES, Runner

from .declared import DEPLOYED, DEPLOYED_PARTS, EXTERNAL_FIRST_ID
from .protocol import CONDITIONS, CONTROLLERS, DEFAULTS, GRIDS, TUNING_CONDITIONS, TUNING_STEPS
from .results import BENCHMARK_CONTROLLERS, Result, results_payload
from .tasks import (
    EXTERNAL_FAMILIES,
    PLANTS,
    SETTINGS,
    TEST_SEED,
    TUNING_SEED,
    Settings,
    Task,
    check_rod_size,
    generate_tasks,
    make_plant,
)
from .yu_tasks import FAMILY as YU_FAMILY
from .yu_tasks import yu_tasks

__all__ = [
    "RUN_COST",
    "deployed_choice",
    "deployed_params",
    "derived_runs",
    "prediction_loop",
    "replay",
    "run_one",
    "run_suite",
    "split_deployed",
    "tune",
    "tuning_score",
]

#: Rough cost of one loop step [ms] by plant, and the factor of the controllers whose Jacobian
#: re-solves the plant (the oracle of MuJoCo's rod differences MuJoCo's forces, ~5 ms a step)
#: or an ARAP model; measured on this benchmark's rods. Only the order in which runs are sent uses it.
RUN_COST = {
    "plant": {"arap": 0.5, "elastic": 1.8, "mujoco": 1.0},
    "controller": {("mujoco", "oracle"): 5.0, "arap": 1.5},
    "family": {"hard": 2.0, "yu2023": 2.0},
}
#: Rough cost [ms] of the deployed controller's prediction on a task, by family (the model
#: rod's loop runs to the budget where the offline law does not arrive: Yu et al.'s shapes).
#: Only the order in which the predictions are sent uses it.
CHOICE_COST = {"yu2023": 12000.0}
#: The controllers that start from diminishing rigidity: tuned after it, with its decay ``k``.
_FROM_DR = ("broyden", "broyden-safe")


def run_one(
    task: Task,
    controller: str,
    condition: str,
    settings: Settings = SETTINGS,
    params: dict | None = None,
    seed: int = 0,
    return_record: bool = False,
    steps: int | None = None,
    choice: str | None = None,
) -> Result | tuple[Result, Record]:
    """Run one task with one controller under one sensing condition and measure it.

    The controller is a name of :func:`asap.make_controller`, or the deployed
    controller (``asapbook.benchmark.declared.DEPLOYED``): the offline law where
    :func:`asap.choose_controller` predicts that it arrives (on a model rod, with
    the robot's limits of :func:`prediction_loop`; the prediction never sees the
    run's rod), adaptive ASAP otherwise (:func:`deployed_choice`). Each part runs
    with its own parameters (:func:`split_deployed`), built as the benchmark
    builds that controller, so a deployed run is the run of the part it deployed,
    bit for bit; the part deployed is the result's ``choice``.

    Parameters
    ----------
    task : Task
        The task.
    controller : str
        A name of :func:`asap.make_controller`, or the deployed controller's.
    condition : str
        A key of :data:`CONDITIONS`.
    settings : Settings, optional
        Rods and loop (the loop's ``settle`` and ``sweep`` give the arrival rule and
        the tolerances watched besides ``tol``).
    params : dict, optional
        The controller's parameters (``gain``, ``k``, ``alpha``, ...); the deployed
        controller's are its parts', named ``"asap.gain"``, ``"asap-adaptive.alpha"``,
        ... (:func:`deployed_params`).
    seed : int, optional
        Seed of the sensing noise (combined with the task and condition).
    return_record : bool, optional
        Also return the run's :class:`asap.Record`.
    steps : int, optional
        Another step budget than the settings' (the tuning runs use a shorter one);
        the deployed controller's prediction runs with it too.
    choice : str, optional
        For the deployed controller, the part already chosen on this task with these
        settings, parameters and budget by :func:`deployed_choice` (the suite makes
        each choice once per task, not once per sensing condition); None: chosen here.
        The run's ``run_time_s`` then leaves the prediction's time out.

    Returns
    -------
    Result, or (Result, Record)

    Raises
    ------
    ValueError
        Before anything is built: if ``task`` is not a :class:`Task` (of a known
        plant), ``controller`` or ``condition`` is unknown, ``settings`` is not a
        :class:`Settings`, ``params`` is not a dict of parameters by name (the
        oracle's plant is the run's own and cannot be given; the deployed
        controller's must name its parts), ``seed`` or ``steps`` is not a whole
        number, ``return_record`` not a bool, or ``choice`` is given to another
        controller than the deployed one or is not one of its parts.
    """
    _check_run_args(task, controller, condition, settings, params)
    seed = as_count(seed, "seed")
    return_record = as_flag(return_record, "return_record")
    steps = as_optional_count(steps, "steps (the step budget)")
    if choice is not None:
        if controller != DEPLOYED:
            raise ValueError(
                f"choice is the deployed controller's ({DEPLOYED}), not the {controller!r} one's"
            )
        as_choice(choice, "choice of the deployed controller", DEPLOYED_PARTS)
    started = time.process_time()
    params = dict(params or {})
    rest = task.rest(settings)
    rig = task.rig
    plant = make_plant(task.plant, rest, rig, settings, run=True)
    if controller == DEPLOYED:
        if choice is None:
            choice, _ = deployed_choice(task, settings, params, steps)
        part = split_deployed(params, settings.gain)[choice]
        ctrl = make_controller(choice, rest, task.servoed, rig, **part)
    else:
        kw = {"gain": settings.gain, **params}
        if controller == "oracle":
            kw["plant"] = plant
        ctrl = make_controller(controller, rest, task.servoed, rig, **kw)
    loop = settings.loop.replace(
        seed=(seed, task.id, sorted(CONDITIONS).index(condition)), **CONDITIONS[condition]
    )
    if steps is not None:
        loop = loop.replace(steps=steps)
    rec = simulate(ctrl, plant, np.asarray(task.targets), loop)
    per_point = rec.point_errors()[-1]
    edges = np.diff(rec.shapes, axis=1)
    rest_len = np.hypot(*np.diff(rest, axis=0).T)
    strain = np.hypot(edges[..., 0], edges[..., 1]) / rest_len - 1.0
    centre = rec.grippers[..., :2].reshape(len(rec.grippers), -1, 2)
    path = float(np.sum(np.hypot(*np.diff(centre, axis=0).transpose(2, 0, 1))))
    result = Result(
        task=task.id,
        plant=task.plant,
        family=task.family,
        controller=controller,
        condition=condition,
        success=bool(rec.converged),
        steps=rec.steps,
        final_error=float(per_point.max()),
        path_length=path,
        max_stretch=float(max(strain.max(), 0.0)),
        max_compression=float(max(0.0, -strain.min())),
        step_time_us=float(1e6 * np.median(rec.compute_time)) if rec.steps else 0.0,
        sensed_nodes=int(ctrl.sensed_nodes),
        run_time_s=time.process_time() - started,
        blocked=bool(rec.blocked),
        unsettled=int(np.count_nonzero(~rec.plant_converged)),
        split=task.split,
        params=params,
        arrived_at=None if rec.arrived_at is None else int(rec.arrived_at),
        hover_share=None if rec.hover_share is None else float(rec.hover_share),
        settled=[[float(tol), None if k is None else int(k)] for tol, k in rec.settled],
        choice=choice if controller == DEPLOYED else None,
    )
    return (result, rec) if return_record else result


def deployed_params(chosen: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
    """The deployed controller's parameters: its parts', named ``"<part>.<parameter>"``.

    The deployed controller is tuned as its two parts are (it has no grid of its
    own): ASAP's gain for the offline law, adaptive ASAP's parameters where it
    falls back.

    Parameters
    ----------
    chosen : mapping
        Controller name to its parameters; must hold both parts
        (``asapbook.benchmark.declared.DEPLOYED_PARTS``).

    Returns
    -------
    dict
        ``{"asap.gain": ..., "asap-adaptive.gain": ..., "asap-adaptive.alpha": ..., ...}``.

    Raises
    ------
    ValueError
        If a part is missing.
    """
    missing = [c for c in DEPLOYED_PARTS if c not in chosen]
    if missing:
        raise ValueError(
            f"the deployed controller is tuned as its parts are: the parameters of "
            f"{', '.join(missing)} are missing"
        )
    return {f"{c}.{name}": value for c in DEPLOYED_PARTS for name, value in chosen[c].items()}


def split_deployed(params: Mapping[str, float] | None, gain: float) -> dict[str, dict]:
    """The deployed controller's parameters (:func:`deployed_params`) back by part.

    Parameters
    ----------
    params : mapping or None
        ``"<part>.<parameter>"`` to values.
    gain : float
        The gain of a part whose own is not given (the settings' gain).

    Returns
    -------
    dict
        Part name to its options for :func:`asap.make_controller` (the gain always).

    Raises
    ------
    ValueError
        If a name is not ``"<part>.<parameter>"`` of a part, or the offline law is
        given another parameter than its gain.
    """
    out: dict[str, dict] = {c: {"gain": gain} for c in DEPLOYED_PARTS}
    for key, value in (params or {}).items():
        part, dot, name = key.partition(".") if isinstance(key, str) else ("", "", "")
        if not dot or part not in out or not name:
            raise ValueError(
                f"the deployed controller's parameter {key!r} must be named '<part>.<name>', "
                f"<part> one of {', '.join(DEPLOYED_PARTS)}"
            )
        out[part][name] = value
    extra = sorted(set(out[DEPLOYED_PARTS[0]]) - {"gain"})
    if extra:
        raise ValueError(
            f"the deployed controller's offline law takes only its gain, not {', '.join(extra)}"
        )
    return out


def prediction_loop(settings: Settings = SETTINGS, steps: int | None = None) -> LoopSettings:
    """The loop the deployed controller's prediction runs on its model rod: the robot's.

    The benchmark loop's period, tolerance, speed limits, strain limit and step
    budget (``steps``, if given), and :data:`asap.prediction.PREDICT_LOOP` for the
    rest: no sensing noise or delay (the prediction runs offline, before the robot
    moves) and the arrival at the first step within the tolerance (a noise-free
    model's error does not hover at the tolerance). With the benchmark's
    :data:`SETTINGS` it is :data:`asap.prediction.PREDICT_LOOP` itself.

    Parameters
    ----------
    settings : Settings, optional
        The benchmark's settings.
    steps : int, optional
        Another step budget than the loop's.

    Returns
    -------
    asap.LoopSettings
    """
    loop = settings.loop
    return PREDICT_LOOP.replace(
        dt=loop.dt,
        steps=loop.steps if steps is None else steps,
        tol=loop.tol,
        max_speed=loop.max_speed,
        max_rate=loop.max_rate,
        max_strain=loop.max_strain,
    )


def deployed_choice(
    task: Task,
    settings: Settings = SETTINGS,
    params: Mapping[str, float] | None = None,
    steps: int | None = None,
) -> tuple[str, Prediction]:
    """Which part the deployed controller deploys on a task, and the prediction that chose it.

    :func:`asap.choose_controller` on the task's nominal rest shape, grasp, servoed
    nodes and targets, with ASAP's gain and the robot's loop (:func:`prediction_loop`):
    ``"asap"`` where :func:`asap.predict` says the offline law arrives
    (``arrives is True``), ``"asap-adaptive"`` otherwise (a predicted failure or an
    undecided one). The prediction runs on a model rod; it never sees the task's
    plant, nor the sensing condition, so the choice is the same under every condition.

    Parameters
    ----------
    task : Task
        The task.
    settings : Settings, optional
        Rods and loop.
    params : mapping, optional
        The deployed controller's parameters (:func:`deployed_params`).
    steps : int, optional
        Another step budget than the loop's.

    Returns
    -------
    (str, asap.Prediction)

    Raises
    ------
    ValueError
        For parameters that do not name the parts or that adaptive ASAP does not take.
    """
    parts = split_deployed(params, settings.gain)
    offline, adaptive = (parts[c] for c in DEPLOYED_PARTS)
    _, prediction = choose_controller(
        task.rest(settings), task.rig, task.servoed, np.asarray(task.targets),
        gain=offline["gain"], settings=prediction_loop(settings, steps),
        **{k: v for k, v in adaptive.items() if k != "gain"},
    )  # fmt: skip
    return (DEPLOYED_PARTS[0] if prediction.arrives is True else DEPLOYED_PARTS[1]), prediction


def _check_run_args(task, controller, condition, settings, params) -> None:
    """What :func:`run_one` is given, checked before anything is built."""
    if not isinstance(task, Task):
        raise ValueError(f"task must be an asapbook.benchmark.Task, got {type(task).__name__}")
    as_choice(task.plant, "plant of the task", PLANTS)
    as_choice(controller, "controller", BENCHMARK_CONTROLLERS)
    if not isinstance(condition, str) or condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}: use one of {', '.join(CONDITIONS)}")
    if not isinstance(settings, Settings):
        raise ValueError(
            f"settings must be an asapbook.benchmark.Settings, got {type(settings).__name__}"
        )
    if params is not None and (
        not isinstance(params, dict) or not all(isinstance(k, str) for k in params)
    ):
        raise ValueError(
            f"params must be a dict of the controller's parameters by name, got {params!r:.80}"
        )
    if params and "plant" in params:
        raise ValueError("params cannot give the plant: the oracle reads the run's own plant")
    if controller == DEPLOYED:
        split_deployed(params, settings.gain)


def replay(
    task: Task,
    controller: str,
    condition: str,
    settings: Settings = SETTINGS,
    params: dict | None = None,
    seed: int = 0,
) -> tuple[Result, Record]:
    """``(Result, Record)``: :func:`run_one` exactly as the benchmark runs it, plus the full
    :class:`asap.Record` of that run (the one :func:`run_one` itself produced)."""
    return run_one(task, controller, condition, settings, params, seed, return_record=True)


def tuning_score(results: Sequence[dict]) -> tuple[float, float]:
    """How a parameter value did on the tuning runs: ``(success rate, -median final error)``, to maximise.

    Raises
    ------
    ValueError
        If there is no run (a rate of nothing is no score).
    """
    if not len(results):
        raise ValueError("tuning_score needs at least one tuning run: there are no tuning tasks")
    return (
        float(np.mean([r["success"] for r in results])),
        -float(np.median([r["final_error"] for r in results])),
    )


def _run(job) -> dict:
    """One run: ``(task, controller, condition, params, settings, steps[, choice])``."""
    task, controller, condition, params, settings, steps, *choice = job
    return asdict(
        run_one(
            task, controller, condition, settings, params, steps=steps,
            choice=choice[0] if choice else None,
        )
    )  # fmt: skip


def _choose(job) -> dict:
    """The deployed controller's choice on one task: ``(task, params, settings)`` to a row
    ``{"task", "choice", "reason", "time_s"}`` (the prediction's process time)."""
    task, params, settings = job
    started = time.process_time()
    choice, prediction = deployed_choice(task, settings, params)
    return {
        "task": task.id,
        "choice": choice,
        "reason": prediction.reason,
        "time_s": time.process_time() - started,
    }


def _choice_cost(job) -> float:
    """An estimate of a prediction's time [ms] from :data:`CHOICE_COST`."""
    return CHOICE_COST.get(job[0].family, 300.0)


def _cost(job) -> float:
    """An estimate of a run's time [ms] from :data:`RUN_COST` (its full step budget)."""
    task, controller, _condition, _params, settings, steps, *_ = job
    per_step = RUN_COST["plant"].get(task.plant, 1.0)
    factors = RUN_COST["controller"]
    per_step *= factors.get((task.plant, controller), factors.get(controller, 1.0))
    per_step *= RUN_COST["family"].get(task.family, 1.0)
    return per_step * (steps if steps is not None else settings.loop.steps)


def _suite(job) -> list[Task]:
    count, plant, seed, settings, split = job
    return generate_tasks(count, plant, seed, settings, split=split)


def _log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def _tune_rounds(runner, tuning, settings, chosen, sweeps, controllers, say, grids) -> None:
    """Coordinate search for ``controllers``: round r tunes each one's r-th parameter, one batch."""
    depth = max(len(grids[c]) for c in controllers)
    for round_ in range(depth):
        cells = [
            (p, c, name, v)
            for c in controllers
            if round_ < len(grids[c])
            for name in [list(grids[c])[round_]]
            for p in tuning
            for v in grids[c][name]
        ]
        jobs = [
            (t, c, cond, {**chosen[p][c], name: v}, settings, TUNING_STEPS)
            for p, c, name, v in cells
            for t in tuning[p]
            for cond in TUNING_CONDITIONS
        ]
        res = iter(
            runner.map(
                _run, jobs, label=f"tuning {'/'.join(controllers)} round {round_ + 1}", cost=_cost
            )
        )
        best: dict = {}
        for p, c, name, v in cells:
            score = tuning_score([next(res) for _ in tuning[p] for _ in TUNING_CONDITIONS])
            sweeps[p][c].setdefault(name, []).append(
                {"value": v, "success_rate": score[0], "median_final_error": -score[1]}
            )
            if (p, c, name) not in best or score > best[(p, c, name)][0]:
                best[(p, c, name)] = (score, v)
        for (p, c, name), (score, v) in best.items():
            chosen[p][c][name] = v
            say(f"{p} {c}: {name} = {v} (tuning success {score[0]:.0%})")


def _check_grids(grids: object, controllers: Sequence[str]) -> dict[str, dict[str, tuple]]:
    """Tuning grids checked: a grid for each of ``controllers``, of parameters the tuning
    starts from (:data:`DEFAULTS`), each with distinct finite values."""
    if not isinstance(grids, Mapping):
        raise ValueError(
            f"grids must map controller names to their tuning grids, got {type(grids).__name__}"
        )
    out: dict[str, dict[str, tuple]] = {}
    for c in controllers:
        grid = grids.get(c)
        if not isinstance(grid, Mapping) or not grid:
            raise ValueError(
                f"grids has no grid for the {c!r} controller: each controller tuned needs one "
                "(parameter name to the values tried)"
            )
        checked = {}
        for name, values in grid.items():
            if name not in DEFAULTS:
                raise ValueError(
                    f"the grid of {c!r} tunes {name!r}, which the tuning has no start for: "
                    f"use some of {', '.join(DEFAULTS)}"
                )
            try:
                vals = tuple(float(v) for v in values)
            except (TypeError, ValueError) as exc:
                raise ValueError(
                    f"the grid of {c!r} for {name!r} must be a sequence of numbers"
                ) from exc
            ok = bool(vals) and all(np.isfinite(vals)) and len(set(vals)) == len(vals)
            if not ok or any(isinstance(v, bool) for v in values):
                raise ValueError(
                    f"the grid of {c!r} for {name!r} must hold distinct finite numbers, got "
                    f"{values!r:.80}"
                )
            checked[name] = tuple(values)
        out[c] = checked
    return out


def tune(
    runner: Runner,
    tuning: dict[str, list[Task]],
    settings: Settings = SETTINGS,
    controllers: Sequence[str] = CONTROLLERS,
    log: Callable[[str], None] | None = None,
    grids: Mapping[str, Mapping[str, Sequence[float]]] = GRIDS,
) -> tuple[dict, dict]:
    """Tune every controller's parameters per plant on the tuning suites only.

    One parameter at a time in the order of its grid in ``grids`` (the gain first),
    each value run on every tuning task under :data:`TUNING_CONDITIONS` with a budget
    of :data:`TUNING_STEPS` (and the arrival rule of ``settings.loop``); the value with
    the best :func:`tuning_score` is kept, and the next parameter is tuned with it.
    Broyden (and the guarded Broyden) start from diminishing rigidity with the decay
    chosen for diminishing rigidity, so they are tuned after it. ``controllers``
    defaults to the benchmark's :data:`CONTROLLERS`; any name of :data:`asap.CONTROLLERS`
    with a grid may be given. A controller's tuning runs are the sum of its grid's
    lengths times the tuning tasks times the tuning conditions.

    Parameters
    ----------
    runner : asapbook.runner.Runner
        Where the runs go.
    tuning : dict
        Plant to its tuning tasks.
    settings : Settings, optional
        Rods and loop.
    controllers : sequence of str, optional
        The controllers to tune.
    log : callable, optional
        Where the chosen values are reported.
    grids : mapping, optional
        Controller to its grid (parameter to the values tried, in the order tuned):
        the first benchmark's :data:`GRIDS` by default,
        ``asapbook.benchmark.declared.EQUAL_GRIDS`` for the second.

    Returns
    -------
    (dict, dict)
        ``chosen[plant][controller]`` parameters, and ``sweeps[plant][controller][param]``
        rows ``{"value", "success_rate", "median_final_error"}``.

    Raises
    ------
    ValueError
        If ``runner`` has no ``map``, ``controllers`` is not a list of known names
        (the deployed controller is tuned as its parts are, not here), a controller
        has no grid in ``grids`` or a grid is bad, ``tuning`` does not map known plants
        to non-empty lists of tasks, or ``log`` is not callable.
    """
    if not callable(getattr(runner, "map", None)):
        raise ValueError(f"runner must be an asapbook.runner.Runner, got {type(runner).__name__}")
    if not isinstance(controllers, (str, bytes)) and DEPLOYED in list(controllers):
        raise ValueError(
            f"the deployed controller ({DEPLOYED}) is tuned as its parts are "
            f"({', '.join(DEPLOYED_PARTS)}): tune them, and give it their parameters "
            "(deployed_params)"
        )
    controllers = as_names(controllers, "controllers", LIBRARY_CONTROLLERS)
    grids = _check_grids(grids, controllers)
    if not isinstance(tuning, dict) or not tuning:
        raise ValueError("tuning must map each plant to its tuning tasks")
    for p, ts in tuning.items():
        as_choice(p, "plant", PLANTS)
        if not isinstance(ts, list) or not ts or not all(isinstance(t, Task) for t in ts):
            raise ValueError(
                f"the tuning tasks of {p!r} must be a non-empty list of asapbook.benchmark.Task"
            )
    if log is not None and not callable(log):
        raise ValueError(f"log must be a function or None, got {type(log).__name__}")
    say = log or (lambda _m: None)
    chosen = {
        p: {c: {name: DEFAULTS[name] for name in grids[c]} for c in controllers} for p in tuning
    }
    sweeps: dict = {p: {c: {} for c in controllers} for p in tuning}
    first = [c for c in controllers if c not in _FROM_DR]
    if first:
        _tune_rounds(runner, tuning, settings, chosen, sweeps, first, say, grids)
    then = [c for c in controllers if c in _FROM_DR]
    if then:
        for p in tuning:
            for c in then:
                chosen[p][c]["k"] = chosen[p]["dr"]["k"] if "dr" in controllers else DEFAULTS["k"]
        _tune_rounds(runner, tuning, settings, chosen, sweeps, then, say, grids)
    return chosen, sweeps


def run_suite(
    tasks_per_plant: int = 200,
    tuning_tasks: int = 20,
    workers: int | None = None,
    settings: Settings = SETTINGS,
    log: Callable[[str], None] | None = _log,
    scheduler: str | None = None,
    plants: Sequence[str] = PLANTS,
    controllers: Sequence[str] = CONTROLLERS,
    grids: Mapping[str, Mapping[str, Sequence[float]]] = GRIDS,
    external: bool = False,
    external_conditions: Sequence[str] | None = None,
    external_tasks: int | None = None,
    conditions: Sequence[str] | None = None,
    external_controllers: Sequence[str] | None = None,
    external_steps: int | None = None,
) -> tuple[dict[str, list[Task]], dict[str, list[Task]], dict]:
    """The whole benchmark: suites, tuning, every test run; returns ``(tuning, test, payload)``.

    Steps: (1) the tuning and test suites of every plant (:func:`asapbook.benchmark.suites`,
    seeds fixed before tuning); (2) :func:`tune` on the tuning suites only, over
    ``grids``; (3) if the deployed controller runs, its choice on every test task
    (:func:`deployed_choice`, once per task: the prediction sees neither the plant's
    parameters nor the sensing condition), its parameters its parts' tuned ones
    (:func:`deployed_params`); (4) every test task with every controller (its tuned
    parameters) under every condition, with the budget of ``settings.loop.steps`` and
    the arrival rule of ``settings.loop`` (``settle``, ``sweep``). With ``external``,
    Yu et al.'s 100 desired shapes (:func:`asapbook.benchmark.yu_tasks.yu_tasks`, ids
    from ``asapbook.benchmark.declared.EXTERNAL_FIRST_ID``) join each plant's test
    suite, run under ``external_conditions`` with ``external_controllers`` and a budget
    of ``external_steps`` (the deployed controller's prediction is made only on the
    tasks it runs on). The deployed controller's runs are not made again: each is
    its chosen part's run on the same task and condition (the same loop, seed and
    parameters: the same run bit for bit), relabelled with its name, parameters and
    choice. The payload is what
    :func:`asapbook.benchmark.write_results` stores: the grids used, the settings
    (the arrival rule among them), the deployed controller's choices and the external
    tasks run; its ``machine`` entry lists the environments (Python, NumPy, SciPy,
    BLAS threads) of the processes that ran.

    The runs go through ``asapbook.runner.Runner``: ``workers=1`` runs
    them in this process, more workers on a local Dask cluster, and ``scheduler`` on
    an existing one; every run is seeded by its task and condition, so the results
    do not depend on where it ran, given the same floating-point kernels. The
    workers of a local cluster use one BLAS thread; with ``workers=1`` the runs
    use this process's BLAS threads, and a threaded 111 x 111 solve (MuJoCo's
    oracle) rounds differently. To reproduce the stored results in this process,
    set ``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS`` and ``MKL_NUM_THREADS`` to 1
    before NumPy is imported, as ``scripts/run_benchmark.py`` does; run in this process
    without them, ``run_suite`` warns (a RuntimeWarning).

    Parameters
    ----------
    tasks_per_plant : int, optional
        Test tasks per plant (generated; the external ones come besides).
    tuning_tasks : int, optional
        Tuning tasks per plant.
    workers : int, optional
        Worker processes (default: the machine's CPUs); not with ``scheduler``.
    settings : Settings, optional
        Rods and loop.
    log : callable, optional
        Where progress messages go (default: stderr with the time); ``None``
        silences them and the progress display.
    scheduler : str, optional
        Address of an existing Dask scheduler to run on.
    plants, controllers : sequence of str, optional
        Subsets (for small runs); the controllers default to the benchmark's
        :data:`CONTROLLERS`, and any name of :data:`asap.CONTROLLERS` may be given, or
        the deployed controller's (``asapbook.benchmark.declared.DEPLOYED``) with its
        two parts.
    grids : mapping, optional
        The tuning grids (default the first benchmark's :data:`GRIDS`;
        ``asapbook.benchmark.declared.EQUAL_GRIDS`` for the second).
    external : bool, optional
        Also run Yu et al.'s tasks on every plant.
    external_conditions : sequence of str, optional
        The sensing conditions of the external tasks (default: every condition).
    external_tasks : int, optional
        Run only the first this many of Yu et al.'s shapes (for small runs; default all).
    conditions : sequence of str, optional
        The sensing conditions of the generated test tasks (default: every condition).
    external_controllers : sequence of str, optional
        The controllers run on the external tasks: some of ``controllers`` (default all;
        the deployed controller needs its two parts among them).
    external_steps : int, optional
        The step budget of the external runs and of the deployed controller's
        prediction on them (default the loop's).

    Returns
    -------
    (dict, dict, dict)
        The tuning suites and the test suites by plant (the external tasks after the
        generated ones), and the results payload.

    Raises
    ------
    ValueError
        Before anything runs: if ``tasks_per_plant`` or ``tuning_tasks`` is not an
        integer of at least 1 (``tasks_per_plant`` at most the external tasks' first
        id, with ``external``), ``plants`` or ``controllers`` is not a list of known
        names (a bare string is refused; the deployed controller without both its
        parts is), a controller has no grid in ``grids`` or a grid is bad,
        ``settings`` is not a :class:`Settings` or makes the rod too short for a
        family (``asapbook.benchmark.tasks.check_rod_size``), ``external`` is not a
        bool, ``external_conditions`` or ``conditions`` not a list of conditions,
        ``external_controllers`` not some of ``controllers`` (the deployed one with its
        parts), ``external_tasks`` or ``external_steps`` not a count of at least 1
        (``external_steps`` at most the loop's budget), ``log`` is not
        callable, or ``workers`` or ``scheduler`` is bad, or both are given.
    RuntimeError
        If a run fails (``asapbook.runner.JobError``, a RuntimeError).
    """
    # everything is checked before a suite is drawn or a worker started
    tasks_per_plant = as_count(tasks_per_plant, "tasks_per_plant", minimum=1)
    tuning_tasks = as_count(
        tuning_tasks, "tuning_tasks (the controllers' parameters are tuned on them)", minimum=1
    )
    plants = as_names(plants, "plants", PLANTS)
    controllers = as_names(controllers, "controllers", BENCHMARK_CONTROLLERS)
    deployed = DEPLOYED in controllers
    missing = [c for c in DEPLOYED_PARTS if c not in controllers]
    if deployed and missing:
        raise ValueError(
            f"the deployed controller ({DEPLOYED}) is tuned as its parts are: run it with "
            f"{' and '.join(DEPLOYED_PARTS)} (missing: {', '.join(missing)})"
        )
    tuned = tuple(c for c in controllers if c != DEPLOYED)
    grids = _check_grids(grids, tuned)
    if not isinstance(settings, Settings):
        raise ValueError(
            f"settings must be an asapbook.benchmark.Settings, got {type(settings).__name__}"
        )
    check_rod_size(settings.n)
    external = as_flag(external, "external (run Yu et al.'s tasks too)")
    external_conditions = (
        tuple(CONDITIONS)
        if external_conditions is None
        else as_names(external_conditions, "external_conditions", tuple(CONDITIONS))
    )
    if external and tasks_per_plant > EXTERNAL_FIRST_ID:
        raise ValueError(
            f"tasks_per_plant = {tasks_per_plant}: the external tasks' ids start at "
            f"{EXTERNAL_FIRST_ID}, and the generated test tasks' must stay below them"
        )
    if log is not None and not callable(log):
        raise ValueError(f"log must be a function or None, got {type(log).__name__}")
    say = log or (lambda _msg: None)
    external_tasks = as_optional_count(external_tasks, "external_tasks", minimum=1)
    conditions = (
        tuple(CONDITIONS) if conditions is None
        else as_names(conditions, "conditions", tuple(CONDITIONS))
    )  # fmt: skip
    external_controllers = (
        controllers if external_controllers is None
        else as_names(external_controllers, "external_controllers", controllers)
    )  # fmt: skip
    if DEPLOYED in external_controllers and not set(DEPLOYED_PARTS) <= set(external_controllers):
        raise ValueError(
            f"external_controllers runs the deployed controller ({DEPLOYED}) without both its "
            f"parts ({', '.join(DEPLOYED_PARTS)}): its runs are theirs"
        )
    external_steps = as_optional_count(external_steps, "external_steps", minimum=1)
    if external_steps is not None and external_steps > settings.loop.steps:
        raise ValueError(
            f"external_steps = {external_steps} exceeds the loop's budget of "
            f"{settings.loop.steps} steps"
        )
    outside_settings = (
        settings if external_steps is None
        else replace(settings, loop=settings.loop.replace(steps=external_steps))
    )  # fmt: skip
    outside = {
        p: yu_tasks(p, settings, first_id=EXTERNAL_FIRST_ID)[:external_tasks]
        for p in plants
        if external
    }
    runner = Runner(workers, scheduler, progress=log is not None)  # checks the arguments first
    unpinned = [v for v in BLAS_THREAD_VARIABLES if os.environ.get(v) != "1"]
    if not runner.distributed and unpinned:
        warnings.warn(
            f"run_suite runs in this process, and {', '.join(unpinned)} "
            f"{'is' if len(unpinned) == 1 else 'are'} not 1: its BLAS may use several threads, "
            "whose round-off differs from the stored runs' (one thread each). Set them to 1 "
            "before NumPy is imported, as scripts/run_benchmark.py does",
            RuntimeWarning,
            stacklevel=2,
        )
    t0 = time.perf_counter()
    with runner:
        # the suites are drawn in the workers (asapbook.benchmark.suites's seeds): the tuning suites
        # first, then the test suites, which are drawn beside the tuning runs (MuJoCo's first:
        # it takes longest)
        drawing = {
            (plant, split): runner.submit(_suite, (count, plant, seed, settings, split))
            for split, count, seed in (
                ("tuning", tuning_tasks, TUNING_SEED),
                ("test", tasks_per_plant, TEST_SEED),
            )
            for plant in sorted(plants, key=lambda p: -RUN_COST["plant"].get(p, 1.0))
        }
        tuning = {plant: drawing[plant, "tuning"].result() for plant in plants}
        say(", ".join(f"{p}: {len(tuning[p])} tuning tasks" for p in plants) + " drawn")
        chosen, sweeps = tune(runner, tuning, settings, tuned, log, grids)
        t_tune = time.perf_counter() - t0
        generated = {plant: drawing[plant, "test"].result() for plant in plants}
        test = {plant: generated[plant] + outside.get(plant, []) for plant in plants}
        say(", ".join(f"{p}: {len(test[p])} test tasks" for p in plants) + " drawn")
        choices: dict[str, list[dict]] | None = None
        made: dict = {}
        if deployed:
            for plant in plants:
                chosen[plant][DEPLOYED] = deployed_params(chosen[plant])
            # a prediction only where the deployed controller runs
            asked = {
                plant: [t for t in ts if DEPLOYED in (
                    external_controllers if t.family in EXTERNAL_FAMILIES else controllers)]
                for plant, ts in test.items()
            }  # fmt: skip
            choices, made = _choices(runner, asked, chosen, settings, say, outside_settings)
        jobs = [
            (t, c, cond, chosen[plant][c], outside_settings if mine else settings, None)
            for plant in plants
            for t in test[plant]
            for mine in [t.family in EXTERNAL_FAMILIES]
            for c in (external_controllers if mine else controllers)
            if c != DEPLOYED
            for cond in (external_conditions if mine else conditions)
        ]
        results = runner.map(_run, jobs, label="test runs", cost=_cost)
        if deployed:
            results = results + derived_runs(
                results, made, chosen, [(plant, t) for plant in plants for t in test[plant]
                                        if DEPLOYED in (external_controllers
                                                        if t.family in EXTERNAL_FAMILIES
                                                        else controllers)]
            )  # fmt: skip
        say(f"{len(results)} runs ({(time.perf_counter() - t0) / 60:.1f} min so far)")
        environments = runner.environments
        busy = runner.busy_time

    described = None
    if external:
        described = {
            "family": YU_FAMILY, "tasks": len(next(iter(outside.values()))),
            "first_id": EXTERNAL_FIRST_ID, "conditions": list(external_conditions),
            "controllers": list(external_controllers), "steps": outside_settings.loop.steps,
        }  # fmt: skip
    payload = results_payload(
        settings, sweeps, chosen, results, time.perf_counter() - t0, tuning_tasks=tuning_tasks,
        plants=list(plants), controllers=list(controllers), tuning_time_s=t_tune,
        compute_time_s=busy, grids=grids, external=described, choices=choices,
    )  # fmt: skip
    payload["machine"]["workers"] = environments
    for env in environments:
        if env["numpy"] != payload["machine"]["numpy"]:
            say(
                f"warning: {env['processes']} worker process(es) ran NumPy {env['numpy']}, "
                f"this process has {payload['machine']['numpy']}: results may differ in the last bits"
            )
    return tuning, test, payload


def derived_runs(
    results: Sequence[dict],
    made: Mapping[tuple, tuple],
    chosen: Mapping[str, Mapping[str, Mapping]],
    tasks: Sequence[tuple[str, Task]],
) -> list[dict]:
    """The deployed controller's runs, each its chosen part's run relabelled.

    The deployed controller runs the part it chose with that part's tuned
    parameters, in the same loop with the same seed (:func:`run_one`): its run is the
    part's run bit for bit. So the benchmark makes the part's run once and gives the
    deployed controller a copy with its own name, parameters
    (:func:`deployed_params`) and ``choice``; ``run_time_s`` is the part's run's.

    Parameters
    ----------
    results : sequence of dict
        The test runs made (:class:`Result` as dicts), the parts' among them.
    made : mapping
        ``{(plant, task id, DEPLOYED): (choice,)}`` (the choices of ``_choices``).
    chosen : mapping
        ``chosen[plant][controller]`` parameters, the deployed controller's included.
    tasks : sequence of (str, Task)
        The (plant, task) pairs the deployed controller runs on.

    Returns
    -------
    list of dict
        One run per task of ``tasks`` and condition its chosen part ran under.

    Raises
    ------
    ValueError
        If a task has no choice, or its chosen part has no run under a condition
        another controller ran it under.
    """
    index = {(r["plant"], r["task"], r["controller"], r["condition"]): r for r in results}
    ran: dict[tuple, set] = {}
    for r in results:
        ran.setdefault((r["plant"], r["task"]), set()).add(r["condition"])
    out = []
    for plant, t in tasks:
        if (plant, t.id, DEPLOYED) not in made:
            raise ValueError(f"the deployed controller has no choice on {plant} task {t.id}")
        (choice,) = made[plant, t.id, DEPLOYED]
        conds = sorted(ran.get((plant, t.id), ()), key=list(CONDITIONS).index)
        for cond in conds:
            part = index.get((plant, t.id, choice, cond))
            if part is None:
                raise ValueError(
                    f"the deployed controller chose {choice} on {plant} task {t.id}, which has "
                    f"no run under {cond}: run the parts wherever the deployed controller runs"
                )
            out.append(
                {**part, "controller": DEPLOYED, "params": dict(chosen[plant][DEPLOYED]),
                 "choice": choice}
            )  # fmt: skip
    return out


def _choices(
    runner,
    test: dict[str, list[Task]],
    chosen: dict,
    settings: Settings,
    say,
    outside: Settings | None = None,
) -> tuple[dict[str, list[dict]], dict]:
    """The deployed controller's choice on every test task, one prediction per distinct
    question: tasks that pose the same problem with the same parameters on several plants
    (Yu et al.'s shapes) share one, as the prediction never sees the plant.

    Returns the payload's rows by plant and ``{(plant, task id, DEPLOYED): (choice,)}``.
    ``outside``: the settings of the external tasks' runs (their budget), which their
    predictions get too (default ``settings``).
    """
    keys: dict[tuple, int] = {}
    jobs, where = [], []
    for plant, ts in test.items():
        params = chosen[plant][DEPLOYED]
        for t in ts:
            key = _question(t, params)
            if key not in keys:
                keys[key] = len(jobs)
                mine = outside is not None and t.family in EXTERNAL_FAMILIES
                jobs.append((t, params, outside if mine else settings))
            where.append((plant, t, keys[key]))
    answers = runner.map(
        _choose, jobs, label="the deployed controller's choices", cost=_choice_cost
    )
    rows: dict[str, list[dict]] = {plant: [] for plant in test}
    made = {}
    for plant, t, k in where:
        row = {**answers[k], "task": t.id}  # time_s: the shared prediction's, if shared
        rows[plant].append(row)
        made[plant, t.id, DEPLOYED] = (row["choice"],)
    for plant, r in rows.items():
        share = np.mean([row["choice"] == DEPLOYED_PARTS[0] for row in r]) if r else float("nan")
        say(
            f"{plant}: the deployed controller deploys {DEPLOYED_PARTS[0]} on {share:.0%} of the tasks"
        )
    return rows, made


def _question(task: Task, params: Mapping) -> str:
    """What a prediction is asked: the task but for its id, plant and split, and the parameters."""
    d = asdict(task)
    for k in ("id", "plant", "split", "waypoints"):
        del d[k]
    return json.dumps([d, sorted(params.items())], sort_keys=True)
