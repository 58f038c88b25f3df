"""A physically based plant: a planar discrete elastic rod, solved quasi-statically.

The paper's controller is built on the geometric ASAP model and validated on an
ARAP simulation and on real rods. This plant is a third, mechanical model
(not in the paper) to judge controllers on: Kirchhoff's planar elastica
discretised on the nodes (a planar discrete elastic rod without twist).

Energy, with edges ``e_i = q_{i+1} - q_i`` of rest length ``l_i`` and turning
angles ``phi_i`` at the interior nodes (rest value ``phibar_i``, so curved rest
shapes are stress free):

* stretching ``1/2 EA sum_i (|e_i| - l_i)^2 / l_i``;
* bending ``1/2 EI sum_i (phi_i - phibar_i)^2 / lbar_i`` with the Voronoi
  length ``lbar_i = (l_{i-1} + l_i) / 2`` (curvature ``(phi - phibar) / lbar``);
* optional gravity ``w sum_i m_i y_i`` with lumped lengths ``m_i`` and weight
  ``w`` per unit length (N/m), pulling along ``-y``, and optional constant
  external nodal forces.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from .._checks import as_points
from ..geometry import S
from ..rig import Rig
from ._newton import _NewtonPlant

__all__ = ["ElasticRod"]


class ElasticRod(_NewtonPlant):
    """Quasi-static planar discrete elastic rod (stretching + bending + gravity).

    ``constrained`` nodes are held (gripped or anchored); a clamp is two
    adjacent constrained nodes (it fixes the tangent, as a gripper holding
    two nodes does in law (13)). ``EA`` and ``EI`` are the stretching and
    bending stiffnesses; ``weight`` the weight per unit length (N/m) acting
    along ``-y``; ``forces`` an optional ``(n, 2)`` array of constant external
    nodal forces. :meth:`equilibrium` is Newton's method on the free nodes
    with the analytic gradient and banded Hessian, a line search, a positive
    semidefinite fallback where the Hessian is indefinite and a saddle escape
    (buckling), warm-started from the previous shape moved by the linear ASAP
    response.
    """

    def __init__(
        self,
        rest: ArrayLike,
        constrained: Sequence[int] | Rig,
        closed: bool = False,
        EA: float = 1e4,
        EI: float = 1.0,
        weight: float = 0.0,
        forces=None,
        tol: float = 1e-10,
        max_iter: int = 200,
    ) -> None:
        super().__init__(rest, constrained, closed)
        closed = self.closed  # a rig brings its own
        for name, val in (("EA", EA), ("EI", EI)):
            if not (np.isfinite(val) and val > 0):
                raise ValueError(f"{name} must be positive and finite, got {val!r}")
        if not np.isfinite(weight):
            raise ValueError(f"weight must be finite, got {weight!r}")
        self.EA, self.EI, self.weight = float(EA), float(EI), float(weight)
        n, c = self.n, self.rest
        i = np.arange(n if closed else n - 1)
        self._edges = np.stack([i, (i + 1) % n], axis=1)
        e = c[self._edges[:, 1]] - c[self._edges[:, 0]]
        self._l = np.hypot(e[:, 0], e[:, 1])
        j = np.arange(n) if closed else np.arange(1, n - 1)
        self._hinges = np.stack([(j - 1) % n, j, (j + 1) % n], axis=1)
        ia = j - 1 if not closed else (j - 1) % n  # edge before the hinge node
        ib = j if not closed else j % n  # edge after
        self._ea, self._eb = ia, ib
        self._phibar = self._turning(e[ia], e[ib])
        self._lbar = 0.5 * (self._l[ia] + self._l[ib])
        mass = np.zeros(n)
        np.add.at(mass, self._edges[:, 0], 0.5 * self._l)
        np.add.at(mass, self._edges[:, 1], 0.5 * self._l)
        self._f = np.zeros((n, 2))
        self._f[:, 1] = -self.weight * mass
        if forces is not None:
            self._f += as_points(forces, "forces", n=n)
        self._fvec = self._f.ravel()
        self._de = np.stack([2 * self._edges, 2 * self._edges + 1], axis=2).reshape(-1, 4)
        self._dh = np.stack([2 * self._hinges, 2 * self._hinges + 1], axis=2).reshape(-1, 6)
        h = float(self._l.mean())
        self._setup_newton(
            [self._de, self._dh],
            # force tolerance: tol relative to the bending force scale EI/L^2, but never
            # below what round-off in the stretching forces allows (~1e-16 EA/h)
            tol=max(float(tol) * self.EI / float(self._l.sum()) ** 2, 1e-13 * self.EA / h),
            max_iter=max_iter,
            energy_scale=self.EI / float(self._l.sum()) + self.EA * float(self._l.sum()) * 1e-8,
            step_scale=0.5 * h,
            curvature_scale=1e-4 * self.EA / h,
        )

    @staticmethod
    def _turning(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Signed turning angle from edge a to edge b (rad, in (-pi, pi])."""
        return np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.einsum("ij,ij->i", a, b))

    # -- energy, gradient, Hessian ----------------------------------------------------
    def _energy_grad(self, x: np.ndarray):
        q = x.reshape(-1, 2)
        e = q[self._edges[:, 1]] - q[self._edges[:, 0]]
        le = np.hypot(e[:, 0], e[:, 1])
        ehat = e / le[:, None]
        strain = le - self._l
        ks = self.EA / self._l
        a, b = e[self._ea], e[self._eb]
        la2 = np.einsum("ij,ij->i", a, a)
        lb2 = np.einsum("ij,ij->i", b, b)
        phi = self._turning(a, b)
        dphi = phi - self._phibar
        kb = self.EI / self._lbar
        E = (
            0.5 * float(np.sum(ks * strain**2))
            + 0.5 * float(np.sum(kb * dphi**2))
            - float(self._fvec @ x)
        )
        # stretching gradient on the two edge nodes
        fe = (ks * strain)[:, None] * ehat
        g = np.zeros_like(q)
        np.add.at(g, self._edges[:, 0], -fe)
        np.add.at(g, self._edges[:, 1], fe)
        # bending: dphi/da = -S a/|a|^2, dphi/db = S b/|b|^2
        Sa = a @ S.T / la2[:, None]
        Sb = b @ S.T / lb2[:, None]
        gphi = np.stack([Sa, -Sa - Sb, Sb], axis=1)  # (h, 3, 2) w.r.t. nodes i-1, i, i+1
        gb = (kb * dphi)[:, None, None] * gphi
        for k in range(3):
            np.add.at(g, self._hinges[:, k], gb[:, k])
        g = g.ravel() - self._fvec
        return E, g, (ehat, le, ks, strain, a, b, la2, lb2, gphi, kb, dphi)

    def _blocks(self, aux, clamp: bool):
        ehat, le, ks, _, a, b, la2, lb2, gphi, kb, dphi = aux
        I2 = np.eye(2)
        P = ehat[:, :, None] * ehat[:, None, :]
        t = 1.0 - self._l / le  # (|e| - l)/|e|
        if clamp:
            t = np.maximum(t, 0.0)
        Ke = ks[:, None, None] * (P + t[:, None, None] * (I2 - P))  # d2E/de2
        He = np.concatenate(
            [np.concatenate([Ke, -Ke], axis=2), np.concatenate([-Ke, Ke], axis=2)], axis=1
        )
        gv = gphi.reshape(-1, 6)
        Hb = kb[:, None, None] * gv[:, :, None] * gv[:, None, :]
        if not clamp:
            # (phi - phibar) * d2phi; d(S a/|a|^2)/da = (S - 2 S a a^T/|a|^2)/|a|^2
            def d2(v, v2):
                Sv = v @ S.T
                return (S[None] - 2.0 * Sv[:, :, None] * v[:, None, :] / v2[:, None, None]) / v2[
                    :, None, None
                ]

            Da, Db = d2(a, la2), d2(b, lb2)  # d(dphi/da)/da = -Da, d(dphi/db)/db = Db
            # phi depends on a = q_i - q_{i-1}, b = q_{i+1} - q_i
            Ma = -Da  # second derivative of phi w.r.t. a
            Mb = Db
            # map to nodes: a = [ -1, 1, 0 ], b = [0, -1, 1]
            ca = np.array([-1.0, 1.0, 0.0])
            cb = np.array([0.0, -1.0, 1.0])
            H2 = np.einsum("i,j,hkl->hikjl", ca, ca, Ma) + np.einsum("i,j,hkl->hikjl", cb, cb, Mb)
            H2 = 0.5 * (H2 + np.swapaxes(np.swapaxes(H2, 1, 3), 2, 4))
            Hb = Hb + (kb * dphi)[:, None, None] * H2.reshape(-1, 6, 6)
        return [He, Hb]
