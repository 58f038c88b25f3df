"""The ASAP deformation model of a planar rod: eqs. (1)-(3) and (14) of the paper.

:class:`ASAPModel` holds everything the offline method computes from the rest
shape: the constant sparse matrix A of eqs. (2)-(3), its factor ``A = -D^T D``
and the null space of the energy. The energies of eq. (1) (ASAP, and ARAP with
rotations, eq. (14)) and their gradients are evaluated triad by triad, which
checks the compact form independently.

Shapes are ``(n, 2)`` arrays (0-based node indices); matrices use the paper's
stacking ``q = [x1, y1, x2, y2, ...]``.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from ._checks import as_flag, as_nodes, as_points, as_rest, dofs, frozen, keeps_read_only
from .geometry import S, triads

__all__ = [
    "ASAPModel",
    "arap_energy",
    "arap_gradient",
    "arap_hessian",
    "asap_energy",
    "asap_factor",
    "asap_gradient",
    "asap_matrix",
    "check_pinned",
    "null_space_basis",
    "triad_scales",
]


def _centered(x: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """Per-triad coordinates relative to the triad centroid: ``(m, 3, 2)``."""
    p = x[tri]
    return p - p.mean(axis=1, keepdims=True)


def _rest_terms(c: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The rest shape's part of :func:`_similarity_terms`: centered triads and ``|c|^2``."""
    cb = _centered(c, tri)
    return cb, np.einsum("mij,mij->m", cb, cb)


def _similarity_terms(
    q: np.ndarray, c: np.ndarray, tri: np.ndarray, rest: tuple[np.ndarray, np.ndarray] | None = None
):
    """Centered triads and the least-squares similarity H_k = [[a, -b], [b, a]].

    ``a = sum c_i . q_i / |c|^2`` and ``b = sum c_i x q_i / |c|^2`` over the
    centered nodes of each triad (the closed form of the fit in eq. (1)).
    ``rest``: :func:`_rest_terms` of ``c``, if already computed.
    """
    qb = _centered(q, tri)
    cb, cc = _rest_terms(c, tri) if rest is None else rest
    dot = np.einsum("mij,mij->m", cb, qb)
    cross = np.einsum("mi,mi->m", cb[..., 0], qb[..., 1]) - np.einsum(
        "mi,mi->m", cb[..., 1], qb[..., 0]
    )
    return qb, cb, cc, dot / cc, cross / cc


def _pair_terms(c: np.ndarray, closed: bool):
    """Triads, centered rest coordinates and the node-pair terms of eq. (3).

    For nodes a, b of triad k with centered rest positions p_a, p_b, the 2x2
    block of ``L_k (c c^T + T c c^T T^T) L_k`` is ``[[dot, cross], [-cross, dot]]``
    with ``dot = p_a . p_b`` and ``cross = p_a x p_b``.
    """
    tri = triads(len(c), closed)
    cb = _centered(c, tri)  # (m, 3, 2): L_k c, triad by triad
    cc = np.einsum("mij,mij->m", cb, cb)  # c^T L_k c
    x, y = cb[..., 0], cb[..., 1]
    dot = (x[:, :, None] * x[:, None, :] + y[:, :, None] * y[:, None, :]) / cc[:, None, None]
    cross = (x[:, :, None] * y[:, None, :] - y[:, :, None] * x[:, None, :]) / cc[:, None, None]
    return tri, dot, cross


def _node_block(dot, cross, a: int, b: int) -> np.ndarray:
    """The 2x2 block (a, b) of every A_k: ``[[dot, cross], [-cross, dot]] - L_g[a, b] I``."""
    lg = 2.0 / 3.0 if a == b else -1.0 / 3.0
    d, x = dot[:, a, b] - lg, cross[:, a, b]
    return np.stack([np.stack([d, x], -1), np.stack([-x, d], -1)], -2)  # (m, 2, 2)


def _assemble(n: int, closed: bool, tri, dot, cross) -> sp.csr_matrix:
    """Sum the node blocks of every A_k into a sparse (2n, 2n) matrix in O(n)."""
    m = len(tri)
    # band[i, off] is the 2x2 block coupling node i with node i + off - 2
    band = np.zeros((n, 5, 2, 2))
    for a in range(3):
        for b in range(3):
            blk = _node_block(dot, cross, a, b)
            if closed:
                band[tri[:, a], b - a + 2] += blk
            else:
                band[a : a + m, b - a + 2] += blk
    i = np.repeat(np.arange(n), 5)
    j = i + np.tile(np.arange(-2, 3), n)
    if closed:
        j %= n
        keep = slice(None)
    else:
        keep = (j >= 0) & (j < n)
    counts = np.bincount(i[keep], minlength=n)
    indptr = np.concatenate([[0], np.cumsum(counts)])
    A = sp.bsr_matrix((band.reshape(-1, 2, 2)[keep], j[keep], indptr), shape=(2 * n, 2 * n)).tocsr()
    A.sum_duplicates()
    return A


