"""Where a constant Jacobian drives the rod to its target: local convergence rates along a path.

The law ``v = -K J^+ e`` uses a model Jacobian J (for the paper's method, the
constant J_sg of eq. (9), composed with J_gp of eq. (12) for pose grippers);
the rod responds through its true Jacobian ``J*(q)``. Near a state the error
obeys

* ``de/dt = -J* K J^+ e`` when J has full row rank (as many inputs as features,
  or more): the loop converges locally iff every eigenvalue of ``J* K J^+`` has
  a positive real part;
* ``du/dt = -J^+ J* K u`` for ``u = J^+ e`` when J has full column rank (more
  features than inputs, the under-actuated case): exactly, because J is
  constant; the same test on the eigenvalues of ``J^+ J* K``.

The non-zero eigenvalues of the two products are the same; the smaller one
has no structural zeros. With a control period dt the discrete loop
``e <- (I - dt J* K J^+) e`` needs ``|1 - dt lambda| < 1`` for each eigenvalue.
:func:`convergence_rates` computes them; :func:`path_report` evaluates them
along a path of gripper states on a plant, with the paper's own indicator,
the triad scales s_k of eq. (14), beside them.

The rates are local and force-free: a loop they call stable can still be
stopped by a robot that will not stretch the rod, when the offline law's way to
the targets pulls the grippers apart. :func:`commanded_stretch` measures that
offline, from the model alone.

With position grippers (law (11)) and more gripper coordinates than features
the loop cannot go where the targets came from: every command is in the range
of the constant ``J^+``, so the grippers stay on the affine **slice**
``g0 + range(J^+)`` through their start, and the loop can only arrive where that
slice meets the targets. :func:`slice_path` finds that place on a plant, and the
rates and the rod's length on the way to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._checks import as_array, as_count, as_gain, as_points, as_positive, dofs
from .control.inverse import damped_pinv
from .geometry import _arc_length, wrap_angle
from .jacobian import gripper_poses_jacobian
from .model import arap_gradient, asap_gradient, triad_scales

__all__ = [
    "PathReport",
    "SliceReport",
    "commanded_stretch",
    "convergence_rates",
    "gradient_angles",
    "path_report",
    "plant_jacobian",
    "slice_path",
]


def convergence_rates(
    J_plant: ArrayLike, J_model: ArrayLike, gain: float | ArrayLike = 1.0, damping: float = 0.0
) -> NDArray[np.complex128]:
    """Local convergence rates of the law ``v = -K J^+ e`` (eqs. (11), (13)) on a plant.

    The eigenvalues of the smaller of ``J* K J^+`` (``m x m``, m features) and
    ``J^+ J* K`` (``k x k``, k inputs), J the model Jacobian the law inverts and
    J* the plant's true Jacobian at the current state.

    * In continuous time the loop converges locally iff every returned
      eigenvalue has a positive real part (full row rank J: ``de/dt = -J* K J^+
      e``; full column rank J: ``u = J^+ e`` obeys ``du/dt = -J^+ J* K u``).
    * With a control period dt (``e <- e - dt J* K J^+ e``) it converges locally iff
      ``|1 - dt * lambda| < 1`` for each eigenvalue lambda.

    ``J* = J`` gives all ones (K = I); ``J* = -J`` all minus ones.

    Parameters
    ----------
    J_plant : array_like
        ``(m, k)`` true Jacobian J* (features per actuated coordinate).
    J_model : array_like
        ``(m, k)`` model Jacobian J of the law.
    gain : float or array_like, optional
        The gain K: a positive scalar or a ``(k, k)`` matrix.
    damping : float, optional
        The law's singularity-robust threshold (:func:`asap.control.damped_pinv`): the
        rates of the law as it runs, which damps ``J^+`` where J is worse conditioned
        than this. 0 (the default) gives the plain pseudo-inverse ``J^+``.

    Returns
    -------
    numpy.ndarray
        ``min(m, k)`` complex eigenvalues, sorted by real part (smallest first).

    Raises
    ------
    ValueError
        If the shapes differ, an entry is not finite, or the gain is not positive.

    Examples
    --------
    >>> import numpy as np
    >>> J = np.array([[1.0, 0.2], [0.0, 2.0]])
    >>> convergence_rates(J, J).real
    array([1., 1.])
    >>> convergence_rates(-J, J).real
    array([-1., -1.])
    """
    Jp = as_array(J_plant, "J_plant")
    Jm = as_array(J_model, "J_model")
    if Jp.ndim != 2 or Jp.shape != Jm.shape:
        raise ValueError(
            f"J_plant and J_model must be matrices of the same shape, got {Jp.shape} and {Jm.shape}"
        )
    m, k = Jm.shape
    K = as_gain(gain, k, "the model Jacobian's columns")
    damping = as_positive(damping, "damping", allow_zero=True)
    P = damped_pinv(Jm, damping)[0] if damping > 0 else np.linalg.pinv(Jm)
    M = Jp @ K @ P if m <= k else P @ Jp @ K
    lam = np.linalg.eigvals(M)
    return lam[np.argsort(lam.real, kind="stable")]


def plant_jacobian(
    plant, controller, gripper_state: ArrayLike | None = None
) -> NDArray[np.float64]:
    """The plant's true Jacobian J* at its current shape, in the controller's own coordinates.

    The derivative of the controller's features (eq. (10), points between nodes, a
    pose) with respect to its actuated coordinates (gripped-node positions for
    law (11), gripper poses for law (13), through J_gp of eq. (12)), from the
    plant's exact equilibrium Jacobian (``plant.equilibrium_jacobian()``).

    Parameters
    ----------
    plant : Plant
        A plant with ``equilibrium_jacobian`` (ARAPRod, ElasticRod, ASAPRod), at
        the equilibrium to linearise at, constraining the controller's rig.
    controller : ShapeController
        Gives the rig, the servoed nodes and the feature.
    gripper_state : array_like, optional
        ``(n_e, 3)`` gripper poses (law (13)); default: measured in the plant's shape.

    Returns
    -------
    numpy.ndarray
        ``(n_features, state_size)``: the J* of :func:`convergence_rates`.
    """
    rig = controller.rig
    rig.order_for(plant.constrained)  # the same nodes, or a clear error
    order = {node: k for k, node in enumerate(plant.constrained)}
    cols = np.array([[2 * order[i], 2 * order[i] + 1] for i in rig.held]).ravel()
    servoed = list(controller.servoed)
    J = plant.equilibrium_jacobian()[dofs(servoed)][:, cols]
    if rig.law == 13:
        state = (
            rig.state(plant.shape)
            if gripper_state is None
            else as_array(gripper_state, "gripper_state")
        )
        J = J @ gripper_poses_jacobian(state.reshape(-1, 3), controller.grip_lengths)
    F = controller.features.jacobian(plant.shape[servoed])
    return J if F is None else F @ J


def gradient_angles(q: ArrayLike, rest: ArrayLike, closed: bool = False) -> NDArray[np.float64]:
    """Angle [rad] between the ARAP and the ASAP energy gradients at each node (Fig. 2, eq. (16)).

    The node totals (summed over the triads a node belongs to) of
    :func:`asap.arap_gradient` and :func:`asap.asap_gradient`; NaN where either
    has no direction: below a millionth of that gradient's largest node total (at
    an equilibrium of an ARAP rod the free nodes' ARAP gradient is the solver's
    residual, round-off, and only the held nodes feel a force), or below 1e-12 of
    a rest segment (e.g. at a similarity of the rest shape). For one triad the
    angle is always below 90 degrees (see the chapter); for node totals it need not be.

    Parameters
    ----------
    q, rest : array_like
        ``(n, 2)`` shape and rest shape.
    closed : bool, optional
        A ring.

    Returns
    -------
    numpy.ndarray
        ``(n,)`` angles in ``[0, pi]``.
    """
    gR = arap_gradient(q, rest, closed)
    gH = asap_gradient(q, rest, closed)
    dot = np.einsum("ij,ij->i", gR, gH)
    nr, nh = np.hypot(gR[:, 0], gR[:, 1]), np.hypot(gH[:, 0], gH[:, 1])
    out = np.full(len(dot), np.nan)
    c = np.asarray(rest, dtype=float)
    seg = np.hypot(*np.diff(c, axis=0).T)
    tiny = 1e-12 * float(seg.mean())
    ok = (nr > max(tiny, 1e-6 * nr.max())) & (nh > max(tiny, 1e-6 * nh.max()))
    out[ok] = np.arccos(np.clip(dot[ok] / (nr[ok] * nh[ok]), -1.0, 1.0))
    return out


@dataclass
class PathReport:
    """The local convergence rates and the paper's indicators along a path of gripper states.

    Attributes
    ----------
    t : numpy.ndarray
        ``(p,)`` path parameter in [0, 1].
    states : numpy.ndarray
        ``(p, n_g, 2|3)`` gripper states.
    shapes : numpy.ndarray
        ``(p, n, 2)`` the plant's equilibria.
    rates : numpy.ndarray
        ``(p, r)`` complex rates (:func:`convergence_rates`) at each point.
    s_min, s_max : numpy.ndarray
        ``(p,)`` range of the triad scales s_k (eq. (14)).
    condition : numpy.ndarray
        ``(p,)`` ``sigma_min / sigma_max`` of the model Jacobian (a singularity of J_sp J_gp(beta)).
    converged : numpy.ndarray
        ``(p,)`` whether the plant's solver converged.
    """

    t: NDArray[np.float64]
    states: NDArray[np.float64]
    shapes: NDArray[np.float64]
    rates: NDArray[np.complex128]
    s_min: NDArray[np.float64]
    s_max: NDArray[np.float64]
    condition: NDArray[np.float64]
    converged: NDArray[np.bool_]

    @property
    def min_rate(self) -> NDArray[np.float64]:
        """``(p,)`` the smallest real part of the rates at each point."""
        return self.rates.real.min(axis=1)

    @property
    def worst(self) -> float:
        """The smallest real part of the rates along the whole path."""
        return float(self.min_rate.min())

    @property
    def stable(self) -> bool:
        """Predicted: every rate has a positive real part at every point of the path."""
        return bool(self.worst > 0.0)

    @property
    def unstable_fraction(self) -> float:
        """Share of the path's points with a rate of non-positive real part."""
        return float(np.mean(self.min_rate <= 0.0))


