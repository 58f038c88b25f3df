"""The control law ``v = -K J^+ e`` of eqs. (11) and (13), written once.

:class:`ShapeController` is the law. Where its Jacobian comes from is a
*Jacobian source* (:mod:`asap.control.sources`): by default the paper's
constant offline ASAP Jacobian J_sg of eq. (9). For pose grippers (law (13))
a source gives the Jacobian with respect to the gripper poses, ``J_sp = J_sg
J_gp(beta)`` with J_gp of eq. (12); for a feature other than the servoed
positions (points between nodes, a pose) the law premultiplies the feature's
Jacobian (:mod:`asap.features`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import (
    as_array,
    as_gain,
    as_nodes,
    as_optional_positive,
    as_points,
    as_positive,
    as_rest,
    frozen,
    keeps_read_only,
)
from ..features import Feature, Points, Positions, make_feature
from ..jacobian import gripper_poses_jacobian
from ..rig import Rig
from .inverse import DAMPING, damped_pinv
from .sources import OfflineASAP

__all__ = ["JacobianSource", "ShapeController", "limit_command"]

_F64 = np.dtype(float)
_ND = np.ndarray


@runtime_checkable
class JacobianSource(Protocol):
    """Where the law's Jacobian comes from.

    ``jacobian(q_s, gripper_state)`` is the Jacobian of the servoed node
    coordinates (stacked ``[x1, y1, ...]``) with respect to the actuated
    coordinates: the gripped-node coordinates (law (11)) or the gripper poses
    ``[x, y, beta]`` (law (13)). A source may also have

    * ``observe(shape, gripper_state)``: called by :func:`asap.simulate` every
      step with the (noisy, delayed) sensed full shape and the grippers' state;
    * ``error(e)``: called by the law with the error vector it is about to act on.

    ``constant`` says the Jacobian never changes (the law then forms ``-K J^+``
    once); ``senses_whole_rod`` says the source needs every node measured at
    run time.
    """

    rig: Rig
    servoed: tuple[int, ...]
    constant: bool
    senses_whole_rod: bool

    def jacobian(
        self, q_s: NDArray[np.float64], gripper_state: NDArray[np.float64] | None
    ) -> NDArray[np.float64]:
        """The Jacobian at the sensed servoed positions and the grippers' state."""


def limit_command(
    v: NDArray[np.float64], max_speed: float | None, max_rate: float | None
) -> NDArray[np.float64]:
    """Scale a command down, one factor for all grippers, to the robot's speed limits.

    No gripper exceeds ``max_speed`` (linear) or ``max_rate`` (angular, pose
    grippers); the direction of the commanded motion, that is of ``J^+ e`` in
    laws (11) and (13), is kept.

    Parameters
    ----------
    v : numpy.ndarray
        ``(n_g, 2)`` or ``(n_e, 3)`` command.
    max_speed, max_rate : float or None
        The limits [m/s, rad/s]; None for none.

    Returns
    -------
    numpy.ndarray
        The scaled command.

    Raises
    ------
    ValueError
        If ``v`` is not a finite ``(k, 2)`` or ``(k, 3)`` array of real numbers, or a
        limit is neither None nor a positive finite number.
    """
    if not (isinstance(v, np.ndarray) and v.ndim == 2 and v.shape[1] in (2, 3)):
        v = as_array(v, "the command v")
        if v.ndim != 2 or v.shape[1] not in (2, 3):
            raise ValueError(
                "the command v must have one row [v_x, v_y] per position gripper or "
                f"[v_x, v_y, omega] per pose gripper, got shape {v.shape}"
            )
    max_speed = as_optional_positive(max_speed, "max_speed")
    max_rate = as_optional_positive(max_rate, "max_rate")
    scale = 1.0
    if max_speed is not None:
        sp = float(np.hypot(v[:, 0], v[:, 1]).max(initial=0.0))
        if sp > max_speed:
            scale = min(scale, max_speed / sp)
    if max_rate is not None and v.shape[1] == 3:
        rate = float(np.abs(v[:, 2]).max(initial=0.0))
        if rate > max_rate:
            scale = min(scale, max_rate / rate)
    return v * scale


