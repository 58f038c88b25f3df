"""A side-by-side benchmark of shape-servoing Jacobians on two simulated rods.

Tasks are generated from a fixed seed by moving the grippers of the plant
itself to a random configuration and recording the servoed points there, so
every target is reachable by construction (by the plant's own motion from
the start). The mix covers 1-3 servoed points, position grippers at both ends
(law 11) and a pose gripper with an anchored end (law 13), straight and
curved rest shapes. Each task is run with each controller of
:mod:`asap.baselines` under three sensing conditions (clean, Gaussian noise
of 1 mm, a 3-step delay), and the metrics of :func:`run_one` are recorded.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field

import numpy as np

from .baselines import CONTROLLERS, make_controller
from .elastic import ElasticRod
from .jacobian import gripped_nodes_from_pose, gripper_pose
from .model import straight_rod
from .rods import ARAPRod
from .simulate import simulate

PLANTS = ("arap", "elastic")
CONDITIONS = {"clean": dict(noise=0.0, delay=0), "noise": dict(noise=1e-3, delay=0), "delay": dict(noise=0.0, delay=3)}
#: Success: the error norm ||e_s|| (true, over all servoed points) below this [m] ...
SUCCESS_TOL = 1e-3
#: ... within this many control steps.
STEP_BUDGET = 300
#: Tasks whose goal shape strains any edge by more than this are redrawn.
MAX_TASK_STRAIN = 0.005
#: Sideways deviation [m] of a task's rest shape from its nominal arc (see :func:`imperfect_rest`).
IMPERFECTION = 1e-6


@dataclass(frozen=True)
class Settings:
    """Closed-loop settings shared by every run (stated in the book chapter)."""

    n: int = 40
    length: float = 1.0
    dt: float = 0.1
    gain: float = 1.0
    steps: int = STEP_BUDGET
    tol: float = SUCCESS_TOL  # stop once ||e_s|| (true) is this small: success
    max_speed: float = 0.1  # m/s per gripper
    max_rate: float = 0.5  # rad/s per pose gripper
    max_strain: float = 0.02
    EA: float = 4e5
    EI: float = 1.0


SETTINGS = Settings()


@dataclass
class Task:
    """One shape-servoing task: a rod, a grip, servoed nodes and reachable targets."""

    id: int
    plant: str
    family: str  # "ends" (law 11) or "pose" (law 13)
    curvature: float  # total turning of the rest arc [rad]; 0 = straight
    servoed: list[int]
    gripped: list[int] | None
    grippers: list[list[int]] | None
    anchored: list[int]
    goal_state: list[list[float]]  # gripper positions or poses that produced the targets
    targets: list[list[float]]

    def rest(self, settings: Settings = SETTINGS) -> np.ndarray:
        """The rod's rest shape: the arc of :func:`rest_shape`, a micrometre off it
        (:func:`imperfect_rest`)."""
        return imperfect_rest(rest_shape(settings.n, settings.length, self.curvature))

    @property
    def constrained(self) -> list[int]:
        held = self.gripped if self.grippers is None else [i for p in self.grippers for i in p]
        return list(held) + list(self.anchored)


def rest_shape(n: int, length: float, curvature: float) -> np.ndarray:
    """A circular arc of the given total turning (rad) and length, starting at the origin along +x."""
    if abs(curvature) < 1e-12:
        return straight_rod(n, length)
    t = np.linspace(0.0, 1.0, n) * curvature
    r = length / curvature
    return np.c_[r * np.sin(t), r * (1.0 - np.cos(t))]


def imperfect_rest(rest: np.ndarray, amplitude: float = IMPERFECTION, seed: int = 0) -> np.ndarray:
    """``rest`` with every interior node moved sideways (along the polyline's normal) by
    ``amplitude`` times a seeded standard Gaussian number.

    Every task of the benchmark rests in this shape (:meth:`Task.rest`); plants and
    controllers share it. A real rod is never exactly straight; a perfectly
    straight one pushed end to end sits on a pitchfork, and the side it buckles
    to would be picked by round-off, which differs between CPUs. A micrometre of
    imperfection without symmetry (it has a component along every buckling
    mode) picks the side instead, far above round-off.
    """
    q = np.array(rest, dtype=float)
    if amplitude < 0 or not np.isfinite(amplitude):
        raise ValueError(f"amplitude must be finite and >= 0, got {amplitude}")
    if len(q) < 3 or amplitude == 0:
        return q
    t = np.gradient(q, axis=0)
    normal = np.c_[-t[:, 1], t[:, 0]] / np.hypot(t[:, 0], t[:, 1])[:, None]
    offset = np.random.default_rng(seed).standard_normal(len(q))
    offset[[0, -1]] = 0.0
    return q + amplitude * offset[:, None] * normal


def make_plant(kind: str, rest: np.ndarray, constrained, settings: Settings = SETTINGS):
    """The simulated rod: ``"arap"`` (the paper's simulation model) or ``"elastic"``."""
    if kind == "arap":
        return ARAPRod(rest, constrained)
    if kind == "elastic":
        return ElasticRod(rest, constrained, EA=settings.EA, EI=settings.EI)
    raise ValueError(f"unknown plant {kind!r}: use 'arap' or 'elastic'")


def _positions(task: Task, state: np.ndarray, anchors: np.ndarray, lengths) -> np.ndarray:
    if task.grippers is None:
        held = state
    else:
        held = np.concatenate([gripped_nodes_from_pose(state[h], lengths[h]) for h in range(len(state))])
    return np.vstack([held, anchors]) if len(anchors) else held


def drive(plant, task: Task, start: np.ndarray, goal: np.ndarray, moves: int, lengths) -> np.ndarray:
    """Move the plant's grippers along a straight line in gripper space; return the final shape."""
    anchors = plant.shape[task.anchored]
    q = plant.shape
    for s in np.linspace(0.0, 1.0, moves + 1)[1:]:
        q = plant.equilibrium(_positions(task, (1 - s) * start + s * goal, anchors, lengths))
    return q


def generate_tasks(count: int, plant: str, seed: int = 0, settings: Settings = SETTINGS) -> list[Task]:
    """``count`` reachable tasks for one plant, from a fixed seed.

    Each task: a family (half "ends": position grippers at nodes 0 and n-1;
    half "pose": a pose gripper at (n-2, n-1) and nodes 0, 1 anchored), a
    rest arc (straight in half the tasks, else a random turning in
    [-2, 2] rad; a micrometre off it, :func:`imperfect_rest`), 1-3 servoed nodes at random, and a random gripper goal
    (ends: each gripper moved by up to 0.25 m, keeping the grippers no
    farther apart than 0.97 of the rod's rest chord so it is not pulled taut;
    pose: moved by up to 0.2 m and turned by up to 0.8 rad). The plant is
    driven there in 40 moves from its rest shape and the servoed positions
    are recorded as the targets. Tasks whose drive fails to converge, or
    whose goal shape strains an edge by more than 0.5 %, are redrawn.
    """
    rng = np.random.default_rng([seed, PLANTS.index(plant)])
    n = settings.n
    tasks: list[Task] = []
    while len(tasks) < count:
        family = "ends" if len(tasks) % 2 == 0 else "pose"
        curvature = 0.0 if rng.random() < 0.5 else float(rng.uniform(-2.0, 2.0))
        k = int(rng.integers(1, 4))
        if family == "ends":
            gripped, grippers, anchored = [0, n - 1], None, []
            pool = np.arange(2, n - 2)
        else:
            gripped, grippers, anchored = None, [[n - 2, n - 1]], [0, 1]
            pool = np.arange(4, n - 3)
        servoed = sorted(int(i) for i in rng.choice(pool, size=k, replace=False))
        if min(np.diff(servoed), default=99) < 3:
            continue
        task = Task(len(tasks), plant, family, curvature, servoed, gripped, grippers, anchored, [], [])
        rest = task.rest(settings)
        p = make_plant(plant, rest, task.constrained, settings)
        if family == "ends":
            start = rest[[0, n - 1]].copy()
            goal = start + rng.uniform(-0.25, 0.25, size=(2, 2))
            chord = np.hypot(*(rest[-1] - rest[0]))
            if np.hypot(*(goal[1] - goal[0])) > 0.97 * chord:
                continue
            lengths = None
        else:
            start = np.array([gripper_pose(rest[n - 2], rest[n - 1])])
            goal = start + np.r_[rng.uniform(-0.2, 0.2, size=2), rng.uniform(-0.8, 0.8)][None]
            lengths = [float(np.hypot(*(rest[n - 1] - rest[n - 2])))]
        q = drive(p, task, start, goal, 40, lengths)
        if not getattr(p, "converged", True) or not np.all(np.isfinite(q)):
            continue
        edges = np.hypot(*np.diff(q, axis=0).T) / np.hypot(*np.diff(rest, axis=0).T)
        if np.abs(edges - 1.0).max() > MAX_TASK_STRAIN:
            continue  # the goal would stretch or squash the rod: not a shape-servoing task
        task.goal_state = goal.tolist()
        task.targets = q[servoed].tolist()
        tasks.append(task)
    return tasks


def save_tasks(tasks: Iterable[Task], path: str) -> None:
    with open(path, "w") as fh:
        json.dump([asdict(t) for t in tasks], fh, indent=1)


def load_tasks(path: str) -> list[Task]:
    with open(path) as fh:
        return [Task(**d) for d in json.load(fh)]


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
    params=None,
    seed: int = 0,
    return_record: bool = False,
):
    """Run one task with one controller under one sensing condition and measure it.

    Returns the :class:`Result` (and the run's :class:`asap.simulate.Record` too,
    as ``(result, record)``, if ``return_record``)."""
    params = dict(params or {})
    rest = task.rest(settings)
    plant = make_plant(task.plant, rest, task.constrained, settings)
    ctrl = make_controller(
        controller,
        rest,
        task.servoed,
        gripped=task.gripped,
        grippers=task.grippers,
        anchored=task.anchored,
        gain=settings.gain,
        plant=plant,
        **params,
    )
    rec = simulate(
        ctrl,
        plant,
        np.asarray(task.targets),
        dt=settings.dt,
        steps=settings.steps,
        tol=settings.tol,
        max_speed=settings.max_speed,
        max_rate=settings.max_rate if task.grippers is not None else None,
        max_strain=settings.max_strain,
        seed=[seed, task.id, sorted(CONDITIONS).index(condition)],
        **CONDITIONS[condition],
    )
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
        sensed_nodes=int(ctrl.sensed_nodes) if hasattr(ctrl, "sensed_nodes") else len(task.servoed),
        params=params,
    )
    return (result, rec) if return_record else result


