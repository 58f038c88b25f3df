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

from .._checks import Fixed, as_finite_number, as_points, as_positive
from ..geometry import S
from ..rig import Rig
from ._newton import EPS, _NewtonPlant
from .stiffness import EA as _EA
from .stiffness import EI as _EI

__all__ = ["MAX_STIFFNESS_RATIO", "ElasticRod"]


#: Largest accepted ratio of the stretching to the bending stiffness of one segment,
#: ``EA h^2 / EI`` (and smallest, its inverse): beyond it the weaker of the two is lost in
#: the round-off of the stronger one and the equilibrium is not determined.
MAX_STIFFNESS_RATIO = 1e12


class ElasticRod(_NewtonPlant):
    """Quasi-static planar discrete elastic rod (stretching + bending + gravity).

    ``constrained`` nodes are held (gripped or anchored); a clamp is two
    adjacent constrained nodes (it fixes the tangent, as a gripper holding
    two nodes does in law (13)). :meth:`equilibrium` is Newton's method on the
    free nodes with the analytic gradient and banded Hessian, a line search, a
    positive semidefinite fallback where the Hessian is indefinite and a
    saddle escape (buckling), warm-started from the previous shape moved by a
    linear response (:class:`_NewtonPlant`).

    The solve is free of units: it runs in lengths of the mean rest segment
    ``h`` about the rest centroid, forces of ``EI / h^2``, so only
    ``EA h^2 / EI``, ``weight h^3 / EI`` and ``forces h^2 / EI`` matter.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape (stress free).
    constrained : sequence of int or Rig
        Held and anchored nodes (or a rig: its ``constrained`` nodes).
    closed : bool, optional
        A closed ring.
    EA : float, optional
        Stretching stiffness [N], positive (default :data:`asap.plants.EA`).
    EI : float, optional
        Bending stiffness [N m^2], positive (default :data:`asap.plants.EI`).
    weight : float, optional
        Weight per unit length [N/m] along ``-y``.
    forces : array_like, optional
        ``(n, 2)`` constant external nodal forces [N].
    tol : float, optional
        Force tolerance relative to the bending force scale ``EI / L^2``
        (L the rest length); the plant's ``tol`` attribute is the force.
    max_iter : int, optional
        Newton iterations per solve, at least 1.
    strict : bool, optional
        Raise :class:`asap.PlantError` when a solve does not converge, or ends on a
        saddle it cannot leave (default); with False, return the finite iterate of
        lowest energy with ``converged = False`` (or the saddle with ``saddle = True``).

    Raises
    ------
    ValueError
        If a parameter is not a finite number of the right sign, ``tol`` is
        not positive, ``max_iter`` not a positive integer, ``strict`` not a
        bool, or ``EA h^2 / EI`` lies outside
        ``[1 / MAX_STIFFNESS_RATIO, MAX_STIFFNESS_RATIO]``.

    Notes
    -----
    ``EA``, ``EI`` and ``weight`` are fixed at construction (the element stiffnesses
    and loads are computed from them: assigning them later is refused); ``tol``,
    ``max_iter`` and ``strict`` may be changed and apply from the next solve.
    """

    EA = Fixed("every edge's stretching stiffness was computed from it")
    EI = Fixed("every hinge's bending stiffness and the force unit were computed from it")
    weight = Fixed("the nodal loads were computed from it")

    def __init__(
        self,
        rest: ArrayLike,
        constrained: Sequence[int] | Rig,
        closed: bool = False,
        EA: float = _EA,
        EI: float = _EI,
        weight: float = 0.0,
        forces: ArrayLike | None = None,
        tol: float = 1e-10,
        max_iter: int = 200,
        strict: bool = True,
    ) -> None:
        super().__init__(rest, constrained, closed)
        EA = as_positive(EA, "EA (the stretching stiffness)")
        EI = as_positive(EI, "EI (the bending stiffness)")
        weight = as_finite_number(weight, "weight (per unit length)")
        tol, max_iter, strict = self._newton_options(tol, max_iter, strict)
        self.EA, self.EI, self.weight = EA, EI, weight
        n, c = self.n, self.rest
        i = np.arange(n if self.closed else n - 1)
        self._edges = np.stack([i, (i + 1) % n], axis=1)
        e = c[self._edges[:, 1]] - c[self._edges[:, 0]]
        l_abs = np.hypot(e[:, 0], e[:, 1])
        h = float(l_abs.mean())  # the length unit
        kappa = EA * h * h / EI  # stretching / bending stiffness of a segment
        if not (1.0 / MAX_STIFFNESS_RATIO <= kappa <= MAX_STIFFNESS_RATIO):
            raise ValueError(
                f"EA and EI: the stretching stiffness of a segment is {kappa:.3g} times its "
                f"bending stiffness (EA h^2 / EI, h = {h:.3g} the mean rest segment), outside "
                f"[{1 / MAX_STIFFNESS_RATIO:g}, {MAX_STIFFNESS_RATIO:g}]: the weaker one is lost "
                "in the round-off of the stronger one. Choose EA and EI of plausible relative size"
            )
        force = EI / (h * h)  # the force unit
        origin = c.mean(axis=0)
        cl = (c - origin) / h
        el = cl[self._edges[:, 1]] - cl[self._edges[:, 0]]
        self._l = np.hypot(el[:, 0], el[:, 1])
        j = np.arange(n) if self.closed else np.arange(1, n - 1)
        self._hinges = np.stack([(j - 1) % n, j, (j + 1) % n], axis=1)
        ia = j - 1 if not self.closed else (j - 1) % n  # edge before the hinge node
        ib = j if not self.closed else j % n  # edge after
        self._ea, self._eb = ia, ib
        self._phibar = self._turning(el[ia], el[ib])
        self._lbar = 0.5 * (self._l[ia] + self._l[ib])
        self._ks = kappa / self._l  # EA / l in force units per length unit
        self._kb = 1.0 / self._lbar  # EI / lbar
        mass = np.zeros(n)  # lumped lengths (relative)
        np.add.at(mass, self._edges[:, 0], 0.5 * self._l)
        np.add.at(mass, self._edges[:, 1], 0.5 * self._l)
        f = np.zeros((n, 2))
        with np.errstate(over="ignore", invalid="ignore"):
            f[:, 1] = -weight * h * mass
            if forces is not None:
                f += as_points(forces, "forces", n=n)
            self._fvec = (f / force).ravel()
        if not np.all(np.isfinite(self._fvec)):
            raise ValueError("weight and forces: the loads overflow relative to EI / h^2")
        self._de = np.stack([2 * self._edges, 2 * self._edges + 1], axis=2).reshape(-1, 4)
        self._dh = np.stack([2 * self._hinges, 2 * self._hinges + 1], axis=2).reshape(-1, 6)
        rest_length = float(l_abs.sum())
        # the work of the loads measured from the origin of the caller's frame
        offset = -float(f.sum(axis=0) @ origin)
        self._setup_newton(
            [self._de, self._dh],
            origin=origin,
            unit=h,
            energy_unit=force * h,
            # tol relative to the bending force scale EI/L^2, in force units EI/h^2
            tol=tol * (h / rest_length) ** 2,
            max_iter=max_iter,
            step_scale=0.5,
            curvature_scale=1e-4 * kappa,
            strict=strict,
        )
        self._energy_offset = offset

    @staticmethod
    def _turning(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Signed turning angle from edge a to edge b (rad, in (-pi, pi])."""
        return np.arctan2(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0], np.einsum("ij,ij->i", a, b))

    # -- energy, gradient, Hessian ----------------------------------------------------
    def _energy_grad(self, x: np.ndarray):
        q = x.reshape(-1, 2)
        with np.errstate(all="ignore"):  # a zero-length edge: outside the energy's domain
            # an open rod's edges and hinges are consecutive nodes: slices, not gathers
            e = q[1:] - q[:-1] if not self.closed else q[self._edges[:, 1]] - q[self._edges[:, 0]]
            le = np.hypot(e[:, 0], e[:, 1])
            ehat = e / le[:, None]
            strain = le - self._l
            ks = self._ks
            a, b = (e[:-1], e[1:]) if not self.closed else (e[self._ea], e[self._eb])
            la2 = np.einsum("ij,ij->i", a, a)
            lb2 = np.einsum("ij,ij->i", b, b)
            phi = self._turning(a, b)
            dphi = phi - self._phibar
            kb = self._kb
            work = self._fvec * x
            Es = 0.5 * float((ks * strain**2).sum())
            Eb = 0.5 * float((kb * dphi**2).sum())
            E = Es + Eb - float(work.sum())
            # round-off: of |e| (relative eps), of phi and of each work term
            terms = Es + Eb + float((ks * np.abs(strain) * le).sum())
            terms += float((kb * np.abs(dphi) * (np.abs(phi) + np.abs(self._phibar))).sum())
            noise = 8.0 * EPS * (terms + float(np.abs(work).sum()))
            if not (np.isfinite(E) and le.min() > 0):
                return np.inf, np.inf, np.full_like(x, np.nan), None
            # stretching gradient on the two edge nodes
            fe = (ks * strain)[:, None] * ehat
            g = np.zeros_like(q)
            if not self.closed:  # the same sums in the same order as np.add.at
                g[:-1] -= fe
                g[1:] += fe
            else:
                np.add.at(g, self._edges[:, 0], -fe)
                np.add.at(g, self._edges[:, 1], fe)
            # bending: dphi/da = -S a/|a|^2, dphi/db = S b/|b|^2
            Sa = a @ S.T / la2[:, None]
            Sb = b @ S.T / lb2[:, None]
            gphi = np.stack([Sa, -Sa - Sb, Sb], axis=1)  # (h, 3, 2) w.r.t. nodes i-1, i, i+1
            gb = (kb * dphi)[:, None, None] * gphi
            if not self.closed:
                g[:-2] += gb[:, 0]
                g[1:-1] += gb[:, 1]
                g[2:] += gb[:, 2]
            else:
                for k in range(3):
                    np.add.at(g, self._hinges[:, k], gb[:, k])
        g = g.ravel() - self._fvec
        return E, noise, g, (ehat, le, ks, strain, a, b, la2, lb2, gphi, kb, dphi)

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
