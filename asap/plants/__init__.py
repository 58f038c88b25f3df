"""Simulated quasi-static rods (plants) that a controller can be run against.

* :class:`ASAPRod`: the paper's own linear model (law (11) is exact on it);
* :class:`ARAPRod`: the paper's simulation model (Sect. V-A);
* :class:`ElasticRod`: a planar discrete elastic rod (stretching, bending, gravity);
* :class:`MujocoRod`: MuJoCo's rod (``pip install asap[mujoco]``; imported on first use).

All follow :class:`Plant`; :func:`make_plant` builds one by name, and
:func:`fd_equilibrium_jacobian` differentiates any of them.
"""

from .arap import ARAPRod
from .asap_rod import ASAPRod
from .base import Plant, PlantError, fd_equilibrium_jacobian
from .elastic import ElasticRod
from .registry import PLANTS, make_plant
from .stiffness import EA, EI

__all__ = [
    "EA",
    "EI",
    "PLANTS",
    "ARAPRod",
    "ASAPRod",
    "ElasticRod",
    "Plant",
    "PlantError",
    "fd_equilibrium_jacobian",
    "make_plant",
]


def __getattr__(name: str):
    """``MujocoRod`` on first use: importing it imports MuJoCo (``pip install asap[mujoco]``)."""
    if name == "MujocoRod":
        from .mujoco_rod import MujocoRod

        return MujocoRod
    raise AttributeError(f"module 'asap.plants' has no attribute {name!r}")
