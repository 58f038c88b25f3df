"""asap: shape servoing of planar elastic rods with an offline As-Similar-As-Possible model.

Implements "An offline geometric model for controlling the shape of elastic
linear objects" (Aghajanzadeh et al., IROS 2022): the constant ASAP matrix A
(eqs. (1)-(3), :class:`ASAPModel`), the servo Jacobian (eq. (9),
:func:`servo_jacobian`), the gripper Jacobian (eq. (12)) and the control laws
(11) and (13) (:class:`ShapeController`), with simulated rods to run them on
(:class:`ARAPRod`, :class:`ElasticRod`) and the closed loop (:func:`simulate`);
beyond the paper, whether the offline law will arrive, predicted before the robot
moves and without the rod (:func:`predict`), and the controller to deploy on that
prediction (:func:`choose_controller`), where the constant Jacobian converges
(:func:`convergence_rates`, :func:`path_report`) and where to grip (:func:`choose_grasp`).

A ten-line use::

    import asap
    rest = asap.straight_rod(40, 1.0)                        # the rod at rest
    rig = asap.Rig.both_ends(40)                             # two position grippers
    ctrl = asap.ShapeController(rest, servoed=[13, 26], rig=rig)
    plant = asap.ARAPRod(rest, rig)                          # the simulated rod
    targets = [[0.33, 0.08], [0.64, 0.06]]
    rec = asap.simulate(ctrl, plant, targets, asap.LoopSettings(dt=0.1, steps=300))

``import asap`` does not import matplotlib; :mod:`asap.plots` does.
"""

from .control import (
    CONTROLLERS,
    AdaptiveASAP,
    Broyden,
    DiminishingRigidity,
    JacobianSource,
    OfflineASAP,
    OnlineARAP,
    Oracle,
    RestARAP,
    SafeguardedBroyden,
    ShapeController,
    make_controller,
)
from .features import Feature, Points, Pose, Positions
from .geometry import (
    arc_rod,
    edge_strain,
    gripped_nodes_from_pose,
    gripper_pose,
    imperfect_rest,
    point_pose,
    points_at,
    ring_rod,
    rod_length,
    rod_points,
    straight_rod,
    triads,
    wrap_angle,
)
from .grasp import choose_grasp
from .jacobian import (
    gripper_jacobian,
    gripper_poses_jacobian,
    partition,
    point_pose_jacobian,
    schur_servo_jacobian,
    servo_jacobian,
)
from .loop import LoopDiverged, LoopSettings, Record, StagedRecord, concat_records, simulate
from .model import (
    ASAPModel,
    arap_energy,
    arap_gradient,
    arap_hessian,
    asap_energy,
    asap_factor,
    asap_gradient,
    asap_matrix,
    check_pinned,
    null_space_basis,
    triad_scales,
)
from .plants import ARAPRod, ASAPRod, ElasticRod, Plant, PlantError, fd_equilibrium_jacobian
from .prediction import ModelRod, Prediction, choose_controller, predict
from .rig import Rig
from .validity import convergence_rates, path_report

__all__ = [
    "CONTROLLERS",
    "ARAPRod",
    "ASAPModel",
    "ASAPRod",
    "AdaptiveASAP",
    "Broyden",
    "DiminishingRigidity",
    "ElasticRod",
    "Feature",
    "JacobianSource",
    "LoopDiverged",
    "LoopSettings",
    "ModelRod",
    "OfflineASAP",
    "OnlineARAP",
    "Oracle",
    "Plant",
    "PlantError",
    "Points",
    "Pose",
    "Positions",
    "Prediction",
    "Record",
    "RestARAP",
    "Rig",
    "SafeguardedBroyden",
    "ShapeController",
    "StagedRecord",
    "arap_energy",
    "arap_gradient",
    "arap_hessian",
    "arc_rod",
    "asap_energy",
    "asap_factor",
    "asap_gradient",
    "asap_matrix",
    "check_pinned",
    "choose_controller",
    "choose_grasp",
    "concat_records",
    "convergence_rates",
    "edge_strain",
    "fd_equilibrium_jacobian",
    "gripped_nodes_from_pose",
    "gripper_jacobian",
    "gripper_pose",
    "gripper_poses_jacobian",
    "imperfect_rest",
    "make_controller",
    "null_space_basis",
    "partition",
    "path_report",
    "point_pose",
    "point_pose_jacobian",
    "points_at",
    "predict",
    "ring_rod",
    "rod_length",
    "rod_points",
    "schur_servo_jacobian",
    "servo_jacobian",
    "simulate",
    "straight_rod",
    "triad_scales",
    "triads",
    "wrap_angle",
]

__version__ = "0.3.0"
