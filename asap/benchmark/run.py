"""Running the benchmark: one task with one controller under one sensing condition, and a whole suite."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from ..control import CONTROLLERS, make_controller
from ..loop import Record, simulate
from .runner import Runner
from .tasks import PLANTS, SETTINGS, Settings, Task, generate_tasks, make_plant

__all__ = [
    "ALPHA_VALUES",
    "CONDITIONS",
    "K_VALUES",
    "Result",
    "best_value",
    "params_for",
    "replay",
    "run_one",
    "run_suite",
    "sweep_row",
]

#: The sensing conditions: overrides of the loop's settings.
CONDITIONS = {
    "clean": dict(noise=0.0, delay=0),
    "noise": dict(noise=1e-3, delay=0),
    "delay": dict(noise=0.0, delay=3),
}
#: Grid of the diminishing-rigidity decay k [1/m] tried on the tuning tasks.
K_VALUES = (0.0, 1.0, 2.0, 5.0, 10.0, 20.0)
#: Grid of the Broyden rate alpha tried on the tuning tasks.
ALPHA_VALUES = (0.1, 0.3, 0.6, 1.0)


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
    params: dict = field(default_factory=dict)


def run_one(
    task: Task,
    controller: str,
    condition: str,
    settings: Settings = SETTINGS,
    params: dict | None = None,
    seed: int = 0,
    return_record: bool = False,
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

    Returns
    -------
    Result, or (Result, Record)
    """
    if condition not in CONDITIONS:
        raise ValueError(f"unknown condition {condition!r}: use one of {', '.join(CONDITIONS)}")
    params = dict(params or {})
    rest = task.rest(settings)
    rig = task.rig
    plant = make_plant(task.plant, rest, rig, settings)
    ctrl = make_controller(
        controller, rest, task.servoed, rig, gain=settings.gain, plant=plant, **params
    )
    loop = settings.loop.replace(
        seed=(seed, task.id, sorted(CONDITIONS).index(condition)), **CONDITIONS[condition]
    )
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
        params=params,
    )
    return (result, rec) if return_record else result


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


def sweep_row(value: float, results: list[dict]) -> dict:
    """One row of a parameter sweep: success rate and median final error of the runs at ``value``."""
    return {
        "value": value,
        "success_rate": float(np.mean([r["success"] for r in results])),
        "median_final_error": float(np.median([r["final_error"] for r in results])),
    }


def best_value(sweep_rows: Sequence[dict]) -> float:
    """The swept value with the highest success rate (ties: lowest median final error)."""
    return max(sweep_rows, key=lambda r: (r["success_rate"], -r["median_final_error"]))["value"]


def params_for(controller: str, chosen: dict) -> dict:
    """The tuned parameters a controller takes, from a plant's chosen values."""
    if controller == "dr":
        return {"k": chosen["k"]}
    if controller == "broyden":
        return {"k": chosen["k"], "alpha": chosen["alpha"]}
    return {}


def _run(job) -> dict:
    task, controller, condition, params, settings = job
    return asdict(run_one(task, controller, condition, settings, params))