def _factor(n: int, tri, dot, cross) -> sp.csr_matrix:
    """Rows D_k (2x6) with D_k^T D_k = -A_k, triad by triad.

    -A_k is an orthogonal projector of rank 2 (onto the triad motions that
    are not similarities). Its two middle-node rows B^T satisfy B^T B = g I
    with ``g = 2/3 - |p_1|^2 / |cb|^2``, so ``D_k = B^T / sqrt(g)``; g > 0
    unless the triad's end nodes coincide at rest (a folded triad), where an
    eigenvector basis is used instead.
    """
    m = len(tri)
    B = -np.concatenate([_node_block(dot, cross, 1, a) for a in range(3)], axis=2)  # (m, 2, 6)
    g = 2.0 / 3.0 - dot[:, 1, 1]
    ok = g > 1e-3
    Dk = B / np.sqrt(np.where(ok, g, 1.0))[:, None, None]
    if not ok.all():
        full = np.concatenate(
            [
                np.concatenate([-_node_block(dot[~ok], cross[~ok], a, b) for b in range(3)], axis=2)
                for a in range(3)
            ],
            axis=1,
        )
        _, V = np.linalg.eigh(full)
        Dk[~ok] = np.swapaxes(V[:, :, 4:], 1, 2)
    d = np.stack([2 * tri, 2 * tri + 1], axis=2).reshape(m, 6)
    indices = np.repeat(d, 2, axis=0).ravel()
    indptr = np.arange(0, 12 * m + 1, 6)
    return sp.csr_matrix((Dk.ravel(), indices, indptr), shape=(2 * m, 2 * n))


@keeps_read_only
class ASAPModel:
    """The offline ASAP model of a rod: the constant matrix A of eqs. (2)-(3) and its factor.

    Built once from the rest shape ``c``; nothing in it depends on the
    current shape. ``A = sum_k A_k`` with
    ``A_k = L_k (c c^T + T c c^T T^T) L_k / (c^T L_k c) - L_k`` (eq. (3)),
    assembled in O(n) from the 6x6 block of each triad. It is kept with its
    factor ``A = -D^T D`` (:func:`asap_factor`): working with D instead of A
    squares the condition number down (O(n^2) instead of O(n^4)), which is
    what keeps :func:`asap.servo_jacobian` accurate for long rods.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape ``c`` (n >= 3, consecutive nodes distinct).
    closed : bool, optional
        A closed ring (triads wrap around, m = n).

    Attributes
    ----------
    rest : numpy.ndarray
        The rest shape (a read-only copy).
    closed : bool
    n : int
        Number of nodes.
    A : scipy.sparse.csr_matrix
        The ``(2n, 2n)`` ASAP matrix, ``E_a = -1/2 q^T A q`` (eq. (2)).
    D : scipy.sparse.csr_matrix
        The ``(2m, 2n)`` triad residual operator, ``A = -D^T D``.
    null_space : numpy.ndarray
        ``(2n, 4)`` basis of the motions with zero energy (:func:`null_space_basis`).

    Examples
    --------
    >>> import asap
    >>> model = asap.ASAPModel(asap.straight_rod(20, 1.0))
    >>> J = asap.servo_jacobian(model, gripped=[0, 19], servoed=[10])
    >>> J.shape
    (2, 4)
    """

    def __init__(self, rest: ArrayLike, closed: bool = False) -> None:
        closed = as_flag(closed, "closed")
        c = frozen(as_rest(rest, closed))
        self._rest, self._closed = c, closed
        terms = _pair_terms(c, self._closed)
        self._A = _assemble(len(c), self._closed, *terms)
        self._D = _factor(len(c), *terms)
        for M in (self._A, self._D):
            for arr in (M.data, M.indices, M.indptr):
                frozen(arr)
        self._null = frozen(_null_space(c))

    @property
    def rest(self) -> NDArray[np.float64]:
        return self._rest

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def n(self) -> int:
        return len(self._rest)

    @property
    def A(self) -> sp.csr_matrix:
        return self._A

    @property
    def D(self) -> sp.csr_matrix:
        return self._D

    @property
    def null_space(self) -> NDArray[np.float64]:
        return self._null

    def energy(self, q: ArrayLike) -> float:
        """ASAP energy (1) at the shape ``q``, evaluated triad by triad (:func:`asap_energy`)."""
        return asap_energy(q, self._rest, self._closed)

    def forces(self, q: ArrayLike) -> NDArray[np.float64]:
        """Nodal forces ``f_a = A q`` of eq. (4), ``(n, 2)``."""
        x = as_points(q, "shape q", n=self.n)
        return (self._A @ x.ravel()).reshape(-1, 2)

    def check_pinned(self, constrained: Sequence[int]) -> None:
        """Raise ValueError unless the ``constrained`` nodes pin the shape (see :func:`check_pinned`)."""
        check_pinned(self._rest, constrained, closed=self._closed)

    def __repr__(self) -> str:
        return f"ASAPModel(n={self.n}, closed={self._closed})"


