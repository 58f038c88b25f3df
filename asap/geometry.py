"""Rest shapes, poses and points along the rod: pure functions of node positions.

Shapes are ``(n, 2)`` arrays of node positions, with 0-based node indices
(the paper counts from 1). Where a flat vector is needed the paper's stacking
``q = [x1, y1, x2, y2, ...]`` is used, so node ``i`` owns coordinates
``2i, 2i + 1``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import (
    _plain_array,
    as_count,
    as_finite_number,
    as_flag,
    as_points,
    as_positive,
    as_rest,
)

__all__ = [
    "S",
    "arc_rod",
    "edge_strain",
    "gripped_nodes_from_pose",
    "gripper_pose",
    "imperfect_rest",
    "point_pose",
    "points_at",
    "ring_rod",
    "rod_length",
    "rod_points",
    "straight_rod",
    "triads",
    "wrap_angle",
]

#: The counterclockwise rotation by pi/2 of the paper, S = [(0, 1)^T, (-1, 0)^T].
S = np.array([[0.0, -1.0], [1.0, 0.0]])
S.flags.writeable = False


def _node_count(n: object, name: str = "n", minimum: int = 3) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ValueError(f"the number of nodes {name} must be an integer, got {n!r}")
    if n < minimum:
        raise ValueError(f"a rod needs at least {minimum} nodes (one triad), got {name} = {n}")
    return int(n)


def straight_rod(
    n: int, length: float, angle: float = 0.0, origin: ArrayLike = (0.0, 0.0)
) -> NDArray[np.float64]:
    """Rest shape of a straight rod: ``n`` nodes uniformly spaced (Sect. III of the paper).

    Parameters
    ----------
    n : int
        Number of nodes, at least 3 (one triad).
    length : float
        Length of the rod [m], positive.
    angle : float, optional
        Direction of the rod [rad], counterclockwise from the x axis.
    origin : array_like, optional
        Position ``(x, y)`` of node 0 [m].

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` node positions.

    Raises
    ------
    ValueError
        If ``n`` is not an integer >= 3, ``length`` is not positive and finite, or
        ``angle`` / ``origin`` are not finite.

    Examples
    --------
    >>> straight_rod(3, 1.0)
    array([[0. , 0. ],
           [0.5, 0. ],
           [1. , 0. ]])
    """
    n = _node_count(n)
    length = as_positive(length, "length")
    angle = as_finite_number(angle, "angle")
    o = as_points(origin, "origin (the position of node 0)", n=1)[0]
    t = np.linspace(0.0, length, n)
    return o + t[:, None] * np.array([np.cos(angle), np.sin(angle)])


def ring_rod(
    n: int, length: float | None = None, *, radius: float | None = None
) -> NDArray[np.float64]:
    """Rest shape of a ring: ``n`` nodes evenly spaced on a circle, node 0 on the +x axis.

    A closed rod (``closed=True`` wherever it is used) whose last node is joined
    to the first, counter-clockwise. Give its ``length``, the perimeter of the
    polygon (what :func:`rod_length` measures with ``closed=True``), or the
    ``radius`` of the circle the nodes lie on; not both.

    Parameters
    ----------
    n : int
        Number of nodes, at least 3.
    length : float, optional
        Perimeter of the ring's polygon [m], positive.
    radius : float, optional
        Radius of the circle through the nodes [m], positive.

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` node positions, node ``k`` at the angle ``2 pi k / n``.

    Raises
    ------
    ValueError
        If ``n`` is not an integer >= 3, or not exactly one of ``length`` and
        ``radius`` is given as a positive finite number.

    Examples
    --------
    >>> ring = ring_rod(4, radius=1.0)
    >>> ring.round(12) + 0.0
    array([[ 1.,  0.],
           [ 0.,  1.],
           [-1.,  0.],
           [ 0., -1.]])
    >>> float(rod_length(ring_rod(30, 1.0), closed=True))
    1.0
    """
    n = _node_count(n)
    if (length is None) == (radius is None):
        raise ValueError("give the ring's length (its polygon's perimeter) or its radius, not both")
    phi = 2 * np.pi * np.arange(n) / n
    if radius is None:
        # the polygon's perimeter is the length
        radius = as_positive(length, "length") / (2 * n * np.sin(np.pi / n))
    else:
        radius = as_positive(radius, "radius")
    return radius * np.c_[np.cos(phi), np.sin(phi)]


def arc_rod(n: int, length: float, turning: float) -> NDArray[np.float64]:
    """A circular arc of ``n`` nodes, of the given length and total turning.

    The arc starts at the origin along +x and turns counterclockwise for a
    positive ``turning``; a turning of 0 gives :func:`straight_rod`. The
    curved rest shapes of the benchmark (a rest shape ``c`` of eq. (3) need
    not be straight).

    Parameters
    ----------
    n : int
        Number of nodes, at least 3.
    length : float
        Arc length [m], positive.
    turning : float
        Total turning angle [rad] from the first to the last tangent.

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` node positions.
    """
    turning = as_finite_number(turning, "turning")
    if abs(turning) < 1e-12:
        return straight_rod(n, length)
    n = _node_count(n)
    length = as_positive(length, "length")
    t = np.linspace(0.0, 1.0, n) * turning
    r = length / turning
    return np.c_[r * np.sin(t), r * (1.0 - np.cos(t))]


def imperfect_rest(rest: ArrayLike, amplitude: float = 1e-6, seed: int = 0) -> NDArray[np.float64]:
    """``rest`` with every interior node moved sideways by a small seeded random amount.

    Each interior node moves along the polyline's normal by ``amplitude``
    times a standard Gaussian number (``numpy.random.default_rng(seed)``);
    the end nodes stay. A real rod is never exactly straight: a perfectly
    straight one pushed end to end sits on a pitchfork, and the side it
    buckles to would be picked by round-off, which differs between CPUs. A
    micrometre of imperfection without symmetry has a component along every
    buckling mode and picks the side instead, far above round-off. Where the rod
    folds back on itself (a node's two neighbours at one place), the node moves
    along the normal of the edge before it.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    amplitude : float, optional
        Standard deviation of the sideways offset [m], >= 0.
    seed : int, optional
        Seed of the offsets.

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` perturbed rest shape (a copy).

    Raises
    ------
    ValueError
        If ``rest`` is not finite ``(n, 2)`` points, two consecutive nodes are at one
        place, ``amplitude`` is negative or not finite, or ``seed`` is not a whole
        number >= 0.
    """
    q = as_points(rest, "rest")
    amplitude = as_finite_number(amplitude, "amplitude")
    if amplitude < 0:
        raise ValueError(f"amplitude must be finite and >= 0, got {amplitude}")
    seed = as_count(seed, "seed")
    if len(q) >= 3:
        as_rest(q)  # consecutive nodes distinct: every node has a direction along the rod
    if len(q) < 3 or amplitude == 0:
        return q.copy()
    t = np.gradient(q, axis=0)
    size = np.hypot(t[:, 0], t[:, 1])
    # where the rod folds back on itself (its two neighbours at one place) the central
    # difference vanishes: the normal is then that of the edge before the node
    edge = np.diff(q, axis=0)
    fold = size <= 1e-9 * np.hypot(*np.vstack([edge[:1], edge]).T)
    if fold.any():
        t[fold] = np.vstack([edge[:1], edge])[fold]
        size = np.hypot(t[:, 0], t[:, 1])
    normal = np.c_[-t[:, 1], t[:, 0]] / size[:, None]
    offset = np.random.default_rng(seed).standard_normal(len(q))
    offset[[0, -1]] = 0.0
    return q + amplitude * offset[:, None] * normal


def triads(n: int, closed: bool = False) -> NDArray[np.int_]:
    """Node indices of the chained triads ``T_k = {k, k+1, k+2}`` (mod n), Sect. III.

    Parameters
    ----------
    n : int
        Number of nodes, at least 3.
    closed : bool, optional
        A closed ring (the triads wrap around, m = n) instead of an open rod
        (m = n - 2).

    Returns
    -------
    numpy.ndarray
        ``(m, 3)`` integer array, one triad per row.
    """
    n = _node_count(n)
    m = n if as_flag(closed, "closed") else n - 2
    k = np.arange(m)
    return np.stack([k, (k + 1) % n, (k + 2) % n], axis=1)


def _arc_length(q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance along the polyline from node 0 to each node (no closing edge)."""
    seg = np.hypot(*np.diff(q, axis=0).T)
    return np.concatenate([[0.0], np.cumsum(seg)])


