"""Table I of the paper (Sect. V-B) as data, the set-ups reconstructed for it, and their replay.

The paper reports, for seven experiments with a UR10 holding an elastic rod,
the initial and target state of the controlled points (Table I): the pose
``[x, y, beta]`` of one point in experiments 1-3, the positions of two
(4, 5) or three (6, 7) points in experiments 4-7. It does not say where the
other end of the rod is held, where the gripper grasps it, nor which nodes
are servoed. This module

* keeps Table I exactly as printed (:data:`TABLE1`);
* describes a set-up (:class:`Geometry`): a straight rod of ``n = 50`` nodes
  whose end pair is anchored (clamped at a base point with a base angle),
  a gripper holding the other end pair with its orientation (law (13)), and
  the servoed node indices;
* reconstructs such a set-up from the table (:func:`fit`, :func:`search`,
  :func:`search_initial_first`, :func:`fit_points`): the quasi-static ARAP
  equilibrium of the rod must show Table I's initial values, and a gripper
  pose should exist whose equilibrium shows the target values; the servoed
  points are nodes, or for experiments 6 and 7 points between nodes;
* stores the set-ups found (:data:`GEOMETRIES`) and replays each experiment
  in closed loop, ARAP plant and ASAP controller (:func:`replay`).

Node indices are 0-based (the paper counts from 1).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from ..control import ShapeController
from ..jacobian import gripped_nodes_from_pose, point_pose, points_at, rod_points, wrap_angle
from ..model import arap_energy, straight_rod
from ..rods import ARAPRod
from ..simulate import Record, simulate

#: Number of nodes the paper uses for every object (Sect. V-B).
N_NODES = 50

#: The three objects of Sect. V-B and their lengths [m].
RODS = {"plastic rod": 0.87, "foam rod": 0.87, "small foam rod": 0.26}


@dataclass(frozen=True)
class Experiment:
    """One row group of Table I.

    ``feature`` is ``"pose"`` (experiments 1-3: ``[x, y, beta]`` of one point,
    m, m, rad) or ``"position"`` (experiments 4-7: ``[x, y]`` of each point, m).
    ``initial`` and ``target`` hold one row per controlled point, as printed.
    """

    number: int
    feature: str
    initial: tuple[tuple[float, ...], ...]
    target: tuple[tuple[float, ...], ...]

    @property
    def n_points(self) -> int:
        return len(self.initial)

    @property
    def initial_array(self) -> np.ndarray:
        return np.array(self.initial, dtype=float)

    @property
    def target_array(self) -> np.ndarray:
        return np.array(self.target, dtype=float)

    @property
    def target_vector(self) -> np.ndarray:
        """The target as the controller takes it: ``[x, y, beta]`` or the stacked positions."""
        return self.target_array.ravel()


#: Table I of the paper, "State of the controlled points in the performed experiments",
#: exactly as printed: initial pose / target pose (m, m, rad) for 1-3, initial /
#: target positions (m, m) of each point for 4-7.
TABLE1: tuple[Experiment, ...] = (
    Experiment(1, "pose", ((0.086, 0.650, 1.609),), ((0.296, 0.502, 1.915),)),
    Experiment(2, "pose", ((-0.027, 0.266, 1.467),), ((-0.146, 0.198, 1.258),)),
    Experiment(3, "pose", ((0.019, 0.678, 1.571),), ((-0.283, 0.551, 1.144),)),
    Experiment(4, "position", ((0.047, 0.601), (0.072, 0.772)), ((0.096, 0.505), (0.226, 0.619))),
    Experiment(5, "position", ((0.037, 0.564), (0.072, 0.735)), ((-0.345, 0.425), (-0.273, 0.584))),
    Experiment(
        6,
        "position",
        ((-0.065, 0.529), (-0.044, 0.640), (-0.012, 0.753)),
        ((0.040, 0.519), (0.101, 0.614), (0.177, 0.715)),
    ),
    Experiment(
        7,
        "position",
        ((-0.044, 0.529), (-0.024, 0.659), (-0.006, 0.787)),
        ((-0.232, 0.470), (-0.234, 0.601), (-0.204, 0.719)),
    ),
)


def experiment(number: int) -> Experiment:
    """The Table I entry of experiment ``number`` (1-7)."""
    for e in TABLE1:
        if e.number == number:
            return e
    raise ValueError(f"Table I has experiments 1-7, got {number!r}")


# --------------------------------------------------------------------------
# a set-up: rod, anchor, gripper, servoed nodes
# --------------------------------------------------------------------------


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
    def constrained(self) -> list[int]:
        """Plant constraint order: the anchored pair, then the gripped pair."""
        return [*self.anchored, *self.gripper]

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
        return np.vstack([self.anchor_positions(), gripped_nodes_from_pose(g, self.segment)])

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
                raise ValueError("a pose feature is measured at two adjacent nodes: servoed must be integers")
            nodes, W = rod_points(self.servoed, self.n)
            servoed, weights = nodes, W
        else:
            servoed, weights = [int(round(float(a))) for a in self.servoed], None
        return ShapeController(
            self.rest,
            servoed,
            grippers=[self.gripper],
            anchored=list(self.anchored),
            gain=gain,
            feature=feature,
            weights=weights,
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


# --------------------------------------------------------------------------
# reconstruction
# --------------------------------------------------------------------------

#: Scales of the fit: 1 mm in position, 0.01 rad in angle, 0.2 % in rod length.
POSITION_SCALE, ANGLE_SCALE, STRETCH_SCALE = 1e-3, 1e-2, 2e-3
#: Weight of the bending prior (per rad of equivalent bending, in units of the scales above).
BENDING_WEIGHT = 0.1


def _scales(exp: Experiment) -> np.ndarray:
    if exp.feature == "pose":
        return np.array([POSITION_SCALE, POSITION_SCALE, ANGLE_SCALE])
    return np.full(2 * exp.n_points, POSITION_SCALE)


def _residual(plant: ARAPRod, geo: Geometry, exp: Experiment, table: np.ndarray) -> np.ndarray:
    """Scaled mismatch of the plant's shape with ``table``, its stretch and its bending."""
    q = plant.shape
    r = (features(q, geo.servoed, exp.feature) - table).ravel()
    if exp.feature == "pose":
        r[2] = wrap_angle(r[2])
    return np.concatenate(
        [
            r / _scales(exp),
            [(plant.length() / geo.length - 1.0) / STRETCH_SCALE],
            [BENDING_WEIGHT * bending(q, geo.length, geo.n, energy=plant.energy())],
        ]
    )


