"""Another lab's tasks: Yu et al.'s 100 planar desired shapes as benchmark tasks on the book's rods.

M. Yu, K. Lv, H. Zhong, S. Song and X. Li (IEEE Transactions on Robotics, 2023)
published 100 planar desired shapes with their code
(``env_dlo/env_2D_Data/StreamingAssets/desired_shape/2D/desired_positions.npy``;
MIT licence, copyright (c) 2022 Mingrui Yu, ``data/external/yu2023/LICENSE``),
vendored in ``data/external/yu2023/`` and read by
:func:`asapbook.datasets.yu2023.desired_shapes`. Each shape gives 10 feature
points along a rod of nominal length 0.5 m (:data:`NOMINAL_LENGTH`, the length
their README gives for the manipulated rod); features 0 and 9 sit on the two end
effectors, and the controller servoes the 8 interior ones. Their setup is the
paper's: two pose grippers at the ends, law (13).

:func:`yu_tasks` turns each shape into a :class:`~asapbook.benchmark.Task` of
the family :data:`FAMILY` on the benchmark's rod (``Settings``: ``n`` nodes,
``length``), by these rules:

* **Frame and scale.** A shape is moved by the similarity that carries Yu et
  al.'s starting pose of the left end effector (:data:`START`: the rod straight
  along +y, centred on the origin, as every vendored run starts; taken as the
  start of their control runs too, which the published files do not record)
  onto the start of the book's rest rod (node 0 at the origin, tangent +x), scaled by
  ``length / NOMINAL_LENGTH`` (``scale="nominal"``, the default): one factor for
  all 100 shapes, so Yu et al.'s whole workspace is scaled and the moves from
  the start keep their proportion to the rod. The Obi rods are shorter than
  nominal while they move (the median feature polyline is 0.79-0.93 of the
  nominal length for the vendored rods), and so are the desired shapes (their
  polylines are 0.76-0.99 of 0.5 m); a nearly inextensible rod matches that
  slack by bending between the features. ``scale="polyline"`` scales each shape
  instead so that its feature polyline is as long as the rod: the features then
  need the rod straight between them, and in every one of the 100 tasks some
  span is longer than the rest rod between its nodes; it is offered for
  comparison.
* **Nodes.** Feature ``k`` is placed at the node whose rest arc-length position
  ``i / (n - 1)`` is nearest to the feature's relative arc length along the
  desired polyline (``placement="nearest"``, halves rounded up): features 0
  and 9 at nodes 0 and ``n - 1``, the 8 interior ones (the servoed nodes)
  between, strictly increasing and off the gripped nodes.
  ``placement="feasible"`` takes, among increasing placements whose every span
  between consecutive features is no longer than the rest rod between their
  nodes (up to :data:`~asapbook.benchmark.tasks.MAX_TASK_STRAIN`), the one of
  least total mismatch (the nearest one if it is such), and the nearest
  placement where none is.
* **Grasp and rest.** Pose grippers hold ``[0, 1]`` and ``[n - 2, n - 1]`` (as the
  ``hard`` family's two pose grippers), nothing is anchored, and the rest shape
  is straight (``curvature`` 0: :meth:`~asapbook.benchmark.Task.rest` gives
  :func:`asap.imperfect_rest` of the straight rod, as for the benchmark's
  straight tasks).
* **Targets** are the 8 interior features in the rod's frame.
* **Waypoints.** Yu et al.'s shapes are not made by the book's plants, so there
  is no drive to record: ``waypoints`` holds one gripper state, a *target
  gripper state estimate*, not a drive. Each end's position is feature 0 (9),
  its angle the tangent of the quadratic through features 0-2 (9-7) at the end,
  in the direction the features are numbered, and the state is that pose's
  gripper midpoint (:func:`asapbook.datasets.yu2023.gripper_state`). On the
  vendored runs, where the end effectors' angles are recorded, this estimate
  errs by a median 0.12-0.18 rad (the chord through features 0 and 1 by
  0.19-0.30 rad).
* **Split** ``"test"``: nothing is tuned on another lab's tasks.

The targets were made by another simulator, on a rod lying on a table, not as
equilibria of the book's rods, so a task may not be reachable:
:func:`reachability` measures necessary conditions (the spans between
consecutive features against the rest rod between their nodes, the distance
between the ends, the turn of the grippers from the start).

Yu et al.'s published success rates come from another simulator (Unity with the
Obi rod plug-in), another rod and another criterion (the norm of the 8
features' stacked error below 5 cm over the last second of a 30 s run, 10 cm
once scaled to this rod, against this benchmark's 1 mm) and are not comparable
number for number with this benchmark's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from asap._checks import as_choice, as_count, as_positive
from asap.geometry import wrap_angle
from asapbook.datasets import yu2023

from .tasks import EXTERNAL_FAMILIES, MAX_TASK_STRAIN, PLANTS, SETTINGS, Settings, Task

__all__ = [
    "FAMILY",
    "NOMINAL_LENGTH",
    "PLACEMENTS",
    "SCALES",
    "START",
    "Reach",
    "end_states",
    "feature_nodes",
    "reachability",
    "reachability_summary",
    "task_features",
    "to_rod_frame",
    "yu_tasks",
]

#: The family name of the tasks made from Yu et al.'s desired shapes.
FAMILY = EXTERNAL_FAMILIES[0]
#: Nominal length [m] of the rod the desired shapes were made for (Yu et al.'s README: "The
#: manipulated DLO is with a length of 0.5m and a diameter of 1cm").
NOMINAL_LENGTH = 0.5
#: Yu et al.'s starting pose ``[x, y, beta]`` of the left end effector, for a rod of length
#: ``L``: ``(0, -L/2, pi/2)``, the rod straight along +y centred on the origin (row 0 of every
#: vendored run); given here for :data:`NOMINAL_LENGTH`.
START = (0.0, -NOMINAL_LENGTH / 2, math.pi / 2)
#: The scaling rules of :func:`to_rod_frame`.
SCALES = ("nominal", "polyline")
#: The node placements of :func:`feature_nodes`.
PLACEMENTS = ("nearest", "feasible")
#: Largest distance of a desired feature from the x-y plane [m] (the data's own check).
PLANE_TOL = yu2023.PLANE_TOL
_N = yu2023.N_FEATURES


def _as_shapes(shapes: ArrayLike | None) -> NDArray[np.float64]:
    """``(m, 10, 2)`` planar shapes in Yu et al.'s frame (the vendored ones when None)."""
    raw = yu2023.desired_shapes("2D") if shapes is None else shapes
    try:
        a = np.asarray(raw, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"shapes must be an array of numbers, got {type(raw).__name__}") from exc
    if a.ndim != 3 or a.shape[1] != _N or a.shape[2] not in (2, 3) or len(a) == 0:
        raise ValueError(
            f"shapes must be (m, {_N}, 2) or (m, {_N}, 3) feature positions [m] in Yu et al.'s "
            f"frame, m >= 1, got shape {a.shape}"
        )
    if not np.all(np.isfinite(a)):
        i = int(np.argwhere(~np.isfinite(a))[0, 0])
        raise ValueError(f"shape {i} holds a NaN or infinite number")
    if a.shape[2] == 3:
        off = np.abs(a[..., 2]).max(axis=1)
        i = int(np.argmax(off))
        if off[i] > PLANE_TOL:
            raise ValueError(
                f"shape {i} has a feature {off[i]:.3g} m off the x-y plane (more than "
                f"{PLANE_TOL} m): not a planar shape"
            )
    a = a[..., :2]
    spans = np.hypot(*np.diff(a, axis=1).transpose(2, 0, 1))
    if np.any(spans <= 0):
        i = int(np.argwhere(spans <= 0)[0, 0])
        raise ValueError(f"shape {i} has two consecutive features at one place")
    return a


