"""The benchmark's task suites: rods, grasps, servoed nodes and reachable targets.

Tasks are generated from a fixed seed by moving the grippers of the plant
itself to a random configuration and recording the servoed points there, so
every target is reachable by construction (by the plant's own motion from the
start). The mix covers 1-3 servoed points, position grippers at both ends
(law (11)) and a pose gripper with an anchored end (law (13)), straight and
curved rest shapes.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field, fields

import numpy as np
from numpy.typing import NDArray

from ..geometry import arc_rod, imperfect_rest
from ..loop import LoopSettings
from ..plants import ARAPRod, ElasticRod
from ..rig import Rig

__all__ = [
    "IMPERFECTION",
    "MAX_TASK_STRAIN",
    "PLANTS",
    "SETTINGS",
    "STEP_BUDGET",
    "SUCCESS_TOL",
    "Settings",
    "Task",
    "drive",
    "generate_tasks",
    "load_tasks",
    "make_plant",
    "same_task",
    "save_tasks",
]

#: The two simulated rods of the benchmark: the ARAP rod and the elastic rod.
PLANTS = ("arap", "elastic")
#: Success: the error norm ||e_s|| (true, over all servoed points) below this [m] ...
SUCCESS_TOL = 1e-3
#: ... within this many control steps.
STEP_BUDGET = 300
#: Tasks whose goal shape strains any edge by more than this are redrawn.
MAX_TASK_STRAIN = 0.005
#: Sideways deviation [m] of a task's rest shape from its nominal arc (see :func:`asap.imperfect_rest`).
IMPERFECTION = 1e-6
#: Draws :func:`generate_tasks` may reject per task before it gives up.
MAX_DRAWS_PER_TASK = 200


def _default_loop() -> LoopSettings:
    return LoopSettings(
        dt=0.1, steps=STEP_BUDGET, tol=SUCCESS_TOL, max_speed=0.1, max_rate=0.5, max_strain=0.02
    )


@dataclass(frozen=True)
class Settings:
    """The benchmark's rods and loop (stated in the book chapter).

    Parameters
    ----------
    n, length
        Nodes and length [m] of every rod.
    gain
        Gain k of the law, shared by every controller.
    EA, EI
        Stretching [N] and bending [N m^2] stiffness of the elastic rod.
    loop
        The closed loop's settings (the sensing condition of a run is applied on top).
    """

    n: int = 40
    length: float = 1.0
    gain: float = 1.0
    EA: float = 4e5
    EI: float = 1.0
    loop: LoopSettings = field(default_factory=_default_loop)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["loop"] = self.loop.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Settings:
        """The settings as stored in a results file."""
        if not isinstance(d, dict) or set(d) != {f.name for f in fields(cls)}:
            raise ValueError(
                "benchmark settings must be a dict with the keys "
                f"{sorted(f.name for f in fields(cls))}, got {sorted(d) if isinstance(d, dict) else d!r}"
            )
        return cls(**{**d, "loop": LoopSettings.from_dict(d["loop"])})


#: The benchmark's settings (rod, gain, loop), the defaults of :class:`Settings`.
SETTINGS = Settings()


@dataclass
class Task:
    """One shape-servoing task: a rod, a grasp, servoed nodes and reachable targets."""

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

    def rest(self, settings: Settings = SETTINGS) -> NDArray[np.float64]:
        """The rod's rest shape: the arc of :func:`asap.arc_rod`, a micrometre off it
        (:func:`asap.imperfect_rest`)."""
        return imperfect_rest(arc_rod(settings.n, settings.length, self.curvature), IMPERFECTION)

    @property
    def rig(self) -> Rig:
        """The grasp of the task."""
        return Rig(
            gripped=self.gripped or (),
            grippers=[tuple(p) for p in self.grippers] if self.grippers else (),
            anchored=self.anchored,
        )

    @property
    def constrained(self) -> list[int]:
        return list(self.rig.constrained)


_TASK_TYPES = {
    "id": int, "plant": str, "family": str, "curvature": (int, float), "servoed": list,
    "gripped": (list, type(None)), "grippers": (list, type(None)), "anchored": list,
    "goal_state": list, "targets": list,
}  # fmt: skip


def _task_from_dict(d: object, where: str) -> Task:
    if not isinstance(d, dict):
        raise ValueError(f"{where}: a task must be a JSON object, got {type(d).__name__}")
    missing = sorted(set(_TASK_TYPES) - set(d))
    extra = sorted(set(d) - set(_TASK_TYPES))
    if missing or extra:
        raise ValueError(
            f"{where}: a task has the keys {sorted(_TASK_TYPES)}; missing {missing}, unknown {extra}"
        )
    for key, typ in _TASK_TYPES.items():
        if not isinstance(d[key], typ) or isinstance(d[key], bool):
            raise ValueError(
                f"{where}: task key {key!r} has the wrong type ({type(d[key]).__name__})"
            )
    if d["plant"] not in PLANTS or d["family"] not in ("ends", "pose"):
        raise ValueError(f"{where}: unknown plant {d['plant']!r} or family {d['family']!r}")
    return Task(**d)


def make_plant(kind: str, rest: NDArray[np.float64], constrained, settings: Settings = SETTINGS):
    """The simulated rod: ``"arap"`` (the paper's simulation model) or ``"elastic"``."""
    if kind == "arap":
        return ARAPRod(rest, constrained)
    if kind == "elastic":
        return ElasticRod(rest, constrained, EA=settings.EA, EI=settings.EI)
    raise ValueError(f"unknown plant {kind!r}: use 'arap' or 'elastic'")


def drive(
    plant, task: Task, start: NDArray[np.float64], goal: NDArray[np.float64], moves: int, lengths
) -> NDArray[np.float64]:
    """Move the plant's grippers along a straight line in gripper space; return the final shape."""
    rig = task.rig
    anchors = plant.shape[list(rig.anchored)]
    q = plant.shape
    for s in np.linspace(0.0, 1.0, moves + 1)[1:]:
        q = plant.equilibrium(rig.place((1 - s) * start + s * goal, anchors, lengths))
    return q


def generate_tasks(
    count: int, plant: str, seed: int = 0, settings: Settings = SETTINGS
) -> list[Task]:
    """``count`` reachable tasks for one plant, from a fixed seed.

    Each task: a family (half "ends": position grippers at nodes 0 and n-1;
    half "pose": a pose gripper at (n-2, n-1) and nodes 0, 1 anchored), a rest
    arc (straight in half the tasks, else a random turning in [-2, 2] rad; a
    micrometre off it, :func:`asap.imperfect_rest`), 1-3 servoed nodes at
    random, and a random gripper goal (ends: each gripper moved by up to
    0.25 m, keeping the grippers no farther apart than 0.97 of the rod's rest
    chord so it is not pulled taut; pose: moved by up to 0.2 m and turned by up
    to 0.8 rad). The plant is driven there in 40 moves from its rest shape and
    the servoed positions are recorded as the targets. Tasks whose drive fails
    to converge, or whose goal shape strains an edge by more than 0.5 %, are
    redrawn, at most :data:`MAX_DRAWS_PER_TASK` times per task.

    Raises
    ------
    ValueError
        If the settings make acceptable tasks too rare (every draw rejected).
    """
    if plant not in PLANTS:
        raise ValueError(f"unknown plant {plant!r}: use 'arap' or 'elastic'")
    rng = np.random.default_rng([seed, PLANTS.index(plant)])
    n = settings.n
    tasks: list[Task] = []
    draws = 0
    while len(tasks) < count:
        draws += 1
        if draws > MAX_DRAWS_PER_TASK:
            raise ValueError(
                f"generate_tasks rejected {draws - 1} draws in a row for task {len(tasks)}: with these "
                f"settings ({settings}) nearly every goal strains the rod by more than "
                f"{MAX_TASK_STRAIN:.1%} or fails to converge; use a stiffer or longer rod"
            )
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
        task = Task(
            len(tasks), plant, family, curvature, servoed, gripped, grippers, anchored, [], []
        )
        rest = task.rest(settings)
        rig = task.rig
        p = make_plant(plant, rest, rig, settings)
        start = rig.state(rest)
        lengths = rig.grip_lengths(rest)
        if family == "ends":
            goal = start + rng.uniform(-0.25, 0.25, size=(2, 2))
            chord = np.hypot(*(rest[-1] - rest[0]))
            if np.hypot(*(goal[1] - goal[0])) > 0.97 * chord:
                continue
        else:
            goal = start + np.r_[rng.uniform(-0.2, 0.2, size=2), rng.uniform(-0.8, 0.8)][None]
        q = drive(p, task, start, goal, 40, lengths)
        if not getattr(p, "converged", True) or not np.all(np.isfinite(q)):
            continue
        edges = np.hypot(*np.diff(q, axis=0).T) / np.hypot(*np.diff(rest, axis=0).T)
        if np.abs(edges - 1.0).max() > MAX_TASK_STRAIN:
            continue  # the goal would stretch or squash the rod: not a shape-servoing task
        task.goal_state = goal.tolist()
        task.targets = q[servoed].tolist()
        tasks.append(task)
        draws = 0
    return tasks


def save_tasks(tasks: Iterable[Task], path: str) -> None:
    """Write a task suite as JSON."""
    with open(path, "w") as fh:
        json.dump([asdict(t) for t in tasks], fh, indent=1)


def load_tasks(path: str) -> list[Task]:
    """Read a task suite written by :func:`save_tasks`, checking every task's keys and types.

    Raises
    ------
    ValueError
        If the file is not a list of tasks, naming the task and key at fault.
    """
    with open(path) as fh:
        data = json.load(fh)
    if not isinstance(data, list):
        raise ValueError(f"{path} is not a task suite: a JSON list of tasks was expected")
    return [_task_from_dict(d, f"{path}, task {i}") for i, d in enumerate(data)]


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
