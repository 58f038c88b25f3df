"""A rod in space: a constant 3-D ASAP model and its Jacobians.

The 3-D counterpart of eqs. (1)-(3), (9), (12) and laws (11) and (13) of the paper, with the
linearised similarity ``s I + [omega]_x`` per triad (:mod:`asap.space.model`
states the equations and what the model gives up). Not imported by
``import asap``: ``from asap.space import ASAPModel3D``. :class:`~asap.space.mujoco_rod_3d.MujocoRod3D`,
MuJoCo's rod in space (``pip install asap[mujoco]``), is imported on first use.
"""

from .control import ASAPRod3D, ShapeController3D, limit_command_3d
from .jacobian import (
    MAX_CONDITION_3D,
    gripper_jacobian_3d,
    gripper_poses_jacobian_3d,
    servo_jacobian_3d,
)
from .loop import SpaceRecord, rotate_about, simulate_3d
from .model import (
    RANK_TOL,
    ASAPModel3D,
    asap_energy_3d,
    asap_matrix_3d,
    similarity_basis_3d,
    skew,
    triad_fit_3d,
    twist_matrix_3d,
)

__all__ = [
    "MAX_CONDITION_3D",
    "RANK_TOL",
    "ASAPModel3D",
    "ASAPRod3D",
    "ShapeController3D",
    "SpaceRecord",
    "asap_energy_3d",
    "asap_matrix_3d",
    "gripper_jacobian_3d",
    "gripper_poses_jacobian_3d",
    "limit_command_3d",
    "rotate_about",
    "servo_jacobian_3d",
    "similarity_basis_3d",
    "simulate_3d",
    "skew",
    "triad_fit_3d",
    "twist_matrix_3d",
]


def __getattr__(name: str):
    """``MujocoRod3D`` on first use: importing it imports MuJoCo (``pip install asap[mujoco]``)."""
    if name == "MujocoRod3D":
        from .mujoco_rod_3d import MujocoRod3D

        return MujocoRod3D
    raise AttributeError(f"module 'asap.space' has no attribute {name!r}")
