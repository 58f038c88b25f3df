"""Plants by name, and the nominal stiffness of the elastic rods, in one place."""

from __future__ import annotations

import inspect
from collections.abc import Sequence

from numpy.typing import ArrayLike

from ..rig import Rig
from .arap import ARAPRod
from .asap_rod import ASAPRod
from .base import Plant
from .elastic import ElasticRod
from .stiffness import EA, EI

__all__ = ["EA", "EI", "PLANTS", "make_plant"]

#: The names :func:`make_plant` knows: the paper's linear ASAP model, its ARAP simulation
#: model (Sect. V-A), the planar discrete elastic rod, and MuJoCo's rod (``asap[mujoco]``).
PLANTS = ("asap", "arap", "elastic", "mujoco")


def _plant_class(name: str) -> type:
    if name == "mujoco":
        from .mujoco_rod import MujocoRod  # imports MuJoCo: only when asked for

        return MujocoRod
    return {"asap": ASAPRod, "arap": ARAPRod, "elastic": ElasticRod}[name]


def make_plant(name: str, rest: ArrayLike, rig: Rig | Sequence[int], **params: object) -> Plant:
    """A simulated rod chosen by name, held by a rig.

    The controller never sees this object: it is the rod of a simulation (the
    plant of Sect. V-A), built from its rest shape and its own parameters.

    Parameters
    ----------
    name : {"asap", "arap", "elastic", "mujoco"}
        :class:`asap.ASAPRod` (the linear model of eqs. (1)-(3), on which law (11) is
        exact), :class:`asap.ARAPRod` (the paper's simulation model),
        :class:`asap.ElasticRod` or :class:`asap.plants.MujocoRod`.
    rest : array_like
        ``(n, 2)`` rest shape.
    rig : Rig or sequence of int
        Who holds the rod: its ``constrained`` nodes are the plant's, and a ring
        rig makes a closed rod. As for the plants themselves, the constrained
        nodes may be listed instead (the order of the positions
        ``equilibrium`` takes; ``closed=True`` then makes a ring).
    **params
        The plant's own keyword parameters (``EA``, ``EI``, ``weight``, ``tol``,
        ``strict``, ...); an unknown one is refused with the list of valid ones.

    Returns
    -------
    Plant

    Raises
    ------
    ValueError
        For an unknown name or parameter, or an invalid value.

    Examples
    --------
    >>> import asap
    >>> rest = asap.straight_rod(20, 1.0)
    >>> rod = asap.plants.make_plant("elastic", rest, asap.Rig.both_ends(20), EA=4e5)
    >>> rod.EA
    400000.0
    """
    if not isinstance(name, str) or name not in PLANTS:
        raise ValueError(f"unknown plant {name!r}: use one of {', '.join(PLANTS)}")
    cls = _plant_class(name)
    signature = inspect.signature(cls.__init__)
    valid = [p for p in signature.parameters if p not in ("self", "rest", "constrained")]
    unknown = sorted(set(params) - set(valid))
    if unknown:
        raise ValueError(
            f"unknown parameter{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} of the "
            f"{name!r} plant ({cls.__name__}): use {', '.join(valid) or 'none'}"
        )
    return cls(rest, rig, **params)
