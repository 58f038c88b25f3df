"""Where the offline Jacobian works: maps of the local convergence rates, and closed loops to check them.

For a grasp, servoed nodes and a target produced by moving the grippers of the
plant itself along a straight gripper path from rest, :func:`asap.validity.path_report`
gives the smallest real part of the convergence rates of ``v = -K J^+ e``
(J the constant ASAP Jacobian of eq. (9) composed with eq. (12)) along that
path. A **map** is that number over a grid of targets (how far the grippers
moved and turned); a **case** is one target, checked by running the closed
loop on the same plant. The set-ups:

* ``"ends"``: position grippers at the two end nodes (law (11)), the paper's simulation;
* ``"clamp"``: nodes 0, 1 clamped and a pose gripper at the other end (law (13)),
  the paper's robot experiments;
* ``"interior"``: position grippers at two interior nodes, the ends free;
* ``"ring"`` and ``"ring-pose"``: a closed ring held at two opposite places by
  position grippers (law (11)) or pose grippers (law (13)).

Every rod has ``N = 40`` nodes and length 1 m, like the benchmark's, and rests a
micrometre off its nominal shape (:func:`asap.imperfect_rest`). The plants: the
ARAP rod, the elastic rod (``EA = 4e5 N, EI = 1 N m^2``) and the same elastic
rod under its own weight (``WEIGHT`` N/m along -y).

A case is predicted from its path in three ways: by the sign of the rates at the
target alone, and by the rates together with the stretch the offline law's own
goal asks of the rod (:func:`asap.validity.commanded_stretch`) against the loop's
strain limit (both :func:`predicts_arrival`); and, where position grippers have
more coordinates than there are features, from the gripper slice the loop keeps
to (:func:`asap.validity.slice_path`, :func:`predicts_on_slice`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import NDArray

from asap import plants
from asap.control import ShapeController
from asap.geometry import edge_strain, imperfect_rest, ring_rod, rod_length, straight_rod
from asap.loop import LoopSettings, simulate
from asap.plants import ARAPRod, ElasticRod, PlantError
from asap.rig import Rig
from asap.validity import (
    SliceReport,
    commanded_stretch,
    convergence_rates,
    gradient_angles,
    path_report,
    plant_jacobian,
    slice_path,
)

from .. import rods

__all__ = [
    "LENGTH",
    "LOOP",
    "MAX_STRAIN",
    "PLANTS",
    "SETUPS",
    "WEIGHT",
    "Case",
    "N",
    "Setup",
    "goal_state",
    "make_plant",
    "map_cell",
    "predicts_arrival",
    "predicts_on_slice",
    "rest_shape",
    "run_case",
    "sample_cases",
    "slice_of",
]

N = 40
"""Nodes of every rod."""
LENGTH = 1.0
"""Length of every rod [m]."""
WEIGHT = 0.5
"""Weight per unit length [N/m] of the elastic rod under gravity: a 1 m cantilever sags by w L^4 / 8 EI = 6 cm."""
#: The plants of the maps: the ARAP rod, the elastic rod, the elastic rod under its weight.
PLANTS = ("arap", "elastic", "elastic-gravity")
MAX_STRAIN = 0.005
"""A target whose goal shape strains an edge by more than this is not a shape-servoing task (as in the benchmark)."""
LOOP = LoopSettings(dt=0.1, steps=2000, tol=1e-3, max_speed=0.1, max_rate=0.5, max_strain=0.02)
"""The closed loops of the check: the benchmark's period, speed limits, strain limit (a force-limited
robot: the rod may not be stretched by more than 2 %) and success tolerance, with a budget of 2000
steps (200 s: long enough that a slow but stable loop arrives)."""


@dataclass(frozen=True)
class Setup:
    """A grasp and the two axes of its map of targets.

    ``axes`` names the two numbers that place the grippers' goal relative to
    their rest state (:func:`goal_state`), ``ranges`` their extent on the map.
    """

    name: str
    rig: Rig
    axes: tuple[str, str]
    ranges: tuple[tuple[float, float], tuple[float, float]]
    servoed_pool: tuple[int, ...]

    @property
    def closed(self) -> bool:
        return self.rig.closed


def _open_pool(held: Sequence[int], margin: int = 3) -> tuple[int, ...]:
    return tuple(i for i in range(N) if all(abs(i - h) >= margin for h in held))


SETUPS: dict[str, Setup] = {
    "ends": Setup(
        "ends", Rig.both_ends(N), ("push dx [m]", "lift dy [m]"), ((-0.5, 0.0), (-0.4, 0.4)),
        _open_pool((0, N - 1)),
    ),
    "clamp": Setup(
        "clamp", Rig.clamped(N), ("turn [rad]", "lift dy [m]"), ((-1.6, 1.6), (-0.3, 0.3)),
        _open_pool((0, 1, N - 2, N - 1)),
    ),
    "interior": Setup(
        "interior", Rig(gripped=(10, 29)), ("push dx [m]", "lift dy [m]"), ((-0.2, 0.1), (-0.2, 0.2)),
        _open_pool((10, 29), margin=2),
    ),
    "ring": Setup(
        "ring", Rig.ring(N, 2), ("squeeze [m]", "shear [m]"), ((-0.08, 0.0), (-0.06, 0.06)),
        tuple(i for i in range(N) if min(abs(i - 0), abs(i - N), abs(i - 20)) >= 3),
    ),
    "ring-pose": Setup(
        "ring-pose", Rig.ring(N, 2, pose=True), ("squeeze [m]", "turn [rad]"), ((-0.08, 0.0), (-0.8, 0.8)),
        tuple(i for i in range(N) if min(abs(i - 0), abs(i - N), abs(i - 20), abs(i - 21)) >= 3),
    ),
}  # fmt: skip
"""The set-ups of the map (see the module docstring)."""


def rest_shape(setup: Setup | str) -> NDArray[np.float64]:
    """The rest shape of a set-up: a straight rod along +x, or a circle for a ring (both 1 m long)."""
    setup = SETUPS[setup] if isinstance(setup, str) else setup
    if setup.closed:
        radial = ring_rod(N, radius=1.0)  # unit vectors to the nodes
        offset = 1e-6 * np.random.default_rng(0).standard_normal(N)  # a micrometre off the circle
        return (LENGTH / (2 * np.pi) + offset)[:, None] * radial
    return imperfect_rest(straight_rod(N, LENGTH))


def make_plant(kind: str, rest: NDArray[np.float64], rig: Rig):
    """The plant by name: ``"arap"``, ``"elastic"`` or ``"elastic-gravity"`` (the elastic rod under its weight).

    The plants report a solve that did not settle (``converged`` False) rather than raise: a map
    cell or a case whose path does not settle is marked invalid.
    """
    if kind == "arap":
        return plants.make_plant("arap", rest, rig, strict=False)
    if kind == "elastic":
        return plants.make_plant("elastic", rest, rig, EA=rods.EA, EI=rods.EI, strict=False)
    if kind == "elastic-gravity":
        return plants.make_plant(
            "elastic", rest, rig, EA=rods.EA, EI=rods.EI, weight=WEIGHT, strict=False
        )
    raise ValueError(f"unknown plant {kind!r}: use one of {', '.join(PLANTS)}")


def goal_state(setup: Setup | str, u: float, v: float) -> NDArray[np.float64]:
    """The grippers' goal for the map point ``(u, v)`` of a set-up (its ``Setup.axes``).

    ``ends`` and ``interior``: the second gripper moves by ``(u, v)``; ``clamp``:
    the pose gripper turns by ``u`` and moves by ``v`` sideways (and 0.1 m towards
    the clamp, so that turning bends the rod); ``ring``: the second gripper moves
    radially by ``u`` (negative: squeeze) and tangentially by ``v``; ``ring-pose``:
    radially by ``u`` and turns by ``v``.
    """
    setup = SETUPS[setup] if isinstance(setup, str) else setup
    rest = rest_shape(setup)
    start = setup.rig.state(rest)
    goal = start.copy()
    if setup.name in ("ends", "interior"):
        goal[1] += (u, v)
    elif setup.name == "clamp":
        goal[0] += (-0.1, v, u)
    else:
        centre = goal[1, :2]
        radial = centre / np.linalg.norm(centre)
        goal[1, :2] += u * radial
        if setup.name == "ring":
            goal[1, :2] += v * np.array([-radial[1], radial[0]])
        else:
            goal[1, 2] += v
    return goal


def map_cell(
    plant_kind: str,
    setup: Setup | str,
    servoed: Sequence[int],
    u: float,
    v: float,
    points: int = 21,
) -> dict:
    """One point of a map: the path report of the straight gripper path to the goal ``(u, v)``.

    Returns a dict with ``worst`` (smallest real part of the rates along the
    path), ``goal_rate`` (at the goal), ``unstable_fraction``, ``s_min`` (the
    smallest triad scale s_k, eq. (14), along the path), ``alpha_max`` (the
    largest angle between the ARAP and ASAP node gradients along the path,
    :func:`asap.validity.gradient_angles`), ``cond_min`` (the model Jacobian's
    smallest ``sigma_min / sigma_max``), ``strain`` (the goal shape's largest
    edge strain), ``stretch`` (:func:`asap.validity.commanded_stretch` of the
    targets: how much the offline law's own goal would stretch the rod), ``valid``
    (the plant settled everywhere and the goal strains the rod by at most
    :data:`MAX_STRAIN`) and ``targets`` (the servoed nodes' positions at the goal).
    """
    setup = SETUPS[setup] if isinstance(setup, str) else setup
    rest = rest_shape(setup)
    rig = setup.rig
    plant = make_plant(plant_kind, rest, rig)
    ctrl = ShapeController(rest, list(servoed), rig)
    start = rig.state(rest)
    try:
        rep = path_report(plant, ctrl, start, goal_state(setup, u, v), points=points)
    except (PlantError, ValueError) as exc:
        return dict(valid=False, reason=str(exc)[:200])
    angles = np.concatenate([gradient_angles(q, rest, rig.closed) for q in rep.shapes[1:]])
    alpha = float(angles[np.isfinite(angles)].max()) if np.isfinite(angles).any() else float("nan")
    strain = edge_strain(rep.shapes[-1], rest, rig.closed)
    valid = bool(rep.converged.all() and strain <= MAX_STRAIN)
    stretch = commanded_stretch(ctrl, rep.shapes[-1][list(servoed)])
    return dict(
        valid=valid,
        worst=rep.worst,
        goal_rate=float(rep.min_rate[-1]),
        unstable_fraction=rep.unstable_fraction,
        s_min=float(rep.s_min.min()),
        s_max=float(rep.s_max.max()),
        alpha_max=float(alpha),
        cond_min=float(rep.condition.min()),
        strain=strain,
        stretch=stretch,
        targets=rep.shapes[-1][list(servoed)].tolist(),
        goal=rep.states[-1].tolist(),
    )


def predicts_arrival(row: dict, with_stretch: bool = True, max_strain: float | None = None) -> bool:
    """Whether a map cell or checked case is predicted to reach its targets.

    ``goal_rate > 0`` (the loop is locally stable at the target:
    :func:`asap.validity.convergence_rates`), and, with ``with_stretch``, the
    offline law's own goal stretches the rod by no more than the loop's strain
    limit: ``stretch <= max_strain`` (default ``LOOP.max_strain``, 2 %;
    :func:`asap.validity.commanded_stretch`), since a robot that will not stretch
    the rod stops before it gets there.

    Raises
    ------
    KeyError
        If the row lacks ``goal_rate`` (or ``stretch``).
    """
    limit = LOOP.max_strain if max_strain is None else max_strain
    stable = row["goal_rate"] > 0
    return bool(stable and (not with_stretch or row["stretch"] <= limit))


def predicts_on_slice(row: dict) -> bool:
    """Whether a checked case is predicted to reach its targets, the loop's slice taken into account.

    Where the case has a slice (position grippers with more coordinates than
    features: ``slice_arrives`` is not None, :func:`run_case`), the prediction is
    the slice's: the plant followed along ``g0 + range(J^+)`` reaches the targets
    with positive rates and without stretching the rod beyond the loop's strain
    limit (:meth:`asap.validity.SliceReport.arrives`). Elsewhere the loop can reach
    the targets' own gripper state and the prediction is ``goal_rate > 0``.

    Raises
    ------
    KeyError
        If the row lacks ``goal_rate`` (or, for a case with a slice, ``slice_arrives``).
    """
    on_slice = row.get("slice_arrives")
    return bool(row["goal_rate"] > 0 if on_slice is None else on_slice)


@dataclass(frozen=True)
class Case:
    """One checked target: a set-up, servoed nodes and a map point."""

    id: int
    setup: str
    servoed: tuple[int, ...]
    u: float
    v: float


def sample_cases(count: int, seed: int = 0) -> list[Case]:
    """``count`` cases spread evenly over the set-ups, their servoed pools and their maps.

    Set-ups in turn; 1 to 3 servoed nodes drawn from the set-up's pool (at least
    3 nodes apart); ``(u, v)`` uniform over the set-up's map ranges.
    ``numpy.random.default_rng(seed)``.
    """
    rng = np.random.default_rng(seed)
    names = list(SETUPS)
    out: list[Case] = []
    while len(out) < count:
        name = names[len(out) % len(names)]
        st = SETUPS[name]
        k = int(rng.integers(1, 4))
        sv = sorted(int(i) for i in rng.choice(st.servoed_pool, size=k, replace=False))
        if len(sv) > 1 and min(np.diff(sv)) < 3:
            continue
        (a, b), (c, d) = st.ranges
        out.append(
            Case(len(out), name, tuple(sv), float(rng.uniform(a, b)), float(rng.uniform(c, d)))
        )
    return out


def run_case(plant_kind: str, case: Case, loop: LoopSettings = LOOP, every: int = 20) -> dict:
    """Predict a case from its map cell and check it in closed loop on the same plant.

    The closed loop starts from the plant's equilibrium at the rest gripper
    state and servoes the targets of :func:`map_cell` with the offline ASAP
    controller. Also records the rates along the closed loop's own path (every
    ``every`` steps: a diagnostic, not a prediction).
    """
    cell = map_cell(plant_kind, case.setup, case.servoed, case.u, case.v)
    out = {
        **asdict(case),
        "plant": plant_kind,
        **{k: v for k, v in cell.items() if k not in ("targets", "goal")},
    }
    if not cell["valid"]:
        return out
    setup = SETUPS[case.setup]
    rest = rest_shape(setup)
    rig = setup.rig
    ctrl = ShapeController(rest, list(case.servoed), rig)
    out.update(_slice(plant_kind, rest, ctrl, np.asarray(cell["targets"]), loop))
    plant = make_plant(plant_kind, rest, rig)
    try:
        rec = simulate(ctrl, plant, np.asarray(cell["targets"]), loop)
    except PlantError as exc:
        out.update(run_ok=False, reason=str(exc)[:200])
        return out
    probe = make_plant(plant_kind, rest, rig)
    anchors = rest[list(rig.anchored)]

    def own_rate(k: int) -> float | None:
        probe.shape = rec.shapes[k]
        try:
            st = rec.grippers[k]
            rig.settle(probe, st, anchors, ctrl.grip_lengths)
            Jm = ctrl.jacobian(st if rig.law == 13 else None)
            return float(convergence_rates(plant_jacobian(probe, ctrl, st), Jm).real.min())
        except PlantError:
            return None

    own = [r for r in map(own_rate, range(0, len(rec.shapes), every)) if r is not None]
    end = own_rate(len(rec.shapes) - 1)
    out.update(
        run_ok=True,
        converged=bool(rec.converged),
        blocked=bool(rec.blocked),
        steps=rec.steps,
        final_error=float(rec.point_errors()[-1].max()),
        max_length=float(rec.length.max() / rod_length(rest, rig.closed)),
        run_cond_min=float(np.nanmin(rec.condition)) if rec.steps else float("nan"),
        own_worst=float(min(own)) if own else float("nan"),
        own_end=float("nan") if end is None else end,
        initial_error=float(np.linalg.norm(rec.errors[0])),
    )
    return out


def slice_of(
    plant_kind: str, rest, ctrl: ShapeController, targets
) -> tuple[SliceReport, ARAPRod | ElasticRod] | None:
    """The loop's slice for a case, from the plant's rest equilibrium: ``(report, plant)``.

    :func:`asap.validity.slice_path` on a fresh plant (:func:`make_plant`) settled at
    the rig's rest state; the plant is left at the slice's end. None where the case
    has no slice: pose grippers, or as many features as gripper coordinates or more.

    Raises
    ------
    PlantError
        If a solve fails outright.
    """
    rig = ctrl.rig
    if rig.law != 11 or 2 * len(ctrl.servoed) >= rig.n_grippers * rig.gripper_dof:
        return None
    plant = make_plant(plant_kind, rest, rig)
    rig.settle(plant, rig.state(rest), rest[list(rig.anchored)], ctrl.grip_lengths)
    return slice_path(plant, ctrl, targets), plant


def _slice(plant_kind: str, rest, ctrl: ShapeController, targets, loop: LoopSettings) -> dict:
    """The slice fields of :func:`run_case` (None where the case has no slice)."""
    keys = ("slice_reached", "slice_length", "slice_rate", "slice_error", "slice_arrives")
    try:
        found = slice_of(plant_kind, rest, ctrl, targets)
    except PlantError:
        return {**dict.fromkeys(keys), "slice_arrives": False}
    if found is None:
        return dict.fromkeys(keys)
    rep = found[0]
    return dict(
        slice_reached=rep.reached,
        slice_length=rep.max_length,
        slice_rate=rep.end_rate,
        slice_error=rep.error,
        slice_arrives=rep.arrives(loop.max_strain, loop.tol),
    )


#: The servoed nodes of each set-up's map of targets.
MAP_SERVOED = {
    "ends": (13, 26),
    "clamp": (20,),
    "interior": (3, 36),
    "ring": (10, 30),
    "ring-pose": (10, 30),
}
#: Grid points per map axis.
MAP_POINTS = 13


@dataclass(frozen=True)
class MapSpec:
    """One map: a plant, a set-up, servoed nodes and the grid of map points.

    ``kind`` is ``"targets"`` (the set-up's two axes, fixed servoed nodes) or
    ``"servoed"`` (a single servoed node moving along the rod against the set-up's
    first axis, the second fixed at ``fixed``).
    """

    plant: str
    setup: str
    kind: str
    servoed: tuple[int, ...]
    us: tuple[float, ...]
    vs: tuple[float, ...]
    fixed: float = 0.0


def map_specs(points: int = MAP_POINTS) -> list[MapSpec]:
    """The chapter's maps: for every plant, each set-up over its targets, and the clamped rod over
    (turn, servoed node)."""
    out = []
    for plant in PLANTS:
        for name, st in SETUPS.items():
            (a, b), (c, d) = st.ranges
            out.append(
                MapSpec(plant, name, "targets", MAP_SERVOED[name],
                        tuple(np.linspace(a, b, points)), tuple(np.linspace(c, d, points)))
            )  # fmt: skip
        a, b = SETUPS["clamp"].ranges[0]
        nodes = tuple(float(k) for k in np.linspace(4, N - 5, points).round())
        out.append(
            MapSpec(plant, "clamp", "servoed", (), tuple(np.linspace(a, b, points)), nodes, 0.1)
        )
    return out


def map_jobs(spec: MapSpec) -> list[tuple]:
    """The cells of a map as jobs for :func:`map_job` (row-major: u, then v)."""
    jobs = []
    for u in spec.us:
        for v in spec.vs:
            if spec.kind == "targets":
                jobs.append((spec.plant, spec.setup, spec.servoed, float(u), float(v)))
            else:
                jobs.append((spec.plant, spec.setup, (int(v),), float(u), spec.fixed))
    return jobs


def map_job(job: tuple) -> dict:
    """One map cell (:func:`map_cell`), without its targets and goal (kept small for storing)."""
    plant, setup, servoed, u, v = job
    cell = map_cell(plant, setup, servoed, u, v)
    return {k: val for k, val in cell.items() if k not in ("targets", "goal", "reason")}


def case_job(job: tuple) -> dict:
    """One checked case (:func:`run_case`) for a runner: ``(plant, case)``."""
    plant, case = job
    return run_case(plant, case)
