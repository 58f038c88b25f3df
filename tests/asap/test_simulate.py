"""Closed-loop runs: :func:`asap.simulate` driving a plant with laws (11) and (13).

On the linear ASAP plant the constant Jacobian (9) is exact, so law (11)
makes the error decay as ``(1 - k dt)^j``: a closed form. On the ARAP rod
(the paper's simulation model, Sect. V-A) the Jacobian is an approximation;
targets there are made reachable by construction: the plant's own grippers
are moved to a nearby configuration and the servoed features recorded.
"""

from __future__ import annotations

import numpy as np
import pytest

import asap
from tests.conftest import ring_points


def straight(n, length=1.0):
    return asap.straight_rod(n, length)


def reachable_target(c, constrained, positions, servoed, closed=False, pose=False):
    """Servoed positions (or the pose of the point between two servoed nodes) of the
    ARAP equilibrium with the constrained nodes at ``positions``: reachable by construction."""
    q = asap.ARAPRod(c, constrained, closed=closed).equilibrium(positions)
    if pose:
        return asap.point_pose(q[servoed[0]], q[servoed[1]]), q
    return q[servoed], q


# --------------------------------------------------------------------------
# law (11)
# --------------------------------------------------------------------------


@pytest.mark.parametrize("gain", [1.0, 2.5])
def test_law_11_on_the_asap_plant_decays_geometrically(gain):
    n, dt, tol = 24, 0.05, 1e-6
    c = straight(n)
    gripped, servoed = [0, n - 1], [7, 16]  # fully actuated: J_sg is 4 x 4 and invertible
    ctrl = asap.ShapeController(c, servoed, asap.Rig(gripped=gripped), gain=gain)
    target = c[servoed] + [[0.05, 0.12], [-0.04, 0.1]]
    rec = asap.simulate(ctrl, asap.ASAPRod(c, gripped), target, dt=dt, steps=1000, tol=tol)
    assert rec.converged and rec.residual <= tol
    en = rec.error_norm
    assert np.all(np.diff(en) < 0)  # monotone
    # linear plant + exact Jacobian: e_{j+1} = (1 - k dt) e_j, as vectors
    rho = 1.0 - gain * dt
    np.testing.assert_allclose(rec.errors[1:], rho * rec.errors[:-1], atol=1e-12)
    e0 = en[0]
    assert e0 == pytest.approx(np.linalg.norm(c[servoed] - target))
    assert rec.steps == int(np.ceil(np.log(tol / e0) / np.log(rho)))
    # the servoed nodes reach the target exactly (to tol)
    np.testing.assert_allclose(rec.shapes[-1][servoed], target, atol=tol)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_law_11_on_the_arap_rod_reaches_a_reachable_target(seed):
    n = 30
    c = straight(n)
    gripped, servoed = [0, n - 1], [9, 20]
    rng = np.random.default_rng(seed)
    moved = c[gripped] + rng.uniform(-0.08, 0.08, (2, 2)) + [[0.0, 0.0], [-0.06, 0.0]]
    target, q_goal = reachable_target(c, gripped, moved, servoed)
    ctrl = asap.ShapeController(c, servoed, asap.Rig(gripped=gripped))
    rec = asap.simulate(ctrl, asap.ARAPRod(c, gripped), target, dt=0.1, steps=300, tol=1e-4)
    assert rec.point_errors()[-1].max() < 1e-3  # below 1 mm, eq. (17)
    assert rec.plant_converged.all()
    # fully actuated: the grippers end (nearly) where the target was generated
    np.testing.assert_allclose(rec.grippers[-1], moved, atol=5e-3)
    np.testing.assert_allclose(rec.shapes[-1], q_goal, atol=5e-3)


