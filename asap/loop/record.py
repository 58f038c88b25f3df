"""What a closed-loop run produced (:class:`Record`), and several stages joined into one."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from .._checks import keeps_read_only
from ..rig import Rig
from .settings import LoopSettings

__all__ = ["Record", "StagedRecord", "concat_records"]


@keeps_read_only
@dataclass
class Record:
    """What a closed-loop run produced, one entry per control step, and who held what.

    Attributes
    ----------
    t : numpy.ndarray
        ``(K+1,)`` times [s].
    shapes : numpy.ndarray
        ``(K+1, n, 2)`` the rod's shape before each step and at the end.
    errors : numpy.ndarray
        ``(K+1, n_e)`` the controller's true error vector (eq. (10), or a pose error).
    velocities : numpy.ndarray
        ``(K, n_g, 2)`` (law (11)) or ``(K, n_e, 3)`` (law (13)) the applied commands.
    grippers : numpy.ndarray
        ``(K+1, ...)`` the gripper state: gripped-node positions or gripper poses.
    s_min, s_max : numpy.ndarray
        Range of the triad scales s_k (eq. (14)) at every sample.
    length : numpy.ndarray
        The rod's length [m] at every sample.
    targets : numpy.ndarray
        The target the controller servoed to.
    converged : bool
        Whether the run arrived: ``||e|| <= settings.tol`` held on ``settings.settle``
        consecutive steps (with ``settle`` 1, was reached).
    rig : Rig
        The grasp.
    servoed : tuple of int
        The servoed nodes.
    settings : LoopSettings
        How the loop ran.
    feature : str
        ``"position"`` or ``"pose"``.
    weights : numpy.ndarray or None
        ``(p, n_s)`` weights of points between nodes, if any.
    plant_converged : numpy.ndarray
        Whether the plant's solver converged at each step.
    compute_time : numpy.ndarray
        The controller's time per step [s].
    condition : numpy.ndarray
        ``sigma_min / sigma_max`` of the Jacobian the law inverted at each step
        (:attr:`asap.ShapeController.last_condition`; below the controller's damping the
        command was damped).
    blocked : bool
        The strain limit stopped the robot.
    stalled : bool
        The stall detector ended the run (``LoopSettings.stall``).
    out_of_patience : bool
        The no-progress rule ended the run (``LoopSettings.patience``).
    diverged : str or None
        Why the run diverged, if it ended so (``LoopSettings.on_divergence = "stop"``).
    arrived_at : int or None
        The step at which the run arrived (the benchmark's arrival rule,
        ``LoopSettings.settle``): the first of the ``settle`` consecutive steps within
        ``tol`` that ended the run, so ``steps - settle + 1`` (``steps`` itself with
        ``settle`` 1); None if it did not arrive. Step ``k`` is sample ``k`` of
        ``errors`` (time ``t[k]``).
    hover_share : float or None
        Of the steps from the first one within ``tol`` (inclusive) to the end of the run,
        the share whose ``||e||`` is within ``tol``; None if none ever was.
    settled : tuple of (float, int or None)
        ``(tolerance, step)`` for each tolerance of ``LoopSettings.sweep``, in its order
        (read it as the mapping :attr:`settled_at`).
    """

    t: NDArray[np.float64]
    shapes: NDArray[np.float64]
    errors: NDArray[np.float64]
    velocities: NDArray[np.float64]
    grippers: NDArray[np.float64]
    s_min: NDArray[np.float64]
    s_max: NDArray[np.float64]
    length: NDArray[np.float64]
    targets: NDArray[np.float64]
    converged: bool
    rig: Rig
    servoed: tuple[int, ...]
    settings: LoopSettings = field(default_factory=LoopSettings)
    feature: str = "position"
    weights: NDArray[np.float64] | None = None
    plant_converged: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, dtype=bool))
    compute_time: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    condition: NDArray[np.float64] = field(default_factory=lambda: np.zeros(0))
    blocked: bool = False
    stalled: bool = False
    out_of_patience: bool = False
    diverged: str | None = None
    arrived_at: int | None = None
    hover_share: float | None = None
    settled: tuple[tuple[float, int | None], ...] = ()

    #: What can become of a run (:attr:`outcome`).
    OUTCOMES = (
        "arrived",
        "stalled",
        "out of patience",
        "diverged",
        "stopped by the strain limit",
        "out of budget",
    )

    @property
    def outcome(self) -> str:
        """What became of the run, one of :attr:`OUTCOMES`: it arrived (``||e|| <= tol``, on
        ``settings.settle`` consecutive steps), the stall detector found it stuck, the
        no-progress rule (``settings.patience``) ended it, it diverged, the strain limit
        stopped the robot, or the step budget ran out."""
        if self.converged:
            return "arrived"
        if self.blocked:
            return "stopped by the strain limit"
        if self.diverged is not None:
            return "diverged"
        if self.stalled:
            return "stalled"
        if self.out_of_patience:
            return "out of patience"
        return "out of budget"

    @property
    def reason(self) -> str:
        """The outcome in one line, with the numbers behind it."""
        e, tol, k = self.residual, self.tol, self.steps
        mm = f"{1e3 * e:.3g} mm from the targets"
        window = self.settings.settle
        arrived = f"arrived after {k} steps, {mm} (tolerance {1e3 * tol:.3g} mm)"
        if window > 1:
            arrived = (
                f"arrived at step {self.arrived_at} and stayed within the tolerance "
                f"({1e3 * tol:.3g} mm) for {window} steps, to step {k}, {mm}"
            )
        return {
            "arrived": arrived,
            "stalled": f"stalled after {k} steps at {mm}: the error no longer falls and the "
            "grippers no longer move",
            "out of patience": f"out of patience after {k} steps at {mm}: for "
            f"{self.settings.patience} steps the error was never within the tolerance and "
            f"never improved on its best by {self.settings.patience_drop:.0%}",
            "diverged": f"diverged after {k} steps: {self.diverged}",
            "stopped by the strain limit": f"stopped after {k} steps at {mm}: every part of the "
            f"next command would stretch the rod beyond {self.settings.max_strain}",
            "out of budget": f"out of budget after {k} steps, {mm}",
        }[self.outcome]

    @property
    def tol(self) -> float:
        """The stopping tolerance of the run [m]."""
        return float(self.settings.tol)

    @property
    def error_norm(self) -> NDArray[np.float64]:
        """``||e_s||`` at every step (Fig. 3's error plot)."""
        return np.linalg.norm(self.errors, axis=1)

    @property
    def residual(self) -> float:
        """``||e_s||`` at the end of the run."""
        return float(self.error_norm[-1])

    @property
    def steps(self) -> int:
        """The control steps taken (``len(velocities)``). A run that arrived with
        ``settings.settle`` > 1 ends at the step that completed the window, so this is the
        time to success in steps and ``arrived_at`` the
        window's first step."""
        return len(self.velocities)

    @property
    def settled_at(self) -> Mapping[float, int | None]:
        """For each tolerance of ``settings.sweep`` [m], the first step at which ``||e||`` had
        been within it on ``settings.settle`` consecutive steps (the window's last step), or
        None: never within the run, which stops by ``tol`` alone, so a tolerance below
        ``tol`` may be unanswered because the run arrived first. A read-only mapping."""
        return MappingProxyType(dict(self.settled))

    def point_errors(self) -> NDArray[np.float64]:
        """Eq. (17): ``error_l`` of each servoed point over time, ``(K+1, n_points)``.

        For a pose feature, columns are the position error and ``|error_beta|``.
        """
        e = self.errors
        if self.feature == "pose":
            return np.stack([np.hypot(e[:, 0], e[:, 1]), np.abs(e[:, 2])], axis=1)
        return np.hypot(e[:, 0::2], e[:, 1::2])

    def points(self, i: int = -1) -> NDArray[np.float64]:
        """The servoed points at sample ``i``: the servoed nodes, or ``W q_s`` for points between nodes."""
        q = self.shapes[i][list(self.servoed)]
        return q if self.weights is None else self.weights @ q


@dataclass
class StagedRecord(Record):
    """A :class:`Record` made of consecutive control stages (see :func:`concat_records`).

    ``stage`` ``(K+1,)`` holds the stage number (0, 1, ...) of every sample;
    ``stage_targets``, ``stage_servoed``, ``stage_weights`` what each stage
    servoed. The inherited ``targets``, ``servoed`` and ``settings`` are the last
    stage's, as are ``residual`` and ``tol``; ``converged`` is true when every
    stage converged. ``hover_share`` and ``settled`` are the last stage's too, and
    ``arrived_at`` is the last stage's arrival when every stage arrived (None
    otherwise); their steps count from the record's first step, as ``steps`` does.
    """

    stage: NDArray[np.int_] = field(default_factory=lambda: np.zeros(0, dtype=int))
    stage_targets: list = field(default_factory=list)
    stage_servoed: list = field(default_factory=list)
    stage_weights: list = field(default_factory=list)
    stage_tols: list = field(default_factory=list)
    stage_converged: list = field(default_factory=list)

    @property
    def n_stages(self) -> int:
        return len(self.stage_targets)

    def stage_slices(self) -> list[slice]:
        """The samples of each stage, as slices into ``t``, ``shapes``, ``errors``, ..."""
        out = []
        for k in range(self.n_stages):
            idx = np.flatnonzero(self.stage == k)
            out.append(slice(int(idx[0]), int(idx[-1]) + 1))
        return out

    @property
    def stage_residuals(self) -> NDArray[np.float64]:
        """``||e_s||`` at the end of each stage."""
        norm = self.error_norm
        return np.array([norm[s.stop - 1] for s in self.stage_slices()])

    def points(self, i: int = -1) -> NDArray[np.float64]:
        k = int(self.stage[i])
        q = self.shapes[i][list(self.stage_servoed[k])]
        W = self.stage_weights[k]
        return q if W is None else W @ q


def concat_records(records: Sequence[Record]) -> StagedRecord:
    """Join consecutive control stages into one record (the two stages of Fig. 3, Sect. V-A).

    Stage ``j + 1`` is assumed to start where stage ``j`` ended. Its times are
    shifted by the end time of stage ``j``, so the time axis is continuous: the
    instant of a stage switch appears twice, once as the last sample of the old
    stage and once as the first sample of the new one (where the error jumps
    because the servoed nodes and targets change). Velocities, one per control
    step, are joined in order. The stages must servo the same number of
    features with the same grasp.

    Parameters
    ----------
    records : sequence of Record
        The stages, in order.

    Returns
    -------
    StagedRecord
    """
    records = list(records)
    if not records:
        raise ValueError("concat_records needs at least one record")
    for j, r in enumerate(records):
        if not isinstance(r, Record):
            raise ValueError(f"stage {j} is a {type(r).__name__}, not an asap.Record")
    first = records[0]
    for j, r in enumerate(records[1:], start=1):
        if r.errors.shape[1] != first.errors.shape[1]:
            raise ValueError(
                f"stage {j} servoes {r.errors.shape[1]} error components but stage 0 servoes "
                f"{first.errors.shape[1]}: the stages of one record must servo the same number "
                "of features"
            )
        if r.shapes.shape[1:] != first.shapes.shape[1:]:
            raise ValueError(
                f"stage {j} is a rod of {r.shapes.shape[1]} nodes, stage 0 of {first.shapes.shape[1]}"
            )
        if (
            r.rig != first.rig
            or r.grippers.shape[1:] != first.grippers.shape[1:]
            or r.velocities.shape[1:] != first.velocities.shape[1:]
        ):
            raise ValueError(
                f"stage {j} has different grippers (or a different control law) than stage 0"
            )
    t, offset = [], 0.0
    for r in records:
        t.append(np.asarray(r.t, dtype=float) - r.t[0] + offset)
        offset = t[-1][-1]
    nv = first.velocities.shape[1:]
    last = records[-1]
    before = sum(r.steps for r in records[:-1])  # the control steps of the earlier stages
    converged = all(r.converged for r in records)
    return StagedRecord(
        t=np.concatenate(t),
        shapes=np.concatenate([r.shapes for r in records]),
        errors=np.concatenate([r.errors for r in records]),
        velocities=np.concatenate([np.reshape(r.velocities, (-1, *nv)) for r in records]),
        grippers=np.concatenate([r.grippers for r in records]),
        s_min=np.concatenate([r.s_min for r in records]),
        s_max=np.concatenate([r.s_max for r in records]),
        length=np.concatenate([r.length for r in records]),
        targets=last.targets,
        converged=converged,
        rig=first.rig,
        servoed=last.servoed,
        settings=last.settings,
        feature=last.feature,
        weights=last.weights,
        plant_converged=np.concatenate(
            [np.asarray(r.plant_converged, dtype=bool) for r in records]
        ),
        compute_time=np.concatenate([np.asarray(r.compute_time) for r in records]),
        condition=np.concatenate([np.asarray(r.condition) for r in records]),
        blocked=any(r.blocked for r in records),
        stalled=any(r.stalled for r in records),
        out_of_patience=any(r.out_of_patience for r in records),
        diverged=next((r.diverged for r in records if r.diverged is not None), None),
        arrived_at=(
            before + last.arrived_at if converged and last.arrived_at is not None else None
        ),
        hover_share=last.hover_share,
        settled=tuple((tol, None if k is None else before + k) for tol, k in last.settled),
        stage=np.concatenate([np.full(len(r.t), k, dtype=int) for k, r in enumerate(records)]),
        stage_targets=[r.targets for r in records],
        stage_servoed=[tuple(r.servoed) for r in records],
        stage_weights=[r.weights for r in records],
        stage_tols=[float(r.tol) for r in records],
        stage_converged=[bool(r.converged) for r in records],
    )
