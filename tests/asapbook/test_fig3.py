"""The Fig. 3 scenario (Sect. V-A): reachable targets, convergence below 1 mm, s in [0.995, 1],
and the mirror branch reached from the mirror-image imperfection."""

from __future__ import annotations

import numpy as np
import pytest

import asap
from asapbook.experiments import fig3
from tests.conftest import dofs, ref_energies


@pytest.fixture(scope="module")
def records():
    return fig3.run_fig3()


def test_scenario_is_the_papers():
    rest = fig3.rest_shape()
    assert rest.shape == (60, 2)
    assert asap.rod_length(rest) == pytest.approx(1.0)
    assert fig3.GRIPPED == (0, 59)
    assert len(fig3.STAGES) == 2
    for stage in fig3.STAGES:
        assert len(stage.servoed) == 2 and not set(stage.servoed) & set(fig3.GRIPPED)
    # each stage has its own servoed nodes
    assert set(fig3.STAGES[0].servoed) != set(fig3.STAGES[1].servoed)


def test_the_rest_is_a_micrometre_off_straight_and_side_mirrors_it():
    straight = asap.straight_rod(60, 1.0)
    rest = fig3.rest_shape()
    np.testing.assert_array_equal(rest[:, 0], straight[:, 0])  # moved sideways only
    np.testing.assert_array_equal(rest[[0, -1]], straight[[0, -1]])  # the ends stay
    y = rest[1:-1, 1]
    assert 0.5e-6 < y.std() < 2e-6 and np.abs(y).max() < 1e-5  # a micrometre
    assert (y > 0).any() and (y < 0).any()  # no symmetry to pick a side by
    np.testing.assert_array_equal(fig3.rest_shape(), rest)  # seeded
    np.testing.assert_array_equal(fig3.rest_shape(side=-1), rest * [1.0, -1.0])
    with pytest.raises(ValueError, match="side"):
        fig3.rest_shape(side=0)


def test_mirror_grippers_reflects_across_the_line_through_the_targets():
    # a horizontal target line y = 0.3: the reflection is (x, 0.6 - y)
    flat = fig3.Fig3Stage((19, 40), ((0.6, 0.3), (0.2, 0.3)), ((0.1, 0.0), (0.9, 0.5)))
    np.testing.assert_allclose(fig3.mirror_grippers(flat), [[0.1, 0.6], [0.9, 0.1]])
    for stage in fig3.STAGES:
        m = fig3.mirror_grippers(stage)
        back = fig3.Fig3Stage(stage.servoed, stage.targets, tuple(map(tuple, m)))
        np.testing.assert_allclose(fig3.mirror_grippers(back), stage.grippers, atol=1e-15)
        for t in stage.target_array:  # distances to both targets are kept
            np.testing.assert_allclose(
                np.linalg.norm(m - t, axis=1),
                np.linalg.norm(np.array(stage.grippers) - t, axis=1),
            )


def test_targets_are_reachable_by_construction():
    # the written-down targets are the servoed nodes' positions on an ARAP rod whose
    # grippers were moved to the stage's gripper positions, rounded to the millimetre
    for stage, ref in zip(fig3.STAGES, fig3.reference_targets()):
        assert np.abs(stage.target_array - ref).max() <= 0.5e-3 + 1e-12
    (ref,) = fig3.reference_targets((fig3.AGGRESSIVE,))
    assert np.abs(fig3.AGGRESSIVE.target_array - ref).max() <= 0.5e-3 + 1e-12


def test_stages_converge_below_1mm(records):
    assert len(records) == 2
    rest = fig3.rest_shape()
    free = np.arange(1, 59)
    for stage, rec in zip(fig3.STAGES, records):
        assert rec.converged and rec.plant_converged.all()
        # the servoing error, from the final shape by hand
        q = rec.shapes[-1]
        err = np.linalg.norm(q[list(stage.servoed)] - stage.target_array)
        assert err == pytest.approx(rec.residual, abs=1e-15)
        assert err < 1e-3 and err <= 1e-4
        # the final shape is an ARAP equilibrium: zero ARAP force (eq. 1's gradient) on the free nodes
        g = asap.arap_gradient(q, rest).ravel()[dofs(free)]
        assert np.abs(g).max() < 1e-8
        # the controller reached the configuration the targets were made from,
        # not a mirror image: the grippers end near the stage's gripper positions
        assert np.abs(q[list(fig3.GRIPPED)] - np.array(stage.grippers)).max() < 5e-3
    # stage 2 starts where stage 1 ended
    np.testing.assert_allclose(records[1].shapes[0], records[0].shapes[-1], atol=1e-9)


