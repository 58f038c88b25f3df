"""The benchmark's task suites: rods, grasps, servoed nodes and reachable targets.

Tasks are generated from a fixed seed by moving the grippers of the plant
itself from rest through random waypoints and recording the servoed points at
the end, so every target is reachable by construction (by the plant's own
motion from the start). Five families (:data:`FAMILIES`):

* ``line-ends`` / ``line-pose``: one straight move in gripper space, with position
  grippers at both ends (law (11)) or a pose gripper and a clamped end (law (13));
* ``walk-ends`` / ``walk-pose``: the same grasps, driven along a random walk of
  :data:`WALK_LEGS` legs;
* ``hard``: two pose grippers at the ends and 3 or 4 servoed nodes: more features
  than an offline Jacobian can follow on a nearly inextensible rod (the family the
  validity chapter marks hard).

Each plant has a tuning suite and a test suite drawn with different seeds
(:data:`TUNING_SEED`, :data:`TEST_SEED`), fixed before any tuning.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field, fields

import numpy as np
from numpy.typing import NDArray

from asap import plants
from asap._checks import as_count, as_flag, as_positive
from asap.geometry import arc_rod, edge_strain, imperfect_rest
from asap.loop import LoopSettings
from asap.plants import PlantError
from asap.rig import Rig

from .. import rods

__all__ = [
    "BUDGETS",
    "FAMILIES",
    "IMPERFECTION",
    "MAX_TASK_STRAIN",
    "PLANTS",
    "SETTINGS",
    "STEP_BUDGET",
    "SUCCESS_TOL",
    "TEST_SEED",
    "TUNING_SEED",
    "WALK_LEGS",
    "Settings",
    "Task",
    "drive",
    "generate_tasks",
    "load_tasks",
    "make_plant",
    "same_task",
    "save_tasks",
    "suites",
]

#: The simulated rods of the benchmark: the ARAP rod, the elastic rod and MuJoCo's rod.
PLANTS = ("arap", "elastic", "mujoco")
#: The task families (see the module docstring).
FAMILIES = ("line-ends", "line-pose", "walk-ends", "walk-pose", "hard")
#: Success: the error norm ||e_s|| (true, over all servoed points) below this [m] ...
SUCCESS_TOL = 1e-3
#: ... within this many control steps (every run is given the largest; a run stops at success).
STEP_BUDGET = 1200
#: The budgets the headline reports [steps]: 30 s and 120 s of control at dt = 0.1 s.
BUDGETS = (300, 1200)
#: Random-walk legs of the ``walk`` families.
WALK_LEGS = 5
#: Seeds of the tuning and the test suites (fixed before tuning).
TUNING_SEED, TEST_SEED = 101, 202
#: Tasks whose goal shape strains any edge by more than this are redrawn.
MAX_TASK_STRAIN = 0.005
#: Sideways deviation [m] of a task's rest shape from its nominal arc (see :func:`asap.imperfect_rest`).
IMPERFECTION = 1e-6
#: Draws :func:`generate_tasks` may reject per task before it gives up.
MAX_DRAWS_PER_TASK = 50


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
    settle_steps
        MuJoCo steps one settle of MuJoCo's rod may take in a run (its
        ``max_steps``): a settle that has not converged by then ends there, and
        the rod lags its equilibrium until a later settle catches up (the run's
        ``unsettled`` counts such control steps). Tasks are driven with
        ``asap.plants.MujocoRod``'s own cap, so that targets are equilibria.
    loop
        The closed loop's settings (the sensing condition of a run is applied on top).

    Raises
    ------
    ValueError
        If ``n`` is not a whole number of at least 3, a length, gain or stiffness is
        not a positive finite number, ``settle_steps`` is not a positive whole
        number, or ``loop`` is not an :class:`asap.LoopSettings`.
    """

    n: int = 40
    length: float = 1.0
    gain: float = 1.0
    EA: float = rods.EA
    EI: float = rods.EI
    settle_steps: int = 300
    loop: LoopSettings = field(default_factory=_default_loop)

    def __post_init__(self) -> None:
        object.__setattr__(self, "n", as_count(self.n, "Settings n (nodes of a rod)", minimum=3))
        for name in ("length", "gain", "EA", "EI"):
            object.__setattr__(self, name, as_positive(getattr(self, name), f"Settings {name}"))
        object.__setattr__(
            self, "settle_steps", as_count(self.settle_steps, "Settings settle_steps", minimum=1)
        )
        if not isinstance(self.loop, LoopSettings):
            raise ValueError(
                f"Settings loop must be an asap.LoopSettings, got {type(self.loop).__name__}"
            )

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
    family: str  # one of FAMILIES
    curvature: float  # total turning of the rest arc [rad]; 0 = straight
    servoed: list[int]
    gripped: list[int] | None
    grippers: list[list[int]] | None
    anchored: list[int]
    waypoints: list  # gripper states the drive passed through; the last one made the targets
    targets: list[list[float]]
    split: str = "test"  # "tuning" or "test"

    @property
    def goal_state(self) -> list:
        """The gripper state that produced the targets (the last waypoint)."""
        return self.waypoints[-1]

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
    "waypoints": list, "targets": list, "split": str,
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
    if (
        d["plant"] not in PLANTS
        or d["family"] not in FAMILIES
        or d["split"] not in ("tuning", "test")
    ):
        raise ValueError(
            f"{where}: unknown plant {d['plant']!r}, family {d['family']!r} or split {d['split']!r}"
        )
    return Task(**d)


