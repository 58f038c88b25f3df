"""ASAPRod, the linear quasi-static plant of the ASAP model."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

import asap
from tests.conftest import (
    Rest,
    arc_points,
    minimised_equilibrium,
    open_rests,
    rests,
    ring_rests,
    rot,
    seeds,
)


def _held(n: int, seed: int) -> list[int]:
    rng = np.random.default_rng(seed)
    k = int(rng.integers(2, 4))
    return [int(v) for v in rng.choice(n, size=k, replace=False)]


@settings(
    max_examples=12, phases=(Phase.explicit, Phase.reuse, Phase.generate)
)  # minimisations: do not shrink
@given(r=open_rests(5, 12) | ring_rests(5, 12), seed=seeds)
def test_equilibrium_minimises_the_asap_energy(r: Rest, seed):
    held = _held(r.n, seed)
    rng = np.random.default_rng(seed + 1)
    size = np.ptp(r.c, axis=0).max()
    positions = r.c[held] + 0.2 * size * rng.standard_normal((len(held), 2))
    plant = asap.ASAPRod(r.c, held, closed=r.closed)
    shape = plant.equilibrium(positions)
    assert shape.shape == (r.n, 2)
    np.testing.assert_allclose(shape[held], positions, atol=1e-14)
    # zero net force on every node that is not held (eq. 4 with f_ex = 0)
    free = np.setdiff1d(np.arange(r.n), held)
    grad = asap.asap_gradient(shape, r.c, r.closed)[free]
    assert np.abs(grad).max() < 1e-8 * (1 + size)
    # and the same shape as minimising eq. (1) numerically
    np.testing.assert_allclose(
        shape, minimised_equilibrium(r.c, held, positions, r.closed), atol=1e-6 * (1 + size)
    )


@given(r=rests(4, 30), seed=seeds, theta=st.floats(-np.pi, np.pi), lam=st.floats(0.2, 5.0))
def test_similar_grip_gives_similar_rod(r: Rest, seed, theta, lam):
    held = _held(r.n, seed)
    t = np.array([0.3, -1.1])
    plant = asap.ASAPRod(r.c, held, closed=r.closed)
    expected = lam * r.c @ rot(theta).T + t
    shape = plant.equilibrium(expected[held])
    size = 1 + np.abs(expected).max()
    np.testing.assert_allclose(shape, expected, atol=1e-8 * size)
    np.testing.assert_allclose(plant.scales(), lam, rtol=1e-7)
    assert plant.length() == pytest.approx(lam * asap.rod_length(r.c, r.closed), rel=1e-8)
    # at rest the plant returns the rest shape itself
    np.testing.assert_allclose(
        plant.equilibrium(r.c[held]), r.c, atol=1e-9 * (1 + np.abs(r.c).max())
    )
    np.testing.assert_allclose(plant.scales(), 1.0, atol=1e-8)


@given(r=rests(5, 20), seed=seeds)
def test_equilibrium_is_linear_in_the_held_positions(r: Rest, seed):
    rng = np.random.default_rng(seed)
    held = _held(r.n, seed)
    plant = asap.ASAPRod(r.c, held, closed=r.closed)
    p1, p2 = rng.standard_normal((2, len(held), 2))
    a, b = rng.uniform(-2, 2, 2)
    combo = plant.equilibrium(a * p1 + b * p2)
    np.testing.assert_allclose(
        combo, a * plant.equilibrium(p1) + b * plant.equilibrium(p2), atol=1e-9
    )


def test_state_scales_and_length_follow_the_last_equilibrium():
    c = arc_points(10, 2.0, 1.5, 0.0, (0, 0))
    plant = asap.ASAPRod(c, [0, 9])
    assert plant.n == 10 and plant.constrained == [0, 9] and not plant.closed
    np.testing.assert_array_equal(plant.shape, c)  # starts at rest
    assert plant.length() == pytest.approx(asap.rod_length(c))
    # stretch: pull the end away along the chord
    target = c[[0, 9]].copy()
    target[1] = c[0] + 1.3 * (c[9] - c[0])
    out = plant.equilibrium(target)
    np.testing.assert_allclose(plant.shape, out)
    np.testing.assert_allclose(plant.scales(), asap.triad_scales(out, c))
    np.testing.assert_allclose(plant.scales(), 1.3, rtol=1e-9)
    assert plant.length() == pytest.approx(1.3 * asap.rod_length(c), rel=1e-9)
    out[:] = 0.0  # the returned array is a copy
    assert np.abs(plant.shape).max() > 0


def test_fully_held_rod_has_no_free_nodes():
    c = asap.straight_rod(4, 1.0)
    plant = asap.ASAPRod(c, [0, 1, 2, 3])
    p = c + [[0, 0], [0, 0.1], [0.1, 0], [0, 0]]
    np.testing.assert_allclose(plant.equilibrium(p), p)


def test_ring_plant_pulled_apart():
    n = 16
    phi = 2 * np.pi * np.arange(n) / n
    c = np.stack([np.cos(phi), np.sin(phi)], 1)
    plant = asap.ASAPRod(c, [0, 4, 8], closed=True)
    pos = c[[0, 4, 8]] * [[1.4, 1.0], [1.0, 1.0], [1.4, 1.0]]
    shape = plant.equilibrium(pos)
    np.testing.assert_allclose(
        shape, minimised_equilibrium(c, [0, 4, 8], pos, closed=True), atol=1e-6
    )
