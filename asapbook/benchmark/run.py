"""Running the benchmark: one task with one controller under one sensing condition, and a whole suite."""

from __future__ import annotations

import os
import sys
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import asdict

import numpy as np

from asap._checks import as_choice, as_count, as_flag, as_names, as_optional_count
from asap.control import CONTROLLERS as KNOWN_CONTROLLERS
from asap.control import make_controller
from asap.loop import Record, simulate
from asapbook.runner import BLAS_THREAD_VARIABLES, Runner

from .protocol import CONDITIONS, CONTROLLERS, DEFAULTS, GRIDS, TUNING_CONDITIONS, TUNING_STEPS
from .results import Result, results_payload
from .tasks import (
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

__all__ = [
    "RUN_COST",
    "replay",
    "run_one",
    "run_suite",
    "tune",
    "tuning_score",
]

#: Rough cost of one loop step [ms] by plant, and the factor of the controllers whose Jacobian
#: re-solves the plant (the oracle of MuJoCo's rod differences MuJoCo's forces, ~5 ms a step)
#: or an ARAP model; measured on this benchmark's rods. Only the order in which runs are sent uses it.
RUN_COST = {
    "plant": {"arap": 0.5, "elastic": 1.8, "mujoco": 1.0},
    "controller": {("mujoco", "oracle"): 5.0, "arap": 1.5},
    "family": {"hard": 2.0},
}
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
) -> Result | tuple[Result, Record]:
    """Run one task with one controller under one sensing condition and measure it.

    Parameters
    ----------
    task : Task
        The task.
    controller : str
        A name of :func:`asap.make_controller`.
    condition : str
        A key of :data:`CONDITIONS`.
    settings : Settings, optional
        Rods and loop.
    params : dict, optional
        The controller's parameters (``k``, ``alpha``).
    seed : int, optional
        Seed of the sensing noise (combined with the task and condition).
    return_record : bool, optional
        Also return the run's :class:`asap.Record`.
    steps : int, optional
        Another step budget than the settings' (the tuning runs use a shorter one).

    Returns
    -------
    Result, or (Result, Record)

    Raises
    ------
    ValueError
        Before anything is built: if ``task`` is not a :class:`Task` (of a known
        plant), ``controller`` or ``condition`` is unknown, ``settings`` is not a
        :class:`Settings`, ``params`` is not a dict of parameters by name (the
        oracle's plant is the run's own and cannot be given), ``seed`` or
        ``steps`` is not a whole number, or ``return_record`` not a bool.
    """
    _check_run_args(task, controller, condition, settings, params)
    seed = as_count(seed, "seed")
    return_record = as_flag(return_record, "return_record")
    steps = as_optional_count(steps, "steps (the step budget)")
    started = time.process_time()
    params = dict(params or {})
    rest = task.rest(settings)
    rig = task.rig
    plant = make_plant(task.plant, rest, rig, settings, run=True)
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
    )
    return (result, rec) if return_record else result


def _check_run_args(task, controller, condition, settings, params) -> None:
    """What :func:`run_one` is given, checked before anything is built."""
    if not isinstance(task, Task):
        raise ValueError(f"task must be an asapbook.benchmark.Task, got {type(task).__name__}")
    as_choice(task.plant, "plant of the task", PLANTS)
    as_choice(controller, "controller", KNOWN_CONTROLLERS)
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
    task, controller, condition, params, settings, steps = job
    return asdict(run_one(task, controller, condition, settings, params, steps=steps))


def _cost(job) -> float:
    """An estimate of a run's time [ms] from :data:`RUN_COST` (its full step budget)."""
    task, controller, _condition, _params, settings, steps = job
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


