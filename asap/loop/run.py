"""The closed loop: a controller driving a simulated rod (plant), step by step.

:func:`simulate` is the loop itself; sensing (:class:`Sensor`), the robot's
speed limits (:func:`limit_command`) and the force-limited stretch
(:func:`limit_strain`) are small helpers it calls once per step.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import as_array, as_points, frozen
from ..control.law import limit_command
from ..geometry import rod_length
from ..rig import Rig
from .record import Record
from .settings import LoopSettings

__all__ = ["LoopDiverged", "Sensor", "limit_strain", "simulate"]


class LoopDiverged(RuntimeError):
    """The closed loop ran away: a non-finite command or gripper state, or grippers
    commanded farther than ``DIVERGED`` times the rod's length (plus the initial error)
    from where they started."""


#: the grippers commanded this many rod lengths (plus the initial error) away: the loop diverged
DIVERGED = 1e3


def _largest_gain(controller) -> float:
    """The largest gain (modulus of an eigenvalue of the gain matrix), NaN if unknown."""
    try:
        return float(np.abs(np.linalg.eigvals(np.atleast_2d(controller.gain))).max())
    except (AttributeError, TypeError, ValueError, np.linalg.LinAlgError):
        return float("nan")


def _diverged(controller, step: int, what: str, e, dt: float) -> LoopDiverged:
    k = _largest_gain(controller)
    return LoopDiverged(
        f"the loop diverged at step {step}: {what} (|e| = {np.linalg.norm(e):.3g}). The discrete "
        f"loop is unstable when gain * dt >= 2; here the largest gain is {k:.3g} and "
        f"dt = {dt:g}, so gain * dt = {k * dt:.3g}: lower the gain or dt, or set max_speed to "
        "bound the command"
    )


class Sensor:
    """What the controller sees: the shape of ``delay`` steps ago plus Gaussian noise.

    Parameters
    ----------
    settings : LoopSettings
        Its ``noise``, ``delay`` and ``seed``.
    """

    def __init__(self, settings: LoopSettings) -> None:
        self.noise, self.delay = settings.noise, settings.delay
        self.rng = np.random.default_rng(settings.seed)

    def shape(self, shapes: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
        """The sensed shape, from the history of true shapes."""
        seen = shapes[max(0, len(shapes) - 1 - self.delay)]
        if self.noise > 0:
            seen = seen + self.rng.normal(0.0, self.noise, size=seen.shape)
        return seen

    def state(self, states: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
        """The grippers' state as the controller learns it (delayed like the shape)."""
        return states[max(0, len(states) - 1 - self.delay)]


def limit_strain(plant, place, state, v, dt, q_prev, limit, last_length):
    """The force-limited robot: shorten a gripper motion (by halving) to the largest part that
    keeps the rod within ``limit`` of length; ``None`` if no part does and the robot must stop.

    Returns ``(q, v)``: the equilibrium reached and the applied command.
    """
    q = plant.equilibrium(place(state + dt * v))
    frac = 1.0
    while plant.length() > limit and frac > 1e-3:
        frac *= 0.5
        plant.shape = q_prev
        q = plant.equilibrium(place(state + frac * dt * v))
    if plant.length() > limit and plant.length() > last_length:
        plant.shape = q_prev
        return None
    return q, frac * v


