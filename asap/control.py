"""Shape controllers built on the constant ASAP Jacobian: laws (11) and (13)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ._checks import as_nodes, as_points, as_rest, disjoint
from .jacobian import check_pinned, gripper_jacobian, point_pose, point_pose_jacobian, servo_jacobian, wrap_angle
from .model import asap_matrix

_F64 = np.dtype(float)
_ND = np.ndarray


def _gain_matrix(gain, size: int, what: str) -> np.ndarray:
    g = np.asarray(gain, dtype=float)
    if g.ndim == 0:
        if not np.isfinite(g) or g <= 0:
            raise ValueError(f"the gain must be a positive finite number, got {gain!r}")
        return float(g) * np.eye(size)
    if g.ndim == 1 and g.shape == (size,):
        g = np.diag(g)
    if g.shape != (size, size):
        raise ValueError(
            f"a gain matrix for {what} must be {size}x{size} (or a length-{size} diagonal), "
            f"got shape {np.shape(gain)}"
        )
    if not np.all(np.isfinite(g)):
        raise ValueError("the gain matrix contains a NaN or infinite entry")
    if np.linalg.eigvalsh(0.5 * (g + g.T)).min() <= 0:
        raise ValueError("the gain matrix must be positive definite (its symmetric part has an eigenvalue <= 0)")
    return g


def _pinv_apply(J: np.ndarray, e: np.ndarray) -> np.ndarray:
    """``J^+ e`` through one thin SVD (same cut-off as ``numpy.linalg.pinv``)."""
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    keep = s > 1e-15 * max(J.shape) * s[0] if s.size else s > 0
    return Vt[keep].T @ ((U[:, keep].T @ e) / s[keep])


class ShapeController:
    """Proportional shape servoing with the offline ASAP Jacobian.

    Exactly one of

    * ``gripped``: nodes whose positions the robots set; law (11),
      ``v_g = -k_g J_sg^+ e_s``, returns one ``[v_x, v_y]`` row per gripped node;
    * ``grippers``: pairs of adjacent nodes ``(i, i+1)``, each held by one
      gripper that also sets its orientation; law (13),
      ``v_p = -k_p J_sp^+ e_s`` with ``J_sp = J_sg J_gp`` and J_gp of eq. (12),
      returns one ``[v_x, v_y, omega]`` row per gripper.

    ``anchored`` nodes are constrained and never move: they belong to the
    paper's gripped set with zero velocity. J_sg (eq. 9) is computed once from
    the rest shape; at run time only the servoed positions (and, for law (13),
    the gripper poses the robot knows) are needed. ``gain`` is a positive
    scalar or a positive-definite matrix (or its diagonal) of the size of the
    stacked velocity vector.

    ``feature`` selects what is servoed: ``"position"`` (default) the
    positions of the servoed nodes, error (10); ``"pose"`` the pose
    ``[x, y, beta]`` of the point between two adjacent servoed nodes
    ``(i, i+1)`` (the paper's experiments 1-3), whose Jacobian
    :func:`asap.point_pose_jacobian` is composed with J_sg (and J_gp); its
    target is then a length-3 ``[x, y, beta]``.

    ``weights`` (position feature only), a ``(p, n_s)`` matrix W, servoes
    ``p`` points that are fixed linear combinations of the servoed nodes,
    ``W @ q_s`` (e.g. markers between two nodes: :func:`asap.rod_points`);
    the targets are then ``(p, 2)``, the error is ``W q_s - p_d`` and the
    Jacobian ``(W kron I_2) J_sg``.
    """

    def __init__(
        self,
        rest,
        servoed: Sequence[int],
        gripped: Sequence[int] | None = None,
        grippers: Sequence[tuple[int, int]] | None = None,
        anchored: Sequence[int] = (),
        gain=1.0,
        closed: bool = False,
        feature: str = "position",
        weights=None,
    ) -> None:
        self.rest = as_rest(rest, closed)
        self.closed = bool(closed)
        n = len(self.rest)
        if (gripped is None) == (grippers is None):
            raise ValueError(
                "give exactly one of gripped= (position-only grippers, law (11)) or "
                "grippers= (pose grippers holding node pairs, law (13))"
            )
        self.servoed = as_nodes(servoed, "servoed", n)
        self.anchored = as_nodes(anchored, "anchored", n, allow_empty=True)
        if grippers is not None:
            self.law = 13
            self.grippers = self._check_pairs(grippers, n, closed)
            self.gripped = [i for pair in self.grippers for i in pair]
        else:
            self.law = 11
            self.grippers = None
            self.gripped = as_nodes(gripped, "gripped", n)
        disjoint(servoed=self.servoed, gripped=self.gripped, anchored=self.anchored)
        if feature not in ("position", "pose"):
            raise ValueError(f"feature must be 'position' or 'pose', got {feature!r}")
        self.feature = feature
        if feature == "pose" and (len(self.servoed) != 2 or abs(self.servoed[0] - self.servoed[1]) != 1):
            raise ValueError(
                "a pose feature is measured from two adjacent servoed nodes (i, i+1); "
                f"got servoed = {self.servoed}"
            )
        self.weights = None if weights is None else self._check_weights(weights, len(self.servoed), feature)
        self._Wk = None if weights is None else np.kron(self.weights, np.eye(2))
        check_pinned(self.rest, self.gripped + self.anchored)
        self.A = asap_matrix(self.rest, closed)
        ng2 = 2 * len(self.gripped)
        #: J_sg of eq. (9): servoed-node velocities per gripped-node velocity (anchors excluded).
        self.J_sg = servo_jacobian(self.A, self.gripped + self.anchored, self.servoed)[:, :ng2]
        if self.law == 13:
            self.grip_lengths = np.array(
                [np.hypot(*(self.rest[j] - self.rest[i])) for i, j in self.grippers]
            )
            size = 3 * len(self.grippers)
        else:
            size = ng2
        if self.law == 11 and feature == "position":
            self._pinv = np.linalg.pinv(self.J_sg if self._Wk is None else self._Wk @ self.J_sg)
        else:
            self._pinv = None
        self.gain = _gain_matrix(gain, size, "the stacked gripper velocities")
        self._kpinv = None
        self._pose_parts = None
        #: constant parts of the lean path of :meth:`velocity` (None: not applicable)
        lean = type(self) is ShapeController and feature == "position" and weights is None
        self._lean = self._lean_parts() if lean else None

    @staticmethod
    def _check_weights(weights, n_s: int, feature: str) -> np.ndarray:
        if feature != "position":
            raise ValueError("weights combine servoed node positions into points: use them with feature='position'")
        try:
            W = np.array(weights, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError("weights must be a (p, n_s) matrix of numbers") from exc
        if W.ndim != 2 or W.shape[1] != n_s or W.shape[0] == 0:
            raise ValueError(
                f"weights must be a (p, {n_s}) matrix, one row per servoed point and one column per "
                f"servoed node; got shape {np.shape(weights)}"
            )
        if not np.all(np.isfinite(W)):
            raise ValueError("weights contain a NaN or infinite entry")
        if np.any(~W.any(axis=1)):
            raise ValueError("a row of weights is all zero: that point is not on the rod")
        return W

    def points(self, q_s) -> np.ndarray:
        """The servoed points ``(p, 2)`` from the servoed node positions: ``W @ q_s``
        with ``weights``, else ``q_s`` itself."""
        q = self._servoed(q_s)
        return q.copy() if self.weights is None else self.weights @ q

    @staticmethod
    def _check_pairs(grippers, n: int, closed: bool = False) -> list[tuple[int, int]]:
        try:
            pairs = [tuple(p) for p in grippers]
        except TypeError as exc:
            raise ValueError("grippers must be a list of node pairs (i, i+1)") from exc
        if not pairs:
            raise ValueError("no gripper given: list at least one node pair (i, i+1)")
        out = []
        for p in pairs:
            if len(p) != 2:
                raise ValueError(f"gripper {p!r} must hold exactly two adjacent nodes (i, i+1)")
            i, j = as_nodes(p, "gripper", n)
            if not (abs(i - j) == 1 or (closed and abs(i - j) == n - 1)):
                raise ValueError(
                    f"gripper ({i}, {j}) does not hold two adjacent nodes: a pose gripper "
                    "holds a pair (i, i+1)"
                )
            for k in (i, j):
                if any(k in q for q in out):
                    raise ValueError(f"node {k} is held by two grippers")
            out.append((i, j))
        return out

    def gripper_poses_jacobian(self, gripper_poses) -> np.ndarray:
        """The block-diagonal J_gp of eq. (12) at the given gripper poses ``(n_e, 3)``."""
        if self.law != 13:
            raise ValueError("gripper poses only apply to pose grippers (law (13))")
        poses = np.asarray(gripper_poses, dtype=float)
        ne = len(self.grippers)
        if poses.shape != (ne, 3):
            raise ValueError(f"gripper_poses must have shape ({ne}, 3) rows [x, y, beta], got {poses.shape}")
        if not np.all(np.isfinite(poses)):
            raise ValueError("gripper_poses contains a NaN or infinite value")
        J = np.zeros((4 * ne, 3 * ne))
        for h in range(ne):
            J[4 * h : 4 * h + 4, 3 * h : 3 * h + 3] = gripper_jacobian(poses[h, 2], self.grip_lengths[h])
        return J

    @property
    def sensed_nodes(self) -> int:
        """How many nodes the controller must measure at run time: only the servoed ones."""
        return len(self.servoed)

    @property
    def n_features(self) -> int:
        """Length of the error vector: 2 per servoed node (or point, with ``weights``), or 3 for a pose."""
        if self.feature == "pose":
            return 3
        return 2 * (len(self.servoed) if self.weights is None else len(self.weights))

    def _servoed(self, q_s, name: str = "servoed positions q_s") -> np.ndarray:
        # fast path for the common, valid input; as_points explains anything else
        if type(q_s) is np.ndarray and q_s.shape == (len(self.servoed), 2) and q_s.dtype == float:
            if np.isfinite(q_s).all():
                return q_s
        return as_points(q_s, name, n=len(self.servoed))

    def error(self, q_s, q_sd) -> np.ndarray:
        """The servoing error: eq. (10) ``e_s = q_s - q_sd`` (flattened; ``W q_s - q_sd``
        with ``weights``), or for a pose feature ``[x - x_d, y - y_d, wrap(beta - beta_d)]``
        (error_beta of Sect. V-B)."""
        q = self._servoed(q_s)
        if self.feature == "pose":
            t = np.asarray(q_sd, dtype=float).ravel()
            if t.shape != (3,) or not np.all(np.isfinite(t)):
                raise ValueError(f"a pose target must be a finite [x, y, beta], got {q_sd!r}")
            e = point_pose(q[0], q[1]) - t
            e[2] = wrap_angle(e[2])
            return e
        if self.weights is not None:
            t = as_points(q_sd, "targets q_sd (one per servoed point)", n=len(self.weights))
            return (self.weights @ q - t).ravel()
        return (q - self._servoed(q_sd, "targets q_sd")).ravel()

    def jacobian(self, gripper_poses=None, q_s=None) -> np.ndarray:
        """The Jacobian the law inverts: J_sg (law 11) or J_sp = J_sg J_gp (law 13),
        premultiplied by the pose-feature Jacobian at ``q_s`` when ``feature="pose"``."""
        J = self.J_sg
        if self.law == 13:
            if gripper_poses is None:
                raise ValueError("law (13) needs gripper_poses, the (n_e, 3) array of [x, y, beta]")
            J = J @ self.gripper_poses_jacobian(gripper_poses)
        if self._Wk is not None:
            J = self._Wk @ J
        if self.feature == "pose":
            if q_s is None:
                raise ValueError("a pose feature's Jacobian depends on the servoed positions q_s")
            q = self._servoed(q_s)
            J = point_pose_jacobian(q[0], q[1]) @ J
        return J

    def velocity(self, q_s, q_sd, gripper_poses=None) -> np.ndarray:
        """Commanded gripper velocities from the servoed positions: eq. (11) or (13).

        ``q_s`` are the current servoed positions ``(n_s, 2)`` (rows follow
        ``servoed``) and ``q_sd`` their targets (or ``[x, y, beta]`` for a pose
        feature); the error is :meth:`error`. Returns ``(n_g, 2)`` rows
        ``[v_x, v_y]`` for law (11) or ``(n_e, 3)`` rows ``[v_x, v_y, omega]``
        for law (13).
        """
        lean = self._lean
        if (
            lean is not None and type(q_s) is _ND and type(q_sd) is _ND
            and q_s.dtype is q_sd.dtype is _F64 and q_s.shape == q_sd.shape == lean[1]
        ):  # the common, valid input: the lean path of _lean_parts
            e = (q_s - q_sd).ravel()
            if lean[0] == 11:
                if math.isfinite(sum(e.tolist())):
                    return lean[2].dot(e)
            elif type(gripper_poses) is _ND and gripper_poses.dtype is _F64 and gripper_poses.shape == (1, 3):
                f0, f1, fa, fb = lean[2].dot(e).tolist()
                (x, y, beta), = gripper_poses.tolist()
                if math.isfinite(f0 + f1 + fa + fb + x + y + beta):  # F e is finite iff e is
                    _, _, _, pa0, pa1, pb0, pb1, aa, ab2, bb, tol = lean
                    sn, cs = math.sin(beta), math.cos(beta)
                    den = sn * sn * aa - sn * cs * ab2 + cs * cs * bb  # r'.r'
                    if den > tol:
                        w = (sn * fa - cs * fb) / den
                        return np.array(((f0 - (sn * pa0 - cs * pb0) * w, f1 - (sn * pa1 - cs * pb1) * w, w),))
        e = self.error(q_s, q_sd)
        if self._pinv is not None:
            if self._kpinv is None:
                self._kpinv = -self.gain @ self._pinv  # the constant matrix of law (11)
            v = self._kpinv @ e
        elif self.law == 13 and self.feature == "position" and self._Wk is None and type(self) is ShapeController:
            v = -self.gain @ _pinv_apply(self._pose_jacobian(gripper_poses), e)
        else:
            v = -self.gain @ (np.linalg.pinv(self.jacobian(gripper_poses, q_s)) @ e)
        return v.reshape(-1, 3 if self.law == 13 else 2)

    def _pose_jacobian(self, gripper_poses) -> np.ndarray:
        """J_sp = J_sg J_gp(beta) of law (13), assembled from its constant parts.

        For gripper h with node columns J1, J2 of J_sg, eq. (12) gives the
        columns ``[J1 + J2, (l_g/2)(J1 - J2) (sin beta, -cos beta)^T]``: only
        the rotation column depends on the gripper angle.
        """
        ne = len(self.grippers)
        poses = gripper_poses
        if not (type(poses) is np.ndarray and poses.shape == (ne, 3) and np.isfinite(poses).all()):
            return self.J_sg @ self.gripper_poses_jacobian(gripper_poses)
        if self._pose_parts is None:
            J1, J2 = self.J_sg.reshape(-1, ne, 2, 2)[:, :, 0], self.J_sg.reshape(-1, ne, 2, 2)[:, :, 1]
            self._pose_parts = (J1 + J2, 0.5 * self.grip_lengths[None, :, None] * (J1 - J2))
        A, B = self._pose_parts  # (2n_s, n_e, 2) each
        b = poses[:, 2]
        J = np.empty((A.shape[0], ne, 3))
        J[:, :, :2] = A
        J[:, :, 2] = B[:, :, 0] * np.sin(b) - B[:, :, 1] * np.cos(b)
        return J.reshape(A.shape[0], 3 * ne)


    def _lean_parts(self) -> tuple | None:
        """Constant parts of the lean path of :meth:`velocity` (eqs. 11 and 13).

        The per-step cost of the offline method is a few operations on
        constant matrices; for valid float arrays :meth:`velocity` does only
        those, and anything else (other array types or shapes, a non-finite
        entry, several pose grippers, a gain matrix for law (13), a J_sp near
        rank deficiency) takes the general, fully checked path, with the same
        result.

        Law (11): ``v = (-k J_sg^+) e_s``, the constant matrix formed here.

        Law (13), one gripper: J_sp(beta) = [T | r(beta)] (eq. 12), whose
        translation columns ``T = J1 + J2`` are constant and whose rotation
        column is ``r = (l_g/2)(J1 - J2)(sin beta, -cos beta)^T = sin(beta) a
        - cos(beta) b``. The least-squares solution of ``J_sp x = e`` splits:
        with ``a', b'`` the parts of ``a, b`` orthogonal to range(T) and ``r' =
        sin(beta) a' - cos(beta) b'``, the rotation is ``w = r'.e / r'.r'`` and
        the translation ``T^+ (e - r w)``. One constant 4 x m matrix
        ``F = [T^+; a'^T; b'^T]`` applied to e, and a few scalars, give
        ``J_sp^+ e`` (exactly, when J_sp has full column rank, which the test
        ``r'.r' > 1e-12 (a.a + b.b)`` guards, a.a + b.b >= r.r; below it the
        SVD path runs).
        """
        shape = (len(self.servoed), 2)
        if self.law == 11:
            K = -self.gain @ np.linalg.pinv(self.J_sg)
            return (11, shape, K.reshape(-1, 2, K.shape[1]))  # K.dot(e) has shape (n_g, 2)
        g = self.gain
        if len(self.grippers) != 1 or self.J_sg.shape[0] < 3 or not np.array_equal(g, g[0, 0] * np.eye(3)):
            return None
        k = float(g[0, 0])
        J1, J2 = self.J_sg[:, 0:2], self.J_sg[:, 2:4]
        T = J1 + J2
        half = 0.5 * float(self.grip_lengths[0])
        a, b = half * (J1[:, 0] - J2[:, 0]), half * (J1[:, 1] - J2[:, 1])
        sv = np.linalg.svd(T, compute_uv=False)
        if not sv[-1] > 1e-10 * sv[0]:
            return None
        Tp = np.linalg.pinv(T)
        pa, pb = Tp @ a, Tp @ b
        a1, b1 = a - T @ pa, b - T @ pb  # the parts orthogonal to range(T)
        # the gain is folded in: F e = -k [T^+ e; a'.e; b'.e], so w below is -k times the rotation
        F = np.ascontiguousarray(-k * np.vstack([Tp, a1, b1]))
        return (
            13, shape, F, float(pa[0]), float(pa[1]), float(pb[0]), float(pb[1]),
            float(a1 @ a1), 2.0 * float(a1 @ b1), float(b1 @ b1), 1e-12 * float(a @ a + b @ b),
        )
