"""The paper's claims that its experiments do not test: the number of nodes, the rod's length, rings.

**The number of nodes and the length** (Sect. V-B): *"Other values of n in a
similar range (several tens) produce similar results"* and *"by selecting an
appropriate n, the object's length does not affect the controller's
performance"*. Two tasks are run in closed loop for rods of ``n - 1`` in
:data:`SEGMENTS` segments and of the lengths in :data:`LENGTHS`:

* ``"fig3"``: the two stages of Fig. 3 (:mod:`asapbook.experiments.fig3`): position
  grippers at the two ends, law (11), the stage's gripper placements scaled with
  the length, two servoed points per stage;
* ``"table1"``: the set-up of Table I's experiment 5
  (:data:`asapbook.experiments.table1.GEOMETRIES`): one end clamped, a pose gripper at
  the other, law (13), two servoed points, clamp and gripper poses scaled with the
  length.

The servoed points are the same *material* points for every n, at fractions of the
rod (:data:`FIG3_POINTS`, :data:`TABLE1_POINTS`) that are nodes of every rod
whose number of segments is a multiple of 10. Each task runs on two plants:

* ``"arap"``: the ARAP rod of the same n as the controller (the discretisation is
  shared, as in the paper's simulation);
* ``"elastic"``: an :class:`asap.ElasticRod` of :data:`FINE_NODES` nodes whatever
  the controller's n, seen through the controller's nodes (:class:`Resampled`), so
  that only the controller's n varies.

The targets are made by moving the plant's own grippers (as
:func:`asapbook.experiments.fig3.reference_targets` does): they are reachable by
construction, and scale with the length. A suite of random tasks of the clamped
rod (:func:`generate_suite`, :func:`run_suite_task`) asks the same questions over
many targets, with paired statistics (:func:`compare`). The stored runs of the
chapter are re-made by ``scripts/run_claims.py`` (:func:`sweep_runs`,
:func:`suite_runs`).

**Rings** (``closed=True``): a circular ring held by two or three grippers
(:meth:`asap.Rig.ring`), position grippers (law (11)) or pose grippers (law (13)),
on the ARAP and the elastic ring, with the local convergence rates at rest
(:func:`asap.validity.convergence_rates`), the rate the linear theory of an
inextensible ring predicts (:func:`ring_theory_rate`), and closed loops to targets
made by squeezing the plant's own ring.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from asap import plants
from asap.control import ShapeController
from asap.geometry import ring_rod, rod_length, straight_rod
from asap.jacobian import servo_jacobian
from asap.loop import LoopSettings, Record, simulate
from asap.model import ASAPModel, triad_scales
from asap.rig import Rig
from asap.validity import convergence_rates, plant_jacobian

from .. import rods
from . import fig3
from .table1 import GEOMETRIES
from .table1 import SETTINGS as TABLE1_SETTINGS

__all__ = [
    "FIG3_LENGTH",
    "FIG3_POINTS",
    "FINE_NODES",
    "LENGTHS",
    "LENGTH_SWEEP_NODES",
    "MAX_STRAIN",
    "RERUN_RTOL",
    "RING_LOOP",
    "RING_NODES",
    "SEGMENTS",
    "SUITE_COUNT",
    "SUITE_LENGTH",
    "SUITE_MOVES",
    "SUITE_POINTS",
    "SUITE_SEED",
    "SUITE_SETTINGS",
    "TABLE1_EXPERIMENT",
    "TABLE1_LENGTH",
    "TABLE1_POINTS",
    "Outcome",
    "Resampled",
    "RingCase",
    "SuiteTask",
    "Task",
    "compare",
    "generate_suite",
    "make_plant",
    "material_nodes",
    "model_jacobian",
    "ring_case",
    "ring_rates",
    "ring_servoed",
    "ring_theory_rate",
    "run",
    "run_ring",
    "run_suite_task",
    "same_run",
    "settle",
    "suite_runs",
    "suite_targets",
    "sweep_runs",
    "task",
]

SEGMENTS = (10, 20, 30, 50, 100, 200)
"""Numbers of segments ``n - 1`` of the controller's rod (n = 11 ... 201 nodes): the paper's
"several tens", and 10 below them."""
LENGTHS = (0.25, 0.5, 1.0, 2.0)
"""Rod lengths of the length sweep [m]."""
LENGTH_SWEEP_NODES = 51
"""Nodes of the controller's rod in the length sweep (the paper's "fifty points")."""
FINE_NODES = 601
"""Nodes of the elastic plant, whatever the controller's n (600 segments: a multiple of every
entry of :data:`SEGMENTS`)."""

FIG3_LENGTH = 1.0
"""Length [m] at which :data:`asapbook.experiments.fig3.STAGES` places the grippers."""
FIG3_POINTS = ((0.3, 0.7), (0.2, 0.8))
"""Servoed material points of the two Fig. 3 stages, as fractions of the rod from node 0.