def simulate(
    controller,
    plant,
    target: ArrayLike,
    settings: LoopSettings | None = None,
    *,
    initial: ArrayLike | None = None,
    **overrides: Any,
) -> Record:
    """Run ``controller`` against ``plant`` until ``||e|| <= tol`` or the step budget.

    With ``settle`` > 1 (:class:`LoopSettings`), the run arrives once ``||e|| <= tol`` has
    held on that many consecutive steps (the benchmark's arrival rule); the tolerances of
    ``sweep`` are watched by the same rule, and the record gives when each settled.

    Each step: sense the servoed nodes of the plant's current shape (through
    :class:`Sensor`), let the controller observe the sensed shape if its
    Jacobian source uses one, compute the gripper velocities (law (11) or
    (13)), limit them (:func:`limit_command`), move the grippers by ``dt * v``
    (a pose gripper places its two nodes with :func:`asap.gripped_nodes_from_pose`,
    :meth:`asap.Rig.place`), and let the plant settle quasi-statically
    (with ``max_strain``, :func:`limit_strain`). Anchored nodes stay where they
    start. An unreachable target ends with bounded velocities and the residual
    in the record; the record's errors are the true ones.

    Parameters
    ----------
    controller : ShapeController
        The controller (its rig names the held and anchored nodes).
    plant : Plant
        The simulated rod; ``plant.constrained`` must be exactly the rig's
        held and anchored nodes (any order).
    target : array_like
        The servoed points' targets (or ``[x, y, beta]`` for a pose feature).
    settings : LoopSettings, optional
        How the loop runs; default ``LoopSettings()``.
    initial : array_like, optional
        Starting shape (default: the plant's current shape, which for a new
        plant is its rest shape); the plant is first brought to equilibrium there.
    **overrides
        Fields of :class:`LoopSettings` to change, e.g. ``dt=0.1``.

    Returns
    -------
    Record
        The run, with the rig, servoed nodes, targets and settings.

    Raises
    ------
    ValueError
        If the controller or the plant is of the wrong kind, they do not fit
        together (sizes, nodes) or the target is malformed (it is copied, so a
        later change to the caller's array does not reach the run).
    LoopDiverged
        If a command or the gripper state becomes non-finite, or a gripper is
        commanded more than ``DIVERGED`` times the rod's length plus the
        initial error from where it started (an unstable gain: reduce
        ``gain * dt`` below 2); the message gives the step and ``gain * dt``.

    Examples
    --------
    >>> import asap
    >>> rest = asap.straight_rod(30, 1.0)
    >>> rig = asap.Rig.both_ends(30)
    >>> ctrl = asap.ShapeController(rest, [15], rig)
    >>> plant = asap.ARAPRod(rest, rig)
    >>> rec = asap.simulate(ctrl, plant, [[0.5, 0.05]], dt=0.1, steps=200)
    >>> rec.converged
    True
    """
    settings = _check_parts(controller, plant, settings, overrides)
    rig: Rig = controller.rig
    perm = rig.order_for(plant.constrained)
    # a read-only copy (the caller may change theirs), checked once against the feature
    tgt = as_array(target, "target")
    features = getattr(controller, "features", None)
    if features is not None:
        features.check_target(tgt)
    frozen(tgt)
    dt, tol, steps = settings.dt, settings.tol, settings.steps
    sensor = Sensor(settings)

    if initial is not None:
        plant.shape = as_points(initial, "initial shape", n=plant.n)
    q = plant.shape
    p = np.asarray(q, dtype=float)[plant.constrained].copy()
    q = plant.equilibrium(p)
    pose_law = rig.law == 13
    state = rig.state(q)
    anchors = q[list(rig.anchored)].copy()
    lengths = controller.grip_lengths
    servoed = list(controller.servoed)
    limit = (
        np.inf if settings.max_strain is None else (1.0 + settings.max_strain) * plant.rest_length()
    )
    guard = _Guard(controller, state, controller.error(q[servoed], tgt), dt)

    def place(st):
        placed = rig.place(st, anchors, lengths)
        return placed if perm is None else placed[perm]

    rec = _Recorder(q, state, plant)
    arrival = _Arrival(settings)
    converged = blocked = stalled = impatient = False
    diverged = None
    for _ in range(steps + 1):
        e = controller.error(q[servoed], tgt)
        rec.errors.append(e)
        if arrival.arrived(np.linalg.norm(e), len(rec.vels)):
            converged = True
            break
        if len(rec.vels) == steps:
            break
        if (
            settings.stall is not None
            and not arrival.within
            and rec.stalled(settings.stall, settings.stall_drop, tol)
        ):
            stalled = True
            break
        if arrival.out_of_patience():
            impatient = True
            break
        seen = sensor.shape(rec.shapes)
        t0 = time.perf_counter()
        controller.observe(seen, sensor.state(rec.states))
        v = controller.velocity(seen[servoed], tgt, state if pose_law else None)
        elapsed = time.perf_counter() - t0
        condition = float(getattr(controller, "last_condition", np.nan))
        v = limit_command(v, settings.max_speed, settings.max_rate)
        try:
            guard.check(state, v, e, len(rec.vels))
        except LoopDiverged as err:
            if settings.on_divergence == "raise":
                raise
            diverged = str(err)
            break
        q_prev = q
        if settings.max_strain is None:
            q = plant.equilibrium(place(state + dt * v))
        else:
            moved = limit_strain(plant, place, state, v, dt, q_prev, limit, rec.length[-1])
            if moved is None:
                # no part of the commanded motion keeps the rod within the strain limit:
                # the force-limited robot stops here
                q = q_prev
                blocked = True
                break
            q, v = moved
        state = state + dt * v
        rec.step(q, v, state, plant, elapsed, condition)
    return rec.record(
        dt,
        targets=tgt,
        converged=converged,
        rig=rig,
        servoed=tuple(servoed),
        settings=settings,
        feature=controller.feature,
        weights=controller.weights,
        blocked=blocked,
        stalled=stalled,
        out_of_patience=impatient,
        diverged=diverged,
        arrived_at=arrival.arrived_at,
        hover_share=arrival.hover_share,
        settled=arrival.settled(),
    )


