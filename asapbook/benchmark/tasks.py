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
import math
import os
import re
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
    "EXTERNAL_FAMILIES",
    "FAMILIES",
    "IMPERFECTION",
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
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
    "check_rod_size",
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
#: Families made from other labs' data, not drawn by :func:`generate_tasks`: Yu et al.'s
#: planar desired shapes (:mod:`asapbook.benchmark.yu_tasks`).
EXTERNAL_FAMILIES = ("yu2023",)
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
#: Largest task or results file :func:`load_tasks` and ``load_results`` read [bytes] (the
#: stored benchmark's results file is about 6 MB).
MAX_FILE_BYTES = 256 * 2**20
#: Deepest nesting of lists and objects a task or results file may have (a results file
#: needs 6: the sweeps of a plant's controller's parameter are rows of numbers).
MAX_DEPTH = 8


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


# -- reading a file whole, and the checks of its values ------------------------------------

_STRINGS = re.compile(rb'"(?:[^"\\]|\\.)*"')


def _read_json(path: object, what: str) -> object:
    """The JSON document at ``path``, read once it is seen to be bounded.

    Refused, with a ValueError naming the file: a path that is not a string, a
    missing or unreadable file, one larger than :data:`MAX_FILE_BYTES`, text that
    is not UTF-8 or not JSON (with the line and column), an object with a key
    given twice, and nesting deeper than :data:`MAX_DEPTH` (measured on the text,
    before it is parsed, so that no depth exhausts Python's stack). ``what`` names
    what the file should be (``"a task suite"``).
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ValueError(f"the path of {what} must be a string, got {type(path).__name__}")
    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read {what}: {exc.strerror or exc}") from exc
    if size > MAX_FILE_BYTES:
        raise ValueError(
            f"{path} holds {size / 2**20:.1f} MB, more than MAX_FILE_BYTES = "
            f"{MAX_FILE_BYTES / 2**20:.0f} MB: not {what}"
        )
    with open(path, "rb") as fh:
        raw = fh.read()
    bare = np.frombuffer(_STRINGS.sub(b'""', raw), dtype=np.uint8)
    step = np.zeros(bare.size, dtype=np.int64)
    step[(bare == ord("[")) | (bare == ord("{"))] = 1
    step[(bare == ord("]")) | (bare == ord("}"))] = -1
    depth = int(np.cumsum(step).max(initial=0))
    if depth > MAX_DEPTH:
        raise ValueError(
            f"{path} nests lists and objects {depth} deep, more than MAX_DEPTH = {MAX_DEPTH}: "
            f"not {what}"
        )

    def pairs(items: list) -> dict:
        out: dict = {}
        for key, value in items:
            if key in out:
                raise ValueError(f"{path}: the key {key!r} is given twice in one object")
            out[key] = value
        return out

    try:
        return json.loads(raw.decode("utf-8"), object_pairs_hook=pairs)
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path} is not UTF-8 text: not {what}") from exc
    except json.JSONDecodeError as exc:
        raise ValueError(
            f"{path} is not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno}): "
            f"not {what}"
        ) from exc


def _is_int(v: object) -> bool:
    """A JSON integer (not a bool)."""
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: object) -> bool:
    """A JSON number (not a bool); NaN and infinity included."""
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _is_finite(v: object) -> bool:
    """A finite JSON number."""
    return _is_number(v) and math.isfinite(v)


def _nodes(v: object, where: str, key: str, n: int, *, empty: bool) -> list[int]:
    if not isinstance(v, list) or not all(_is_int(k) for k in v):
        raise ValueError(f"{where}: task key {key!r} must be a list of node numbers, got {v!r:.80}")
    if not v and not empty:
        raise ValueError(f"{where}: task key {key!r} is empty: list at least one node")
    bad = [k for k in v if not 0 <= k < n]
    if bad:
        raise ValueError(
            f"{where}: task key {key!r} holds node {bad[0]}, not a node of the benchmark's rods "
            f"(0..{n - 1})"
        )
    if len(set(v)) != len(v):
        raise ValueError(f"{where}: task key {key!r} lists a node twice: {v}")
    return v


def _finite_rows(v: object, where: str, key: str, rows: int, cols: int) -> None:
    ok = (
        isinstance(v, list)
        and len(v) == rows
        and all(isinstance(r, list) and len(r) == cols and all(_is_number(x) for x in r) for r in v)
    )
    if not ok:
        raise ValueError(
            f"{where}: task key {key!r} must be {rows} row(s) of {cols} numbers, got {v!r:.80}"
        )
    if not all(math.isfinite(x) for r in v for x in r):
        raise ValueError(f"{where}: task key {key!r} holds a NaN or infinite number")


def _task_from_dict(d: object, where: str, n: int = 40) -> Task:
    """A task of a suite file, checked whole: keys, types, finiteness, ranges and consistency.

    ``n``: the number of nodes of the benchmark's rods (``Settings.n``).
    """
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
        or d["family"] not in FAMILIES + EXTERNAL_FAMILIES
        or d["split"] not in ("tuning", "test")
    ):
        raise ValueError(
            f"{where}: unknown plant {d['plant']!r}, family {d['family']!r} or split {d['split']!r}"
        )
    if d["id"] < 0:
        raise ValueError(f"{where}: task key 'id' must be >= 0, got {d['id']}")
    if not math.isfinite(d["curvature"]) or abs(d["curvature"]) > 2 * math.pi:
        raise ValueError(
            f"{where}: task key 'curvature' (the rest arc's turning [rad]) must be finite and at "
            f"most 2 pi in size, got {d['curvature']!r}"
        )
    servoed = _nodes(d["servoed"], where, "servoed", n, empty=False)
    anchored = _nodes(d["anchored"], where, "anchored", n, empty=True)
    if (d["gripped"] is None) == (d["grippers"] is None):
        raise ValueError(
            f"{where}: a task gives exactly one of 'gripped' (position grippers) and 'grippers' "
            "(pose grippers); the other is null"
        )
    if d["gripped"] is not None:
        held = _nodes(d["gripped"], where, "gripped", n, empty=False)
        count, dof = len(held), 2
        if not d["family"].endswith("ends"):
            raise ValueError(
                f"{where}: the family {d['family']!r} has pose grippers ('grippers'), not 'gripped'"
            )
    else:
        pairs = d["grippers"]
        if not pairs or not all(
            isinstance(p, list) and len(p) == 2 and all(_is_int(k) for k in p) for p in pairs
        ):
            raise ValueError(
                f"{where}: task key 'grippers' must be a non-empty list of node pairs [i, i + 1], "
                f"got {pairs!r:.80}"
            )
        held = _nodes([k for p in pairs for k in p], where, "grippers", n, empty=False)
        if any(abs(i - j) != 1 for i, j in pairs):
            raise ValueError(
                f"{where}: task key 'grippers' holds a pair that is not adjacent: {pairs}"
            )
        count, dof = len(pairs), 3
        if d["family"].endswith("ends"):
            raise ValueError(
                f"{where}: the family {d['family']!r} has position grippers ('gripped'), not "
                "'grippers'"
            )
    for key, nodes, others in (
        ("servoed", servoed, set(held) | set(anchored)),
        ("anchored", anchored, set(held)),
    ):
        both = sorted(set(nodes) & others)
        if both:
            raise ValueError(
                f"{where}: task key {key!r} holds node {both[0]}, which has another role (held, "
                "anchored or servoed): a node plays one role"
            )
    if not d["waypoints"]:
        raise ValueError(f"{where}: task key 'waypoints' is empty: the drive needs a goal state")
    for k, w in enumerate(d["waypoints"]):
        _finite_rows(w, where, f"waypoints[{k}]", count, dof)
    _finite_rows(d["targets"], where, "targets", len(servoed), 2)
    task = Task(**d)
    try:
        task.rig.check(task.rest(Settings(n=n)), servoed=servoed)
    except ValueError as exc:
        raise ValueError(f"{where}: the task's grasp: {exc}") from exc
    return task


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


#: Fewest servoed nodes a task of each family draws (``hard``: 3 or 4; the others 1 to 3).
_FEWEST_SERVOED = {"hard": 3}


def check_rod_size(n: int, families: Iterable[str] = FAMILIES) -> None:
    """Refuse a rod too short for a family's tasks to be drawn at all.

    A family's servoed nodes are drawn from the nodes its grippers and clamp leave,
    at least 3 apart: ``hard`` needs room for 3 of them, the
    other families for 1.

    Raises
    ------
    ValueError
        Naming the family and the smallest number of nodes it needs.
    """
    for family in families:
        first, last = _pool_ends(family)
        pool = n - first - last
        need = 3 * (_FEWEST_SERVOED.get(family, 1) - 1) + 1
        if pool < need:
            smallest = need + first + last
            raise ValueError(
                f"Settings n = {n} is too small for the family {family!r}: its servoed nodes are "
                f"drawn from {max(pool, 0)} free node(s), at least 3 apart and at least "
                f"{_FEWEST_SERVOED.get(family, 1)} of them, which needs n >= {smallest}"
            )


def _pool_ends(family: str) -> tuple[int, int]:
    """The servoed nodes of a family are drawn from ``first .. n - 1 - last``: ``(first, last)``."""
    if family.endswith("ends"):
        return 2, 2
    if family.endswith("pose"):
        return 4, 3
    return 4, 4  # hard


def _grasp(family: str, n: int):
    first, last = _pool_ends(family)
    if family.endswith("ends"):
        return [0, n - 1], None, [], np.arange(first, n - last)
    if family.endswith("pose"):
        return None, [[n - 2, n - 1]], [0, 1], np.arange(first, n - last)
    return None, [[0, 1], [n - 2, n - 1]], [], np.arange(first, n - last)  # two pose grippers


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
    try:
        families = tuple(families)
    except TypeError as exc:
        raise ValueError(f"families must be a tuple of family names, got {families!r}") from exc
    bad = [f for f in families if not isinstance(f, str) or f not in FAMILIES]
    if bad or not families:
        raise ValueError(f"unknown families {bad}: use some of {', '.join(FAMILIES)}")
    check_rod_size(settings.n, families)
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
        if k > len(pool):
            reject("more servoed nodes than the rod has candidates for")
            continue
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


def save_tasks(tasks: Iterable[Task], path: str, settings: Settings = SETTINGS) -> None:
    """Write a task suite as JSON, after checking every task as :func:`load_tasks` does.

    Raises
    ------
    ValueError
        If a task is not a :class:`Task` or fails the checks of :func:`load_tasks`;
        nothing is written then.
    """
    if not isinstance(settings, Settings):
        raise ValueError(
            f"settings must be an asapbook.benchmark.Settings, got {type(settings).__name__}"
        )
    rows = []
    for i, t in enumerate(tasks):
        if not isinstance(t, Task):
            raise ValueError(
                f"{path}, task {i}: must be an asapbook.benchmark.Task, got {type(t).__name__}"
            )
        row = json.loads(json.dumps(asdict(t)))
        _task_from_dict(row, f"{path}, task {i}", settings.n)
        rows.append(row)
    _unique_tasks(rows, path)
    with open(path, "w") as fh:
        json.dump(rows, fh, indent=1)


def _unique_tasks(rows: list, path: object) -> None:
    seen: dict = {}
    for i, r in enumerate(rows):
        key = (r["plant"], r["split"], r["id"])
        if key in seen:
            raise ValueError(
                f"{path}, task {i}: {key[0]} {key[1]} task {key[2]} is already task {seen[key]} of "
                "the file: a task's id is unique in its split"
            )
        seen[key] = i


def load_tasks(path: str, settings: Settings = SETTINGS) -> list[Task]:
    """Read a task suite written by :func:`save_tasks`, checking the file whole.

    The file must be bounded (``read_json``: size, depth, valid JSON, no
    repeated key) and hold a list of tasks; each task must have exactly the keys
    of :class:`Task`, with the right types (integers, not floats or bools, for
    ids and nodes), finite numbers, nodes of the rods of ``settings`` (``n``),
    each node in one role, exactly one kind of gripper (the family's), adjacent
    pose-gripper pairs, waypoints of the grasp's shape, one target per servoed
    node, and a grasp that pins the rod; a task's id is unique in its split.

    Parameters
    ----------
    path : str
        The file.
    settings : Settings, optional
        The benchmark's rods (their number of nodes bounds the node numbers).

    Returns
    -------
    list of Task

    Raises
    ------
    ValueError
        If the file or a task fails a check; the message names the file, the task
        and the key at fault.
    """
    if not isinstance(settings, Settings):
        raise ValueError(
            f"settings must be an asapbook.benchmark.Settings, got {type(settings).__name__}"
        )
    data = _read_json(path, "a task suite")
    if not isinstance(data, list):
        raise ValueError(f"{path} is not a task suite: a JSON list of tasks was expected")
    tasks = [_task_from_dict(d, f"{path}, task {i}", settings.n) for i, d in enumerate(data)]
    _unique_tasks(data, path)
    return tasks


def same_task(a: Task, b: Task, atol: float = 1e-9, *, ignore: Iterable[str] = ()) -> bool:
    """Whether two tasks agree: identical integers and strings, numbers to ``atol``.

    Parameters
    ----------
    a, b : Task
        The tasks.
    atol : float, optional
        Absolute tolerance of the numbers (curvature, waypoints, targets).
    ignore : tuple of str, optional
        Fields left out of the comparison: ``ignore=("id", "split")`` asks whether
        two tasks pose the same problem (rod, grasp, servoed nodes, targets), the
        check that a tuning and a test suite share no task.

    Returns
    -------
    bool
        Whether every compared field agrees.

    Raises
    ------
    ValueError
        If ``ignore`` names a field that a task does not have.
    """
    da, db = asdict(a), asdict(b)
    if da.keys() != db.keys():
        return False
    skip = {ignore} if isinstance(ignore, str) else set(ignore)
    unknown = sorted(str(k) for k in skip - da.keys())
    if unknown:
        raise ValueError(
            f"ignore names fields a task does not have: {', '.join(unknown)} "
            f"(a task has {', '.join(da)})"
        )
    for key in da.keys() - skip:
        x, y = da[key], db[key]
        if key in ("curvature", "waypoints", "targets"):
            xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
            if xa.shape != ya.shape or not np.allclose(xa, ya, rtol=0.0, atol=atol):
                return False
        elif x != y:
            return False
    return True
