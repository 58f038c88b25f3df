"""Jacobians of the ASAP model: the servo Jacobian (9) and the gripper Jacobian (12).

:func:`servo_jacobian` takes an :class:`asap.ASAPModel` and computes eq. (9)
through the model's factor, which stays accurate for long rods;
:func:`schur_servo_jacobian` takes any plain matrix and forms eq. (9)
literally. The route is chosen by what the caller hands over, never by
attributes attached to a matrix.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike, NDArray

from ._checks import (
    as_array,
    as_finite_number,
    as_nodes,
    as_points,
    as_positive,
    as_real_array,
    disjoint,
    dofs,
)
from .model import ASAPModel, unpinned_message

__all__ = [
    "MAX_CONDITION",
    "MAX_JACOBIAN_BYTES",
    "MAX_SCHUR_BYTES",
    "MAX_SCHUR_SERVOED",
    "gripper_jacobian",
    "gripper_poses_jacobian",
    "partition",
    "point_pose_jacobian",
    "schur_servo_jacobian",
    "servo_jacobian",
]

#: Smallest singular value of the servoed Schur complement accepted, relative to max|A|,
#: is 1/MAX_CONDITION (:func:`schur_servo_jacobian`).
MAX_CONDITION = 1e12

#: Most servoed coordinates :func:`schur_servo_jacobian` accepts (its S_ss is dense).
MAX_SCHUR_SERVOED = 4000

#: Largest dense block ``A_ff^-1 [A_fs A_fg]`` :func:`schur_servo_jacobian` forms [bytes];
#: beyond it the plain-matrix route is refused up front (use :func:`servo_jacobian`).
MAX_SCHUR_BYTES = 2**29

#: Largest Jacobian :func:`servo_jacobian` returns [bytes]: the dense ``2 n_s x 2 n_g``
#: output itself; everything else it allocates is O(n).
MAX_JACOBIAN_BYTES = 2**31

#: Right-hand sides of the banded solve go in blocks of at most this many bytes.
RHS_BLOCK_BYTES = 2**26

#: With more touched gripped coordinates than this and fewer servoed ones, the transposed
#: (one right-hand side per servoed coordinate) solve is used.
TRANSPOSE_ABOVE = 64

_gbtrf, _gbtrs = la.get_lapack_funcs(("gbtrf", "gbtrs"), dtype=np.float64)


def _square_sparse(A) -> sp.csc_matrix:
    if sp.issparse(A):
        if A.dtype.kind not in "biuf":
            raise ValueError(
                f"A must be a real matrix, got a sparse matrix of {A.dtype} entries "
                "(an energy Hessian has real entries; complex ones are not cast)"
            )
        M = sp.csc_matrix(A, dtype=float)
    else:
        M = as_real_array(A, "A (the matrix playing the role of the ASAP matrix)")
        if M.ndim != 2:
            raise ValueError(f"A must be a square matrix, got an array of shape {M.shape}")
        M = sp.csc_matrix(M)
    if M.shape[0] != M.shape[1] or M.shape[0] % 2:
        raise ValueError(
            f"A must be square of size 2n x 2n (two coordinates per node), got {M.shape}"
        )
    if not np.all(np.isfinite(M.data)):
        raise ValueError("A contains a NaN or infinite entry")
    asym = abs(M - M.T).max() if M.nnz else 0.0
    if asym > 1e-9 * max(abs(M).max(), np.finfo(float).tiny):
        raise ValueError(f"A must be symmetric (an energy Hessian); max |A - A^T| = {asym:.3g}")
    return M


def partition(
    n: int, gripped: Sequence[int], servoed: Sequence[int]
) -> tuple[NDArray[np.int_], NDArray[np.int_], NDArray[np.int_]]:
    """Split the nodes into gripped, servoed and free (Sect. III, before eq. (6)).

    Parameters
    ----------
    n : int
        Number of nodes.
    gripped : sequence of int
        Gripped (and anchored) nodes, in the order the Jacobian's columns follow.
    servoed : sequence of int
        Servoed nodes, in the order of the Jacobian's rows.

    Returns
    -------
    g, s, f : numpy.ndarray
        Coordinate indices in the stacking ``[x1, y1, ...]``; gripped and servoed
        keep the order given, free nodes are the remaining ones in increasing order.

    Raises
    ------
    ValueError
        If a node is out of range, repeated, or both gripped and servoed.
    """
    g = as_nodes(gripped, "gripped", n)
    s = as_nodes(servoed, "servoed", n)
    disjoint(servoed=s, gripped=g)
    taken = np.zeros(n, dtype=bool)
    taken[g] = True
    taken[s] = True
    f = np.flatnonzero(~taken)
    return dofs(g), dofs(s), dofs(f)


def servo_jacobian(
    model: ASAPModel, gripped: Sequence[int], servoed: Sequence[int]
) -> NDArray[np.float64]:
    """The constant servo Jacobian J_sg of eq. (9): ``dq_s/dt = J_sg dq_g/dt``.

    ``J_sg = -(A_ss - A_sf A_ff^-1 A_fs)^-1 (A_sg - A_sf A_ff^-1 A_fg)``.
    Eq. (9) is the gripped-to-servoed block of the equilibrium map
    ``q_u = -A_uu^-1 A_ug q_g`` (u = servoed and free nodes). For a rod, A
    behaves like a fourth-order (bending) operator whose condition number
    grows as n^4, so forming the Schur complement from A loses every digit by
    n ~ 10^4. Here the same map is computed from the model's factor
    ``A = -D^T D`` as the least-squares problem ``min |D_u q_u + D_g q_g|``
    through its augmented (banded, O(n)) system, whose condition number grows
    only as n^2: about 1e-8 accuracy at n = 10^5. Memory is O(n) besides
    the output, however many nodes are gripped or servoed.

    Parameters
    ----------
    model : ASAPModel
        The offline model of the rod (:class:`asap.ASAPModel`).
    gripped : sequence of int
        Gripped and anchored nodes (columns: x then y of each, in this order).
    servoed : sequence of int
        Servoed nodes (rows, in this order); every node not listed is free.

    Returns
    -------
    numpy.ndarray
        Dense ``(2 n_s, 2 n_g)`` Jacobian.

    Raises
    ------
    ValueError
        If ``model`` is not an ASAPModel (a plain matrix goes to
        :func:`schur_servo_jacobian`), node lists are invalid, the gripped
        nodes do not pin the shape (e.g. one gripped node and no anchor), or
        the dense output alone would exceed ``MAX_JACOBIAN_BYTES``
        (everything else is O(n) in memory).

    Examples
    --------
    >>> import asap
    >>> model = asap.ASAPModel(asap.straight_rod(5, 1.0))
    >>> asap.servo_jacobian(model, [0, 4], [2]).round(3)
    array([[0.5, 0. , 0.5, 0. ],
           [0. , 0.5, 0. , 0.5]])
    """
    if not isinstance(model, ASAPModel):
        raise ValueError(
            f"servo_jacobian takes an asap.ASAPModel, got {type(model).__name__}: build "
            "asap.ASAPModel(rest) for the accurate route, or call "
            "asap.schur_servo_jacobian(A, gripped, servoed) for a plain matrix A"
        )
    n = model.n
    g, s, _ = partition(n, gripped, servoed)
    model.check_pinned(g[::2] // 2)
    J = _from_factor(model.D.tocoo(), g, s, n, model.closed)
    if not np.all(np.isfinite(J)):
        raise ValueError(unpinned_message(len(g) // 2))
    return J


def schur_servo_jacobian(
    A: ArrayLike, gripped: Sequence[int], servoed: Sequence[int]
) -> NDArray[np.float64]:
    """Eq. (9) formed literally from a plain matrix A: the Schur complement of A_ff.

    For any symmetric matrix playing the role of A (dense or sparse), with a
    sparse LU of ``A_ff``. Accurate for short rods only: the Schur complement
    of an ASAP matrix loses every digit by n ~ 10^4 (use :func:`servo_jacobian`
    with an :class:`asap.ASAPModel`).

    Parameters
    ----------
    A : array_like or scipy.sparse matrix
        Symmetric ``(2n, 2n)`` matrix.
    gripped : sequence of int
        Gripped and anchored nodes (columns).
    servoed : sequence of int
        Servoed nodes (rows); every other node is free.

    Returns
    -------
    numpy.ndarray
        Dense ``(2 n_s, 2 n_g)`` Jacobian.

    Raises
    ------
    ValueError
        If A is not square, symmetric and finite, node lists are invalid, more
        than :data:`MAX_SCHUR_SERVOED` coordinates are servoed, the dense block
        ``A_ff^-1 [A_fs A_fg]`` would exceed ``MAX_SCHUR_BYTES`` (refused
        before anything is built), or the Schur complement is (numerically)
        singular.
    """
    if isinstance(A, ASAPModel):
        return servo_jacobian(A, gripped, servoed)
    M = _square_sparse(A)
    n = M.shape[0] // 2
    g, s, f = partition(n, gripped, servoed)
    J = _from_schur(M.tocsr(), g, s, f)
    if not np.all(np.isfinite(J)):
        raise ValueError(unpinned_message(len(g) // 2))
    return J


def gripper_jacobian(beta: float, grip_length: float) -> NDArray[np.float64]:
    """Gripper Jacobian block J_gph of eq. (12), ``(4, 3)``.

    Maps the gripper velocity ``[v_x, v_y, omega]`` (its centre and the angle
    ``beta = atan2(g2 - g1)``) to the velocities of its two gripped nodes
    ``[g1x, g1y, g2x, g2y]``.

    Parameters
    ----------
    beta : float
        Gripper angle [rad].
    grip_length : float
        Distance ``|g2 - g1|`` between the two gripped nodes [m], positive.

    Returns
    -------
    numpy.ndarray
        ``(4, 3)`` block.
    """
    beta = as_finite_number(beta, "the gripper angle beta")
    grip_length = as_positive(grip_length, "the gripped length grip_length")
    h = 0.5 * grip_length
    sb, cb = np.sin(beta), np.cos(beta)
    return np.array(
        [
            [1.0, 0.0, h * sb],
            [0.0, 1.0, -h * cb],
            [1.0, 0.0, -h * sb],
            [0.0, 1.0, h * cb],
        ]
    )


def gripper_poses_jacobian(poses: ArrayLike, grip_lengths: ArrayLike) -> NDArray[np.float64]:
    """The block-diagonal J_gp of eq. (12) for several pose grippers.

    Parameters
    ----------
    poses : array_like
        ``(n_e, 3)`` gripper poses ``[x, y, beta]``.
    grip_lengths : array_like
        ``(n_e,)`` distances between each gripper's two nodes [m].

    Returns
    -------
    numpy.ndarray
        ``(4 n_e, 3 n_e)``: gripper velocities ``[v_x, v_y, omega]`` stacked, to the
        velocities of the gripped node pairs.
    """
    lengths = as_array(grip_lengths, "grip_lengths").ravel()
    ne = lengths.size
    p = as_array(poses, "gripper poses")
    if p.shape != (ne, 3):
        raise ValueError(
            f"gripper poses must have shape ({ne}, 3), rows [x, y, beta]; got {np.shape(poses)}"
        )
    J = np.zeros((4 * ne, 3 * ne))
    for h in range(ne):
        J[4 * h : 4 * h + 4, 3 * h : 3 * h + 3] = gripper_jacobian(p[h, 2], lengths[h])
    return J


def point_pose_jacobian(q_i: ArrayLike, q_j: ArrayLike) -> NDArray[np.float64]:
    """Jacobian of :func:`asap.point_pose` with respect to ``[q_ix, q_iy, q_jx, q_jy]``.

    Composed with the servo Jacobian (9) and J_gp (12) it gives the
    pose-feature Jacobian that law (13) inverts in the paper's experiments 1-3.

    Parameters
    ----------
    q_i, q_j : array_like
        Positions of the two servoed nodes.

    Returns
    -------
    numpy.ndarray
        ``(3, 4)`` Jacobian.

    Raises
    ------
    ValueError
        If the two nodes coincide.
    """
    p = np.vstack(
        [
            as_points(q_i, "q_i (the first servoed node)", n=1),
            as_points(q_j, "q_j (the second)", n=1),
        ]
    )
    dx, dy = p[1] - p[0]
    d2 = dx * dx + dy * dy
    if d2 == 0:
        raise ValueError(
            "the two servoed nodes of the pose feature are at the same place: the tangent "
            "angle is undefined"
        )
    return np.array(
        [
            [0.5, 0.0, 0.5, 0.0],
            [0.0, 0.5, 0.0, 0.5],
            [dy / d2, -dx / d2, -dy / d2, dx / d2],
        ]
    )


def _from_schur(M: sp.csr_matrix, g, s, f) -> np.ndarray:
    """Eq. (9) literally: Schur complement of A_ff with a sparse LU of A_ff."""
    if s.size > MAX_SCHUR_SERVOED:
        raise ValueError(
            f"{s.size // 2} servoed nodes are too many for a plain matrix A (the Schur complement "
            f"of eq. (9) is dense, {s.size}x{s.size}); use asap.servo_jacobian with an "
            "asap.ASAPModel, whose factor keeps the computation banded"
        )
    need = 8 * f.size * (s.size + g.size)  # A_ff^-1 [A_fs A_fg], dense
    if need > MAX_SCHUR_BYTES:
        raise ValueError(
            f"forming eq. (9) from a plain matrix A needs the dense {f.size} x "
            f"{s.size + g.size} block A_ff^-1 [A_fs A_fg] ({need / 2**30:.2g} GiB, more than the "
            f"{MAX_SCHUR_BYTES / 2**30:.2g} GiB allowed); build an asap.ASAPModel of the rest "
            "shape and call asap.servo_jacobian, which works through A's factor in O(n) memory"
        )
    Ms = M[s]
    Mss = Ms[:, s].toarray()
    Msg = Ms[:, g].toarray()
    if f.size:
        Mf = M[f]
        try:
            lu = spla.splu(Mf[:, f].tocsc())
        except RuntimeError as exc:  # exactly singular
            raise ValueError(unpinned_message(len(g) // 2)) from exc
        X = lu.solve(np.hstack([Mf[:, s].toarray(), Mf[:, g].toarray()]))
        Msf = Ms[:, f]
        Sss = Mss - Msf @ X[:, : s.size]
        Ssg = Msg - Msf @ X[:, s.size :]
    else:
        Sss, Ssg = Mss, Msg
    if not np.all(np.isfinite(Sss)):
        raise ValueError(unpinned_message(len(g) // 2))
    scale = max(float(abs(M).max()), np.finfo(float).tiny)
    if np.linalg.svd(Sss, compute_uv=False).min() < MAX_CONDITION**-1 * scale:
        raise ValueError(
            unpinned_message(len(g) // 2)
            + ". (With a plain matrix A this test is numerical: a very long rod also makes the "
            "Schur complement numerically singular; asap.servo_jacobian with an "
            "asap.ASAPModel uses the factor of A and stays accurate.)"
        )
    return -la.solve(Sss, Ssg, assume_a="sym")


def _check_output_size(ns: int, ng: int) -> None:
    """Refuse a Jacobian whose dense ``ns x ng`` array alone exceeds ``MAX_JACOBIAN_BYTES``."""
    need = 8 * ns * ng
    if need > MAX_JACOBIAN_BYTES:
        raise ValueError(
            f"the servo Jacobian asked for is a dense {ns} x {ng} array ({need / 2**30:.3g} GiB), "
            f"more than the {MAX_JACOBIAN_BYTES / 2**30:.3g} GiB allowed: servo fewer nodes, or "
            "grip fewer, or compute it in parts (a few servoed nodes at a time)"
        )


def _node_rank(n: int, closed: bool) -> np.ndarray:
    """Position of each node in the solve order: along the rod, or for a ring
    0, n-1, 1, n-2, ... so that ring neighbours stay a few places apart (banded)."""
    if not closed:
        return np.arange(n)
    order = np.empty(n, dtype=int)
    order[0::2] = np.arange((n + 1) // 2)
    order[1::2] = n - 1 - np.arange(n // 2)
    rank = np.empty(n, dtype=int)
    rank[order] = np.arange(n)
    return rank


class _FactorSystem:
    """The banded augmented system of eq. (9) through the factor ``A = -D^T D``, factored once.

    See :func:`_from_factor`. ``B`` holds the right-hand sides ``-D_g`` (one column
    per touched gripped coordinate), ``srows`` the rows of the servoed coordinates
    in the solve order; :meth:`apply` maps a motion of the gripped coordinates to
    the motion of the servoed ones with one banded solve, in O(n) memory.
    """

    def __init__(self, D: sp.coo_matrix, g, s, n: int, closed: bool = False) -> None:
        mm = D.shape[0]
        known = np.zeros(2 * n, dtype=bool)
        known[g] = True
        kept = np.zeros(mm, dtype=bool)
        kept[D.row[~known[D.col]]] = True  # residual rows that depend on an unknown coordinate
        isg = known[D.col] & kept[D.row]
        rank = _node_rank(n, closed)
        # order: residual rows of triad k sit beside the coordinates of its middle node
        res = np.arange(mm)
        mid = (res // 2 + 1) % n
        coord = np.arange(2 * n)
        key = np.concatenate(
            [2 * (2 * rank[mid] + res % 2) + 1, 2 * (2 * rank[coord // 2] + coord % 2)]
        )
        unknown = np.concatenate([kept, ~known])
        order = np.flatnonzero(unknown)[np.argsort(key[unknown], kind="stable")]
        pos = np.full(mm + 2 * n, -1)
        pos[order] = np.arange(order.size)
        size = order.size
        inner = ~known[D.col]
        r, col, v = D.row[inner], D.col[inner], D.data[inner]
        alpha = 1.0 / n**2
        rows = np.flatnonzero(kept)
        I = np.concatenate([pos[rows], pos[r], pos[mm + col]])
        J = np.concatenate([pos[rows], pos[mm + col], pos[r]])
        V = np.concatenate([np.full(rows.size, alpha), v, v])
        colmap = np.full(2 * n, -1)
        colmap[g] = np.arange(g.size)
        self.ng, self.ns, self.size = g.size, s.size, size
        self.touched = np.unique(colmap[D.col[isg]])  # gripped coordinates with a non-zero column
        self.empty = not self.touched.size or not s.size
        if self.empty:
            return
        # B: the right-hand sides -D_g, one column per touched gripped coordinate
        local = np.full(g.size, -1)
        local[self.touched] = np.arange(self.touched.size)
        self.B = sp.csc_matrix(
            (-D.data[isg], (pos[D.row[isg]], local[colmap[D.col[isg]]])),
            shape=(size, self.touched.size),
        )
        self.lower, self.upper = int(np.max(I - J)), int(np.max(J - I))
        ab = np.zeros((2 * self.lower + self.upper + 1, size))
        ab[self.lower + self.upper + I - J, J] = V
        self.lu, self.piv, info = _gbtrf(ab, self.lower, self.upper, overwrite_ab=1)
        if info != 0:
            raise ValueError(unpinned_message(g.size // 2))
        self.srows = pos[mm + s]

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """The banded solve for right-hand sides ``rhs`` ``(size, k)`` (Fortran order)."""
        X, info = _gbtrs(self.lu, self.lower, self.upper, rhs, self.piv, overwrite_b=1)
        if info != 0:  # pragma: no cover - only for malformed arguments
            raise ValueError(unpinned_message(self.ng // 2))
        return X

    def jacobian(self) -> np.ndarray:
        """The dense ``(n_s, n_g)`` Jacobian, right-hand sides in blocks of RHS_BLOCK_BYTES."""
        out = np.zeros((self.ns, self.ng))
        if self.empty:
            return out
        touched, B, srows, size = self.touched, self.B, self.srows, self.size
        transposed = self.ns < touched.size and touched.size > TRANSPOSE_ABOVE
        cols = self.ns if transposed else touched.size
        block = max(1, min(cols, RHS_BLOCK_BYTES // (8 * size)))
        for start in range(0, cols, block):
            stop = min(start + block, cols)
            if transposed:  # K is symmetric: Y = K^-1 E_s, J = Y^T B
                rhs = np.zeros((size, stop - start), order="F")
                rhs[srows[start:stop], np.arange(stop - start)] = 1.0
            else:
                rhs = B[:, start:stop].toarray(order="F")
            X = self.solve(rhs)
            if transposed:
                out[start:stop, touched] = (B.T @ X).T
            else:
                out[:, touched[start:stop]] = X[srows]
        return out

    def apply(self, motion: np.ndarray) -> np.ndarray:
        """``J @ motion`` for a motion ``(n_g,)`` of the gripped coordinates: one solve, O(n)."""
        if self.empty:
            return np.zeros(self.ns)
        rhs = np.asfortranarray((self.B @ motion[self.touched])[:, None])
        return self.solve(rhs)[self.srows, 0]


def _from_factor(D: sp.coo_matrix, g, s, n: int, closed: bool = False) -> np.ndarray:
    """Eq. (9) through the factor A = -D^T D, well conditioned for long rods, in O(n) memory.

    Solves ``[[alpha I, D_u], [D_u^T, 0]] [r / alpha; X] = [-D_g; 0]`` (the
    augmented system of ``min |D_u X + D_g|``), with the unknowns interleaved
    along the rod (for a ring in the order 0, n-1, 1, n-2, ...) so that the
    system is banded (bandwidth 7 for an open rod). ``alpha ~ 1/n^2`` is of
    the order of the smallest singular value of D_u, which keeps the
    augmented system's condition number at that of D_u.

    Only the residual rows of triads that touch an unknown node enter (the
    others are constant), and only the gripped coordinates those rows touch
    have non-zero columns. The banded LU is computed once; with fewer servoed
    than such gripped coordinates the symmetric system is solved for one
    right-hand side per servoed coordinate instead (``J = Y^T B`` with
    ``K Y = E_s``), and right-hand sides go in blocks, so memory stays O(n)
    besides the output.
    """
    _check_output_size(s.size, g.size)
    return _FactorSystem(D, g, s, n, closed).jacobian()


def _servo_map(model: ASAPModel, gripped: Sequence[int], servoed: Sequence[int]) -> _FactorSystem:
    """Eq. (9) as a map that is never formed: ``_servo_map(...).apply(dq_g)`` is ``J_sg dq_g``.

    For the warm starts of the plants, whose "servoed" nodes are every free node:
    the dense J_sg would take ``2 n_s x 2 n_g`` numbers, the map O(n) memory and
    one banded solve per motion.

    Raises
    ------
    ValueError
        As :func:`servo_jacobian`.
    """
    if not isinstance(model, ASAPModel):
        raise ValueError(f"the warm-start map takes an asap.ASAPModel, got {type(model).__name__}")
    g, s, _ = partition(model.n, gripped, servoed)
    model.check_pinned(g[::2] // 2)
    return _FactorSystem(model.D.tocoo(), g, s, model.n, model.closed)