def _check_settings(settings: object) -> Settings:
    if not isinstance(settings, Settings):
        raise ValueError(
            f"settings must be an asapbook.benchmark.Settings, got {type(settings).__name__}"
        )
    return settings


def _polyline(f: NDArray[np.float64]) -> NDArray[np.float64]:
    """Cumulative arc length along the feature polyline(s): ``(..., 10)``."""
    spans = np.hypot(*np.moveaxis(np.diff(f, axis=-2), -1, 0))
    return np.concatenate([np.zeros(spans.shape[:-1] + (1,)), np.cumsum(spans, axis=-1)], axis=-1)


def to_rod_frame(
    shapes: ArrayLike | None = None,
    settings: Settings = SETTINGS,
    scale: str = "nominal",
    nominal_length: float = NOMINAL_LENGTH,
) -> NDArray[np.float64]:
    """Yu et al.'s desired shapes moved and scaled into the frame of the benchmark's rod.

    ``p_rod = s R (p - a)``: ``a = (0, -nominal_length / 2)`` is Yu et al.'s starting
    position of the left end effector (:data:`START`), ``R`` the quarter turn
    clockwise that carries its starting direction +y onto the rest rod's +x
    (``(x, y) -> (y, -x)``, a rotation: no mirror), and ``s`` the scale:
    ``length / nominal_length`` for every shape (``"nominal"``) or ``length`` over
    the shape's own feature polyline (``"polyline"``). Node 0 of the straight rest
    rod is at the origin, so the start of Yu et al.'s rod lands on the start of
    the book's.

    Parameters
    ----------
    shapes : array_like, optional
        ``(m, 10, 2)`` or ``(m, 10, 3)`` feature positions [m] in Yu et al.'s frame
        (default: their 100 planar desired shapes,
        :func:`asapbook.datasets.yu2023.desired_shapes`).
    settings : Settings, optional
        The benchmark's rod (its ``length``).
    scale : {"nominal", "polyline"}, optional
        The scaling rule (see the module's docstring).
    nominal_length : float, optional
        Nominal length [m] of Yu et al.'s rod.

    Returns
    -------
    numpy.ndarray
        ``(m, 10, 2)`` feature positions [m] in the rod's frame.

    Raises
    ------
    ValueError
        If the shapes are not finite ``(m, 10, 2 or 3)`` arrays of planar shapes with
        distinct consecutive features, ``settings`` is not a :class:`Settings`,
        ``scale`` is unknown or ``nominal_length`` is not a positive length.
    """
    f = _as_shapes(shapes)
    settings = _check_settings(settings)
    as_choice(scale, "scale", SCALES)
    nominal_length = as_positive(nominal_length, "nominal_length (Yu et al.'s rod length [m])")
    p = f - np.array([0.0, -nominal_length / 2])
    turned = np.stack([p[..., 1], -p[..., 0]], axis=-1)
    if scale == "nominal":
        s = np.full(len(f), settings.length / nominal_length)
    else:
        s = settings.length / _polyline(f)[:, -1]
    return turned * s[:, None, None]


