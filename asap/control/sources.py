"""Jacobian sources: where the law ``v = -K J^+ e`` gets its Jacobian.

* :class:`OfflineASAP`: the paper's constant J_sg of eq. (9), from the rest
  shape only; needs only the servoed points at run time.
* :class:`DiminishingRigidity`: Berenson's diminishing-rigidity Jacobian
  (IROS 2013): a servoed point follows a gripper with weight ``exp(-k d)``,
  ``d`` the rest arc length between them.
* :class:`Broyden`: a model-free adaptive Jacobian in the style of
  Navarro-Alarcon et al., updated from observed motions with Broyden's rule
  ``J <- J + alpha (dx - J dq) dq^T / (dq^T dq)``, started from diminishing
  rigidity.
* :class:`OnlineARAP`: the Schur complement of the ARAP Hessian at the sensed
  full shape, every step (what FEM/ARAP online methods do; it needs the whole
  shape sensed).
* :class:`Oracle`: the plant's own Jacobian at its true current state (what a
  perfect model would give this law; not a method, and not a bound on success).
* :class:`RestARAP`: the ARAP Jacobian at the rest shape, constant: as offline
  and as cheap as the paper's, from the other model.
* :class:`AdaptiveASAP`: the offline ASAP Jacobian corrected by Broyden updates,
  with the safeguards against noise the adaptive literature uses (a minimum
  motion before an update, a bound on the correction, a reset on divergence).
* :class:`SafeguardedBroyden`: the same guarded correction on the diminishing-rigidity
  Jacobian of the first observation (where :class:`Broyden` starts): adaptive ASAP with
  another starting Jacobian, nothing else changed.

Every source gives the Jacobian with respect to the actuated coordinates:
the gripped-node coordinates (law (11)) or the gripper poses (law (13)).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import (
    Checked,
    Fixed,
    as_array,
    as_count,
    as_nodes,
    as_points,
    as_positive,
    as_rest,
    dofs,
    frozen,
    keeps_read_only,
)
from ..geometry import S, _arc_length
from ..jacobian import gripper_poses_jacobian, servo_jacobian
from ..model import ASAPModel
from ..plants import ARAPRod, PlantError, fd_equilibrium_jacobian
from ..rig import Rig

__all__ = [
    "AdaptiveASAP",
    "Broyden",
    "DiminishingRigidity",
    "OfflineASAP",
    "OnlineARAP",
    "Oracle",
    "RestARAP",
    "SafeguardedBroyden",
]


def _rate(high: float):
    """The check of a Broyden rate in ``(0, high]``."""

    def check(value: object, name: str) -> float:
        v = as_positive(value, name)
        if v > high:
            raise ValueError(f"{name} must be in (0, {high:g}], got {value!r}")
        return v

    return check


@keeps_read_only
class _Source:
    """What every source knows: the rest shape, the grasp and the servoed nodes.

    These are fixed at construction (the Jacobian was built for them), as is whatever
    a source computes from them; a source's tuning parameters that it reads as it
    runs (a Broyden rate, a finite-difference step) are checked when set and apply
    from then on.
    """

    rest = Fixed("the source's Jacobian was built from it")
    rig = Fixed("the source's Jacobian was built for it")
    servoed = Fixed("the source's Jacobian was built for them")
    grip_lengths = Fixed("they were measured on the rest shape")
    constant = Fixed("the law forms -K J^+ once when it is", default=False)
    senses_whole_rod = False

    def __init__(self, rest: ArrayLike, rig: Rig, servoed: Sequence[int]) -> None:
        if not isinstance(rig, Rig):
            raise ValueError(f"rig must be an asap.Rig, got {type(rig).__name__}")
        c = as_rest(rest, rig.closed)
        sv = as_nodes(servoed, "servoed", len(c))
        self.rest = frozen(rig.check(c, servoed=sv))
        self.rig = rig
        self.servoed = tuple(sv)
        self.grip_lengths = frozen(rig.grip_lengths(c))

    def _state(self, gripper_state: ArrayLike) -> NDArray[np.float64]:
        """The grippers' state as a checked ``(n_grippers, gripper_dof)`` array of its own (a copy,
        so that a source that keeps it is not changed by the caller's later edits)."""
        rig = self.rig
        if gripper_state is None:
            raise ValueError(
                f"{type(self).__name__} needs the grippers' state: the ({rig.n_grippers}, "
                f"{rig.gripper_dof}) array of {'[x, y, beta]' if rig.law == 13 else '[x, y]'} rows"
            )
        st = as_array(gripper_state, "gripper_state")
        if st.shape not in ((rig.n_grippers, rig.gripper_dof), (rig.state_size,)):
            raise ValueError(
                f"gripper_state must have shape ({rig.n_grippers}, {rig.gripper_dof}) "
                f"({'[x, y, beta]' if rig.law == 13 else '[x, y]'} rows), got {np.shape(gripper_state)}"
            )
        return st.reshape(rig.n_grippers, rig.gripper_dof)

    def _compose(self, J_nodes: NDArray[np.float64], gripper_state) -> NDArray[np.float64]:
        """``J_nodes`` for law (11); ``J_nodes J_gp(beta)`` (eq. (12)) for law (13)."""
        if self.rig.law == 11:
            return J_nodes
        if gripper_state is None:
            raise ValueError("law (13) needs gripper_poses, the (n_e, 3) array of [x, y, beta]")
        return J_nodes @ gripper_poses_jacobian(gripper_state, self.grip_lengths)