def _tune_rounds(runner, tuning, settings, chosen, sweeps, controllers, say) -> None:
    """Coordinate search for ``controllers``: round r tunes each one's r-th parameter, one batch."""
    depth = max(len(GRIDS[c]) for c in controllers)
    for round_ in range(depth):
        cells = [
            (p, c, name, v)
            for c in controllers
            if round_ < len(GRIDS[c])
            for name in [list(GRIDS[c])[round_]]
            for p in tuning
            for v in GRIDS[c][name]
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


def tune(
    runner: Runner,
    tuning: dict[str, list[Task]],
    settings: Settings = SETTINGS,
    controllers: Sequence[str] = CONTROLLERS,
    log: Callable[[str], None] | None = None,
) -> tuple[dict, dict]:
    """Tune every controller's parameters per plant on the tuning suites only.

    One parameter at a time in the order of :data:`GRIDS` (the gain first), each
    value run on every tuning task under :data:`TUNING_CONDITIONS` with a budget of
    :data:`TUNING_STEPS`; the value with the best :func:`tuning_score` is kept, and
    the next parameter is tuned with it. Broyden (and the guarded Broyden) start from
    diminishing rigidity with the decay chosen for diminishing rigidity, so they are
    tuned after it. ``controllers`` defaults to the benchmark's :data:`CONTROLLERS`;
    any name of :data:`asap.CONTROLLERS` may be given.

    Returns
    -------
    (dict, dict)
        ``chosen[plant][controller]`` parameters, and ``sweeps[plant][controller][param]``
        rows ``{"value", "success_rate", "median_final_error"}``.

    Raises
    ------
    ValueError
        If ``runner`` has no ``map``, ``controllers`` is not a list of known names,
        ``tuning`` does not map known plants to non-empty lists of tasks, or ``log``
        is not callable.
    """
    if not callable(getattr(runner, "map", None)):
        raise ValueError(f"runner must be an asapbook.runner.Runner, got {type(runner).__name__}")
    controllers = as_names(controllers, "controllers", KNOWN_CONTROLLERS)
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
        p: {c: {name: DEFAULTS[name] for name in GRIDS[c]} for c in controllers} for p in tuning
    }
    sweeps: dict = {p: {c: {} for c in controllers} for p in tuning}
    first = [c for c in controllers if c not in _FROM_DR]
    if first:
        _tune_rounds(runner, tuning, settings, chosen, sweeps, first, say)
    then = [c for c in controllers if c in _FROM_DR]
    if then:
        for p in tuning:
            for c in then:
                chosen[p][c]["k"] = chosen[p]["dr"]["k"] if "dr" in controllers else DEFAULTS["k"]
        _tune_rounds(runner, tuning, settings, chosen, sweeps, then, say)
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
) -> tuple[dict[str, list[Task]], dict[str, list[Task]], dict]:
    """The whole benchmark: suites, tuning, every test run; returns ``(tuning, test, payload)``.

    Steps: (1) the tuning and test suites of every plant (:func:`asapbook.benchmark.suites`,
    seeds fixed before tuning); (2) :func:`tune` on the tuning suites only; (3) every
    test task with every controller (its tuned parameters) under every condition,
    with the budget of ``settings.loop.steps``. The payload is what
    :func:`asapbook.benchmark.write_results` stores; its ``machine`` entry lists the
    environments (Python, NumPy, SciPy, BLAS threads) of the processes that ran.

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
        Test tasks per plant.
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
        :data:`CONTROLLERS`, and any name of :data:`asap.CONTROLLERS` may be given.

    Returns
    -------
    (dict, dict, dict)
        The tuning suites and the test suites by plant, and the results payload.

    Raises
    ------
    ValueError
        Before anything runs: if ``tasks_per_plant`` or ``tuning_tasks`` is not an
        integer of at least 1, ``plants`` or ``controllers`` is not a list of known
        names (a bare string is refused), ``settings`` is not a :class:`Settings`
        or makes the rod too short for a family (``asapbook.benchmark.tasks.check_rod_size``), ``log``
        is not callable, or ``workers`` or ``scheduler`` is bad, or both are given.
    RuntimeError
        If a run fails (``asapbook.runner.JobError``, a RuntimeError).
    """
    # everything is checked before a suite is drawn or a worker started
    tasks_per_plant = as_count(tasks_per_plant, "tasks_per_plant", minimum=1)
    tuning_tasks = as_count(
        tuning_tasks, "tuning_tasks (the controllers' parameters are tuned on them)", minimum=1
    )
    plants = as_names(plants, "plants", PLANTS)
    controllers = as_names(controllers, "controllers", KNOWN_CONTROLLERS)
    if not isinstance(settings, Settings):
        raise ValueError(
            f"settings must be an asapbook.benchmark.Settings, got {type(settings).__name__}"
        )
    check_rod_size(settings.n)
    if log is not None and not callable(log):
        raise ValueError(f"log must be a function or None, got {type(log).__name__}")
    say = log or (lambda _msg: None)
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
        chosen, sweeps = tune(runner, tuning, settings, controllers, log)
        t_tune = time.perf_counter() - t0
        test = {plant: drawing[plant, "test"].result() for plant in plants}
        say(", ".join(f"{p}: {len(test[p])} test tasks" for p in plants) + " drawn")
        jobs = [
            (t, c, cond, chosen[plant][c], settings, None)
            for plant in plants
            for t in test[plant]
            for c in controllers
            for cond in CONDITIONS
        ]
        results = runner.map(_run, jobs, label="test runs", cost=_cost)
        say(f"{len(results)} runs ({(time.perf_counter() - t0) / 60:.1f} min so far)")
        environments = runner.environments
        busy = runner.busy_time

    payload = results_payload(
        settings, sweeps, chosen, results, time.perf_counter() - t0, tuning_tasks=tuning_tasks,
        plants=list(plants), controllers=list(controllers), tuning_time_s=t_tune,
        compute_time_s=busy,
    )  # fmt: skip
    payload["machine"]["workers"] = environments
    for env in environments:
        if env["numpy"] != payload["machine"]["numpy"]:
            say(
                f"warning: {env['processes']} worker process(es) ran NumPy {env['numpy']}, "
                f"this process has {payload['machine']['numpy']}: results may differ in the last bits"
            )
    return tuning, test, payload
