"""Shared fixtures, reference computations and hypothesis strategies.

Rest shapes drawn here are the four families the model must handle: straight
rods, circular arcs of various curvature, random polylines (random turning
angles and segment lengths bounded away from zero) and closed rings (noisy
circles). The number of nodes stays between 3 and 30 so that the gap between
the four zero eigenvalues of A and the rest of its spectrum is measurable.

The hypothesis profile is deterministic (``derandomize=True``) so the suite
gives the same verdict on every run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

settings.register_profile(
    "asap",
    derandomize=True,
    database=None,  # no stored examples: every run tests the same cases
    max_examples=20,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.load_profile("asap")


# --------------------------------------------------------------------------
# rest shapes
# --------------------------------------------------------------------------


@dataclass(frozen=True)
class Rest:
    """A rest shape ``c`` (n, 2), whether it is a closed ring, and its family."""

    c: np.ndarray
    closed: bool
    kind: str

    @property
    def n(self) -> int:
        return len(self.c)

    def __repr__(self) -> str:  # short, so hypothesis failure reports stay readable
        return f"Rest(kind={self.kind!r}, n={self.n}, closed={self.closed}, c={np.round(self.c, 4).tolist()})"


def straight_points(n: int, length: float, angle: float, origin) -> np.ndarray:
    t = np.linspace(0.0, length, n)
    return np.asarray(origin, float) + t[:, None] * np.array([np.cos(angle), np.sin(angle)])


def arc_points(n: int, length: float, sweep: float, angle: float, origin) -> np.ndarray:
    """n nodes equally spaced along a circular arc of the given length and swept angle."""
    radius = length / sweep
    phi = np.linspace(0.0, sweep, n)
    local = radius * np.stack([np.sin(phi), 1.0 - np.cos(phi)], axis=1)
    R = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return np.asarray(origin, float) + local @ R.T


def polyline_points(turns, lengths, angle: float, origin) -> np.ndarray:
    """Polyline with the given segment lengths and turning angles between segments."""
    heading = angle + np.concatenate([[0.0], np.cumsum(turns)])
    seg = np.asarray(lengths)[:, None] * np.stack([np.cos(heading), np.sin(heading)], axis=1)
    return np.asarray(origin, float) + np.vstack([[0.0, 0.0], np.cumsum(seg, axis=0)])


def ring_points(n: int, radius: float, noise: float, seed: int, centre) -> np.ndarray:
    """A circle sampled at n nodes, perturbed radially and tangentially by ``noise`` (relative)."""
    rng = np.random.default_rng(seed)
    step = 2 * np.pi / n
    phi = np.arange(n) * step + rng.uniform(-noise, noise, n) * step
    r = radius * (1.0 + rng.uniform(-noise, noise, n) * step)
    return np.asarray(centre, float) + r[:, None] * np.stack([np.cos(phi), np.sin(phi)], axis=1)


_coord = st.floats(-5.0, 5.0, allow_nan=False)
_origin = st.tuples(_coord, _coord)
_angle = st.floats(-np.pi, np.pi, allow_nan=False)


def straight_rests(min_n: int = 3, max_n: int = 30):
    return st.builds(
        lambda n, L, a, o: Rest(straight_points(n, L, a, o), False, "straight"),
        st.integers(min_n, max_n),
        st.floats(0.1, 10.0),
        _angle,
        _origin,
    )


def arc_rests(min_n: int = 3, max_n: int = 30):
    # sweeps from almost straight to almost a full circle, both bending directions
    sweep = st.floats(0.05, 1.8 * np.pi) | st.floats(-1.8 * np.pi, -0.05)
    return st.builds(
        lambda n, L, s, a, o: Rest(arc_points(n, L, s, a, o), False, "arc"),
        st.integers(min_n, max_n),
        st.floats(0.1, 10.0),
        sweep,
        _angle,
        _origin,
    )


@st.composite
def polyline_rests(draw, min_n: int = 3, max_n: int = 30):
    n = draw(st.integers(min_n, max_n))
    turns = draw(st.lists(st.floats(-2.5, 2.5), min_size=n - 2, max_size=n - 2))
    lengths = draw(st.lists(st.floats(0.2, 2.0), min_size=n - 1, max_size=n - 1))
    c = polyline_points(turns, lengths, draw(_angle), draw(_origin))
    return Rest(c, False, "polyline")


def ring_rests(min_n: int = 5, max_n: int = 30):
    return st.builds(
        lambda n, r, noise, seed, o: Rest(ring_points(n, r, noise, seed, o), True, "ring"),
        st.integers(min_n, max_n),
        st.floats(0.2, 5.0),
        st.floats(0.0, 0.3),
        st.integers(0, 2**31 - 1),
        _origin,
    )


def open_rests(min_n: int = 3, max_n: int = 30):
    return straight_rests(min_n, max_n) | arc_rests(min_n, max_n) | polyline_rests(min_n, max_n)


def rests(min_n: int = 3, max_n: int = 30):
    """Any of the four families (rings have at least max(min_n, 5) nodes)."""
    return open_rests(min_n, max_n) | ring_rests(max(min_n, 5), max_n)


seeds = st.integers(0, 2**31 - 1)


# --------------------------------------------------------------------------
# independent reference computations (not using the package)
# --------------------------------------------------------------------------


def ref_triads(n: int, closed: bool) -> list[tuple[int, int, int]]:
    m = n if closed else n - 2
    return [(k, (k + 1) % n, (k + 2) % n) for k in range(m)]


def ref_asap_matrix(c: np.ndarray, closed: bool = False) -> np.ndarray:
    """Eq. (3) written literally with dense Kronecker products (small n only)."""
    n = len(c)
    S = np.array([[0.0, -1.0], [1.0, 0.0]])  # the paper's S = [(0, 1)^T, (-1, 0)^T]
    T = np.kron(np.eye(n), S)
    cv = c.ravel()
    A = np.zeros((2 * n, 2 * n))
    for tri in ref_triads(n, closed):
        Lg = np.zeros((n, n))
        for i in tri:
            for j in tri:
                Lg[i, j] = 2.0 / 3.0 if i == j else -1.0 / 3.0
        L = np.kron(Lg, np.eye(2))
        A += L @ (np.outer(cv, cv) + T @ np.outer(cv, cv) @ T.T) @ L / (cv @ L @ cv) - L
    return A


def ref_energies(q: np.ndarray, c: np.ndarray, closed: bool = False):
    """ASAP and ARAP energies of eq. (1), fitted per triad by generic linear algebra.

    H_k: a least-squares fit of the 4 parameters (a, b, t_x, t_y) of a
    similarity with ``numpy.linalg.lstsq``. R_k: the Kabsch/Procrustes
    rotation from the SVD of the centred cross-covariance.
    Returns ``(E_asap, E_arap, scales)``.
    """
    Ea = Er = 0.0
    scales = []
    for tri in ref_triads(len(c), closed):
        P, Q = c[list(tri)], q[list(tri)]
        # similarity x -> [[a, -b], [b, a]] x + t, unknowns (a, b, tx, ty)
        M = np.zeros((6, 4))
        M[0::2] = np.column_stack([P[:, 0], -P[:, 1], np.ones(3), np.zeros(3)])
        M[1::2] = np.column_stack([P[:, 1], P[:, 0], np.zeros(3), np.ones(3)])
        sol, *_ = np.linalg.lstsq(M, Q.ravel(), rcond=None)
        Ea += 0.5 * float(np.sum((M @ sol - Q.ravel()) ** 2))
        scales.append(float(np.hypot(sol[0], sol[1])))
        Pc, Qc = P - P.mean(0), Q - Q.mean(0)
        U, _, Vt = np.linalg.svd(Qc.T @ Pc)
        d = np.sign(np.linalg.det(U @ Vt)) or 1.0
        R = U @ np.diag([1.0, d]) @ Vt
        Er += 0.5 * float(np.sum((Qc - Pc @ R.T) ** 2))
    return Ea, Er, np.array(scales)


def ref_similarity_map(c: np.ndarray, i: int, j: int) -> np.ndarray:
    """Closed-form J for two gripped nodes i, j (eq. (9) when the equilibrium is a similarity).

    With two nodes held, the zero-energy shape is the similarity of the rest
    shape sending c_i, c_j to the gripped positions; in complex numbers
    ``z_k = (1 - w_k) g_i + w_k g_j`` with ``w_k = (c_k - c_i)/(c_j - c_i)``.
    Returns the (2n, 4) map from [g_ix, g_iy, g_jx, g_jy] to all node coordinates.
    """
    z = c[:, 0] + 1j * c[:, 1]
    w = (z - z[i]) / (z[j] - z[i])

    def cmat(u):
        return np.array([[u.real, -u.imag], [u.imag, u.real]])

    J = np.zeros((2 * len(c), 4))
    for k in range(len(c)):
        J[2 * k : 2 * k + 2, 0:2] = cmat(1.0 - w[k])
        J[2 * k : 2 * k + 2, 2:4] = cmat(w[k])
    return J


def rot(theta: float) -> np.ndarray:
    return np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])


def dofs(nodes) -> np.ndarray:
    nodes = np.asarray(list(nodes), dtype=int)
    return np.stack([2 * nodes, 2 * nodes + 1], axis=1).ravel()


def central_difference(f, x: np.ndarray, h: float) -> np.ndarray:
    """Jacobian of f at x by central differences, one column per coordinate of x."""
    x = np.asarray(x, dtype=float)
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e.flat[j] = h
        cols.append((np.ravel(f(x + e)) - np.ravel(f(x - e))) / (2 * h))
    return np.column_stack(cols)


@pytest.fixture
def rng():
    return np.random.default_rng(20240521)


def minimised_equilibrium(
    c: np.ndarray, held, positions, closed: bool = False, x0=None
) -> np.ndarray:
    """Quasi-static shape with nodes ``held`` at ``positions``, by minimising eq. (1).

    Computed without A: ``scipy.optimize.minimize`` (BFGS) of ``asap_energy``
    over the coordinates of every other node, with ``asap_gradient`` as the
    gradient, starting from the rest shape (or ``x0``). Returns ``(n, 2)``.
    """
    from scipy.optimize import minimize

    import asap

    n = len(c)
    held = list(held)
    free = np.setdiff1d(np.arange(n), held)
    q = (np.array(c, dtype=float) if x0 is None else np.array(x0, dtype=float)).copy()
    q[held] = np.asarray(positions, dtype=float).reshape(-1, 2)
    fd = dofs(free)

    def full(u):
        x = q.copy().ravel()
        x[fd] = u
        return x.reshape(-1, 2)

    def fun(u):
        x = full(u)
        return asap.asap_energy(x, c, closed), asap.asap_gradient(x, c, closed).ravel()[fd]

    u0 = q.ravel()[fd]
    g0 = np.abs(fun(u0)[1]).max()
    res = minimize(fun, u0, jac=True, method="BFGS", options={"gtol": 1e-14, "maxiter": 20000})
    # BFGS stops on "precision loss" once the energy decrease drops below rounding
    # (a gradient ~ sqrt(eps) of its initial size); that is the accuracy we rely on
    assert np.abs(fun(res.x)[1]).max() <= 1e-7 * max(g0, 1e-300), res.message
    return full(res.x)
