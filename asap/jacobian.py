"""Jacobians of the ASAP model: the servo Jacobian (9) and the gripper Jacobian (12)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ._checks import as_nodes, as_points, disjoint, dofs

#: Smallest singular value of the servoed Schur complement accepted, relative to max|A|, is 1/MAX_CONDITION.
MAX_CONDITION = 1e12


def _square_sparse(A) -> sp.csc_matrix:
    if sp.issparse(A):
        M = sp.csc_matrix(A, dtype=float)
    else:
        M = np.asarray(A, dtype=float)
        if M.ndim != 2:
            raise ValueError(f"A must be a square matrix, got an array of shape {M.shape}")
        M = sp.csc_matrix(M)
    if M.shape[0] != M.shape[1] or M.shape[0] % 2:
        raise ValueError(f"A must be square of size 2n x 2n (two coordinates per node), got {M.shape}")
    if not np.all(np.isfinite(M.data)):
        raise ValueError("A contains a NaN or infinite entry")
    asym = abs(M - M.T).max() if M.nnz else 0.0
    if asym > 1e-9 * max(abs(M).max(), np.finfo(float).tiny):
        raise ValueError(f"A must be symmetric (an energy Hessian); max |A - A^T| = {asym:.3g}")
    return M


def partition(n: int, gripped: Sequence[int], servoed: Sequence[int]):
    """Split nodes into gripped, servoed and free (Sect. III, before eq. (6)).

    Returns the three coordinate-index arrays ``(g, s, f)`` in the stacking
    ``[x1, y1, ...]``; gripped and servoed keep the order given, free nodes
    are the remaining ones in increasing order.
    """
    g = as_nodes(gripped, "gripped", n)
    s = as_nodes(servoed, "servoed", n)
    disjoint(servoed=s, gripped=g)
    taken = np.zeros(n, dtype=bool)
    taken[g] = True
    taken[s] = True
    f = np.flatnonzero(~taken)
    return dofs(g), dofs(s), dofs(f)


def servo_jacobian(A, gripped: Sequence[int], servoed: Sequence[int]) -> np.ndarray:
    """The constant servo Jacobian J_sg of eq. (9): ``dq_s/dt = J_sg dq_g/dt``.

    ``J_sg = -(A_ss - A_sf A_ff^-1 A_fs)^-1 (A_sg - A_sf A_ff^-1 A_fg)``.
    Rows follow ``servoed`` and columns follow ``gripped`` (x then y of each
    node); every node not listed is free. Returns a dense ``(2 n_s, 2 n_g)``
    array. Raises ValueError if the gripped nodes do not pin the shape (a
    singular Schur complement), e.g. a single gripped node and no anchor.

    Eq. (9) is the gripped-to-servoed block of the equilibrium map
    ``q_u = -A_uu^-1 A_ug q_g`` (u = servoed and free nodes). For a rod, A
    behaves like a fourth-order (bending) operator whose condition number
    grows as n^4, so forming the Schur complement from A loses every digit by
    n ~ 10^4. When ``A`` comes from :func:`asap.asap_matrix` it carries its
    factor ``A = -D^T D`` and the same map is computed as the least-squares
    problem ``min |D_u q_u + D_g q_g|`` through its augmented (banded,
    O(n)) system, whose condition number grows only as n^2: about 1e-8
    accuracy at n = 10^5. Any other matrix (dense or sparse) takes the
    direct Schur-complement route with a sparse LU of ``A_ff``.
    """
    M = _square_sparse(A)
    n = M.shape[0] // 2
    g, s, f = partition(n, gripped, servoed)
    D = getattr(A, "factor", None)
    rest = getattr(A, "rest", None)
    if sp.issparse(D) and D.shape[1] == M.shape[0] and rest is not None and len(rest) == n:
        check_pinned(rest, g[::2] // 2)
        J = _from_factor(D.tocoo(), g, s, n)
    else:
        J = _from_schur(M.tocsr(), g, s, f)
    if not np.all(np.isfinite(J)):
        raise ValueError(_unpinned(len(g) // 2))
    return J


def check_pinned(rest, constrained: Sequence[int]) -> None:
    """Raise ValueError unless the constrained nodes pin the rod's shape (Sect. III).

    The ASAP energy is zero exactly on the similarities of the rest shape (a
    4D null space: two translations, scaling and rotation, see
    :func:`asap.null_space_basis`). Fixing the gripped and anchored nodes
    pins the shape, and makes the inverses in eq. (9) exist, iff no
    similarity other than the identity keeps them all in place: at least two
    of them at distinct rest positions.
    """
    from ._checks import as_rest
    from .model import null_space_basis

    c = as_rest(rest)
    constrained = as_nodes(constrained, "constrained", len(c), allow_empty=True)
    N = null_space_basis(c)
    idx = dofs(constrained)
    if idx.size == 0 or np.linalg.matrix_rank(N[idx], tol=1e-9 * max(1.0, float(np.abs(c).max()))) < 4:
        raise ValueError(_unpinned(len(list(constrained))))


#: Most servoed coordinates the plain Schur-complement route accepts (its S_ss is dense).
MAX_SCHUR_SERVOED = 4000


def _from_schur(M: sp.csr_matrix, g, s, f) -> np.ndarray:
    """Eq. (9) literally: Schur complement of A_ff with a sparse LU of A_ff."""
    if s.size > MAX_SCHUR_SERVOED:
        raise ValueError(
            f"{s.size // 2} servoed nodes are too many for a plain matrix A (the Schur complement "
            f"of eq. (9) is dense, {s.size}x{s.size}); pass the matrix returned by asap.asap_matrix, "
            "whose factor keeps the computation banded"
        )
    Ms = M[s]
    Mss = Ms[:, s].toarray()
    Msg = Ms[:, g].toarray()
    if f.size:
        Mf = M[f]
        try:
            lu = spla.splu(Mf[:, f].tocsc())
        except RuntimeError as exc:  # exactly singular
            raise ValueError(_unpinned(len(g) // 2)) from exc
        X = lu.solve(np.hstack([Mf[:, s].toarray(), Mf[:, g].toarray()]))
        Msf = Ms[:, f]
        Sss = Mss - Msf @ X[:, : s.size]
        Ssg = Msg - Msf @ X[:, s.size :]
    else:
        Sss, Ssg = Mss, Msg
    if not np.all(np.isfinite(Sss)):
        raise ValueError(_unpinned(len(g) // 2))
    scale = max(float(abs(M).max()), np.finfo(float).tiny)
    if np.linalg.svd(Sss, compute_uv=False).min() < MAX_CONDITION**-1 * scale:
        raise ValueError(
            _unpinned(len(g) // 2)
            + ". (With a plain matrix A this test is numerical: a very long rod also makes the "
            "Schur complement numerically singular; pass the matrix returned by "
            "asap.asap_matrix, which carries its factor and stays accurate.)"
        )
    return -la.solve(Sss, Ssg, assume_a="sym")


def _from_factor(D: sp.coo_matrix, g, s, n: int) -> np.ndarray:
    """Eq. (9) through the factor A = -D^T D, well conditioned for long rods.

    Solves ``[[alpha I, D_u], [D_u^T, 0]] [r / alpha; X] = [-D_g; 0]`` (the
    augmented system of ``min |D_u X + D_g|``), with the unknowns interleaved
    along the rod so that the system is banded (bandwidth 7 for an open rod).
    ``alpha ~ 1/n^2`` is of the order of the smallest singular value of D_u,
    which keeps the augmented system's condition number at that of D_u.
    """
    mm = D.shape[0]
    known = np.zeros(2 * n, dtype=bool)
    known[g] = True
    # order: residual rows of triad k sit beside the coordinates of its middle node
    res = np.arange(mm)
    key = np.concatenate([2 * (2 * (res // 2 + 1) + res % 2) + 1, 2 * np.arange(2 * n)])
    unknown = np.concatenate([np.ones(mm, dtype=bool), ~known])
    order = np.flatnonzero(unknown)[np.argsort(key[unknown], kind="stable")]
    pos = np.full(mm + 2 * n, -1)
    pos[order] = np.arange(order.size)
    size = order.size
    isg = known[D.col]
    r, col, v = D.row[~isg], D.col[~isg], D.data[~isg]
    alpha = 1.0 / n**2
    I = np.concatenate([pos[res], pos[r], pos[mm + col]])
    J = np.concatenate([pos[res], pos[mm + col], pos[r]])
    V = np.concatenate([np.full(mm, alpha), v, v])
    rhs = np.zeros((size, g.size))
    colmap = np.full(2 * n, -1)
    colmap[g] = np.arange(g.size)
    rhs[pos[D.row[isg]], colmap[D.col[isg]]] = -D.data[isg]
    lower, upper = int(np.max(I - J)), int(np.max(J - I))
    try:
        if lower + upper <= 64:
            ab = np.zeros((lower + upper + 1, size))
            ab[upper + I - J, J] = V
            X = la.solve_banded((lower, upper), ab, rhs, overwrite_ab=True, overwrite_b=True, check_finite=False)
        else:  # a ring: the closing triads couple both ends
            K = sp.csc_matrix((V, (I, J)), shape=(size, size))
            X = spla.splu(K).solve(rhs)
    except (la.LinAlgError, RuntimeError) as exc:
        raise ValueError(_unpinned(g.size // 2)) from exc
    return X[pos[mm + s]]


def _unpinned(n_g: int) -> str:
    return (
        f"the {n_g} gripped/anchored node(s) do not pin the rod's shape: with them fixed "
        "the rod can still rotate or scale at no ASAP energy, so the Schur complement of "
        "eq. (9) is singular. Grip or anchor at least two nodes at distinct places "
        "(for example add an anchored node, or let the gripper hold two adjacent nodes)"
    )


def gripper_jacobian(beta: float, grip_length: float) -> np.ndarray:
    """Gripper Jacobian block J_gph of eq. (12), ``(4, 3)``.

    Maps the gripper velocity ``[v_x, v_y, omega]`` (its centre and the angle
    ``beta = atan2(g2 - g1)``) to the velocities of its two gripped nodes
    ``[g1x, g1y, g2x, g2y]``, where ``grip_length`` is ``|g2 - g1|``.
    """
    if not np.isfinite(beta):
        raise ValueError(f"the gripper angle beta must be finite, got {beta!r}")
    if not np.isfinite(grip_length) or grip_length <= 0:
        raise ValueError(f"the gripped length must be positive and finite, got {grip_length!r}")
    h = 0.5 * float(grip_length)
    sb, cb = np.sin(beta), np.cos(beta)
    return np.array(
        [
            [1.0, 0.0, h * sb],
            [0.0, 1.0, -h * cb],
            [1.0, 0.0, -h * sb],
            [0.0, 1.0, h * cb],
        ]
    )


def gripper_pose(g1, g2) -> np.ndarray:
    """Gripper configuration ``[x_g, y_g, beta_g]`` from its two gripped nodes (Sect. III-A).

    ``[(g1 + g2)/2, atan2(g2y - g1y, g2x - g1x)]``: the pose whose velocity
    eq. (12) maps to the nodes' velocities.
    """
    p = as_points(np.vstack([np.ravel(g1), np.ravel(g2)]), "gripped node positions", n=2)
    d = p[1] - p[0]
    if np.hypot(*d) == 0:
        raise ValueError("the two gripped nodes are at the same place: the gripper angle is undefined")
    return np.array([*(0.5 * (p[0] + p[1])), np.arctan2(d[1], d[0])])


def gripped_nodes_from_pose(pose, grip_length: float) -> np.ndarray:
    """Positions ``(2, 2)`` of a gripper's two nodes given its pose ``[x, y, beta]``.

    The inverse of :func:`gripper_pose` for a gripped length ``l_g``:
    ``g1,2 = (x, y) -/+ (l_g/2)(cos beta, sin beta)``; its derivative is eq. (12).
    """
    p = np.asarray(pose, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ValueError(f"a gripper pose must be a finite [x, y, beta], got {pose!r}")
    if not np.isfinite(grip_length) or grip_length <= 0:
        raise ValueError(f"the gripped length must be positive and finite, got {grip_length!r}")
    u = 0.5 * grip_length * np.array([np.cos(p[2]), np.sin(p[2])])
    return np.vstack([p[:2] - u, p[:2] + u])


def point_pose(q_i, q_j) -> np.ndarray:
    """Pose ``[x, y, beta]`` of the rod point between two adjacent nodes (Sect. V-B).

    The point is the midpoint of nodes i and j and ``beta`` is the angle of
    the line tangent to the rod there, ``atan2(q_j - q_i)``: the feature of the
    paper's experiments 1-3 ("the pose of the point is obtained using the
    position of its two closest nodes"). Same formula as :func:`gripper_pose`.
    """
    return gripper_pose(q_i, q_j)


def point_pose_jacobian(q_i, q_j) -> np.ndarray:
    """Jacobian ``(3, 4)`` of :func:`point_pose` with respect to ``[q_ix, q_iy, q_jx, q_jy]``.

    Composed with the servo Jacobian (9) and J_gp (12) it gives the
    pose-feature Jacobian that law (13) inverts in experiments 1-3.
    """
    p = as_points(np.vstack([np.ravel(q_i), np.ravel(q_j)]), "node positions", n=2)
    dx, dy = p[1] - p[0]
    d2 = dx * dx + dy * dy
    if d2 == 0:
        raise ValueError("the two nodes are at the same place: the tangent angle is undefined")
    return np.array(
        [
            [0.5, 0.0, 0.5, 0.0],
            [0.0, 0.5, 0.0, 0.5],
            [dy / d2, -dx / d2, -dy / d2, dx / d2],
        ]
    )


def wrap_angle(a):
    """Angle(s) wrapped to ``[-pi, pi)`` (for angular errors such as error_beta)."""
    return (np.asarray(a, dtype=float) + np.pi) % (2 * np.pi) - np.pi


def _fractional(at, n: int) -> tuple[np.ndarray, np.ndarray]:
    a = np.atleast_1d(np.asarray(at, dtype=float))
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"give the points' positions as a non-empty list of fractional node indices, got {at!r}")
    if not np.all(np.isfinite(a)):
        raise ValueError("a point position (fractional node index) is NaN or infinite")
    if a.min() < 0 or a.max() > n - 1:
        raise ValueError(f"a point position must lie on the rod, between node 0 and node {n - 1}; got {a.tolist()}")
    i = np.minimum(np.floor(a).astype(int), n - 2)
    return i, a - i


def rod_points(at, n: int) -> tuple[list[int], np.ndarray]:
    """Points along the rod between nodes: the nodes to sense and the weights that give the points.

    A point at the fractional node index ``a = i + t`` (0-based, 0 <= t < 1)
    lies on the segment from node i to node i+1, ``p = (1 - t) q_i + t q_{i+1}``:
    a marker measured through its two closest nodes (Sect. V-B), anywhere along
    the rod, not only at a node. Returns ``(servoed, weights)``: the sorted
    nodes involved (one node for an integral ``a``) and the ``(len(at),
    len(servoed))`` matrix W with ``points = W @ q[servoed]``, for
    ``ShapeController(..., servoed=servoed, weights=W)``: the error (10)
    becomes ``W q_s - p_d`` and the Jacobian (9) ``(W kron I_2) J_sg``.
    """
    if int(n) < 2:
        raise ValueError(f"a rod has at least 2 nodes, got n = {n!r}")
    i, t = _fractional(at, int(n))
    terms = [[(int(k), 1.0 - tk), (int(k) + 1, tk)] for k, tk in zip(i, t)]
    terms = [[(node, w) for node, w in pt if w > 0] for pt in terms]
    nodes = sorted({node for pt in terms for node, _ in pt})
    col = {k: c for c, k in enumerate(nodes)}
    W = np.zeros((len(terms), len(nodes)))
    for r, pt in enumerate(terms):
        for node, w in pt:
            W[r, col[node]] += w
    return nodes, W


def points_at(shape, at) -> np.ndarray:
    """Positions ``(len(at), 2)`` of the rod points at fractional node indices ``at``
    (linear between the two closest nodes, as :func:`rod_points`); integral indices give the nodes."""
    q = as_points(shape, "shape", min_nodes=2)
    i, t = _fractional(at, len(q))
    return (1.0 - t)[:, None] * q[i] + t[:, None] * q[i + 1]