def path_report(
    plant,
    controller,
    start: ArrayLike,
    goal: ArrayLike,
    points: int = 41,
    gain: float | ArrayLike = 1.0,
) -> PathReport:
    """Drive the plant along the straight gripper path from ``start`` to ``goal`` and report the rates.

    At each of ``points`` equally spaced gripper states the plant settles
    (warm-started from the previous point), and :func:`convergence_rates` of the
    controller's model Jacobian against the plant's true one (:func:`plant_jacobian`)
    are evaluated, with the triad scales s_k (eq. (14)) and the model Jacobian's
    conditioning. The plant is left at the goal. Pose angles are interpolated on
    the shortest arc.

    Parameters
    ----------
    plant : Plant
        The rod (with ``equilibrium_jacobian``), at the start state's equilibrium
        or at rest.
    controller : ShapeController
        The law whose Jacobian is judged (offline ASAP or any source with a
        state-independent Jacobian at these states).
    start, goal : array_like
        Gripper states ``(n_g, 2)`` or ``(n_e, 3)``.
    points : int, optional
        Number of points on the path, at least 2.
    gain : float or array_like, optional
        The gain K.

    Returns
    -------
    PathReport
    """
    rig = controller.rig
    a = as_array(start, "start").reshape(rig.n_grippers, rig.gripper_dof)
    b = as_array(goal, "goal").reshape(rig.n_grippers, rig.gripper_dof)
    points = as_count(points, "points", minimum=2)
    if rig.law == 13:
        b = b.copy()
        b[:, 2] = a[:, 2] + wrap_angle(b[:, 2] - a[:, 2])
    anchors = plant.shape[list(rig.anchored)].copy()
    lengths = controller.grip_lengths
    ts = np.linspace(0.0, 1.0, points)
    states, shapes, rates, smin, smax, cond, conv = [], [], [], [], [], [], []
    for t in ts:
        st = (1.0 - t) * a + t * b
        q = rig.settle(plant, st, anchors, lengths)
        Jp = plant_jacobian(plant, controller, st)
        Jm = controller.jacobian(st if rig.law == 13 else None, q[list(controller.servoed)])
        rates.append(convergence_rates(Jp, Jm, gain))
        sv = np.linalg.svd(Jm, compute_uv=False)
        cond.append(float(sv[-1] / sv[0]) if sv[0] > 0 else 0.0)
        s = triad_scales(q, plant.rest, plant.closed)
        smin.append(float(s.min()))
        smax.append(float(s.max()))
        states.append(st)
        shapes.append(q)
        conv.append(bool(getattr(plant, "converged", True)))
    return PathReport(
        t=ts,
        states=np.array(states),
        shapes=np.array(shapes),
        rates=np.array(rates),
        s_min=np.array(smin),
        s_max=np.array(smax),
        condition=np.array(cond),
        converged=np.array(conv),
    )


