r"""Shape servoing of a rod in space: laws (11) and (13) of the paper, in 3-D.

The law is the planar one, ``v = -K J^+ e_s`` with the error (10)
``e_s = q_s - q_s*`` stacked ``[x1, y1, z1, x2, ...]`` over the servoed nodes,
and the constant servo Jacobian J_sg of the 3-D model
(:func:`asap.space.servo_jacobian_3d`), computed once from the rest shape:

* **law (11), position grippers**: ``v_g = -k J_sg^+ e_s``, one row
  ``[v_x, v_y, v_z]`` [m/s] per gripped node;
* **law (13), pose grippers**: each gripper holds two consecutive nodes and
  sets its pose; its velocity is the twist ``[v, omega]`` (``v`` the velocity
  of the midpoint of its two nodes [m/s], ``omega`` its angular velocity in the
  world frame [rad/s]), and ``v_p = -k (J_sg J_gp)^+ e_s`` with J_gp of eq. (12)
  in 3-D (:func:`asap.space.gripper_poses_jacobian_3d`) at the current
  positions of the gripped nodes.

**The gripper's spin about its own axis.** Turning a pose gripper about the line
through its two nodes moves neither node, so that column combination of J_gp,
and of ``J_sp = J_sg J_gp``, is zero: J_sp is rank deficient by construction,
one direction per gripper. The law inverts J_sp on the other five directions
of each gripper's twist (``J_sp^+ = B (J_sp B)^+`` with ``B`` an orthonormal
basis of them, exactly the pseudo-inverse of J_sp), so that the damped inverse
of :func:`asap.control.inverse.damped_pinv` sees only the rank deficiency that
the grasp and the servoed nodes cause, and :attr:`ShapeController3D.last_condition`
reports it. The commanded spin about the axis is always zero.

**The model's own rod.** :class:`ASAPRod3D` places the gripped and anchored
nodes and lets the others settle where the model's energy ``-1/2 q^T A3 q``
is least, the equilibrium behind eq. (9). It is the 3-D counterpart of
:class:`asap.plants.ASAPRod`: the simplest rod to close the loop on (the
constant J_sg is its exact derivative), not a physical rod.

Bad input raises ``ValueError`` with a sentence naming the argument.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import (
    as_array,
    as_gain,
    as_nodes,
    as_optional_positive,
    as_positive,
    as_real_array,
    disjoint,
    frozen,
    keeps_read_only,
)
from ..control.inverse import DAMPING, damped_pinv
from .jacobian import gripper_poses_jacobian_3d, servo_jacobian_3d
from .model import ASAPModel3D, _as_points3

__all__ = ["ASAPRod3D", "ShapeController3D", "limit_command_3d"]


def limit_command_3d(
    v: ArrayLike, max_speed: float | None, max_rate: float | None = None
) -> NDArray[np.float64]:
    """Scale a 3-D command down, one factor for all grippers, to the robot's speed limits.

    The 3-D counterpart of :func:`asap.control.limit_command` for the commands
    of laws (11) and (13) in space: no gripper's linear velocity exceeds
    ``max_speed`` in norm, no pose gripper's angular velocity exceeds
    ``max_rate`` in norm, and the whole command is multiplied by one factor in
    ``(0, 1]``, so the direction of ``J^+ e_s`` is kept.

    Parameters
    ----------
    v : array_like
        ``(n_g, 3)`` rows ``[v_x, v_y, v_z]`` (law (11)) or ``(n_e, 6)`` twists
        ``[v_x, v_y, v_z, omega_x, omega_y, omega_z]`` (law (13)).
    max_speed : float or None
        Largest linear speed [m/s]; None for none.
    max_rate : float or None, optional
        Largest angular speed [rad/s] (twists only); None for none.

    Returns
    -------
    numpy.ndarray
        The scaled command, of the shape of ``v``.

    Raises
    ------
    ValueError
        If ``v`` is not a finite ``(k, 3)`` or ``(k, 6)`` array, or a limit is neither
        None nor a positive finite number.
    """
    u = as_array(v, "the command v")
    if u.ndim != 2 or u.shape[1] not in (3, 6):
        raise ValueError(
            "the command v must have one row [v_x, v_y, v_z] per position gripper or "
            f"[v_x, v_y, v_z, omega_x, omega_y, omega_z] per pose gripper, got shape {u.shape}"
        )
    max_speed = as_optional_positive(max_speed, "max_speed")
    max_rate = as_optional_positive(max_rate, "max_rate")
    return u * _limit_factor(u, max_speed, max_rate)


def _limit_factor(v: np.ndarray, max_speed: float | None, max_rate: float | None) -> float:
    scale = 1.0
    if max_speed is not None:
        speed = float(np.linalg.norm(v[:, :3], axis=1).max(initial=0.0))
        if speed > max_speed:
            scale = min(scale, max_speed / speed)
    if max_rate is not None and v.shape[1] == 6:
        rate = float(np.linalg.norm(v[:, 3:], axis=1).max(initial=0.0))
        if rate > max_rate:
            scale = min(scale, max_rate / rate)
    return scale


def _as_model(model: object, closed: object, twist: object) -> ASAPModel3D:
    """The model, built from a rest shape if need be; a given model's settings are kept."""
    if isinstance(model, ASAPModel3D):
        for name, value, own in (("closed", closed, model.closed), ("twist", twist, model.twist)):
            if value is not None and value != own:
                raise ValueError(
                    f"{name}={value!r} was given with a model built with {name}={own!r}: "
                    f"the model's {name} is the one used (give the rest shape, or build "
                    f"ASAPModel3D(rest, {name}={value!r}))"
                )
        return model
    if isinstance(model, (str, bytes)) or model is None:
        raise ValueError(
            "model must be an asap.space.ASAPModel3D or an (n, 3) rest shape [m], "
            f"got {model!r:.60}"
        )
    return ASAPModel3D(
        model, closed=False if closed is None else closed, twist=0.0 if twist is None else twist
    )