def straight_guess(exp: Experiment, length: float, anchored_end: str, servoed) -> Geometry:
    """A straight rod laid along Table I's initial points, the servoed nodes placed by arc length.

    The rod runs along the initial tangent (pose) or the line from the first
    to the last point, node indices growing upwards; ``anchored_end="first"``
    puts the anchor below the points, ``"last"`` above them. The starting
    point of :func:`fit`.
    """
    n = N_NODES
    seg = length / (n - 1)
    p = exp.initial_array
    if exp.feature == "pose":
        ang, centre = p[0, 2], p[0, :2]
        s_idx = 0.5 * (servoed[0] + servoed[1])
    else:
        d = p[-1] - p[0]
        ang, centre = np.arctan2(d[1], d[0]), 0.5 * (p[0] + p[-1])
        s_idx = 0.5 * (servoed[0] + servoed[-1])
    u = np.array([np.cos(ang), np.sin(ang)])

    def node(k):
        return centre + (k - s_idx) * seg * u

    end, nb = (0, 1) if anchored_end == "first" else (n - 1, n - 2)
    gi, gj = (n - 2, n - 1) if anchored_end == "first" else (0, 1)
    base = node(end)
    b_ang = float(np.arctan2(*(node(nb) - base)[::-1]))
    g = 0.5 * (node(gi) + node(gj))
    grip = (float(g[0]), float(g[1]), float(ang))
    return Geometry(
        length,
        anchored_end,
        (float(base[0]), float(base[1])),
        b_ang,
        grip,
        tuple(int(k) for k in servoed),
        rigid_guess(exp, grip),
    )