def test_the_opposite_imperfection_reaches_the_mirror_branch(records):
    # the same stages and targets on the mirror-image rest: the rod buckles the other way
    mirrored = fig3.run_fig3(side=-1)
    for stage, rec, ref in zip(fig3.STAGES, mirrored, records):
        assert rec.converged and rec.residual <= 1e-4
        q = rec.shapes[-1]
        grippers = q[list(fig3.GRIPPED)]
        assert np.abs(grippers - fig3.mirror_grippers(stage)).max() < 5e-3
        assert np.abs(grippers - np.array(stage.grippers)).max() > 0.2  # another shape
        # the whole final shape is the reflection of the other branch's across the
        # line through the targets (to the loop's tolerance)
        a, b = stage.target_array
        u = (b - a) / np.linalg.norm(b - a)
        d = ref.shapes[-1] - a
        reflected = a + 2.0 * (d @ u)[:, None] * u - d
        assert np.abs(q - reflected).max() < 5e-3


def test_s_stays_between_0995_and_1(records):
    rest = fig3.rest_shape()
    for rec in records:
        assert rec.s_min.min() >= 0.995
        assert rec.s_max.max() <= 1.0 + 1e-9
        # the deformation is large: the rod is visibly bent (a chord much shorter than the rod)
        q = rec.shapes[-1]
        assert np.linalg.norm(q[-1] - q[0]) < 0.75
        # the recorded s range, checked against least-squares similarity fits of the triads
        for k in (0, len(rec.t) // 3, len(rec.t) - 1):
            _, _, s = ref_energies(rec.shapes[k], rest)
            assert s.min() == pytest.approx(rec.s_min[k], abs=1e-9)
            assert s.max() == pytest.approx(rec.s_max[k], abs=1e-9)


def test_aggressive_loop_bends_harder():
    # beyond the paper: the grippers cross and the rod curls into a loop
    (rec,) = fig3.run_fig3(stages=(fig3.AGGRESSIVE,))
    assert rec.converged and rec.residual < 1e-3
    q = rec.shapes[-1]
    assert q[0, 0] > q[-1, 0]  # the grippers have crossed over
    # on the branch its targets were made on: near the gripper positions that made them
    assert np.abs(q[list(fig3.GRIPPED)] - np.array(fig3.AGGRESSIVE.grippers)).max() < 5e-3
    assert rec.s_min.min() < 0.999  # it bends harder than the paper's stages ...
    assert rec.s_max.max() > 1.0  # ... and is stretched (s > 1) near the grippers


def test_plant_servo_jacobian_rigid_motions_and_secant(records):
    rest = fig3.rest_shape()
    gripped = list(fig3.GRIPPED)
    stage, rec = fig3.STAGES[0], records[0]
    q = rec.shapes[-1]
    sv = list(stage.servoed)
    plant = asap.ARAPRod(rest, gripped)
    plant.shape = q.copy()
    before = plant.shape.copy()
    J = fig3.plant_servo_jacobian(plant, q, sv, h=1e-6)
    np.testing.assert_array_equal(plant.shape, before)  # the plant is left as it was
    assert J.shape == (4, 4)
    # the ARAP energy is invariant to rigid motions: translating or rotating the grippers
    # moves the servoed nodes with them
    for shift in ([1.0, 0.0], [0.0, 1.0]):
        np.testing.assert_allclose(J @ np.tile(shift, 2), np.tile(shift, 2), atol=1e-6)
    S = np.array([[0.0, -1.0], [1.0, 0.0]])
    np.testing.assert_allclose(J @ (q[gripped] @ S.T).ravel(), (q[sv] @ S.T).ravel(), atol=1e-6)
    # a small finite move of the grippers: the secant agrees with J to second order
    rng = np.random.default_rng(3)
    for eps in (1e-3, 5e-4):
        d = eps * rng.standard_normal(4)
        plant.shape = q.copy()
        moved = plant.equilibrium(q[gripped] + d.reshape(2, 2))[sv].ravel() - q[sv].ravel()
        assert np.linalg.norm(moved - J @ d) < 20 * eps**2