def asap_factor(rest: ArrayLike, closed: bool = False) -> sp.csr_matrix:
    """The triad residual operator D with ``A = -D^T D`` (a factored eq. (3)).

    ``E_a = 1/2 |D q|^2`` (eqs. (1)-(2)): each triad contributes two rows
    measuring how far it is from a similarity of its rest shape.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    closed : bool, optional
        A closed ring.

    Returns
    -------
    scipy.sparse.csr_matrix
        ``(2m, 2n)``, m the number of triads.
    """
    c = as_rest(rest, closed)
    return _factor(len(c), *_pair_terms(c, closed))


def asap_matrix(rest: ArrayLike, closed: bool = False) -> sp.csr_matrix:
    """The constant ASAP matrix A of eqs. (2)-(3), sparse ``(2n, 2n)``.

    ``A = sum_k A_k`` with ``A_k = L_k (c c^T + T c c^T T^T) L_k / (c^T L_k c) - L_k``.
    Only the 6x6 block of each triad is non-zero; with ``cb = L_k c`` (the
    triad's rest coordinates about its centroid) it is
    ``(cb cb^T + (T cb)(T cb)^T) / |cb|^2 - P`` where ``P = (I_3 - 11^T/3) (x) I_2``.
    A plain matrix: for the servo Jacobian (9) of a long rod use
    :class:`ASAPModel`, which also keeps the factor.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    closed : bool, optional
        A closed ring (the triads wrap, m = n).

    Returns
    -------
    scipy.sparse.csr_matrix
        The symmetric negative semidefinite matrix A.
    """
    c = as_rest(rest, closed)
    return _assemble(len(c), closed, *_pair_terms(c, closed))


def _residuals(q: ArrayLike, rest: ArrayLike, closed: bool, rigid: bool):
    """Per-triad fit residuals ``(q_i - q0) - M_k (c_i - c0)``, ``(m, 3, 2)``, and the triads.

    ``M_k`` is the least-squares similarity H_k (eq. 1) or, with ``rigid``, the
    least-squares rotation R_k (eq. 14: the rotation of H_k; R_k = I where a
    triad is collapsed to a point and H_k = 0).
    """
    c = as_rest(rest, closed)
    x = as_points(q, "shape q", n=len(c))
    tri = triads(len(c), closed)
    qb, cb, _, a, b = _similarity_terms(x, c, tri)
    if rigid:
        phi = np.arctan2(b, a)
        a, b = np.cos(phi), np.sin(phi)
    M = np.stack([np.stack([a, -b], -1), np.stack([b, a], -1)], -2)  # (m, 2, 2)
    return qb - np.einsum("mij,mkj->mki", M, cb), tri, len(c)


def asap_energy(q: ArrayLike, rest: ArrayLike, closed: bool = False) -> float:
    """ASAP energy E_a of eq. (1), evaluated triad by triad.

    For each triad the least-squares similarity H_k is fitted in closed form
    and ``E_k = 1/2 sum_i |(q_i - q0) - H_k (c_i - c0)|^2``. This does not use
    A, so it checks eq. (2) ``E_a = -1/2 q^T A q`` independently.

    Parameters
    ----------
    q : array_like
        ``(n, 2)`` current shape.
    rest : array_like
        ``(n, 2)`` rest shape.
    closed : bool, optional
        A closed ring.

    Returns
    -------
    float
        The energy [m^2].
    """
    r, _, _ = _residuals(q, rest, closed, rigid=False)
    return 0.5 * float(np.sum(r * r))