def sweep_row(value, results: list[dict]) -> dict:
    """One row of a parameter sweep: success rate and median final error of the runs at ``value``."""
    return {
        "value": value,
        "success_rate": float(np.mean([r["success"] for r in results])),
        "median_final_error": float(np.median([r["final_error"] for r in results])),
    }


def best_value(sweep_rows) -> float:
    """The swept value with the highest success rate (ties: lowest median final error)."""
    return max(sweep_rows, key=lambda r: (r["success_rate"], -r["median_final_error"]))["value"]


def summarise(results: list[dict]) -> list[dict]:
    """Headline table: success rate and median steps (over successes) per plant x controller x condition."""
    rows = []
    keys = sorted({(r["plant"], r["controller"], r["condition"]) for r in results})
    for plant, ctrl, cond in keys:
        sel = [r for r in results if (r["plant"], r["controller"], r["condition"]) == (plant, ctrl, cond)]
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


DETERMINISTIC_FIELDS = ("success", "steps", "final_error", "path_length", "max_stretch", "max_compression", "sensed_nodes")
"""Result fields that a re-run must reproduce (timings are not among them)."""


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


__all__ = [
    "CONDITIONS",
    "CONTROLLERS",
    "PLANTS",
    "SETTINGS",
    "SUCCESS_TOL",
    "Result",
    "Settings",
    "Task",
    "best_value",
    "generate_tasks",
    "imperfect_rest",
    "load_tasks",
    "make_plant",
    "rest_shape",
    "run_one",
    "same_result",
    "save_tasks",
    "summarise",
    "sweep_row",
]