def make_plant(
    kind: str,
    rest: NDArray[np.float64],
    constrained,
    settings: Settings = SETTINGS,
    *,
    run: bool = False,
):
    """The simulated rod: ``"arap"`` (the paper's simulation model), ``"elastic"`` (the
    discrete elastic rod) or ``"mujoco"`` (MuJoCo's rod at the same stiffness), built by
    :func:`asap.plants.make_plant`.

    The benchmark's plants report a solve that did not settle (``converged`` False,
    recorded per step) rather than raise: a task whose drive does not settle is
    redrawn, and a run goes on. ``run=True`` gives the plant of a run: MuJoCo's rod
    then stops a settle after ``settings.settle_steps`` steps (a task's drive keeps
    ``asap.plants.MujocoRod``'s default, so that its targets are equilibria).
    """
    if kind not in PLANTS:
        raise ValueError(f"unknown plant {kind!r}: use one of {', '.join(PLANTS)}")
    if kind == "arap":
        return plants.make_plant("arap", rest, constrained, strict=False)
    stiffness = {"EA": settings.EA, "EI": settings.EI, "strict": False}
    if kind == "mujoco" and as_flag(run, "run"):
        stiffness["max_steps"] = settings.settle_steps
    return plants.make_plant(kind, rest, constrained, **stiffness)


def drive(
    plant, task: Task, start: NDArray[np.float64], waypoints, moves: int, lengths
) -> NDArray[np.float64]:
    """Move the plant's grippers from ``start`` through the ``waypoints`` (straight legs in gripper
    space, ``moves`` equal moves per leg); return the final shape."""
    rig = task.rig
    anchors = plant.shape[list(rig.anchored)]
    q = plant.shape
    a = np.asarray(start, dtype=float)
    for w in waypoints:
        b = np.asarray(w, dtype=float)
        for s in np.linspace(0.0, 1.0, moves + 1)[1:]:
            q = plant.equilibrium(rig.place((1 - s) * a + s * b, anchors, lengths))
        a = b
    return q


def _grasp(family: str, n: int):
    if family.endswith("ends"):
        return [0, n - 1], None, [], np.arange(2, n - 2)
    if family.endswith("pose"):
        return None, [[n - 2, n - 1]], [0, 1], np.arange(4, n - 3)
    return None, [[0, 1], [n - 2, n - 1]], [], np.arange(4, n - 4)  # hard: two pose grippers


