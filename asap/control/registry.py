"""Controllers by name: one law, eight Jacobian sources."""

from __future__ import annotations

import inspect
from collections.abc import Sequence

from numpy.typing import ArrayLike

from .._checks import as_rest
from ..rig import Rig
from .law import ShapeController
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

__all__ = ["CONTROLLERS", "LAW_OPTIONS", "SOURCES", "make_controller"]

#: The Jacobian source of each name :func:`make_controller` knows: the seven of the book's
#: benchmark, in the order it reports them, then the others.
SOURCES = {
    "asap": OfflineASAP,
    "arap-rest": RestARAP,
    "asap-adaptive": AdaptiveASAP,
    "dr": DiminishingRigidity,
    "broyden": Broyden,
    "arap": OnlineARAP,
    "oracle": Oracle,
    "broyden-safe": SafeguardedBroyden,
}
#: The names :func:`make_controller` knows, in the order of
#: :data:`asap.control.registry.SOURCES`.
CONTROLLERS = tuple(SOURCES)
#: The options of the law itself (:class:`asap.ShapeController`), whatever the source.
LAW_OPTIONS = ("gain", "feature", "weights", "damping", "max_speed", "max_rate")


def _source_options(name: str) -> tuple[str, ...]:
    """The options of the Jacobian source ``name`` (the keywords of its class beyond the grasp)."""
    params = inspect.signature(SOURCES[name].__init__).parameters
    return tuple(p for p in params if p not in ("self", "rest", "rig", "servoed"))


def make_controller(
    name: str, rest: ArrayLike, servoed: Sequence[int], rig: Rig, **options: object
) -> ShapeController:
    """Build the law ``v = -K J^+ e`` (eqs. (11), (13)) with a Jacobian source chosen by name.

    The options are the law's own (``gain``, ``feature``, ``weights``, ``damping``,
    ``max_speed``, ``max_rate``: :class:`asap.ShapeController`) and the source's
    (forwarded to its class, as ``scipy.optimize.minimize`` forwards its
    ``options``); any other is refused with the list of the valid ones.

    Parameters
    ----------
    name : str
        One of :data:`asap.CONTROLLERS`: ``"asap"``, the offline ASAP Jacobian of eq. (9)
        (:class:`asap.OfflineASAP`); ``"arap-rest"``, the ARAP Jacobian at rest
        (:class:`asap.RestARAP`); ``"asap-adaptive"``, ASAP with a guarded Broyden
        correction (:class:`asap.AdaptiveASAP`: ``alpha``, ``min_step``, ``trust``,
        ``reset``, ``window``); ``"dr"``, diminishing rigidity
        (:class:`asap.DiminishingRigidity`: ``k``); ``"broyden"``, Broyden from
        diminishing rigidity (:class:`asap.Broyden`: ``k``, ``alpha``); ``"arap"``,
        online ARAP (:class:`asap.OnlineARAP`); ``"oracle"``, the plant's own Jacobian
        (:class:`asap.Oracle`: ``plant``, required, and ``eps``); or ``"broyden-safe"``,
        Broyden from diminishing rigidity behind adaptive ASAP's guards
        (:class:`asap.SafeguardedBroyden`: ``k`` and adaptive ASAP's options).
    rest : array_like
        ``(n, 2)`` rest shape.
    servoed : sequence of int
        The servoed nodes.
    rig : Rig
        The grasp.
    **options
        The law's options and the source's.

    Returns
    -------
    ShapeController

    Raises
    ------
    ValueError
        For an unknown name or option, a missing plant for the oracle, or invalid values.

    Examples
    --------
    >>> import asap
    >>> rest = asap.straight_rod(30, 1.0)
    >>> ctrl = asap.make_controller("dr", rest, [10, 20], asap.Rig.both_ends(30), k=2.0)
    >>> ctrl.source.k, ctrl.velocity(rest[[10, 20]], rest[[10, 20]]).shape
    (2.0, (2, 2))
    """
    if not isinstance(name, str) or name not in SOURCES:
        raise ValueError(f"unknown controller {name!r}: use one of {', '.join(CONTROLLERS)}")
    if not isinstance(rig, Rig):
        raise ValueError(f"rig must be an asap.Rig, got {type(rig).__name__}")
    own = _source_options(name)
    unknown = sorted(set(options) - set(own) - set(LAW_OPTIONS))
    if unknown:
        raise ValueError(
            f"unknown option{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} of the "
            f"{name!r} controller: its source ({SOURCES[name].__name__}) takes "
            f"{', '.join(own) or 'none'}, the law takes {', '.join(LAW_OPTIONS)}"
        )
    law = {k: v for k, v in options.items() if k in LAW_OPTIONS}
    if law.get("damping", 0.0) is None:
        del law["damping"]  # the law's default
    c = as_rest(rest, rig.closed)
    kw = {k: v for k, v in options.items() if k in own}
    if name == "oracle":
        plant = kw.pop("plant", None)
        if plant is None:
            raise ValueError(
                "the oracle controller needs the plant: make_controller(..., plant=rod)"
            )
        src = Oracle(plant, c, rig, servoed, **kw)
    else:
        src = SOURCES[name](c, rig, servoed, **kw)
    return ShapeController(c, servoed, rig, source=src, **law)