# -- reading the stored results --
#
# The functions below read a results file written by benchmarks/run_benchmark.py
# (a JSON object with "settings", "sweeps", "chosen", "results", "table", ...)
# and cut it into the tables and groups the benchmark chapter shows.

from collections.abc import Sequence  # noqa: E402

RESULT_KEYS = ("settings", "success_tol", "conditions", "controllers", "sweeps", "chosen", "results", "table")


def load_results(path: str) -> dict:
    """The stored benchmark: the JSON object written by ``benchmarks/run_benchmark.py``."""
    with open(path) as fh:
        payload = json.load(fh)
    missing = [k for k in RESULT_KEYS if k not in payload]
    if missing:
        raise ValueError(f"{path} is not a benchmark results file: it lacks {', '.join(missing)}")
    return payload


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

    A run ends on success, at the step budget, or when no part of the
    commanded gripper motion keeps the rod within ``max_strain`` (see
    :func:`asap.simulate`); only the last ends early without success.
    """
    return (not result["success"]) and result["steps"] < step_budget


def missing_runs(results: Sequence[dict], tasks: dict, controllers=CONTROLLERS, conditions=CONDITIONS) -> tuple[list, list]:
    """``(missing, extra)``: the (plant, task, controller, condition) keys that a results
    list lacks, and those it holds more than once or should not hold at all.

    ``tasks`` maps each plant to its task list; every task must have been run
    once with every controller under every condition.
    """
    counts: dict[tuple, int] = {}
    for r in results:
        key = (r["plant"], r["task"], r["controller"], r["condition"])
        counts[key] = counts.get(key, 0) + 1
    expected = [(p, t.id, c, cond) for p, ts in tasks.items() for t in ts for c in controllers for cond in conditions]
    missing = [k for k in expected if k not in counts]
    duplicated = sorted(k for k, v in counts.items() if v > 1)
    unexpected = set(counts) - set(expected)
    return missing, duplicated + sorted(unexpected)


def with_task_fields(results: Iterable[dict], tasks: dict) -> list[dict]:
    """Copies of the runs with their task's ``n_servoed`` (1-3) and ``curved`` (bool) added."""
    index = {(p, t.id): t for p, ts in tasks.items() for t in ts}
    out = []
    for r in results:
        t = index[(r["plant"], r["task"])]
        out.append({**r, "n_servoed": len(t.servoed), "curved": abs(t.curvature) > 1e-12})
    return out