Nodes 19, 40 and 9, 50 of the 60 of :data:`asapbook.experiments.fig3.STAGES` sit at 0.32,
0.68 and 0.15, 0.85: the nearest tenths."""
TABLE1_EXPERIMENT = 5
"""The Table I experiment whose set-up is swept (see :func:`task`)."""
TABLE1_LENGTH = 0.87
"""Length [m] of the rod of the stored Table I set-ups."""
TABLE1_POINTS = (0.6, 0.8)
"""Servoed material points of the Table I task (nodes 29 and 39 of 50 sit at 0.59 and 0.80)."""


# ------------------------------------------------------------------ material points


def material_nodes(fractions: Sequence[float], n: int) -> list[int]:
    """The nodes of an ``n``-node rod at the given fractions of its length from node 0.

    Parameters
    ----------
    fractions : sequence of float
        Material coordinates in ``[0, 1]``.
    n : int
        Number of nodes (``n - 1`` segments).

    Returns
    -------
    list of int
        ``fraction * (n - 1)`` for each fraction.

    Raises
    ------
    ValueError
        If a fraction does not fall on a node (the points would be between nodes).
    """
    out = []
    for u in fractions:
        k = float(u) * (n - 1)
        if not 0.0 <= float(u) <= 1.0 or abs(k - round(k)) > 1e-9:
            raise ValueError(
                f"the material point {u} of a rod of {n} nodes is not a node: use a number "
                "of segments that is a multiple of the points' denominators"
            )
        out.append(int(round(k)))
    return out


def model_jacobian(name: str, n: int, length: float = 1.0) -> NDArray[np.float64]:
    """The ASAP Jacobian of a swept task's servoed material points, in coordinates every n shares.

    * ``"fig3"``: J_sg of eq. (9) of the straight rod held at its two end nodes, for the
      points of the first stage (:data:`FIG3_POINTS`): ``(4, 4)``, servoed coordinates
      per end-node coordinate.
    * ``"table1"``: ``J_sp = J_sg J_gp`` (eqs. (9), (12)) of the rod clamped at nodes
      (0, 1) with a pose gripper at (n-2, n-1), for :data:`TABLE1_POINTS`, at the rest
      pose, with respect to the pose of the rod's *end* ``[x_e, y_e, beta]`` (the
      gripper's pose of eq. (12) is that of its pair's centre, which moves with n):
      ``(4, 3)``.

    Both from the rest shape only, as the controller computes them; the servoed points
    are the same physical points for every n (:func:`material_nodes`), so the matrices of
    different n can be compared entry by entry.
    """
    if name == "fig3":
        rest = straight_rod(n, length)
        return servo_jacobian(ASAPModel(rest), [0, n - 1], material_nodes(FIG3_POINTS[0], n))
    if name == "table1":
        rest = straight_rod(n, length)
        rig = _suite_rig(n)
        ctrl = ShapeController(rest, material_nodes(TABLE1_POINTS, n), rig)
        state = rig.state(rest)
        h, b = length / (n - 1), float(state[0, 2])
        T = np.array([[1.0, 0.0, 0.5 * h * np.sin(b)], [0.0, 1.0, -0.5 * h * np.cos(b)], [0, 0, 1]])
        return ctrl.jacobian(state) @ T
    raise ValueError(f"unknown task {name!r}: use 'fig3' or 'table1'")


# ------------------------------------------------------- a fine plant seen coarsely


class Resampled:
    """A plant of fine discretisation seen through the nodes of a coarser controller (a Plant).

    The fine plant has ``n_f`` nodes, the controller ``n``, with ``n_f - 1`` a multiple
    ``r`` of ``n - 1``: coarse node ``j`` is the material point of fine node ``j r``. The
    coarse rig's roles map to the fine rod:

    * a position-gripped or anchored coarse node ``j`` holds fine node ``j r``;
    * a coarse node adjacent to a constrained *end* node in the same role (the second
      node of a clamp or of a pose gripper at an end) stands for the gripper's
      orientation: the fine rod's end pair is held along the same direction, one fine
      segment long. A gripper is a rigid body: the controller's pair of ``L / (n - 1)``
      and the plant's pair of ``L / (n_f - 1)`` are two points of it.

    :attr:`shape` is the fine shape at the coarse nodes, with the constrained coarse
    nodes where they were commanded. :meth:`scales` are the triad scales s_k (eq. (14))
    of that coarse shape, the controller's triads; :meth:`length` is the fine rod's.

    Parameters
    ----------
    fine : Plant
        The fine plant (with ``equilibrium_jacobian`` for :meth:`equilibrium_jacobian`),
        constraining the fine nodes :meth:`fine_constrained` lists, in that order.
    rig : Rig
        The controller's grasp on the coarse rod (open rods only).
    n : int
        Nodes of the coarse rod.

    Raises
    ------
    ValueError
        If the discretisations do not nest, the rig is closed, or the fine plant
        constrains other nodes.
    """

    def __init__(self, fine, rig: Rig, n: int) -> None:
        if rig.closed:
            raise ValueError("Resampled supports open rods only")
        nf = fine.n
        if n < 3 or (nf - 1) % (n - 1):
            raise ValueError(
                f"the fine plant's {nf - 1} segments are not a multiple of the coarse {n - 1}"
            )
        self.fine, self.rig = fine, rig
        self.r = (nf - 1) // (n - 1)
        self.closed = False
        self.constrained = list(rig.constrained)
        self._partner = self._partners(rig, n)
        expected = self.fine_constrained(rig, n, nf)
        if list(fine.constrained) != expected:
            raise ValueError(
                f"the fine plant must constrain nodes {expected} (in that order), "
                f"it constrains {list(fine.constrained)}"
            )
        self.rest = np.array(fine.rest[:: self.r])
        self._hf = float(np.hypot(*(fine.rest[1] - fine.rest[0])))
        self._history: deque = deque(maxlen=8)
        self._p = self.rest[self.constrained].copy()
        self._update()

    @staticmethod
    def _partners(rig: Rig, n: int) -> dict[int, int]:
        """Coarse node -> the end node whose orientation it gives (same role, adjacent)."""
        groups = [tuple(rig.anchored)] + [tuple(p) for p in rig.grippers]
        out = {}
        for grp in groups:
            for end in (0, n - 1):
                if end in grp:
                    for k in grp:
                        if abs(k - end) == 1:
                            out[k] = end
        return out

    @classmethod
    def fine_constrained(cls, rig: Rig, n: int, nf: int) -> list[int]:
        """The fine nodes the fine plant must constrain, in the order of ``rig.constrained``."""
        r = (nf - 1) // (n - 1)
        partner = cls._partners(rig, n)
        out = []
        for k in rig.constrained:
            if k in partner:
                end = partner[k]
                out.append(end * r + (1 if k > end else -1))
            else:
                out.append(k * r)
        return out

    @property
    def n(self) -> int:
        return len(self.rest)

    @property
    def converged(self) -> bool:
        return bool(getattr(self.fine, "converged", True))

    def _fine_positions(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        where = {k: i for i, k in enumerate(self.constrained)}
        out = p.copy()
        for i, k in enumerate(self.constrained):
            if k in self._partner:
                e = p[where[self._partner[k]]]
                d = p[i] - e
                out[i] = e + self._hf * d / np.hypot(*d)
        return out

    def _update(self) -> None:
        q = np.array(self.fine.shape[:: self.r])
        q[self.constrained] = self._p
        self._shape = q
        self._history.append((q.copy(), self.fine.shape.copy(), self._p.copy()))

    def equilibrium(self, constrained_positions: ArrayLike) -> NDArray[np.float64]:
        """The coarse view of the fine equilibrium with the coarse constrained nodes at the given positions."""
        p = np.array(constrained_positions, dtype=float).reshape(len(self.constrained), 2)
        self.fine.equilibrium(self._fine_positions(p))
        self._p = p
        self._update()
        return self._shape.copy()

    @property
    def shape(self) -> NDArray[np.float64]:
        """The coarse shape ``(n, 2)``."""
        return self._shape

    @shape.setter
    def shape(self, q: ArrayLike) -> None:
        # a shape this plant returned recently is restored exactly, fine shape included;
        # any other coarse shape is lifted to the fine rod by linear interpolation
        # along the rod (a warm start for the next solve)
        q = np.array(q, dtype=float).reshape(self.n, 2)
        for coarse, fine, p in reversed(self._history):
            if np.array_equal(coarse, q):
                self.fine.shape = fine
                self._p = p.copy()
                self._shape = coarse.copy()
                return
        u = np.arange(self.fine.n) / self.r
        self.fine.shape = np.c_[
            np.interp(u, np.arange(self.n), q[:, 0]), np.interp(u, np.arange(self.n), q[:, 1])
        ]
        self._p = q[self.constrained].copy()
        self._update()

    def reset(self) -> None:
        """Return to the rest shape."""
        self.fine.reset()
        self._p = self.rest[self.constrained].copy()
        self._update()

    def scales(self) -> NDArray[np.float64]:
        """Triad scales s_k (eq. (14)) of the coarse shape: the controller's triads."""
        return triad_scales(self._shape, self.rest)

    def length(self) -> float:
        """The fine rod's length [m]."""
        return float(self.fine.length())

    def rest_length(self) -> float:
        return float(self.fine.rest_length())

    def equilibrium_jacobian(self) -> NDArray[np.float64]:
        """Derivative of the coarse shape with respect to the coarse constrained positions.

        The fine plant's exact equilibrium Jacobian, composed with the map from coarse to
        fine constrained positions (a partner node gives a direction: its derivative is the
        projection ``(I - u u^T) / |d|`` off the pair's direction u).
        """
        Jf = self.fine.equilibrium_jacobian()
        c = len(self.constrained)
        where = {k: i for i, k in enumerate(self.constrained)}
        D = np.zeros((2 * c, 2 * c))
        p = self._p
        for i, k in enumerate(self.constrained):
            if k in self._partner:
                j = where[self._partner[k]]
                d = p[i] - p[j]
                u = d / np.hypot(*d)
                P = self._hf * (np.eye(2) - np.outer(u, u)) / np.hypot(*d)
                D[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = P
                D[2 * i : 2 * i + 2, 2 * j : 2 * j + 2] = np.eye(2) - P
            else:
                D[2 * i : 2 * i + 2, 2 * i : 2 * i + 2] = np.eye(2)
        rows = np.array([[2 * j * self.r, 2 * j * self.r + 1] for j in range(self.n)]).ravel()
        J = Jf[rows] @ D
        for i, k in enumerate(self.constrained):
            J[2 * k : 2 * k + 2] = 0.0
            J[2 * k : 2 * k + 2, 2 * i : 2 * i + 2] = np.eye(2)
        return J


# ---------------------------------------------------------------------- the tasks


@dataclass(frozen=True)
class Task:
    """One swept task on an ``n``-node rod of ``length``: its grasp, stages and loop.

    ``stages`` holds, per control stage, the servoed nodes and the gripper state the
    plant's own grippers are moved to to make the targets; ``initial`` the gripper state
    (and ``anchors`` the anchored positions) the run starts from, reached from rest by
    :func:`settle`. ``settings`` are the closed loop's, with the tolerance and the speed
    limit scaled with the length.
    """

    name: str
    n: int
    length: float
    rest: NDArray[np.float64]
    rig: Rig
    initial: NDArray[np.float64]
    anchors: NDArray[np.float64]
    stages: tuple[tuple[tuple[int, ...], NDArray[np.float64]], ...]
    settings: LoopSettings


def _scaled(settings: LoopSettings, factor: float) -> LoopSettings:
    speed = None if settings.max_speed is None else settings.max_speed * factor
    return settings.replace(tol=settings.tol * factor, max_speed=speed)


def _end_frame_pose(pose, seg_from: float, seg_to: float):
    """Move a pose gripper's centre so that its pair of ``seg_to`` ends where the pair of ``seg_from`` did."""
    x, y, b = (float(v) for v in pose)
    t = np.array([np.cos(b), np.sin(b)])
    end = np.array([x, y]) + 0.5 * seg_from * t
    c = end - 0.5 * seg_to * t
    return np.array([c[0], c[1], b])


def task(name: str, n: int, length: float) -> Task:
    """The swept task ``"fig3"`` or ``"table1"`` on an ``n``-node rod of ``length`` [m].

    * ``"fig3"``: the straight rod along +x, position grippers at the end nodes (law
      (11)); stage k servoes the nodes at :data:`FIG3_POINTS` ``[k]`` and its targets are
      made with the grippers at ``fig3.STAGES[k].grippers`` times ``length / 1 m``; the
      loop is ``fig3.LOOP`` (tolerance scaled).
    * ``"table1"``: the set-up of experiment :data:`TABLE1_EXPERIMENT`
      (``table1.GEOMETRIES``), its clamp, initial and target gripper poses scaled by
      ``length / 0.87 m`` about the origin; the gripper is a rigid body, so its pose is
      converted for the n's pair length (the end of the rod stays where it was); servoed
      :data:`TABLE1_POINTS`; the loop is ``table1.SETTINGS`` (tolerance and speed limit
      scaled).
    """
    if name == "fig3":
        f = length / FIG3_LENGTH
        rest = straight_rod(n, length)
        rig = Rig.both_ends(n)
        stages = tuple(
            (tuple(material_nodes(u, n)), f * np.asarray(st.grippers, dtype=float))
            for u, st in zip(FIG3_POINTS, fig3.STAGES)
        )
        return Task(
            name, n, length, rest, rig, rig.state(rest), np.zeros((0, 2)), stages,
            _scaled(fig3.LOOP, f),
        )  # fmt: skip
    if name == "table1":
        geo = GEOMETRIES[TABLE1_EXPERIMENT]
        f = length / geo.length
        seg50, seg = geo.segment, length / (n - 1)
        rest = straight_rod(n, length, angle=np.pi / 2)
        rig = Rig(grippers=((n - 2, n - 1),), anchored=(0, 1))
        base = f * np.asarray(geo.base, dtype=float)
        u = np.array([np.cos(geo.base_angle), np.sin(geo.base_angle)])
        anchors = np.vstack([base, base + seg * u])

        initial = _end_frame_pose(np.r_[f * np.asarray(geo.grip[:2]), geo.grip[2]], f * seg50, seg)
        target = _end_frame_pose(
            np.r_[f * np.asarray(geo.target_grip[:2]), geo.target_grip[2]], f * seg50, seg
        )
        stages = ((tuple(material_nodes(TABLE1_POINTS, n)), target[None]),)
        return Task(
            name, n, length, rest, rig, initial[None], anchors, stages,
            _scaled(TABLE1_SETTINGS, f),
        )  # fmt: skip
    raise ValueError(f"unknown task {name!r}: use 'fig3' or 'table1'")


def _fine_plant(rest: NDArray[np.float64], constrained: list[int]):
    """The fine elastic rod behind :class:`Resampled`, at the book's stiffness."""
    return plants.make_plant("elastic", rest, constrained, EA=rods.EA, EI=rods.EI, strict=False)


def make_plant(kind: str, t: Task):
    """The plant of a task: ``"arap"`` (an ARAP rod of the task's n) or ``"elastic"``.

    ``"elastic"`` is an :class:`asap.ElasticRod` of :data:`FINE_NODES` nodes and the
    task's length (the book's stiffness, :data:`asapbook.rods.EA` and :data:`asapbook.rods.EI`), seen through the task's
    n nodes by :class:`Resampled`. Both are built with ``strict=False``: a solve
    that does not settle is recorded (``Record.plant_converged``), not raised, as in
    the benchmark.
    """
    if kind == "arap":
        return plants.make_plant("arap", t.rest, t.rig, strict=False)
    if kind == "elastic":
        angle = np.pi / 2 if t.name == "table1" else 0.0
        rest = straight_rod(FINE_NODES, t.length, angle=angle)
        fine = _fine_plant(rest, Resampled.fine_constrained(t.rig, t.n, FINE_NODES))
        return Resampled(fine, t.rig, t.n)
    raise ValueError(f"unknown plant {kind!r}: use 'arap' or 'elastic'")


def _place(rig: Rig, plant, state, anchors, lengths):
    placed = rig.place(np.asarray(state, dtype=float), anchors, lengths)
    perm = rig.order_for(plant.constrained)
    return placed if perm is None else placed[perm]


def _anchors_at(a0: NDArray[np.float64], a1: NDArray[np.float64], s: float):
    """Anchored positions a fraction ``s`` of the way: a clamp pair moves as a rigid body."""
    if len(a0) != 2:
        return (1 - s) * a0 + s * a1
    d0, d1 = a0[1] - a0[0], a1[1] - a1[0]
    t0, t1 = np.arctan2(d0[1], d0[0]), np.arctan2(d1[1], d1[0])
    t = t0 + s * float(np.angle(np.exp(1j * (t1 - t0))))
    r = (1 - s) * np.hypot(*d0) + s * np.hypot(*d1)
    p = (1 - s) * a0[0] + s * a1[0]
    return np.vstack([p, p + r * np.array([np.cos(t), np.sin(t)])])


def settle(plant, rig: Rig, start, goal, anchors_start, anchors_goal, moves: int = 60):
    """Move the plant's grippers (and anchors) along straight lines from ``start`` to ``goal``.

    ``moves`` equal steps of the gripper state, the plant settling quasi-statically after
    each (warm-started), as :func:`asapbook.experiments.fig3.reference_targets` makes its
    targets. Pose angles are interpolated as numbers (no wrapping); a clamp (two anchored
    nodes) moves as a rigid body, its first node along a straight line and its direction
    by the shorter turn. Returns the final shape.
    """
    a0, a1 = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    b0 = np.asarray(anchors_start, dtype=float).reshape(-1, 2)
    b1 = np.asarray(anchors_goal, dtype=float).reshape(-1, 2)
    lengths = rig.grip_lengths(plant.rest)
    q = plant.shape
    for s in np.linspace(0.0, 1.0, int(moves) + 1)[1:]:
        q = plant.equilibrium(
            _place(rig, plant, (1 - s) * a0 + s * a1, _anchors_at(b0, b1, s), lengths)
        )
    return q


@dataclass
class Outcome:
    """A swept run: per stage, whether it converged, its steps, its final ``||e||`` [m] and
    whether the strain limit stopped the robot; ``s_min`` the smallest triad scale s_k (eq.
    (14)) of the controller's triads, ``strain`` the largest relative change of the rod's
    length."""

    task: str
    plant: str
    n: int
    length: float
    converged: list[bool]
    steps: list[int]
    final_error: list[float]
    s_min: float
    strain: float
    blocked: list[bool] = field(default_factory=list)

    @property
    def success(self) -> bool:
        return all(self.converged)

    @property
    def relative_error(self) -> float:
        """The largest final ``||e||`` of the stages divided by the rod's length."""
        return max(self.final_error) / self.length

    def to_dict(self) -> dict:
        return asdict(self)


def run(name: str, plant_kind: str, n: int, length: float) -> tuple[Outcome, list[Record]]:
    """Run a swept task: targets from the plant's own grippers, then the ASAP controller in closed loop.

    The plant is brought from rest to the task's initial state (:func:`settle`). For
    each stage, a copy of the plant (from the same state) is driven to the stage's
    gripper state to make the targets (the servoed nodes' positions there); then the
    offline ASAP controller (J_sg of eq. (9) from the rest shape; law (11) or (13))
    servoes the plant to them with :func:`asap.simulate`. A stage starts where the
    previous one ended.

    Returns
    -------
    Outcome, list of Record
    """
    t = task(name, n, length)
    plant = make_plant(plant_kind, t)
    ref = make_plant(plant_kind, t)
    rest_state = t.rig.state(t.rest)
    rest_anchors = t.rest[list(t.rig.anchored)]
    for p in (plant, ref):
        settle(p, t.rig, rest_state, t.initial, rest_anchors, t.anchors)
    records = []
    state = t.initial
    for servoed, goal in t.stages:
        q = settle(ref, t.rig, state, goal, t.anchors, t.anchors)
        target = q[list(servoed)]
        ctrl = ShapeController(t.rest, list(servoed), t.rig)
        rec = simulate(ctrl, plant, target, t.settings)
        records.append(rec)
        state = goal
    strain = max(float(np.abs(r.length / rod_length(t.rest) - 1).max()) for r in records)
    out = Outcome(
        task=name,
        plant=plant_kind,
        n=n,
        length=float(length),
        converged=[bool(r.converged) for r in records],
        steps=[int(r.steps) for r in records],
        final_error=[float(r.residual) for r in records],
        s_min=float(min(r.s_min.min() for r in records)),
        strain=strain,
        blocked=[bool(r.blocked) for r in records],
    )
    return out, records


# ------------------------------------------------------ a suite of random tasks

SUITE_LENGTH = 1.0
"""Length [m] of the suite's rod."""
SUITE_POINTS = (0.3, 0.4, 0.5, 0.6, 0.7, 0.8)
"""Material points the suite's servoed points are drawn from."""
SUITE_MOVES = ((-0.4, 0.0), (-0.4, 0.4), (-1.5, 1.5))
"""Ranges of the gripper's goal: the rod's end moves by ``dx``, ``dy`` (in rod lengths) and
the gripper turns by ``dbeta`` [rad]."""
SUITE_SETTINGS = LoopSettings(
    dt=0.1, steps=1000, tol=1e-3, max_speed=0.1, max_rate=0.5, max_strain=0.005
)
"""The suite's closed loop: the benchmark's period, speed limits and 1 mm success tolerance, a
budget of 1000 steps (100 s) and a force-limited robot (0.5 % stretch at most)."""
MAX_STRAIN = 0.005
"""A goal that strains the rod by more than this is redrawn (as in the benchmark)."""


@dataclass(frozen=True)
class SuiteTask:
    """A random task of the clamped rod: servoed material points and the gripper's goal.

    ``points`` are fractions of the rod from the clamp; ``move`` is ``(dx, dy, dbeta)``:
    the rod's end moves by ``(dx, dy)`` rod lengths from its rest position and the
    gripper turns by ``dbeta`` [rad]. The targets are where the elastic plant's own
    points are with the gripper there.
    """

    id: int
    points: tuple[float, ...]
    move: tuple[float, float, float]


def _suite_rig(n: int) -> Rig:
    return Rig(grippers=((n - 2, n - 1),), anchored=(0, 1))


def _end_pose(move, length: float) -> NDArray[np.float64]:
    """The gripper's goal as the pose of the rod's end ``[x_e, y_e, beta]``."""
    dx, dy, db = (float(v) for v in move)
    return np.array([length * (1.0 + dx), length * dy, db])


def _centre_pose(end_pose, seg: float) -> NDArray[np.float64]:
    x, y, b = (float(v) for v in end_pose)
    return np.array([x - 0.5 * seg * np.cos(b), y - 0.5 * seg * np.sin(b), b])


def _suite_plant(kind: str, n: int, length: float):
    """The suite's plant and the rig the controller of ``n`` nodes holds it with."""
    rig = _suite_rig(n)
    if kind == "arap":
        return plants.make_plant("arap", straight_rod(n, length), rig, strict=False), rig
    if kind == "elastic":
        fine = _fine_plant(
            straight_rod(FINE_NODES, length), Resampled.fine_constrained(rig, n, FINE_NODES)
        )
        return Resampled(fine, rig, n), rig
    raise ValueError(f"unknown plant {kind!r}: use 'arap' or 'elastic'")


def suite_targets(
    t: SuiteTask, length: float = SUITE_LENGTH, plant: str = "elastic", n: int = FINE_NODES
):
    """The targets of a suite task: where the plant's own points are with its gripper at the goal.

    The plant (the fine elastic rod, or with ``plant="arap"`` the ARAP rod of ``n``
    nodes) starts at rest and its gripper moves to the goal in 60 steps
    (:func:`settle`) along a straight line in the pose of the rod's end, the
    coordinates every n shares.

    Returns
    -------
    targets : numpy.ndarray
        ``(len(points), 2)`` positions [m].
    strain : float
        The goal shape's largest edge strain.
    converged : bool
        Whether the plant settled at every step.
    """
    nn = FINE_NODES if plant == "elastic" else n
    pl, rig = _suite_plant(plant, nn, length)
    if plant == "elastic":
        pl = pl.fine
        rig = _suite_rig(nn)
    seg = length / (nn - 1)
    start = _centre_pose(_end_pose((0.0, 0.0, 0.0), length), seg)[None]
    goal = _centre_pose(_end_pose(t.move, length), seg)[None]
    ok = True
    lengths = rig.grip_lengths(pl.rest)
    anchors = pl.rest[list(rig.anchored)]
    for s in np.linspace(0.0, 1.0, 61)[1:]:
        q = pl.equilibrium(rig.place((1 - s) * start + s * goal, anchors, lengths))
        ok = ok and bool(pl.converged)
    e = np.hypot(*np.diff(q, axis=0).T) / seg - 1.0
    return q[material_nodes(t.points, nn)], float(np.abs(e).max()), ok


def generate_suite(count: int, seed: int = 0) -> list[SuiteTask]:
    """``count`` random suite tasks (``numpy.random.default_rng(seed)``).

    One or two servoed points (two at least 0.2 of the rod apart) drawn from
    :data:`SUITE_POINTS`; the goal uniform over :data:`SUITE_MOVES`; goals whose shape
    strains the rod by more than :data:`MAX_STRAIN`, or where the plant does not settle,
    are redrawn.
    """
    rng = np.random.default_rng(seed)
    out: list[SuiteTask] = []
    while len(out) < count:
        k = int(rng.integers(1, 3))
        pts = tuple(sorted(float(p) for p in rng.choice(SUITE_POINTS, size=k, replace=False)))
        if k == 2 and pts[1] - pts[0] < 0.2 - 1e-9:
            continue
        move = tuple(float(rng.uniform(a, b)) for a, b in SUITE_MOVES)
        t = SuiteTask(len(out), pts, move)
        _, strain, ok = suite_targets(t)
        if ok and strain <= MAX_STRAIN:
            out.append(t)
    return out


def run_suite_task(
    t: SuiteTask,
    n: int,
    length: float = SUITE_LENGTH,
    targets: ArrayLike | None = None,
    plant: str = "elastic",
) -> dict:
    """A suite task in closed loop: the ASAP controller of ``n`` nodes on the fine elastic plant.

    The plant starts at rest; the controller (eq. (9) from the ``n``-node rest shape, law
    (13)) servoes the task's points to :func:`suite_targets` (or ``targets``) with
    :data:`SUITE_SETTINGS`, the tolerance and the speed limit scaled with ``length``.
    ``plant="arap"`` runs it on the ARAP rod of ``n`` nodes instead.

    Returns
    -------
    dict
        ``id``, ``n``, ``length``, ``converged``, ``steps``, ``final_error`` (of
        ``||e||``, in rod lengths), ``blocked`` (by the strain limit) and ``s_min``.
    """
    if targets is None:
        targets = suite_targets(t, length, plant, n)[0]
    pl, rig = _suite_plant(plant, n, length)
    ctrl = ShapeController(straight_rod(n, length), material_nodes(t.points, n), rig)
    rec = simulate(ctrl, pl, targets, _scaled(SUITE_SETTINGS, length / SUITE_LENGTH))
    return dict(
        id=t.id,
        n=int(n),
        length=float(length),
        converged=bool(rec.converged),
        steps=int(rec.steps),
        final_error=float(rec.residual / length),
        blocked=bool(rec.blocked),
        s_min=float(rec.s_min.min()),
    )


# ------------------------------------------------------------ the stored sweep

SUITE_COUNT = 40
"""Tasks of the stored suite."""
SUITE_SEED = 2022
"""Seed of the stored suite (:func:`generate_suite`)."""


def sweep_runs() -> list[tuple[str, str, int, float]]:
    """The swept runs ``(task, plant, n, length)``: every n of :data:`SEGMENTS` at the task's
    own length, then every length of :data:`LENGTHS` with :data:`LENGTH_SWEEP_NODES` nodes."""
    out = []
    for name, base in (("fig3", FIG3_LENGTH), ("table1", TABLE1_LENGTH)):
        for kind in ("arap", "elastic"):
            out += [(name, kind, s + 1, base) for s in SEGMENTS]
            out += [(name, kind, LENGTH_SWEEP_NODES, L) for L in LENGTHS]
    return out


def suite_runs() -> list[tuple[int, float]]:
    """The ``(n, length)`` of the suite's runs: every n at 1 m, then the other lengths with
    :data:`LENGTH_SWEEP_NODES` nodes."""
    out = [(s + 1, SUITE_LENGTH) for s in SEGMENTS]
    return out + [(LENGTH_SWEEP_NODES, L) for L in LENGTHS if L != SUITE_LENGTH]


RERUN_RTOL = 1e-5
"""Relative tolerance of a re-run's numbers against the stored run (:func:`same_run`).

The elastic rod's Newton solves round differently with other CPUs' floating-point
kernels, and a loop that ends near its tolerance carries that on: experiment 5 on the
elastic rod of 11 nodes ends 2.4e-6 apart (relatively) with OpenBLAS's Haswell and
SandyBridge kernels. Flags and step counts must be equal."""


def same_run(stored: dict, fresh: dict, rtol: float = RERUN_RTOL) -> bool:
    """Whether a re-run reproduces a stored run: equal flags and steps, floats to ``rtol``
    (default :data:`RERUN_RTOL`)."""
    for k, a in stored.items():
        b = fresh[k]
        if isinstance(a, list):
            if len(a) != len(b) or not all(
                same_run({"v": x}, {"v": y}, rtol) for x, y in zip(a, b)
            ):
                return False
        elif isinstance(a, float) and not isinstance(a, bool):
            if not np.isclose(a, b, rtol=rtol, atol=0.0):
                return False
        elif a != b:
            return False
    return True


def compare(runs: dict, ids: Sequence[int], keys: Sequence, reference) -> list[dict]:
    """Success rates and paired comparisons of suite runs against a reference setting.

    For each setting ``key`` (e.g. ``(n, length)``), over the tasks ``ids``: the
    successes and their 95 % Wilson interval (``asapbook.stats.wilson_interval``); against
    the reference setting, the exact McNemar test on the same tasks
    (``asapbook.stats.mcnemar``), its p-value adjusted by Holm over all the settings
    compared (``asapbook.stats.holm``), and the median over the tasks both solve of the
    ratio of steps, with a bootstrap 95 % interval (``asapbook.stats.bootstrap_median``,
    seed 1; NaN when no task is solved by both).

    Parameters
    ----------
    runs : dict
        ``(id, *key) -> run`` dicts with ``converged`` and ``steps``.
    ids : sequence of int
        The tasks.
    keys : sequence
        The settings, tuples.
    reference : tuple
        The reference setting (it may be one of ``keys``; it is then not tested).

    Returns
    -------
    list of dict
        Per key: ``key``, ``ratios`` (the steps ratios of the tasks both solve),
        ``successes``, ``tasks``, ``interval``, ``test`` (None for the reference),
        ``p_holm``, ``ratio`` (median, low, high).
    """
    from asapbook import stats

    def flags(key):
        return [bool(runs[(i, *key)]["converged"]) for i in ids]

    ref = flags(reference)
    out = []
    for key in keys:
        ok = flags(key)
        both = [
            runs[(i, *key)]["steps"] / runs[(i, *reference)]["steps"]
            for i, a, b in zip(ids, ok, ref)
            if a and b
        ]
        ratio = stats.bootstrap_median(both, seed=1) if both else (np.nan,) * 3
        out.append(
            dict(
                key=tuple(key),
                ratios=both,
                successes=sum(ok),
                tasks=len(ok),
                interval=stats.wilson_interval(sum(ok), len(ok)),
                test=None if tuple(key) == tuple(reference) else stats.mcnemar(ok, ref),
                p_holm=None,
                ratio=ratio,
            )
        )
    tested = [r for r in out if r["test"] is not None]
    if tested:
        for r, p in zip(tested, stats.holm([r["test"]["p"] for r in tested])):
            r["p_holm"] = float(p)
    return out


# ---------------------------------------------------------------------------- rings

RING_NODES = 60
"""Nodes of the ring (divisible by 2, 3, 4, 5 and 6: grippers and servoed nodes fall on nodes)."""
RING_LOOP = LoopSettings(
    dt=0.1, steps=600, tol=1e-4, max_speed=0.05, max_rate=0.5, max_strain=0.005
)
"""The ring's closed loop: the benchmark's period and speed limits, 0.1 mm tolerance, and a
force-limited robot (``max_strain``): without it the plants give way and a ring servoed
with an unstable law is stretched to many times its length."""


def ring_servoed(count: int, offset: int, n: int = RING_NODES) -> list[int]:
    """One servoed node per arc between the ``count`` grippers of :meth:`asap.Rig.ring`,
    ``offset`` nodes after each gripper (counter-clockwise)."""
    return [(int(round(k * n / count)) + offset) % n for k in range(count)]


def ring_theory_rate(angle: ArrayLike, count: int, terms: int = 4000) -> NDArray[np.float64]:
    """The rate of the scale mode predicted for an inextensible elastic ring held at points.

    ``count`` position grippers evenly spaced on a thin inextensible ring, the servoed
    points ``angle`` [rad] after each gripper. The ASAP model (eqs. (1)-(3)) believes
    the ring scales when the grippers move radially (scaling costs it no energy), so
    every point moves radially by the grippers' relative amount. A thin inextensible
    ring loaded radially at ``count`` equally spaced points deforms in the Fourier
    modes ``m = count k`` only, with radial displacement ``w(phi) ~ sum_k cos(m phi) /
    (m^2 - 1)^2`` (linear theory of curved beams); the rate is the ratio
    ``w(angle) / w(0)`` of the servoed points' to the grippers' radial motion.

    For two grippers and the points half-way (``pi / 2``) it is
    ``-(2/pi - 1/2) / (pi/4 - 2/pi) = -0.918``: the classical pinched ring, whose loaded
    diameter shortens by ``0.149 P R^3 / EI`` while the other lengthens by
    ``0.137 P R^3 / EI``.

    Parameters
    ----------
    angle : array_like
        Angles [rad] of the servoed points from their gripper.
    count : int
        Number of grippers, at least 2.
    terms : int, optional
        Terms of the series.

    Returns
    -------
    numpy.ndarray
        The predicted rates, the shape of ``angle``.
    """
    a = np.asarray(angle, dtype=float)
    m = count * np.arange(1, terms + 1, dtype=float)
    c = 1.0 / (m**2 - 1.0) ** 2
    return (np.cos(np.multiply.outer(a, m)) @ c) / c.sum()


def _ring_plant(kind: str, rest, rig: Rig):
    if kind == "arap":
        return plants.make_plant("arap", rest, rig, strict=False)
    if kind == "elastic":
        return plants.make_plant("elastic", rest, rig, EA=rods.EA, EI=rods.EI, strict=False)
    raise ValueError(f"unknown plant {kind!r}: use 'arap' or 'elastic'")


def ring_rates(kind: str, count: int, pose: bool, servoed: Sequence[int], n: int = RING_NODES):
    """The local convergence rates at rest of the ASAP controller on a ring.

    :func:`asap.validity.convergence_rates` of the plant's true Jacobian at rest
    (``asap.validity.plant_jacobian``) against the constant ASAP Jacobian (eq. (9),
    with eq. (12) for pose grippers) the law inverts.

    Returns
    -------
    rates : numpy.ndarray
        Complex eigenvalues, smallest real part first.
    M : numpy.ndarray
        The matrix ``J* J^+`` (features x features) whose eigenvalues they are when there
        are at least as many inputs as features (otherwise ``J^+ J*``).
    J_plant, J_model : numpy.ndarray
        The two Jacobians.
    """
    rest = ring_rod(n, 1.0)
    rig = Rig.ring(n, count, pose=pose)
    plant = _ring_plant(kind, rest, rig)
    ctrl = ShapeController(rest, list(servoed), rig)
    Jp = plant_jacobian(plant, ctrl)
    Jm = ctrl.jacobian(rig.state(rest) if pose else None)
    P = np.linalg.pinv(Jm)
    M = Jp @ P if Jm.shape[0] <= Jm.shape[1] else P @ Jp
    return convergence_rates(Jp, Jm), M, Jp, Jm


@dataclass(frozen=True)
class RingCase:
    """A ring task: grasp, servoed nodes and how far the grippers squeeze the ring for the target."""

    count: int
    pose: bool
    offset: int
    squeeze: float = 0.02


def ring_case(case: RingCase, kind: str, n: int = RING_NODES):
    """The ring, its rig, controller, plant and targets for ``case``.

    The targets are the servoed nodes' positions after the plant's own grippers moved
    radially inwards by ``case.squeeze`` [m] (pose grippers keep their angles), along
    straight lines in 40 steps (:func:`settle`).
    """
    rest = ring_rod(n, 1.0)
    rig = Rig.ring(n, case.count, pose=case.pose)
    servoed = ring_servoed(case.count, case.offset, n)
    start = rig.state(rest)
    goal = start.copy()
    for h in range(len(goal)):
        r = goal[h, :2] / np.hypot(*goal[h, :2])
        goal[h, :2] -= case.squeeze * r
    ref = _ring_plant(kind, rest, rig)
    q = settle(ref, rig, start, goal, np.zeros((0, 2)), np.zeros((0, 2)), moves=40)
    ctrl = ShapeController(rest, servoed, rig)
    return rest, rig, ctrl, _ring_plant(kind, rest, rig), q[servoed]


def run_ring(case: RingCase, kind: str, settings: LoopSettings = RING_LOOP) -> Record:
    """The closed loop of a ring case (:func:`ring_case`), from rest, with ``settings``."""
    _, _, ctrl, plant, target = ring_case(case, kind)
    return simulate(ctrl, plant, target, settings)
