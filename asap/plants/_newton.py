"""Shared machinery of the Newton-solved plants: banded assembly and a safeguarded Newton loop.

A plant's energy is a sum over small elements (a triad, an edge, a hinge), each
touching a few nodes. The free-coordinate Hessian of an open rod is then banded;
:class:`BandedAssembler` maps element-local Hessian entries into LAPACK's upper
banded storage (or a dense matrix for a ring), and :func:`newton_minimise`
runs Newton's method with a backtracking line search, falling back to a
positive semidefinite (clamped) Hessian where the exact one is indefinite, and
escaping saddles along the direction of negative curvature.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import scipy.linalg as la

from .._checks import as_points, dofs
from .asap_rod import ASAPRod
from .base import _Plant


class BandedAssembler:
    """Scatter element Hessians ``(m, k, k)`` over coordinates ``(m, k)`` into the free-coordinate Hessian.

    ``groups`` is a list of ``(m, k)`` integer arrays of global coordinate
    indices (one row per element). ``red`` maps a global coordinate to its
    index in the free (reduced) system, or -1 if it is constrained. The
    result is banded (LAPACK upper storage) when ``banded`` is true, else a
    dense square matrix.
    """

    def __init__(
        self,
        groups: Sequence[np.ndarray],
        red: np.ndarray,
        nf: int,
        banded: bool,
        cons: np.ndarray | None = None,
    ) -> None:
        self.nf = nf
        self.banded = banded and nf > 0
        self._take, self._flat = [], []
        bw = 0
        pairs = []
        for d in groups:
            k = d.shape[1]
            ii, jj = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
            rd = red[d]
            R, C = rd[:, ii], rd[:, jj]
            mask = (R >= 0) & (C >= 0)
            pairs.append((R, C, mask))
            if mask.any():
                bw = max(bw, int((C - R)[mask].max()))
        self.bw = bw
        for R, C, mask in pairs:
            if self.banded:
                sel = mask & (C >= R)
                self._flat.append(((bw - (C - R)) * nf + C)[sel])
            else:
                sel = mask
                self._flat.append((R * nf + C)[sel])
            self._take.append(np.flatnonzero(sel.ravel()))
        self.size = (bw + 1) * nf if self.banded else nf * nf
        self._flat_all = np.concatenate(self._flat) if self._flat else np.zeros(0, dtype=int)
        # coupling H_fc: free rows, constrained columns (constrained coordinates numbered by `cons`)
        self._ctake, self._cflat = [], []
        self.nc = int(cons.max()) + 1 if cons is not None and cons.size and cons.max() >= 0 else 0
        if self.nc:
            for d in groups:
                k = d.shape[1]
                ii, jj = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
                R, C = red[d][:, ii], cons[d][:, jj]
                sel = (R >= 0) & (C >= 0)
                self._cflat.append((R * self.nc + C)[sel])
                self._ctake.append(np.flatnonzero(sel.ravel()))

    def assemble(self, blocks: Sequence[np.ndarray], base: np.ndarray | None = None) -> np.ndarray:
        """Sum the element blocks (one ``(m, k, k)`` array per group) into the reduced Hessian."""
        vals = np.concatenate([b.ravel().take(t) for b, t in zip(blocks, self._take)])
        H = np.bincount(self._flat_all, weights=vals, minlength=self.size)
        if base is not None:
            H += base
        return H.reshape(-1, self.nf)

    def coupling(self, blocks: Sequence[np.ndarray]) -> np.ndarray:
        """The free-by-constrained block H_fc, dense ``(nf, nc)``."""
        vals = np.concatenate([b.ravel().take(t) for b, t in zip(blocks, self._ctake)])
        flat = np.concatenate(self._cflat)
        return np.bincount(flat, weights=vals, minlength=self.nf * self.nc).reshape(
            self.nf, self.nc
        )

    def solve_any(self, H: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Solve with Cholesky, or with a pivoted LU if H is not positive definite."""
        try:
            return self.solve(H, rhs)
        except la.LinAlgError:
            if self.banded:
                full = np.zeros((2 * self.bw + 1, self.nf))
                full[: self.bw + 1] = H
                for k in range(1, self.bw + 1):  # lower diagonals from the upper ones
                    full[self.bw + k, : self.nf - k] = H[self.bw - k, k:]
                return la.solve_banded((self.bw, self.bw), full, rhs, check_finite=False)
            return la.solve(H, rhs, assume_a="sym", check_finite=False)

    def solve(self, H: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Cholesky solve; raises ``LinAlgError`` if H is not positive definite."""
        if self.banded:
            cf = la.cholesky_banded(H, lower=False, check_finite=False)
            return la.cho_solve_banded((cf, False), rhs, check_finite=False)
        cf = la.cho_factor(H, check_finite=False)
        return la.cho_solve(cf, rhs, check_finite=False)

    def lowest_mode(self, H: np.ndarray) -> tuple[float, np.ndarray]:
        """Lowest eigenvalue and a unit eigenvector, its sign fixed by :func:`fix_sign`."""
        if self.banded:
            w, v = la.eig_banded(
                H, lower=False, select="i", select_range=(0, 0), check_finite=False
            )
        else:
            w, v = la.eigh(H, subset_by_index=(0, 0), check_finite=False)
        return float(w[0]), fix_sign(v[:, 0])


def fix_sign(v: np.ndarray, tie: float = 1e-6) -> np.ndarray:
    """``v`` or ``-v``, chosen so that its largest entry is positive; of entries within a
    relative ``tie`` of the largest magnitude, the first one counts.

    The sign is the side a rod buckles to when it escapes a saddle. A buckling mode of
    a straight rod is mirror-symmetric or antisymmetric about its middle, so several of
    its largest entries have the same magnitude up to round-off, possibly with opposite
    signs: taking the very largest would let round-off, which differs between CPUs and
    BLAS kernels, pick the entry and so the side.
    """
    a = np.abs(v)
    k = int(np.flatnonzero(a >= (1.0 - tie) * a.max())[0])
    return v if v[k] >= 0 else -v


def newton_minimise(
    x: np.ndarray,
    free: np.ndarray,
    energy_grad: Callable[[np.ndarray], tuple],
    hessian: Callable[[object, bool], np.ndarray],
    assembler: BandedAssembler,
    *,
    tol: float,
    max_iter: int,
    energy_scale: float,
    step_scale: float,
    curvature_scale: float = 1.0,
    escapes: int = 3,
):
    """Minimise an energy over the coordinates ``free`` of ``x`` from the start ``x``.

    ``energy_grad(x) -> (E, g, aux)`` and ``hessian(aux, clamp) -> H`` (the
    reduced Hessian; ``clamp=True`` asks for a positive semidefinite
    approximation). Newton steps with Armijo backtracking until
    ``max |g_free| <= tol``; a step that is not a descent direction is
    replaced by the gradient. Energy differences below round-off
    (``1e-12 * energy_scale``) cannot rank steps, so there the full Newton step
    is taken. At a stationary point with negative curvature (a saddle, e.g. a
    rod compressed exactly along its axis) the iterate moves along the lowest
    eigenvector by up to ``step_scale`` and Newton resumes, at most
    ``escapes`` times (eigenvalues above ``-1e-9 * curvature_scale``, the
    Hessian's typical size, count as zero). Returns ``(x, iterations, converged, escaped)``.
    """
    total, escaped, converged = 0, False, False
    for _ in range(escapes + 1):
        E, g, aux = energy_grad(x)
        it = 0
        last_exact, last_step = False, np.inf
        converged = False
        while it < max_iter:
            gf = g[free]
            # at least one Newton step: a gradient below tol at the start may just be a small load
            if not gf.size or (it > 0 and np.abs(gf).max() <= tol):
                converged = True
                break
            it += 1
            step = None
            exact = False
            for clamp in (False, True):
                try:
                    step = -assembler.solve(hessian(aux, clamp), gf)
                    exact = not clamp
                    break
                except la.LinAlgError:
                    pass
            if step is None:
                step = -gf
            slope = float(gf @ step)
            if slope >= 0:
                step, slope = -gf, -float(gf @ gf)
            noise = -slope <= 1e-12 * energy_scale
            t = 1.0
            while True:
                xt = x.copy()
                xt[free] += t * step
                Et, gt, auxt = energy_grad(xt)
                if noise or Et <= E + 1e-4 * t * slope or t < 1e-10:
                    break
                t *= 0.5
            if t < 1e-10 and Et > E:
                converged = np.abs(gf).max() <= 1e3 * tol
                break
            x, E, g, aux = xt, Et, gt, auxt
            last_exact, last_step = exact and t == 1.0, float(np.abs(step).max())
        total += it
        if not (converged and free.size):
            break
        if last_exact and last_step <= 1e-3 * step_scale:
            break  # a tiny full step of the exact, positive definite Hessian: a minimum
        H = hessian(aux, False)
        try:  # a stable equilibrium has a positive definite Hessian
            assembler.solve(H, np.zeros(free.size))
            break
        except la.LinAlgError:
            pass
        lam, v = assembler.lowest_mode(H)
        if lam >= -1e-9 * curvature_scale:
            break
        moved = False
        for t in step_scale * 0.5 ** np.arange(30):
            xt = x.copy()
            xt[free] += t * v
            if energy_grad(xt)[0] < E:
                x, moved, escaped = xt, True, True
                break
        if not moved:
            break
    return x, total, converged, escaped


class _NewtonPlant(_Plant):
    """A plant whose equilibrium minimises a sum of element energies by Newton's method.

    Subclasses set up ``self._groups`` (element coordinate arrays) and
    implement ``_energy_grad(x) -> (E, g, aux)`` and
    ``_blocks(aux, clamp) -> [element Hessians per group]``; then call
    :meth:`_setup_newton`.
    """

    def _setup_newton(
        self,
        groups,
        tol: float,
        max_iter: int,
        energy_scale: float,
        step_scale: float,
        curvature_scale: float,
    ) -> None:
        n = self.n
        fdof = dofs(self.free)
        self._fdof = fdof
        red = np.full(2 * n, -1)
        red[fdof] = np.arange(fdof.size)
        cdof = dofs(self.constrained)
        cons = np.full(2 * n, -1)
        cons[cdof] = np.arange(cdof.size)
        self._asm = BandedAssembler(groups, red, fdof.size, banded=not self.closed, cons=cons)
        self._asap = ASAPRod(self.rest, self.constrained, self.closed)
        self.tol, self.max_iter = float(tol), int(max_iter)
        self._escale, self._sscale, self._cscale = (
            float(energy_scale),
            float(step_scale),
            float(curvature_scale),
        )
        self.iterations, self.converged, self.buckled = 0, True, False

    def _hessian(self, aux, clamp: bool) -> np.ndarray:
        return self._asm.assemble(self._blocks(aux, clamp))

    def _state(self, q=None) -> np.ndarray:
        return (self._shape if q is None else as_points(q, "shape q", n=self.n)).ravel()

    def energy(self, q=None) -> float:
        """The plant's energy at ``q`` (default: the current shape)."""
        return float(self._energy_grad(self._state(q))[0])

    def gradient(self, q=None) -> np.ndarray:
        """Gradient ``(n, 2)`` of :meth:`energy` (minus the net nodal forces)."""
        return self._energy_grad(self._state(q))[1].reshape(-1, 2)

    def equilibrium(self, constrained_positions) -> np.ndarray:
        """Full ``(n, 2)`` equilibrium with the constrained nodes at the given positions.

        Warm-started from the previous shape moved by the linear ASAP response
        to the new constrained positions; Newton iterations stop when the
        largest free-coordinate gradient entry is below ``tol``. If the point
        reached is a saddle (e.g. a straight rod compressed exactly along its
        axis, in equilibrium but unstable), the solver steps along the
        direction of negative curvature and continues, so the rod buckles as
        a real one would. ``iterations``, ``converged`` and ``buckled`` record
        the last solve.
        """
        p = self._positions(constrained_positions)
        prev = self._shape
        guess = self._asap._settle(p - prev[self.constrained]) + prev
        guess[self.constrained] = p
        x, it, ok, esc = newton_minimise(
            guess.ravel().copy(),
            self._fdof,
            self._energy_grad,
            self._hessian,
            self._asm,
            tol=self.tol,
            max_iter=self.max_iter,
            energy_scale=self._escale,
            step_scale=self._sscale,
            curvature_scale=self._cscale,
        )
        self.iterations, self.converged, self.buckled = it, ok, esc
        self._shape = x.reshape(-1, 2)
        return self._shape.copy()

    def equilibrium_jacobian(self) -> np.ndarray:
        """Derivative of the equilibrium shape with respect to the constrained positions, ``(2n, 2n_c)``.

        By implicit differentiation of ``grad_f E(q) = 0`` at the current
        (equilibrium) shape: ``dq_f/dq_c = -H_ff^-1 H_fc`` (rows of the
        constrained nodes are the identity). Columns follow ``constrained``
        (x then y of each node). This is the plant's own servo Jacobian, the
        counterpart of eq. (9) for the plant's energy at its current shape.
        """
        _, _, aux = self._energy_grad(self._shape.ravel())
        blocks = self._blocks(aux, False)
        Hff = self._asm.assemble(blocks)
        Hfc = self._asm.coupling(blocks)
        J = np.zeros((2 * self.n, 2 * len(self.constrained)))
        J[dofs(self.constrained), np.arange(2 * len(self.constrained))] = 1.0
        if self._fdof.size:
            J[self._fdof] = -self._asm.solve_any(Hff, Hfc)
        return J