class OfflineASAP(_Source):
    """The constant servo Jacobian J_sg of eq. (9), computed once from the rest shape.

    For law (13) it is composed with J_gp of eq. (12) at the current gripper
    poses: ``J_sp = J_sg J_gp(beta)``.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    rig : Rig
        The grasp.
    servoed : sequence of int
        The servoed nodes.
    model : ASAPModel, optional
        A model of the same rest shape to reuse.
    """

    model = Fixed("J_sg was computed from it")
    J_sg = Fixed("the law forms -K J^+ from it")

    def __init__(
        self, rest: ArrayLike, rig: Rig, servoed: Sequence[int], model: ASAPModel | None = None
    ) -> None:
        super().__init__(rest, rig, servoed)
        if model is None:
            model = ASAPModel(self.rest, rig.closed)
        elif not isinstance(model, ASAPModel):
            raise ValueError(f"model must be an asap.ASAPModel, got {type(model).__name__}")
        elif (
            model.closed != rig.closed
            or model.rest.shape != self.rest.shape
            or not np.array_equal(model.rest, self.rest)
        ):
            raise ValueError(
                "model was built for another rod: its rest shape (or closed flag) differs from "
                "this source's; build it as asap.ASAPModel(rest, closed=rig.closed)"
            )
        self.model = model
        ng2 = 2 * len(rig.held)
        #: J_sg of eq. (9): servoed-node velocities per gripped-node velocity (anchors excluded).
        self.J_sg = frozen(
            servo_jacobian(self.model, list(rig.constrained), list(self.servoed))[:, :ng2]
        )
        self.constant = rig.law == 11
        self._parts = None

    def jacobian(self, q_s, gripper_state) -> NDArray[np.float64]:
        """J_sg (law (11)) or ``J_sp = J_sg J_gp(beta)`` (law (13)); independent of ``q_s``.

        For law (13) J_sp is assembled from constant parts: for gripper h with node
        columns J1, J2 of J_sg, eq. (12) gives the columns
        ``[J1 + J2, (l_g/2)(J1 - J2) (sin beta, -cos beta)^T]``; only the rotation
        column depends on the gripper angle.
        """
        if self.rig.law == 11:
            return self.J_sg
        if gripper_state is None:
            raise ValueError("law (13) needs gripper_poses, the (n_e, 3) array of [x, y, beta]")
        ne = self.rig.n_grippers
        if self._parts is None:
            J = self.J_sg.reshape(-1, ne, 2, 2)
            J1, J2 = J[:, :, 0], J[:, :, 1]
            self._parts = (J1 + J2, 0.5 * self.grip_lengths[None, :, None] * (J1 - J2))
        A, B = self._parts  # (2n_s, n_e, 2) each
        b = self._state(gripper_state)[:, 2]
        Jsp = np.empty((A.shape[0], ne, 3))
        Jsp[:, :, :2] = A
        Jsp[:, :, 2] = B[:, :, 0] * np.sin(b) - B[:, :, 1] * np.cos(b)
        return Jsp.reshape(A.shape[0], 3 * ne)