@keeps_read_only
class ShapeController:
    """Proportional shape servoing, ``v = -K J^+ e`` (eqs. (11) and (13)).

    With the default source this is the paper's controller: J_sg of eq. (9)
    computed once, offline, from the rest shape, and at run time only the
    servoed positions (and, for law (13), the gripper poses the robot knows)
    are needed. The grasp is a :class:`asap.Rig`:

    * its ``gripped`` nodes are held by position grippers; law (11),
      ``v_g = -k_g J_sg^+ e_s``, returns one ``[v_x, v_y]`` row per gripped node;
    * its ``grippers`` are pairs of adjacent nodes ``(i, i+1)``, each held by one
      gripper that also sets its orientation; law (13),
      ``v_p = -k_p J_sp^+ e_s`` with ``J_sp = J_sg J_gp`` and J_gp of eq. (12),
      returns one ``[v_x, v_y, omega]`` row per gripper;
    * its ``anchored`` nodes are fixed: the paper's gripped set with zero velocity.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    servoed : sequence of int
        The servoed (measured) nodes; rows of the error follow this order.
    rig : Rig
        The grasp (a ring rig for a closed rod).
    gain : float or array_like, optional
        A positive scalar, or a positive-definite matrix (or its diagonal) of the
        size of the stacked velocity vector (2 per position gripper, 3 per pose
        gripper). Fixed at construction (a copy is kept, read-only).
    feature : {"position", "pose"}, optional
        ``"position"``: the servoed positions, error (10). ``"pose"``: the pose
        ``[x, y, beta]`` of the point between two adjacent servoed nodes (the
        paper's experiments 1-3); the target is then ``[x, y, beta]``.
    weights : array_like, optional
        ``(p, n_s)`` matrix W (position feature only): servo ``p`` points
        ``W @ q_s`` (e.g. markers between two nodes, :func:`asap.rod_points`).
    source : JacobianSource, optional
        Where the Jacobian comes from (:mod:`asap.control.sources`); default the
        offline ASAP Jacobian :class:`asap.control.OfflineASAP`.
    damping : float, optional
        The singularity-robust inverse's relative threshold
        (:func:`asap.control.inverse.damped_pinv`): singular values of J below
        ``damping * sigma_max`` are damped, so commands stay bounded and
        continuous through singularities; above it the law is exactly ``J^+``.
        0 gives the plain pseudo-inverse.
    max_speed, max_rate : float, optional
        Speed limits of the command [m/s, rad/s] (:func:`limit_command`: the whole
        command is scaled down, its direction kept).

    Raises
    ------
    ValueError
        For any invalid input, with a sentence naming it.

    Examples
    --------
    >>> import numpy as np, asap
    >>> rest = asap.straight_rod(21, 1.0)
    >>> ctrl = asap.ShapeController(rest, [10], asap.Rig(gripped=[0, 20]))
    >>> # the middle node 1 cm too high: both ends move down at 1 cm/s
    >>> ctrl.velocity(rest[[10]] + [0.0, 0.01], rest[[10]]).round(4)
    array([[ 0.  , -0.01],
           [ 0.  , -0.01]])
    """

    def __init__(
        self,
        rest: ArrayLike,
        servoed: Sequence[int],
        rig: Rig,
        *,
        gain: float | ArrayLike = 1.0,
        feature: str = "position",
        weights: ArrayLike | None = None,
        source: JacobianSource | None = None,
        damping: float = DAMPING,
        max_speed: float | None = None,
        max_rate: float | None = None,
    ) -> None:
        if not isinstance(rig, Rig):
            raise ValueError(
                f"rig must be an asap.Rig (e.g. asap.Rig(gripped=[0, 19]) or "
                f"asap.Rig.both_ends(20)), got {type(rig).__name__}"
            )
        c = as_rest(rest, rig.closed)
        servoed_list = as_nodes(servoed, "servoed", len(c))
        c = rig.check(c, servoed=servoed_list)
        self._rest = frozen(c)
        self._rig = rig
        self._servoed = tuple(servoed_list)
        self._feature = make_feature(feature, servoed_list, weights)
        self._gain = frozen(as_gain(gain, rig.state_size, "the stacked gripper velocities"))
        self._grip_lengths = frozen(rig.grip_lengths(c))
        if source is None:
            source = OfflineASAP(c, rig, servoed_list)
        elif not isinstance(source, JacobianSource):
            raise ValueError(
                "source must be a Jacobian source (asap.OfflineASAP, asap.DiminishingRigidity, "
                f"... or an object with rig, servoed, constant, senses_whole_rod and jacobian), "
                f"got {type(source).__name__}"
            )
        elif source.rig != rig or tuple(source.servoed) != self._servoed:
            raise ValueError(
                "the Jacobian source was built for another grasp or other servoed nodes: "
                f"source rig {source.rig}, servoed {tuple(source.servoed)}; controller rig {rig}, "
                f"servoed {self._servoed}"
            )
        self._source = source
        self._damping = as_positive(damping, "damping", allow_zero=True)
        if self._damping >= 1:
            raise ValueError(
                f"damping is a fraction of the largest singular value: use [0, 1), got {damping!r}"
            )
        self._max_speed = as_optional_positive(max_speed, "max_speed")
        self._max_rate = as_optional_positive(max_rate, "max_rate")
        self._kpinv: NDArray[np.float64] | None = None
        self._kpinv_condition = float("nan")
        self._condition: float | None = float("nan")
        self._condition_state = None
        self._step = (
            OfflineStep.build(source, self._feature, self._gain, self._damping)
            if isinstance(self._feature, Positions)
            else None
        )

    # -- what it is ------------------------------------------------------------------
    @property
    def rest(self) -> NDArray[np.float64]:
        """The rest shape (read-only)."""
        return self._rest

    @property
    def rig(self) -> Rig:
        """The grasp."""
        return self._rig

    @property
    def source(self) -> JacobianSource:
        """Where the Jacobian comes from."""
        return self._source

    @property
    def closed(self) -> bool:
        return self._rig.closed

    @property
    def law(self) -> int:
        """11 (position grippers) or 13 (pose grippers)."""
        return self._rig.law

    @property
    def servoed(self) -> list[int]:
        return list(self._servoed)

    @property
    def gripped(self) -> list[int]:
        """The nodes the grippers hold (both nodes of each pose gripper)."""
        return list(self._rig.held)

    @property
    def grippers(self) -> list[tuple[int, int]] | None:
        """The pose grippers' node pairs (None for law (11))."""
        return list(self._rig.grippers) if self._rig.grippers else None

    @property
    def anchored(self) -> list[int]:
        return list(self._rig.anchored)

    @property
    def grip_lengths(self) -> NDArray[np.float64]:
        """Rest distance between each pose gripper's two nodes (empty for law (11))."""
        return self._grip_lengths

    @property
    def gain(self) -> NDArray[np.float64]:
        """The gain matrix K (read-only; fixed at construction)."""
        return self._gain

    @property
    def feature(self) -> str:
        """``"position"`` or ``"pose"``."""
        return self._feature.kind

    @property
    def features(self) -> Feature:
        """The feature object (error and Jacobian of what is servoed)."""
        return self._feature

    @property
    def weights(self) -> NDArray[np.float64] | None:
        return self._feature.weights if isinstance(self._feature, Points) else None

    @property
    def J_sg(self) -> NDArray[np.float64]:
        """J_sg of eq. (9) (servoed-node per gripped-node velocity), for the offline ASAP source."""
        J = getattr(self._source, "J_sg", None)
        if J is None:
            raise AttributeError(f"the {type(self._source).__name__} source has no constant J_sg")
        return J

    @property
    def damping(self) -> float:
        """Relative threshold of the singularity-robust inverse (0: plain pseudo-inverse)."""
        return self._damping

    @property
    def last_condition(self) -> float:
        """``sigma_min / sigma_max`` of the Jacobian the last :meth:`velocity` call inverted.

        Below :attr:`damping` the command was damped. NaN before the first call.
        """
        if self._condition is None:  # the lean step ran: computed on request
            J = self.jacobian(self._condition_state)
            s = np.linalg.svd(J, compute_uv=False)
            self._condition = float(s[-1] / s[0]) if s[0] > 0 else 0.0
        return self._condition

    @property
    def sensed_nodes(self) -> int:
        """How many nodes the controller must measure at run time."""
        return len(self._rest) if self._source.senses_whole_rod else len(self._servoed)

    @property
    def n_features(self) -> int:
        """Length of the error vector: 2 per servoed node (or point), or 3 for a pose."""
        return self._feature.size

    # -- what it computes --------------------------------------------------------------
    def _servoed_positions(
        self, q_s: object, name: str = "servoed positions q_s"
    ) -> NDArray[np.float64]:
        # fast path for the common, valid input; as_points explains anything else
        if type(q_s) is _ND and q_s.shape == (len(self._servoed), 2) and q_s.dtype == float:
            if np.isfinite(q_s).all():
                return q_s
        return as_points(q_s, name, n=len(self._servoed))

    def points(self, q_s: ArrayLike) -> NDArray[np.float64]:
        """The servoed points ``(p, 2)``: ``W @ q_s`` with ``weights``, else ``q_s`` itself."""
        return self._feature.points(self._servoed_positions(q_s))

    def error(self, q_s: ArrayLike, q_sd: ArrayLike) -> NDArray[np.float64]:
        """The servoing error: eq. (10) ``e_s = q_s - q_sd`` (flattened; ``W q_s - q_sd`` with
        ``weights``), or for a pose feature ``[x - x_d, y - y_d, wrap(beta - beta_d)]``
        (error_beta of Sect. V-B)."""
        q = self._servoed_positions(q_s)
        if isinstance(self._feature, Positions):
            return self._feature.error(q, self._servoed_positions(q_sd, "targets q_sd"))
        return self._feature.error(q, self._feature.check_target(q_sd))

    def _state(self, gripper_poses: object) -> NDArray[np.float64] | None:
        if self._rig.law == 11:
            return None
        if gripper_poses is None:
            raise ValueError("law (13) needs gripper_poses, the (n_e, 3) array of [x, y, beta]")
        ne = self._rig.n_grippers
        try:
            poses = as_array(gripper_poses, "gripper_poses")
        except ValueError as exc:
            if "NaN" in str(exc):
                raise ValueError("gripper_poses contains a NaN or infinite value") from exc
            raise
        if poses.shape != (ne, 3):
            raise ValueError(
                f"gripper_poses must have shape ({ne}, 3) rows [x, y, beta], got {poses.shape}"
            )
        return poses

    def gripper_poses_jacobian(self, gripper_poses: ArrayLike) -> NDArray[np.float64]:
        """The block-diagonal J_gp of eq. (12) at the given gripper poses ``(n_e, 3)``."""
        if self._rig.law != 13:
            raise ValueError("gripper poses only apply to pose grippers (law (13))")
        return gripper_poses_jacobian(self._state(gripper_poses), self._grip_lengths)

    def jacobian(
        self, gripper_poses: ArrayLike | None = None, q_s: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """The Jacobian the law inverts: the source's (J_sg for law (11), J_sp = J_sg J_gp for
        law (13)), premultiplied by the feature's Jacobian (``W kron I_2``, or the pose
        feature's at ``q_s``)."""
        state = self._state(gripper_poses)
        q = None if q_s is None else self._servoed_positions(q_s)
        if q is None and not isinstance(self._feature, (Positions, Points)):
            raise ValueError("a pose feature's Jacobian depends on the servoed positions q_s")
        J = self._source.jacobian(q, state)
        F = self._feature.jacobian(q)
        return J if F is None else F @ J

    def observe(self, shape: ArrayLike, gripper_state: ArrayLike | None = None) -> None:
        """Pass the sensed full shape to the source, if it uses one (online and adaptive sources)."""
        observe = getattr(self._source, "observe", None)
        if observe is not None:
            observe(shape, gripper_state)

    def velocity(
        self, q_s: ArrayLike, q_sd: ArrayLike, gripper_poses: ArrayLike | None = None
    ) -> NDArray[np.float64]:
        """Commanded gripper velocities from the servoed positions: eq. (11) or (13).

        Parameters
        ----------
        q_s : array_like
            Current servoed positions ``(n_s, 2)`` (rows follow ``servoed``).
        q_sd : array_like
            Their targets (or ``[x, y, beta]`` for a pose feature).
        gripper_poses : array_like, optional
            ``(n_e, 3)`` gripper poses; needed by law (13).

        Returns
        -------
        numpy.ndarray
            ``(n_g, 2)`` rows ``[v_x, v_y]`` (law (11)) or ``(n_e, 3)`` rows
            ``[v_x, v_y, omega]`` (law (13)).
        """
        step = self._step
        if step is not None:
            v = step(q_s, q_sd, gripper_poses)
            if v is not None:
                if step.law == 11:
                    self._condition = step.condition
                else:
                    self._condition, self._condition_state = None, gripper_poses
                return self._limit(v)
        e = self.error(q_s, q_sd)
        feedback = getattr(self._source, "error", None)
        if feedback is not None:
            feedback(e)
        if self._source.constant and isinstance(self._feature, (Positions, Points)):
            if self._kpinv is None:  # law (11)'s constant matrix -K J^#
                P, self._kpinv_condition = damped_pinv(self.jacobian(), self._damping)
                self._kpinv = -self._gain @ P
            v = self._kpinv @ e
            self._condition = self._kpinv_condition
        else:
            P, self._condition = damped_pinv(self.jacobian(gripper_poses, q_s), self._damping)
            v = -self._gain @ (P @ e)
        return self._limit(v.reshape(-1, self._rig.gripper_dof))

    def _limit(self, v: NDArray[np.float64]) -> NDArray[np.float64]:
        if self._max_speed is None and self._max_rate is None:
            return v
        return limit_command(v, self._max_speed, self._max_rate)

    def __repr__(self) -> str:
        return (
            f"ShapeController({type(self._source).__name__}, law {self.law}, "
            f"servoed={list(self._servoed)}, {self._rig})"
        )


@keeps_read_only
@dataclass(frozen=True)
class OfflineStep:
    """The per-step arithmetic of the offline law for the plain position feature.

    The per-step cost of the offline method is a few operations on constant
    matrices; for valid float arrays :meth:`__call__` does only those, and
    anything else (other array types or shapes, a non-finite entry, a J_sp near
    rank deficiency) returns None, and the fully checked path runs, with the
    same result.

    Law (11): ``v = (-K J_sg^#) e_s``, one constant matrix (``J^#`` of
    :func:`asap.control.inverse.damped_pinv`: ``J^+`` unless J_sg is singular).

    Law (13), one gripper and a scalar gain k: J_sp(beta) = [T | r(beta)]
    (eq. (12)), whose translation columns ``T = J1 + J2`` are constant and whose
    rotation column is ``r = (l_g/2)(J1 - J2)(sin beta, -cos beta)^T = sin(beta) a
    - cos(beta) b``. The least-squares solution of ``J_sp x = e`` splits: with
    ``a', b'`` the parts of ``a, b`` orthogonal to range(T) and ``r' = sin(beta) a'
    - cos(beta) b'``, the rotation is ``w = r'.e / r'.r'`` and the translation
    ``T^+ (e - r w)``. One constant 4 x m matrix ``F = -k [T^+; a'^T; b'^T]`` applied
    to e, and a few scalars, give ``-k J_sp^+ e`` (exactly, when J_sp has full column
    rank). It runs only when a closed-form bound guarantees that J_sp's condition
    number is below ``1 / damping``; otherwise the checked path measures it and damps
    the inverse if it must.
    """

    law: int
    shape: tuple[int, int]
    F: NDArray[np.float64]
    condition: float = float("nan")
    pa0: float = 0.0
    pa1: float = 0.0
    pb0: float = 0.0
    pb1: float = 0.0
    aa: float = 0.0
    ab2: float = 0.0
    bb: float = 0.0
    det_tt: float = 0.0
    tr_tt: float = 0.0
    aa_full: float = 0.0
    ab2_full: float = 0.0
    bb_full: float = 0.0
    eps2: float = 0.0

    @classmethod
    def build(
        cls,
        source: JacobianSource,
        feature: Feature,
        gain: NDArray[np.float64],
        damping: float = DAMPING,
    ) -> OfflineStep | None:
        """The step for the offline ASAP source and the position feature (None if not applicable)."""
        J_sg = getattr(source, "J_sg", None)
        if J_sg is None or not isinstance(feature, Positions):
            return None
        rig = source.rig
        shape = (len(source.servoed), 2)
        if rig.law == 11:
            P, condition = damped_pinv(J_sg, damping)
            K = -gain @ P
            return cls(
                11, shape, frozen(K.reshape(-1, 2, K.shape[1])), condition
            )  # K.dot(e): (n_g, 2)
        if (
            rig.n_grippers != 1
            or J_sg.shape[0] < 3
            or not np.array_equal(gain, gain[0, 0] * np.eye(3))
        ):
            return None
        k = float(gain[0, 0])
        J1, J2 = J_sg[:, 0:2], J_sg[:, 2:4]
        T = J1 + J2
        half = 0.5 * float(source.grip_lengths[0])
        a, b = half * (J1[:, 0] - J2[:, 0]), half * (J1[:, 1] - J2[:, 1])
        sv = np.linalg.svd(T, compute_uv=False)
        if not sv[-1] > 1e-10 * sv[0]:
            return None
        Tp = np.linalg.pinv(T)
        pa, pb = Tp @ a, Tp @ b
        a1, b1 = a - T @ pa, b - T @ pb  # the parts orthogonal to range(T)
        # the gain is folded in: F e = -k [T^+ e; a'.e; b'.e], so w below is -k times the rotation
        F = np.ascontiguousarray(-k * np.vstack([Tp, a1, b1]))
        TT = T.T @ T
        return cls(
            13, shape, frozen(F), float("nan"), float(pa[0]), float(pa[1]), float(pb[0]), float(pb[1]),
            float(a1 @ a1), 2.0 * float(a1 @ b1), float(b1 @ b1),
            float(np.linalg.det(TT)), float(np.trace(TT)), float(a @ a), 2.0 * float(a @ b), float(b @ b),
            damping * damping,
        )  # fmt: skip

    def __call__(
        self, q_s: object, q_sd: object, gripper_poses: object
    ) -> NDArray[np.float64] | None:
        if not (
            type(q_s) is _ND and type(q_sd) is _ND and q_s.dtype is q_sd.dtype is _F64
            and q_s.shape == q_sd.shape == self.shape
        ):  # fmt: skip
            return None
        e = (q_s - q_sd).ravel()
        if self.law == 11:
            if math.isfinite(sum(e.tolist())):
                return self.F.dot(e)
            return None
        if not (
            type(gripper_poses) is _ND
            and gripper_poses.dtype is _F64
            and gripper_poses.shape == (1, 3)
        ):
            return None
        f0, f1, fa, fb = self.F.dot(e).tolist()
        ((x, y, beta),) = gripper_poses.tolist()
        if not math.isfinite(f0 + f1 + fa + fb + x + y + beta):  # F e is finite iff e is
            return None
        sn, cs = math.sin(beta), math.cos(beta)
        den = sn * sn * self.aa - sn * cs * self.ab2 + cs * cs * self.bb  # r'.r'
        # cond(J_sp) <= 1/damping is guaranteed when det(G) >= damping^2 tr(G)^3, G = J_sp^T J_sp
        # (det G = det(T^T T) r'.r', and lambda_min(G) >= det G / lambda_max(G)^2); otherwise the
        # checked path measures the condition and damps if it must
        tr = self.tr_tt + sn * sn * self.aa_full - sn * cs * self.ab2_full + cs * cs * self.bb_full
        if not self.det_tt * den > self.eps2 * tr * tr * tr:
            return None
        w = (sn * fa - cs * fb) / den
        return np.array(
            (
                (
                    f0 - (sn * self.pa0 - cs * self.pb0) * w,
                    f1 - (sn * self.pa1 - cs * self.pb1) * w,
                    w,
                ),
            )
        )
