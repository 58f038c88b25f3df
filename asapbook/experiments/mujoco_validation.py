"""MuJoCo's rod (``asap.plants.MujocoRod``) validated: against asap.ElasticRod and exact shapes.

MuJoCo's rod is a plant none of the package's own code computes (its bending
energy is MuJoCo's 1-D flex elasticity, its stretching MuJoCo's tendon
springs, every settle a run of ``mujoco.mj_step``). Beyond the paper: none of
the checks below is one of the paper's equations; the grippers are those of
law (11) (position grippers) and law (13) (a clamp and pose grippers), and the
elastic energy both plants minimise (stretching ``1/2 EA (|e| - l)^2 / l`` per
edge, bending ``1/2 EI phi^2 / lbar`` per interior node) is not the paper's
ASAP energy (eqs. (1)-(3)). The checks, on a rod of :data:`L` = 0.8 m,
:data:`N` = 40 nodes, :data:`EI` = 1 N m^2, :data:`EA` = 1e4 N:

1. :func:`against_elastic`: equilibria of MuJoCo's rod against
   :class:`asap.ElasticRod` at the same stiffness, rest and grippers, for both
   gripper set-ups (:func:`position_motions`, :func:`pose_motions`), each
   motion walked in :data:`INCREMENTS` increments; the target is 1 mm at
   0.8 m;
2. :func:`curved_rest`: a curved rest (:func:`asap.arc_rod`) stays where it is
   held, and moved rigidly by two pose grippers it stays the moved rest;
3. :func:`end_moment`: two pose grippers placed on the discrete circular arc
   (:func:`polygon_arc`) impose a pure end moment, whose equilibrium is that arc;
4. :func:`settling_precision`: distance to MuJoCo's own tightly settled
   equilibrium and to ElasticRod's, against the settle tolerance;
5. :func:`unstable_raises`: an unstable simulation becomes :class:`asap.PlantError`;
6. :func:`settle_cost`: wall time per warm-started settle of a control-like
   sequence (a measurement, not a check).

Sizes of the defaults: 3 + 4 motions of 10 increments (70 settles of each
plant), 2 turnings of 3 rigid motions, 3 end moments of 10 increments, 5
tolerances over the 4 pose motions (plus the reference at 1e-11 m), one
unstable settle, 2 x 300 timed settles of each plant. All of it takes about 2 s (measured
on a 2-core machine busy with other work), so a book chapter can run it live.
Everything is deterministic (the only random numbers, the imperfection of
the straight rest, are seeded by :data:`SEED`) except the wall times of
:func:`settle_cost`.

This module imports MuJoCo only when a function builds a MuJoCo rod, so
importing it needs no MuJoCo (``pip install asap[mujoco]`` to run it).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from asap._checks import as_array, as_count, as_finite_number, as_points, as_positive
from asap.geometry import arc_rod, imperfect_rest, straight_rod
from asap.plants import ElasticRod, PlantError
from asap.rig import Rig

__all__ = [
    "EA",
    "EI",
    "INCREMENTS",
    "PHIS",
    "POSE_MOTIONS",
    "POSITION_GOALS",
    "REFERENCE_TOL",
    "RIGID_MOTIONS",
    "SEED",
    "SETTLE_DT",
    "SETTLE_STEPS",
    "TOL",
    "TOLS",
    "TURNINGS",
    "UNSTABLE_EI",
    "Agreement",
    "CurvedRest",
    "EndMoment",
    "Instability",
    "L",
    "Motion",
    "N",
    "Precision",
    "SettleCost",
    "against_elastic",
    "curved_rest",
    "end_moment",
    "polygon_arc",
    "pose_motions",
    "pose_sequence",
    "position_motions",
    "position_sequence",
    "settle_cost",
    "settling_precision",
    "unstable_raises",
]

N, L, EI, EA = 40, 0.8, 1.0, 1e4
"""Nodes, length [m], bending stiffness [N m^2] and stretching stiffness [N] of the rod."""
TOL = 1e-6
"""Settle tolerance of MuJoCo's rod [m] (``asap.plants.MujocoRod``'s default): a settle
ends when no node moved more than this in one step."""
INCREMENTS = 10
"""Equal increments each motion is walked in (each one settled, warm-started from the last)."""
SEED = 3
"""Seed of :func:`asap.imperfect_rest` for the straight rest of the position grippers."""
POSITION_GOALS = (
    ((0.0, 0.1), (0.65, -0.1)),
    ((0.1, 0.05), (0.7, 0.1)),
    ((0.0, 0.0), (0.6, 0.3)),
)
"""Final positions [m] of the two end nodes held by position grippers (the set-up of law (11)),
one pair per motion; all bring the ends closer than the rod's length, so the rod buckles."""
POSE_MOTIONS = ((0.0, 0.1, 0.3), (-0.1, 0.2, 1.0), (-0.3, 0.3, 2.0), (0.0, -0.2, -1.0))
"""Final displacements ``(dx [m], dy [m], dbeta [rad])`` of the pose gripper's state from rest,
the rod clamped at nodes 0, 1 (the set-up of law (13)), one per motion."""
TURNINGS = (1.0, 3.0)
"""Total turnings [rad] of the curved rests (:func:`asap.arc_rod`) of :func:`curved_rest`."""
RIGID_MOTIONS = ((0.3, (0.1, -0.05)), (1.5, (-0.2, 0.3)), (-2.5, (0.0, 0.4)))
"""Rigid motions ``(angle [rad], (dx [m], dy [m]))`` of a curved rest: rotation about the
origin, then translation."""
PHIS = (1.0, 2.0, 4.0)
"""Total turnings [rad] of the arcs of :func:`end_moment` (curvature ``Phi / L``)."""
TOLS = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8)
"""Settle tolerances [m] of :func:`settling_precision`."""
REFERENCE_TOL = 1e-11
"""Settle tolerance [m] of MuJoCo's own reference equilibrium in :func:`settling_precision`."""
UNSTABLE_EI = 1e30
"""Bending stiffness [N m^2] that makes MuJoCo's simulation unstable at the first step."""
SETTLE_STEPS = 300
"""Control-like steps of each sequence of :func:`settle_cost`."""
SETTLE_DT = 0.05
"""Time step [s] of the control-like sequences (the grippers move at about 0.1 m/s)."""