def _fits(family: str, rig, rest, state) -> bool:
    """The grippers stay no farther apart than 0.97 of the rod's rest chord (the rod is not pulled
    taut), and a pose gripper turns by at most 1.2 rad from its rest angle."""
    start = rig.state(rest)
    if rig.law == 13 and np.abs(state[:, 2] - start[:, 2]).max() > 1.2:
        return False
    if rig.n_grippers == 2:
        chord = np.hypot(*(rest[-1] - rest[0]))
        return bool(np.hypot(*(state[1, :2] - state[0, :2])) <= 0.97 * chord)
    return True


def _waypoints(family: str, rng, start, rig, rest) -> list | None:
    if family.startswith("line"):
        if rig.law == 11:
            goal = start + rng.uniform(-0.25, 0.25, size=start.shape)
        else:
            goal = start + np.r_[rng.uniform(-0.2, 0.2, size=2), rng.uniform(-0.8, 0.8)][None]
        return [goal] if _fits(family, rig, rest, goal) else None
    if family.startswith("walk"):
        out, at = [], start
        for _ in range(WALK_LEGS):
            if rig.law == 11:
                step = rng.uniform(-0.1, 0.1, size=start.shape)
            else:
                step = np.r_[rng.uniform(-0.08, 0.08, size=2), rng.uniform(-0.35, 0.35)][None]
            at = at + step
            if not _fits(family, rig, rest, at):
                return None
            out.append(at)
        return out
    move = np.c_[rng.uniform(-0.15, 0.15, size=(2, 2)), rng.uniform(-0.6, 0.6, size=2)]  # hard
    goal = start + move
    return [goal] if _fits(family, rig, rest, goal) else None


