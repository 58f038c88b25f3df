"""Simulated quasi-static rods (plants) that a controller can be run against.

* :class:`ASAPRod`: the paper's own linear model (law (11) is exact on it);
* :class:`ARAPRod`: the paper's simulation model (Sect. V-A);
* :class:`ElasticRod`: a planar discrete elastic rod (stretching, bending, gravity).

All follow :class:`Plant`; :func:`fd_equilibrium_jacobian` differentiates any of them.
"""

from .arap import ARAPRod
from .asap_rod import ASAPRod
from .base import Plant, PlantError, fd_equilibrium_jacobian
from .elastic import ElasticRod

__all__ = ["ARAPRod", "ASAPRod", "ElasticRod", "Plant", "PlantError", "fd_equilibrium_jacobian"]


def __getattr__(name: str):
    """``MujocoRod`` on first use: importing it imports MuJoCo (``pip install asap[mujoco]``)."""
    if name == "MujocoRod":
        from .mujoco_rod import MujocoRod

        return MujocoRod
    raise AttributeError(f"module 'asap.plants' has no attribute {name!r}")
