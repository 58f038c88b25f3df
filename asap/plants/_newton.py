"""Shared machinery of the Newton-solved plants: banded assembly and a safeguarded Newton loop.

A plant's energy is a sum over small elements (a triad, an edge, a hinge), each
touching a few nodes. With the free coordinates in a suitable order the
free-coordinate Hessian is banded, for an open rod (natural order) and for a
closed ring alike (the order 0, n-1, 1, n-2, ... keeps ring neighbours within a
few places of each other). :class:`BandedAssembler` maps element-local Hessian
entries into LAPACK's upper banded storage, and :func:`newton_minimise` runs
Newton's method with a backtracking line search, falling back to a positive
semidefinite (clamped) Hessian where the exact one is indefinite, escaping
saddles along the direction of negative curvature, and stopping at the
round-off floor of the gradient when the tolerance asked for lies below it.

The plants solve in coordinates relative to their rest shape: origin at the rest
centroid, lengths in a unit of the rest shape (:class:`_NewtonPlant`), so a
rigid shift or a change of units of the whole problem changes nothing but the
round-off of those relative coordinates.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
import scipy.linalg as la
from numpy.typing import ArrayLike, NDArray

from .._checks import Checked, as_count, as_flag, as_points, as_positive, dofs
from .asap_rod import ASAPRod
from .base import PlantError, _as_flag, _Plant

EPS = float(np.finfo(float).eps)

#: A gradient entry below ``ROUNDOFF * eps * max(diag H) * max|x|`` is round-off: the
#: nearest floating-point neighbours of the exact minimiser have gradients that large.
ROUNDOFF = 32.0

#: The line search is non-monotone: a step is accepted if it lowers the energy below the
#: largest of the last MEMORY iterates' (Grippo, Lampariello and Lucidi), so Newton can
#: follow the narrow curved valley of a nearly inextensible rod with full steps.
MEMORY = 8

#: Clamped Newton steps "creep" when an iteration lowers the energy by less than CREEP times
#: its size while the exact Hessian is indefinite: then negative curvature is used.
CREEP = 1e-6

#: Constrained positions farther from the rest centroid than ``MAX_REACH`` rest segments
#: are refused: floating point no longer resolves a segment there to 1e-4 of its length.
MAX_REACH = 1e-4 / EPS

_pbtrf, _pbtrs = la.get_lapack_funcs(("pbtrf", "pbtrs"), dtype=np.float64)


def dot(a: np.ndarray, b: np.ndarray) -> float:
    """``a . b`` of two vectors without BLAS: a threaded BLAS dot product between other
    work waits for its threads to wake up, which on a busy machine costs milliseconds."""
    return float(np.add.reduce(a * b))


def ring_order(n: int) -> NDArray[np.int_]:
    """The nodes of a ring in the order 0, n-1, 1, n-2, 2, ...: ring neighbours stay at most
    two places apart, so element matrices of a ring assemble into a narrow band."""
    order = np.empty(n, dtype=int)
    order[0::2] = np.arange((n + 1) // 2)
    order[1::2] = n - 1 - np.arange(n // 2)
    return order


class BandedAssembler:
    """Scatter element Hessians ``(m, k, k)`` over coordinates ``(m, k)`` into the free-coordinate Hessian.

    ``groups`` is a list of ``(m, k)`` integer arrays of global coordinate
    indices (one row per element). ``red`` maps a global coordinate to its
    index in the free (reduced) system, or -1 if it is constrained; the
    caller orders the free coordinates so that elements stay within a narrow
    band. The result is in LAPACK upper banded storage, ``(bw + 1, nf)``, the
    diagonal in its last row.
    """

    def __init__(
        self,
        groups: Sequence[np.ndarray],
        red: np.ndarray,
        nf: int,
        cons: np.ndarray | None = None,
    ) -> None:
        self.nf = nf
        self.banded = nf > 0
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
            sel = mask & (C >= R)
            self._flat.append(((bw - (C - R)) * nf + C)[sel])
            self._take.append(np.flatnonzero(sel.ravel()))
        self.size = (bw + 1) * nf
        # for rank-one element matrices z z^T: the two factors of each selected entry
        self._outer = []
        for d, t in zip(groups, self._take):
            k = d.shape[1]
            e, ij = np.divmod(t, k * k)
            self._outer.append((e * k + ij // k, e * k + ij % k))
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

    def assemble(self, blocks: Sequence[np.ndarray]) -> np.ndarray:
        """Sum the element blocks (one ``(m, k, k)`` array per group) into the banded Hessian."""
        if not self.nf:  # every node held: nothing to assemble
            return np.zeros((self.bw + 1, 0))
        vals = np.concatenate([b.ravel().take(t) for b, t in zip(blocks, self._take)])
        H = np.bincount(self._flat_all, weights=vals, minlength=self.size)
        return H.reshape(-1, self.nf)

    def assemble_outer(self, z: np.ndarray, base: np.ndarray) -> np.ndarray:
        """``base - sum_e z_e z_e^T`` in banded storage, for one group of rank-one element
        matrices (``z`` is ``(m, k)``); ``base`` is an assembled banded matrix."""
        if not self.nf:
            return base
        zi, zj = self._outer[0]
        zf = z.ravel()
        H = base.ravel() - np.bincount(
            self._flat_all, weights=zf.take(zi) * zf.take(zj), minlength=self.size
        )
        return H.reshape(-1, self.nf)

    def coupling(self, blocks: Sequence[np.ndarray]) -> np.ndarray:
        """The free-by-constrained block H_fc, dense ``(nf, nc)``."""
        if not self.nf or not self.nc:
            return np.zeros((self.nf, self.nc))
        vals = np.concatenate([b.ravel().take(t) for b, t in zip(blocks, self._ctake)])
        flat = np.concatenate(self._cflat)
        return np.bincount(flat, weights=vals, minlength=self.nf * self.nc).reshape(
            self.nf, self.nc
        )

    def factor(self, H: np.ndarray) -> np.ndarray:
        """Banded Cholesky factor of H; raises ``LinAlgError`` if H is not positive definite."""
        cf, info = _pbtrf(H, lower=0)
        if info != 0:
            raise la.LinAlgError("the Hessian is not positive definite")
        return cf

    def solve_factored(self, cf: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Solve with a factor from :meth:`factor` (``rhs`` a vector or a matrix)."""
        b = rhs[:, None] if rhs.ndim == 1 else rhs
        x, info = _pbtrs(cf, b, lower=0)
        if info != 0:  # pragma: no cover - only for malformed arguments
            raise la.LinAlgError(f"banded Cholesky solve failed (info {info})")
        return x[:, 0] if rhs.ndim == 1 else x

    def solve(self, H: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Cholesky solve; raises ``LinAlgError`` if H is not positive definite."""
        return self.solve_factored(self.factor(H), rhs)

    def _general(self, H: np.ndarray) -> np.ndarray:
        """H in LAPACK general banded storage (both triangles)."""
        full = np.zeros((2 * self.bw + 1, self.nf))
        full[: self.bw + 1] = H
        for k in range(1, self.bw + 1):  # lower diagonals from the upper ones
            full[self.bw + k, : self.nf - k] = H[self.bw - k, k:]
        return full

    def solve_any(self, H: np.ndarray, rhs: np.ndarray) -> np.ndarray:
        """Solve with Cholesky, or with a pivoted banded LU if H is not positive definite."""
        try:
            return self.solve(H, rhs)
        except la.LinAlgError:
            return la.solve_banded((self.bw, self.bw), self._general(H), rhs, check_finite=False)

    def matvec(self, H: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``H v`` for H in upper banded storage."""
        bw = self.bw
        y = H[bw] * v
        for k in range(1, bw + 1):
            d = H[bw - k, k:]  # entries (i, i + k)
            y[:-k] += d * v[k:]
            y[k:] += d * v[:-k]
        return y

    def _shifted_factor(self, H: np.ndarray, sigma: float) -> np.ndarray | None:
        """Cholesky factor of ``H - sigma I``, or None if it is not positive definite."""
        Hs = H.copy()
        Hs[self.bw] -= sigma
        cf, info = _pbtrf(Hs, lower=0, overwrite_ab=1)
        return cf if info == 0 else None

    def negative_mode(self, H: np.ndarray, below: float) -> tuple[float, np.ndarray] | None:
        """The lowest eigenvalue of H and a direction of that curvature, if the eigenvalue is
        below ``below`` (< 0); else None.

        O(nf) time and memory (LAPACK's banded eigensolvers allocate a dense
        nf x nf work array): whether ``H - sigma I`` has a Cholesky factor
        tells whether sigma lies below the lowest eigenvalue, so bisection
        (geometric in ``|sigma|``) brackets it to a relative 1e-12. The vector
        is then 30 steps of inverse iteration with ``H - sigma I``, ``sigma``
        1e-3 below the eigenvalue, from a fixed start vector, signed by
        :func:`fix_sign`: a continuous function of H, so that where the lowest
        eigenvalues nearly coincide (a rod compressed far beyond buckling) the
        direction is a fixed mixture of their modes instead of whichever one
        round-off favours. The returned value is its Rayleigh quotient.
        """
        if self._shifted_factor(H, below) is not None:
            return None
        bw = self.bw
        off = np.zeros(self.nf)
        for k in range(1, bw + 1):
            d = np.abs(H[bw - k, k:])
            off[:-k] += d
            off[k:] += d
        lo = min(float((H[bw] - off).min()), below)  # Gershgorin: H - lo I is positive definite
        lo -= max(1e-3 * abs(lo), abs(below))
        while self._shifted_factor(H, lo) is None:  # round-off at the Gershgorin bound
            lo *= 2.0
        hi = below  # H - hi I is not positive definite
        while lo / hi > 1.0 + 1e-12:
            mid = -np.sqrt(lo * hi)
            if not lo < mid < hi:
                break
            if self._shifted_factor(H, mid) is None:
                hi = mid
            else:
                lo = mid
        cf = self._shifted_factor(H, lo * (1.0 + 1e-3))
        if cf is None:  # pragma: no cover - lo was tested positive definite above
            cf = self._shifted_factor(H, lo)
        v = np.random.default_rng(0).standard_normal(self.nf)
        for _ in range(30):
            v = self.solve_factored(cf, v)
            v /= np.sqrt(dot(v, v))
        return dot(v, self.matvec(H, v)), fix_sign(v)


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


class NewtonResult(NamedTuple):
    """What :func:`newton_minimise` returns."""

    x: np.ndarray  #: the minimiser found (if not converged: the iterate of lowest energy)
    iterations: int  #: Newton iterations, over all saddle escapes
    converged: bool  #: the gradient reached the tolerance or its round-off floor
    escaped: bool  #: a saddle was left along a direction of negative curvature
    gradient: float  #: largest free gradient entry at ``x``
    tolerance: float  #: the tolerance in force at the end: max(tol, round-off floor)
    saddle: bool = False  #: converged, but to a saddle it could not (or no longer) leave


def newton_minimise(
    x: np.ndarray,
    free: np.ndarray,
    energy_grad: Callable[[np.ndarray], tuple],
    hessian: Callable[[object, bool], np.ndarray],
    assembler: BandedAssembler,
    *,
    tol: float,
    max_iter: int,
    step_scale: float,
    curvature_scale: float = 1.0,
    escapes: int = 3,
    start: tuple | None = None,
) -> NewtonResult:
    """Minimise an energy over the coordinates ``free`` of ``x`` from the start ``x``.

    ``energy_grad(x) -> (E, noise, g, aux)``: the energy, an estimate of the
    round-off in it, the gradient and what ``hessian(aux, clamp) -> H`` (the
    banded reduced Hessian; ``clamp=True`` asks for a positive semidefinite
    approximation) needs. A non-finite energy marks a point outside the
    energy's domain; the start must be inside it (``start``, if given, is
    ``energy_grad(x)`` already computed).

    Newton steps with a non-monotone Armijo backtracking (the energy must fall
    below the largest of the last :data:`MEMORY` iterates'); a step that is not
    a descent direction is replaced by the gradient, and a predicted decrease
    below the energy's round-off is taken in full (the energy cannot rank it).
    Where the exact Hessian is indefinite the clamped one gives the step. The
    iteration stops, converged, when ``max |g_free|`` is at most ``tol`` or at
    most its round-off floor ``ROUNDOFF * eps * max(diag H) * max(|x|, 1)``
    (the gradient at the floating-point neighbours of the exact minimiser), or
    after a full step of the positive definite exact Hessian smaller than
    ``ROUNDOFF * eps * max(|x|, 1)`` (it moves nothing but round-off). It
    stops unconverged after ``max_iter`` iterations (per escape) or when the
    line search fails, and then returns the iterate of lowest energy (the
    line search is non-monotone, so that need not be the last one).

    Negative curvature is used in two places; eigenvalues above
    ``-1e-9 * curvature_scale`` (the Hessian's typical size) count as zero.
    At a stationary point with negative curvature (a saddle, e.g. a rod
    compressed exactly along its axis) the iterate moves along the lowest
    eigenvector of the Hessian, by up to ``step_scale``, and Newton resumes,
    at most ``escapes`` times. And where the exact Hessian is indefinite and
    the last step lowered the energy by less than :data:`CREEP` times its
    size (near a saddle the clamped steps only creep), a step along that
    eigenvector replaces the Newton step if its quadratic model promises a
    larger decrease. The side is the one the gradient descends to, or, where
    the gradient along the mode is round-off, the one :func:`fix_sign` picks.

    Returns
    -------
    NewtonResult
    """
    if not free.size:
        return NewtonResult(x, 0, True, False, 0.0, tol)
    newton = _Newton(
        free, energy_grad, hessian, assembler, tol, max_iter, step_scale, curvature_scale
    )
    left = escapes
    saddle = False
    E, noise, g, aux = energy_grad(x) if start is None else start
    while True:  # one Newton phase per escape
        ph = newton.phase(x, E, noise, g, aux)
        x, E, noise, g, aux = ph.x, ph.E, ph.noise, ph.g, ph.aux
        if not ph.converged:
            return NewtonResult(x, newton.total, False, newton.escaped, ph.gn, ph.limit)
        if ph.last_exact and ph.last_step <= 1e-3 * step_scale:
            break  # a short full step of the exact, positive definite Hessian: a minimum
        H = hessian(aux, False)
        try:  # a stable equilibrium has a positive definite Hessian
            assembler.factor(H)
            break
        except la.LinAlgError:
            pass
        if not left:  # no escape left: a saddle if the curvature is negative beyond round-off
            saddle = assembler.negative_mode(H, -1e-9 * curvature_scale) is not None
            break
        out = newton.along_mode(x, H, E, g, ph.limit)
        if out is None:  # no lower energy along the mode (or no negative mode at all)
            saddle = newton.mode_found
            break
        x, (E, noise, g, aux) = out
        left, newton.escaped = left - 1, True
    return NewtonResult(x, newton.total, True, newton.escaped, ph.gn, ph.limit, saddle)


class _Phase(NamedTuple):
    """Where one Newton phase of :func:`newton_minimise` ended."""

    converged: bool
    x: np.ndarray
    E: float
    noise: float
    g: np.ndarray
    aux: object
    gn: float  # max |g_free| there
    limit: float  # the gradient tolerance it was held to
    last_exact: bool  # the last step was a full step of the exact Hessian
    last_step: float  # max |step| of the last step


class _Newton:
    """The parts of :func:`newton_minimise`: a Newton step, its line search, a step along
    negative curvature, and one phase of Newton steps between two saddle escapes.

    It counts the iterations of all phases (``total``), keeps the largest diagonal entry
    of the last Hessian assembled (``scale``, the round-off floor of the gradient) and
    whether an escape was taken (``escaped``).
    """

    def __init__(
        self, free, energy_grad, hessian, assembler, tol, max_iter, step_scale, curvature_scale
    ) -> None:
        self.free, self.energy_grad, self.hessian, self.assembler = (
            free, energy_grad, hessian, assembler
        )  # fmt: skip
        self.tol, self.max_iter = tol, max_iter
        self.step_scale, self.curvature_scale = step_scale, curvature_scale
        self.total, self.scale, self.escaped = 0, 0.0, False
        self.mode_found = False  # whether the last along_mode found negative curvature

    def along_mode(self, x, H, E, g, limit, newton_gain=None):
        """A point of lower energy along the lowest eigenvector of H (negative curvature),
        by up to ``step_scale``; None if there is none, or if the quadratic model along it
        promises no more than ``newton_gain``. Returns ``(x, energy_grad(x))``."""
        free, step_scale = self.free, self.step_scale
        mode = self.assembler.negative_mode(H, -1e-9 * self.curvature_scale)
        self.mode_found = mode is not None
        if mode is None:
            return None
        lam, v = mode
        along = dot(g[free], v)
        if abs(along) > limit * np.sqrt(free.size) and along > 0:
            v, along = -v, -along  # the side the gradient descends to (unless round-off)
        if newton_gain is not None and -along * step_scale - 0.5 * lam * step_scale**2 <= (
            newton_gain
        ):
            return None
        for t in step_scale * 0.5 ** np.arange(30):
            xt = x.copy()
            xt[free] += t * v
            out = self.energy_grad(xt)
            if out[0] < E:
                return xt, out
        return None

    def direction(self, H, aux, gf):
        """The Newton step of the exact Hessian H if it is positive definite, else of the
        clamped one, else the steepest descent; and whether the exact Hessian gave it."""
        exact, cf = False, None
        try:
            cf, exact = self.assembler.factor(H), True
        except la.LinAlgError:
            try:
                cf = self.assembler.factor(self.hessian(aux, True))
            except la.LinAlgError:
                pass
        step = -gf if cf is None else -self.assembler.solve_factored(cf, gf)
        return step, exact

    def line_search(self, x, step, slope: float, full: bool, ref: float):
        """Non-monotone Armijo backtracking along ``step``: ``(t, x_t, energy_grad(x_t))``, or
        None if no step of at least 1e-10 of it is accepted."""
        t = 1.0
        while t >= 1e-10:
            xt = x.copy()
            xt[self.free] += t * step
            out = self.energy_grad(xt)
            if np.isfinite(out[0]) and (full or out[0] <= ref + 1e-4 * t * slope):
                return t, xt, out
            t *= 0.5
        return None

    def phase(self, x, E, noise, g, aux) -> _Phase:
        """Newton steps from ``x`` until converged, out of iterations or the line search
        fails; unconverged, the result is the iterate of lowest energy."""
        free, tol, max_iter = self.free, self.tol, self.max_iter
        recent = [E]  # energies of the last MEMORY iterates (non-monotone line search)
        it = 0
        last_exact, last_step = False, np.inf
        best: tuple | None = None
        gain = np.inf  # energy decrease of the last step
        while True:
            gf = g[free]
            gn = float(np.abs(gf).max())
            reach = max(float(np.abs(x).max()), 1.0)
            limit = max(tol, ROUNDOFF * EPS * self.scale * reach)
            # at least one Newton step: a gradient below tol at the start may just be a small load
            if it > 0 and (gn <= limit or (last_exact and last_step <= ROUNDOFF * EPS * reach)):
                return _Phase(True, x, E, noise, g, aux, gn, limit, last_exact, last_step)
            if best is None or E < best[2]:
                best = (gn, x, E, g, aux, noise)
            if it >= max_iter:
                break
            it += 1
            self.total += 1
            H = self.hessian(aux, False)
            self.scale = float(H[-1].max())
            step, exact = self.direction(H, aux, gf)
            if not exact and it > max_iter // 2 and gain <= CREEP * abs(E) + noise:
                # the clamped steps creep (near a saddle): compare them with a step along
                # the direction of negative curvature and take the better one
                out = self.along_mode(x, H, E, g, limit, -0.5 * dot(gf, step))
                if out is not None:
                    x, (E, noise, g, aux) = out
                    recent = (recent + [E])[-MEMORY:]
                    self.escaped, last_exact, last_step = True, False, np.inf
                    continue
            slope = dot(gf, step)
            if not slope < 0:  # not a descent direction (or not finite)
                step, slope, exact = -gf, -dot(gf, gf), False
            full = -slope <= noise  # the energy cannot rank a step this small
            found = self.line_search(x, step, slope, full, max(recent))
            if found is None:
                break
            t, xt, (Et, nt, gt, auxt) = found
            gain = E - Et  # the energy the step gained
            x, E, noise, g, aux = xt, Et, nt, gt, auxt
            recent = (recent + [E])[-MEMORY:]
            last_exact, last_step = exact and t == 1.0, float(np.abs(step).max())
        if best is not None and best[2] < E:
            gn, x, E, g, aux, noise = best
        return _Phase(False, x, E, noise, g, aux, gn, limit, last_exact, last_step)


class _NewtonPlant(_Plant):
    """A plant whose equilibrium minimises a sum of element energies by Newton's method.

    Subclasses implement, in the plant's relative coordinates
    ``x = (q - origin) / unit`` (origin the rest centroid, unit a length of
    the rest shape), ``_energy_grad(x) -> (E, noise, g, aux)`` and
    ``_blocks(aux, clamp) -> [element Hessians per group]``, and call
    :meth:`_setup_newton`. Energies and gradients are reported in the
    caller's units (:meth:`energy`, :meth:`gradient`, ``tol``).

    ``tol``, ``max_iter`` and ``strict`` may be changed after construction: each
    is checked when set and applies from the next solve. ``converged`` says
    whether the last solve brought the largest free gradient entry (the force
    residual) below ``tol`` (or its round-off floor); ``buckled`` whether it left
    a saddle along negative curvature; ``saddle`` whether it ended on one (in
    equilibrium but unstable, with no escape left).
    """

    max_iter = Checked(lambda v, name: as_count(v, name, minimum=1))
    strict = Checked(as_flag)

    @property
    def tol(self) -> float:
        """The gradient (force) tolerance of a solve, in the caller's units; settable."""
        return self._tol_caller

    @tol.setter
    def tol(self, value: float) -> None:
        value = as_positive(value, f"{type(self).__name__}.tol")
        self._tol, self._tol_caller = value / self._gunit, value

    def _setup_newton(
        self,
        groups,
        *,
        origin: np.ndarray,
        unit: float,
        energy_unit: float,
        tol: float,
        max_iter: int,
        step_scale: float,
        curvature_scale: float,
        strict: bool,
    ) -> None:
        n = self.n
        free = self.free
        if self.closed:  # ring order: neighbours stay close, the Hessian stays banded
            rank = np.empty(n, dtype=int)
            rank[ring_order(n)] = np.arange(n)
            free = free[np.argsort(rank[free], kind="stable")]
        fdof = dofs(free)
        self._fdof = fdof
        red = np.full(2 * n, -1)
        red[fdof] = np.arange(fdof.size)
        cdof = dofs(self.constrained)
        cons = np.full(2 * n, -1)
        cons[cdof] = np.arange(cdof.size)
        self._asm = BandedAssembler(groups, red, fdof.size, cons=cons)
        self._asap = ASAPRod(self.rest, self.constrained, self.closed)
        self._origin = np.asarray(origin, dtype=float)
        self._unit = float(unit)
        self._gunit = float(energy_unit) / self._unit  # gradient: energy per length
        self._eunit = float(energy_unit)
        self._tol = float(tol)  # in the plant's units (the ``tol`` property: the caller's)
        self._tol_caller = self._tol * self._gunit
        self.max_iter = int(max_iter)
        self.strict = bool(strict)
        self._sscale, self._cscale = float(step_scale), float(curvature_scale)
        seg = np.diff(self.rest, axis=0, append=self.rest[:1] if self.closed else self.rest[-1:])
        seg = seg[: len(seg) if self.closed else -1]
        self._reach = MAX_REACH * float(np.hypot(seg[:, 0], seg[:, 1]).min()) / self._unit
        self.iterations, self.converged, self.buckled, self.saddle = 0, True, False, False
        self._energy_offset = 0.0  # energy in the caller's frame minus energy in the plant's

    @staticmethod
    def _newton_options(tol: object, max_iter: object, strict: object) -> tuple[float, int, bool]:
        """Validated ``tol``, ``max_iter`` and ``strict`` of a Newton plant's constructor."""
        return (
            as_positive(tol, "tol"),
            as_count(max_iter, "max_iter", minimum=1),
            _as_flag(strict, "strict"),
        )

    # -- coordinates ----------------------------------------------------------------
    def _local(self, q: np.ndarray) -> np.ndarray:
        return (np.asarray(q, dtype=float) - self._origin) / self._unit

    def _global(self, x: np.ndarray) -> np.ndarray:
        return x * self._unit + self._origin

    def _hessian(self, aux, clamp: bool) -> np.ndarray:
        return self._asm.assemble(self._blocks(aux, clamp))

    def _state(self, q=None) -> np.ndarray:
        return self._local(self._shape if q is None else as_points(q, "shape q", n=self.n)).ravel()

    def energy(self, q: ArrayLike | None = None) -> float:
        """The plant's energy at ``q`` (default: the current shape), in the caller's units.

        Parameters
        ----------
        q : array_like, optional
            ``(n, 2)`` shape.

        Returns
        -------
        float
            The energy.

        Raises
        ------
        ValueError
            If ``q`` is not a finite ``(n, 2)`` array.
        """
        return float(self._energy_grad(self._state(q))[0]) * self._eunit + self._energy_offset

    def gradient(self, q: ArrayLike | None = None) -> NDArray[np.float64]:
        """Gradient ``(n, 2)`` of :meth:`energy` (minus the net nodal forces).

        Parameters
        ----------
        q : array_like, optional
            ``(n, 2)`` shape (default: the current shape).

        Returns
        -------
        numpy.ndarray
            ``(n, 2)`` gradient, in energy per length.

        Raises
        ------
        ValueError
            If ``q`` is not a finite ``(n, 2)`` array.
        """
        return self._energy_grad(self._state(q))[2].reshape(-1, 2) * self._gunit

    def equilibrium(self, constrained_positions: ArrayLike) -> NDArray[np.float64]:
        """Full ``(n, 2)`` equilibrium with the constrained nodes at the given positions.

        Warm-started from the previous shape moved by the linear ASAP response
        (eq. (9) applied to the motion of the constrained nodes); Newton
        iterations stop when the largest free-coordinate gradient entry is
        below ``tol`` or below its round-off floor (see
        ``newton_minimise``). If the point reached is a saddle (e.g. a
        straight rod compressed exactly along its axis, in equilibrium but
        unstable), the solver steps along the direction of negative curvature
        and continues, so the rod buckles as a real one would. ``iterations``,
        ``converged``, ``buckled`` and ``saddle`` record the last solve.

        Parameters
        ----------
        constrained_positions : array_like
            ``(len(constrained), 2)`` positions of the constrained nodes, in
            the order of ``constrained``.

        Returns
        -------
        numpy.ndarray
            ``(n, 2)`` equilibrium (also the plant's new :attr:`shape`).

        Raises
        ------
        ValueError
            If the positions are malformed or not finite, or so far from the
            rest shape (more than ``MAX_REACH`` rest segments) that floating
            point cannot resolve the rod there, or the energy is not finite
            at any start the solver can build.
        PlantError
            If Newton's method does not converge within ``max_iter``
            iterations, or converges to a saddle it cannot leave (only with
            ``strict=True``, the default; with ``strict=False`` the finite
            iterate of lowest energy is returned and ``converged`` is False, or
            the saddle with ``saddle`` True). The plant's shape is then left as
            it was.
        """
        held = self._positions(constrained_positions)
        p = self._local(held)
        far = float(np.abs(p).max())
        if far > self._reach:
            raise ValueError(
                f"constrained_positions are up to {far * self._unit:.3g} from the rest shape's "
                f"centroid, more than {MAX_REACH:.1e} rest segments: floating point cannot "
                "resolve the rod's segments that far away. Express the rest shape and the "
                "positions in a frame near the rod"
            )
        prev = self._local(self._shape)
        c = self.constrained
        guess = self._asap._map_motion(p - prev[c]) + prev
        guess[c] = p
        x0 = guess.ravel()
        start = self._energy_grad(x0)
        if not np.isfinite(start[0]):
            # the linear prediction left the energy's domain (e.g. it collapsed an edge to
            # a point): start from the previous shape with the constrained nodes moved
            x0 = prev.copy()
            x0[c] = p
            x0 = x0.ravel()
            start = self._energy_grad(x0)
            if not np.isfinite(start[0]):
                raise ValueError(
                    "constrained_positions: the plant's energy is not finite with the "
                    "constrained nodes there (an edge of zero length or an overflow); "
                    "move them closer to where the rod can reach"
                )
        res = newton_minimise(
            x0.copy(),
            self._fdof,
            self._energy_grad,
            self._hessian,
            self._asm,
            tol=self._tol,
            max_iter=self.max_iter,
            step_scale=self._sscale,
            curvature_scale=self._cscale,
            start=start,
        )
        self.iterations, self.converged, self.buckled = res.iterations, res.converged, res.escaped
        self.saddle = res.saddle
        if res.saddle and self.strict:
            raise PlantError(
                f"{type(self).__name__}: the solve ended on a saddle, a shape in equilibrium "
                "but unstable (the energy's Hessian has a negative eigenvalue there), which "
                "the solver could not leave along negative curvature. Move the constrained "
                "nodes in smaller steps, perturb the rest shape (asap.imperfect_rest), or "
                "build the plant with strict=False to get the shape (saddle = True)"
            )
        if not res.converged and self.strict:
            raise PlantError(
                f"{type(self).__name__}: Newton's method did not reach the equilibrium in "
                f"{res.iterations} iterations (max_iter = {self.max_iter}): the largest free "
                f"gradient entry is {res.gradient * self._gunit:.3g}, the tolerance "
                f"{res.tolerance * self._gunit:.3g}. Raise max_iter or tol, move the "
                "constrained nodes in smaller steps, or build the plant with strict=False "
                "to get the unconverged shape"
            )
        q = self._global(res.x.reshape(-1, 2))
        q[c] = held  # exactly where they were put, not through the relative coordinates
        self._shape = q
        return q.copy()

    def equilibrium_jacobian(self) -> NDArray[np.float64]:
        """Derivative of the equilibrium shape with respect to the constrained positions, ``(2n, 2n_c)``.

        By implicit differentiation of ``grad_f E(q) = 0`` at the current
        (equilibrium) shape: ``dq_f/dq_c = -H_ff^-1 H_fc`` (rows of the
        constrained nodes are the identity). Columns follow ``constrained``
        (x then y of each node). This is the plant's own servo Jacobian, the
        counterpart of eq. (9) for the plant's energy at its current shape.

        Returns
        -------
        numpy.ndarray
            ``(2n, 2 len(constrained))`` Jacobian (unit-free).

        Raises
        ------
        PlantError
            If the energy is not finite at the current shape, or if the Hessian
            of the free coordinates is singular there (the linear response is
            then not defined).
        """
        E, _, _, aux = self._energy_grad(self._state())
        if not np.isfinite(E):
            raise PlantError("the plant's energy is not finite at its current shape")
        blocks = self._blocks(aux, False)
        Hff = self._asm.assemble(blocks)
        Hfc = self._asm.coupling(blocks)
        if not self._fdof.size:
            return self._response(self._fdof, np.empty((0, 2 * len(self.constrained))))
        try:
            response = self._asm.solve_any(Hff, Hfc)
        except la.LinAlgError:
            raise PlantError(
                "the Hessian of the free coordinates is singular at the current shape: "
                "the equilibrium Jacobian is not defined there"
            ) from None
        return self._response(self._fdof, -response)