def rod_length(q: ArrayLike, closed: bool = False) -> float:
    """Length of the polyline through the nodes (the closing segment included for a ring).

    Parameters
    ----------
    q : array_like
        ``(n, 2)`` shape (or the flat stacking of the paper).
    closed : bool, optional
        Whether the rod is a closed ring.

    Returns
    -------
    float
        The length [m].
    """
    return _polyline_length(as_points(q, "shape q", min_nodes=2), as_flag(closed, "closed"))


def _polyline_length(x: NDArray[np.float64], closed: bool) -> float:
    """:func:`rod_length` of an already checked ``(n, 2)`` array."""
    seg = np.diff(x, axis=0, append=x[:1]) if closed else np.diff(x, axis=0)
    return float(np.sum(np.hypot(seg[:, 0], seg[:, 1])))


def edge_strain(q: ArrayLike, rest: ArrayLike, closed: bool = False) -> float:
    """The largest relative change of an edge's length between ``rest`` and ``q``.

    ``max_k | |q_{k+1} - q_k| / |c_{k+1} - c_k| - 1 |`` over the edges (the closing
    edge included for a ring): how far a shape is from the inextensible rod that
    the paper's ASAP and ARAP energies (eqs. (1) and (15)) both keep it near.

    Parameters
    ----------
    q : array_like
        ``(n, 2)`` shape.
    rest : array_like
        ``(n, 2)`` rest shape (no zero-length edge).
    closed : bool, optional
        Whether the rod is a closed ring.

    Returns
    -------
    float
        The strain (0.01 is 1 %).

    Raises
    ------
    ValueError
        If the shapes differ in size or the rest shape has a zero-length edge.
    """
    c = as_points(rest, "rest", min_nodes=2)
    x = as_points(q, "shape q", n=len(c))
    if as_flag(closed, "closed"):
        e, e0 = np.diff(x, axis=0, append=x[:1]), np.diff(c, axis=0, append=c[:1])
    else:
        e, e0 = np.diff(x, axis=0), np.diff(c, axis=0)
    lengths0 = np.hypot(*e0.T)
    if not np.all(lengths0 > 0):
        raise ValueError("rest has a zero-length edge: strain is undefined")
    return float(np.abs(np.hypot(*e.T) / lengths0 - 1.0).max())


