"""The closed loop's settings, in one place."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from .._checks import as_count, as_optional_positive, as_positive

__all__ = ["LoopSettings"]


def _seed(seed: object) -> int | tuple[int, ...]:
    if isinstance(seed, (bool,)) or seed is None:
        raise ValueError(f"seed must be an integer or a sequence of integers, got {seed!r}")
    if isinstance(seed, (list, tuple)):
        return tuple(as_count(s, "every entry of seed") for s in seed)
    return as_count(seed, "seed")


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
        (0: never stop early).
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

    Raises
    ------
    ValueError
        If a value is out of range or of the wrong type (a float ``steps`` or
        ``delay`` is refused, not truncated).

    Examples
    --------
    >>> from asap import LoopSettings
    >>> LoopSettings(dt=0.1, steps=300, noise=1e-3).replace(delay=3).delay
    3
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
        }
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
        """The fields as a JSON-friendly dict (the seed as a list if it is a sequence)."""
        d = asdict(self)
        if isinstance(d["seed"], tuple):
            d["seed"] = list(d["seed"])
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
