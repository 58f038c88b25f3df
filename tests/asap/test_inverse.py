"""The singularity-robust inverse of laws (11) and (13): bounded, continuous, exact when J is healthy."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import asap
from asap.control import DAMPING, damped_pinv

RNG = np.random.default_rng(5)


def test_a_healthy_jacobian_gets_exactly_numpys_pseudo_inverse():
    for shape in ((4, 4), (6, 3), (2, 3)):
        for _ in range(50):
            J = RNG.standard_normal(shape)
            P, cond = damped_pinv(J)
            s = np.linalg.svd(J, compute_uv=False)
            assert cond == pytest.approx(s[-1] / s[0])
            if cond >= DAMPING:
                assert np.array_equal(P, np.linalg.pinv(J))


def test_damped_inverse_is_continuous_and_bounded_through_a_singularity():
    U, _ = np.linalg.qr(RNG.standard_normal((4, 4)))
    V, _ = np.linalg.qr(RNG.standard_normal((3, 3)))
    e = RNG.standard_normal(4)
    norms, prev = [], None
    for sigma in np.r_[np.geomspace(1e-1, 1e-12, 60), 0.0]:
        J = U[:, :3] @ np.diag([2.0, 1.0, sigma]) @ V.T
        P, cond = damped_pinv(J)
        u = P @ e
        norms.append(np.linalg.norm(u))
        assert (
            np.linalg.norm(u) <= np.linalg.norm(e) / (2 * DAMPING * 2.0) + 1e-12 or cond >= DAMPING
        )
        if prev is not None:
            assert np.linalg.norm(u - prev) < 0.3 * np.linalg.norm(e) / (DAMPING * 2.0)
        prev = u
    assert max(norms) < 1.0 / (2 * DAMPING * 2.0) * np.linalg.norm(e) + 1.0
    # the plain pseudo-inverse blows up instead
    J = U[:, :3] @ np.diag([2.0, 1.0, 1e-9]) @ V.T
    assert np.linalg.norm(np.linalg.pinv(J) @ e) > 1e6 * np.linalg.norm(damped_pinv(J)[0] @ e)


def _two_pose_grippers(n=20):
    rest = asap.straight_rod(n, 1.0)
    rig = asap.Rig.pose_ends(n)
    return rest, asap.ShapeController(rest, [5, 10, 14], rig)


def test_two_pose_grippers_command_stays_bounded_and_continuous_as_the_angles_meet():
    # straight rest, two end pose grippers, three servoed nodes: J_sp J_gp(beta) is exactly singular
    # when the gripper angles are equal; a 1 mm error must not ask for metres per second
    rest, ctrl = _two_pose_grippers()
    q_s = rest[[5, 10, 14]]
    d = np.random.default_rng(1).standard_normal((3, 2))
    q_sd = q_s + 1e-3 * d / np.linalg.norm(d)  # a 1 mm error
    base = ctrl.rig.state(rest)
    speeds, commands = [], []
    for b2 in np.r_[np.geomspace(1e-1, 1e-12, 45), 0.0]:
        poses = base.copy()
        poses[1, 2] += b2
        v = ctrl.velocity(q_s, q_sd, poses)
        commands.append(v)
        speeds.append(np.abs(v).max())
        assert ctrl.last_condition == pytest.approx(
            (lambda s: s[-1] / s[0])(np.linalg.svd(ctrl.jacobian(poses), compute_uv=False))
        )
    assert max(speeds) < 1.0  # the plain pseudo-inverse gives 3.9e7 at 1e-9
    steps = [np.abs(a - b).max() for a, b in itertools.pairwise(commands)]
    assert max(steps[-20:]) < 1e-6  # continuous as beta_2 -> 0
    plain = asap.ShapeController(rest, [5, 10, 14], ctrl.rig, damping=0.0)
    poses = base.copy()
    poses[1, 2] += 1e-9
    assert np.abs(plain.velocity(q_s, q_sd, poses)).max() > 1e3


def test_controller_speed_limit_keeps_the_direction():
    rest, ctrl = _two_pose_grippers()
    limited = asap.ShapeController(rest, [5, 10, 14], ctrl.rig, max_speed=0.01, max_rate=0.02)
    q_s = rest[[5, 10, 14]]
    q_sd = q_s + 0.05
    poses = ctrl.rig.state(rest)
    poses[1, 2] += 0.3
    v, w = ctrl.velocity(q_s, q_sd, poses), limited.velocity(q_s, q_sd, poses)
    assert (
        np.hypot(w[:, 0], w[:, 1]).max() <= 0.01 + 1e-15 and np.abs(w[:, 2]).max() <= 0.02 + 1e-15
    )
    np.testing.assert_allclose(w / np.linalg.norm(w), v / np.linalg.norm(v), atol=1e-12)
    with pytest.raises(ValueError, match="max_speed"):
        asap.ShapeController(rest, [5], ctrl.rig, max_speed=0.0)
    with pytest.raises(ValueError, match="damping"):
        asap.ShapeController(rest, [5], ctrl.rig, damping=1.5)


def test_the_gain_is_a_read_only_copy():
    rest = asap.arc_rod(12, 1.0, 1.0)
    G = np.diag([1.0, 2.0, 3.0])
    ctrl = asap.ShapeController(rest, [5], asap.Rig(grippers=[(10, 11)], anchored=[0, 1]), gain=G)
    poses = ctrl.rig.state(rest)
    q = rest[[5]]
    v0 = ctrl.velocity(q, q + 0.01, poses)
    G *= 10
    np.testing.assert_array_equal(ctrl.velocity(q, q + 0.01, poses), v0)
    np.testing.assert_array_equal(
        ctrl.velocity(q.tolist(), (q + 0.01).tolist(), poses.tolist()), v0
    )
    with pytest.raises(AttributeError):
        ctrl.gain = np.eye(3)
    with pytest.raises(ValueError):
        ctrl.gain[0, 0] = 5.0