def _as_pairs(grippers: object, n: int, closed: bool) -> list[tuple[int, int]]:
    """Pose grippers: pairs of consecutive nodes, no node held twice."""
    if isinstance(grippers, (str, bytes)):
        raise ValueError(f"grippers must be a list of node pairs (i, i+1), got {grippers!r}")
    try:
        pairs = [tuple(p) for p in grippers]  # type: ignore[union-attr]
    except TypeError as exc:
        raise ValueError(
            f"grippers must be a list of node pairs (i, i+1), got {grippers!r:.60}"
        ) from exc
    if not pairs:
        raise ValueError("grippers is empty: give at least one pair of consecutive nodes (i, i+1)")
    out: list[tuple[int, int]] = []
    for p in pairs:
        if len(p) != 2:
            raise ValueError(f"gripper {p!r} must hold exactly two consecutive nodes (i, i+1)")
        i, j = as_nodes(p, "gripper", n)
        if not (abs(i - j) == 1 or (closed and abs(i - j) == n - 1)):
            raise ValueError(
                f"gripper ({i}, {j}) does not hold two consecutive nodes: a pose gripper "
                "holds a pair (i, i+1) (or (n-1, 0) across the seam of a ring)"
            )
        for k in (i, j):
            if any(k in q for q in out):
                raise ValueError(f"grippers: node {k} is held by two grippers")
        out.append((i, j))
    return out


def _spin_free_basis(pairs: np.ndarray) -> np.ndarray:
    """``B`` ``(6 n_e, 5 n_e)``: per gripper, the translations and the two rotations
    about axes orthogonal to the line through its nodes (orthonormal columns)."""
    ne = len(pairs)
    B = np.zeros((6 * ne, 5 * ne))
    for h, (g1, g2) in enumerate(pairs):
        d = g2 - g1
        length = float(np.linalg.norm(d))
        if not length > 0:
            raise ValueError(
                f"grip_nodes: the two nodes of gripper {h} are at the same place, so the "
                "gripper has no axis"
            )
        u = d / length
        a = np.cross(u, np.eye(3)[int(np.argmin(np.abs(u)))])
        a /= np.linalg.norm(a)
        b = np.cross(u, a)
        B[6 * h : 6 * h + 3, 5 * h : 5 * h + 3] = np.eye(3)
        B[6 * h + 3 : 6 * h + 6, 5 * h + 3] = a
        B[6 * h + 3 : 6 * h + 6, 5 * h + 4] = b
    return B


