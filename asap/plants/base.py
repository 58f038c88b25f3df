"""What every simulated rod (plant) offers, and the finite-difference Jacobian of any of them.

A plant is a rod in quasi-static equilibrium (Sect. II: "the object's shape
always remains stable"): given where its constrained nodes are held, it
settles. The loop (:func:`asap.simulate`), the oracle and the benchmark use
plants only through :class:`Plant`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import (
    Fixed,
    as_array,
    as_flag,
    as_nodes,
    as_points,
    as_positive,
    as_rest,
    dofs,
    frozen,
    keeps_read_only,
)
from ..geometry import _polyline_length, rod_length, triads
from ..model import _rest_terms, _similarity_terms, check_pinned
from ..rig import Rig

__all__ = ["Plant", "PlantError", "fd_equilibrium_jacobian"]


class PlantError(RuntimeError):
    """A plant could not find the equilibrium it was asked for (no finite, converged shape).

    Raised by a strict plant (the default) whose solver stops short of its
    tolerance; a plant built with ``strict=False`` returns its lowest-energy finite
    shape instead and reports ``converged = False``. Impossible constraints or
    parameters raise ``ValueError`` instead.
    """


_as_flag = as_flag  # the plants' name for it


@runtime_checkable
class Plant(Protocol):
    """A simulated quasi-static rod.

    ``constrained`` lists the nodes whose positions are imposed (gripped and
    anchored), in the order :meth:`equilibrium` takes their positions.
    Newton-solved plants also offer ``equilibrium_jacobian()``, the exact
    derivative of the equilibrium with respect to the constrained positions.
    """

    rest: NDArray[np.float64]
    closed: bool
    constrained: list[int]
    shape: NDArray[np.float64]

    @property
    def n(self) -> int:
        """Number of nodes."""

    def equilibrium(self, constrained_positions: ArrayLike) -> NDArray[np.float64]:
        """The ``(n, 2)`` equilibrium with the constrained nodes held at the given positions."""

    def reset(self) -> None:
        """Return to the rest shape."""

    def scales(self) -> NDArray[np.float64]:
        """Triad scales s_k (eq. (14)) of the current shape."""

    def length(self) -> float:
        """Length of the current shape."""

    def rest_length(self) -> float:
        """Length of the rest shape."""


@keeps_read_only
class _Plant:
    """The shared state of the package's plants: rest shape, constrained nodes, current shape.

    ``rest``, ``closed``, ``constrained`` and ``free`` are fixed at construction
    (the solver was set up for them); ``shape`` reads as a read-only view of the
    current shape and is set through its setter, which checks it.
    """

    rest = Fixed("the plant's model was built from it")
    closed = Fixed("the plant's model was built for it")
    free = Fixed("the plant's solver was set up for these free nodes")
    _constrained = Fixed("the plant's solver was set up for these constrained nodes")

    def __init__(
        self, rest: ArrayLike, constrained: Sequence[int] | Rig, closed: bool = False
    ) -> None:
        closed = _as_flag(closed, "closed")
        if isinstance(constrained, Rig):
            if closed and not constrained.closed:
                raise ValueError("closed=True but the rig is open: build the rig with closed=True")
            closed = constrained.closed
            c = constrained.check(rest)
            constrained = list(constrained.constrained)
        else:
            c = as_rest(rest, closed)
        self.rest = frozen(c)
        self.closed = bool(closed)
        n = len(self.rest)
        self._constrained = tuple(as_nodes(constrained, "constrained", n))
        check_pinned(self.rest, self.constrained, closed=self.closed)
        mask = np.ones(n, dtype=bool)
        mask[self.constrained] = False
        self.free = frozen(np.flatnonzero(mask))
        self._shape = self.rest.copy()
        # the rest shape's part of the triad scales, computed once (scales() runs every step)
        self._triads = triads(n, self.closed)
        self._rest_terms = _rest_terms(self.rest, self._triads)

    @property
    def constrained(self) -> list[int]:
        """The held and anchored nodes, in the order :meth:`equilibrium` takes their positions
        (a new list at every read: the plant's own cannot be changed through it)."""
        return list(self._constrained)

    @property
    def shape(self) -> NDArray[np.float64]:
        """The current shape ``(n, 2)`` (the warm start of the next solve), read-only.

        A view that cannot be written to: the plant's own shape changes only through
        :meth:`equilibrium`, :meth:`reset` or this property's setter (which checks the
        shape), never by writing into the array it returns.
        """
        view = self._shape.view()
        view.flags.writeable = False
        return view

    @shape.setter
    def shape(self, q: ArrayLike) -> None:
        self._shape = as_points(q, "shape", n=len(self.rest))

    @property
    def n(self) -> int:
        return len(self.rest)

    def _positions(self, constrained_positions: ArrayLike) -> NDArray[np.float64]:
        return as_points(constrained_positions, "constrained_positions", n=len(self.constrained))

    def scales(self) -> NDArray[np.float64]:
        """Triad scales s_k (eq. (14)) of the current shape (:func:`asap.triad_scales`)."""
        _, _, _, a, b = _similarity_terms(self._shape, self.rest, self._triads, self._rest_terms)
        return np.hypot(a, b)

    def length(self) -> float:
        """Length of the current shape's polyline."""
        return _polyline_length(self._shape, self.closed)

    def rest_length(self) -> float:
        """Length of the rest shape's polyline."""
        return rod_length(self.rest, self.closed)

    def reset(self) -> None:
        """Return to the rest shape (the next solve warm-starts from it)."""
        self._shape = self.rest.copy()

    def _response(self, free_dofs: NDArray[np.int_], free_rows: NDArray[np.float64]) -> NDArray:
        """An equilibrium Jacobian ``(2n, 2 n_c)``: the identity on the constrained nodes' rows
        (columns in ``constrained`` order) and ``free_rows`` on the coordinates ``free_dofs``."""
        J = np.zeros((2 * self.n, 2 * len(self.constrained)))
        J[dofs(self.constrained), np.arange(2 * len(self.constrained))] = 1.0
        if len(free_dofs):
            J[free_dofs] = free_rows
        return J


def fd_equilibrium_jacobian(
    plant: Plant,
    shape: ArrayLike,
    x: ArrayLike,
    positions: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    measure: Callable[[NDArray[np.float64]], NDArray[np.float64]],
    h: float = 1e-6,
    difference: Callable[[NDArray[np.float64], NDArray[np.float64]], NDArray[np.float64]]
    | None = None,
) -> NDArray[np.float64]:
    """Central finite differences of a plant's equilibrium: the plant's own Jacobian (compare eq. (9)).

    Each coordinate of ``x`` (gripper state, constrained positions, ...) is
    moved by ``+-h``; the plant is re-solved from ``shape`` (so it stays on
    that branch) with its constrained nodes at ``positions(x)``, and
    ``measure(q)`` of the equilibrium is differenced. The plant's shape is
    restored afterwards.

    Parameters
    ----------
    plant : Plant
        The simulated rod.
    shape : array_like
        ``(n, 2)`` equilibrium to linearise at (each solve starts there).
    x : array_like
        The coordinates to perturb.
    positions : callable
        ``positions(x) -> (len(plant.constrained), 2)`` constrained positions.
    measure : callable
        ``measure(q) -> vector`` of what is differentiated (servoed coordinates, features).
    h : float, optional
        Step.
    difference : callable, optional
        ``difference(a, b)`` replacing ``a - b`` (e.g. to wrap angles).

    Returns
    -------
    numpy.ndarray
        ``(len(measure(q)), len(x))`` Jacobian.

    Raises
    ------
    ValueError
        If ``plant`` is not a simulated rod, ``positions``, ``measure`` or
        ``difference`` is not a function, ``h`` is not a positive finite number or
        is below the round-off of ``x`` (``x + h == x``: the differences would be
        zero), ``x`` is empty or not finite and real, or ``shape`` is not the
        plant's size. The plant's shape is restored even if a solve raises.
    """
    for attr in ("shape", "equilibrium", "constrained"):
        if not hasattr(plant, attr):
            raise ValueError(
                f"plant must be a simulated rod (asap.ARAPRod, ElasticRod, ...), got "
                f"{type(plant).__name__}: it has no {attr!r}"
            )
    for name, fn in (("positions", positions), ("measure", measure), ("difference", difference)):
        if fn is not None and not callable(fn):
            raise ValueError(f"{name} must be a function, got {type(fn).__name__}")
    h = as_positive(h, "the finite-difference step h")
    q0 = as_points(shape, "shape (the equilibrium to linearise at)", n=len(plant.shape))
    x0 = as_array(x, "x (the coordinates to perturb)").ravel()
    if not x0.size:
        raise ValueError("x (the coordinates to perturb) is empty: give at least one coordinate")
    if np.any(x0 + h == x0):
        raise ValueError(
            f"the step h = {h:g} is below the round-off of x (up to {np.abs(x0).max():.3g}): "
            "x + h equals x, so the differences would be zero; use a larger h"
        )
    saved = np.array(plant.shape)
    cols = []
    try:
        for j in range(x0.size):
            out = []
            for sign in (1.0, -1.0):
                xj = x0.copy()
                xj[j] += sign * h
                plant.shape = q0.copy()
                out.append(np.asarray(measure(plant.equilibrium(positions(xj))), dtype=float))
            d = out[0] - out[1] if difference is None else difference(out[0], out[1])
            cols.append(d / (2.0 * h))
    finally:
        plant.shape = saved
    return np.column_stack(cols)