def commanded_stretch(controller, targets: ArrayLike, state: ArrayLike | None = None) -> float:
    """How far apart the offline law's own goal puts the held nodes, against the rod between them.

    The constant model Jacobian J of the law (J_sg of eq. (9), composed with J_gp of
    eq. (12) at ``state`` for pose grippers) predicts that the loop takes the grippers
    from ``state`` to ``g* = g + J^+ (x* - x)``, with x the servoed positions of the
    controller's rest shape (eq. (11) integrated on the model, whose error decays
    along J's range). At g* the held nodes (grippers and anchors) are placed as the
    rig places them, and for each two held nodes next to each other along the rod
    their distance is compared with the rest length of rod between them. Returns the
    largest ratio minus one: above zero, the model's way to the targets cannot be
    followed without stretching the rod by about that much (an inextensible rod,
    or a robot with a force limit, stops first).

    Parameters
    ----------
    controller : ShapeController
        The offline law (its rest shape, rig, servoed nodes and model Jacobian).
    targets : array_like
        ``(n_s, 2)`` targets of the servoed nodes [m].
    state : array_like, optional
        The gripper state the loop starts from (default: the rest state).

    Returns
    -------
    float
        The largest held-node distance over rod length between them, minus one
        (negative: slack everywhere).

    Raises
    ------
    ValueError
        If ``targets`` is not ``(n_s, 2)`` finite numbers.
    """
    rig = controller.rig
    rest = controller.rest
    servoed = list(controller.servoed)
    x_star = as_points(targets, "targets", n=len(servoed))
    g = rig.state(rest) if state is None else as_array(state, "state")
    g = g.reshape(rig.n_grippers, rig.gripper_dof)
    J = controller.jacobian(g if rig.law == 13 else None, rest[servoed])
    du = np.linalg.pinv(J) @ (x_star - rest[servoed]).ravel()
    goal = g + du.reshape(g.shape)
    held = rig.place(goal, rest[list(rig.anchored)], controller.grip_lengths)
    nodes = np.asarray(rig.constrained)
    # which body holds each node: a pose gripper holds two, the anchors are one body
    if rig.grippers:
        body = [h for h, pair in enumerate(rig.grippers) for _ in pair]
    else:
        body = list(range(len(rig.gripped)))
    body += [-1] * len(rig.anchored)
    order = np.argsort(nodes)
    nodes, held, body = nodes[order], held[order], [body[i] for i in order]
    along = _arc_length(rest)
    total = along[-1] + (float(np.hypot(*(rest[0] - rest[-1]))) if rig.closed else 0.0)
    pairs = list(zip(range(len(nodes) - 1), range(1, len(nodes))))
    if rig.closed and len(nodes) > 1:
        pairs.append((len(nodes) - 1, 0))
    worst = -np.inf
    for a, b in pairs:
        if body[a] == body[b]:  # held by one body: the distance is the rest length
            continue
        rod = along[nodes[b]] - along[nodes[a]]
        if rod <= 0.0:  # the ring's closing stretch
            rod += total
        worst = max(worst, float(np.hypot(*(held[b] - held[a]))) / rod - 1.0)
    return float(worst)