def test_law_11_with_anchored_nodes_on_the_arap_rod():
    n = 26
    c = straight(n)
    gripped, anchored, servoed = [n - 1], [0, 1], [n // 2]  # one gripper, the other end clamped
    rng = np.random.default_rng(4)
    moved = c[[n - 1]] + rng.uniform(-0.06, 0.06, (1, 2)) + [[-0.05, 0.0]]
    target, _ = reachable_target(c, gripped + anchored, np.vstack([moved, c[anchored]]), servoed)
    ctrl = asap.ShapeController(c, servoed, asap.Rig(gripped=gripped, anchored=anchored))
    plant = asap.ARAPRod(c, anchored + gripped)  # any order of the same nodes
    rec = asap.simulate(ctrl, plant, target, dt=0.1, steps=300, tol=1e-4)
    assert rec.converged
    assert rec.point_errors()[-1].max() < 1e-3
    for k in range(len(rec.shapes)):
        np.testing.assert_array_equal(rec.shapes[k][anchored], c[anchored])


# --------------------------------------------------------------------------
# law (13): pose grippers, pose feature
# --------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [1, 2, 6])
def test_law_13_pose_feature_with_anchored_nodes_converges(seed):
    n = 24
    c = straight(n)
    anchored, pair, servoed = [0, 1], (n - 2, n - 1), [n // 2, n // 2 + 1]
    ctrl = asap.ShapeController(
        c, servoed, asap.Rig(grippers=[pair], anchored=anchored), feature="pose", gain=2.0
    )
    rng = np.random.default_rng(seed)
    pose = asap.gripper_pose(c[n - 2], c[n - 1]) + rng.uniform(-1, 1, 3) * [0.05, 0.1, 0.3]
    nodes = asap.gripped_nodes_from_pose(pose, ctrl.grip_lengths[0])
    target, _ = reachable_target(
        c, [n - 2, n - 1] + anchored, np.vstack([nodes, c[anchored]]), servoed, pose=True
    )
    plant = asap.ARAPRod(c, [n - 2, n - 1] + anchored)
    rec = asap.simulate(ctrl, plant, target, dt=0.05, steps=300, tol=1e-5)
    pos_err, ang_err = rec.point_errors()[-1]
    assert pos_err < 1e-3 and ang_err < 0.01
    assert rec.errors.shape == (rec.steps + 1, 3)
    assert rec.velocities.shape == (rec.steps, 1, 3)
    assert rec.grippers.shape == (rec.steps + 1, 1, 3)
    # the record's pose error, by hand: midpoint and tangent angle of nodes i, i+1
    q = rec.shapes[-1]
    i, j = servoed
    mid = 0.5 * (q[i] + q[j])
    beta = np.arctan2(q[j, 1] - q[i, 1], q[j, 0] - q[i, 0])
    assert pos_err == pytest.approx(np.linalg.norm(mid - target[:2]), abs=1e-15)
    assert ang_err == pytest.approx(
        abs((beta - target[2] + np.pi) % (2 * np.pi) - np.pi), abs=1e-15
    )
    for k in range(len(rec.shapes)):
        np.testing.assert_array_equal(rec.shapes[k][anchored], c[anchored])
        # the gripped nodes sit where the recorded gripper pose puts them
        np.testing.assert_allclose(
            rec.shapes[k][list(pair)],
            asap.gripped_nodes_from_pose(rec.grippers[k, 0], ctrl.grip_lengths[0]),
            atol=1e-14,
        )


def test_law_13_two_pose_grippers_position_feature():
    n = 26
    c = straight(n)
    pairs, servoed = [(0, 1), (n - 2, n - 1)], [8, 17]  # 6 gripper dofs, 4 features
    ctrl = asap.ShapeController(c, servoed, asap.Rig(grippers=pairs))
    rng = np.random.default_rng(8)
    poses = [
        asap.gripper_pose(c[i], c[j]) + rng.uniform(-1, 1, 3) * [0.04, 0.06, 0.25] for i, j in pairs
    ]
    nodes = np.vstack(
        [asap.gripped_nodes_from_pose(p, l) for p, l in zip(poses, ctrl.grip_lengths)]
    )
    target, _ = reachable_target(c, [0, 1, n - 2, n - 1], nodes, servoed)
    rec = asap.simulate(
        ctrl, asap.ARAPRod(c, [0, 1, n - 2, n - 1]), target, dt=0.1, steps=300, tol=1e-4
    )
    assert rec.converged
    assert rec.point_errors()[-1].max() < 1e-3
    assert rec.velocities.shape == (rec.steps, 2, 3)
    # the grippers kept their grip: each pair stays at its rest distance
    for i, j in pairs:
        d = np.linalg.norm(rec.shapes[:, j] - rec.shapes[:, i], axis=1)
        np.testing.assert_allclose(d, np.linalg.norm(c[j] - c[i]), rtol=1e-12)


# --------------------------------------------------------------------------
# an unreachable target: bounded, strain-limited, no NaN
# --------------------------------------------------------------------------


def test_unreachable_target_ends_bounded():
    n, L = 20, 1.0
    c = straight(n, L)
    gripped, servoed = [0, n - 1], [6, 13]
    # the servoed points are 7/19 of the rod apart at rest; ask for 2 m
    target = np.array([[-0.5, 0.1], [1.5, 0.1]])
    ctrl = asap.ShapeController(c, servoed, asap.Rig(gripped=gripped))
    vmax, strain = 0.1, 0.01
    rec = asap.simulate(
        ctrl,
        asap.ARAPRod(c, gripped),
        target,
        dt=0.05,
        steps=120,
        max_speed=vmax,
        max_strain=strain,
    )
    assert not rec.converged
    assert rec.blocked and 0 < rec.steps < 120
    assert rec.errors.shape == (rec.steps + 1, 4) and rec.shapes.shape == (rec.steps + 1, n, 2)
    for arr in (
        rec.shapes,
        rec.errors,
        rec.velocities,
        rec.grippers,
        rec.length,
        rec.s_min,
        rec.s_max,
    ):
        assert np.all(np.isfinite(arr))
    speeds = np.linalg.norm(rec.velocities, axis=2)
    assert speeds.max() <= vmax * (1 + 1e-12)
    lengths = [asap.rod_length(q) for q in rec.shapes]
    np.testing.assert_allclose(rec.length, lengths, rtol=1e-13)
    assert max(lengths) <= (1 + strain) * L + 1e-12
    assert max(lengths) > (1 + 0.5 * strain) * L  # the limit was actually reached
    assert rec.residual > 0.5  # the points cannot be 2 m apart on a 1 m rod
    assert rec.residual == pytest.approx(np.linalg.norm(rec.shapes[-1][servoed] - target))
    assert rec.plant_converged.all()


# --------------------------------------------------------------------------
# the record
# --------------------------------------------------------------------------


def test_record_is_consistent_and_point_errors_are_eq_17():
    n, dt = 22, 0.05
    c = straight(n)
    gripped, servoed = [0, n - 1], [5, 11, 16]  # under-actuated: 6 features, 4 gripper dofs
    ctrl = asap.ShapeController(c, servoed, asap.Rig(gripped=gripped))
    target = c[servoed] + [[0.02, 0.08], [0.0, 0.1], [-0.02, 0.07]]
    rec = asap.simulate(
        ctrl, asap.ARAPRod(c, gripped), target, dt=dt, steps=60, tol=1e-9, max_speed=0.5
    )
    K = rec.steps
    assert K == 60 and not rec.converged and not rec.blocked
    assert rec.t.shape == (K + 1,)
    np.testing.assert_allclose(rec.t, dt * np.arange(K + 1), rtol=1e-15)
    assert rec.shapes.shape == (K + 1, n, 2)
    assert rec.errors.shape == (K + 1, 2 * len(servoed))
    assert rec.velocities.shape == (K, len(gripped), 2)
    assert rec.grippers.shape == (K + 1, len(gripped), 2)
    for arr in (rec.s_min, rec.s_max, rec.length):
        assert arr.shape == (K + 1,)
    assert rec.plant_converged.shape == (K,)
    np.testing.assert_array_equal(rec.targets, target)
    assert rec.tol == 1e-9
    np.testing.assert_allclose(rec.shapes[0], c, atol=1e-12)  # a new plant starts at rest
    for k in range(K + 1):
        q = rec.shapes[k]
        np.testing.assert_array_equal(rec.grippers[k], q[gripped])
        np.testing.assert_allclose(rec.errors[k], (q[servoed] - target).ravel(), atol=1e-15)
        s = asap.triad_scales(q, c)
        assert rec.s_min[k] == pytest.approx(s.min(), rel=1e-14)
        assert rec.s_max[k] == pytest.approx(s.max(), rel=1e-14)
        assert rec.length[k] == pytest.approx(asap.rod_length(q), rel=1e-14)
    # the grippers moved by dt times the recorded (applied) velocity
    np.testing.assert_allclose(np.diff(rec.grippers, axis=0), dt * rec.velocities, atol=1e-14)
    # eq. (17): error_l = sqrt((x_s - x_sd)^2 + (y_s - y_sd)^2), point by point
    by_hand = np.sqrt(((rec.shapes[:, servoed, :] - target[None]) ** 2).sum(axis=2))
    np.testing.assert_allclose(rec.point_errors(), by_hand, rtol=1e-13, atol=1e-16)
    np.testing.assert_allclose(rec.error_norm, np.sqrt((by_hand**2).sum(axis=1)), rtol=1e-13)
    assert rec.residual == rec.error_norm[-1]
    # the closed loop makes progress on this (not exactly reachable) target
    assert rec.error_norm[-1] < 0.5 * rec.error_norm[0]


def test_initial_shape():
    n = 20
    c = straight(n)
    gripped, servoed = [0, n - 1], [6, 13]
    ctrl = asap.ShapeController(c, servoed, asap.Rig(gripped=gripped))
    # start from a bent equilibrium somewhere else on the table
    start = c[gripped] + [[0.3, 0.2], [0.1, 0.45]]
    initial = asap.ARAPRod(c, gripped).equilibrium(start)
    target = initial[servoed] + [[0.0, 0.03], [0.02, 0.0]]
    rec = asap.simulate(ctrl, asap.ARAPRod(c, gripped), target, steps=20, initial=initial)
    np.testing.assert_array_equal(rec.shapes[0][gripped], start)
    np.testing.assert_allclose(rec.shapes[0], initial, atol=1e-10)
    np.testing.assert_array_equal(rec.grippers[0], start)
    assert rec.error_norm[0] == pytest.approx(np.linalg.norm(initial[servoed] - target))
    assert rec.error_norm[-1] < rec.error_norm[0]
    # an initial shape of the wrong size is refused
    with pytest.raises(ValueError):
        asap.simulate(ctrl, asap.ARAPRod(c, gripped), target, initial=initial[:-1])


def test_initial_shape_on_the_other_buckling_branch_is_kept():
    """The plant settles from the given initial shape, so an initial buckle is kept."""
    n = 21
    c = straight(n)
    gripped, servoed = [0, n - 1], [7, 13]
    buckled = asap.ARAPRod(c, gripped).equilibrium([[0.1, 0.0], [0.9, 0.0]])
    mirrored = buckled * [1.0, -1.0]  # the other buckle: an equilibrium as well
    assert np.abs(asap.arap_gradient(mirrored, c)[1:-1]).max() < 1e-10
    ctrl = asap.ShapeController(c, servoed, asap.Rig(gripped=gripped))
    rec = asap.simulate(
        ctrl, asap.ARAPRod(c, gripped), mirrored[servoed], steps=3, initial=mirrored
    )
    np.testing.assert_allclose(rec.shapes[0], mirrored, atol=1e-8)


@pytest.mark.parametrize("case", ["steps=0", "target met at start"])
def test_runs_without_a_control_step(case):
    n = 12
    c = straight(n)
    ctrl = asap.ShapeController(c, [4, 7], asap.Rig(gripped=[0, n - 1]))
    target = c[[4, 7]] + (0.1 if case == "steps=0" else 0.0)
    rec = asap.simulate(
        ctrl, asap.ARAPRod(c, [0, n - 1]), target, steps=0 if case == "steps=0" else 10
    )
    assert rec.steps == 0
    assert rec.velocities.shape == (0, 2, 2)
    assert rec.shapes.shape == (1, n, 2)
    assert rec.converged == (case != "steps=0")
    assert rec.grippers.shape == (1, 2, 2) and rec.errors.shape == (1, 4)
    # law (13): the velocity rows are [v_x, v_y, omega], one per gripper
    ctrl = asap.ShapeController(c, [5], asap.Rig(grippers=[(0, 1), (n - 2, n - 1)]))
    rec = asap.simulate(ctrl, asap.ARAPRod(c, [0, 1, n - 2, n - 1]), c[[5]], steps=10)
    assert rec.converged and rec.steps == 0
    assert rec.velocities.shape == (0, 2, 3) and rec.grippers.shape == (1, 2, 3)


# --------------------------------------------------------------------------
# bad set-ups
# --------------------------------------------------------------------------


def test_mismatched_constrained_nodes_raise():
    n = 12
    c = straight(n)
    ctrl = asap.ShapeController(c, [5], asap.Rig(gripped=[n - 1], anchored=[0, 1]))
    target = c[[5]] + 0.01
    for constrained in ([0, n - 1], [0, 1, n - 2, n - 1], [0, 2, n - 1]):
        with pytest.raises(ValueError, match="same nodes"):
            asap.simulate(ctrl, asap.ARAPRod(c, constrained), target, steps=5)
    # the right nodes in another order are accepted
    asap.simulate(ctrl, asap.ARAPRod(c, [n - 1, 1, 0]), target, steps=1)


def test_bad_run_parameters_raise():
    n = 12
    c = straight(n)
    ctrl = asap.ShapeController(c, [5], asap.Rig(gripped=[0, n - 1]))
    plant = asap.ARAPRod(c, [0, n - 1])
    target = c[[5]] + 0.01
    bad = [
        {"dt": 0.0},
        {"dt": -0.05},
        {"dt": np.nan},
        {"dt": np.inf},
        {"steps": -1},
        {"max_speed": 0.0},
        {"max_speed": -1.0},
        {"max_speed": np.nan},
        {"max_rate": -0.1},
        {"max_strain": 0.0},
        {"max_strain": np.inf},
    ]
    for kw in bad:
        with pytest.raises(ValueError):
            asap.simulate(ctrl, plant, target, **kw)
    with pytest.raises(ValueError):  # a target of the wrong shape
        asap.simulate(ctrl, plant, np.zeros((2, 2)), steps=2)
    with pytest.raises(ValueError):
        asap.simulate(ctrl, plant, [[np.nan, 0.0]], steps=2)


# --------------------------------------------------------------------------
# a ring
# --------------------------------------------------------------------------


def test_ring_on_the_asap_plant_decays_geometrically():
    n, dt, tol = 20, 0.1, 1e-6
    c = ring_points(n, 0.3, 0.1, 5, (0.0, 0.0))
    gripped, servoed = [0, n // 2], [n // 4, (3 * n) // 4]
    ctrl = asap.ShapeController(c, servoed, asap.Rig(gripped=gripped, closed=True))
    target = c[servoed] + [[0.03, -0.02], [-0.01, 0.04]]
    rec = asap.simulate(
        ctrl, asap.ASAPRod(c, gripped, closed=True), target, dt=dt, steps=500, tol=tol
    )
    assert rec.converged
    np.testing.assert_allclose(rec.errors[1:], (1 - dt) * rec.errors[:-1], atol=1e-12)


def test_ring_plant_with_ring_controller():
    """A ring held by two pose grippers (law 13), one servoed node."""
    n = 24
    c = ring_points(n, 0.3, 0.1, 5, (0.0, 0.0))
    pairs, servoed = [(0, 1), (n // 2, n // 2 + 1)], [n // 4]
    ctrl = asap.ShapeController(c, servoed, asap.Rig(grippers=pairs, closed=True))
    rng = np.random.default_rng(2)
    poses = [
        asap.gripper_pose(c[i], c[j]) + rng.uniform(-1, 1, 3) * [0.03, 0.03, 0.2] for i, j in pairs
    ]
    nodes = np.vstack(
        [asap.gripped_nodes_from_pose(p, l) for p, l in zip(poses, ctrl.grip_lengths)]
    )
    target, _ = reachable_target(c, ctrl.gripped, nodes, servoed, closed=True)
    plant = asap.ARAPRod(c, ctrl.gripped, closed=True)
    rec = asap.simulate(ctrl, plant, target, dt=0.1, steps=300, tol=1e-4)
    assert rec.converged
    assert rec.point_errors()[-1].max() < 1e-3
    assert rec.plant_converged.all()
    lengths = [asap.rod_length(q, closed=True) for q in rec.shapes]
    np.testing.assert_allclose(rec.length, lengths, rtol=1e-13)  # the closing segment counts
    q = rec.shapes[-1]
    assert rec.length[-1] == pytest.approx(
        asap.rod_length(q) + np.linalg.norm(q[0] - q[-1]), rel=1e-13
    )
