"""The closed loop's settings, in one place."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .._checks import as_count, as_optional_positive, as_positive

__all__ = ["LoopSettings"]

#: fields added after results were first stored, with their defaults (see ``to_dict``)
_LATER = {
    "stall": None,
    "stall_drop": 0.01,
    "on_divergence": "raise",
    "settle": 1,
    "sweep": (),
    "patience": None,
    "patience_drop": 0.05,
}


def _seed(seed: object) -> int | tuple[int, ...]:
    if isinstance(seed, (bool,)) or seed is None:
        raise ValueError(f"seed must be an integer or a sequence of integers, got {seed!r}")
    if isinstance(seed, (list, tuple)):
        return tuple(as_count(s, "every entry of seed") for s in seed)
    return as_count(seed, "seed")


def _sweep(sweep: object) -> tuple[float, ...]:
    """The extra tolerances of ``sweep`` as a tuple of distinct positive finite floats."""
    if isinstance(sweep, np.ndarray) and sweep.ndim == 1:
        sweep = sweep.tolist()
    if isinstance(sweep, (str, bytes)) or not isinstance(sweep, Sequence):
        raise ValueError(
            f"sweep must be a sequence of tolerances [m], got {sweep!r} "
            "(write (0.002,) for one tolerance)"
        )
    tols = tuple(as_positive(v, "every entry of sweep (a tolerance [m])") for v in sweep)
    repeated = sorted({v for v in tols if tols.count(v) > 1})
    if repeated:
        raise ValueError(f"sweep lists the tolerance {repeated[0]!r} more than once")
    return tols


@dataclass(frozen=True)
class LoopSettings:
    """How the closed loop runs (:func:`asap.simulate`).

    Parameters
    ----------
    dt : float
        Control period [s]; each step moves the grippers by ``dt * v``.
    steps : int
        Step budget.
    tol : float
        The run stops, successfully, once the true ``||e||`` is at most this [m]
        (on ``settle`` consecutive steps; 0: never stop early).
    max_speed : float or None
        Largest linear speed of a gripper [m/s]: the whole command is scaled down
        by one factor (its direction kept) so no gripper exceeds it.
    max_rate : float or None
        Largest angular speed of a pose gripper [rad/s], the same way.
    max_strain : float or None
        A force-limited robot holding a nearly inextensible rod: a gripper motion
        that would stretch the rod beyond ``(1 + max_strain)`` times its rest length
        is shortened, and the run ends (``Record.blocked``) if no part of it stays
        within the limit.
    noise : float
        Standard deviation [m] of Gaussian noise on every sensed coordinate.
    delay : int
        The controller sees the shape of ``delay`` steps ago.
    seed : int or tuple of int
        Seed of the sensing noise (``numpy.random.default_rng(seed)``).
    stall : int or None
        Stop a run that has stalled (``Record.outcome == "stalled"``): over the last
        ``stall`` steps the true ``||e||`` fell by less than ``stall_drop`` of itself
        and the grippers moved, all together, less than ``tol`` (the error is stuck at
        a floor it cannot leave: an under-actuated task whose targets are out of
        reach). None (the default): never.
    stall_drop : float
        The relative fall of ``||e||`` below which a window of ``stall`` steps counts
        as no progress, in (0, 1).
    on_divergence : {"raise", "stop"}
        What a run that diverges does (a non-finite command, or grippers sent far
        away): raise :class:`asap.LoopDiverged` (the default), or end, its record
        saying so (``Record.outcome == "diverged"``).
    settle : int
        The benchmark's arrival rule (not an equation of the paper): a run arrives, and
        stops successfully, once the true ``||e||`` has been at most ``tol`` on
        ``settle`` consecutive control steps (samples of ``Record.errors``: sample
        ``k`` is the error after ``k`` steps), so that a momentary crossing of a
        tolerance near the sensing noise's floor is no success. The run then ends at
        the step that completes the window (``Record.steps``; the time to success is
        ``Record.t[-1]``), and the window's first step is ``Record.arrived_at``. While
        the error is within ``tol`` the stall detector waits. 1 (the default): the
        run stops at the first step within ``tol``.
    sweep : tuple of float
        More tolerances [m], each positive, watched in the same run by the same rule:
        ``Record.settled_at`` gives, for each, the step at which ``||e||`` had first
        been within it on ``settle`` consecutive steps (the window's last step), or
        None. Without the stall detector that is the step a run with that ``tol``
        would have stopped at: the robot moves the same up to there. The run still
        stops by ``tol`` alone: a window settled within ``tol`` is settled within
        every larger tolerance, so each of those has its answer when the run
        arrives, but a tolerance below ``tol`` may be left unanswered (None) only
        because the run stopped first. Empty by default.
    patience : int or None
        The benchmark's no-progress rule (not an equation of the paper): stop a run, out
        of patience (``Record.outcome == "out of patience"``), once none of the last
        ``patience`` steps was within ``tol`` and the smallest true ``||e||`` among them is
        above ``(1 - patience_drop)`` times the smallest before them: for that long the
        run has neither touched the tolerance nor improved on its best. Unlike ``stall``
        it does not ask the grippers to rest, so it ends a run under sensing noise that
        hovers, still moving, above the tolerance. None (the default): never.
    patience_drop : float
        The relative improvement on the best error that counts as progress for
        ``patience``, in (0, 1).

    Raises
    ------
    ValueError
        If a value is out of range or of the wrong type (a float ``steps``, ``delay``
        or ``settle`` is refused, not truncated; so is a bare number as ``sweep``).

    Examples
    --------
    >>> from asap import LoopSettings
    >>> LoopSettings(dt=0.1, steps=300, noise=1e-3).replace(delay=3).delay
    3
    >>> LoopSettings(noise=1e-3, tol=2e-3, settle=10, sweep=[3e-3, 5e-3]).sweep
    (0.003, 0.005)
    """

    dt: float = 0.05
    steps: int = 2000
    tol: float = 1e-4
    max_speed: float | None = None
    max_rate: float | None = None
    max_strain: float | None = None
    noise: float = 0.0
    delay: int = 0
    seed: int | tuple[int, ...] = 0
    stall: int | None = None
    stall_drop: float = 0.01
    on_divergence: str = "raise"
    settle: int = 1
    sweep: tuple[float, ...] = ()
    patience: int | None = None
    patience_drop: float = 0.05

    def __post_init__(self) -> None:
        checked = {
            "dt": as_positive(self.dt, "dt"),
            "steps": as_count(self.steps, "steps"),
            "tol": as_positive(self.tol, "tol", allow_zero=True),
            "max_speed": as_optional_positive(self.max_speed, "max_speed"),
            "max_rate": as_optional_positive(self.max_rate, "max_rate"),
            "max_strain": as_optional_positive(self.max_strain, "max_strain"),
            "noise": as_positive(self.noise, "noise (a standard deviation)", allow_zero=True),
            "delay": as_count(self.delay, "delay (a number of steps)"),
            "seed": _seed(self.seed),
            "stall": None if self.stall is None else as_count(self.stall, "stall", minimum=2),
            "stall_drop": as_positive(self.stall_drop, "stall_drop"),
            "on_divergence": self.on_divergence,
            "settle": as_count(self.settle, "settle (a number of consecutive steps)", minimum=1),
            "sweep": _sweep(self.sweep),
            "patience": (
                None
                if self.patience is None
                else as_count(self.patience, "patience (a number of steps)", minimum=1)
            ),
            "patience_drop": as_positive(self.patience_drop, "patience_drop"),
        }
        if not checked["stall_drop"] < 1.0:
            raise ValueError(f"stall_drop is a fraction in (0, 1), got {self.stall_drop!r}")
        if not checked["patience_drop"] < 1.0:
            raise ValueError(f"patience_drop is a fraction in (0, 1), got {self.patience_drop!r}")
        if self.on_divergence not in ("raise", "stop"):
            raise ValueError(f"on_divergence must be 'raise' or 'stop', got {self.on_divergence!r}")
        for k, v in checked.items():
            object.__setattr__(self, k, v)

    def replace(self, **changes: Any) -> LoopSettings:
        """A copy with some fields changed (validated again)."""
        unknown = set(changes) - set(self.__dataclass_fields__)
        if unknown:
            raise ValueError(
                f"unknown loop setting(s) {sorted(unknown)}: LoopSettings has "
                f"{', '.join(self.__dataclass_fields__)}"
            )
        return LoopSettings(**{**asdict(self), **changes})

    def to_dict(self) -> dict:
        """The fields as a JSON-friendly dict (the seed and the sweep as lists).

        The stall detector's, the divergence, the arrival rule's (``settle``, ``sweep``)
        and the no-progress rule's fields (``patience``, ``patience_drop``) are left out
        while they have their defaults, so that settings stored
        before they existed read back equal."""
        d = asdict(self)
        if isinstance(d["seed"], tuple):
            d["seed"] = list(d["seed"])
        for name in _LATER:
            if d[name] == _LATER[name]:
                del d[name]
        if "sweep" in d:
            d["sweep"] = list(d["sweep"])
        return d

    @classmethod
    def from_dict(cls, d: dict) -> LoopSettings:
        """The settings stored by :meth:`to_dict`."""
        if not isinstance(d, dict):
            raise ValueError(f"loop settings must be a dict, got {type(d).__name__}")
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown loop setting(s) {sorted(unknown)}")
        return cls(**d)