def gripper_pose(g1: ArrayLike, g2: ArrayLike) -> NDArray[np.float64]:
    """Gripper configuration ``[x_g, y_g, beta_g]`` from its two gripped nodes (Sect. III-A).

    ``[(g1 + g2)/2, atan2(g2y - g1y, g2x - g1x)]``: the pose whose velocity
    eq. (12) maps to the nodes' velocities.

    Parameters
    ----------
    g1, g2 : array_like
        Positions ``(x, y)`` of the gripper's first and second node.

    Returns
    -------
    numpy.ndarray
        ``[x, y, beta]`` (m, m, rad).

    Raises
    ------
    ValueError
        If the two nodes coincide (the angle is undefined).
    """
    p = np.vstack(
        [
            as_points(g1, "g1 (the gripper's first node)", n=1),
            as_points(g2, "g2 (its second node)", n=1),
        ]
    )
    d = p[1] - p[0]
    if np.hypot(*d) == 0:
        raise ValueError(
            "the two gripped nodes are at the same place: the gripper angle is undefined"
        )
    return np.array([*(0.5 * (p[0] + p[1])), np.arctan2(d[1], d[0])])


def gripped_nodes_from_pose(pose: ArrayLike, grip_length: float) -> NDArray[np.float64]:
    """Positions of a gripper's two nodes given its pose ``[x, y, beta]``.

    The inverse of :func:`gripper_pose` for a gripped length ``l_g``:
    ``g1,2 = (x, y) -/+ (l_g/2)(cos beta, sin beta)``; its derivative is
    eq. (12).

    Parameters
    ----------
    pose : array_like
        ``[x, y, beta]`` of the gripper.
    grip_length : float
        Distance between the two gripped nodes [m], positive.

    Returns
    -------
    numpy.ndarray
        ``(2, 2)`` positions of the two nodes.
    """
    p = _plain_array(pose, "pose (a gripper's [x, y, beta])")
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"a gripper pose must be a finite [x, y, beta], got {pose!r}")
    grip_length = as_positive(grip_length, "the gripped length grip_length")
    u = 0.5 * grip_length * np.array([np.cos(p[2]), np.sin(p[2])])
    return np.vstack([p[:2] - u, p[:2] + u])


