"""Reconstructing a set-up from Table I: least-squares fits of the clamp, the gripper and the servoed points."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
from scipy.optimize import least_squares

from asap.geometry import wrap_angle
from asap.plants import ARAPRod

from .data import N_NODES, Experiment
from .setup import Geometry, bending, feature_error, features

__all__ = [
    "ANGLE_SCALE",
    "BENDING_WEIGHT",
    "MARGIN",
    "POSITION_SCALE",
    "STRETCH_SCALE",
    "candidate_servoed",
    "fit",
    "fit_candidate",
    "fit_points",
    "is_robust",
    "mismatch",
    "rigid_guess",
    "search",
    "search_initial_first",
    "straight_guess",
]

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
            raise ValueError(
                f"free indices go up to {self.x_all.size - 1} (9 numbers, then one per servoed point)"
            )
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
            servoed=self.geo.servoed
            if not np.any(self.free >= 9)
            else tuple(float(a) for a in v[9:]),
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
                if (
                    np.abs(mismatch(exp, replace(geo, **{field: tuple(v)}), which) - ref).max()
                    > jump * step
                ):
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
    exp: Experiment,
    length: float,
    anchored_end: str,
    servoed,
    target_weight: float = 1.0,
    max_nfev: int = 60,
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
            log(
                f"{length} {anchored_end} {sv} cost {best[0]:.4g}"
                + ("" if robust else " (on a branch jump: dropped)")
            )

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
            g, _ = fit(
                exp,
                replace(g0, target_grip=start),
                which=("target",),
                free=(6, 7, 8),
                max_nfev=max_nfev,
            )
            g, r = fit(exp, g, target_weight=target_weight, max_nfev=max_nfev)
            robust = is_robust(exp, g)
            if robust:
                out.append((0.5 * float(r @ r), g, r))
            if log is not None:
                log(
                    f"both {g.servoed} cost {0.5 * float(r @ r):.4g}"
                    + ("" if robust else " (on a branch jump: dropped)")
                )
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
        raise ValueError(
            "only position features can lie between nodes (a pose is measured at two adjacent nodes)"
        )
    free = np.arange(9 + exp.n_points)
    g, _ = fit(exp, geo, free=free, target_weight=target_weight, max_nfev=max_nfev)
    g, _ = fit(exp, g, which=("target",), free=(6, 7, 8), max_nfev=max_nfev)
    return g, _joint_residuals(exp, g, target_weight)


def _joint_residuals(exp: Experiment, geo: Geometry, target_weight: float) -> np.ndarray:
    ev = _Evaluator(exp, geo, ("initial", "target"), np.arange(9), target_weight)
    return ev.fun(ev.x_all[ev.free])
