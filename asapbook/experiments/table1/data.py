"""Table I of the paper (Sect. V-B) exactly as printed, and the objects of the experiments."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["N_NODES", "RODS", "TABLE1", "Experiment", "experiment"]

#: Number of nodes the paper uses for every object (Sect. V-B).
N_NODES = 50

#: The three objects of Sect. V-B and their lengths [m].
RODS = {"plastic rod": 0.87, "foam rod": 0.87, "small foam rod": 0.26}


@dataclass(frozen=True)
class Experiment:
    """One row group of Table I.

    ``feature`` is ``"pose"`` (experiments 1-3: ``[x, y, beta]`` of one point,
    m, m, rad) or ``"position"`` (experiments 4-7: ``[x, y]`` of each point, m).
    ``initial`` and ``target`` hold one row per controlled point, as printed.
    """

    number: int
    feature: str
    initial: tuple[tuple[float, ...], ...]
    target: tuple[tuple[float, ...], ...]

    @property
    def n_points(self) -> int:
        return len(self.initial)

    @property
    def initial_array(self) -> NDArray[np.float64]:
        return np.array(self.initial, dtype=float)

    @property
    def target_array(self) -> NDArray[np.float64]:
        return np.array(self.target, dtype=float)

    @property
    def target_vector(self) -> NDArray[np.float64]:
        """The target as the controller takes it: ``[x, y, beta]`` or the stacked positions."""
        return self.target_array.ravel()


#: Table I of the paper, "State of the controlled points in the performed experiments",
#: exactly as printed: initial pose / target pose (m, m, rad) for 1-3, initial /
#: target positions (m, m) of each point for 4-7.
TABLE1: tuple[Experiment, ...] = (
    Experiment(1, "pose", ((0.086, 0.650, 1.609),), ((0.296, 0.502, 1.915),)),
    Experiment(2, "pose", ((-0.027, 0.266, 1.467),), ((-0.146, 0.198, 1.258),)),
    Experiment(3, "pose", ((0.019, 0.678, 1.571),), ((-0.283, 0.551, 1.144),)),
    Experiment(4, "position", ((0.047, 0.601), (0.072, 0.772)), ((0.096, 0.505), (0.226, 0.619))),
    Experiment(5, "position", ((0.037, 0.564), (0.072, 0.735)), ((-0.345, 0.425), (-0.273, 0.584))),
    Experiment(
        6,
        "position",
        ((-0.065, 0.529), (-0.044, 0.640), (-0.012, 0.753)),
        ((0.040, 0.519), (0.101, 0.614), (0.177, 0.715)),
    ),
    Experiment(
        7,
        "position",
        ((-0.044, 0.529), (-0.024, 0.659), (-0.006, 0.787)),
        ((-0.232, 0.470), (-0.234, 0.601), (-0.204, 0.719)),
    ),
)


def experiment(number: int) -> Experiment:
    """The Table I entry of experiment ``number`` (1-7)."""
    for e in TABLE1:
        if e.number == number:
            return e
    raise ValueError(f"Table I has experiments 1-7, got {number!r}")