def _check_parts(controller, plant, settings, overrides) -> LoopSettings:
    """The loop's settings, once the controller and the plant are seen to fit together."""
    if settings is None:
        settings = LoopSettings()
    elif not isinstance(settings, LoopSettings):
        raise ValueError(f"settings must be an asap.LoopSettings, got {type(settings).__name__}")
    if overrides:
        settings = settings.replace(**overrides)
    for attr in ("rig", "rest", "servoed", "error", "velocity", "observe"):
        if not hasattr(controller, attr):
            raise ValueError(
                "controller must be a shape controller (asap.ShapeController or "
                f"asap.make_controller), got {type(controller).__name__}: it has no {attr!r}"
            )
    for attr in ("n", "constrained", "shape", "equilibrium", "scales", "length"):
        if not hasattr(plant, attr):
            raise ValueError(
                "plant must be a simulated rod (asap.ASAPRod, ARAPRod, ElasticRod, ...), got "
                f"{type(plant).__name__}: it has no {attr!r}"
            )
    if len(controller.rest) != plant.n:
        raise ValueError(
            f"the controller is built for a rod of {len(controller.rest)} nodes but the plant "
            f"has {plant.n}: build both from the same rest shape"
        )
    ring, plant_ring = bool(controller.rig.closed), bool(getattr(plant, "closed", False))
    if ring != plant_ring:
        raise ValueError(
            f"the controller is built for {'a closed ring' if ring else 'an open rod'} but the "
            f"plant is {'a closed ring' if plant_ring else 'an open rod'}: build both for the "
            "same rod (a ring rig, asap.Rig(..., closed=True), for a ring)"
        )
    own = getattr(getattr(controller, "source", None), "plant", None)
    if own is not None and own is not plant:
        raise ValueError(
            "the controller's oracle reads the Jacobian of another plant than the one this "
            "loop runs: build it with make_controller('oracle', ..., plant=<this plant>)"
        )
    return settings


class _Guard:
    """Stops a run that diverges: a non-finite command or state, or grippers sent too far."""

    def __init__(self, controller, state: NDArray[np.float64], e0, dt: float) -> None:
        self.controller, self.dt = controller, dt
        self.start = state[:, :2].copy()
        rod = float(rod_length(controller.rest, controller.rig.closed))
        #: farther than this from the start [m], a gripper has run away
        self.far = DIVERGED * (rod + float(np.linalg.norm(e0)))

    def check(self, state, v, e, step: int) -> None:
        dt = self.dt
        if not (np.all(np.isfinite(v)) and np.all(np.isfinite(state + dt * v))):
            raise _diverged(
                self.controller, step, "the command or the gripper state is no longer finite", e, dt
            )
        moved_by = float(np.hypot(*(state[:, :2] + dt * v[:, :2] - self.start).T).max())
        if moved_by > self.far:
            raise _diverged(
                self.controller,
                step,
                f"a gripper was commanded {moved_by:.3g} m from where it started, more than "
                f"{DIVERGED:g} times the rod's length plus the initial error ({self.far:.3g} m)",
                e,
                dt,
            )


