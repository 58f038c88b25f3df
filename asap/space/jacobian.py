r"""Jacobians of the 3-D ASAP model: the 3-D counterparts of eqs. (9) and (12).

The servo Jacobian is eq. (9) with the constant matrix A3 of
:mod:`asap.space.model`, three coordinates per node,

.. math::

    \dot q_s = J_{sg} \dot q_g, \qquad
    J_{sg} = -(A_{ss} - A_{sf} A_{ff}^{-1} A_{fs})^{-1} (A_{sg} - A_{sf} A_{ff}^{-1} A_{fg}),

computed as the servoed rows of the equilibrium map
``q_u = -A_uu^{-1} A_ug q_g`` (u = servoed and free nodes) with a sparse LU.
:func:`asap.schur_servo_jacobian` is not reused: it reads two coordinates per
node. Laws (11) and (13) apply unchanged, with ``J_sg`` and with
``J_sp = J_sg J_gp``.

A pose gripper holds two adjacent nodes ``g_1, g_2``; as in eq. (12) its
position is their midpoint ``c = (g_1 + g_2) / 2``, and its velocity is the twist
``(v, omega)`` (m/s, rad/s; ``omega`` the angular velocity in the world frame),
so ``dg_k/dt = v + omega x (g_k - c)``. Its rotation about the line through the
two nodes moves neither of them: that column of the block is zero.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike, NDArray

from .._checks import as_nodes, as_real_array, disjoint
from .model import ASAPModel3D, _as_points3, _similarity_basis, _skew_many

__all__ = [
    "MAX_CONDITION_3D",
    "gripper_jacobian_3d",
    "gripper_poses_jacobian_3d",
    "servo_jacobian_3d",
]

#: Largest condition number (1-norm estimate) of A_uu that :func:`servo_jacobian_3d`
#: accepts; beyond it the gripped nodes are taken not to pin the shape.
MAX_CONDITION_3D = 1e12


def _dofs3(nodes: Sequence[int]) -> np.ndarray:
    idx = np.asarray(list(nodes), dtype=int)
    return (3 * idx[:, None] + np.arange(3)).ravel()


def _unpinned(n_g: int, why: str) -> str:
    return (
        f"the {n_g} gripped/anchored node(s) do not pin the rod's shape in space, so the "
        f"Schur complement of eq. (9) is singular: {why}"
    )


_HINGE = (
    "the rod can still fold at no energy, rotating its nodes beyond a segment about the "
    "segment's line. The chained triads carry no stiffness against this folding wherever "
    "a triad is not straight, so a curved rest shape in space is not pinned by a few "
    "grippers (see asap.space.model), while a straight one is. ASAPModel3D(rest, "
    "twist=beta) with beta > 0 adds a term that couples consecutive triads and pins it"
)


def _inverse_norm_estimate(inv: spla.LinearOperator) -> float:
    """``||A_uu^-1||_1`` estimated by ``scipy.sparse.linalg.onenormest``, deterministically.

    The estimator draws random sign vectors from NumPy's global generator: it is run
    here from a fixed seed, and the caller's global state is put back, so the same rod
    always gets the same estimate and a caller's seeded draws are not disturbed."""
    state = np.random.get_state()  # noqa: NPY002 (onenormest draws from the legacy generator)
    try:
        np.random.seed(0)  # noqa: NPY002
        return float(spla.onenormest(inv))
    finally:
        np.random.set_state(state)  # noqa: NPY002


