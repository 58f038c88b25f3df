"""Where to grip: choosing a grasp offline, with the prediction of :func:`asap.predict`.

The paper names it as future work: "exploring the use of our formulation to
find suitable grasping points for a given shape control task". Given only the
rest shape, the servoed nodes and their targets, :func:`choose_grasp` scores
every candidate grasp offline and returns the best. It never simulates the rod
the robot will hold: every model it runs is a **model rod** built from the rest
shape and nominal parameters (:class:`asap.ModelRod`, by default a nearly
inextensible elastic rod).

1. the ASAP model (eqs. (1)-(3)): its equilibrium is linear in the held
   positions, so the least gripper motion from rest that puts the servoed nodes
   nearest their targets is one least-squares solve (law (11)): a starting guess (for a
   straight rod and two position grippers every grasp reaches the same
   similarities of the rest shape, so this alone cannot rank grasps);
2. the model rod: the gripper state that reaches the targets on it (Gauss–Newton
   from the ASAP answer), and the smallest real part of the convergence rates of
   the offline law along the straight gripper path from rest to that state
   (:func:`asap.validity.path_report`).

The score is that worst rate; a grasp whose model cannot reach the targets, or
reaches them only by straining an edge by more than ``max_strain``, scores minus
infinity. Positive rates are a local, force-free statement, so the best few
grasps are finally **predicted** (:func:`asap.predict`: the offline law run in
closed loop on the model rod with the robot's limits), and the grasp predicted
to arrive soonest wins.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_choice, as_count, as_flag, as_nodes, as_points, as_positive, as_rest
from .control import ShapeController
from .geometry import edge_strain
from .jacobian import servo_jacobian
from .loop import LoopSettings
from .model import ASAPModel
from .plants import PlantError
from .prediction import PREDICT_LOOP, ModelRod, Prediction, predict, toward_targets
from .rig import Rig
from .validity import path_report, plant_jacobian

__all__ = [
    "MAX_CANDIDATES",
    "MAX_STRAIN",
    "REACH_TOL",
    "GraspScore",
    "choose_grasp",
    "predict_grasps",
    "score_grasps",
]

#: Targets farther than this [m] from what a grasp's model reaches make it unusable (a tenth of
#: the success tolerance: a grasp that only nearly reaches them leaves the loop stalled at millimetres).
REACH_TOL = 1e-4
#: A grasp whose model reaches the targets only by straining an edge by more than this is unusable
#: by default (the loops of this package limit the rod's strain to 2 %).
MAX_STRAIN = 0.02
#: Most candidate grasps :func:`choose_grasp` scores by default (its coarse candidates and
#: the neighbours of the best ones together): each costs a few solves of the model rod, so
#: a search beyond it is refused up front, with the count, rather than left to run for hours.
MAX_CANDIDATES = 500


@dataclass(frozen=True)
class GraspScore:
    """How good one candidate grasp is for a task (see :func:`score_grasps`).

    ``score`` is the worst convergence rate along the path (minus infinity if
    unreachable), ``residual`` the distance [m] the model rod leaves between the
    servoed nodes and their targets, ``asap_residual`` the ASAP model's, ``strain``
    the largest edge strain of the model rod's shape at the targets
    (:func:`asap.geometry.edge_strain`; infinity if it was not reached).
    """

    rig: Rig
    score: float
    residual: float
    asap_residual: float
    strain: float = float("inf")


def _candidates(
    n: int, servoed: list[int], kind: str, count: int, anchored: tuple[int, ...], stride: int
):
    taken = set(servoed) | set(anchored)
    if kind == "position":
        nodes = [i for i in range(0, n, stride) if i not in taken]
        if n - 1 not in nodes and n - 1 not in taken:
            nodes.append(n - 1)
        for combo in itertools.combinations(nodes, count):
            yield Rig(gripped=combo, anchored=anchored)
    else:
        pairs = [
            (i, i + 1) for i in range(0, n - 1, stride) if i not in taken and i + 1 not in taken
        ]
        if (n - 2, n - 1) not in pairs and not ({n - 2, n - 1} & taken):
            pairs.append((n - 2, n - 1))
        for combo in itertools.combinations(pairs, count):
            if len({k for p in combo for k in p}) == 2 * count:
                yield Rig(grippers=combo, anchored=anchored)


def _candidate_count(
    n: int, servoed: list[int], kind: str, count: int, anchored, stride: int, cap: int
) -> int:
    """How many grasps :func:`_candidates` yields, without building them; for pose grippers
    counted up to ``cap + 1`` at most (enough to tell whether there are more than ``cap``)."""
    taken = set(servoed) | set(anchored)
    if kind == "position":
        nodes = [i for i in range(0, n, stride) if i not in taken]
        if n - 1 not in nodes and n - 1 not in taken:
            nodes.append(n - 1)
        return math.comb(len(nodes), count)
    pairs = [(i, i + 1) for i in range(0, n - 1, stride) if i not in taken and i + 1 not in taken]
    if (n - 2, n - 1) not in pairs and not ({n - 2, n - 1} & taken):
        pairs.append((n - 2, n - 1))
    # pairs sharing a node are skipped: count the disjoint choices, no further than cap + 1
    disjoint = (
        c
        for c in itertools.combinations(pairs, count)
        if len({k for p in c for k in p}) == 2 * count
    )
    return sum(1 for _ in itertools.islice(disjoint, cap + 1))


def _asap_reach(model: ASAPModel, rig: Rig, servoed: list[int], targets: NDArray[np.float64], rest):
    """Least-squares held positions under the ASAP model (law (11)); for pose grippers the rest poses."""
    if rig.law == 13:
        state = rig.state(rest)
        J = servo_jacobian(model, list(rig.constrained), servoed)
        q = J @ rest[list(rig.constrained)].ravel()
        return state, float(np.abs(q - targets.ravel()).max())
    J = servo_jacobian(model, list(rig.constrained), servoed)
    ng = 2 * len(rig.held)
    Jg, Ja = J[:, :ng], J[:, ng:]
    anchors = rest[list(rig.anchored)].ravel()
    rhs = targets.ravel() - (Ja @ anchors if anchors.size else 0.0)
    # the least motion from rest (not the least-norm state, which shrinks the rod to a point:
    # scaling is free for ASAP)
    x0 = rig.state(rest).ravel()
    dx, *_ = np.linalg.lstsq(Jg, rhs - Jg @ x0, rcond=None)
    x = x0 + dx
    resid = Jg @ x - rhs
    return x.reshape(-1, 2), float(np.abs(resid).max())


def _model_reach(
    plant, ctrl: ShapeController, servoed: list[int], targets, start_state, iterations: int
):
    """Gauss–Newton on the model rod from ``start_state``: the state nearest the targets."""
    rig = ctrl.rig
    rest = plant.rest
    anchors = rest[list(rig.anchored)]
    lengths = ctrl.grip_lengths
    state = np.array(start_state, dtype=float)
    best = (np.inf, state)
    rest_state = rig.state(rest)
    # approach the start along the straight path (a warm start for the solver)
    for t in (0.5, 1.0):
        rig.settle(plant, (1 - t) * rest_state + t * state, anchors, lengths)
    for _ in range(iterations):
        q = rig.settle(plant, state, anchors, lengths)
        r = (q[servoed] - targets).ravel()
        err = float(np.abs(r).max())
        if err < best[0]:
            best = (err, state.copy())
        if err < 1e-9:
            break
        J = plant_jacobian(plant, ctrl, state)
        step, *_ = np.linalg.lstsq(J, -r, rcond=None)
        scale = min(1.0, 0.1 / max(float(np.abs(step).max()), 1e-300))  # at most 10 cm / 0.1 rad
        state = state + scale * step.reshape(state.shape)
    return best[1], best[0]


def _score(
    c, rig: Rig, sv: list[int], tg, model: ASAPModel, iterations: int, points: int,
    max_strain: float, rod: ModelRod,
) -> GraspScore:  # fmt: skip
    state, asap_res = _asap_reach(model, rig, sv, tg, c)
    try:
        bent = c if rig.closed else toward_targets(c, sv, tg)
        plant = rod.build(bent, rig)  # an unsettled model makes the grasp unusable
        ctrl = ShapeController(c, sv, rig)
        goal, res = _model_reach(plant, ctrl, sv, tg, state, iterations)
        if res > REACH_TOL:
            return GraspScore(rig, -np.inf, res, asap_res)
        plant.reset()
        rep = path_report(plant, ctrl, rig.state(c), goal, points=points)
        strain = edge_strain(rep.shapes[-1], c, rig.closed)
        usable = bool(rep.converged.all()) and strain <= max_strain
        return GraspScore(rig, rep.worst if usable else -np.inf, res, asap_res, strain)
    except (PlantError, ValueError, np.linalg.LinAlgError):
        return GraspScore(rig, -np.inf, np.inf, asap_res)


def score_grasps(
    rest: ArrayLike,
    servoed: Sequence[int],
    targets: ArrayLike,
    candidates: Sequence[Rig],
    *,
    iterations: int = 12,
    points: int = 21,
    max_strain: float = MAX_STRAIN,
    model: str | ModelRod = "elastic",
    _progress: Callable[[int, int], None] | None = None,
) -> list[GraspScore]:
    """Score candidate grasps for a task, offline (see the module docstring).

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    servoed : sequence of int
        The servoed nodes.
    targets : array_like
        ``(n_s, 2)`` their targets.
    candidates : sequence of Rig
        The grasps to consider.
    iterations : int, optional
        Gauss–Newton iterations on the model rod to reach the targets.
    points : int, optional
        Points of the path report.
    max_strain : float, optional
        Largest edge strain at the targets of a usable grasp (``MAX_STRAIN``).
    model : str or ModelRod, optional
        The model rod (as :func:`asap.predict`).

    Returns
    -------
    list of GraspScore
        Best first (reachable by score, then the rest by residual).
    """
    c = as_rest(rest)
    sv = as_nodes(servoed, "servoed", len(c))
    tg = as_points(targets, "targets", n=len(sv))
    iterations = as_count(iterations, "iterations", minimum=1)
    points = as_count(points, "points", minimum=2)
    max_strain = as_positive(max_strain, "max_strain")
    rod = _model_rod(model)
    if isinstance(candidates, (str, bytes, Rig)):
        raise ValueError(
            f"candidates must be a list of asap.Rig grasps, got {type(candidates).__name__}"
        )
    candidates = list(candidates)
    for k, r in enumerate(candidates):
        if not isinstance(r, Rig):
            raise ValueError(
                f"candidate {k} must be an asap.Rig (e.g. asap.Rig(gripped=(0, 19))), got "
                f"{type(r).__name__} {r!r:.60}"
            )
    models: dict[bool, ASAPModel] = {}
    out = []
    for k, rig in enumerate(candidates):
        cc = rig.check(c, servoed=sv)
        asap_model = models.setdefault(rig.closed, ASAPModel(cc, rig.closed))
        out.append(_score(cc, rig, sv, tg, asap_model, iterations, points, max_strain, rod))
        if _progress is not None:
            _progress(k + 1, len(candidates))
    out.sort(key=lambda g: (-g.score, g.residual))
    return out


def _neighbours(rig: Rig, n: int, reach: int, closed: bool) -> list[Rig]:
    out = []
    if rig.grippers:
        firsts = [p[0] for p in rig.grippers]
        for shift in itertools.product(range(-reach, reach + 1), repeat=len(firsts)):
            pairs = tuple((f + d, f + d + 1) for f, d in zip(firsts, shift))
            held = [k for p in pairs for k in p]
            if all(0 <= a and b < n for a, b in pairs) and len(set(held)) == len(held):
                out.append(Rig(grippers=pairs, anchored=rig.anchored, closed=closed))
    else:
        for shift in itertools.product(range(-reach, reach + 1), repeat=len(rig.gripped)):
            nodes = tuple(g + d for g, d in zip(rig.gripped, shift))
            if all(0 <= k < n for k in nodes) and len(set(nodes)) == len(nodes):
                out.append(Rig(gripped=nodes, anchored=rig.anchored, closed=closed))
    return out


def _model_rod(model: str | ModelRod) -> ModelRod:
    if isinstance(model, str):
        return ModelRod(model)
    if not isinstance(model, ModelRod):
        raise ValueError(
            f"model must be a plant kind or an asap.ModelRod, got {type(model).__name__}: "
            "a grasp is chosen without the rod itself"
        )
    return model


def predict_grasps(
    rest: ArrayLike,
    servoed: Sequence[int],
    targets: ArrayLike,
    rigs: Sequence[Rig],
    *,
    model: str | ModelRod = "elastic",
    settings: LoopSettings | None = None,
) -> list[tuple[Rig, Prediction]]:
    """Predict each grasp with :func:`asap.predict`, best first.

    Best: predicted to arrive, then by the prediction's score (an arrival in fewer
    steps scores more); the order of ``rigs`` breaks ties.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` nominal rest shape.
    servoed : sequence of int
        The servoed nodes.
    targets : array_like
        ``(n_s, 2)`` their targets [m].
    rigs : sequence of Rig
        The grasps.
    model : str or ModelRod, optional
        The model rod.
    settings : LoopSettings, optional
        The robot's loop (default :data:`asap.prediction.PREDICT_LOOP`).

    Returns
    -------
    list of (Rig, Prediction)
    """
    out = []
    for k, rig in enumerate(rigs):
        p = predict(rest, rig, servoed, targets, model=model, settings=settings)
        out.append((p.arrives is True, p.score, -k, rig, p))
    out.sort(key=lambda x: x[:3], reverse=True)
    return [(rig, p) for *_, rig, p in out]


def choose_grasp(
    rest: ArrayLike,
    servoed: Sequence[int],
    targets: ArrayLike,
    *,
    kind: str = "position",
    count: int = 2,
    anchored: Sequence[int] = (),
    candidates: Sequence[Rig] | None = None,
    closed: bool = False,
    stride: int = 3,
    keep: int = 5,
    max_strain: float = MAX_STRAIN,
    model: str | ModelRod = "elastic",
    settings: LoopSettings | None = PREDICT_LOOP,
    max_candidates: int = MAX_CANDIDATES,
    progress: Callable[[str, int, int], None] | None = None,
) -> Rig:
    """Choose where to grip for a shape-servoing task, offline (the paper's future work).

    Scores the candidate grasps with :func:`score_grasps` (a model rod reaches the
    targets, and the convergence rates of the offline law are evaluated along the
    path to them), first coarsely over the candidates, then in full over the best
    few and their neighbours, predicts the best ``keep`` (:func:`predict_grasps`) and
    returns the one predicted to arrive soonest. Uses only the rest shape, the
    servoed nodes and their targets: the rod the robot will hold is never run.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    servoed : sequence of int
        The servoed nodes.
    targets : array_like
        ``(n_s, 2)`` their targets [m].
    kind : {"position", "pose"}, optional
        Position grippers (law (11)) or pose grippers holding node pairs (law (13)).
    count : int, optional
        Number of grippers.
    anchored : sequence of int, optional
        Nodes anchored in every candidate.
    candidates : sequence of Rig, optional
        The grasps to choose from; default every ``count`` nodes (pairs, for pose
        grippers) at a ``stride`` of nodes, the last node included.
    closed : bool, optional
        A ring.
    stride : int, optional
        Spacing of the default candidates.
    keep : int, optional
        How many of the best coarse candidates are refined: with their neighbours
        (each node moved by up to ``stride // 2``) scored in full.
    max_strain : float, optional
        Largest edge strain at the targets of a usable grasp (``MAX_STRAIN``).
    model : str or ModelRod, optional
        The model rod every score and prediction runs on (as :func:`asap.predict`).
    settings : LoopSettings or None, optional
        The robot's loop the ``keep`` best-scored grasps are predicted with
        (:func:`predict_grasps`); ``None`` skips the prediction (the best score wins).
    max_candidates : int, optional
        The most grasps the search may score (:data:`MAX_CANDIDATES`): the default
        candidates, plus at most ``keep (2 (stride // 2) + 1) ** count`` neighbours
        of the best ones, are counted before anything is scored, and a search that
        would score more is refused with the count (fewer grippers, a larger
        ``stride`` or explicit ``candidates`` make it smaller).
    progress : callable, optional
        ``progress(stage, done, total)`` after each grasp scored (``stage`` is
        ``"coarse"`` or ``"refine"``), e.g. to show how far a long search is.

    Returns
    -------
    Rig
        The best grasp: of those whose model reaches the targets (within
        :data:`REACH_TOL`, straining no edge by more than ``max_strain``), the one
        predicted to arrive soonest (or, if none is, the best by worst rate); if no
        grasp reaches the targets, the one that comes closest.

    Raises
    ------
    ValueError
        For bad input, if the search would score more than ``max_candidates``
        grasps, or if no candidate's model settles at all.

    Notes
    -----
    The model rod reaches the targets from rest on the buckled branch the targets are
    on: for an open rod it is bent a micrometre towards their side
    (:func:`asap.prediction.toward_targets`), as :func:`asap.predict` does.

    Examples
    --------
    >>> import asap
    >>> rest = asap.straight_rod(30, 1.0)
    >>> rig = asap.Rig(gripped=(6, 24))
    >>> plant = asap.ARAPRod(rest, rig)
    >>> state = rig.state(rest) + [[0.0, 0.05], [0.0, -0.05]]
    >>> q = plant.equilibrium(rig.positions(state, rest))
    >>> chosen = asap.choose_grasp(rest, [15], q[[15]], stride=6)
    >>> chosen.law
    11
    """
    closed = as_flag(closed, "closed")
    c = as_rest(rest, closed)
    sv = as_nodes(servoed, "servoed", len(c))
    kind = as_choice(kind, "gripper kind", ("position", "pose"))
    count = as_count(count, "count", minimum=1)
    stride = as_count(stride, "stride", minimum=1)
    keep = as_count(keep, "keep", minimum=1)
    max_candidates = as_count(max_candidates, "max_candidates", minimum=1)
    if progress is not None and not callable(progress):
        raise ValueError(f"progress must be a function or None, got {type(progress).__name__}")
    as_points(targets, "targets", n=len(sv))
    max_strain = as_positive(max_strain, "max_strain")
    if settings is not None and not isinstance(settings, LoopSettings):
        raise ValueError(
            f"settings must be an asap.LoopSettings or None, got {type(settings).__name__}"
        )
    rod = _model_rod(model)
    anch = tuple(as_nodes(anchored, "anchored", len(c), allow_empty=True))
    candidates_given = candidates
    if candidates is None:
        coarse_count = _candidate_count(len(c), sv, kind, count, anch, stride, max_candidates)
        refine_bound = keep * (2 * (stride // 2) + 1) ** count if stride > 1 else 0
        if coarse_count + refine_bound > max_candidates:
            capped = kind == "pose" and coarse_count > max_candidates  # counted up to the cap
            total = (
                f"more than {max_candidates}" if capped else f"up to {coarse_count + refine_bound}"
            )
            coarse = f"more than {max_candidates}" if capped else f"{coarse_count}"
            raise ValueError(
                f"choose_grasp would score {total} grasps ({coarse} candidates of {count} {kind} "
                f"gripper(s) every {stride} node(s) of the {len(c)}, and up to {refine_bound} "
                f"neighbours of the best {keep}), more than max_candidates = {max_candidates}: "
                "each costs several solves of the model rod. Use fewer grippers, a larger stride "
                "or a smaller keep, give the candidates, or raise max_candidates"
            )
        candidates = [
            r if not closed else Rig(r.gripped, r.grippers, r.anchored, closed=True)
            for r in _candidates(len(c), sv, kind, count, anch, stride)
        ]
    else:
        if isinstance(candidates, (str, bytes, Rig)):
            raise ValueError(
                "candidates must be a list of asap.Rig grasps, got "
                f"{type(candidates).__name__}: wrap a single grasp in a list"
            )
        try:
            candidates = list(candidates)
        except TypeError as exc:
            raise ValueError(
                f"candidates must be a list of asap.Rig grasps, got {type(candidates).__name__}"
            ) from exc
        for k, r in enumerate(candidates):
            if not isinstance(r, Rig):
                raise ValueError(
                    f"candidate {k} must be an asap.Rig (e.g. asap.Rig(gripped=(0, 19))), got "
                    f"{type(r).__name__} {r!r:.60}"
                )
            if r.closed != closed:
                raise ValueError(
                    f"candidate {k} is for {'a ring' if r.closed else 'an open rod'} but "
                    f"closed={closed}: a grasp of the same rod"
                )
        if len(candidates) > max_candidates:
            raise ValueError(
                f"{len(candidates)} candidates given, more than max_candidates = "
                f"{max_candidates}: give fewer or raise max_candidates"
            )

    def usable(rs):
        out = []
        for r in rs:
            try:
                r.check(c, servoed=sv)
                out.append(r)
            except ValueError:
                continue
        return out

    cands = usable(candidates)
    if not cands:
        raise ValueError("no candidate grasp pins the rod without holding a servoed node")
    # coarse: every candidate, a short Gauss-Newton and a short path
    coarse = score_grasps(
        c, sv, targets, cands, iterations=5, points=6, max_strain=max_strain, model=rod,
        _progress=None if progress is None else (lambda i, k: progress("coarse", i, k)),
    )  # fmt: skip
    # refine: the best few and their neighbours (nodes moved by up to `stride // 2`), in full
    seen = {g.rig for g in coarse}
    pool = {g.rig for g in coarse[:keep]}
    if candidates_given is None and stride > 1:
        for g in coarse[:keep]:
            pool.update(
                usable(r for r in _neighbours(g.rig, len(c), stride // 2, closed) if r not in seen)
            )
    scores = score_grasps(
        c, sv, targets, sorted(pool, key=repr), iterations=12, points=21,
        max_strain=max_strain, model=rod,
        _progress=None if progress is None else (lambda i, k: progress("refine", i, k)),
    )  # fmt: skip
    best = scores[0]  # reachable ones by their worst rate, then the others by residual
    if not np.isfinite(best.residual):
        raise ValueError("no candidate grasp's model rod settles on the way to the targets")
    reachable = [g.rig for g in scores if np.isfinite(g.score)][:keep]
    if settings is not None and reachable:
        (rig, p), *_ = predict_grasps(c, sv, targets, reachable, model=rod, settings=settings)
        if p.arrives:
            return rig
    return best.rig