def same_task(a: Task, b: Task, atol: float = 1e-9) -> bool:
    """Whether two tasks agree: identical integers and strings, numbers to ``atol``."""
    da, db = asdict(a), asdict(b)
    if da.keys() != db.keys():
        return False
    for key in da:
        x, y = da[key], db[key]
        if key in ("curvature", "goal_state", "targets"):
            xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
            if xa.shape != ya.shape or not np.allclose(xa, ya, rtol=0.0, atol=atol):
                return False
        elif x != y:
            return False
    return True


def pick_reruns(results: Sequence[dict], count: int, seed: int = 0, max_steps: int = 60) -> list[dict]:
    """A seeded choice of ``count`` cheap runs (at most ``max_steps`` steps) spread over
    plants, controllers and conditions.

    The runs are grouped by (plant, controller, condition); each pick takes a
    random run of the group that adds the most plants, controllers and
    conditions not picked yet (ties broken in a seeded random order), until
    every value has been picked once, and then starts another round.
    """
    rng = np.random.default_rng(seed)
    groups = grouped([r for r in results if r["steps"] <= max_steps], ("plant", "controller", "condition"))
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


def replay(task: Task, controller: str, condition: str, settings: Settings = SETTINGS, params=None, seed: int = 0):
    """``(Result, Record)``: :func:`run_one` exactly as the benchmark runs it, plus the full
    :class:`asap.simulate.Record` of that run (shapes, errors, commands over time).

    The record is the one :func:`run_one` itself produced, so the two cannot disagree.
    """
    return run_one(task, controller, condition, settings, params, seed, return_record=True)


def markdown_table(rows: Sequence[Sequence], header: Sequence[str], align: str | None = None) -> str:
    """A Markdown (GFM/MyST) table of already formatted cells; ``align`` like ``"lrr"``."""
    header = [str(h) for h in header]
    align = align or "l" * len(header)
    if len(align) != len(header) or any(len(r) != len(header) for r in rows):
        raise ValueError("every row and the alignment must have one entry per column of the header")
    rule = {"l": ":--", "r": "--:", "c": ":-:"}
    if set(align) - set(rule):
        raise ValueError(f"alignment letters must be l, r or c, got {align!r}")
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join(rule[a] for a in align) + " |"]
    lines += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(lines)


def headline_table(
    results: Sequence[dict],
    plants=PLANTS,
    controllers=CONTROLLERS,
    conditions=tuple(CONDITIONS),
    plant_labels=None,
    controller_labels=None,
) -> str:
    """The headline table as Markdown: one row per plant x controller, one column per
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
    return markdown_table(rows, ["plant", "controller", *conditions, "tasks"], "ll" + "r" * (len(conditions) + 1))


__all__ += [
    "grouped",
    "headline_table",
    "is_blocked",
    "load_results",
    "markdown_table",
    "missing_runs",
    "pick_reruns",
    "replay",
    "same_task",
    "select",
    "success_rate",
    "with_task_fields",
]
