"""Reachable shape-servoing tasks for a rod in space, run with the offline 3-D Jacobian.

A first measurement of the 3-D goal: with the constant Jacobian of the 3-D ASAP model
(:func:`asap.space.servo_jacobian_3d`, computed once from the rest shape), how many
reachable tasks on MuJoCo's rod in space (:class:`asap.space.mujoco_rod_3d.MujocoRod3D`) arrive. A task's
targets are where MuJoCo's rod ends when its grippers are driven from rest to a random goal
(so they are reachable by construction); the controller never sees that rod, only the rest
shape, the grasp, the servoed nodes and the targets. Gravity is off.

Families (:data:`SPACE_FAMILIES`), each on a rod of :data:`N` nodes and 1 m:

* ``"ends"``: a straight rod, position grippers at both ends (law (11)), two interior
  nodes servoed (six coordinates for six gripper velocities); the goal moves each end
  by up to 0.15 m along each axis;
* ``"pose"``: a straight rod clamped at one end (two anchored nodes, their twist held),
  a pose gripper on the last two nodes (law (13), its twist held too), one node servoed;
  the goal moves the gripper by up to 0.15 m and turns it by up to 0.5 rad about each
  axis;
* ``"helix-pose"``: the same grasp on a helical rest shape (a curved rod in space, so
  the model has the twist term, ``ASAPModel3D(rest, twist=1)``);
* ``"two-pose"``: a straight rod held by two pose grippers at its ends (law (13), their
  twists held), two interior nodes servoed; the goal moves each gripper by up to 0.25 m
  and turns it by up to 0.8 rad about each axis.

A run is the benchmark's: arrival within 1 mm for 20 consecutive steps (2 s), a budget
of 1200 steps (120 s) at dt = 0.1 s, the gripper speed bounded to 0.1 m/s and 0.5 rad/s.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from asap.space import ASAPModel3D, ShapeController3D, rotate_about, simulate_3d
from asapbook import rods

__all__ = [
    "SPACE_FAMILIES",
    "N",
    "SpaceTask",
    "draw_space_tasks",
    "run_space_task",
    "space_rest",
]

#: Nodes of every rod.
N = 21
#: The task families (module docstring).
SPACE_FAMILIES = ("ends", "pose", "helix-pose", "two-pose")
#: The loop of every run: period [s], budget [steps], tolerance [m], arrival window [steps],
#: speed limits [m/s, rad/s].
DT, STEPS, TOL, SETTLE, MAX_SPEED, MAX_RATE = 0.1, 1200, 1e-3, 20, 0.1, 0.5
#: The stiffness of MuJoCo's rod: the benchmark's rods' (asapbook.rods): EI [N m^2], EA [N].
EI, EA = rods.EI, rods.EA
#: Moves that drive the rod from rest to a task's goal.
DRIVE_MOVES = 10
#: MuJoCo steps one settle of a run may take (``asapbook.benchmark.Settings.settle_steps``).
RUN_SETTLE_STEPS = 300
#: A task whose goal strains an edge by more than this is drawn again.
MAX_STRAIN = 0.005


def space_rest(family: str, n: int = N) -> np.ndarray:
    """The rest shape ``(n, 3)`` [m] of a family's rod: straight along x, or a helix arc.

    Parameters
    ----------
    family : str
        One of :data:`SPACE_FAMILIES`.
    n : int, optional
        Nodes.

    Returns
    -------
    numpy.ndarray
        Nodes equally spaced along 1 m of arc.
    """
    if family not in SPACE_FAMILIES:
        raise ValueError(f"unknown family {family!r}: use one of {', '.join(SPACE_FAMILIES)}")
    s = np.linspace(0.0, 1.0, n)
    if family != "helix-pose":
        return np.c_[s, np.zeros(n), np.zeros(n)]
    # a helix of radius 0.25 m and pitch 0.3 m per turn, parametrised by arc length
    radius, rise = 0.25, 0.3 / (2 * np.pi)
    t = s / np.hypot(radius, rise)
    return np.c_[radius * np.cos(t), radius * np.sin(t), rise * t]


@dataclass(frozen=True)
class SpaceTask:
    """A reachable task in space: grasp, servoed nodes and the targets MuJoCo's rod reached.

    Attributes
    ----------
    id, family : int, str
    servoed : list of int
    gripped : list of int
        Position grippers' nodes (``"ends"``), or each pose gripper's two nodes in turn.
    anchored : list of int
    pose : bool
        Whether ``gripped`` are pose grippers (law (13)).
    move : list
        The grippers' move from rest: each position gripper's displacement ``(2, 3)``
        [m], or each pose gripper's translation and rotation vector ``(n_e, 6)`` [m, rad]
        (its nodes turned about their midpoint, then moved).
    goal : list
        The held nodes' goal positions ``(len(gripped), 3)`` [m].
    targets : list
        The servoed nodes' targets ``(len(servoed), 3)`` [m].
    """

    id: int
    family: str
    servoed: list[int]
    gripped: list[int]
    anchored: list[int]
    pose: bool
    move: list = field(repr=False)
    goal: list = field(repr=False)
    targets: list = field(repr=False)


def _plant(rest: np.ndarray, constrained: list[int], pose: bool, run: bool = False):
    from asap.space import MujocoRod3D

    # a run's settle stops after RUN_SETTLE_STEPS MuJoCo steps (the benchmark's cap); a
    # task's drive keeps MujocoRod3D's own, so that its targets are equilibria
    cap = {"max_steps": RUN_SETTLE_STEPS} if run else {}
    return MujocoRod3D(rest, constrained, EI=EI, EA=EA, hold_twist=pose, strict=False, **cap)


def _strain(q: np.ndarray, rest: np.ndarray) -> float:
    return float(
        np.max(
            np.abs(
                np.linalg.norm(np.diff(q, axis=0), axis=1)
                / np.linalg.norm(np.diff(rest, axis=0), axis=1)
                - 1
            )
        )
    )


def _turned(held: np.ndarray, move: np.ndarray) -> np.ndarray:
    """Each pose gripper's two nodes turned about their midpoint by ``move[:, 3:]`` and moved
    by ``move[:, :3]``."""
    pairs = held.reshape(-1, 2, 3)
    return np.concatenate(
        [rotate_about(p, p.mean(axis=0), m[3:]) + m[:3] for p, m in zip(pairs, move, strict=True)]
    )


def draw_space_tasks(count: int, family: str, seed: int) -> list[SpaceTask]:
    """Draw ``count`` reachable tasks of a family, from ``numpy.random.default_rng([seed, k])``.

    The grippers are driven on MuJoCo's rod from rest to a random goal in
    :data:`DRIVE_MOVES` equal moves (a pose gripper's nodes moved rigidly,
    :func:`asap.space.rotate_about`); where the servoed nodes end are the targets. A draw
    whose settles do not converge, or whose goal strains an edge by more than
    :data:`MAX_STRAIN`, is drawn again.

    Parameters
    ----------
    count : int
        Tasks to draw.
    family : str
        One of :data:`SPACE_FAMILIES`.
    seed : int
        Seed of the draws.

    Returns
    -------
    list of SpaceTask
    """
    rest = space_rest(family)
    rng = np.random.default_rng([seed, SPACE_FAMILIES.index(family)])
    pose = family != "ends"
    tasks: list[SpaceTask] = []
    while len(tasks) < count:
        if family == "two-pose":
            gripped, anchored = [0, 1, N - 2, N - 1], []
            servoed = sorted(int(i) for i in rng.choice(np.arange(4, N - 4), 2, replace=False))
            move = np.c_[rng.uniform(-0.25, 0.25, (2, 3)), rng.uniform(-0.8, 0.8, (2, 3))]
        elif pose:
            gripped, anchored = [N - 2, N - 1], [0, 1]
            servoed = [int(rng.integers(4, N - 4))]
            move = np.c_[rng.uniform(-0.15, 0.15, (1, 3)), rng.uniform(-0.5, 0.5, (1, 3))]
        else:
            gripped, anchored = [0, N - 1], []
            servoed = sorted(int(i) for i in rng.choice(np.arange(3, N - 3), 2, replace=False))
            move = rng.uniform(-0.15, 0.15, (2, 3))
        plant = _plant(rest, gripped + anchored, pose)
        start = rest[gripped]
        ok = True
        for s in np.linspace(0.0, 1.0, DRIVE_MOVES + 1)[1:]:
            if pose:
                held = _turned(start, s * move)
            else:
                held = start + s * move
            q = plant.equilibrium(np.vstack([held, rest[anchored]]) if anchored else held)
            ok = ok and bool(plant.converged)
        if not ok or _strain(q, rest) > MAX_STRAIN:
            continue
        tasks.append(
            SpaceTask(
                id=len(tasks), family=family, servoed=servoed, gripped=gripped,
                anchored=anchored, pose=pose, move=move.tolist(), goal=held.tolist(),
                targets=q[servoed].tolist(),
            )
        )  # fmt: skip
    return tasks


def run_space_task(task: SpaceTask) -> dict:
    """Run one task with the offline 3-D Jacobian on a fresh MuJoCo rod in space.

    Law (11) (``"ends"``) or law (13) (the pose families) with the constant J_sg of the
    3-D model of the rest shape (the twist term on for the helix), gain 1, the module's
    loop (:func:`asap.space.simulate_3d`).

    Parameters
    ----------
    task : SpaceTask

    Returns
    -------
    dict
        The task's fields but the positions, and ``success``, ``steps``, ``arrived_at``,
        ``outcome``, ``initial_error`` and ``final_error`` [m], ``unsettled`` (settles that
        missed their force balance) and ``run_time_s``.
    """
    t0 = time.process_time()
    rest = space_rest(task.family)
    model = ASAPModel3D(rest, twist=1.0 if task.family == "helix-pose" else 0.0)
    kw = {"max_speed": MAX_SPEED, "max_rate": MAX_RATE}
    if task.pose:
        pairs = [tuple(task.gripped[i : i + 2]) for i in range(0, len(task.gripped), 2)]
        ctrl = ShapeController3D(model, task.servoed, grippers=pairs, anchored=task.anchored, **kw)
    else:
        ctrl = ShapeController3D(model, task.servoed, gripped=task.gripped, **kw)
    plant = _plant(rest, list(task.gripped) + list(task.anchored), task.pose, run=True)
    rec = simulate_3d(
        ctrl, plant, np.array(task.targets), dt=DT, steps=STEPS, tol=TOL, settle=SETTLE
    )
    out = {k: v for k, v in asdict(task).items() if k not in ("move", "goal", "targets")}
    out.update(
        success=rec.converged,
        outcome=rec.outcome,
        steps=rec.steps,
        arrived_at=rec.arrived_at,
        initial_error=float(rec.errors[0]),
        final_error=float(rec.errors[-1]),
        unsettled=int(np.count_nonzero(~rec.settle_converged)),
        run_time_s=time.process_time() - t0,
    )
    return out