class DiminishingRigidity(_Source):
    """Diminishing-rigidity Jacobian (Berenson, IROS 2013).

    Block (servoed point s, gripper h): ``exp(-k d_sh) I_2`` for the gripper's
    translation, and for a pose gripper's rotation ``exp(-k d_sh) S (p_s - p_h)``
    (the point swung rigidly about the gripper), where ``d_sh`` is the
    rest-shape arc length (m) between the servoed node and the gripper's
    nearest node and ``p`` are current positions. Needs only the servoed points
    (and the gripper poses).

    Parameters
    ----------
    rest, rig, servoed
        As :class:`OfflineASAP`.
    k : float, optional
        Rigidity decay (1/m), >= 0; k = 0 moves the whole rod rigidly with each gripper
        (fixed at construction: the weights are computed from it).
    """

    k = Fixed("the weights exp(-k d) were computed from it")

    def __init__(self, rest: ArrayLike, rig: Rig, servoed: Sequence[int], k: float = 5.0) -> None:
        super().__init__(rest, rig, servoed)
        self.k = as_positive(k, "the rigidity decay k", allow_zero=True)
        s = _arc_length(self.rest)
        L = s[-1] + (np.hypot(*(self.rest[0] - self.rest[-1])) if rig.closed else 0.0)

        def dist(i, j):
            d = abs(s[i] - s[j])
            return min(d, L - d) if rig.closed else d

        holders = rig.grippers if rig.law == 13 else [(g,) for g in rig.gripped]
        self._w = frozen(
            np.array(
                [
                    [np.exp(-self.k * min(dist(i, j) for j in h)) for h in holders]
                    for i in self.servoed
                ]
            )
        )
        self.constant = rig.law == 11

    def jacobian(self, q_s, gripper_state) -> NDArray[np.float64]:
        """The weights (law (11)), or weights and rigid swings about each gripper (law (13))."""
        ns, ng = self._w.shape
        if self.rig.law == 11:
            return np.kron(self._w, np.eye(2))
        q = self.rest[list(self.servoed)] if q_s is None else as_points(q_s, "q_s", n=ns)
        poses = self._state(gripper_state)
        J = np.zeros((2 * ns, 3 * ng))
        for a in range(ns):
            for h in range(ng):
                w = self._w[a, h]
                J[2 * a : 2 * a + 2, 3 * h : 3 * h + 2] = w * np.eye(2)
                J[2 * a : 2 * a + 2, 3 * h + 2] = w * (S @ (q[a] - poses[h, :2]))
        return J


class Broyden(_Source):
    """Model-free adaptive Jacobian (Navarro-Alarcon style), Broyden-updated.

    Starts from the diminishing-rigidity Jacobian at the first observation and
    after every step applies ``J <- J + alpha (dx - J dq) dq^T / (dq^T dq)``,
    with ``dx`` the observed change of the servoed positions and ``dq`` the
    change of the actuated coordinates (gripped-node positions, or gripper
    poses), skipping steps with a negligible ``dq``. Needs only the servoed
    points and the grippers' state.

    Parameters
    ----------
    rest, rig, servoed
        As :class:`OfflineASAP`.
    k : float, optional
        Decay of the starting diminishing-rigidity Jacobian (1/m).
    alpha : float, optional
        Update rate, in (0, 2] (may be changed between steps).
    """

    start = Fixed("the estimate starts from it")
    alpha = Checked(_rate(2.0))

    def __init__(
        self, rest: ArrayLike, rig: Rig, servoed: Sequence[int], k: float = 5.0, alpha: float = 0.5
    ) -> None:
        super().__init__(rest, rig, servoed)
        self.start = DiminishingRigidity(self.rest, rig, self.servoed, k)
        self.alpha = _rate(2.0)(alpha, "the Broyden rate alpha")
        self._J: NDArray[np.float64] | None = None
        self._prev = None  # (servoed positions, actuated state)

    def observe(self, shape: ArrayLike, gripper_state: ArrayLike) -> None:
        """Broyden update from the change since the previous observation."""
        x = as_points(shape, "shape", n=len(self.rest))[list(self.servoed)].ravel()
        state = self._state(gripper_state)
        g = state.ravel()
        if self._J is None:
            poses = state if self.rig.law == 13 else None
            self._J = self.start.jacobian(x.reshape(-1, 2), poses)
        elif self._prev is not None:
            dx, dq = x - self._prev[0], g - self._prev[1]
            nq = float(dq @ dq)
            if nq > 1e-16:
                self._J = self._J + self.alpha * np.outer(dx - self._J @ dq, dq) / nq
        self._prev = (x, g)

    def jacobian(self, q_s, gripper_state) -> NDArray[np.float64]:
        """The current estimate (diminishing rigidity until the first observation)."""
        if self._J is None:
            return self.start.jacobian(q_s, gripper_state)
        return self._J


