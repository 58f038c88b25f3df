"""The linear plant of the paper's own model: the rod that minimises the ASAP energy (1)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._checks import dofs
from ..jacobian import _check_output_size, _servo_map, servo_jacobian
from ..model import ASAPModel
from ..rig import Rig
from .base import PlantError, _Plant

__all__ = ["MAX_DENSE_MAP_BYTES", "ASAPRod"]

#: The linear map from constrained to free positions is kept as a dense matrix up to this
#: size [bytes]; beyond it (many held and many free nodes) as its banded factor, one O(n)
#: solve per use, so that memory stays linear in the number of nodes.
MAX_DENSE_MAP_BYTES = 2**25


class ASAPRod(_Plant):
    """The linear plant of the paper's model: the shape minimising the ASAP energy (1).

    With the constrained nodes held at ``q_g``, the free nodes settle at
    ``q_u = -A_uu^-1 A_ug q_g`` (the equilibrium behind eq. (9)); the map is
    linear, so it is computed once with :func:`asap.servo_jacobian` taking every
    unconstrained node as "servoed". Under this plant law (11) is exact. The map
    is kept as a dense matrix while it takes at most ``MAX_DENSE_MAP_BYTES``
    (``2 n_free x 2 n_c`` numbers), and beyond as the banded factor of eq. (9)
    (one O(n) solve per equilibrium), so that memory stays linear in the number of
    nodes however many are held. It is exact: ``converged`` is always True and
    ``saddle`` False (the ASAP energy is convex).

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    constrained : sequence of int or Rig
        The held and anchored nodes (or a rig: its ``constrained`` nodes).
    closed : bool, optional
        A closed ring.
    """

    def __init__(
        self, rest: ArrayLike, constrained: Sequence[int] | Rig, closed: bool = False
    ) -> None:
        super().__init__(rest, constrained, closed)
        model = ASAPModel(self.rest, self.closed)
        if not self.free.size:
            self._map = None
        elif 32 * self.free.size * len(self.constrained) <= MAX_DENSE_MAP_BYTES:
            self._map = servo_jacobian(model, self.constrained, list(self.free))
        else:  # linear memory: the map through its factor, never formed
            self._map = _servo_map(model, self.constrained, list(self.free))
        self.converged, self.saddle = True, False

    def equilibrium(self, constrained_positions: ArrayLike) -> NDArray[np.float64]:
        """Full ``(n, 2)`` ASAP equilibrium with the constrained nodes at the given positions.

        Parameters
        ----------
        constrained_positions : array_like
            ``(len(constrained), 2)`` positions of the constrained nodes.

        Returns
        -------
        numpy.ndarray
            ``(n, 2)`` shape (also stored as :attr:`shape`).

        Raises
        ------
        ValueError
            If the positions are malformed or not finite.
        PlantError
            If the equilibrium overflows the floating-point range.
        """
        p = self._positions(constrained_positions)
        return self._settle(p)

    def _map_motion(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        """The ``(n, 2)`` ASAP equilibrium for constrained positions ``p`` (no state change).

        The map is linear and unit-free, so it also carries a motion of the
        constrained nodes to the motion of the whole rod (the plants' warm start).
        """
        q = np.empty((self.n, 2))
        q[self.constrained] = p
        if isinstance(self._map, np.ndarray):
            with np.errstate(over="ignore", invalid="ignore"):  # checked by the caller
                q[self.free] = (self._map @ p.ravel()).reshape(-1, 2)
        elif self._map is not None:
            with np.errstate(over="ignore", invalid="ignore"):
                q[self.free] = self._map.apply(p.ravel()).reshape(-1, 2)
        return q

    def _settle(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        q = self._map_motion(p)
        if not np.all(np.isfinite(q)):
            raise PlantError(
                "ASAPRod: the equilibrium overflows (positions beyond the floating-point "
                "range); constrained_positions are too large"
            )
        self._shape = q
        return q.copy()

    def equilibrium_jacobian(self) -> NDArray[np.float64]:
        """The constant derivative of the equilibrium w.r.t. the constrained positions, ``(2n, 2n_c)``."""
        nc = len(self.constrained)
        _check_output_size(2 * self.n, 2 * nc)
        J = np.zeros((2 * self.n, 2 * nc))
        J[dofs(self.constrained), np.arange(2 * nc)] = 1.0
        if self._map is not None:
            J[dofs(self.free)] = (
                self._map if isinstance(self._map, np.ndarray) else self._map.jacobian()
            )
        return J