class _Arrival:
    """The benchmark's arrival rule (:attr:`LoopSettings.settle`), step by step: how many
    consecutive steps the true ``||e||`` has been within ``tol`` and within each tolerance
    of the sweep, and how many steps since the first one within ``tol`` were within it."""

    def __init__(self, settings: LoopSettings) -> None:
        self.tol, self.window, self.sweep = settings.tol, settings.settle, settings.sweep
        #: whether the last step was within tol, and how many in a row were
        self.within, self.run = False, 0
        self.runs = [0] * len(self.sweep)
        self.first: list[int | None] = [None] * len(self.sweep)
        self.arrived_at: int | None = None
        #: steps since the first one within tol (inclusive), and those of them within tol
        self.since = self.hovered = 0
        #: the no-progress rule (LoopSettings.patience): every error norm so far, the
        #: smallest up to each step, and the last step within tol
        self.patience, self.drop = settings.patience, settings.patience_drop
        self.norms: list[float] = []
        self.best: list[float] = []
        self.last_within: int | None = None

    def arrived(self, norm: float, step: int) -> bool:
        """Step ``step`` (the error after ``step`` control steps) had ``||e|| = norm``:
        whether the run has now arrived (``settle`` consecutive steps within ``tol``)."""
        self.within = bool(norm <= self.tol)
        if self.patience is not None:
            self.norms.append(float(norm))
            self.best.append(min(self.best[-1], float(norm)) if self.best else float(norm))
            if self.within:
                self.last_within = len(self.norms) - 1
        self.run = self.run + 1 if self.within else 0
        if self.within or self.since:
            self.since += 1
            self.hovered += self.within
        for i, tol in enumerate(self.sweep):
            self.runs[i] = self.runs[i] + 1 if norm <= tol else 0
            if self.first[i] is None and self.runs[i] >= self.window:
                self.first[i] = step
        if self.within and self.run >= self.window:
            self.arrived_at = step - self.window + 1
            return True
        return False

    def out_of_patience(self) -> bool:
        """The no-progress rule (:attr:`LoopSettings.patience`) on the steps so far: none
        of the last ``patience`` was within ``tol``, and their smallest error is above
        ``(1 - patience_drop)`` times the smallest before them."""
        w = self.patience
        k = len(self.norms) - 1  # the last step
        if w is None or k < w:
            return False
        if self.last_within is not None and self.last_within > k - w:
            return False
        return min(self.norms[k - w + 1 :]) > (1.0 - self.drop) * self.best[k - w]

    @property
    def hover_share(self) -> float | None:
        """The share of the steps since the first one within ``tol`` that were within it."""
        return self.hovered / self.since if self.since else None

    def settled(self) -> tuple[tuple[float, int | None], ...]:
        """``(tolerance, step)`` for each tolerance of the sweep (step None: not settled)."""
        return tuple(zip(self.sweep, self.first, strict=True))


class _Recorder:
    """What a run records, step by step: the shapes, gripper states and commands, the triad
    scales and the rod's length, and what the controller and the plant report."""

    def __init__(self, q: NDArray[np.float64], state: NDArray[np.float64], plant) -> None:
        self.shapes = [q]
        self.states = [state.copy()]
        self.errors: list[NDArray[np.float64]] = []
        self.vels: list[NDArray[np.float64]] = []
        self.plant_converged: list[bool] = []
        self.compute_time: list[float] = []
        self.condition: list[float] = []
        s = plant.scales()
        self.s_min, self.s_max, self.length = [s.min()], [s.max()], [plant.length()]

    def step(self, q, v, state, plant, elapsed: float, condition: float) -> None:
        """One control step taken: the command ``v`` moved the grippers to ``state``."""
        self.compute_time.append(elapsed)
        self.condition.append(condition)
        self.plant_converged.append(bool(getattr(plant, "converged", True)))
        s = plant.scales()
        self.shapes.append(q)
        self.vels.append(v)
        self.states.append(state.copy())
        self.s_min.append(s.min())
        self.s_max.append(s.max())
        self.length.append(plant.length())

    def stalled(self, window: int, drop: float, tol: float) -> bool:
        """No progress over the last ``window`` steps: ``||e||`` fell by less than ``drop`` of
        itself, and the grippers moved less than ``tol`` in all (the sum of each step's
        largest gripper displacement)."""
        if len(self.errors) <= window:
            return False
        now = float(np.linalg.norm(self.errors[-1]))
        before = float(np.linalg.norm(self.errors[-1 - window]))
        if before - now >= drop * now:
            return False
        moves = np.diff(np.array(self.states[-1 - window :])[..., :2], axis=0)
        return float(np.hypot(moves[..., 0], moves[..., 1]).max(axis=1).sum()) < tol

    def record(self, dt: float, *, rig: Rig, **fields: Any) -> Record:
        K = len(self.vels)
        return Record(
            t=dt * np.arange(K + 1),
            shapes=np.array(self.shapes),
            errors=np.array(self.errors),
            velocities=np.array(self.vels).reshape(K, rig.n_grippers, rig.gripper_dof),
            grippers=np.array(self.states),
            s_min=np.array(self.s_min),
            s_max=np.array(self.s_max),
            length=np.array(self.length),
            rig=rig,
            plant_converged=np.array(self.plant_converged, dtype=bool),
            compute_time=np.array(self.compute_time),
            condition=np.array(self.condition),
            **fields,
        )