def _nearest(r: NDArray[np.float64], n: int) -> NDArray[np.int_]:
    return np.floor(r * (n - 1) + 0.5).astype(int)


def _min_edges(f: NDArray[np.float64], h: float) -> NDArray[np.int_]:
    """Fewest rest edges each span between consecutive features needs (up to MAX_TASK_STRAIN)."""
    spans = np.hypot(*np.diff(f, axis=0).T)
    return np.maximum(np.ceil(spans / ((1 + MAX_TASK_STRAIN) * h) - 1e-9), 1).astype(int)


def feature_nodes(
    features: ArrayLike, settings: Settings = SETTINGS, placement: str = "nearest"
) -> list[int]:
    """The nodes of the benchmark's rod at which the 10 features of one shape sit.

    ``"nearest"``: feature ``k`` at the node ``i`` whose rest arc-length position
    ``i / (n - 1)`` is nearest to ``c_k / c_9``, ``c_k`` the arc length along the
    feature polyline to feature ``k`` (halves rounded up). ``"feasible"``: among
    strictly increasing placements with features 0 and 9 at the ends, the interior
    ones on nodes ``2 .. n - 3``, and every span between consecutive features no
    longer than ``1 + MAX_TASK_STRAIN`` times the rest rod between their nodes,
    the one of least total mismatch ``sum_k |i_k / (n - 1) - c_k / c_9|`` (the
    nearest placement if it is such; the first of equal ones); the nearest
    placement if there is none.

    Parameters
    ----------
    features : array_like
        ``(10, 2)`` feature positions of one shape in the rod's frame
        (:func:`to_rod_frame`).
    settings : Settings, optional
        The benchmark's rod (``n``, ``length``).
    placement : {"nearest", "feasible"}, optional
        The rule.

    Returns
    -------
    list of int
        10 strictly increasing nodes, ``0`` first and ``n - 1`` last.

    Raises
    ------
    ValueError
        If ``features`` is not ``(10, 2)`` finite positions with distinct consecutive
        features, ``placement`` is unknown, or the nearest placement puts an interior
        feature on a gripped node or two features on one node (a rod too coarse for
        the shape).
    """
    f = _as_shapes(np.asarray(features, dtype=float)[None])[0]
    settings = _check_settings(settings)
    as_choice(placement, "placement", PLACEMENTS)
    n = settings.n
    c = _polyline(f)
    r = c / c[-1]
    nearest = _nearest(r, n)
    if placement == "feasible":
        need = _min_edges(f, settings.length / (n - 1))
        ok = nearest[1:-1].min() >= 2 and nearest[1:-1].max() <= n - 3
        if not (ok and np.all(np.diff(nearest) >= need)):
            best = _feasible(r, need, n)
            if best is not None:
                return best
    interior = nearest[1:-1]
    if interior.min() < 2 or interior.max() > n - 3 or np.any(np.diff(nearest) < 1):
        raise ValueError(
            f"the nearest nodes of the features, {nearest.tolist()}, put an interior feature on "
            f"a gripped node (1 or {n - 2}) or two features on one node: a rod of n = {n} "
            "nodes is too coarse for this shape"
        )
    return [int(i) for i in nearest]


