"""Controllers by name: one law, five Jacobian sources."""

from __future__ import annotations

from collections.abc import Sequence

from numpy.typing import ArrayLike

from .._checks import as_rest
from ..rig import Rig
from .law import ShapeController, _rig_from
from .sources import (
    AdaptiveASAP,
    Broyden,
    DiminishingRigidity,
    OfflineASAP,
    OnlineARAP,
    Oracle,
    RestARAP,
)

__all__ = ["CONTROLLERS", "make_controller"]

#: The names :func:`make_controller` knows, in the order the book reports them.
CONTROLLERS = ("asap", "arap-rest", "asap-adaptive", "dr", "broyden", "arap", "oracle")


def make_controller(
    name: str,
    rest: ArrayLike,
    servoed: Sequence[int],
    rig: Rig | None = None,
    *,
    gripped: Sequence[int] | None = None,
    grippers: Sequence[tuple[int, int]] | None = None,
    anchored: Sequence[int] = (),
    gain=1.0,
    closed: bool = False,
    plant=None,
    k: float = 5.0,
    alpha: float = 0.5,
    min_step: float = 5e-3,
    trust: float = 1.0,
    feature: str = "position",
    weights=None,
    damping: float | None = None,
) -> ShapeController:
    """Build the law ``v = -K J^+ e`` (eqs. (11), (13)) with a Jacobian source chosen by name.

    Parameters
    ----------
    name : {"asap", "arap-rest", "asap-adaptive", "dr", "broyden", "arap", "oracle"}
        The offline ASAP Jacobian of eq. (9); the ARAP Jacobian at rest (constant);
        ASAP with a guarded Broyden correction; diminishing rigidity; Broyden
        (adaptive, from diminishing rigidity); online ARAP; or the plant's own
        Jacobian (needs ``plant``).
    rest : array_like
        ``(n, 2)`` rest shape.
    servoed : sequence of int
        The servoed nodes.
    rig : Rig, optional
        The grasp (or ``gripped`` / ``grippers`` / ``anchored`` / ``closed``).
    gain : float or array_like, optional
        The gain K.
    plant : Plant, optional
        The simulated rod, for ``"oracle"``.
    k : float, optional
        Diminishing-rigidity decay (1/m), for ``"dr"`` and ``"broyden"``.
    alpha : float, optional
        Broyden rate, for ``"broyden"`` and ``"asap-adaptive"``.
    min_step, trust : float, optional
        Safeguards of ``"asap-adaptive"`` (:class:`asap.AdaptiveASAP`).
    damping : float, optional
        The law's singularity-robust threshold (default :data:`asap.control.DAMPING`).
    feature, weights
        As :class:`asap.ShapeController`.

    Returns
    -------
    ShapeController

    Raises
    ------
    ValueError
        For an unknown name or invalid parameters.

    Examples
    --------
    >>> import asap
    >>> rest = asap.straight_rod(30, 1.0)
    >>> ctrl = asap.make_controller("dr", rest, [10, 20], asap.Rig.both_ends(30), k=2.0)
    >>> ctrl.velocity(rest[[10, 20]], rest[[10, 20]]).shape
    (2, 2)
    """
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}: use one of {', '.join(CONTROLLERS)}")
    rig = _rig_from(rig, gripped, grippers, anchored, closed)
    c = as_rest(rest, rig.closed)
    if name == "asap":
        src = OfflineASAP(c, rig, servoed)
    elif name == "arap-rest":
        src = RestARAP(c, rig, servoed)
    elif name == "asap-adaptive":
        src = AdaptiveASAP(c, rig, servoed, alpha=alpha, min_step=min_step, trust=trust)
    elif name == "dr":
        src = DiminishingRigidity(c, rig, servoed, k=k)
    elif name == "broyden":
        src = Broyden(c, rig, servoed, k=k, alpha=alpha)
    elif name == "arap":
        src = OnlineARAP(c, rig, servoed)
    else:
        if plant is None:
            raise ValueError("the oracle controller needs the plant")
        src = Oracle(plant, c, rig, servoed)
    extra = {} if damping is None else {"damping": damping}
    return ShapeController(
        c, servoed, rig, gain=gain, feature=feature, weights=weights, source=src, **extra
    )
