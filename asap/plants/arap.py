"""The paper's simulation model: a quasi-static rod that minimises the triad ARAP energy."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..geometry import S, triads
from ..rig import Rig
from ._newton import EPS, _NewtonPlant

__all__ = ["ARAPRod"]


class ARAPRod(_NewtonPlant):
    """Quasi-static rod that minimises the triad ARAP energy (the paper's simulation model, Sect. V-A).

    Per triad the optimal rotation is eliminated in closed form,
    ``E_k = 1/2 |L_k q|^2 + 1/2 |L_k c|^2 - |v_k|`` with ``v_k = (a_k, b_k)``,
    ``a_k = (L_k c) . q`` and ``b_k = (T L_k c) . q`` (the two cross-covariance
    terms of eq. (1) fitted with a rotation; ``s_k = |v_k| / |L_k c|^2`` is the
    scale of eq. (14)). The energy then has an analytic gradient
    ``L q - sum_k G_k^T v_k/|v_k|`` and Hessian
    ``L - sum_k z_k z_k^T / |v_k|`` with ``z_k = G_k^T S v_k/|v_k|``.

    :meth:`equilibrium` runs Newton's method with a backtracking line
    search on the free nodes (see :class:`_NewtonPlant`). The Hessian is
    banded (a ring's free nodes are taken in the order 0, n-1, 1, n-2, ...)
    and factorised by banded Cholesky; the constant part ``sum_k L_k`` is
    assembled once. Along z_k a compressed triad (s_k < 1) has negative
    curvature ``1 - 1/s_k``; where the Hessian is not positive definite
    (buckling) the step uses the per-triad projection onto the nearest
    positive semidefinite Hessian (curvature clamped at 0), still a descent
    direction.

    The solve is free of units and of where the rod lies: it runs in
    coordinates about the rest centroid in units of the triads' RMS rest size,
    and evaluates each triad from its two edges; the energy is the sum of the
    squared triad residuals ``1/2 sum_k |L_k q - R_k L_k c|^2`` (the form above
    without its cancellation).

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    constrained : sequence of int or Rig
        Held and anchored nodes (or a rig: its ``constrained`` nodes).
    closed : bool, optional
        A closed ring.
    tol : float, optional
        Gradient tolerance relative to the triads' RMS rest size; the plant's
        ``tol`` attribute is in the caller's units. Below the round-off floor
        of the gradient the solver stops at that floor.
    max_iter : int, optional
        Newton iterations per solve (per saddle escape), at least 1.
    strict : bool, optional
        Raise :class:`asap.PlantError` when a solve does not converge, or ends on a
        saddle it cannot leave (default); with False, return the finite iterate of
        lowest energy with ``converged = False`` (or the saddle with ``saddle = True``).

    Raises
    ------
    ValueError
        If the rest shape or the constrained nodes are invalid (they must pin
        the rod), ``tol`` is not a positive finite number, ``max_iter`` not an
        integer >= 1, or ``closed`` / ``strict`` not a bool.

    Notes
    -----
    ``tol``, ``max_iter`` and ``strict`` may be changed after construction (each is
    checked when set and applies from the next solve); ``rest``, ``closed`` and
    the constrained nodes are fixed.
    """

    def __init__(
        self,
        rest: ArrayLike,
        constrained: Sequence[int] | Rig,
        closed: bool = False,
        tol: float = 1e-10,
        max_iter: int = 100,
        strict: bool = True,
    ) -> None:
        super().__init__(rest, constrained, closed)
        tol, max_iter, strict = self._newton_options(tol, max_iter, strict)
        n = self.n
        tri = triads(n, self.closed)
        m = len(tri)
        d = np.stack([2 * tri, 2 * tri + 1], axis=2).reshape(m, 6)  # coordinates of each triad
        origin = self.rest.mean(axis=0)
        rel = (self.rest - origin).ravel()
        size = float(np.sqrt(np.mean(np.sum(_centred(rel.take(d)) ** 2, axis=1))))
        cb = _centred((rel / size).take(d))  # L_k c in units of the triads' RMS size
        self._u = cb  # L_k c
        self._w = (cb.reshape(m, 3, 2) @ S.T).reshape(m, 6)  # T L_k c
        self._cc = np.einsum("mi,mi->m", self._u, self._u)
        self._d = d
        self._P = np.kron(np.eye(3) - 1.0 / 3.0, np.eye(2))  # the 6x6 block of L_k
        self._setup_newton(
            [self._d],
            origin=origin,
            unit=size,
            energy_unit=size**2,
            tol=tol,
            max_iter=max_iter,
            step_scale=1.0,
            curvature_scale=1.0,
            strict=strict,
        )
        self._HL = self._asm.assemble([np.broadcast_to(self._P, (m, 6, 6))])

    def _energy_grad(self, x: np.ndarray):
        lq = _centred(x.take(self._d))  # L_k q, from the triads' edges
        a = np.einsum("mi,mi->m", self._u, lq)
        b = np.einsum("mi,mi->m", self._w, lq)
        nv = np.hypot(a, b)
        pos = nv > 0
        safe = np.where(pos, nv, 1.0)
        ca, cb_ = np.where(pos, a / safe, 1.0), np.where(pos, b / safe, 0.0)
        r = lq - ca[:, None] * self._u - cb_[:, None] * self._w  # L_k q - R_k L_k c
        rr = float(np.add.reduce((r * r).ravel()))  # no BLAS (see _newton.dot)
        ll = float(np.add.reduce((lq * lq).ravel()))
        E = 0.5 * rr  # 1/2 sum_k |L_k q - R_k L_k c|^2: no cancellation
        noise = 8.0 * EPS * (E + np.sqrt(rr * ll))
        g = np.bincount(self._d.ravel(), weights=r.ravel(), minlength=x.size)
        return E, noise, g, (nv, ca, cb_)

    def _zb(self, aux, clamp: bool) -> np.ndarray:
        """``z_k / sqrt|v_k|`` (the triad's rank-one Hessian term is ``-zb zb^T``); clamped,
        the curvature along z_k is kept >= 0."""
        nv, ca, cb_ = aux
        z = -cb_[:, None] * self._u + ca[:, None] * self._w  # G_k^T S v/|v|
        beta = 1.0 / np.where(nv > 0, nv, np.inf)
        if clamp:
            beta = np.minimum(beta, 1.0 / self._cc)
        return z * np.sqrt(beta)[:, None]

    def _blocks(self, aux, clamp: bool):
        zb = self._zb(aux, clamp)
        return [self._P[None] - zb[:, :, None] * zb[:, None, :]]

    def _hessian(self, aux, clamp: bool) -> np.ndarray:
        # sum_k L_k is constant: assembled once; only the rank-one terms change
        return self._asm.assemble_outer(self._zb(aux, clamp), self._HL)


def _centred(loc: np.ndarray) -> np.ndarray:
    """Triad coordinates ``(m, 6)`` about each triad's centroid, ``L_k q``.

    Computed from the two edges of the triad, so the result is accurate relative
    to the triad's size wherever the rod lies (subtracting the centroid would
    leave round-off of the size of the coordinates themselves).
    """
    p = loc.reshape(-1, 3, 2)
    ea = (p[:, 1] - p[:, 0])[:, None, :]
    eb = (p[:, 2] - p[:, 1])[:, None, :]
    return (ea * _CA + eb * _CB).reshape(-1, 6)


# node i of a triad about its centroid: CA[i] * (q1 - q0) + CB[i] * (q2 - q1)
_CA = np.array([-2.0, 1.0, 1.0])[None, :, None] / 3.0
_CB = np.array([-1.0, -1.0, 2.0])[None, :, None] / 3.0