def arap_energy(q: ArrayLike, rest: ArrayLike, closed: bool = False) -> float:
    """ARAP energy: eq. (1) with the least-squares rotation R_k instead of H_k.

    By eq. (14), ``H_k = s_k R_k``: R_k has the angle of H_k. Where a triad is
    collapsed to a point (H_k = 0) any rotation is optimal and R_k = I is used.

    Parameters
    ----------
    q : array_like
        ``(n, 2)`` current shape.
    rest : array_like
        ``(n, 2)`` rest shape.
    closed : bool, optional
        A closed ring.

    Returns
    -------
    float
        The energy [m^2].
    """
    r, _, _ = _residuals(q, rest, closed, rigid=True)
    return 0.5 * float(np.sum(r * r))


def _scatter(res: np.ndarray, tri: np.ndarray, n: int) -> np.ndarray:
    g = np.zeros((n, 2))
    for a in range(3):
        np.add.at(g, tri[:, a], res[:, a])
    return g


def asap_gradient(q: ArrayLike, rest: ArrayLike, closed: bool = False) -> NDArray[np.float64]:
    """Gradient of the ASAP energy (1), ``dE_a/dq = -A q`` (eq. (4): ``f_a = A q``).

    Computed triad by triad: at the optimal H_k the gradient of E_k with
    respect to node i is the residual ``(q_i - q0) - H_k (c_i - c0)`` (the
    fit's own variation vanishes). ``g_H`` of Fig. 2.

    Parameters
    ----------
    q : array_like
        ``(n, 2)`` current shape.
    rest : array_like
        ``(n, 2)`` rest shape.
    closed : bool, optional
        A closed ring.

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` gradient.
    """
    r, tri, n = _residuals(q, rest, closed, rigid=False)
    return _scatter(r, tri, n)


def arap_gradient(q: ArrayLike, rest: ArrayLike, closed: bool = False) -> NDArray[np.float64]:
    """Gradient of the ARAP energy (eq. (1) with R_k); ``g_R`` of Fig. 2.

    Per triad and node, ``(q_i - q0) - R_k (c_i - c0)`` with R_k the
    least-squares rotation (eq. (14)). Defined wherever H_k != 0.

    Parameters
    ----------
    q : array_like
        ``(n, 2)`` current shape.
    rest : array_like
        ``(n, 2)`` rest shape.
    closed : bool, optional
        A closed ring.

    Returns
    -------
    numpy.ndarray
        ``(n, 2)`` gradient.
    """
    r, tri, n = _residuals(q, rest, closed, rigid=True)
    return _scatter(r, tri, n)


def triad_scales(q: ArrayLike, rest: ArrayLike, closed: bool = False) -> NDArray[np.float64]:
    """Scale s_k of each triad's least-squares similarity, eq. (14): ``H_k = s_k R_k``.

    ``s_k = sqrt(a_k^2 + b_k^2)``; s_k = 1 for every k means ASAP and ARAP
    agree (Sect. IV). For the bent isosceles triad of Fig. 2, s = cos(theta)
    (eq. (15)).

    Parameters
    ----------
    q : array_like
        ``(n, 2)`` current shape.
    rest : array_like
        ``(n, 2)`` rest shape.
    closed : bool, optional
        A closed ring.

    Returns
    -------
    numpy.ndarray
        ``(m,)`` scales, one per triad.
    """
    c = as_rest(rest, closed)
    x = as_points(q, "shape q", n=len(c))
    tri = triads(len(c), closed)
    _, _, _, a, b = _similarity_terms(x, c, tri)
    return np.hypot(a, b)


