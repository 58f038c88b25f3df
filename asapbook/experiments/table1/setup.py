"""A set-up for a Table I experiment (rod, clamp, gripper, servoed points) and the stored ones."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from asap.control import ShapeController
from asap.geometry import (
    point_pose,
    points_at,
    rod_points,
    straight_rod,
    wrap_angle,
)
from asap.model import arap_energy
from asap.plants import ARAPRod
from asap.rig import Rig

from .data import N_NODES

__all__ = [
    "GEOMETRIES",
    "INITIAL_TOLERANCE",
    "NODE_FITS",
    "Geometry",
    "bending",
    "feature_error",
    "features",
]


@dataclass(frozen=True)
class Geometry:
    """A set-up for one experiment.

    ``anchored_end="first"``: nodes (0, 1) are clamped, node 0 at ``base`` and
    node 1 one segment away along ``base_angle``; the gripper holds
    ``(n-2, n-1)``. ``"last"``: nodes (n-1, n-2) are clamped the same way
    and the gripper holds (0, 1). ``grip`` is the initial gripper pose
    ``[x, y, beta]`` (centre of its two nodes, ``beta = atan2`` from the lower
    to the higher node index, as in Sect. III-A); ``target_grip`` a gripper
    pose whose equilibrium is closest to the target (the proof that the
    target is reachable, or the best the rod can do). ``servoed`` are the
    node indices: a pair ``(i, i+1)`` for a pose feature; for positions they
    may be fractional, a point between its two closest nodes (a marker
    anywhere along the rod, :func:`asap.rod_points`).
    """

    length: float
    anchored_end: str
    base: tuple[float, float]
    base_angle: float
    grip: tuple[float, float, float]
    servoed: tuple[int, ...]
    target_grip: tuple[float, float, float] | None = None
    n: int = N_NODES

    def __post_init__(self) -> None:
        if self.anchored_end not in ("first", "last"):
            raise ValueError(f"anchored_end must be 'first' or 'last', got {self.anchored_end!r}")

    @property
    def segment(self) -> float:
        """Rest length of one segment, ``length / (n - 1)``."""
        return self.length / (self.n - 1)

    @property
    def anchored(self) -> tuple[int, int]:
        """The clamped pair: the end node first, then its neighbour."""
        n = self.n
        return (0, 1) if self.anchored_end == "first" else (n - 1, n - 2)

    @property
    def gripper(self) -> tuple[int, int]:
        """The pair the gripper holds, ``(i, i+1)``."""
        n = self.n
        return (n - 2, n - 1) if self.anchored_end == "first" else (0, 1)

    @property
    def rig(self) -> Rig:
        """The grasp: the clamped pair anchored, one pose gripper (law (13))."""
        return Rig(grippers=(self.gripper,), anchored=self.anchored)

    @property
    def constrained(self) -> list[int]:
        """Plant constraint order (the rig's): the gripped pair, then the anchored pair."""
        return list(self.rig.constrained)

    @property
    def rest(self) -> np.ndarray:
        """The straight rest shape (its placement does not matter: ASAP and ARAP are
        invariant to moving the rest shape rigidly)."""
        return straight_rod(self.n, self.length, angle=np.pi / 2)

    def anchor_positions(self) -> np.ndarray:
        """``(2, 2)`` positions of the clamped pair: the base point and one segment along the base angle."""
        b = np.asarray(self.base, dtype=float)
        u = np.array([np.cos(self.base_angle), np.sin(self.base_angle)])
        return np.vstack([b, b + self.segment * u])

    def constrained_positions(self, grip=None) -> np.ndarray:
        """``(4, 2)`` positions of :attr:`constrained` with the gripper at ``grip`` (default: initial)."""
        g = np.asarray(self.grip if grip is None else grip, dtype=float)
        return self.rig.place(g[None], self.anchor_positions(), [self.segment])

    def plant(self, **kwargs) -> ARAPRod:
        """A fresh ARAP plant (at its rest shape) with this set-up's constraints."""
        return ARAPRod(self.rest, self.constrained, **kwargs)

    def shape(self, grip=None, plant: ARAPRod | None = None) -> np.ndarray:
        """ARAP equilibrium with the gripper at ``grip``, solved from the rest shape.

        The solve starts from the linear ASAP response (the plant's predictor)
        and so picks the equilibrium branch the ASAP model points to.
        """
        pl = self.plant() if plant is None else plant
        pl.reset()
        return pl.equilibrium(self.constrained_positions(grip))

    @property
    def between_nodes(self) -> bool:
        """True if a servoed point lies between two nodes (a fractional index)."""
        return any(float(a) != int(round(float(a))) for a in self.servoed)

    def controller(self, feature: str, gain=1.0) -> ShapeController:
        """The ASAP shape controller of law (13) for this set-up (points between nodes
        through ``weights``, :func:`asap.rod_points`)."""
        if self.between_nodes:
            if feature != "position":
                raise ValueError(
                    "a pose feature is measured at two adjacent nodes: servoed must be integers"
                )
            nodes, W = rod_points(self.servoed, self.n)
            servoed, weights = nodes, W
        else:
            servoed, weights = [int(round(float(a))) for a in self.servoed], None
        return ShapeController(
            self.rest, servoed, self.rig, gain=gain, feature=feature, weights=weights
        )


def features(shape, servoed, feature: str) -> np.ndarray:
    """What Table I reports, measured on ``shape``: rows ``[x, y, beta]`` (pose) or ``[x, y]``
    (positions; a fractional index is a point between its two closest nodes)."""
    q = np.asarray(shape, dtype=float)
    s = list(servoed)
    if feature == "pose":
        return point_pose(q[s[0]], q[s[1]])[None, :]
    if feature == "position":
        return points_at(q, s)
    raise ValueError(f"feature must be 'pose' or 'position', got {feature!r}")


def feature_error(measured, table, feature: str) -> np.ndarray:
    """Per point: the position error (eq. 17) and, for a pose, ``|error_beta|`` (wrapped)."""
    m, t = np.asarray(measured, dtype=float), np.asarray(table, dtype=float)
    pos = np.hypot(*(m[:, :2] - t[:, :2]).T)
    if feature == "pose":
        return np.concatenate([pos, np.abs(wrap_angle(m[:, 2] - t[:, 2]))])
    return pos


_ARC_ENERGY: dict[tuple[float, int], float] = {}


def bending(shape, length: float, n: int = N_NODES, energy: float | None = None) -> float:
    """Equivalent bending angle [rad] of ``shape``: ``sqrt(E / E_1)``.

    ``E`` is the ARAP energy of the shape (eq. (1) with rotations; pass it as
    ``energy`` if known) and ``E_1`` that of the same rod bent uniformly by
    1 rad. E grows as the square of the turning angle, so a uniform arc
    turning by Θ gives exactly Θ.
    """
    key = (float(length), int(n))
    if key not in _ARC_ENERGY:
        phi = np.linspace(0.0, 1.0, n)
        arc = length * np.column_stack([np.sin(phi), 1.0 - np.cos(phi)])
        _ARC_ENERGY[key] = arap_energy(arc, straight_rod(n, length))
    E = arap_energy(shape, straight_rod(n, length)) if energy is None else energy
    return float(np.sqrt(max(E, 0.0) / _ARC_ENERGY[key]))


#: The node-based fits of experiments 6 and 7 that :func:`fit_points` starts from (servoed
#: points on nodes; they miss Table I's initial values by 4.4 and 5.3 mm, because the points
#: must then be 17.8 mm apart along the rod or a multiple of that). Experiment 6: the best
#: candidate of :func:`search_initial_first` (default arguments), numbers rounded to 1e-6.
#: Experiment 7: that search's best, servoed (14, 22, 29), has cost 87 and an initial rod
#: stretched by 0.8 %, and refitted by :func:`fit_points` its target lands where two
#: mirror-image equilibria exchange (:func:`is_robust` fails); the set-up below, servoed
#: (24, 32, 39), cost 34, unstretched, came from an earlier pass of the same stages (the
#: target pose fitted alone from the initial one, the joint fit, then the target pose refitted
#: alone) and cannot be regenerated by one call.
NODE_FITS: dict[int, Geometry] = {
    6: Geometry(
        0.87,
        "first",
        base=(-0.006626, 0.22403),
        base_angle=2.157667,
        grip=(0.076183, 1.053358, 1.365885),
        servoed=(18, 24, 31),
        target_grip=(0.427231, 0.872542, -0.140534),
    ),
    7: Geometry(
        0.87,
        "first",
        base=(-0.012271, 0.107834),
        base_angle=2.142574,
        grip=(0.002333, 0.955866, 1.622388),
        servoed=(24, 32, 39),
        target_grip=(-0.165677, 0.889335, 1.493128),
    ),
}

#: The reconstructed set-up of each experiment (see the chapter "Table I replayed"):
#: the 0.87 m rod, the clamp below the controlled points (``anchored_end="first"``),
#: numbers rounded to 1e-6 (m, rad; fractional node indices). Experiments 1-5: the best
#: candidate of :func:`search` (default arguments), servoed points on nodes. Experiments 6-7:
#: :func:`fit_points` (default arguments) from :data:`NODE_FITS`, the three points between
#: nodes. The local fits of experiments 6 and 7 often end where two mirror-symmetric
#: equilibria exchange (gripper parallel to the clamp), which :func:`is_robust` detects; the
#: stored ones pass it.
GEOMETRIES: dict[int, Geometry] = {
    1: Geometry(
        0.87,
        "first",
        base=(-0.112783, -0.024115),
        base_angle=0.613869,
        grip=(0.08338, 0.774255, 1.564561),
        servoed=(41, 42),
        target_grip=(0.233365, 0.608567, 2.270938),
    ),
    2: Geometry(
        0.87,
        "first",
        base=(0.176101, -0.436438),
        base_angle=2.316024,
        grip=(-0.011788, 0.371412, 1.389729),
        servoed=(42, 43),
        target_grip=(-0.098583, 0.292919, 0.959388),
    ),
    3: Geometry(
        0.87,
        "first",
        base=(0.067683, -0.060599),
        base_angle=2.129915,
        grip=(0.012227, 0.784229, 1.70666),
        servoed=(42, 43),
        target_grip=(-0.219979, 0.635856, 0.725212),
    ),
    4: Geometry(
        0.87,
        "first",
        base=(-0.11514, 0.118217),
        base_angle=2.284654,
        grip=(0.010178, 0.867532, 2.419175),
        servoed=(32, 42),
        target_grip=(0.234643, 0.731946, 1.815835),
    ),
    5: Geometry(
        0.87,
        "first",
        base=(0.016089, 0.116265),
        base_angle=2.651911,
        grip=(-0.02419, 0.865388, 2.697711),
        servoed=(29, 39),
        target_grip=(-0.157136, 0.706421, 0.855756),
    ),
    6: Geometry(
        0.87,
        "first",
        base=(-0.011714, 0.260603),
        base_angle=2.077765,
        grip=(0.006441, 1.098814, 1.87574),
        servoed=(15.678416, 22.046912, 28.704388),
        target_grip=(0.444223, 0.78484, -1.542615),
    ),
    7: Geometry(
        0.87,
        "first",
        base=(-0.004877, 0.109653),
        base_angle=2.041566,
        grip=(0.000241, 0.958903, 1.632983),
        servoed=(24.124849, 31.534188, 38.780259),
        target_grip=(-0.160407, 0.889747, 1.468921),
    ),
}

#: How closely the stored set-ups reproduce Table I's initial values: (position [m],
#: angle [rad]) per point, the chapter's claim for every experiment.
INITIAL_TOLERANCE: dict[int, tuple[float, float]] = {k: (2e-3, 0.02) for k in range(1, 8)}