def _mujoco_rod() -> Any:
    """The class ``asap.plants.MujocoRod`` (imports MuJoCo)."""
    from asap.plants.mujoco_rod import MujocoRod

    return MujocoRod


def _nodes(n: object) -> int:
    return as_count(n, "n", minimum=5)


def _rigid(q: NDArray[np.float64], angle: float, shift: ArrayLike) -> NDArray[np.float64]:
    c, s = np.cos(angle), np.sin(angle)
    return q @ np.array([[c, -s], [s, c]]).T + np.asarray(shift, dtype=float)


def _distance(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    """The largest node distance between two shapes [m]."""
    return float(np.linalg.norm(a - b, axis=1).max())


def _numbers(values: object, name: str) -> tuple[float, ...]:
    """A non-empty sequence of finite numbers as a tuple of floats."""
    try:
        items = [] if isinstance(values, (str, bytes)) else list(values)
    except TypeError:
        items = []
    if not items:
        raise ValueError(f"{name} must be a non-empty sequence of numbers, got {values!r}")
    return tuple(as_finite_number(v, f"{name}[{i}]") for i, v in enumerate(items))


# ------------------------------------------------------------------------ the motions


@dataclass(frozen=True)
class Motion:
    """One motion of the grippers: the rest, the rig and the constrained positions of each increment.

    ``positions`` holds one ``(len(rig.constrained), 2)`` array per increment, in the
    rig's constrained order, the last one the motion's goal.
    """

    rest: NDArray[np.float64]
    rig: Rig
    positions: tuple[NDArray[np.float64], ...]


def position_motions(
    n: int = N,
    increments: int = INCREMENTS,
    goals: Sequence[ArrayLike] = POSITION_GOALS,
) -> list[Motion]:
    """Motions of two position grippers at the end nodes (the set-up of law (11)); not a paper equation.

    The rest is :func:`asap.imperfect_rest` (1e-6 m, seed :data:`SEED`) of the
    straight rod of :data:`L`, so that a rod pushed end to end buckles to a side
    its imperfection picks, not round-off. Each motion moves the ends on straight
    lines from their rest positions to a goal in ``increments`` equal steps.

    Parameters
    ----------
    n : int, optional
        Number of nodes, at least 5.
    increments : int, optional
        Equal steps of each motion, at least 1.
    goals : sequence of array_like, optional
        Final ``(2, 2)`` end positions [m] per motion (:data:`POSITION_GOALS`).

    Returns
    -------
    list of Motion
        One per goal.

    Raises
    ------
    ValueError
        If ``n`` or ``increments`` is not an integer in range, or a goal is not two
        finite 2D points.
    """
    n = _nodes(n)
    increments = as_count(increments, "increments", minimum=1)
    rest = imperfect_rest(straight_rod(n, L), 1e-6, seed=SEED)
    rig = Rig.both_ends(n)
    ends = rest[[0, -1]]
    out = []
    for i, goal in enumerate(goals):
        g = as_points(goal, f"goals[{i}]", n=2)
        steps = np.linspace(1.0 / increments, 1.0, increments)
        out.append(Motion(rest, rig, tuple(ends + s * (g - ends) for s in steps)))
    if not out:
        raise ValueError("goals is empty: give at least one pair of end positions")
    return out


def pose_motions(
    n: int = N,
    increments: int = INCREMENTS,
    moves: Sequence[ArrayLike] = POSE_MOTIONS,
) -> list[Motion]:
    """Motions of a pose gripper at one end, the other end clamped (the set-up of law (13)).

    The rod is straight at rest, clamped at nodes 0, 1 (:meth:`asap.Rig.clamped`);
    the pose gripper's state ``[x, y, beta]`` moves from rest by ``s * move`` for
    ``s`` in ``increments`` equal steps up to 1. Not a paper equation (the gripper
    pose is that of Sect. III-A, eq. (12)'s variables).

    Parameters
    ----------
    n : int, optional
        Number of nodes, at least 5.
    increments : int, optional
        Equal steps of each motion, at least 1.
    moves : sequence of array_like, optional
        Final displacements ``(dx, dy, dbeta)`` of the gripper's state per motion
        (:data:`POSE_MOTIONS`).

    Returns
    -------
    list of Motion
        One per move.

    Raises
    ------
    ValueError
        If ``n`` or ``increments`` is not an integer in range, or a move is not three
        finite numbers.
    """
    n = _nodes(n)
    increments = as_count(increments, "increments", minimum=1)
    rest = straight_rod(n, L)
    rig = Rig.clamped(n)
    st0 = rig.state(rest)
    out = []
    for i, move in enumerate(moves):
        d = as_array(move, f"moves[{i}]")
        if d.shape != (3,):
            raise ValueError(f"moves[{i}] must be (dx, dy, dbeta), got {move!r}")
        steps = np.linspace(1.0 / increments, 1.0, increments)
        out.append(Motion(rest, rig, tuple(rig.positions(st0 + s * d, rest) for s in steps)))
    if not out:
        raise ValueError("moves is empty: give at least one (dx, dy, dbeta)")
    return out


def polygon_arc(phi: float, n: int = N, length: float = L) -> NDArray[np.float64]:
    """The discrete circular arc: a regular polygon of ``n - 1`` sides ``length / (n - 1)`` turning ``phi``.

    It starts at the origin along +x and turns by ``phi / (n - 2)`` at each of the
    ``n - 2`` interior nodes, so every edge keeps its rest length and every
    interior node has the same turning angle: the equilibrium of a discrete
    elastic rod under a pure end moment (curvature ``phi / length``). Not a paper
    equation.

    Parameters
    ----------
    phi : float
        Total turning [rad] from the first to the last edge.
    n : int, optional
        Number of nodes, at least 5.
    length : float, optional
        Length [m] of the polygon, positive.

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` node positions.

    Raises
    ------
    ValueError
        If ``phi`` is not finite, ``n`` not an integer of at least 5 or ``length``
        not positive.
    """
    phi = as_finite_number(phi, "phi")
    n = _nodes(n)
    length = as_positive(length, "length")
    l = length / (n - 1)
    ang = phi / (n - 2) * np.arange(n - 1)
    return np.vstack([[0.0, 0.0], np.cumsum(l * np.c_[np.cos(ang), np.sin(ang)], axis=0)])


# ------------------------------------------------------------------ 1. against ElasticRod


@dataclass(frozen=True)
class Agreement:
    """MuJoCo's equilibria against ElasticRod's for one gripper set-up.

    ``largest`` is the largest node distance [m] over every equilibrium of every
    motion, ``median`` the median over the equilibria of each one's largest node
    distance [m]; ``mean_steps`` MuJoCo's mean steps per settle.
    """

    law: str
    equilibria: int
    largest: float
    median: float
    mean_steps: float


def against_elastic(
    n: int = N,
    increments: int = INCREMENTS,
    *,
    position_goals: Sequence[ArrayLike] = POSITION_GOALS,
    pose_moves: Sequence[ArrayLike] = POSE_MOTIONS,
    tol: float = TOL,
) -> dict[str, Agreement]:
    """Equilibria of MuJoCo's rod against :class:`asap.ElasticRod` at the same EI, EA, rest and grippers.

    For each gripper set-up, both plants settle every increment of every motion
    (:func:`position_motions`, :func:`pose_motions`), each warm-started from its
    previous shape, one fresh pair of plants per motion. Both minimise the same
    elastic energy (not the paper's ASAP energy, eqs. (1)-(3)); they differ in
    MuJoCo's bending discretisation (``2 tan(phi / 2)`` for a turning ``phi``)
    and in how tightly each settles.

    Parameters
    ----------
    n : int, optional
        Number of nodes, at least 5.
    increments : int, optional
        Equal steps of each motion, at least 1.
    position_goals : sequence of array_like, optional
        End positions of the position grippers (:data:`POSITION_GOALS`).
    pose_moves : sequence of array_like, optional
        Pose gripper displacements (:data:`POSE_MOTIONS`).
    tol : float, optional
        MuJoCo's settle tolerance [m].

    Returns
    -------
    dict of str to Agreement
        ``"position"`` (law (11)'s grippers) and ``"pose"`` (law (13)'s).

    Raises
    ------
    ValueError
        If an argument is out of range (the message names it).
    asap.PlantError
        If a plant fails to settle.
    """
    tol = as_positive(tol, "tol")
    mujoco_rod = _mujoco_rod()
    out = {}
    for key, law, motions in (
        ("position", "law (11)", position_motions(n, increments, position_goals)),
        ("pose", "law (13)", pose_motions(n, increments, pose_moves)),
    ):
        dist, steps = [], []
        for m in motions:
            mj = mujoco_rod(m.rest, m.rig, EI=EI, EA=EA, tol=tol)
            el = ElasticRod(m.rest, m.rig, EI=EI, EA=EA)
            for p in m.positions:
                q = mj.equilibrium(p)
                steps.append(mj.steps)
                dist.append(_distance(q, el.equilibrium(p)))
        out[key] = Agreement(
            law=law,
            equilibria=len(dist),
            largest=float(np.max(dist)),
            median=float(np.median(dist)),
            mean_steps=float(np.mean(steps)),
        )
    return out


# ------------------------------------------------------------------------ 2. curved rest


@dataclass(frozen=True)
class CurvedRest:
    """A curved rest held at rest and moved rigidly.

    ``held``: the largest node distance [m] from the rest of the rod held at its two
    end nodes where they are at rest; ``moved``: the largest node distance [m] from
    the moved rest, over the rigid motions, of the rod held by two pose grippers;
    ``shapes``: MuJoCo's equilibrium of each rigid motion.
    """

    turning: float
    held: float
    moved: float
    shapes: tuple[NDArray[np.float64], ...]


def curved_rest(
    n: int = N,
    turnings: Sequence[float] = TURNINGS,
    motions: Sequence[tuple[float, ArrayLike]] = RIGID_MOTIONS,
    *,
    tol: float = TOL,
) -> list[CurvedRest]:
    """A curved rest stays stress free: held at rest, and moved rigidly by two pose grippers.

    The rest is :func:`asap.arc_rod` of :data:`L` turning ``turning``. Held by
    position grippers at its ends at their rest positions, it must not move;
    held by pose grippers at (0, 1) and (n-2, n-1) moved by a rigid motion
    (rotation about the origin by ``angle``, then translation by ``shift``;
    each from a reset rod), its equilibrium is the rest moved the same way:
    a rigid motion stores no elastic energy. Not a paper equation. A settle
    stops on a step below ``tol``, so the distances are a few ``tol`` at most
    (compare :func:`settling_precision`).

    Parameters
    ----------
    n : int, optional
        Number of nodes, at least 5.
    turnings : sequence of float, optional
        Total turnings [rad] of the rests (:data:`TURNINGS`).
    motions : sequence, optional
        Rigid motions, pairs ``(angle, (dx, dy))`` (:data:`RIGID_MOTIONS`).
    tol : float, optional
        MuJoCo's settle tolerance [m].

    Returns
    -------
    list of CurvedRest
        One per turning.

    Raises
    ------
    ValueError
        If an argument is out of range (the message names it).
    """
    n = _nodes(n)
    turnings = _numbers(turnings, "turnings")
    tol = as_positive(tol, "tol")
    if isinstance(motions, (str, bytes)) or not isinstance(motions, Sequence) or not motions:
        raise ValueError(
            f"motions must be a non-empty sequence of (angle, (dx, dy)), got {motions!r}"
        )
    checked = []
    for i, motion in enumerate(motions):
        try:
            angle, shift = motion
        except (TypeError, ValueError) as exc:
            raise ValueError(f"motions[{i}] must be (angle, (dx, dy)), got {motion!r}") from exc
        checked.append(
            (
                as_finite_number(angle, f"motions[{i}] angle"),
                as_points(shift, f"motions[{i}] shift", n=1)[0],
            )
        )
    mujoco_rod = _mujoco_rod()
    out = []
    for turning in turnings:
        rest = arc_rod(n, L, turning)
        held = mujoco_rod(rest, Rig.both_ends(n), EI=EI, EA=EA, tol=tol)
        held_dist = _distance(held.equilibrium(rest[[0, -1]]), rest)
        rig = Rig.pose_ends(n)
        rod = mujoco_rod(rest, rig, EI=EI, EA=EA, tol=tol)
        shapes, worst = [], 0.0
        for angle, shift in checked:
            moved = _rigid(rest, angle, shift)
            rod.reset()
            q = rod.equilibrium(moved[list(rig.constrained)])
            shapes.append(q)
            worst = max(worst, _distance(q, moved))
        out.append(CurvedRest(turning, held_dist, worst, tuple(shapes)))
    return out


# ------------------------------------------------------------------------ 3. end moment


@dataclass(frozen=True)
class EndMoment:
    """A pure end moment: the largest node distance [m] of each plant's equilibrium from the arc.

    ``shape`` is MuJoCo's equilibrium (the arc's is :func:`polygon_arc`).
    """

    phi: float
    mujoco: float
    elastic: float
    shape: NDArray[np.float64]


def end_moment(
    n: int = N,
    phis: Sequence[float] = PHIS,
    increments: int = INCREMENTS,
    *,
    tol: float = TOL,
) -> list[EndMoment]:
    """A pure end moment gives a circular arc (the discrete one, :func:`polygon_arc`).

    The rod is straight at rest; pose grippers at (0, 1) and (n-2, n-1) are placed
    where the polygon arc turning ``s * phi`` puts them, for ``s`` in ``increments``
    equal steps up to 1 (every increment settled, warm-started). The grippers
    impose the end edges' directions and the arc's end positions: with the arc's
    uniform curvature the rod carries a pure moment and no end force, and its
    equilibrium is the arc. Checked on MuJoCo's rod and on :class:`asap.ElasticRod`.
    Not a paper equation.

    Parameters
    ----------
    n : int, optional
        Number of nodes, at least 5.
    phis : sequence of float, optional
        Total turnings [rad] (:data:`PHIS`).
    increments : int, optional
        Equal steps to each arc, at least 1.
    tol : float, optional
        MuJoCo's settle tolerance [m].

    Returns
    -------
    list of EndMoment
        One per ``phi``.

    Raises
    ------
    ValueError
        If an argument is out of range (the message names it).
    """
    n = _nodes(n)
    phis = _numbers(phis, "phis")
    increments = as_count(increments, "increments", minimum=1)
    tol = as_positive(tol, "tol")
    mujoco_rod = _mujoco_rod()
    straight = straight_rod(n, L)
    rig = Rig.pose_ends(n)
    out = []
    for phi in phis:
        rod = mujoco_rod(straight, rig, EI=EI, EA=EA, tol=tol)
        el = ElasticRod(straight, rig, EI=EI, EA=EA)
        for s in np.linspace(1.0 / increments, 1.0, increments):
            p = rig.positions(rig.state(polygon_arc(s * phi, n)), straight)
            q, qe = rod.equilibrium(p), el.equilibrium(p)
        arc = polygon_arc(phi, n)
        out.append(EndMoment(phi, _distance(q, arc), _distance(qe, arc), q))
    return out


# ------------------------------------------------------------------ 4. settling precision


@dataclass(frozen=True)
class Precision:
    """Settling precision at one tolerance ``tol`` [m].

    ``to_mujoco`` and ``to_elastic``: the largest node distance [m], over the
    motions' last equilibria, to MuJoCo's own equilibrium settled to the reference
    tolerance and to :class:`asap.ElasticRod`'s; ``mean_steps``: MuJoCo's mean
    steps per settle.
    """

    tol: float
    to_mujoco: float
    to_elastic: float
    mean_steps: float


def settling_precision(
    tols: Sequence[float] = TOLS,
    n: int = N,
    increments: int = INCREMENTS,
    *,
    reference_tol: float = REFERENCE_TOL,
    moves: Sequence[ArrayLike] = POSE_MOTIONS,
) -> list[Precision]:
    """How close a settle to ``tol`` gets to MuJoCo's own equilibrium, and to ElasticRod's.

    On the motions of :func:`pose_motions` (law (13)'s grippers), every increment
    settled and warm-started; the motion's last equilibrium is compared with the
    one of a MuJoCo rod settled to ``reference_tol`` (with up to 100000 steps) and
    with ElasticRod's Newton solution. The first distance should follow ``tol``;
    the second levels off at the two plants' discretisation difference. Not a
    paper equation.

    Parameters
    ----------
    tols : sequence of float, optional
        Settle tolerances [m] (:data:`TOLS`).
    n : int, optional
        Number of nodes, at least 5.
    increments : int, optional
        Equal steps of each motion, at least 1.
    reference_tol : float, optional
        Tolerance [m] of MuJoCo's reference equilibrium, below every ``tol``.
    moves : sequence of array_like, optional
        Pose gripper displacements (:data:`POSE_MOTIONS`).

    Returns
    -------
    list of Precision
        One per ``tol``, in the order given.

    Raises
    ------
    ValueError
        If a tolerance is not positive, ``reference_tol`` is not below every ``tol``,
        or another argument is out of range (the message names it).
    """
    tols = _numbers(tols, "tols")
    for i, t in enumerate(tols):
        as_positive(t, f"tols[{i}]")
    reference_tol = as_positive(reference_tol, "reference_tol")
    if reference_tol >= min(tols):
        raise ValueError(
            f"reference_tol = {reference_tol:g} m must be below every tol (the smallest is "
            f"{min(tols):g} m): the reference is the tightly settled equilibrium"
        )
    motions = pose_motions(n, increments, moves)
    mujoco_rod = _mujoco_rod()
    refs, elastic = [], []
    for m in motions:
        tight = mujoco_rod(m.rest, m.rig, EI=EI, EA=EA, tol=reference_tol, max_steps=100000)
        el = ElasticRod(m.rest, m.rig, EI=EI, EA=EA)
        for p in m.positions:
            ref, qe = tight.equilibrium(p), el.equilibrium(p)
        refs.append(ref)
        elastic.append(qe)
    out = []
    for tol in tols:
        own, other, steps = 0.0, 0.0, []
        for m, ref, qe in zip(motions, refs, elastic, strict=True):
            rod = mujoco_rod(m.rest, m.rig, EI=EI, EA=EA, tol=tol, max_steps=100000)
            for p in m.positions:
                q = rod.equilibrium(p)
                steps.append(rod.steps)
            own = max(own, _distance(q, ref))
            other = max(other, _distance(q, qe))
        out.append(Precision(tol, own, other, float(np.mean(steps))))
    return out


# ------------------------------------------------------------------------- 5. instability


@dataclass(frozen=True)
class Instability:
    """Whether an unstable settle raised :class:`asap.PlantError`, its message, and MuJoCo's warnings."""

    raised: bool
    message: str
    warnings: tuple[str, ...]


def unstable_raises(EI: float = UNSTABLE_EI, n: int = 20) -> Instability:
    """An unstable MuJoCo simulation becomes :class:`asap.PlantError` instead of a silent reset.

    A rod of :data:`L`, clamped at nodes 0, 1, with a bending stiffness so large
    that MuJoCo's first step is non-finite, is asked to settle its pose gripper
    moved by ``(0.05, 0.1, 0.5)``. MuJoCo would warn and reset the state to the rest
    shape; ``asap.plants.MujocoRod`` raises. While it runs, MuJoCo's warnings
    are collected (``mujoco.set_mju_user_warning``) instead of printed and appended
    to ``MUJOCO_LOG.TXT``; the previous handler is restored. Not a paper equation.

    Parameters
    ----------
    EI : float, optional
        Bending stiffness [N m^2] (:data:`UNSTABLE_EI`).
    n : int, optional
        Number of nodes, at least 5.

    Returns
    -------
    Instability
        ``raised`` is True if the settle raised :class:`asap.PlantError`.

    Raises
    ------
    ValueError
        If ``EI`` is not positive or ``n`` not an integer of at least 5.
    """
    EI = as_positive(EI, "EI")
    n = _nodes(n)
    mujoco_rod = _mujoco_rod()
    import mujoco

    rest = straight_rod(n, L)
    rig = Rig.clamped(n)
    rod = mujoco_rod(rest, rig, EI=EI, EA=EA)
    p = rig.positions(rig.state(rest) + np.array([0.05, 0.1, 0.5]), rest)
    warnings: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(warnings.append)
    try:
        rod.equilibrium(p)
    except PlantError as exc:
        return Instability(True, str(exc), tuple(warnings))
    finally:
        mujoco.set_mju_user_warning(previous)
    return Instability(False, "", tuple(warnings))


# ---------------------------------------------------------------------------- 6. cost


def position_sequence(
    rest: ArrayLike, steps: int = SETTLE_STEPS, dt: float = SETTLE_DT
) -> list[NDArray[np.float64]]:
    """Control-like end positions of two position grippers: approach (the rod buckles), then wander.

    For the first 5 s the right end approaches the left by 0.25 m; afterwards both
    ends wander sinusoidally, at about 0.1 m/s. Not a paper equation.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape; its end nodes are the starting positions.
    steps : int, optional
        Number of control steps, at least 1.
    dt : float, optional
        Control time step [s].

    Returns
    -------
    list of numpy.ndarray
        One ``(2, 2)`` array of end positions per step.

    Raises
    ------
    ValueError
        If ``rest`` is not an array of 2D points, ``steps`` not a positive integer or
        ``dt`` not positive.
    """
    rest = as_points(rest, "rest", min_nodes=3)
    steps = as_count(steps, "steps", minimum=1)
    dt = as_positive(dt, "dt")
    ends = rest[[0, -1]]
    out = []
    for tk in dt * np.arange(1, steps + 1):
        a = min(tk, 5.0) / 5.0
        w = max(tk - 5.0, 0.0)
        left = ends[0] + [0.02 * np.sin(0.8 * w), 0.05 * np.sin(0.5 * w)]
        right = ends[1] + [-0.25 * a + 0.03 * np.sin(0.6 * w), 0.08 * np.sin(0.4 * w)]
        out.append(np.array([left, right]))
    return out


def pose_sequence(
    rest: ArrayLike, rig: Rig, steps: int = SETTLE_STEPS, dt: float = SETTLE_DT
) -> list[NDArray[np.float64]]:
    """Control-like constrained positions of a pose gripper: approach the clamp, then move and turn.

    For the first 3 s the gripper approaches the clamp by 0.15 m; throughout it moves
    and turns sinusoidally (about 0.1 m/s, 0.4 rad/s). Not a paper equation.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    rig : Rig
        A rig with one pose gripper (e.g. :meth:`asap.Rig.clamped`).
    steps : int, optional
        Number of control steps, at least 1.
    dt : float, optional
        Control time step [s].

    Returns
    -------
    list of numpy.ndarray
        The constrained positions (``rig.constrained`` order) per step.

    Raises
    ------
    ValueError
        If an argument is out of range (the message names it).
    """
    rest = as_points(rest, "rest", min_nodes=3)
    if not isinstance(rig, Rig) or rig.n_grippers != 1 or rig.gripper_dof != 3:
        raise ValueError(f"rig must be an asap.Rig with one pose gripper, got {rig!r}")
    steps = as_count(steps, "steps", minimum=1)
    dt = as_positive(dt, "dt")
    st0 = rig.state(rest)
    out = []
    for tk in dt * np.arange(1, steps + 1):
        a = min(tk, 3.0) / 3.0
        d = [-0.15 * a - 0.05 * np.sin(0.3 * tk), 0.2 * np.sin(0.4 * tk), 1.2 * np.sin(0.35 * tk)]
        out.append(rig.positions(st0 + np.array(d), rest))
    return out


@dataclass(frozen=True)
class SettleCost:
    """Wall time per warm-started settle of a control-like sequence (a measurement).

    ``median_ms`` and ``mean_ms``: MuJoCo's rod [ms]; ``elastic_median_ms``:
    :class:`asap.ElasticRod` on the same sequence [ms]; ``mean_steps`` and
    ``max_steps``: MuJoCo's steps per settle.
    """

    law: str
    settles: int
    median_ms: float
    mean_ms: float
    elastic_median_ms: float
    mean_steps: float
    max_steps: int


def settle_cost(steps: int = SETTLE_STEPS, n: int = N) -> dict[str, SettleCost]:
    """Median wall time per settle of a control-like sequence, warm-started; to print, never to assert.

    Both gripper set-ups follow a sequence of ``steps`` small gripper motions
    (:func:`position_sequence` on the imperfect straight rest of
    :func:`position_motions`, :func:`pose_sequence` on the clamped straight rod),
    each settle warm-started from the previous shape, timed with
    ``time.perf_counter``, on MuJoCo's rod and on ElasticRod. Not a paper
    equation.

    Parameters
    ----------
    steps : int, optional
        Settles per sequence, at least 1.
    n : int, optional
        Number of nodes, at least 5.

    Returns
    -------
    dict of str to SettleCost
        ``"position"`` (law (11)'s grippers) and ``"pose"`` (law (13)'s).

    Raises
    ------
    ValueError
        If ``steps`` or ``n`` is not an integer in range.
    """
    steps = as_count(steps, "steps", minimum=1)
    n = _nodes(n)
    mujoco_rod = _mujoco_rod()
    position_rest = imperfect_rest(straight_rod(n, L), 1e-6, seed=SEED)
    both = Rig.both_ends(n)
    straight = straight_rod(n, L)
    clamped = Rig.clamped(n)
    out = {}
    for key, law, rest, rig, seq in (
        ("position", "law (11)", position_rest, both, position_sequence(position_rest, steps)),
        ("pose", "law (13)", straight, clamped, pose_sequence(straight, clamped, steps)),
    ):
        mj = mujoco_rod(rest, rig, EI=EI, EA=EA)
        el = ElasticRod(rest, rig, EI=EI, EA=EA)
        t_mj, t_el, counts = [], [], []
        for p in seq:
            t0 = time.perf_counter()
            mj.equilibrium(p)
            t_mj.append(time.perf_counter() - t0)
            counts.append(mj.steps)
            t0 = time.perf_counter()
            el.equilibrium(p)
            t_el.append(time.perf_counter() - t0)
        out[key] = SettleCost(
            law=law,
            settles=len(seq),
            median_ms=1e3 * float(np.median(t_mj)),
            mean_ms=1e3 * float(np.mean(t_mj)),
            elastic_median_ms=1e3 * float(np.median(t_el)),
            mean_steps=float(np.mean(counts)),
            max_steps=int(max(counts)),
        )
    return out