def _feasible(r: NDArray[np.float64], need: NDArray[np.int_], n: int) -> list[int] | None:
    """Least-mismatch increasing placement with at least ``need[k]`` edges between features k, k+1."""
    nodes = np.arange(n)
    cost = np.where(nodes == 0, 0.0, np.inf)
    back = np.zeros((_N, n), dtype=int)
    for k in range(1, _N):
        allowed = (nodes == n - 1) if k == _N - 1 else (nodes >= 2) & (nodes <= n - 3)
        # best predecessor i <= j - need[k - 1]: a running minimum of cost (first one on ties)
        run = np.minimum.accumulate(cost)
        arg = np.zeros(n, dtype=int)
        for i in range(1, n):
            arg[i] = i if cost[i] < run[i - 1] else arg[i - 1]
        new = np.full(n, np.inf)
        for j in np.flatnonzero(allowed):
            i = j - need[k - 1]
            if i >= 0 and np.isfinite(run[i]):
                new[j] = run[i] + abs(j / (n - 1) - r[k])
                back[k, j] = arg[i]
        cost = new
    if not np.isfinite(cost[n - 1]):
        return None
    out = [n - 1]
    for k in range(_N - 1, 0, -1):
        out.append(int(back[k, out[-1]]))
    return out[::-1]


def end_states(features: ArrayLike, grip_lengths: ArrayLike) -> NDArray[np.float64]:
    """The target gripper state estimate of a desired shape: ``(2, 3)`` ``[x, y, beta]``.

    Each end's pose: the position of feature 0 (9) and, as the angle, the direction
    of the tangent at the end of the quadratic through features 0, 1, 2 (9, 8, 7),
    parametrised by the polyline's arc length, pointing the way the features are
    numbered (eq. (12): node ``i`` to ``i + 1``). The state is the gripper's midpoint
    (:func:`asapbook.datasets.yu2023.gripper_state`: half a grip length along the
    tangent into the rod). It estimates where the grippers end; it is not a drive.

    Parameters
    ----------
    features : array_like
        ``(10, 2)`` feature positions in the rod's frame.
    grip_lengths : array_like
        The two pose grippers' grip lengths [m] (distance of their nodes at rest).

    Returns
    -------
    numpy.ndarray
        ``(2, 3)`` gripper states, angles in ``[-pi, pi)``.
    """
    f = _as_shapes(np.asarray(features, dtype=float)[None])[0]
    g = np.asarray(grip_lengths, dtype=float)
    if g.shape != (2,) or not np.all(np.isfinite(g) & (g > 0)):
        raise ValueError(f"grip_lengths must be two positive lengths [m], got {grip_lengths!r}")
    out = np.empty((2, 3))
    for h, (end, idx, sign) in enumerate((("left", (0, 1, 2), 1.0), ("right", (9, 8, 7), -1.0))):
        p0, p1, p2 = f[list(idx)]
        a, b = np.hypot(*(p1 - p0)), np.hypot(*(p2 - p1))
        d = -(2 * a + b) / (a * (a + b)) * p0 + (a + b) / (a * b) * p1 - a / (b * (a + b)) * p2
        beta = float(wrap_angle(np.arctan2(sign * d[1], sign * d[0])))
        out[h] = yu2023.gripper_state([p0[0], p0[1], beta], float(g[h]), end)
    return out


