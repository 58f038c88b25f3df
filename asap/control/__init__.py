"""Shape controllers: the law ``v = -K J^+ e`` of eqs. (11) and (13) and its Jacobian sources."""

from .law import JacobianSource, OfflineStep, ShapeController
from .registry import CONTROLLERS, make_controller
from .sources import Broyden, DiminishingRigidity, OfflineASAP, OnlineARAP, Oracle

__all__ = [
    "CONTROLLERS",
    "Broyden",
    "DiminishingRigidity",
    "JacobianSource",
    "OfflineASAP",
    "OfflineStep",
    "OnlineARAP",
    "Oracle",
    "ShapeController",
    "make_controller",
]
