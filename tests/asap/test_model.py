"""The ASAP model: eqs. (1)-(3) and (14) against independent computations."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import given
from hypothesis import strategies as st

import asap
from tests.conftest import (
    Rest,
    central_difference,
    polyline_points,
    ref_asap_matrix,
    ref_energies,
    ref_triads,
    rests,
    ring_points,
    rot,
    seeds,
)

# --------------------------------------------------------------------------
# rest shapes, triads, lengths
# --------------------------------------------------------------------------


@given(
    n=st.integers(3, 50),
    length=st.floats(0.01, 100.0),
    angle=st.floats(-np.pi, np.pi),
    ox=st.floats(-10, 10),
    oy=st.floats(-10, 10),
)
def test_straight_rod_is_uniform_and_oriented(n, length, angle, ox, oy):
    c = asap.straight_rod(n, length, angle=angle, origin=(ox, oy))
    assert c.shape == (n, 2)
    np.testing.assert_allclose(c[0], [ox, oy], atol=1e-12)
    u = np.array([np.cos(angle), np.sin(angle)])
    expected = np.array([ox, oy]) + np.outer(np.arange(n) * length / (n - 1), u)
    np.testing.assert_allclose(c, expected, atol=1e-10 * max(1.0, length))
    np.testing.assert_allclose(asap.rod_length(c), length, rtol=1e-12)


def test_straight_rod_defaults():
    np.testing.assert_allclose(asap.straight_rod(3, 2.0), [[0, 0], [1, 0], [2, 0]])


@pytest.mark.parametrize("n", [3, 4, 7, 20])
@pytest.mark.parametrize("closed", [False, True])
def test_triads_are_chained_mod_n(n, closed):
    t = asap.triads(n, closed)
    assert t.shape == (n if closed else n - 2, 3)
    assert [tuple(map(int, row)) for row in t] == ref_triads(n, closed)


def test_rod_length_closed_forms():
    # regular polygon inscribed in a circle of radius r: perimeter 2 n r sin(pi / n)
    n, r = 12, 1.7
    phi = 2 * np.pi * np.arange(n) / n
    ring = r * np.stack([np.cos(phi), np.sin(phi)], 1)
    assert asap.rod_length(ring, closed=True) == pytest.approx(
        2 * n * r * np.sin(np.pi / n), rel=1e-12
    )
    assert asap.rod_length(ring) == pytest.approx(2 * (n - 1) * r * np.sin(np.pi / n), rel=1e-12)
    # 3-4-5 polyline; flat stacking accepted
    assert asap.rod_length(np.array([0, 0, 3, 0, 3, 4.0])) == pytest.approx(7.0)
    assert asap.rod_length([[0, 0], [3, 0], [3, 4.0]], closed=True) == pytest.approx(12.0)


# --------------------------------------------------------------------------
# the matrix A of eq. (3)
# --------------------------------------------------------------------------


@given(r=rests(3, 12))
def test_asap_matrix_matches_literal_eq3(r: Rest):
    A = asap.asap_matrix(r.c, closed=r.closed)
    assert sp.issparse(A) and A.shape == (2 * r.n, 2 * r.n)
    np.testing.assert_allclose(A.toarray(), ref_asap_matrix(r.c, r.closed), atol=1e-10)
    model = asap.ASAPModel(r.c, closed=r.closed)
    np.testing.assert_array_equal(model.rest, r.c)
    assert (model.A != A).nnz == 0 and model.n == r.n and model.closed == r.closed


def test_asap_matrix_is_sparse_banded():
    c = asap.straight_rod(200, 1.0)
    A = asap.asap_matrix(c)
    # each node couples only with nodes at distance <= 2: at most 5 * 2 x 2 = 20 entries a row
    assert A.nnz <= 20 * 200
    rows, cols = A.nonzero()
    assert np.max(np.abs(rows // 2 - cols // 2)) == 2


@given(r=rests())
def test_A_symmetric_negative_semidefinite(r: Rest):
    A = asap.asap_matrix(r.c, closed=r.closed).toarray()
    np.testing.assert_allclose(A, A.T, atol=1e-13 * np.abs(A).max())
    w = np.linalg.eigvalsh(A)
    assert w.max() <= 1e-12 * np.abs(w).max()


@given(r=rests())
def test_null_space_is_exactly_the_four_similarities(r: Rest):
    A = asap.asap_matrix(r.c, closed=r.closed)
    N = asap.null_space_basis(r.c, closed=r.closed)
    assert N.shape == (2 * r.n, 4)
    # columns are [t_x, t_y, c, T c] built here from their definition
    T = np.kron(np.eye(r.n), np.array([[0.0, -1.0], [1.0, 0.0]]))
    np.testing.assert_allclose(N[:, 0], np.tile([1.0, 0.0], r.n))
    np.testing.assert_allclose(N[:, 1], np.tile([0.0, 1.0], r.n))
    np.testing.assert_allclose(N[:, 2], r.c.ravel())
    np.testing.assert_allclose(N[:, 3], T @ r.c.ravel())
    assert np.linalg.matrix_rank(N) == 4
    scale = np.abs(A).max() * np.abs(N).max()
    assert np.abs(A @ N).max() <= 1e-12 * scale
    # exactly four zero eigenvalues and a clear gap to the fifth
    w = np.sort(np.abs(np.linalg.eigvalsh(A.toarray())))
    assert w[3] <= 1e-12 * w[-1]
    assert w[4] >= 1e-7 * w[-1]
    assert w[4] >= 1e4 * max(w[3], 1e-300)


@given(r=rests())
def test_factor_reproduces_A(r: Rest):
    D = asap.asap_factor(r.c, closed=r.closed)
    m = r.n if r.closed else r.n - 2
    assert sp.issparse(D) and D.shape == (2 * m, 2 * r.n)
    A = asap.asap_matrix(r.c, closed=r.closed)
    np.testing.assert_allclose((-(D.T @ D)).toarray(), A.toarray(), atol=1e-12)
    model = asap.ASAPModel(r.c, closed=r.closed)
    np.testing.assert_allclose((-(model.D.T @ model.D)).toarray(), A.toarray(), atol=1e-12)


@pytest.mark.parametrize("fold", [np.pi, np.pi - 1e-4, 3.0])
def test_factor_of_folded_triads(fold):
    # hairpin turns: the end nodes of a triad (nearly) coincide at rest, g ~ 0 in the factor
    c = polyline_points(
        [0.3, fold, -0.2, -fold, 0.1], [1.0, 1.0, 1.0, 1.0, 1.0, 1.0], 0.4, (1.0, -2.0)
    )
    A = asap.asap_matrix(c)
    D = asap.asap_factor(c)
    np.testing.assert_allclose((-(D.T @ D)).toarray(), A.toarray(), atol=1e-12)
    np.testing.assert_allclose(A.toarray(), ref_asap_matrix(c), atol=1e-10)


# --------------------------------------------------------------------------
# energies and gradients (eqs. 1, 2, 4, 14)
# --------------------------------------------------------------------------


def _random_shape(r: Rest, seed: int, amplitude: float = 0.3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    size = np.abs(r.c - r.c.mean(0)).max() + 1.0
    return r.c + amplitude * size * rng.standard_normal(r.c.shape)


@given(r=rests(), seed=seeds)
def test_energy_is_quadratic_form_of_A(r: Rest, seed):
    q = _random_shape(r, seed, amplitude=1.0)
    A = asap.asap_matrix(r.c, closed=r.closed)
    qv = q.ravel()
    E = asap.asap_energy(q, r.c, closed=r.closed)
    assert E == pytest.approx(-0.5 * qv @ (A @ qv), rel=1e-9, abs=1e-12)
    # and equals eq. (1) with a generic least-squares similarity fit per triad
    Ea, _, _ = ref_energies(q, r.c, r.closed)
    assert E == pytest.approx(Ea, rel=1e-9, abs=1e-12)
    # flat stacking gives the same energy
    assert asap.asap_energy(qv, r.c, closed=r.closed) == pytest.approx(E, rel=1e-14, abs=1e-15)


@given(r=rests(), seed=seeds)
def test_gradient_is_minus_A_q(r: Rest, seed):
    q = _random_shape(r, seed, amplitude=1.0)
    A = asap.asap_matrix(r.c, closed=r.closed)
    g = asap.asap_gradient(q, r.c, closed=r.closed)
    assert g.shape == (r.n, 2)
    np.testing.assert_allclose(g.ravel(), -(A @ q.ravel()), atol=1e-10 * (1 + np.abs(q).max()))


@given(r=rests(3, 15), seed=seeds)
def test_gradients_match_finite_differences(r: Rest, seed):
    q = _random_shape(r, seed)
    h = 1e-6 * (1.0 + np.abs(q).max())
    for energy, gradient in [
        (asap.asap_energy, asap.asap_gradient),
        (asap.arap_energy, asap.arap_gradient),
    ]:
        fd = central_difference(
            lambda x: energy(x.reshape(-1, 2), r.c, closed=r.closed), q.ravel(), h
        )
        g = gradient(q, r.c, closed=r.closed).ravel()
        np.testing.assert_allclose(g, fd.ravel(), atol=1e-5 * (1.0 + np.abs(g).max()))


@given(r=rests(), seed=seeds, amplitude=st.floats(0.0, 2.0))
def test_arap_energy_bounds_asap_energy(r: Rest, seed, amplitude):
    q = _random_shape(r, seed, amplitude)
    Ea = asap.asap_energy(q, r.c, closed=r.closed)
    Er = asap.arap_energy(q, r.c, closed=r.closed)
    assert Er >= Ea - 1e-12 * (1 + Ea)
    assert Ea >= 0.0
    _, Er_ref, _ = ref_energies(q, r.c, r.closed)
    assert Er == pytest.approx(Er_ref, rel=1e-9, abs=1e-12)


@given(
    r=rests(),
    theta=st.floats(-np.pi, np.pi),
    tx=st.floats(-5, 5),
    ty=st.floats(-5, 5),
    lam=st.floats(0.1, 10),
)
def test_triad_scales_of_similarities(r: Rest, theta, tx, ty, lam):
    m = r.n if r.closed else r.n - 2
    rigid = r.c @ rot(theta).T + [tx, ty]
    s = asap.triad_scales(rigid, r.c, closed=r.closed)
    assert s.shape == (m,)
    np.testing.assert_allclose(s, 1.0, atol=1e-9)
    size = 1 + np.abs(r.c).max()
    assert asap.asap_energy(rigid, r.c, r.closed) <= 1e-18 * size**2 * m + 1e-20
    assert asap.arap_energy(rigid, r.c, r.closed) <= 1e-18 * size**2 * m + 1e-20
    # uniform scaling by lambda (about any point, composed with a rigid motion)
    scaled = lam * r.c @ rot(theta).T + [tx, ty]
    np.testing.assert_allclose(asap.triad_scales(scaled, r.c, closed=r.closed), lam, rtol=1e-9)
    # zero ASAP energy, and ARAP pays (1 - lambda)^2 per unit of |L_k c|^2
    assert asap.asap_energy(scaled, r.c, r.closed) <= 1e-16 * (lam * size) ** 2 * m
    cb = np.array([r.c[list(t)] - r.c[list(t)].mean(0) for t in ref_triads(r.n, r.closed)])
    expected = 0.5 * (1 - lam) ** 2 * np.sum(cb**2)
    assert asap.arap_energy(scaled, r.c, r.closed) == pytest.approx(expected, rel=1e-9, abs=1e-14)


@given(r=rests(), seed=seeds, amplitude=st.floats(0.0, 1.0))
def test_H_equals_s_R_through_energies(r: Rest, seed, amplitude):
    """Eq. (14), H_k = s_k R_k: the per-triad energies then differ by exactly
    1/2 (1 - s_k)^2 |L_k c|^2, so ARAP = ASAP wherever every s_k = 1."""
    q = _random_shape(r, seed, amplitude)
    s = asap.triad_scales(q, r.c, closed=r.closed)
    _, _, s_ref = ref_energies(q, r.c, r.closed)
    np.testing.assert_allclose(s, s_ref, rtol=1e-9, atol=1e-12)
    cb2 = np.array(
        [np.sum((r.c[list(t)] - r.c[list(t)].mean(0)) ** 2) for t in ref_triads(r.n, r.closed)]
    )
    gap = asap.arap_energy(q, r.c, r.closed) - asap.asap_energy(q, r.c, r.closed)
    assert gap == pytest.approx(0.5 * np.sum((1 - s) ** 2 * cb2), rel=1e-7, abs=1e-11)


@given(seed=seeds, amplitude=st.floats(0.05, 1.0))
def test_arap_equals_asap_when_every_scale_is_one(seed, amplitude):
    """A non-similar deformation with s_k = 1 in every triad has equal, non-zero energies."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 9))
    c = polyline_points(rng.uniform(-1, 1, n - 2), rng.uniform(0.5, 1.5, n - 1), 0.0, (0.0, 0.0))
    # the deformations d with sum_i cb_i . d_i = 0 and sum_i cb_i x d_i = 0 in every triad
    # keep H_k = I: they form the null space of this linear map
    rows = []
    for t in ref_triads(n, False):
        cb = c[list(t)] - c[list(t)].mean(0)
        dot, cross = np.zeros(2 * n), np.zeros(2 * n)
        for a, i in enumerate(t):
            dot[2 * i : 2 * i + 2] = cb[a]
            cross[2 * i : 2 * i + 2] = [-cb[a, 1], cb[a, 0]]
        rows += [dot, cross]
    _, sv, Vt = np.linalg.svd(np.array(rows))
    basis = Vt[int(np.sum(sv > 1e-10)) :]
    d = (rng.standard_normal(len(basis)) @ basis).reshape(n, 2)
    d -= d.mean(0)  # drop the translation part
    d *= amplitude / np.abs(d).max()
    q = c + d
    np.testing.assert_allclose(asap.triad_scales(q, c), 1.0, atol=1e-9)
    Ea, Er = asap.asap_energy(q, c), asap.arap_energy(q, c)
    assert Ea > 1e-6 * amplitude**2
    assert Er == pytest.approx(Ea, rel=1e-9)