def yu_tasks(
    plant: str,
    settings: Settings = SETTINGS,
    shapes: ArrayLike | None = None,
    *,
    scale: str = "nominal",
    placement: str = "nearest",
    first_id: int = 0,
) -> list[Task]:
    """Yu et al.'s desired shapes as test tasks of the benchmark on one plant.

    Task ``k`` is shape ``k``: two pose grippers at the ends (law (13)), the rest
    straight, the 8 interior features servoed and their positions the targets, and
    one waypoint, the target gripper state estimate (:func:`end_states`); the rules
    are the module docstring's.

    Parameters
    ----------
    plant : str
        The rod (:data:`~asapbook.benchmark.tasks.PLANTS`).
    settings : Settings, optional
        The benchmark's rods.
    shapes : array_like, optional
        ``(m, 10, 2 or 3)`` desired shapes in Yu et al.'s frame (default: their 100
        planar ones).
    scale : {"nominal", "polyline"}, optional
        The scaling rule of :func:`to_rod_frame`.
    placement : {"nearest", "feasible"}, optional
        The node placement of :func:`feature_nodes`.
    first_id : int, optional
        The id of task 0; task ``k`` has id ``first_id + k``.

    Returns
    -------
    list of Task
        ``m`` tasks of the family :data:`FAMILY`, split ``"test"``.

    Raises
    ------
    ValueError
        For an unknown plant, scale or placement, settings that are not a
        :class:`Settings`, malformed shapes, an id that is not a whole number, or a
        rod too coarse to place a shape's features (:func:`feature_nodes`).

    Examples
    --------
    >>> tasks = yu_tasks("elastic")
    >>> len(tasks), tasks[0].grippers, len(tasks[0].servoed)
    (100, [[0, 1], [38, 39]], 8)
    """
    as_choice(plant, "plant", PLANTS)
    settings = _check_settings(settings)
    first_id = as_count(first_id, "first_id (the id of the first task)")
    features = to_rod_frame(shapes, settings, scale)
    n = settings.n
    tasks = []
    for k, f in enumerate(features):
        nodes = feature_nodes(f, settings, placement)
        task = Task(
            id=first_id + k,
            plant=plant,
            family=FAMILY,
            curvature=0.0,
            servoed=nodes[1:-1],
            gripped=None,
            grippers=[[0, 1], [n - 2, n - 1]],
            anchored=[],
            waypoints=[],
            targets=f[1:-1].tolist(),
            split="test",
        )
        rest = task.rest(settings)
        task.rig.check(rest, servoed=task.servoed)
        task.waypoints = [end_states(f, task.rig.grip_lengths(rest)).tolist()]
        tasks.append(task)
    return tasks


def task_features(task: Task, settings: Settings = SETTINGS) -> NDArray[np.float64]:
    """The 10 features of a task of :func:`yu_tasks`: ``(10, 2)`` positions in the rod's frame.

    The ends from the waypoint (the inverse of
    :func:`asapbook.datasets.yu2023.gripper_state`), the interior ones the targets.

    Raises
    ------
    ValueError
        If ``task`` is not a task of two pose grippers at the ends with one waypoint
        and 8 targets.
    """
    if not isinstance(task, Task):
        raise ValueError(f"task must be an asapbook.benchmark.Task, got {type(task).__name__}")
    settings = _check_settings(settings)
    n = settings.n
    w = np.asarray(task.waypoints, dtype=float)
    if (
        task.grippers != [[0, 1], [n - 2, n - 1]]
        or w.shape != (1, 2, 3)
        or np.shape(task.targets) != (_N - 2, 2)
    ):
        raise ValueError(
            f"task {task.id} is not a task of yu_tasks: two pose grippers [[0, 1], [{n - 2}, "
            f"{n - 1}]], one waypoint of two gripper states and {_N - 2} targets"
        )
    g = task.rig.grip_lengths(task.rest(settings))
    t = np.c_[np.cos(w[0, :, 2]), np.sin(w[0, :, 2])]
    ends = w[0, :, :2] - np.array([[1.0], [-1.0]]) * 0.5 * g[:, None] * t
    return np.vstack([ends[:1], np.asarray(task.targets, dtype=float), ends[1:]])