@dataclass
class SliceReport:
    """The loop's own slice, followed from the start towards the targets (:func:`slice_path`).

    Attributes
    ----------
    reached : float
        How far along the error's straight line the slice was followed, in [0, 1]
        (1: to the targets).
    states : numpy.ndarray
        ``(p, n_g, 2)`` gripper states on the slice, from the start.
    lengths : numpy.ndarray
        ``(p,)`` the rod's length over its rest length at each of them.
    rates : numpy.ndarray
        ``(p, m)`` complex rates (:func:`convergence_rates`) at each of them.
    error : float
        The norm of the servoing error (eq. (10)) at the last state [m], as the loop's
        success test measures it.
    """

    reached: float
    states: NDArray[np.float64]
    lengths: NDArray[np.float64]
    rates: NDArray[np.complex128]
    error: float

    @property
    def end_rate(self) -> float:
        """The smallest real part of the rates at the last state."""
        return float(self.rates[-1].real.min())

    @property
    def max_length(self) -> float:
        """The longest the rod gets along the slice, over its rest length."""
        return float(self.lengths.max())

    def arrives(self, max_strain: float | None = None, tol: float = 1e-3) -> bool:
        """Predicted arrival: the slice was followed to within ``tol`` [m] of the targets, with
        positive rates there, and (with ``max_strain``) the rod never longer than
        ``1 + max_strain`` times its rest length on the way."""
        long_ok = max_strain is None or self.max_length <= 1.0 + max_strain
        return bool(self.reached >= 1.0 and self.error <= tol and self.end_rate > 0 and long_ok)