def generate_tasks(
    count: int,
    plant: str,
    seed: int = TEST_SEED,
    settings: Settings = SETTINGS,
    split: str = "test",
    families: tuple[str, ...] = FAMILIES,
) -> list[Task]:
    """``count`` reachable tasks for one plant, from a fixed seed, the families in turn.

    Each task: a family (:data:`FAMILIES`, in turn), a rest arc (straight in half the
    tasks, else a random turning in [-2, 2] rad; a micrometre off it,
    :func:`asap.imperfect_rest`), servoed nodes at random, at least 3 apart (1-3; 3-4
    for ``hard``), and gripper waypoints (``line``: one move, each position gripper
    by up to 0.25 m, a pose gripper by up to 0.2 m and 0.8 rad; ``walk``:
    :data:`WALK_LEGS` legs of up to 0.1 m (position) or 0.08 m and 0.35 rad (pose);
    ``hard``: each pose gripper by up to 0.15 m and 0.6 rad), the grippers kept no
    farther apart than 0.97 of the rest chord and a pose gripper within 1.2 rad of its
    rest angle. The plant is driven there from rest (40 moves per leg) and the servoed
    positions are the targets. Tasks whose drive fails to settle, or whose goal shape
    strains an edge by more than 0.5 %, are redrawn, at most
    :data:`MAX_DRAWS_PER_TASK` times per task.

    Raises
    ------
    ValueError
        For a count or seed that is not a whole number, settings that are not a
        :class:`Settings`, an unknown plant, family or split, or if the settings make acceptable
        tasks too rare: :data:`MAX_DRAWS_PER_TASK` draws in a row rejected (the
        message names the plant, the family and how many draws each check rejected).
    """
    count = as_count(count, "count (the number of tasks)")
    as_count(seed, "seed")
    if not isinstance(settings, Settings):
        raise ValueError(
            f"settings must be an asapbook.benchmark.Settings, got {type(settings).__name__}"
        )
    if isinstance(families, str):
        raise ValueError(f"families must be a tuple of family names, got the string {families!r}")
    if plant not in PLANTS:
        raise ValueError(f"unknown plant {plant!r}: use one of {', '.join(PLANTS)}")
    if split not in ("tuning", "test"):
        raise ValueError(f"split must be 'tuning' or 'test', got {split!r}")
    bad = [f for f in families if f not in FAMILIES]
    if bad or not families:
        raise ValueError(f"unknown families {bad}: use some of {', '.join(FAMILIES)}")
    rng = np.random.default_rng([seed, PLANTS.index(plant)])
    n = settings.n
    tasks: list[Task] = []
    draws = 0
    rejected: dict[str, int] = {}  # why the draws of the current task were rejected

    def reject(reason: str) -> None:
        rejected[reason] = rejected.get(reason, 0) + 1

    while len(tasks) < count:
        family = families[len(tasks) % len(families)]
        draws += 1
        if draws > MAX_DRAWS_PER_TASK:
            ranked = sorted(rejected.items(), key=lambda kv: -kv[1])
            why = ", ".join(f"{k} {v}" for k, v in ranked)
            hints = []
            if settings.length < 0.5:  # the moves are metres: a short rod cannot follow them
                hints.append(
                    "the gripper moves are drawn in metres (up to 0.25 m) for rods of about "
                    f"1 m: a length of {settings.length} m is too short for them"
                )
            if "strain above the cap" in rejected or not hints:
                hints.append("a stiffer (larger EA) or finer rod helps")
            hint = "; ".join(hints)
            raise ValueError(
                f"generate_tasks gave up on {plant} task {len(tasks)} (family {family!r}): all "
                f"MAX_DRAWS_PER_TASK = {MAX_DRAWS_PER_TASK} draws were rejected ({why}); a goal "
                f"shape may strain an edge by at most MAX_TASK_STRAIN = {MAX_TASK_STRAIN:.1%} and "
                f"the drive must settle. Settings: n={n}, length={settings.length}, "
                f"EA={settings.EA}, EI={settings.EI}; {hint}"
            )
        curvature = 0.0 if rng.random() < 0.5 else float(rng.uniform(-2.0, 2.0))
        gripped, grippers, anchored, pool = _grasp(family, n)
        k = int(rng.integers(3, 5)) if family == "hard" else int(rng.integers(1, 4))
        servoed = sorted(int(i) for i in rng.choice(pool, size=k, replace=False))
        if min(np.diff(servoed), default=99) < 3:
            reject("servoed nodes closer than 3 apart")
            continue
        task = Task(
            len(tasks),
            plant,
            family,
            curvature,
            servoed,
            gripped,
            grippers,
            anchored,
            [],
            [],
            split,
        )
        rest = task.rest(settings)
        rig = task.rig
        start = rig.state(rest)
        waypoints = _waypoints(family, rng, start, rig, rest)
        if waypoints is None:
            reject("grippers too far apart or turned too far")
            continue
        p = make_plant(plant, rest, rig, settings)
        try:
            q = drive(p, task, start, waypoints, 40, rig.grip_lengths(rest))
        except PlantError:
            reject("drive did not settle")
            continue
        if not getattr(p, "converged", True) or not np.all(np.isfinite(q)):
            reject("drive did not settle")
            continue
        if edge_strain(q, rest) > MAX_TASK_STRAIN:
            reject("strain above the cap")
            continue  # the goal would stretch or squash the rod: not a shape-servoing task
        task.waypoints = [np.asarray(w).tolist() for w in waypoints]
        task.targets = q[servoed].tolist()
        tasks.append(task)
        draws = 0
        rejected.clear()
    return tasks


def suites(
    count: int, tuning: int, plant: str, settings: Settings = SETTINGS
) -> tuple[list[Task], list[Task]]:
    """The tuning and the test suite of a plant: ``(tuning, test)`` task lists.

    Drawn by :func:`generate_tasks` with :data:`TUNING_SEED` and :data:`TEST_SEED`:
    the two never share a draw, and the test suite is fixed before any tuning.
    """
    return (
        generate_tasks(tuning, plant, TUNING_SEED, settings, split="tuning"),
        generate_tasks(count, plant, TEST_SEED, settings, split="test"),
    )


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
        if key in ("curvature", "waypoints", "targets"):
            xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
            if xa.shape != ya.shape or not np.allclose(xa, ya, rtol=0.0, atol=atol):
                return False
        elif x != y:
            return False
    return True