@dataclass(frozen=True)
class Reach:
    """Necessary conditions for a task of :func:`yu_tasks` to be reachable (:func:`reachability`).

    Attributes
    ----------
    polyline : float
        Length of the feature polyline over the rod's length.
    ends : float
        Distance between features 0 and 9 over the rod's length.
    stretch : float
        Largest over the 9 spans between consecutive features of the span over the
        rest rod between their nodes, less 1: the strain an inextensible rod would
        need (<= 0: none).
    turn : float
        Largest turn [rad] of a gripper's estimated target angle from its start.
    """

    polyline: float
    ends: float
    stretch: float
    turn: float

    @property
    def plausible(self) -> bool:
        """No span needs more strain than MAX_TASK_STRAIN (the cap of the benchmark's own
        goal shapes), and the ends are no farther apart than the rod is long."""
        return bool(self.stretch <= MAX_TASK_STRAIN and self.ends <= 1.0)


def reachability(task: Task, settings: Settings = SETTINGS) -> Reach:
    """Necessary conditions for reaching a task of :func:`yu_tasks` with the book's rod.

    Not sufficient: 16 target coordinates and 6 gripper coordinates, and the
    targets were not an equilibrium of the book's rods.

    Parameters
    ----------
    task : Task
        A task of :func:`yu_tasks`.
    settings : Settings, optional
        The benchmark's rod.

    Returns
    -------
    Reach
    """
    f = task_features(task, settings)
    rest = task.rest(settings)
    nodes = [0, *task.servoed, settings.n - 1]
    arc = np.r_[0.0, np.cumsum(np.hypot(*np.diff(rest, axis=0).T))][nodes]
    spans = np.hypot(*np.diff(f, axis=0).T)
    start = task.rig.state(rest)[:, 2]
    goal = np.asarray(task.waypoints[-1], dtype=float)[:, 2]
    return Reach(
        polyline=float(spans.sum() / settings.length),
        ends=float(np.hypot(*(f[-1] - f[0])) / settings.length),
        stretch=float((spans / np.diff(arc)).max() - 1.0),
        turn=float(np.abs(wrap_angle(goal - start)).max()),
    )


def reachability_summary(
    tasks: list[Task], settings: Settings = SETTINGS, max_turn: float = 1.2, max_ends: float = 0.97
) -> dict[str, float]:
    """Fractions of tasks meeting each necessary condition of :func:`reachability`.

    Parameters
    ----------
    tasks : list of Task
        Tasks of :func:`yu_tasks`.
    settings : Settings, optional
        The benchmark's rod.
    max_turn, max_ends : float, optional
        The bounds of the benchmark's own tasks: a pose gripper turns by at most
        1.2 rad, the grippers stay within 0.97 of the rest chord.

    Returns
    -------
    dict
        ``plausible`` (:attr:`Reach.plausible`), ``no_stretch`` (``stretch <= 0``),
        ``polyline`` (``<= 1``), ``ends`` (``<= 1``), ``within_bounds`` (plausible,
        ends ``<= max_ends`` and turn ``<= max_turn``), each a fraction of the tasks.
    """
    if not tasks:
        raise ValueError("reachability_summary needs at least one task")
    rs = [reachability(t, settings) for t in tasks]
    frac = lambda ok: float(np.mean(ok))  # noqa: E731
    return {
        "plausible": frac([r.plausible for r in rs]),
        "no_stretch": frac([r.stretch <= 0 for r in rs]),
        "polyline": frac([r.polyline <= 1 + 1e-9 for r in rs]),
        "ends": frac([r.ends <= 1 + 1e-9 for r in rs]),
        "within_bounds": frac(
            [r.plausible and r.ends <= max_ends and r.turn <= max_turn for r in rs]
        ),
    }