class OnlineARAP(_Source):
    """The ARAP Jacobian at the sensed full shape, recomputed every step.

    ``J = -(H_uu)^-1 H_ug`` restricted to the servoed rows, with H the ARAP
    Hessian (:func:`asap.arap_hessian`) at the sensed shape: the
    equilibrium-tracking Jacobian of an ARAP model, as in shape servoing with
    online ARAP/FEM models; computed with the banded machinery of
    :class:`asap.ARAPRod` (its :meth:`~asap.ARAPRod.equilibrium_jacobian` at the sensed shape).
    Before the first observation it is the ARAP Jacobian at the rest shape.
    Needs every node sensed. Where the ARAP model has no linear response at the
    sensed shape (its Hessian singular there, see
    :meth:`asap.ARAPRod.equilibrium_jacobian`), the previous Jacobian is kept;
    ``kept`` counts those observations.
    """

    senses_whole_rod = True

    def __init__(self, rest: ArrayLike, rig: Rig, servoed: Sequence[int]) -> None:
        super().__init__(rest, rig, servoed)
        self._model = ARAPRod(self.rest, rig)
        self._rows = dofs(self.servoed)
        self._cols = np.arange(2 * len(rig.held))
        self._Jg = self._model.equilibrium_jacobian()[self._rows][:, self._cols]
        self.kept = 0

    def observe(self, shape: ArrayLike, gripper_state: ArrayLike | None = None) -> None:
        """Linearise the ARAP rod at the sensed shape (keep the last Jacobian where the
        Hessian is singular there)."""
        self._model.shape = as_points(shape, "shape", n=len(self.rest))
        try:
            Jg = self._model.equilibrium_jacobian()
        except PlantError:
            self.kept += 1
            return
        self._Jg = Jg[self._rows][:, self._cols]

    def jacobian(self, q_s, gripper_state) -> NDArray[np.float64]:
        return self._compose(self._Jg, gripper_state)


class Oracle(_Source):
    """The plant's own Jacobian at its true current state: the exact local Jacobian.

    For a plant with an ``equilibrium_jacobian`` (the Newton-solved rods, and
    MuJoCo's rod from differences of MuJoCo's forces) it is the derivative of
    the plant's equilibrium, by implicit differentiation; for any other plant,
    central finite differences of its equilibrium
    (:func:`asap.plants.fd_equilibrium_jacobian`). The oracle
    reads the plant's true shape, not the (noisy, delayed) sensed one, and
    composes J_gp at the observed gripper state.

    Parameters
    ----------
    plant : Plant
        The simulated rod the loop runs (it must constrain the rig's nodes).
    rest, rig, servoed
        As :class:`OfflineASAP`.
    eps : float, optional
        Finite-difference step [m, rad] for plants without an exact Jacobian (may be
        changed between steps).
    """

    senses_whole_rod = True
    plant = Fixed("the oracle reads its Jacobian")
    eps = Checked(as_positive)

    def __init__(
        self, plant, rest: ArrayLike, rig: Rig, servoed: Sequence[int], eps: float = 1e-6
    ) -> None:
        super().__init__(rest, rig, servoed)
        if plant is None:
            raise ValueError("the oracle controller needs the plant")
        for attr in ("n", "closed", "constrained", "shape", "equilibrium"):
            if not hasattr(plant, attr):
                raise ValueError(
                    "the oracle's plant must be a simulated rod (asap.ARAPRod, ElasticRod, ...), "
                    f"got {type(plant).__name__}: it has no {attr!r}"
                )
        if plant.n != len(self.rest) or bool(plant.closed) != rig.closed:
            raise ValueError(
                f"the oracle's plant is a {'ring' if plant.closed else 'rod'} of {plant.n} nodes, "
                f"but the controller's rest shape is a {'ring' if rig.closed else 'rod'} of "
                f"{len(self.rest)}: the oracle reads the Jacobian of the rod the loop runs"
            )
        if sorted(plant.constrained) != sorted(rig.constrained):
            raise ValueError(
                "the oracle's plant must constrain exactly the controller's gripped and anchored nodes"
            )
        self.plant = plant
        self.eps = eps
        self._J: NDArray[np.float64] | None = None
        order = {node: k for k, node in enumerate(plant.constrained)}
        self._g_cols = np.array([[2 * order[i], 2 * order[i] + 1] for i in rig.held]).ravel()

    def observe(self, shape: ArrayLike, gripper_state: ArrayLike) -> None:
        """Read the plant's Jacobian at its current (true) state."""
        state = self._state(gripper_state)
        if not hasattr(self.plant, "equilibrium_jacobian"):
            base = self.plant.shape[list(self.plant.constrained)].copy()
            order = [list(self.plant.constrained).index(i) for i in self.rig.constrained]
            anchors = base[order][len(self.rig.held) :]

            def positions(x):
                placed = self.rig.place(x.reshape(state.shape), anchors, self.grip_lengths)
                out = base.copy()
                out[order] = placed
                return out

            self._J = fd_equilibrium_jacobian(
                self.plant, self.plant.shape, state.ravel(), positions,
                lambda q: q[list(self.servoed)].ravel(), h=self.eps,
            )  # fmt: skip
            return
        Jc = self.plant.equilibrium_jacobian()[dofs(self.servoed)][:, self._g_cols]
        self._J = (
            Jc @ gripper_poses_jacobian(state, self.grip_lengths) if self.rig.law == 13 else Jc
        )

    def jacobian(self, q_s, gripper_state) -> NDArray[np.float64]:
        if self._J is None:
            raise ValueError("the oracle has not observed the plant yet")
        return self._J


