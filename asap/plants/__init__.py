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