@keeps_read_only
class ShapeController3D:
    """Shape servoing of a rod in space: law (11) or law (13) of the paper, in 3-D.

    ``v = -K J^+ e_s`` with the error (10) ``e_s = q_s - q_s*`` over the servoed
    nodes (x, y, z of each) and the constant J_sg of eq. (9) in 3-D, computed
    once from the rest shape (:func:`asap.space.servo_jacobian_3d`, with the
    anchored nodes in the gripped set at zero velocity):

    * ``gripped`` nodes held by position grippers: law (11),
      ``v_g = -K J_sg^+ e_s``, one row ``[v_x, v_y, v_z]`` per gripped node;
    * ``grippers``, pairs of consecutive nodes each held by a pose gripper:
      law (13), ``v_p = -K (J_sg J_gp)^+ e_s`` with J_gp of eq. (12) in 3-D at
      the current positions of the gripped nodes, one twist
      ``[v_x, v_y, v_z, omega_x, omega_y, omega_z]`` per gripper (``v`` the
      velocity of the midpoint of its two nodes, ``omega`` in the world frame).
      The pseudo-inverse leaves out the spin about the gripper's own axis, which
      moves no node (:mod:`asap.space.control`).

    Parameters
    ----------
    model : ASAPModel3D or array_like
        The offline model of the rod, or its ``(n, 3)`` rest shape [m] (the model is
        then built with ``closed`` and ``twist``).
    servoed : sequence of int
        The servoed (measured) nodes; rows of the error follow this order.
    gripped : sequence of int, optional
        Nodes held by position grippers (law (11)).
    grippers : sequence of (int, int), optional
        Pairs of consecutive nodes, each held by a pose gripper (law (13)); give
        exactly one of ``gripped`` and ``grippers``.
    anchored : sequence of int, optional
        Nodes fixed in place.
    closed : bool, optional
        A closed ring, for a rest shape (a model keeps its own; default False).
    twist : float, optional
        The model's twist weight ``beta >= 0``, for a rest shape (a model keeps its
        own; default 0, the paper's model). A curved rest shape in space is pinned
        only with ``twist > 0`` (:mod:`asap.space.model`).
    gain : float or array_like, optional
        A positive scalar k, or a positive-definite matrix K (or its diagonal) of
        the size of the stacked command (3 per position gripper, 6 per pose gripper).
    damping : float, optional
        The damped inverse's relative threshold in ``[0, 1)``
        (:func:`asap.control.inverse.damped_pinv`); 0 gives the plain pseudo-inverse.
    max_speed : float, optional
        Largest linear speed of any gripper [m/s] (:func:`limit_command_3d`).
    max_rate : float, optional
        Largest angular speed of any pose gripper [rad/s]; not used by law (11).

    Raises
    ------
    ValueError
        For any invalid input (shapes, non-finite numbers, unknown or overlapping
        nodes, a pose gripper whose nodes are not consecutive, a non-positive gain)
        or a grasp that does not pin the rod, with a sentence naming it.

    Examples
    --------
    >>> import numpy as np
    >>> from asap.space.control import ShapeController3D
    >>> rest = np.c_[np.linspace(0.0, 1.0, 21), np.zeros(21), np.zeros(21)]
    >>> ctrl = ShapeController3D(rest, [10], gripped=[0, 20])
    >>> # the middle node 1 cm too high: both ends move down at 1 cm/s
    >>> ctrl.velocity(rest[[10]] + [0.0, 0.0, 0.01], rest[[10]]).round(4) + 0.0
    array([[ 0.  ,  0.  , -0.01],
           [ 0.  ,  0.  , -0.01]])
    """

    def __init__(
        self,
        model: ASAPModel3D | ArrayLike,
        servoed: Sequence[int],
        gripped: Sequence[int] | None = None,
        grippers: Sequence[tuple[int, int]] | None = None,
        anchored: Sequence[int] = (),
        *,
        closed: bool | None = None,
        twist: float | None = None,
        gain: float | ArrayLike = 1.0,
        damping: float = DAMPING,
        max_speed: float | None = None,
        max_rate: float | None = None,
    ) -> None:
        m = _as_model(model, closed, twist)
        n = m.n
        if (gripped is None or _is_empty(gripped)) == (grippers is None or _is_empty(grippers)):
            raise ValueError(
                "give exactly one of gripped= (position grippers, law (11)) or grippers= "
                "(pose grippers holding pairs of consecutive nodes, law (13))"
            )
        sv = as_nodes(servoed, "servoed", n)
        pairs = _as_pairs(grippers, n, m.closed) if grippers is not None else []
        held = [i for p in pairs for i in p] if pairs else as_nodes(gripped, "gripped", n)
        an = as_nodes(anchored, "anchored", n, allow_empty=True)
        disjoint(servoed=sv, gripped=held, anchored=an)
        self._model = m
        self._servoed = tuple(sv)
        self._held = tuple(held)
        self._pairs = tuple(pairs)
        self._anchored = tuple(an)
        self._law = 13 if pairs else 11
        size = 6 * len(pairs) if pairs else 3 * len(held)
        self._gain = frozen(as_gain(gain, size, "the stacked gripper velocities"))
        self._damping = as_positive(damping, "damping", allow_zero=True)
        if self._damping >= 1:
            raise ValueError(
                f"damping is a fraction of the largest singular value: use [0, 1), got {damping!r}"
            )
        self._max_speed = as_optional_positive(max_speed, "max_speed")
        self._max_rate = as_optional_positive(max_rate, "max_rate")
        J = servo_jacobian_3d(m, list(held) + list(an), list(sv))
        #: J_sg of eq. (9) in 3-D: servoed-node per gripped-node velocity (anchors excluded)
        self._J_sg = frozen(np.ascontiguousarray(J[:, : 3 * len(held)]))
        self._kpinv: NDArray[np.float64] | None = None
        self._kpinv_condition = float("nan")
        if self._law == 11:
            P, self._kpinv_condition = damped_pinv(self._J_sg, self._damping)
            self._kpinv = frozen(-self._gain @ P)
        self._condition = float("nan")

    # -- what it is ------------------------------------------------------------------
    @property
    def model(self) -> ASAPModel3D:
        """The offline model the Jacobian was computed from."""
        return self._model

    @property
    def rest(self) -> NDArray[np.float64]:
        """The rest shape ``(n, 3)`` (read-only)."""
        return self._model.rest

    @property
    def closed(self) -> bool:
        return self._model.closed

    @property
    def law(self) -> int:
        """11 (position grippers) or 13 (pose grippers)."""
        return self._law

    @property
    def servoed(self) -> list[int]:
        return list(self._servoed)

    @property
    def gripped(self) -> list[int]:
        """The nodes the grippers hold, gripper by gripper (both nodes of each pose gripper)."""
        return list(self._held)

    @property
    def grippers(self) -> list[tuple[int, int]] | None:
        """The pose grippers' node pairs (None for law (11))."""
        return list(self._pairs) if self._pairs else None

    @property
    def anchored(self) -> list[int]:
        return list(self._anchored)

    @property
    def gain(self) -> NDArray[np.float64]:
        """The gain matrix K (read-only; fixed at construction)."""
        return self._gain

    @property
    def damping(self) -> float:
        """Relative threshold of the damped inverse (0: plain pseudo-inverse)."""
        return self._damping

    @property
    def max_speed(self) -> float | None:
        return self._max_speed

    @property
    def max_rate(self) -> float | None:
        return self._max_rate

    @property
    def J_sg(self) -> NDArray[np.float64]:
        """J_sg of eq. (9) in 3-D, ``(3 n_s, 3 n_held)`` (read-only; anchors excluded)."""
        return self._J_sg

    @property
    def last_condition(self) -> float:
        """``sigma_min / sigma_max`` of the Jacobian the last :meth:`velocity` call inverted.

        For law (13), of ``J_sp`` without the grippers' spins about their own axes.
        Below :attr:`damping` the command was damped. NaN before the first call.
        """
        return self._condition

    # -- what it computes --------------------------------------------------------------
    def _servoed_positions(self, q: object, name: str) -> NDArray[np.float64]:
        return _as_points3(q, name, n=len(self._servoed))

    def error(self, q_s: ArrayLike, q_sd: ArrayLike) -> NDArray[np.float64]:
        """The servoing error of eq. (10) in 3-D, ``e_s = q_s - q_s*``, flattened ``(3 n_s,)``.

        Parameters
        ----------
        q_s : array_like
            Current servoed positions ``(n_s, 3)`` [m] (rows follow ``servoed``).
        q_sd : array_like
            Their targets ``(n_s, 3)`` [m].

        Returns
        -------
        numpy.ndarray
            ``[x1 - x1*, y1 - y1*, z1 - z1*, x2 - x2*, ...]``.
        """
        q = self._servoed_positions(q_s, "servoed positions q_s")
        t = self._servoed_positions(q_sd, "targets q_sd")
        return (q - t).ravel()

    def _grip_nodes(self, grip_nodes: object) -> NDArray[np.float64]:
        ne = len(self._pairs)
        if grip_nodes is None:
            raise ValueError(
                f"law (13) needs grip_nodes, the ({ne}, 2, 3) positions of each pose "
                "gripper's two nodes"
            )
        raw = as_real_array(grip_nodes, "grip_nodes", "3D points")
        if raw.shape == (2 * ne, 3):
            raw = raw.reshape(ne, 2, 3)
        if raw.shape != (ne, 2, 3):
            raise ValueError(
                f"grip_nodes must have shape ({ne}, 2, 3), the two nodes [x, y, z] of each "
                f"pose gripper in the order of grippers (or ({2 * ne}, 3)), got "
                f"{np.shape(grip_nodes)}"
            )
        if not np.all(np.isfinite(raw)):
            raise ValueError("grip_nodes contains a NaN or infinite value")
        return raw

    def grip_nodes(self, shape: ArrayLike) -> NDArray[np.float64]:
        """The positions ``(n_e, 2, 3)`` of each pose gripper's two nodes in a full shape.

        What :meth:`velocity` takes for law (13), read from an ``(n, 3)`` shape.

        Parameters
        ----------
        shape : array_like
            ``(n, 3)`` shape of the whole rod [m].

        Returns
        -------
        numpy.ndarray
            ``(n_e, 2, 3)``, gripper by gripper, in the order of each pair.
        """
        if self._law != 13:
            raise ValueError("grip_nodes only apply to pose grippers (law (13))")
        q = _as_points3(shape, "shape", n=self._model.n)
        return q[np.array(self._pairs)]

    def jacobian(self, grip_nodes: ArrayLike | None = None) -> NDArray[np.float64]:
        """The Jacobian of the law: J_sg (law (11)) or ``J_sp = J_sg J_gp`` (law (13), eq. (12)).

        Parameters
        ----------
        grip_nodes : array_like, optional
            ``(n_e, 2, 3)`` current positions of each pose gripper's two nodes [m];
            needed by law (13).

        Returns
        -------
        numpy.ndarray
            ``(3 n_s, 3 n_g)`` or ``(3 n_s, 6 n_e)``.
        """
        if self._law == 11:
            return self._J_sg
        return self._J_sg @ gripper_poses_jacobian_3d(self._grip_nodes(grip_nodes))

    def velocity(
        self, q_s: ArrayLike, q_sd: ArrayLike, grip_nodes: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """The commanded gripper velocities: law (11) or law (13) of the paper, in 3-D.

        Law (11): ``v_g = -K J_sg^+ e_s``. Law (13): ``v_p = -K (J_sg J_gp)^+ e_s``
        with J_gp at ``grip_nodes``. Then scaled down by one factor to
        ``max_speed`` and ``max_rate`` (:func:`limit_command_3d`).

        Parameters
        ----------
        q_s : array_like
            Current servoed positions ``(n_s, 3)`` [m] (rows follow ``servoed``).
        q_sd : array_like
            Their targets ``(n_s, 3)`` [m].
        grip_nodes : array_like, optional
            ``(n_e, 2, 3)`` current positions of each pose gripper's two nodes [m]
            (:meth:`grip_nodes` reads them from a full shape); needed by law (13).

        Returns
        -------
        numpy.ndarray
            ``(n_g, 3)`` rows ``[v_x, v_y, v_z]`` [m/s] (law (11)) or ``(n_e, 6)``
            twists ``[v_x, v_y, v_z, omega_x, omega_y, omega_z]`` [m/s, rad/s]
            (law (13)).
        """
        e = self.error(q_s, q_sd)
        if self._law == 11:
            assert self._kpinv is not None
            v = (self._kpinv @ e).reshape(-1, 3)
            self._condition = self._kpinv_condition
        else:
            g = self._grip_nodes(grip_nodes)
            B = _spin_free_basis(g)
            J = self._J_sg @ gripper_poses_jacobian_3d(g)
            P, self._condition = damped_pinv(J @ B, self._damping)
            v = (-self._gain @ (B @ (P @ e))).reshape(-1, 6)
        if self._max_speed is None and self._max_rate is None:
            return v
        return v * _limit_factor(v, self._max_speed, self._max_rate)

    def __repr__(self) -> str:
        roles = f"grippers={list(self._pairs)}" if self._pairs else f"gripped={list(self._held)}"
        anchored = f", anchored={list(self._anchored)}" if self._anchored else ""
        return (
            f"ShapeController3D(law {self._law}, servoed={list(self._servoed)}, {roles}"
            f"{anchored}, {self._model!r})"
        )


def _is_empty(nodes: object) -> bool:
    try:
        return len(nodes) == 0  # type: ignore[arg-type]
    except TypeError:
        return False


@keeps_read_only
class ASAPRod3D:
    """The model's own rod in space: the shape minimising the 3-D ASAP energy (eq. (1) in 3-D).

    With the constrained (gripped and anchored) nodes placed at ``q_g``, the
    other nodes settle where ``-1/2 q^T A3 q`` is least, ``A_uu q_u = -A_ug q_g``:
    the equilibrium behind eq. (9), the 3-D counterpart of
    :class:`asap.plants.ASAPRod`. The map is linear and computed once (the
    equilibrium map of :func:`asap.space.servo_jacobian_3d` over every free
    node), so on this rod the constant J_sg of laws (11) and (13) is exact. It
    is the model itself, not a physical rod: the simplest rod to close the loop
    on.

    Parameters
    ----------
    model : ASAPModel3D
        The model of the rod (with ``twist > 0`` for a curved rest shape).
    constrained : sequence of int
        The nodes placed by :meth:`equilibrium` (gripped and anchored), in the
        order their positions are given.

    Raises
    ------
    ValueError
        If ``model`` is not an ASAPModel3D, the nodes are invalid, or they do not
        pin the rod's shape.
    """

    def __init__(self, model: ASAPModel3D, constrained: Sequence[int]) -> None:
        if not isinstance(model, ASAPModel3D):
            raise ValueError(f"model must be an asap.space.ASAPModel3D, got {type(model).__name__}")
        c = as_nodes(constrained, "constrained", model.n)
        free = np.setdiff1d(np.arange(model.n), c)
        self._model = model
        self._constrained = tuple(c)
        self._free = frozen(free)
        self._map = (
            frozen(servo_jacobian_3d(model, c, [int(i) for i in free])) if free.size else None
        )

    @property
    def model(self) -> ASAPModel3D:
        return self._model

    @property
    def n(self) -> int:
        return self._model.n

    @property
    def constrained(self) -> list[int]:
        """The placed nodes, in the order of :meth:`equilibrium`'s positions."""
        return list(self._constrained)

    @property
    def free(self) -> NDArray[np.int_]:
        """The nodes that settle (read-only)."""
        return self._free

    def equilibrium(self, placed: ArrayLike) -> NDArray[np.float64]:
        """The shape ``(n, 3)`` of least model energy with the constrained nodes placed.

        ``q_u = -A_uu^-1 A_ug q_g`` (the equilibrium of eq. (9) in 3-D).

        Parameters
        ----------
        placed : array_like
            ``(len(constrained), 3)`` positions of the constrained nodes [m].

        Returns
        -------
        numpy.ndarray
            ``(n, 3)`` shape of the whole rod [m].
        """
        p = _as_points3(
            placed, "placed (the constrained nodes' positions)", n=len(self._constrained)
        )
        q = np.empty((self.n, 3))
        q[list(self._constrained)] = p
        if self._map is not None:
            q[self._free] = (self._map @ p.ravel()).reshape(-1, 3)
        return q

    def __repr__(self) -> str:
        return f"ASAPRod3D({self._model!r}, constrained={list(self._constrained)})"
