"""The paper's simulation model: a quasi-static rod that minimises the triad ARAP energy."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ..geometry import S, triads
from ..rig import Rig
from ._newton import _NewtonPlant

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
    banded for an open rod and factorised by banded Cholesky. Along z_k a
    compressed triad (s_k < 1) has negative curvature ``1 - 1/s_k``; where
    the Hessian is not positive definite (buckling) the step uses the
    per-triad projection onto the nearest positive semidefinite Hessian
    (curvature clamped at 0), still a descent direction. ``tol`` is relative
    to the triads' rest size.
    """

    def __init__(
        self,
        rest: ArrayLike,
        constrained: Sequence[int] | Rig,
        closed: bool = False,
        tol: float = 1e-10,
        max_iter: int = 100,
    ) -> None:
        super().__init__(rest, constrained, closed)
        closed = self.closed  # a rig brings its own
        c, n = self.rest, self.n
        tri = triads(n, closed)
        cb = c[tri] - c[tri].mean(axis=1, keepdims=True)  # (m, 3, 2)
        m = len(tri)
        self._u = cb.reshape(m, 6)  # L_k c
        self._w = (cb @ S.T).reshape(m, 6)  # T L_k c
        self._cc = np.einsum("mi,mi->m", self._u, self._u)
        self._const = 0.5 * float(self._cc.sum())
        self._d = np.stack([2 * tri, 2 * tri + 1], axis=2).reshape(
            m, 6
        )  # coordinates of each triad
        self._P = np.kron(np.eye(3) - 1.0 / 3.0, np.eye(2))  # the 6x6 block of L_k
        size = float(np.sqrt(self._cc.mean()))
        self._setup_newton([self._d], float(tol) * size, max_iter, self._const, size, 1.0)

    def _energy_grad(self, x: np.ndarray):
        loc = x.take(self._d)  # (m, 6)
        a = (self._u * loc).sum(axis=1)
        b = (self._w * loc).sum(axis=1)
        nv = np.hypot(a, b)
        lq = loc @ self._P  # L_k q (P is symmetric)
        safe = np.where(nv > 0, nv, 1.0)
        ca, cb_ = np.where(nv > 0, a / safe, 1.0), np.where(nv > 0, b / safe, 0.0)
        gloc = lq - ca[:, None] * self._u - cb_[:, None] * self._w
        E = 0.5 * float(np.sum(lq * lq)) + self._const - float(nv.sum())
        g = np.bincount(self._d.ravel(), weights=gloc.ravel(), minlength=2 * self.n)
        return E, g, (nv, ca, cb_)

    def _blocks(self, aux, clamp: bool):
        nv, ca, cb_ = aux
        z = -cb_[:, None] * self._u + ca[:, None] * self._w  # G_k^T S v/|v|
        beta = 1.0 / np.where(nv > 0, nv, np.inf)
        if clamp:
            beta = np.minimum(beta, 1.0 / self._cc)
        zb = z * np.sqrt(beta)[:, None]
        return [self._P[None] - zb[:, :, None] * zb[:, None, :]]