def servo_jacobian_3d(
    model: ASAPModel3D, gripped: Sequence[int], servoed: Sequence[int]
) -> NDArray[np.float64]:
    """The constant servo Jacobian of a rod in space: the 3-D counterpart of eq. (9).

    ``dq_s/dt = J_sg dq_g/dt`` with three coordinates per node (x, y, z of each
    node, in the order the nodes are listed). Used in law (11) as
    ``v_g = -k_g J_sg^+ e_s``. Through a sparse LU of ``A_uu`` and a condition
    estimate, so for short and moderate rods: the condition number of A3 of a
    straight rod grows as n^4 (as the planar A's), and beyond
    ``MAX_CONDITION_3D`` the rod is refused as unpinned.

    Parameters
    ----------
    model : ASAPModel3D
        The offline model of the rod.
    gripped : sequence of int
        Gripped and anchored nodes (columns: x, y, z of each, in this order).
    servoed : sequence of int
        Servoed nodes (rows, in this order); every node not listed is free.

    Returns
    -------
    numpy.ndarray
        Dense ``(3 n_s, 3 n_g)`` Jacobian.

    Raises
    ------
    ValueError
        If ``model`` is not an ASAPModel3D, node lists are invalid or overlap,
        or the gripped nodes do not pin the shape: too few of them to fix the
        rod's similarities, or a curved rest shape whose chord-folding motions
        they leave free (:mod:`asap.space.model`).
    """
    if not isinstance(model, ASAPModel3D):
        raise ValueError(
            f"servo_jacobian_3d takes an asap.space.ASAPModel3D, got {type(model).__name__} "
            "(for a planar rod use asap.servo_jacobian with an asap.ASAPModel)"
        )
    n = model.n
    gn = as_nodes(gripped, "gripped", n)
    sn = as_nodes(servoed, "servoed", n)
    disjoint(servoed=sn, gripped=gn)
    taken = np.zeros(n, dtype=bool)
    taken[gn + sn] = True
    g, s = _dofs3(gn), _dofs3(sn)
    u = np.concatenate([s, _dofs3(np.flatnonzero(~taken))])
    # the similarities first: a clear message when there are too few grips
    c = model.rest - model.rest.mean(axis=0)
    N = _similarity_basis(c / float(np.abs(c).max()))
    if np.linalg.matrix_rank(N[g], tol=1e-9) < np.linalg.matrix_rank(N, tol=1e-9):
        raise ValueError(
            _unpinned(
                len(gn),
                "with them fixed the rod can still rotate or scale at no energy; grip or "
                "anchor at least two nodes at distinct places (three off one line for a "
                "curved rod)",
            )
        )
    A = model.A.tocsr()
    Auu = A[u][:, u].tocsc()
    Aug = A[u][:, g].toarray()
    try:
        lu = spla.splu(Auu)
    except RuntimeError as exc:  # exactly singular
        raise ValueError(_unpinned(len(gn), _HINGE)) from exc
    inv = spla.LinearOperator(Auu.shape, matvec=lu.solve, rmatvec=lu.solve, dtype=float)
    cond = spla.norm(Auu, 1) * _inverse_norm_estimate(inv)
    if not np.isfinite(cond) or cond > MAX_CONDITION_3D:
        raise ValueError(
            _unpinned(len(gn), _HINGE)
            + f" (condition number of A_uu about {cond:.2g}; a very long straight rod also "
            "reaches this bound)"
        )
    X = -lu.solve(Aug)
    return X[: s.size]


def gripper_jacobian_3d(g1: ArrayLike, g2: ArrayLike) -> NDArray[np.float64]:
    """The 3-D counterpart of the gripper Jacobian block J_gph of eq. (12), ``(6, 6)``.

    Maps the gripper twist ``[v, omega]`` (velocity of the midpoint
    ``c = (g1 + g2)/2`` [m/s] and angular velocity [rad/s], world frame) to the
    velocities ``[dg1, dg2]`` of its two nodes: ``dg_k = v + omega x (g_k - c)``.
    In the plane (``z = 0``, ``omega = (0, 0, omega_z)``) its x, y rows and the
    columns ``v_x, v_y, omega_z`` are eq. (12) with ``beta = atan2(g2 - g1)``.

    Parameters
    ----------
    g1, g2 : array_like
        Positions ``[x, y, z]`` of the gripper's two nodes [m].

    Returns
    -------
    numpy.ndarray
        ``(6, 6)`` block; its columns for ``omega`` along ``g2 - g1`` give zero.

    Raises
    ------
    ValueError
        If a position is not a finite 3-vector or the two nodes coincide.
    """
    p = np.vstack(
        [
            _as_points3(g1, "g1 (the gripper's first node)", n=1),
            _as_points3(g2, "g2 (its second node)", n=1),
        ]
    )
    return _gripper_block(p)


def _gripper_block(p: np.ndarray) -> np.ndarray:
    d = p[1] - p[0]
    if not np.linalg.norm(d) > 0:
        raise ValueError("the two gripped nodes are at the same place: the gripper has no axis")
    r = _skew_many(np.stack([-0.5 * d, 0.5 * d]))  # [g_k - c]_x
    I = np.eye(3)
    return np.block([[I, -r[0]], [I, -r[1]]])


def gripper_poses_jacobian_3d(grip_nodes: ArrayLike) -> NDArray[np.float64]:
    """The block-diagonal J_gp of eq. (12) for several pose grippers in space.

    Used in law (13) as ``v_p = -k_p (J_sg J_gp)^+ e_s``.

    Parameters
    ----------
    grip_nodes : array_like
        ``(n_e, 2, 3)`` positions of each gripper's two nodes [m].

    Returns
    -------
    numpy.ndarray
        ``(6 n_e, 6 n_e)``: the stacked twists ``[v, omega]`` of the grippers to the
        velocities of their node pairs ``[g1, g2]``, gripper by gripper.
    """
    raw = as_real_array(grip_nodes, "grip_nodes (two nodes per gripper)", "3D points")
    if raw.ndim != 3 or raw.shape[1:] != (2, 3) or raw.shape[0] == 0:
        raise ValueError(
            f"grip_nodes must have shape (n_e, 2, 3), two nodes [x, y, z] per gripper; got "
            f"{np.shape(grip_nodes)}"
        )
    p = _as_points3(raw.reshape(-1, 3), "grip_nodes (two nodes per gripper)")
    pairs = p.reshape(-1, 2, 3)
    ne = len(pairs)
    J = np.zeros((6 * ne, 6 * ne))
    for h in range(ne):
        J[6 * h : 6 * h + 6, 6 * h : 6 * h + 6] = _gripper_block(pairs[h])
    return J