class RestARAP(_Source):
    """The ARAP Jacobian at the rest shape, computed once: a second constant, offline Jacobian.

    The servo Jacobian of the ARAP energy (eq. (1) with rotations, eq. (14))
    linearised at the rest shape: ``-(H_uu)^-1 H_ug`` of the ARAP Hessian there
    (:meth:`asap.ARAPRod.equilibrium_jacobian` at rest), composed with J_gp of
    eq. (12) for pose grippers. As offline and as cheap at run time as the
    paper's J_sg of eq. (9); unlike ASAP, the ARAP model resists stretching.
    Needs only the servoed points.
    """

    J_rest = Fixed("the law forms -K J^+ from it")

    def __init__(self, rest: ArrayLike, rig: Rig, servoed: Sequence[int]) -> None:
        super().__init__(rest, rig, servoed)
        model = ARAPRod(self.rest, rig)
        cols = np.arange(2 * len(rig.held))
        self.J_rest = frozen(model.equilibrium_jacobian()[dofs(self.servoed)][:, cols])
        self.constant = rig.law == 11

    def jacobian(self, q_s, gripper_state) -> NDArray[np.float64]:
        return self._compose(self.J_rest, gripper_state)


class _SafeguardedCorrection(_Source):
    """A base Jacobian plus a Broyden-updated correction, guarded against noise.

    ``J = J0 + C``: a base Jacobian J0 (the subclass's :meth:`_base`) plus a
    correction C, zero at first, updated from observed motions with Broyden's rule
    ``C <- C + alpha (dx - J dq) dq^T / (dq^T dq)``, where ``dq`` and ``dx`` are the
    changes of the actuated coordinates and of the servoed positions since the last
    update, behind three safeguards: a minimum motion before an update, a bound on
    the size of the correction relative to J0, and a reset of C to zero when the
    error grows. :class:`AdaptiveASAP` and :class:`SafeguardedBroyden` differ only in
    J0; the update, the safeguards and their parameters are these.
    """

    alpha = Checked(_rate(1.0))
    min_step = Checked(lambda v, name: as_positive(v, name, allow_zero=True))
    trust = Checked(as_positive)
    reset_growth = Checked(as_positive)
    window = Checked(lambda v, name: as_count(v, name, minimum=1))

    def __init__(
        self,
        rest: ArrayLike,
        rig: Rig,
        servoed: Sequence[int],
        alpha: float,
        min_step: float,
        trust: float,
        reset: float,
        window: int,
    ) -> None:
        super().__init__(rest, rig, servoed)
        self.alpha = _rate(1.0)(alpha, "the Broyden rate alpha")
        self.min_step = as_positive(min_step, "min_step", allow_zero=True)
        self.trust = as_positive(trust, "trust")
        self.reset_growth = as_positive(reset, "reset")
        self.window = as_count(window, "window", minimum=1)
        lever = float(np.sum(np.hypot(*np.diff(self.rest, axis=0).T)))
        w = np.ones(rig.gripper_dof)
        if rig.law == 13:
            w[2] = lever  # a turn of 1 rad moves the rod's far end by about its length
        self._metric = np.tile(w, rig.n_grippers)
        self._C: NDArray[np.float64] | None = None
        self._anchor = None  # (servoed positions, actuated state) at the last update
        self._errors: list[float] = []
        self.resets = 0
        self.updates = 0

    def _base(self, q_s, gripper_state) -> NDArray[np.float64]:
        """The base Jacobian J0 the correction is added to."""
        raise NotImplementedError

    def _start(self, x: NDArray[np.float64], state: NDArray[np.float64]) -> None:
        """At the first observation (servoed positions ``x``, gripper state): nothing to fix."""

    def observe(self, shape: ArrayLike, gripper_state: ArrayLike) -> None:
        """Update the correction from the motion since the last update (when it is large enough)."""
        x = as_points(shape, "shape", n=len(self.rest))[list(self.servoed)].ravel()
        state = self._state(gripper_state)
        g = state.ravel()
        if self._C is None:
            self._start(x, state)
            self._C = np.zeros_like(self._base(None, state if self.rig.law == 13 else None))
            self._anchor = (x, g)
            return
        dq = g - self._anchor[1]
        if float(np.linalg.norm(dq * self._metric)) < self.min_step:
            return
        dx = x - self._anchor[0]
        J = self._base(None, state if self.rig.law == 13 else None) + self._C
        nq = float(dq @ dq)
        if nq == 0.0:  # min_step = 0 and no motion: nothing to learn from
            return
        C = self._C + self.alpha * np.outer(dx - J @ dq, dq) / nq
        size = float(np.linalg.norm(J - self._C))
        norm = float(np.linalg.norm(C))
        if norm > self.trust * size:
            C *= self.trust * size / norm
        self._C = C
        self._anchor = (x, g)
        self.updates += 1

    def error(self, e: NDArray[np.float64]) -> None:
        """The law's error at each step: a growth by more than ``reset`` over ``window`` steps resets."""
        self._errors.append(float(np.linalg.norm(e)))
        if len(self._errors) > self.window:
            old = self._errors[-1 - self.window]
            if self._C is not None and self._errors[-1] > (1.0 + self.reset_growth) * old:
                self._C = np.zeros_like(self._C)
                self._errors.clear()
                self.resets += 1

    def jacobian(self, q_s, gripper_state) -> NDArray[np.float64]:
        """The base Jacobian plus the current correction."""
        J = self._base(q_s, gripper_state)
        return J if self._C is None else J + self._C