def _log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def run_suite(
    tasks_per_plant: int = 100,
    sweep_tasks: int = 20,
    workers: int | None = None,
    settings: Settings = SETTINGS,
    log: Callable[[str], None] | None = _log,
    scheduler: str | None = None,
) -> tuple[dict[str, list[Task]], dict]:
    """The whole benchmark: task suites, tuning sweeps, every run; returns ``(suites, payload)``.

    Steps: (1) generate the task suites (seed 0); (2) sweep the
    diminishing-rigidity decay over :data:`K_VALUES` and then the Broyden rate
    over :data:`ALPHA_VALUES` on the first ``sweep_tasks`` tasks of each plant
    (clean sensing), keeping the best value per plant; (3) run every task with
    every controller under every condition. The payload is what
    :func:`asap.benchmark.write_results` stores; its ``machine`` entry lists the
    environments (Python, NumPy, SciPy, BLAS threads) of the processes that ran.

    The runs go through :class:`asap.benchmark.runner.Runner`: ``workers=1``
    runs them in this process, more workers on a local Dask cluster, and
    ``scheduler`` on an existing one; every run is seeded by its task and
    condition, so the results do not depend on where it ran.

    Parameters
    ----------
    tasks_per_plant : int, optional
        Tasks generated per plant.
    sweep_tasks : int, optional
        Tasks per plant used to pick ``k`` and ``alpha``.
    workers : int, optional
        Worker processes (default: the machine's CPUs); not with ``scheduler``.
    settings : Settings, optional
        Rods and loop.
    log : callable, optional
        Where progress messages go (default: stderr with the time); ``None``
        silences them and the progress display.
    scheduler : str, optional
        Address of an existing Dask scheduler to run on.

    Returns
    -------
    (dict, dict)
        The task suites by plant, and the results payload.

    Raises
    ------
    ValueError
        If ``workers`` or ``scheduler`` is bad, or both are given.
    asap.benchmark.runner.JobError
        If a run fails.
    """
    say = log or (lambda _msg: None)
    runner = Runner(workers, scheduler, progress=log is not None)  # checks the arguments first
    t0 = time.perf_counter()
    suites = {}
    for plant in PLANTS:
        suites[plant] = generate_tasks(tasks_per_plant, plant, seed=0, settings=settings)
        say(f"{plant}: {len(suites[plant])} tasks generated")
    subs = {plant: suites[plant][:sweep_tasks] for plant in PLANTS}

    def sweep(runner, controller, grid, params):
        """Rows of a sweep for every plant: {plant: [sweep_row, ...]}, one batch for all."""
        cells = [(plant, v) for plant in PLANTS for v in grid]
        jobs = [
            (t, controller, "clean", params(plant, v), settings)
            for plant, v in cells
            for t in subs[plant]
        ]
        res = iter(runner.map(_run, jobs, label=f"sweep {controller}"))
        rows: dict[str, list] = {plant: [] for plant in PLANTS}
        for plant, v in cells:
            rows[plant].append(sweep_row(v, [next(res) for _ in subs[plant]]))
        return rows

    sweeps, chosen = {}, {}
    with runner:
        rows_k = sweep(runner, "dr", K_VALUES, lambda plant, k: {"k": k})
        for plant in PLANTS:
            for row in rows_k[plant]:
                say(f"{plant} sweep dr k={row['value']}: success {row['success_rate']:.0%}")
        k_best = {plant: best_value(rows_k[plant]) for plant in PLANTS}
        rows_a = sweep(
            runner, "broyden", ALPHA_VALUES, lambda plant, a: {"k": k_best[plant], "alpha": a}
        )
        for plant in PLANTS:
            for row in rows_a[plant]:
                say(
                    f"{plant} sweep broyden alpha={row['value']}: success {row['success_rate']:.0%}"
                )
            sweeps[plant] = {"dr_k": rows_k[plant], "broyden_alpha": rows_a[plant]}
            chosen[plant] = {"k": k_best[plant], "alpha": best_value(rows_a[plant])}
            say(f"{plant}: chosen k = {chosen[plant]['k']}, alpha = {chosen[plant]['alpha']}")

        jobs = [
            (t, c, cond, params_for(c, chosen[plant]), settings)
            for plant in PLANTS
            for t in suites[plant]
            for c in CONTROLLERS
            for cond in CONDITIONS
        ]
        results = runner.map(_run, jobs, label="runs")
        say(f"{len(results)} runs ({(time.perf_counter() - t0) / 60:.1f} min so far)")
        environments = runner.environments

    from .results import results_payload

    payload = results_payload(
        settings, sweeps, chosen, results, time.perf_counter() - t0, sweep_tasks=sweep_tasks
    )
    payload["machine"]["workers"] = environments
    for env in environments:
        if env["numpy"] != payload["machine"]["numpy"]:
            say(
                f"warning: {env['processes']} worker process(es) ran NumPy {env['numpy']}, "
                f"this process has {payload['machine']['numpy']}: results may differ in the last bits"
            )
    return suites, payload