def point_pose(q_i: ArrayLike, q_j: ArrayLike) -> NDArray[np.float64]:
    """Pose ``[x, y, beta]`` of the rod point between two adjacent nodes (Sect. V-B).

    The point is the midpoint of nodes i and j and ``beta`` the angle of the
    line tangent to the rod there, ``atan2(q_j - q_i)``: the feature of the
    paper's experiments 1-3 ("the pose of the point is obtained using the
    position of its two closest nodes").

    Parameters
    ----------
    q_i, q_j : array_like
        Positions of the two nodes.

    Returns
    -------
    numpy.ndarray
        ``[x, y, beta]`` (m, m, rad).

    Raises
    ------
    ValueError
        If the two nodes coincide.
    """
    p = np.vstack(
        [
            as_points(q_i, "q_i (the first servoed node)", n=1),
            as_points(q_j, "q_j (the second)", n=1),
        ]
    )
    d = p[1] - p[0]
    if np.hypot(*d) == 0:
        raise ValueError(
            "the two servoed nodes of the pose feature are at the same place: the tangent "
            "angle is undefined"
        )
    return np.array([*(0.5 * (p[0] + p[1])), np.arctan2(d[1], d[0])])


def wrap_angle(a: ArrayLike) -> NDArray[np.float64]:
    """Angle(s) wrapped to ``[-pi, pi)``, for angular errors such as error_beta (Sect. V-B).

    Parameters
    ----------
    a : array_like
        Angle or angles [rad].

    Returns
    -------
    numpy.ndarray
        The wrapped angle(s), same shape as ``a``.
    """
    return (_plain_array(a, "a (the angles to wrap)") + np.pi) % (2 * np.pi) - np.pi


def _fractional(at: ArrayLike, n: int) -> tuple[NDArray[np.int_], NDArray[np.float64]]:
    a = np.atleast_1d(_plain_array(at, "the points' positions (fractional node indices)"))
    if a.ndim != 1 or a.size == 0:
        raise ValueError(
            f"give the points' positions as a non-empty list of fractional node indices, got {at!r}"
        )
    if not np.all(np.isfinite(a)):
        raise ValueError("a point position (fractional node index) is NaN or infinite")
    if a.min() < 0 or a.max() > n - 1:
        raise ValueError(
            f"a point position must lie on the rod, between node 0 and node {n - 1}; "
            f"got {a.tolist()}"
        )
    i = np.minimum(np.floor(a).astype(int), n - 2)
    return i, a - i


def rod_points(at: ArrayLike, n: int) -> tuple[list[int], NDArray[np.float64]]:
    """Points along the rod between nodes: the nodes to sense and the weights giving the points.

    A point at the fractional node index ``a = i + t`` (0-based, 0 <= t < 1)
    lies on the segment from node i to node i+1, ``p = (1 - t) q_i + t q_{i+1}``:
    a marker measured through its two closest nodes (Sect. V-B), anywhere
    along the rod. With ``ShapeController(..., servoed=nodes, weights=W)`` the
    error (10) becomes ``W q_s - p_d`` and the Jacobian (9) ``(W kron I_2) J_sg``.

    Parameters
    ----------
    at : array_like
        Fractional node indices of the points, in ``[0, n - 1]``.
    n : int
        Number of nodes of the rod.

    Returns
    -------
    nodes : list of int
        The sorted nodes involved (one node for an integral index).
    weights : numpy.ndarray
        ``(len(at), len(nodes))`` matrix W with ``points = W @ q[nodes]``.
    """
    n = _node_count(n, minimum=2)
    i, t = _fractional(at, n)
    terms = [[(int(k), 1.0 - tk), (int(k) + 1, tk)] for k, tk in zip(i, t)]
    terms = [[(node, w) for node, w in pt if w > 0] for pt in terms]
    nodes = sorted({node for pt in terms for node, _ in pt})
    col = {k: c for c, k in enumerate(nodes)}
    W = np.zeros((len(terms), len(nodes)))
    for r, pt in enumerate(terms):
        for node, w in pt:
            W[r, col[node]] += w
    return nodes, W


def points_at(shape: ArrayLike, at: ArrayLike | Sequence[float]) -> NDArray[np.float64]:
    """Positions of the rod points at fractional node indices (as :func:`rod_points`).

    Parameters
    ----------
    shape : array_like
        ``(n, 2)`` shape.
    at : array_like
        Fractional node indices; integral ones give the nodes themselves.

    Returns
    -------
    numpy.ndarray
        ``(len(at), 2)`` positions, linear between the two closest nodes.
    """
    q = as_points(shape, "shape", min_nodes=2)
    i, t = _fractional(at, len(q))
    return (1.0 - t)[:, None] * q[i] + t[:, None] * q[i + 1]
