"""asap: shape servoing of planar elastic rods with an offline As-Similar-As-Possible model.

Implements "An offline geometric model for controlling the shape of elastic
linear objects": the constant ASAP matrix A (eqs. 1-3), the servo Jacobian
(eq. 9), the gripper Jacobian (eq. 12) and the control laws (11) and (13).
"""

from .control import ShapeController
from .jacobian import (
    check_pinned,
    gripped_nodes_from_pose,
    gripper_jacobian,
    gripper_pose,
    partition,
    point_pose,
    point_pose_jacobian,
    points_at,
    rod_points,
    servo_jacobian,
    wrap_angle,
)
from .rods import ARAPRod, ASAPRod
from .simulate import Record, simulate
from .model import (
    arap_energy,
    arap_gradient,
    arap_hessian,
    asap_gradient,
    asap_factor,
    asap_energy,
    asap_matrix,
    null_space_basis,
    rod_length,
    straight_rod,
    triad_scales,
    triads,
)

__all__ = [
    "ARAPRod",
    "ASAPRod",
    "Record",
    "ShapeController",
    "arap_energy",
    "arap_gradient",
    "arap_hessian",
    "asap_gradient",
    "asap_energy",
    "asap_factor",
    "asap_matrix",
    "check_pinned",
    "gripped_nodes_from_pose",
    "gripper_jacobian",
    "gripper_pose",
    "null_space_basis",
    "partition",
    "point_pose",
    "point_pose_jacobian",
    "points_at",
    "rod_points",
    "rod_length",
    "servo_jacobian",
    "simulate",
    "straight_rod",
    "triad_scales",
    "triads",
    "wrap_angle",
]

__version__ = "0.1.0"