class AdaptiveASAP(_SafeguardedCorrection):
    """The offline ASAP Jacobian with a Broyden-updated correction, guarded against noise.

    ``J = J_ASAP(beta) + C``: the paper's Jacobian (eq. (9), composed with eq. (12)
    at the current gripper poses) plus a correction C, zero at first, updated from
    observed motions with Broyden's rule ``C <- C + alpha (dx - J dq) dq^T / (dq^T dq)``
    (Navarro-Alarcon et al.), where ``dq`` and ``dx`` are the changes of the actuated
    coordinates and of the servoed positions since the last update. Three
    safeguards:

    * **minimum motion**: an update waits until the grippers moved by at least
      ``min_step`` [m] (rotations count with the rod's length as lever arm) since
      the last one, so that noise on the measured ``dx`` stays small against the
      motion (the secant's baseline grows instead of the noise being divided by a
      tiny step);
    * **trust bound**: the correction is scaled down to at most ``trust`` times
      the size (Frobenius norm) of the ASAP Jacobian;
    * **reset on divergence**: when the error norm grew by more than
      ``reset`` (relative) over the last ``window`` observations, C returns to zero:
      the offline model again.

    Needs only the servoed points and the grippers' state. :class:`SafeguardedBroyden`
    is the same correction on another base Jacobian.

    Parameters
    ----------
    rest, rig, servoed
        As :class:`OfflineASAP`.
    alpha : float, optional
        Broyden rate, in (0, 1].
    min_step : float, optional
        Minimum gripper motion [m] between two updates.
    trust : float, optional
        Largest correction, relative to the ASAP Jacobian.
    reset : float, optional
        Relative growth of ``||e||`` over ``window`` steps that resets the correction.
    window : int, optional
        Steps over which the growth is measured.

    Notes
    -----
    ``alpha``, ``min_step``, ``trust``, ``reset_growth`` and ``window`` are read as the
    source runs: each is checked when set and applies from the next observation.
    """

    offline = Fixed("the correction is added to its Jacobian")

    def __init__(
        self,
        rest: ArrayLike,
        rig: Rig,
        servoed: Sequence[int],
        alpha: float = 0.5,
        min_step: float = 5e-3,
        trust: float = 1.0,
        reset: float = 0.5,
        window: int = 10,
    ) -> None:
        super().__init__(rest, rig, servoed, alpha, min_step, trust, reset, window)
        self.offline = OfflineASAP(self.rest, rig, self.servoed)

    def _base(self, q_s, gripper_state) -> NDArray[np.float64]:
        """J_sg of eq. (9), or ``J_sg J_gp(beta)`` of eq. (12) at the current gripper poses."""
        return self.offline.jacobian(None, gripper_state)