def rigid_guess(exp: Experiment, grip) -> tuple[float, float, float]:
    """The gripper pose moved by the rigid motion that best carries Table I's initial
    points onto the target points (the pose itself for experiments 1-3; a least-squares
    rotation and translation, Procrustes, for 4-7): a starting guess for ``target_grip``."""
    a, b = exp.initial_array, exp.target_array
    if exp.feature == "pose":
        rot = float(wrap_angle(b[0, 2] - a[0, 2]))
        ca, cb = a[0, :2], b[0, :2]
    else:
        ca, cb = a.mean(axis=0), b.mean(axis=0)
        h = (a - ca).T @ (b - cb)
        rot = float(np.arctan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1]))
    c, s_ = np.cos(rot), np.sin(rot)
    p = np.array([[c, -s_], [s_, c]]) @ (np.asarray(grip[:2], dtype=float) - ca) + cb
    return (float(p[0]), float(p[1]), float(grip[2] + rot))


class _Evaluator:
    """Residuals of a set-up against Table I's initial and target values, and their Jacobian.

    Each residual evaluation solves the equilibria from the rest shape
    (:meth:`Geometry.shape`), so it does not depend on the history of the
    search; the finite-difference Jacobian warm-starts from those shapes.
    """

    def __init__(self, exp: Experiment, geo: Geometry, which, free, target_weight: float):
        self.exp, self.geo = exp, geo
        self.which = tuple(which)
        self.plants = {w: geo.plant() for w in self.which}
        self.tables = {"initial": exp.initial_array, "target": exp.target_array}
        self.weights = {"initial": 1.0, "target": float(target_weight)}
        self.free = np.arange(9) if free is None else np.asarray(free)
        self.x_all = self.pack(geo)
        if self.free.size and self.free.max() >= self.x_all.size:
            raise ValueError(f"free indices go up to {self.x_all.size - 1} (9 numbers, then one per servoed point)")
        self._key, self._shapes = None, {}

    @staticmethod
    def pack(geo: Geometry) -> np.ndarray:
        tg = geo.grip if geo.target_grip is None else geo.target_grip
        return np.array([*geo.base, geo.base_angle, *geo.grip, *tg, *geo.servoed], dtype=float)

    def unpack(self, x) -> Geometry:
        v = self.x_all.copy()
        v[self.free] = x
        return replace(
            self.geo,
            base=(float(v[0]), float(v[1])),
            base_angle=float(v[2]),
            grip=tuple(float(a) for a in v[3:6]),
            target_grip=tuple(float(a) for a in v[6:9]),
            servoed=self.geo.servoed if not np.any(self.free >= 9) else tuple(float(a) for a in v[9:]),
        )

    def _eval(self, g: Geometry, warm: bool) -> np.ndarray:
        out = []
        for w in self.which:
            pl = self.plants[w]
            if warm:
                pl.shape = self._shapes[w].copy()
            else:
                pl.reset()
            pl.equilibrium(g.constrained_positions(g.grip if w == "initial" else g.target_grip))
            out.append(self.weights[w] * _residual(pl, g, self.exp, self.tables[w]))
        return np.concatenate(out)

    def fun(self, x) -> np.ndarray:
        r = self._eval(self.unpack(x), warm=False)
        self._key = np.array(x, dtype=float)
        self._shapes = {w: self.plants[w].shape.copy() for w in self.which}
        return r

    def jac(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self._key is None or not np.array_equal(self._key, x):
            self.fun(x)
        f0 = self._eval(self.unpack(x), warm=True)
        steps = np.r_[[1e-5, 1e-5, 1e-4] * 3, [1e-4] * (self.x_all.size - 9)][self.free]
        J = np.empty((f0.size, x.size))
        for k in range(x.size):
            xk = x.copy()
            xk[k] += steps[k]
            J[:, k] = (self._eval(self.unpack(xk), warm=True) - f0) / steps[k]
        return J


def fit(
    exp: Experiment,
    geo: Geometry,
    which=("initial", "target"),
    free=None,
    target_weight: float = 1.0,
    max_nfev: int = 100,
):
    """Fit the unknown numbers of a set-up to Table I (rod length, anchored end and servoed nodes fixed).

    ``scipy.optimize.least_squares`` over the anchor (``base``,
    ``base_angle``), the initial gripper pose ``grip`` and the target gripper
    pose ``target_grip`` (or the subset of these nine numbers listed in
    ``free``, indices into that order; indices 9, 10, ... free the servoed
    points' positions along the rod, fractional node indices kept within
    the :data:`MARGIN` of the held pairs). For each state in ``which`` the
    residuals are: the feature mismatch with Table I scaled by 1 mm and
    0.01 rad, the stretch of the rod scaled by 0.2 %, and a weak prior
    (weight :data:`BENDING_WEIGHT` per rad of :func:`bending`) towards the
    least bent rod, which picks one set-up when the table leaves a family of
    them. The target state's residuals are multiplied by ``target_weight``.
    With ``which=("target",)`` and ``free=(6, 7, 8)`` this is the closest
    equilibrium to the target for a given anchor.

    Returns ``(geometry, residuals)``; the residuals are ordered per state
    as ``[feature mismatch..., stretch, bending]`` (weighted).
    """
    ev = _Evaluator(exp, geo, which, free, target_weight)
    x0 = ev.x_all[ev.free]
    scale = np.r_[[0.01, 0.01, 0.1] * 3, [1.0] * (ev.x_all.size - 9)][ev.free]
    lo = np.r_[[-np.inf] * 9, [1.0 + MARGIN] * (ev.x_all.size - 9)][ev.free]
    hi = np.r_[[np.inf] * 9, [geo.n - 2.0 - MARGIN] * (ev.x_all.size - 9)][ev.free]
    x0 = np.clip(x0, lo, hi)
    sol = least_squares(ev.fun, x0, jac=ev.jac, x_scale=scale, bounds=(lo, hi), max_nfev=max_nfev)
    return ev.unpack(sol.x), ev.fun(sol.x)


def mismatch(exp: Experiment, geo: Geometry, which: str = "initial") -> np.ndarray:
    """Per point, the distance (m) and, for a pose, the angle difference (rad) between the
    equilibrium of ``geo`` (solved from rest) and Table I's ``which`` values."""
    grip = geo.grip if which == "initial" else geo.target_grip
    table = exp.initial_array if which == "initial" else exp.target_array
    return feature_error(features(geo.shape(grip), geo.servoed, exp.feature), table, exp.feature)


def is_robust(exp: Experiment, geo: Geometry, step: float = 1e-3, jump: float = 20.0) -> bool:
    """True if the set-up's initial and target mismatches change by less than ``jump * step``
    (m or rad) when any of the six gripper-pose numbers moves by ``step``: the fit does not
    sit where the equilibrium solved from rest jumps to another branch (a smooth change is
    of the order of the step; a jump moves the points by centimetres)."""
    for which, field in (("initial", "grip"), ("target", "target_grip")):
        ref = mismatch(exp, geo, which)
        for k in range(3):
            for sgn in (-1.0, 1.0):
                v = list(getattr(geo, field))
                v[k] += sgn * step
                if np.abs(mismatch(exp, replace(geo, **{field: tuple(v)}), which) - ref).max() > jump * step:
                    return False
    return True


#: Servoed nodes stay at least this many segments away from the held pairs (10 % of the rod):
#: the controlled points lie along the rod, not in the gripper or the clamp.
MARGIN = 5


def candidate_servoed(
    exp: Experiment,
    length: float,
    stride: int = 1,
    n: int = N_NODES,
    margin: int = MARGIN,
    slack: float = 1.3,
    states=("initial", "target"),
    short: float = 1.005,
):
    """Servoed-node index tuples to try for ``exp`` on a rod of ``length``.

    Nodes 0, 1, n-2, n-1 are held (anchor and gripper); servoed nodes lie at
    least ``margin`` segments from them, in ``1 + margin .. n - 2 - margin``.
    A pose feature uses a pair ``(i, i+1)``. For positions the index gaps
    must let the rod span Table I's distances between consecutive points
    in the listed ``states``: ``gap * segment * short >= distance`` (a nearly
    inextensible rod: ``short = 1.005`` allows 0.5 % stretch), and at most
    ``slack`` times the distance (the points are nearly in line). The first
    index runs in steps of ``stride``.
    """
    seg = length / (n - 1)
    lo_i, hi_i = 1 + margin, n - 2 - margin
    if exp.feature == "pose":
        return [(i, i + 1) for i in range(lo_i, hi_i, stride)]
    tables = {"initial": exp.initial_array, "target": exp.target_array}
    d = np.max([np.linalg.norm(np.diff(tables[w], axis=0), axis=1) for w in states], axis=0)
    gaps = [range(int(np.ceil(dk / seg / short)), int(np.floor(slack * dk / seg)) + 1) for dk in d]
    out = []
    for gs in itertools.product(*gaps):
        span = int(sum(gs))
        for i in range(lo_i, hi_i - span + 1, stride):
            out.append(tuple(int(v) for v in np.concatenate([[i], i + np.cumsum(gs)])))
    return out


def fit_candidate(
    exp: Experiment, length: float, anchored_end: str, servoed, target_weight: float = 1.0, max_nfev: int = 60
):
    """One candidate of :func:`search`: :func:`fit` from :func:`straight_guess`, twice (the
    target gripper pose starting from :func:`rigid_guess` and from the initial gripper pose).
    Returns the better ``(cost, geometry, residuals)``."""
    guess = straight_guess(exp, length, anchored_end, tuple(servoed))
    best = None
    for g0 in (guess, replace(guess, target_grip=guess.grip)):
        geo, r = fit(exp, g0, target_weight=target_weight, max_nfev=max_nfev)
        cost = 0.5 * float(r @ r)
        if best is None or cost < best[0]:
            best = (cost, geo, r)
    return best


def search(
    exp: Experiment,
    lengths=(0.87, 0.26),
    anchored_end: str = "first",
    stride: int = 3,
    refine: int = 2,
    target_weight: float = 1.0,
    max_nfev: int = 60,
    log=None,
):
    """Scan set-ups for ``exp``: rod lengths and servoed nodes (:func:`candidate_servoed`).

    Each candidate is fitted by :func:`fit_candidate` (initial and target
    together, from a straight rod, with two starts for the target gripper
    pose); the better fit is kept, unless it sits on a jump between branches of
    equilibria (:func:`is_robust`). The first index runs in steps of
    ``stride``; then the neighbours (first index within ``refine``, same
    gaps) of the best candidate are fitted too. Returns the list of
    ``(cost, geometry, residuals)`` sorted by cost (half the sum of squared
    residuals). ``log`` is an optional callable receiving one line per candidate.
    """
    results, seen = [], set()

    def run(length, sv):
        if (length, sv) in seen:
            return
        seen.add((length, sv))
        best = fit_candidate(exp, length, anchored_end, sv, target_weight, max_nfev)
        robust = is_robust(exp, best[1])
        if robust:
            results.append(best)
        if log is not None:
            log(f"{length} {anchored_end} {sv} cost {best[0]:.4g}" + ("" if robust else " (on a branch jump: dropped)"))

    for length in lengths:
        for sv in candidate_servoed(exp, length, stride):
            run(length, sv)
    results.sort(key=lambda t: t[0])
    if refine and results:
        best = results[0][1]
        allowed = set(candidate_servoed(exp, best.length, 1))
        for d in range(-refine, refine + 1):
            sv = tuple(int(v) + d for v in best.servoed)
            if sv in allowed:
                run(best.length, sv)
        results.sort(key=lambda t: t[0])
    return results


def search_initial_first(
    exp: Experiment,
    length: float = 0.87,
    anchored_end: str = "first",
    stride: int = 2,
    starts: int = 3,
    keep: float = 0.05,
    target_weight: float = 0.3,
    seed: int = 0,
    max_nfev: int = 60,
    log=None,
):
    """The search for experiments whose initial values no node-based set-up reproduces (6 and 7).

    1. Candidates: :func:`candidate_servoed` from the initial distances only,
       gaps down to 7 % shorter than the distance (the fit may compress a
       gap by bending elsewhere; a stretched gap shows up in the stretch
       residual).
    2. Each candidate is fitted on the initial state alone (:func:`fit`,
       ``which=("initial",)``) from :func:`straight_guess` and from
       ``starts - 1`` guesses with base and gripper angles perturbed
       (normal, 0.6 rad; ``numpy.random.default_rng(seed)``).
    3. The fits within ``keep`` (relative) of the best initial cost are
       refitted on both states with ``target_weight``, the target gripper
       pose first alone, from :func:`rigid_guess` and from the initial
       gripper pose (both refits are kept).
    4. Refits that sit on a jump between two branches of equilibria are
       dropped (:func:`is_robust`): a least-squares fit can end exactly where
       the equilibrium solved from rest switches branch.

    Returns the refitted ``(cost, geometry, residuals)`` sorted by cost.
    """
    rng = np.random.default_rng(seed)
    firsts = []
    for sv in candidate_servoed(exp, length, stride, states=("initial",), short=1.07):
        for k in range(starts):
            g = straight_guess(exp, length, anchored_end, sv)
            if k:
                g = replace(
                    g,
                    base_angle=g.base_angle + rng.normal(0.0, 0.6),
                    grip=(g.grip[0], g.grip[1], g.grip[2] + rng.normal(0.0, 0.6)),
                )
            g, r = fit(exp, g, which=("initial",), max_nfev=max_nfev)
            firsts.append((0.5 * float(r @ r), g))
            if log is not None:
                log(f"initial {sv} start {k} cost {firsts[-1][0]:.4g}")
    firsts.sort(key=lambda t: t[0])
    best = firsts[0][0]
    out = []
    for c, g0 in firsts:
        if c > (1.0 + keep) * best:
            break
        for start in (rigid_guess(exp, g0.grip), g0.grip):
            g, _ = fit(exp, replace(g0, target_grip=start), which=("target",), free=(6, 7, 8), max_nfev=max_nfev)
            g, r = fit(exp, g, target_weight=target_weight, max_nfev=max_nfev)
            robust = is_robust(exp, g)
            if robust:
                out.append((0.5 * float(r @ r), g, r))
            if log is not None:
                log(f"both {g.servoed} cost {0.5 * float(r @ r):.4g}" + ("" if robust else " (on a branch jump: dropped)"))
    out.sort(key=lambda t: t[0])
    return out


def fit_points(
    exp: Experiment, geo: Geometry, target_weight: float = 0.3, max_nfev: int = 100
) -> tuple[Geometry, np.ndarray]:
    """Refit a set-up with the servoed points free to lie between nodes (positions only).

    The markers of the real experiments are wherever they were stuck on the
    rod; the model measures a point through its two closest nodes
    (:func:`asap.rod_points`). Starting from ``geo`` (e.g. the best node-based
    fit of :func:`search_initial_first`), :func:`fit` runs over all nine
    numbers of the set-up and the points' fractional node indices, on both
    states, the target's residuals weighted by ``target_weight``; then the
    target gripper pose alone is refitted (the closest equilibrium to the
    target for the set-up found). Returns ``(geometry, residuals)`` of the
    joint fit's cost function at the result.
    """
    if exp.feature != "position":
        raise ValueError("only position features can lie between nodes (a pose is measured at two adjacent nodes)")
    free = np.arange(9 + exp.n_points)
    g, _ = fit(exp, geo, free=free, target_weight=target_weight, max_nfev=max_nfev)
    g, _ = fit(exp, g, which=("target",), free=(6, 7, 8), max_nfev=max_nfev)
    return g, _joint_residuals(exp, g, target_weight)


def _joint_residuals(exp: Experiment, geo: Geometry, target_weight: float) -> np.ndarray:
    ev = _Evaluator(exp, geo, ("initial", "target"), np.arange(9), target_weight)
    return ev.fun(ev.x_all[ev.free])


# --------------------------------------------------------------------------
# replay
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class ReplaySettings:
    """Closed-loop settings of the replay: gain k_p of law (13), time step [s], step budget,
    stopping tolerance on ``||e||``, the robot's speed limits (linear m/s, angular rad/s;
    :func:`asap.simulate` scales the whole command, keeping its direction), and the
    largest stretch of the rod the robot may cause (``max_strain`` of :func:`asap.simulate`:
    a force-limited robot holding a nearly inextensible rod)."""

    gain: float = 1.0
    dt: float = 0.05
    steps: int = 600
    tol: float = 1e-4
    max_speed: float | None = 0.05
    max_rate: float | None = 0.2
    max_strain: float | None = 0.005


SETTINGS = ReplaySettings()


def replay(number: int, geometry: Geometry | None = None, settings: ReplaySettings = SETTINGS) -> Record:
    """Replay experiment ``number`` in simulation: law (13) with the ASAP Jacobian drives the ARAP rod.

    The rod starts in the equilibrium of the set-up (:data:`GEOMETRIES`, or
    ``geometry``) and the controller servoes Table I's target: the pose of
    the point between the two servoed nodes (experiments 1-3) or the
    positions of the servoed nodes (4-7). The controller knows only the
    rest shape, the servoed positions and the gripper pose.
    """
    exp = experiment(number)
    geo = GEOMETRIES[number] if geometry is None else geometry
    ctrl = geo.controller(exp.feature, settings.gain)
    plant = geo.plant()
    q0 = geo.shape(plant=plant)
    return simulate(
        ctrl,
        plant,
        exp.target_vector,
        dt=settings.dt,
        steps=settings.steps,
        tol=settings.tol,
        max_speed=settings.max_speed,
        max_rate=settings.max_rate,
        max_strain=settings.max_strain,
        initial=q0,
    )


def arap_jacobian(geo: Geometry, exp: Experiment, shape, grip, h: float = 1e-6) -> np.ndarray:
    """The true Jacobian of the features with respect to the gripper pose on the ARAP rod,
    by central differences around ``shape`` (warm-started there), ``(n_features, 3)``."""
    plant = geo.plant()
    grip = np.asarray(grip, dtype=float).reshape(3)
    cols = []
    for k in range(3):
        out = []
        for sgn in (1.0, -1.0):
            g = grip.copy()
            g[k] += sgn * h
            plant.shape = np.array(shape, dtype=float)
            q = plant.equilibrium(geo.constrained_positions(g))
            out.append(features(q, geo.servoed, exp.feature).ravel())
        d = (out[0] - out[1]) / (2 * h)
        if exp.feature == "pose":
            d[2] = wrap_angle(out[0][2] - out[1][2]) / (2 * h)
        cols.append(d)
    return np.column_stack(cols)


def closest_equilibrium(geo: Geometry, exp: Experiment, shape, grip, max_nfev: int = 100):
    """The gripper pose minimising ``||e||`` on the ARAP rod near a given state (the least-squares optimum).

    ``scipy.optimize.least_squares`` over the gripper pose, every equilibrium
    warm-started from ``shape`` (so it stays on that branch); the residual is
    the error vector of the controller (eq. (10), or the pose error).
    Returns ``(grip, e)``.
    """
    plant = geo.plant()
    tgt = exp.target_array

    def fun(g):
        plant.shape = np.array(shape, dtype=float)
        q = plant.equilibrium(geo.constrained_positions(g))
        r = (features(q, geo.servoed, exp.feature) - tgt).ravel()
        if exp.feature == "pose":
            r[2] = wrap_angle(r[2])
        return r

    sol = least_squares(fun, np.asarray(grip, dtype=float), x_scale=np.array([0.01, 0.01, 0.1]), max_nfev=max_nfev)
    return sol.x, fun(sol.x)


def range_split(controller: ShapeController, shape, grip, target) -> tuple[np.ndarray, np.ndarray]:
    """Split the error ``e`` at a state into ``P e`` and ``(I - P) e`` with ``P = J J^+``,
    J the ASAP Jacobian law (13) inverts there. Law (13) stops moving the gripper exactly
    when ``P e = 0``: what remains lies outside ``range(J)``."""
    q = np.asarray(shape, dtype=float)
    qs = q[list(controller.servoed)]
    e = controller.error(qs, target)
    J = controller.jacobian(np.atleast_2d(np.asarray(grip, dtype=float)), qs)
    Pe = J @ (np.linalg.pinv(J) @ e)
    return Pe, e - Pe


# --------------------------------------------------------------------------
# the set-ups found
# --------------------------------------------------------------------------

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
    6: Geometry(0.87, "first", base=(-0.006626, 0.22403), base_angle=2.157667,
                grip=(0.076183, 1.053358, 1.365885), servoed=(18, 24, 31),
                target_grip=(0.427231, 0.872542, -0.140534)),
    7: Geometry(0.87, "first", base=(-0.012271, 0.107834), base_angle=2.142574,
                grip=(0.002333, 0.955866, 1.622388), servoed=(24, 32, 39),
                target_grip=(-0.165677, 0.889335, 1.493128)),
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
    1: Geometry(0.87, "first", base=(-0.112783, -0.024115), base_angle=0.613869,
                grip=(0.08338, 0.774255, 1.564561), servoed=(41, 42),
                target_grip=(0.233365, 0.608567, 2.270938)),
    2: Geometry(0.87, "first", base=(0.176101, -0.436438), base_angle=2.316024,
                grip=(-0.011788, 0.371412, 1.389729), servoed=(42, 43),
                target_grip=(-0.098583, 0.292919, 0.959388)),
    3: Geometry(0.87, "first", base=(0.067683, -0.060599), base_angle=2.129915,
                grip=(0.012227, 0.784229, 1.70666), servoed=(42, 43),
                target_grip=(-0.219979, 0.635856, 0.725212)),
    4: Geometry(0.87, "first", base=(-0.11514, 0.118217), base_angle=2.284654,
                grip=(0.010178, 0.867532, 2.419175), servoed=(32, 42),
                target_grip=(0.234643, 0.731946, 1.815835)),
    5: Geometry(0.87, "first", base=(0.016089, 0.116265), base_angle=2.651911,
                grip=(-0.02419, 0.865388, 2.697711), servoed=(29, 39),
                target_grip=(-0.157136, 0.706421, 0.855756)),
    6: Geometry(0.87, "first", base=(-0.011714, 0.260603), base_angle=2.077765,
                grip=(0.006441, 1.098814, 1.87574), servoed=(15.678416, 22.046912, 28.704388),
                target_grip=(0.444223, 0.78484, -1.542615)),
    7: Geometry(0.87, "first", base=(-0.004877, 0.109653), base_angle=2.041566,
                grip=(0.000241, 0.958903, 1.632983), servoed=(24.124849, 31.534188, 38.780259),
                target_grip=(-0.160407, 0.889747, 1.468921)),
}

#: How closely the stored set-ups reproduce Table I's initial values: (position [m],
#: angle [rad]) per point, the chapter's claim for every experiment.
INITIAL_TOLERANCE: dict[int, tuple[float, float]] = {k: (2e-3, 0.02) for k in range(1, 8)}