def slice_path(
    plant,
    controller,
    targets: ArrayLike,
    steps: int = 20,
    max_iter: int = 20,
    tol: float = 1e-9,
    max_jump: float = 0.05,
) -> SliceReport:
    """Follow, on the plant itself, the gripper slice that law (11) keeps to, towards the targets.

    **A diagnostic, not a prediction**: it runs the very rod the loop runs on (an
    oracle). The offline prediction, which never sees the rod, is :func:`asap.predict`.

    With a constant model Jacobian J (eq. (9)) every command ``v = -K J^+ e`` of
    eq. (11) lies in the range of ``K J^+``, so from the start ``g0`` the grippers
    stay on ``g = g0 + K J^+ w``, ``w`` in R^m (for a scalar gain, ``g0 + range(J^+)``).
    With more gripper coordinates than features (``m < k``) the targets' own gripper
    state is in general not on it:
    the loop can only arrive at a state of the slice that puts the servoed nodes on
    their targets. This follows the plant along the slice while the error goes
    down the straight line ``e(t) = (1 - t) e0``, ``t`` from 0 to 1 in ``steps``
    steps (halved where Newton's method on ``w`` fails to converge, with the
    plant's exact Jacobian :func:`plant_jacobian`), and reports the rod's length
    and the rates :func:`convergence_rates` at each state. A Newton iterate that
    changes the rod's length by more than ``max_jump`` of its rest length from the
    last accepted state has jumped to another equilibrium: the step is halved
    instead. The plant is left at the last state.

    Parameters
    ----------
    plant : Plant
        The rod (with ``equilibrium_jacobian``), at the equilibrium the loop starts from.
    controller : ShapeController
        A law (11) controller (position grippers) whose Jacobian is constant, with
        no more features than gripper coordinates.
    targets : array_like
        The targets of the controller's features (for servoed points, ``(n_s, 2)`` [m]).
    steps : int, optional
        Steps of t from 0 to 1 (at least 1).
    max_iter : int, optional
        Newton iterations per step before the step is halved.
    tol : float, optional
        Newton's tolerance on the error [m].
    max_jump : float, optional
        Largest change of the rod's length over its rest length between two accepted
        states (and within one step's Newton iterations).

    Returns
    -------
    SliceReport

    Raises
    ------
    ValueError
        If the controller uses pose grippers (law (13): ``J`` depends on the grippers'
        angles and there is no fixed slice), has more features than gripper
        coordinates, or the targets do not fit its features.
    """
    rig = controller.rig
    if rig.law != 11:
        raise ValueError(
            "slice_path needs position grippers (law (11)): with pose grippers J depends on "
            "the grippers' angles and the loop keeps to no fixed slice"
        )
    servoed = list(controller.servoed)
    x_star = as_array(targets, "targets")
    steps = as_count(steps, "steps", minimum=1)
    max_iter = as_count(max_iter, "max_iter", minimum=1)
    J = controller.jacobian(None, plant.shape[servoed])
    m, k = J.shape
    if m > k:
        raise ValueError(
            f"slice_path needs no more features than gripper coordinates, got {m} > {k}: "
            "the slice is then every gripper state"
        )
    K = controller.gain
    # the law's commands span range(K J^+); for a scalar gain that is range(J^+)
    scalar = bool(np.array_equal(K, K[0, 0] * np.eye(len(K))))
    P = np.linalg.pinv(J) if scalar else K @ np.linalg.pinv(J)
    max_jump = as_positive(max_jump, "max_jump")
    anchors = plant.shape[list(rig.anchored)].copy()
    shape = (rig.n_grippers, rig.gripper_dof)

    def settle(g: NDArray[np.float64]) -> NDArray[np.float64]:
        return rig.settle(plant, g.reshape(shape), anchors, controller.grip_lengths)

    g = rig.state(plant.shape).ravel()
    q = settle(g)
    e0 = controller.error(q[servoed], x_star)
    states = [g.reshape(shape).copy()]
    lengths = [plant.length() / plant.rest_length()]
    rates = [convergence_rates(plant_jacobian(plant, controller), J, K)]
    t, h = 0.0, 1.0 / steps
    while t < 1.0 and h >= 1e-3 / steps:
        t_new = min(1.0, t + h)
        aim = (1.0 - t_new) * e0
        kept = plant.shape.copy()
        w = g.copy()
        ok = False
        for _ in range(max_iter):
            q = settle(w)
            if not getattr(plant, "converged", True):
                break
            if abs(plant.length() / plant.rest_length() - lengths[-1]) > max_jump:
                break  # another equilibrium: not the loop's continuous path
            r = controller.error(q[servoed], x_star) - aim
            Js = plant_jacobian(plant, controller)
            if np.abs(r).max() <= tol:
                ok = True
                break
            try:
                w = w + P @ np.linalg.solve(Js @ P, -r)
            except np.linalg.LinAlgError:
                break
        if not ok:
            plant.shape = kept
            h /= 2.0
            continue
        g, t = w, t_new
        h = min(2.0 * h, 1.0 / steps)
        states.append(g.reshape(shape).copy())
        lengths.append(plant.length() / plant.rest_length())
        rates.append(convergence_rates(Js, J, K))
    error = float(np.linalg.norm(controller.error(plant.shape[servoed], x_star)))
    return SliceReport(
        reached=float(t),
        states=np.array(states),
        lengths=np.array(lengths),
        rates=np.array(rates),
        error=error,
    )
