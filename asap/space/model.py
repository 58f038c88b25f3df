r"""A constant ASAP model of a rod in space: the 3-D counterpart of eqs. (1)-(3).

The rest shape is ``n`` points ``c_i`` in R^3 (an ``(n, 3)`` array), grouped in
the chained triads ``T_k = {k, k+1, k+2}`` of the planar model (mod n for a
ring). Coordinates are stacked ``q = [x1, y1, z1, x2, ...]``; lengths are in
metres.

**The energy.** In the plane, eq. (1) fits each deformed triad with the similarity
``H_k = [[a, -b], [b, a]] = a I + b S``, which is linear in ``(a, b)`` and is a
similarity for every ``(a, b)``; eliminating ``(a, b)`` by least squares
leaves a quadratic form in ``q``, hence the constant matrix A. In space a
similarity ``s R`` is not linear in its parameters (the paper, after eq. (2):
"this compact 2D formulation cannot be directly extended to 3D"). Here each
triad is fitted instead with the *linearised* similarity

.. math::

    M_k = s_k I + [\omega_k]_\times, \qquad
    E_k = \tfrac12 \sum_{i \in T_k} \| (q_i - q_{0k}) - M_k (c_i - c_{0k}) \|^2,

four parameters: the scale ``s_k`` and a rotation vector ``omega_k`` [rad],
first order in the rotation. With ``p_i = c_i - c_{0k}`` the residual is
``Q - G_k theta_k``, ``Q`` the centred current triad (9 numbers),
``theta_k = (s_k, omega_k)`` and ``G_k`` the 9 x 4 matrix with rows
``[p_i, -[p_i]_x]``. Its columns are centred, so eliminating ``theta_k`` by
least squares (``theta_k = G_k^+ Q``) gives

.. math::

    E_k = \tfrac12 q^\top (P - \Pi_k) q, \qquad
    A = \sum_k A_k, \quad A_k = \Pi_k - P, \qquad E_a = -\tfrac12 q^\top A q,

where ``P = (I_3 - 11^T/3) (x) I_3`` centres the triad and ``Pi_k = G_k G_k^+``
is the orthogonal projector onto the range of ``G_k``: the first-order
similarities of the rest triad. ``-A_k`` is an orthogonal projector of rank
``6 - rank G_k``; A is constant, sparse, symmetric and negative semidefinite.

* **Planar reduction.** For a rest shape with ``z = 0``, ``omega = (0, 0, b)``
  makes ``M_k`` restricted to the plane ``[[s, -b], [b, s]]``, the planar
  similarity, and ``(omega_x, omega_y)`` only tilt the triad out of the
  plane. So A decouples into an in-plane block, equal to the planar A of
  eq. (3) (:class:`asap.ASAPModel`) exactly, and an out-of-plane block.
* **Collinear triads.** For a straight triad ``p_i = t_i e`` the rotation
  about its own axis moves no node: ``G_k`` has rank 3, the pseudo-inverse
  is used (singular values below ``RANK_TOL`` times the largest are dropped),
  and the fit is ``q_i - q_0 = t_i w`` for any vector ``w``: the triad keeps
  three residuals (its middle node's deviation from the line, in all three
  directions). A straight rod's A is the planar one taken coordinate by
  coordinate (``A_1 (x) I_3``), and here the linearised fit loses nothing:
  a rotated straight triad is again ``t_i w``, fitted exactly.

**What the model gives up.**

* **Finite rotations of a curved triad.** ``M_k`` is a similarity only to
  first order. A non-collinear triad rotated by a finite angle ``phi`` about
  a unit axis ``u`` is ``R p_i = cos(phi) p_i + sin(phi) u x p_i +
  (1 - cos(phi)) (u . p_i) u``; the first two terms are fitted exactly, the
  third only in part: the residual is ``(1 - cos(phi))`` times the part of
  the field ``p_i -> (u_t . p_i) u_t`` (``u_t`` the part of ``u`` in the
  triad's plane) outside the range of ``G_k``, so the triad pays
  ``E_k = 1/2 (1 - cos(phi))^2 |(I - Pi_k) f_u|^2 <= 1/2 (1 - cos(phi))^2 |p|^2``
  (``|p|^2 = sum_i |p_i|^2``): a residual O(phi^2), an energy O(phi^4),
  zero for a rotation about the triad's normal (the planar case) and for a
  collinear triad. It matters where a triad turns far out of its rest plane.
* **Folding about a chord: curved rods are not pinned.** This is the larger
  loss, and it is not the linearisation's: the chained-triad energy itself
  (ASAP or ARAP, linearised or not) has no stiffness against rotating the
  nodes ``j+2, j+3, ...`` rigidly about the line through ``c_j, c_{j+1}``:
  every triad is then moved rigidly. Wherever the triad ``{j, j+1, j+2}`` is
  not collinear this is a zero-energy motion (a hinge), so a curved open rod
  of n nodes has ``n - 3`` of them besides its 7 similarities
  (``3n - 2(n - 2) = n + 4`` zero-energy motions), a ring ``n - 6`` or more.
  In the plane the same hinge is a reflection, which no continuous motion
  reaches. The triads see curvature and edge lengths, not the twist of
  consecutive triad planes. A planar curved rod's out-of-plane block of A is
  therefore zero: its motion out of the plane is not determined, and
  :func:`asap.space.servo_jacobian_3d` refuses it. Straight rest shapes
  (collinear triads) have no hinge and are fully supported.

**The twist term (an addition to the paper's model).** ``ASAPModel3D(rest,
twist=beta)`` pins the hinges with a term that couples consecutive triads.
The fitted rotation ``omega_k = W_k q`` of each triad is linear in ``q``
(``W_k`` the rotation rows of ``G_k^+`` times the centring), and a hinge about
the edge ``u_k`` that triads ``k`` and ``k + 1`` share rotates one of them
about ``u_k`` and not the other. So the term

.. math::

    E_t = \tfrac12 \beta \sum_k \ell_k^2 \bigl(u_k \cdot
          (\omega_{k+1} - \omega_k)\bigr)^2, \qquad
    A = \sum_k A_k - \beta\, T, \quad
    T = \sum_k \ell_k^2\, r_k r_k^\top

(``r_k^T q = u_k . (omega_{k+1} - omega_k)``, the linearised change of the
angle between the two triads' planes about their shared edge, and
``l_k^2`` the mean of the two triads' ``sum_i |p_i|^2``, so that ``E_t`` is in
m^2 like the triads' energy and the Jacobian does not change when the rod is
scaled) is quadratic with a constant matrix. It vanishes on every first-order
similarity (all ``omega_k`` equal), so A keeps its seven zero-energy motions,
and on a curved rod it leaves no other. ``beta`` is dimensionless, the
stiffness of folding relative to the triads' own; the default 0 is the
paper's model. It leaves the in-plane block of a planar rest shape unchanged
(there ``u_k`` lies in the plane and the in-plane motions turn each triad
about the normal only), so the planar reduction stays exact, and it is zero
on a straight rod (a collinear triad's rotation about its own axis is fitted
as zero). ``beta`` is a model parameter that the planar paper does not have;
which value matches a real rod (a torsional against a bending stiffness) is a
question for the plants of a later chapter.

Bad input raises ``ValueError`` with a sentence, as in the planar package.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from .._checks import as_flag, as_points, as_real_array, frozen, keeps_read_only
from ..geometry import triads

__all__ = [
    "RANK_TOL",
    "ASAPModel3D",
    "asap_energy_3d",
    "asap_matrix_3d",
    "similarity_basis_3d",
    "skew",
    "triad_fit_3d",
    "twist_matrix_3d",
]

#: Singular values of a triad's fit matrix G_k below RANK_TOL times its largest are
#: dropped (the triad is taken as collinear: its rotation about its own axis is not fitted).
RANK_TOL = 1e-9


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """The cross-product matrix ``[v]_x`` with ``[v]_x p = v x p``.

    Parameters
    ----------
    v : array_like
        A 3-vector.

    Returns
    -------
    numpy.ndarray
        ``(3, 3)`` skew-symmetric matrix.
    """
    x, y, z = _as_vector3(v, "v")
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def _skew_many(p: np.ndarray) -> np.ndarray:
    """``[p]_x`` for an array of 3-vectors ``(..., 3)`` -> ``(..., 3, 3)``."""
    out = np.zeros((*p.shape, 3))
    out[..., 0, 1], out[..., 0, 2] = -p[..., 2], p[..., 1]
    out[..., 1, 0], out[..., 1, 2] = p[..., 2], -p[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -p[..., 1], p[..., 0]
    return out


def _as_vector3(v: object, name: str) -> np.ndarray:
    a = as_real_array(v, name, "coordinates")
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be a finite 3-vector [x, y, z], got {np.shape(v)} {v!r}")
    return a


def _as_points3(x: object, name: str, n: int | None = None, min_nodes: int = 1) -> np.ndarray:
    """``x`` as a finite float ``(k, 3)`` array (a copy) or a ValueError naming ``name``.

    A flat stacking ``[x1, y1, z1, x2, ...]`` is accepted; an ``(k, 2)`` array is
    refused with a pointer to the planar :class:`asap.ASAPModel`.
    """
    if x is None:
        raise ValueError(f"{name} is missing: give an array of 3D points")
    a = as_real_array(x, name, "3D points")
    if (a.ndim == 2 and a.shape[1] == 2) or (a.ndim == 1 and a.size % 3 and a.size % 2 == 0):
        raise ValueError(
            f"{name} has shape {a.shape}: planar points [x, y]. A rod in the plane is "
            "asap.ASAPModel's; asap.space takes points [x, y, z] (add a column of zeros "
            "to embed a planar rod in space)"
        )
    return as_points(a, name, n, min_nodes, dim=3)


def _as_rest3(rest: object, closed: bool = False) -> np.ndarray:
    """A rest shape in space: finite ``(n, 3)``, n >= 3, consecutive nodes distinct (a copy)."""
    closed = as_flag(closed, "closed")
    c = _as_points3(rest, "rest shape", min_nodes=3)
    seg = np.diff(c, axis=0, append=c[:1]) if closed else np.diff(c, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    zero = np.flatnonzero(lengths <= 1e-12 * float(lengths.max()))
    if zero.size:
        i = int(zero[0])
        raise ValueError(
            f"rest nodes {i} and {(i + 1) % len(c)} are at the same place (a zero-length "
            "segment); consecutive rest nodes must be distinct, otherwise the triad has no "
            "shape to preserve"
        )
    return c


def _fit_matrices(c: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """``G_k`` ``(m, 9, 4)``: rows ``[p_i, -[p_i]_x]`` of each triad's centred rest nodes."""
    p = c[tri] - c[tri].mean(axis=1, keepdims=True)  # (m, 3, 3)
    G = np.concatenate([p[..., None], -_skew_many(p)], axis=3)  # (m, 3, 3, 4)
    return G.reshape(len(tri), 9, 4)


