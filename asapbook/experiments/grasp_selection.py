"""Grasp selection on a held-out suite: tasks whose targets were made by grippers at random nodes.

Each task: the benchmark's rod (40 nodes, 1 m, a micrometre off straight; the
ARAP rod, the elastic rod or MuJoCo's rod), two position grippers at random
nodes (the *generating* grasp), 1-3 servoed nodes,
and targets: the servoed nodes' positions after the plant itself was driven
from rest to a random gripper goal (each gripper moved by up to 0.2 m, the
grippers ending no farther apart than 0.97 of their rest distance; goals that
strain an edge by more than 0.5 % are redrawn). The grasps compared, each run
in closed loop with the offline ASAP controller on the plant from rest:

* ``chosen``: :func:`asap.choose_grasp` from the nominal (straight) rest shape,
  the servoed nodes, the targets and the robot's loop only: it never runs the rod
  it is scored on (its model rod is :class:`asap.ModelRod`'s nearly inextensible
  elastic rod);
* ``ends``: position grippers at the two end nodes (the paper's simulation);
* ``generating``: the grasp that made the targets;
* ``random``: two random nodes (seeded), holding no servoed node.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from asap import plants
from asap.control import ShapeController
from asap.geometry import edge_strain, imperfect_rest, straight_rod
from asap.grasp import choose_grasp
from asap.loop import LoopSettings, simulate
from asap.plants import PlantError
from asap.rig import Rig

from .. import rods
from . import validity_map
from .validity_map import LENGTH, LOOP, MAX_STRAIN, N

__all__ = [
    "DEVELOPMENT_SEED",
    "GOALS",
    "GRASPS",
    "HELD_OUT_SEED",
    "PLANTS",
    "RUN_SETTLE_STEPS",
    "GraspTask",
    "evaluate",
    "generate",
    "make_plant",
    "rest_shape",
]

#: The rods of the suites: the ARAP rod, the elastic rod (both as chapter 9's) and MuJoCo's rod
#: at the book's stiffness.
PLANTS = ("arap", "elastic", "mujoco")
#: MuJoCo steps a settle of MuJoCo's rod may take in a closed-loop run (as in the benchmark);
#: the drive that makes a task's targets keeps MuJoCo's own cap, so that they are equilibria.
RUN_SETTLE_STEPS = 300
#: The stream of the random generator of each rod (the ARAP and elastic rods' as before
#: MuJoCo's rod joined the suites).
_STREAM = {"arap": 0, "elastic": 1, "mujoco": 3}


def make_plant(kind: str, rest, rig: Rig, *, run: bool = False):
    """The rod of a task: chapter 9's ARAP and elastic rods, or MuJoCo's rod at the book's
    stiffness (its settles capped at :data:`RUN_SETTLE_STEPS` in a run)."""
    if kind != "mujoco":
        return validity_map.make_plant(kind, rest, rig)
    cap = {"max_steps": RUN_SETTLE_STEPS} if run else {}
    return plants.make_plant("mujoco", rest, rig, EA=rods.EA, EI=rods.EI, strict=False, **cap)


#: The grasps run on each task: chosen offline, the two ends, the generating one, a random one.
GRASPS = ("chosen", "ends", "generating", "random")
#: Seed of the tasks the selection was developed on.
DEVELOPMENT_SEED = 7
#: Seed of the held-out suite the chapter reports (fixed before any tuning).
HELD_OUT_SEED = 20261216
#: The goals on every rod, fixed before the held-out runs of the chooser built on
#: :func:`asap.predict`: the chosen grasp succeeds at least 15 points more often than the
#: two ends (with the lower bound of Newcombe's paired interval above zero), and at least
#: 0.9 times as often as the grasp that made the targets.
GOALS = {"over_ends": 0.15, "of_generating": 0.9}


def rest_shape():
    """The rod of every task (straight, 40 nodes, 1 m, a micrometre off straight)."""
    return imperfect_rest(straight_rod(N, LENGTH))


@dataclass(frozen=True)
class GraspTask:
    """One task of the suite: the generating grasp, the servoed nodes, targets, and a random grasp.

    ``goal`` is the generating grippers' final positions: the plant driven from
    rest along the straight path to it (40 equal steps) puts the servoed nodes on
    ``targets``.
    """

    id: int
    plant: str
    generating: tuple[int, int]
    servoed: tuple[int, ...]
    targets: tuple[tuple[float, float], ...]
    random: tuple[int, int]
    goal: tuple[tuple[float, float], ...] = ()


def generate(count: int, plant_kind: str, seed: int) -> list[GraspTask]:
    """``count`` tasks on one plant from ``numpy.random.default_rng([seed, plant index])``."""
    rng = np.random.default_rng([seed, _STREAM[plant_kind]])
    rest = rest_shape()
    out: list[GraspTask] = []
    while len(out) < count:
        i, j = sorted(int(k) for k in rng.choice(N, 2, replace=False))
        if j - i < 6:
            continue
        rig = Rig(gripped=(i, j))
        pool = [k for k in range(1, N - 1) if min(abs(k - i), abs(k - j)) >= 2]
        ns = int(rng.integers(1, 4))
        sv = sorted(int(k) for k in rng.choice(pool, ns, replace=False))
        if ns > 1 and min(np.diff(sv)) < 3:
            continue
        start = rig.state(rest)
        goal = start + rng.uniform(-0.2, 0.2, size=(2, 2))
        if np.hypot(*(goal[1] - goal[0])) > 0.97 * np.hypot(*(rest[j] - rest[i])):
            continue
        while True:
            a, b = sorted(int(k) for k in rng.choice(N, 2, replace=False))
            if a not in sv and b not in sv and b - a >= 3:
                break
        plant = make_plant(plant_kind, rest, rig)
        try:
            for t in np.linspace(0.0, 1.0, 41)[1:]:
                q = plant.equilibrium(rig.positions((1 - t) * start + t * goal, rest))
        except PlantError:
            continue
        if not getattr(plant, "converged", True) or edge_strain(q, rest) > MAX_STRAIN:
            continue
        tg = tuple(tuple(float(x) for x in p) for p in q[sv])
        gl = tuple(tuple(float(x) for x in p) for p in goal)
        out.append(GraspTask(len(out), plant_kind, (i, j), tuple(sv), tg, (a, b), gl))
    return out


def _run(task: GraspTask, rig: Rig, loop: LoopSettings) -> dict:
    rest = rest_shape()
    try:
        rec = simulate(
            ShapeController(rest, list(task.servoed), rig),
            make_plant(task.plant, rest, rig, run=True),
            np.asarray(task.targets), loop,
        )  # fmt: skip
    except PlantError as exc:
        return dict(success=False, steps=-1, final_error=float("nan"), error=str(exc)[:120])
    return dict(
        success=bool(rec.converged),
        steps=rec.steps,
        final_error=float(rec.point_errors()[-1].max()),
    )


def evaluate(task: GraspTask, loop: LoopSettings = LOOP, **choose_kw) -> dict:
    """Choose a grasp for ``task`` offline and run the four grasps of ``GRASPS`` in closed loop.

    The grasp is chosen from the nominal rest shape (a straight rod, without the task's
    micrometre of imperfection) and the loop's settings: the rod is never run to choose it.

    Returns the task's fields with ``chosen`` (the chosen nodes, or ``None`` and
    ``chosen_error``), ``choose_time_s`` (seconds :func:`asap.choose_grasp` took,
    not reproducible) and, per grasp, ``<grasp>_run``: ``success``, ``steps`` and
    ``final_error`` [m] of the closed loop on the task's plant.
    """
    out = {**asdict(task)}
    t0 = time.perf_counter()
    try:
        chosen = choose_grasp(
            straight_rod(N, LENGTH), list(task.servoed), np.asarray(task.targets),
            **{"settings": loop, **choose_kw},
        )  # fmt: skip
        out["chosen"] = list(chosen.gripped)
    except ValueError as exc:
        chosen = None
        out["chosen"] = None
        out["chosen_error"] = str(exc)[:160]
    out["choose_time_s"] = time.perf_counter() - t0
    rigs = {
        "chosen": chosen,
        "ends": Rig.both_ends(N),
        "generating": Rig(gripped=task.generating),
        "random": Rig(gripped=task.random),
    }
    for name, rig in rigs.items():
        out[name + "_run"] = (
            _run(task, rig, loop)
            if rig is not None
            else dict(success=False, steps=0, final_error=float("nan"))
        )
    return out