class SafeguardedBroyden(_SafeguardedCorrection):
    """Broyden's Jacobian from diminishing rigidity, with adaptive ASAP's three safeguards.

    ``J = J_DR + C``: the diminishing-rigidity Jacobian (:class:`DiminishingRigidity`)
    taken at the first observation and kept (as :class:`Broyden` starts), plus a
    correction C updated exactly as :class:`AdaptiveASAP`'s, with the same rule,
    safeguards, parameters and defaults: an update waits for ``min_step`` of gripper
    motion, C is bounded by ``trust`` times the size (Frobenius norm) of J_DR, and C
    returns to zero when the error grows by more than ``reset`` over ``window``
    steps. The starting Jacobian is the only difference from adaptive ASAP.

    The base differs in one more way for pose grippers (law (13)): adaptive ASAP's
    base ``J_sg J_gp(beta)`` follows the gripper angles (eq. (12)), while this base
    is the diminishing-rigidity Jacobian at the first observation's shape and gripper
    poses, frozen there. A reset returns J to that starting Jacobian. Before the first
    observation the Jacobian is diminishing rigidity at the given state. Needs only
    the servoed points and the grippers' state.

    Parameters
    ----------
    rest, rig, servoed
        As :class:`OfflineASAP`.
    k : float, optional
        Decay of the starting diminishing-rigidity Jacobian (1/m).
    alpha, min_step, trust, reset, window : optional
        As :class:`AdaptiveASAP` (the trust bound relative to the starting Jacobian).

    Notes
    -----
    ``alpha``, ``min_step``, ``trust``, ``reset_growth`` and ``window`` are read as the
    source runs: each is checked when set and applies from the next observation.
    """

    start = Fixed("the estimate starts from it")

    def __init__(
        self,
        rest: ArrayLike,
        rig: Rig,
        servoed: Sequence[int],
        k: float = 5.0,
        alpha: float = 0.5,
        min_step: float = 5e-3,
        trust: float = 1.0,
        reset: float = 0.5,
        window: int = 10,
    ) -> None:
        super().__init__(rest, rig, servoed, alpha, min_step, trust, reset, window)
        self.start = DiminishingRigidity(self.rest, rig, self.servoed, k)
        self._J0: NDArray[np.float64] | None = None

    def _start(self, x: NDArray[np.float64], state: NDArray[np.float64]) -> None:
        """Freeze the diminishing-rigidity Jacobian at the first observation."""
        poses = state if self.rig.law == 13 else None
        self._J0 = frozen(np.array(self.start.jacobian(x.reshape(-1, 2), poses), dtype=float))

    def _base(self, q_s, gripper_state) -> NDArray[np.float64]:
        """The starting Jacobian (diminishing rigidity at ``q_s`` until the first observation)."""
        if self._J0 is None:
            return self.start.jacobian(q_s, gripper_state)
        return self._J0