def _range_projectors(G: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``Pi_k = G_k G_k^+`` ``(m, 9, 9)`` (pseudo-inverse, RANK_TOL) and the ranks."""
    U, sv, _ = np.linalg.svd(G, full_matrices=False)  # U (m, 9, 4)
    keep = sv > RANK_TOL * sv[:, :1]
    U = U * keep[:, None, :]
    return np.einsum("mia,mja->mij", U, U), keep.sum(axis=1)


_P = np.kron(np.eye(3) - 1.0 / 3.0, np.eye(3))


def _rotation_rows(G: np.ndarray) -> np.ndarray:
    """``W_k`` ``(m, 3, 9)``: the fitted rotation ``omega_k = W_k q_T`` of each triad's
    stacked coordinates ``q_T`` (the rotation rows of ``G_k^+``, times the centring)."""
    return np.linalg.pinv(G, rcond=RANK_TOL)[:, 1:, :] @ _P  # as triad_fit_3d fits


def _twist_rows(c: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The twist term's pairs of consecutive triads: their 4 nodes ``(m', 4)``, the rows
    ``r_k`` over those nodes' 12 coordinates ``(m', 12)`` and the weights ``l_k^2``."""
    tri = triads(len(c), closed)
    m = len(tri)
    pairs = np.arange(m) if closed and m > 1 else np.arange(m - 1)
    if len(pairs) == 0:
        return np.zeros((0, 4), int), np.zeros((0, 12)), np.zeros(0)
    G = _fit_matrices(c, tri)
    W = _rotation_rows(G)  # (m, 3, 9)
    size = np.einsum("mi,mi->m", G[:, :, 0], G[:, :, 0])  # sum_i |p_i|^2
    a, b = pairs, (pairs + 1) % m
    nodes = np.concatenate([tri[a], tri[b][:, 2:]], axis=1)  # k, k+1, k+2, k+3
    edge = c[tri[a][:, 2]] - c[tri[a][:, 1]]
    u = edge / np.linalg.norm(edge, axis=1, keepdims=True)
    rows = np.zeros((len(pairs), 12))
    rows[:, 3:12] += np.einsum("pi,pij->pj", u, W[b])  # + u . omega_{k+1}
    rows[:, 0:9] -= np.einsum("pi,pij->pj", u, W[a])  # - u . omega_k
    return nodes, rows, 0.5 * (size[a] + size[b])


def _twist_assemble(n: int, nodes: np.ndarray, rows: np.ndarray, w: np.ndarray) -> sp.csr_matrix:
    d = (3 * nodes[:, :, None] + np.arange(3)).reshape(len(nodes), 12)
    blocks = w[:, None, None] * (rows[:, :, None] * rows[:, None, :])  # exactly symmetric
    r = np.repeat(d, 12, axis=1).ravel()
    k = np.tile(d, (1, 12)).ravel()
    T = sp.coo_matrix((blocks.ravel(), (r, k)), shape=(3 * n, 3 * n)).tocsr()
    T.sum_duplicates()
    return T


def _as_twist(twist: object) -> float:
    ok = isinstance(twist, (int, float, np.integer, np.floating))
    if isinstance(twist, bool) or not ok:
        raise ValueError(
            "twist must be a number >= 0 (the folding stiffness relative to the triads'), "
            f"got {twist!r:.40}"
        )
    beta = float(twist)
    if not np.isfinite(beta) or beta < 0:
        raise ValueError(f"twist must be a finite number >= 0 (0: the paper's model), got {beta!r}")
    return beta


def twist_matrix_3d(rest: ArrayLike, closed: bool = False) -> sp.csr_matrix:
    """The twist term's matrix T: ``E_t = 1/2 beta q^T T q`` (an addition to eq. (3) in 3-D).

    ``T = sum_k l_k^2 r_k r_k^T`` over consecutive triads, ``r_k^T q`` the change of
    their relative rotation about their shared edge (:mod:`asap.space.model`).
    ``ASAPModel3D(rest, twist=beta)`` uses ``A3 - beta T``.

    Parameters
    ----------
    rest : array_like
        ``(n, 3)`` rest shape [m].
    closed : bool, optional
        A closed ring (the last and first triads are consecutive too).

    Returns
    -------
    scipy.sparse.csr_matrix
        Symmetric positive semidefinite ``(3n, 3n)``, dimensionless entries as A3's,
        zero on the first-order similarities.
    """
    c = _as_rest3(rest, closed)
    nodes, rows, w = _twist_rows(c, as_flag(closed, "closed"))
    return _twist_assemble(len(c), nodes, rows, w)


def _triad_blocks(c: np.ndarray, closed: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    tri = triads(len(c), closed)
    Pi, rank = _range_projectors(_fit_matrices(c, tri))
    return tri, Pi - _P[None], rank


def _assemble(n: int, tri: np.ndarray, blocks: np.ndarray) -> sp.csr_matrix:
    d = (3 * tri[:, :, None] + np.arange(3)).reshape(len(tri), 9)
    rows = np.repeat(d, 9, axis=1).ravel()
    cols = np.tile(d, (1, 9)).ravel()
    A = sp.coo_matrix((blocks.ravel(), (rows, cols)), shape=(3 * n, 3 * n)).tocsr()
    A.sum_duplicates()
    return A


def asap_matrix_3d(rest: ArrayLike, closed: bool = False, twist: float = 0.0) -> sp.csr_matrix:
    """The constant 3-D ASAP matrix A3: the 3-D counterpart of eq. (3), sparse ``(3n, 3n)``.

    ``A3 = sum_k (Pi_k - P)`` over the triads, ``Pi_k`` the projector onto the
    first-order similarities ``s p_i + omega x p_i`` of the rest triad and ``P``
    the centring projector (see :mod:`asap.space.model`). For a rest shape in
    the plane ``z = 0`` its ``(x, y)`` block is the planar A of eq. (3).

    Parameters
    ----------
    rest : array_like
        ``(n, 3)`` rest shape [m] (n >= 3, consecutive nodes distinct).
    closed : bool, optional
        A closed ring (the triads wrap, m = n).
    twist : float, optional
        The twist term's weight ``beta >= 0`` (:func:`twist_matrix_3d`); 0, the
        default, is the paper's model.

    Returns
    -------
    scipy.sparse.csr_matrix
        Symmetric negative semidefinite ``(3n, 3n)``, stacking ``[x1, y1, z1, ...]``.
    """
    beta = _as_twist(twist)
    c = _as_rest3(rest, closed)
    closed = as_flag(closed, "closed")
    tri, blocks, _ = _triad_blocks(c, closed)
    A = _assemble(len(c), tri, blocks)
    if beta > 0:
        A = (A - beta * _twist_assemble(len(c), *_twist_rows(c, closed))).tocsr()
    return A


def triad_fit_3d(q: ArrayLike, rest: ArrayLike, closed: bool = False) -> NDArray[np.float64]:
    """The least-squares linearised similarity ``(s_k, omega_k)`` of each triad (eq. (1) in 3-D).

    ``theta_k = G_k^+ Q_k`` (pseudo-inverse: for a collinear triad the rotation
    about its own axis is set to zero).

    Parameters
    ----------
    q : array_like
        ``(n, 3)`` current shape [m].
    rest : array_like
        ``(n, 3)`` rest shape [m].
    closed : bool, optional
        A closed ring.

    Returns
    -------
    numpy.ndarray
        ``(m, 4)``: the scale s_k (no unit) and the rotation vector omega_k [rad].
    """
    c = _as_rest3(rest, closed)
    x = _as_points3(q, "shape q", n=len(c))
    tri = triads(len(c), closed)
    G = _fit_matrices(c, tri)
    Q = (x[tri] - x[tri].mean(axis=1, keepdims=True)).reshape(len(tri), 9)
    return np.einsum("mai,mi->ma", np.linalg.pinv(G, rcond=RANK_TOL), Q)


def asap_energy_3d(q: ArrayLike, rest: ArrayLike, closed: bool = False) -> float:
    """The 3-D ASAP energy (eq. (1) with ``H_k = s_k I + [omega_k]_x``), triad by triad.

    Fits each triad with :func:`triad_fit_3d` and sums the squared residuals;
    it does not use A, so it checks ``E_a = -1/2 q^T A3 q`` independently.

    Parameters
    ----------
    q : array_like
        ``(n, 3)`` current shape [m].
    rest : array_like
        ``(n, 3)`` rest shape [m].
    closed : bool, optional
        A closed ring.

    Returns
    -------
    float
        The energy [m^2].
    """
    c = _as_rest3(rest, closed)
    x = _as_points3(q, "shape q", n=len(c))
    theta = triad_fit_3d(x, c, closed)
    tri = triads(len(c), closed)
    p = c[tri] - c[tri].mean(axis=1, keepdims=True)
    Q = x[tri] - x[tri].mean(axis=1, keepdims=True)
    fit = theta[:, None, :1] * p + np.cross(theta[:, None, 1:], p)
    return 0.5 * float(np.sum((Q - fit) ** 2))


def _similarity_basis(c: np.ndarray) -> np.ndarray:
    n = len(c)
    cols = [np.tile(e, n) for e in np.eye(3)] + [c.ravel()]
    cols += [np.cross(e, c).ravel() for e in np.eye(3)]
    return np.stack(cols, axis=1)


def similarity_basis_3d(rest: ArrayLike, closed: bool = False) -> NDArray[np.float64]:
    """The seven first-order similarity motions of the rest shape, ``(3n, 7)``.

    Columns: translations along x, y, z, the rest shape itself (uniform scaling
    about the origin) and ``e_a x c`` (rotations about the axes through the
    origin). A3 annihilates them; the 3-D counterpart of
    :func:`asap.null_space_basis`. They span A3's null space only for a
    straight rod (where the rotation about the rod's own axis is zero, rank 6):
    a curved rod has ``n - 3`` more zero-energy hinge motions
    (:mod:`asap.space.model`).

    Parameters
    ----------
    rest : array_like
        ``(n, 3)`` rest shape [m].
    closed : bool, optional
        A closed ring.

    Returns
    -------
    numpy.ndarray
        ``(3n, 7)`` in the stacking ``[x1, y1, z1, ...]``.
    """
    return _similarity_basis(_as_rest3(rest, closed))


@keeps_read_only
class ASAPModel3D:
    """The offline ASAP model of a rod in space: the constant matrix A3 (3-D eq. (3)).

    The 3-D counterpart of :class:`asap.ASAPModel`, built once from the rest
    shape. Each triad is fitted with the linearised similarity
    ``s I + [omega]_x``, so ``E_a = -1/2 q^T A3 q`` with a constant A3
    (:mod:`asap.space.model`: equations, and what the model gives up, notably
    the zero-energy folding of curved rods about their chords).

    Parameters
    ----------
    rest : array_like
        ``(n, 3)`` rest shape ``c`` [m] (n >= 3, consecutive nodes distinct).
        A planar ``(n, 2)`` shape is refused: that is :class:`asap.ASAPModel`'s.
    closed : bool, optional
        A closed ring (triads wrap around, m = n).
    twist : float, optional
        The weight ``beta >= 0`` of the twist term that couples consecutive
        triads (:func:`twist_matrix_3d`): 0 (the default) is the paper's model,
        which leaves a curved rod free to fold about its chords; any
        ``beta > 0`` pins those folds.

    Attributes
    ----------
    rest : numpy.ndarray
        The rest shape (a read-only copy).
    closed : bool
    n : int
        Number of nodes.
    A : scipy.sparse.csr_matrix
        ``(3n, 3n)`` matrix, stacking ``[x1, y1, z1, ...]``.
    triad_ranks : numpy.ndarray
        ``rank G_k`` of each triad: 4, or 3 for a collinear triad.
    twist : float
        The twist term's weight.

    Examples
    --------
    >>> import numpy as np
    >>> from asap.space import ASAPModel3D, servo_jacobian_3d
    >>> rest = np.c_[np.linspace(0.0, 1.0, 5), np.zeros(5), np.zeros(5)]
    >>> J = servo_jacobian_3d(ASAPModel3D(rest), gripped=[0, 4], servoed=[2])
    >>> J.round(3)[:, :3]
    array([[0.5, 0. , 0. ],
           [0. , 0.5, 0. ],
           [0. , 0. , 0.5]])
    """

    def __init__(self, rest: ArrayLike, closed: bool = False, twist: float = 0.0) -> None:
        closed = as_flag(closed, "closed")
        beta = _as_twist(twist)
        c = frozen(_as_rest3(rest, closed))
        self._rest, self._closed, self._twist = c, closed, beta
        tri, blocks, rank = _triad_blocks(c, closed)
        self._A = _assemble(len(c), tri, blocks)
        self._T = _twist_assemble(len(c), *_twist_rows(c, closed))
        if beta > 0:
            self._A = (self._A - beta * self._T).tocsr()
        for arr in (self._T.data, self._T.indices, self._T.indptr):
            frozen(arr)
        for arr in (self._A.data, self._A.indices, self._A.indptr):
            frozen(arr)
        self._ranks = frozen(rank.astype(int))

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
    def triad_ranks(self) -> NDArray[np.int_]:
        return self._ranks

    @property
    def twist(self) -> float:
        return self._twist

    def energy(self, q: ArrayLike) -> float:
        """The model's energy at ``q`` [m^2]: the triads' (:func:`asap_energy_3d`) plus
        the twist term ``1/2 beta q^T T q``."""
        e = asap_energy_3d(q, self._rest, self._closed)
        if self._twist > 0:
            x = _as_points3(q, "shape q", n=self.n).ravel()
            e += 0.5 * self._twist * float(x @ (self._T @ x))
        return e

    def forces(self, q: ArrayLike) -> NDArray[np.float64]:
        """Nodal forces ``f_a = A3 q`` (the 3-D eq. (4)), ``(n, 3)``."""
        x = _as_points3(q, "shape q", n=self.n)
        return (self._A @ x.ravel()).reshape(-1, 3)

    def __repr__(self) -> str:
        twist = f", twist={self._twist:g}" if self._twist > 0 else ""
        return f"ASAPModel3D(n={self.n}, closed={self._closed}{twist})"
