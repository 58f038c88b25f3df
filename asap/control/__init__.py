"""Shape controllers: the law ``v = -K J^+ e`` of eqs. (11) and (13) and its Jacobian sources."""

from .inverse import DAMPING, damped_pinv
from .law import JacobianSource, OfflineStep, ShapeController, limit_command
from .registry import CONTROLLERS, make_controller
from .sources import (
    AdaptiveASAP,
    Broyden,
    DiminishingRigidity,
    OfflineASAP,
    OnlineARAP,
    Oracle,
    RestARAP,
    SafeguardedBroyden,
)

__all__ = [
    "CONTROLLERS",
    "DAMPING",
    "AdaptiveASAP",
    "Broyden",
    "DiminishingRigidity",
    "JacobianSource",
    "OfflineASAP",
    "OfflineStep",
    "OnlineARAP",
    "Oracle",
    "RestARAP",
    "SafeguardedBroyden",
    "ShapeController",
    "damped_pinv",
    "limit_command",
    "make_controller",
]
