"""Table I of the paper (Sect. V-B) as data, the set-ups reconstructed for it, and their replay.

The paper reports, for seven experiments with a UR10 holding an elastic rod,
the initial and target state of the controlled points (Table I): the pose
``[x, y, beta]`` of one point in experiments 1-3, the positions of two
(4, 5) or three (6, 7) points in experiments 4-7. It does not say where the
other end of the rod is held, where the gripper grasps it, nor which nodes
are servoed. This package

* keeps Table I exactly as printed (:data:`TABLE1`);
* describes a set-up (:class:`Geometry`): a straight rod of ``n = 50`` nodes
  whose end pair is anchored (clamped at a base point with a base angle),
  a gripper holding the other end pair with its orientation (law (13)), and
  the servoed node indices;
* reconstructs such a set-up from the table (:func:`fit`, :func:`search`,
  :func:`search_initial_first`, :func:`fit_points`): the quasi-static ARAP
  equilibrium of the rod must show Table I's initial values, and a gripper
  pose should exist whose equilibrium shows the target values; the servoed
  points are nodes, or for experiments 6 and 7 points between nodes;
* stores the set-ups found (:data:`GEOMETRIES`) and replays each experiment
  in closed loop, ARAP plant and ASAP controller (:func:`replay`).

Node indices are 0-based (the paper counts from 1).

The package is split as the work is: :mod:`.data` (Table I as printed),
:mod:`.setup` (a set-up and the stored ones), :mod:`.fit` (reconstructing a
set-up from the table) and :mod:`.replay` (the closed-loop replay).
"""

from .data import N_NODES, RODS, TABLE1, Experiment, experiment
from .fit import (
    ANGLE_SCALE,
    BENDING_WEIGHT,
    MARGIN,
    POSITION_SCALE,
    STRETCH_SCALE,
    candidate_servoed,
    fit,
    fit_candidate,
    fit_points,
    is_robust,
    mismatch,
    rigid_guess,
    search,
    search_initial_first,
    straight_guess,
)
from .replay import GAIN, SETTINGS, arap_jacobian, closest_equilibrium, range_split, replay
from .setup import (
    GEOMETRIES,
    INITIAL_TOLERANCE,
    NODE_FITS,
    Geometry,
    bending,
    feature_error,
    features,
)

__all__ = [
    "ANGLE_SCALE",
    "BENDING_WEIGHT",
    "GAIN",
    "GEOMETRIES",
    "INITIAL_TOLERANCE",
    "MARGIN",
    "NODE_FITS",
    "N_NODES",
    "POSITION_SCALE",
    "RODS",
    "SETTINGS",
    "STRETCH_SCALE",
    "TABLE1",
    "Experiment",
    "Geometry",
    "arap_jacobian",
    "bending",
    "candidate_servoed",
    "closest_equilibrium",
    "experiment",
    "feature_error",
    "features",
    "fit",
    "fit_candidate",
    "fit_points",
    "is_robust",
    "mismatch",
    "range_split",
    "replay",
    "rigid_guess",
    "search",
    "search_initial_first",
    "straight_guess",
]