def test_bent_isosceles_triad_scale_is_cos_theta():
    # Fig. 2 / eq. (15): a straight triad bent symmetrically by theta at the centre node keeps s = cos(theta)
    c = np.array([[-1.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    for theta in np.linspace(-1.5, 1.5, 13):
        q = np.array(
            [[-np.cos(theta), -np.sin(theta)], [0.0, 0.0], [np.cos(theta), -np.sin(theta)]]
        )
        assert asap.triad_scales(q, c)[0] == pytest.approx(np.cos(theta), abs=1e-12)


def test_ring_energy_counts_closing_triads():
    c = ring_points(8, 1.0, 0.0, 0, (0.0, 0.0))
    q = c.copy()
    q[0] *= 1.2  # push node 0 outwards: it belongs to triads 6, 7 and 0 of the ring
    open_E = asap.asap_energy(q, c, closed=False)
    ring_E = asap.asap_energy(q, c, closed=True)
    Ea_ref, _, _ = ref_energies(q, c, True)
    assert ring_E == pytest.approx(Ea_ref, rel=1e-10)
    assert ring_E > open_E > 0


# --------------------------------------------------------------------------
# the ARAP Hessian (the shape-dependent counterpart of -A, Sect. IV)
# --------------------------------------------------------------------------


@given(r=rests(3, 15), seed=seeds)
def test_arap_hessian_matches_differences_of_the_gradient(r: Rest, seed):
    q = _random_shape(r, seed)
    H = asap.arap_hessian(q, r.c, closed=r.closed)
    assert sp.issparse(H) and H.shape == (2 * r.n, 2 * r.n)
    Hd = H.toarray()
    np.testing.assert_allclose(Hd, Hd.T, atol=1e-12)
    h = 1e-6 * (1.0 + np.abs(q).max())
    fd = central_difference(
        lambda x: asap.arap_gradient(x.reshape(-1, 2), r.c, closed=r.closed), q.ravel(), h
    )
    np.testing.assert_allclose(Hd, fd, atol=1e-5 * (1 + np.abs(Hd).max()))


@given(r=rests())
def test_arap_hessian_at_rest_penalises_scaling_only(r: Rest):
    """At q = c the ARAP energy is flat along translations and rotation but, unlike
    ASAP, not along scaling: E(lambda c) = 1/2 (1 - lambda)^2 sum_k |L_k c|^2."""
    H = asap.arap_hessian(r.c, r.c, closed=r.closed)
    N = asap.null_space_basis(r.c, closed=r.closed)
    scale = 1 + np.abs(r.c).max()
    for col in (0, 1, 3):  # t_x, t_y, T c
        assert np.abs(H @ N[:, col]).max() <= 1e-10 * scale
    cb2 = sum(np.sum((r.c[list(t)] - r.c[list(t)].mean(0)) ** 2) for t in ref_triads(r.n, r.closed))
    assert N[:, 2] @ (H @ N[:, 2]) == pytest.approx(cb2, rel=1e-9)
    # positive semidefinite at rest (a minimum of the ARAP energy)
    assert np.linalg.eigvalsh(H.toarray()).min() >= -1e-10 * scale


def test_edge_strain_by_hand():
    rest = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    q = np.array([[0.0, 0.0], [1.1, 0.0], [1.1, 1.0]])  # edges 1.1 and 1.0 (rest 1 and 2)
    assert asap.edge_strain(q, rest) == pytest.approx(0.5)
    assert asap.edge_strain(rest, rest) == 0.0
    # the closing edge of a ring: rest sqrt(5), now sqrt(1.21 + 1), a smaller strain
    assert asap.edge_strain(q, rest, closed=True) == pytest.approx(0.5)
    # only the closing edge is strained: a right angle folded from a straight line
    line = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    fold = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    assert asap.edge_strain(fold, line) == pytest.approx(0.0, abs=1e-15)
    assert asap.edge_strain(fold, line, closed=True) == pytest.approx(1 - np.sqrt(2) / 2)
    # a similarity that scales by 1.02 strains every edge by 2 %
    c = asap.straight_rod(10, 1.0)
    assert asap.edge_strain(1.02 * c @ [[0.6, 0.8], [-0.8, 0.6]], c) == pytest.approx(0.02)


def test_edge_strain_rejects_bad_shapes():
    c = asap.straight_rod(5, 1.0)
    with pytest.raises(ValueError, match="shape q"):
        asap.edge_strain(c[:4], c)
    with pytest.raises(ValueError, match="zero-length"):
        asap.edge_strain(c, np.zeros((5, 2)))
