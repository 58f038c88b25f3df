"""The simulation of the paper's Sect. V-A (Fig. 3): two control stages on an ARAP rod.

The paper's set-up: an elastic rod of length 1 m simulated with the ARAP
model and n = 60 nodes, two grippers at the end nodes, no anchored nodes,
law (11) (no gripper rotation), and two control stages, each with its own
two servoed nodes and targets. The paper gives neither the servoed nodes
nor the targets; the values in :data:`STAGES` are **our choice**.

How they were chosen, so that they are reachable: for each stage we picked
the servoed nodes and where the two grippers should end up (``grippers``),
moved the grippers of a separate ARAP rod there along straight lines (from
the straight rest shape for stage 1, from the end of stage 1 for stage 2;
see :func:`reference_targets`), and wrote down the positions the servoed
nodes took, rounded to the millimetre (``targets``). The rod then arches:
stage 1 tilts it into an asymmetric arch, stage 2 folds it into a deep arch
tilted the other way. Node indices are 0-based (the paper's node k is our
k - 1).

The rod rests a micrometre off straight (:func:`rest_shape`, the imperfection
the benchmark uses), and the controller is built from the same rest shape. A
rod held by position grippers has several equilibria for the same gripper
positions: pushed end to end, a straight rod buckles to one side or the
other, and the imperfection picks the side. With the mirror-image
imperfection (``side=-1``) the stages end on the mirror branch, with the
grippers at :func:`mirror_grippers`.

:func:`run_fig3` runs the closed loop of the paper: the ASAP controller
(:class:`asap.ShapeController`, J_sg of eq. (9) computed once from the
rest shape) drives a plant it knows nothing about
(:class:`asap.ARAPRod`); it only senses the servoed nodes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from asap.control import ShapeController
from asap.geometry import imperfect_rest, straight_rod
from asap.loop import LoopSettings, Record, simulate
from asap.plants import ARAPRod, fd_equilibrium_jacobian
from asap.rig import Rig

__all__ = [
    "AGGRESSIVE",
    "GRIPPED",
    "LENGTH",
    "LOOP",
    "RIG",
    "STAGES",
    "Fig3Stage",
    "N",
    "mirror_grippers",
    "plant_servo_jacobian",
    "reference_targets",
    "rest_shape",
    "run_fig3",
]

N = 60
"""Number of nodes of the rod (Sect. V-A)."""
LENGTH = 1.0
"""Rest length of the rod [m] (Sect. V-A)."""
GRIPPED = (0, N - 1)
"""The two grippers hold the end nodes (Sect. V-A)."""
RIG = Rig.both_ends(N)
"""Position grippers at the two end nodes, law (11) (Sect. V-A)."""
LOOP = LoopSettings(dt=0.05, steps=1000, tol=1e-4)
"""The closed loop of the chapter: control period 0.05 s, at most 1000 steps, stop at 0.1 mm."""


@dataclass(frozen=True)
class Fig3Stage:
    """One control stage of Fig. 3 (Sect. V-A).

    ``servoed``: the two servoed nodes (0-based); ``targets``: their desired
    positions [m], one row per servoed node; ``grippers``: where the two
    grippers were placed (left, right) to generate the targets (the targets
    are the servoed nodes' positions there, see :func:`reference_targets`).
    """

    servoed: tuple[int, ...]
    targets: tuple[tuple[float, float], ...]
    grippers: tuple[tuple[float, float], tuple[float, float]]

    @property
    def target_array(self) -> NDArray[np.float64]:
        return np.array(self.targets, dtype=float)


STAGES: tuple[Fig3Stage, ...] = (
    # stage 1: the straight rod is tilted into an asymmetric arch
    Fig3Stage(
        servoed=(19, 40),
        targets=((0.220, 0.195), (0.542, 0.287)),
        grippers=((0.10, -0.10), (0.80, 0.10)),
    ),
    # stage 2: new servoed nodes; the arch is folded deeper and tilted the other way
    Fig3Stage(
        servoed=(9, 50),
        targets=((0.260, 0.340), (0.744, 0.252)),
        grippers=((0.20, 0.20), (0.75, 0.10)),
    ),
)
"""The two stages of Fig. 3 (Sect. V-A). Our choice: the paper does not give them."""

AGGRESSIVE = Fig3Stage(
    servoed=(19, 40),
    targets=((0.640, -0.309), (0.360, -0.309)),
    grippers=((0.60, 0.0), (0.40, 0.0)),
)
"""A stage beyond the paper's: the grippers cross over and the rod curls into a loop (tight bending).

Its targets were made like those of :data:`STAGES`, on the rod of :func:`rest_shape`, which
curls below the grippers."""


def rest_shape(n: int = N, length: float = LENGTH, side: int = 1) -> NDArray[np.float64]:
    """The rest shape of Sect. V-A: ``n`` nodes from (0, 0) to (length, 0), a micrometre off straight.

    The straight rod along the x axis with the benchmark's imperfection
    (:func:`asap.imperfect_rest` with its defaults: every interior node moved
    sideways by a seeded Gaussian micrometre, seed 0). A perfectly straight rod
    pushed end to end sits on a pitchfork, and which way it buckles would be
    decided by the solver's round-off; the imperfection decides it instead.
    ``side=-1`` gives the mirror image (y to -y), the opposite imperfection.
    The controller and the plant are both built from this shape.

    Parameters
    ----------
    n : int, optional
        Number of nodes.
    length : float, optional
        Length of the straight rod [m] (the imperfection lengthens it by a few parts in
        10^9 at n = 60).
    side : {1, -1}, optional
        The imperfection as seeded, or its mirror image.

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` rest shape.
    """
    if side not in (1, -1):
        raise ValueError(f"side must be 1 or -1, got {side!r}")
    return imperfect_rest(straight_rod(n, length)) * np.array([1.0, float(side)])


def mirror_grippers(stage: Fig3Stage) -> NDArray[np.float64]:
    """The stage's gripper positions reflected across the line through its two targets.

    The ARAP energy does not change under a reflection and the rest shape is
    straight (up to the micrometre of :func:`rest_shape`), so reflecting a
    configuration across the line through the two targets gives another
    equilibrium with the servoed nodes on the same targets: the mirror branch
    of a stage (Sect. V-A, Fig. 3). Returns ``(2, 2)``: left, right gripper.
    """
    a, b = stage.target_array[:2]
    u = (b - a) / np.linalg.norm(b - a)
    d = np.asarray(stage.grippers, dtype=float) - a
    return a + 2.0 * (d @ u)[:, None] * u - d


def reference_targets(
    stages=STAGES, n: int = N, moves: int = 60, side: int = 1
) -> list[NDArray[np.float64]]:
    """Where the servoed nodes of each stage are when the grippers are at the stage's ``grippers``.

    This is how the targets of :data:`STAGES` were generated (Sect. V-A
    gives none): a fresh :class:`asap.ARAPRod` starts straight, and for each
    stage in turn its two end grippers move along straight lines, in
    ``moves`` equal steps, from where they are to the stage's ``grippers``;
    the servoed nodes' positions at the end are returned (unrounded). The
    shapes passed through are quasi-static ARAP equilibria, so the returned
    positions are reachable by the rod. ``side`` chooses the imperfection of
    :func:`rest_shape`. Returns one ``(n_s, 2)`` array per stage.
    """
    rest = rest_shape(n, side=side)
    rig = Rig.both_ends(n)
    plant = ARAPRod(rest, rig, strict=False)
    out = []
    for stage in stages:
        start = rig.state(plant.shape)
        end = np.asarray(stage.grippers, dtype=float)
        for a in np.linspace(0.0, 1.0, int(moves) + 1)[1:]:
            q = plant.equilibrium((1.0 - a) * start + a * end)
        out.append(q[list(stage.servoed)].copy())
    return out


def run_fig3(
    settings: LoopSettings = LOOP,
    *,
    gain: float = 1.0,
    stages=STAGES,
    n: int = N,
    side: int = 1,
) -> list[Record]:
    """Run the stages of Fig. 3 (Sect. V-A) in sequence; one :class:`asap.Record` per stage.

    A single :class:`asap.ARAPRod` (``n`` nodes, 1 m, straight at rest up to
    the micrometre of :func:`rest_shape`, gripped at its end nodes) is the
    simulated rod. Each stage builds a :class:`asap.ShapeController` (law (11), gain ``gain``, J_sg of eq. (9) from
    the rest shape) for its servoed nodes and runs :func:`asap.simulate` with
    ``settings`` (default :data:`LOOP`). Stage 2 starts from the shape where
    stage 1 ended (the same plant object, so its solver warm-starts there).

    Parameters
    ----------
    settings : LoopSettings, optional
        The closed loop.
    gain : float, optional
        Gain k_g of law (11).
    stages : sequence of Fig3Stage, optional
        The stages to run.
    n : int, optional
        Number of nodes.
    side : {1, -1}, optional
        The imperfection of :func:`rest_shape` (the controller's rest shape too).

    Returns
    -------
    list of Record
    """
    rest = rest_shape(n, side=side)
    rig = Rig.both_ends(n)
    plant = ARAPRod(rest, rig, strict=False)
    records = []
    for stage in stages:
        ctrl = ShapeController(rest, list(stage.servoed), rig, gain=gain)
        records.append(simulate(ctrl, plant, stage.target_array, settings))
    return records


def plant_servo_jacobian(plant, shape, servoed, h: float = 1e-6) -> NDArray[np.float64]:
    """The plant's own servo Jacobian at ``shape``, by central differences (compare eq. (9)).

    ``d q_s / d q_g`` of the quasi-static plant (e.g. :class:`asap.ARAPRod`, the
    rod the controller does not know) at the equilibrium ``shape``, with
    :func:`asap.plants.fd_equilibrium_jacobian`: each constrained coordinate is
    moved by ``+-h`` and the plant re-solved from ``shape``. Returns
    ``(2 n_s, 2 n_c)`` in the paper's stacking, with columns in the order of
    ``plant.constrained``. The plant's ``shape`` is restored afterwards.
    """
    q = np.array(shape, dtype=float)
    sv = list(servoed)
    p = q[plant.constrained].ravel()
    return fd_equilibrium_jacobian(
        plant, q, p, lambda x: x.reshape(-1, 2), lambda qq: qq[sv].ravel(), h=h
    )