def arap_hessian(q: ArrayLike, rest: ArrayLike, closed: bool = False) -> sp.csr_matrix:
    """Hessian of the ARAP energy at ``q``: the shape-dependent counterpart of -A.

    Sect. IV: ARAP "is a nonlinear model, and its Jacobian depends on the
    current shape q".

    With the rotation eliminated, ``E_k = 1/2 |L_k q|^2 + 1/2 |L_k c|^2 - |v_k|``
    where ``v_k = ((L_k c) . q, (T L_k c) . q)``, so the triad block is
    ``L_k - z_k z_k^T / |v_k|`` with ``z_k = -b_k u_k + a_k w_k`` over ``|v_k|``
    (``u_k = L_k c``, ``w_k = T L_k c``, ``(a_k, b_k) = v_k``). A triad collapsed
    to a point (v_k = 0) contributes ``L_k`` only.

    Parameters
    ----------
    q : array_like
        ``(n, 2)`` current shape.
    rest : array_like
        ``(n, 2)`` rest shape.
    closed : bool, optional
        A closed ring.

    Returns
    -------
    scipy.sparse.csr_matrix
        ``(2n, 2n)`` Hessian.
    """
    c = as_rest(rest, closed)
    x = as_points(q, "shape q", n=len(c)).ravel()
    n = len(c)
    tri = triads(n, closed)
    cb = _centered(c, tri)
    m = len(tri)
    u = cb.reshape(m, 6)
    w = (cb @ S.T).reshape(m, 6)
    d = np.stack([2 * tri, 2 * tri + 1], axis=2).reshape(m, 6)
    loc = x[d]
    a, b = np.sum(u * loc, axis=1), np.sum(w * loc, axis=1)
    nv = np.hypot(a, b)
    safe = np.where(nv > 0, nv, 1.0)
    z = (-(b / safe)[:, None] * u + (a / safe)[:, None] * w) / np.sqrt(safe)[:, None]
    z[nv == 0] = 0.0
    P = np.kron(np.eye(3) - 1.0 / 3.0, np.eye(2))
    blocks = P[None] - z[:, :, None] * z[:, None, :]
    rows = np.repeat(d, 6, axis=1).ravel()
    cols = np.tile(d, (1, 6)).ravel()
    return sp.coo_matrix((blocks.ravel(), (rows, cols)), shape=(2 * n, 2 * n)).tocsr()


def _null_space(c: np.ndarray) -> np.ndarray:
    n = len(c)
    tx = np.tile([1.0, 0.0], n)
    ty = np.tile([0.0, 1.0], n)
    return np.stack([tx, ty, c.ravel(), (c @ S.T).ravel()], axis=1)


def null_space_basis(rest: ArrayLike, closed: bool = False) -> NDArray[np.float64]:
    """The four motions with zero ASAP energy: ``(2n, 4)`` columns ``[t_x, t_y, c, T c]``.

    Translations, the rest shape itself (uniform scaling about the origin)
    and ``T c`` (rotation about the origin): a global similarity of the rest
    shape leaves every triad similar to its rest, so ``A`` of eq. (3)
    annihilates them.

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    closed : bool, optional
        A closed ring.

    Returns
    -------
    numpy.ndarray
        ``(2n, 4)`` basis in the paper's stacking.
    """
    return _null_space(as_rest(rest, closed))


def check_pinned(rest: ArrayLike, constrained: Sequence[int], closed: bool = False) -> None:
    """Raise ValueError unless the constrained nodes pin the rod's shape (Sect. III, eq. (9)).

    The ASAP energy is zero exactly on the similarities of the rest shape (a
    4D null space: two translations, scaling and rotation, see
    :func:`null_space_basis`). Fixing the gripped and anchored nodes pins the
    shape, and makes the inverses in eq. (9) exist, iff no similarity other
    than the identity keeps them all in place: at least two of them at
    distinct rest positions. The test is free of units and of where the rod
    lies (the basis is taken about the rest centroid, scaled by the rod's size).

    Parameters
    ----------
    rest : array_like
        ``(n, 2)`` rest shape.
    constrained : sequence of int
        Gripped and anchored nodes.
    closed : bool, optional
        A closed ring.

    Raises
    ------
    ValueError
        If the nodes do not pin the shape, with advice on what to add.
    """
    c = as_rest(rest, closed)
    nodes = as_nodes(constrained, "constrained", len(c), allow_empty=True)
    centred = c - c.mean(axis=0)
    size = float(np.abs(centred).max())
    N = _null_space(centred / size)
    idx = dofs(nodes)
    if idx.size == 0 or np.linalg.matrix_rank(N[idx], tol=1e-9) < 4:
        raise ValueError(unpinned_message(len(nodes)))


def unpinned_message(n_g: int) -> str:
    """The sentence that explains an unpinned rod (eq. (9) is singular)."""
    return (
        f"the {n_g} gripped/anchored node(s) do not pin the rod's shape: with them fixed "
        "the rod can still rotate or scale at no ASAP energy, so the Schur complement of "
        "eq. (9) is singular. Grip or anchor at least two nodes at distinct places "
        "(for example add an anchored node, or let the gripper hold two adjacent nodes)"
    )
