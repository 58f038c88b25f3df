"""The closed loop in space (asap.space.simulate_3d) on the model's own rod and on MuJoCo's."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import scipy.linalg as la

from asap.space import (
    ASAPModel3D,
    ASAPRod3D,
    ShapeController3D,
    rotate_about,
    simulate_3d,
    skew,
)

HAS_MUJOCO = importlib.util.find_spec("mujoco") is not None
N = 13
STRAIGHT = np.c_[np.linspace(0.0, 1.0, N), np.zeros(N), np.zeros(N)]


def helix(n: int = N) -> np.ndarray:
    t = np.linspace(0.0, 2.5, n)
    return np.c_[0.3 * np.cos(t), 0.3 * np.sin(t), 0.1 * t]


def first_settled(trace: np.ndarray, tol: float, window: int) -> int | None:
    """The first step of ``window`` consecutive steps within ``tol`` (by brute force)."""
    for k in range(window - 1, len(trace)):
        if np.all(trace[k - window + 1 : k + 1] <= tol):
            return k - window + 1
    return None


def test_rotate_about_is_the_matrix_exponential_of_the_rotation_vector():
    rng = np.random.default_rng(1)
    p, c, w = rng.normal(size=(4, 3)), rng.normal(size=3), rng.normal(size=3)
    expected = c + (p - c) @ la.expm(skew(w)).T
    np.testing.assert_allclose(rotate_about(p, c, w), expected, atol=1e-12)
    np.testing.assert_array_equal(rotate_about(p, c, np.zeros(3)), p)
    with pytest.raises(ValueError, match="rotation"):
        rotate_about(p, c, [0.0, 1.0])


def law_11_run(rest, model, settle=1, tol=1e-6, steps=300):
    gripped, servoed = [0, N - 1], [4, 8]
    rod = ASAPRod3D(model, gripped)
    goal = rod.equilibrium(rest[gripped] + [[0.0, 0.1, 0.05], [-0.1, -0.05, 0.1]])
    start = rod.equilibrium(rest[gripped])
    ctrl = ShapeController3D(model, servoed, gripped=gripped)
    rec = simulate_3d(ctrl, rod, goal[servoed], steps=steps, tol=tol, settle=settle, initial=start)
    return rec, goal


@pytest.mark.parametrize("settle", [1, 5])
def test_law_11_arrives_where_the_trace_first_settles(settle):
    model = ASAPModel3D(STRAIGHT)
    rec, goal = law_11_run(STRAIGHT, model, settle=settle, tol=1e-6)
    assert rec.converged and rec.outcome == "arrived"
    assert rec.arrived_at == first_settled(rec.errors, 1e-6, settle)
    assert rec.steps == rec.arrived_at + settle - 1
    # on the model's own rod J is exact: e_{k+1} = (1 - k dt) e_k
    np.testing.assert_allclose(
        rec.errors, 0.9 ** np.arange(rec.steps + 1) * rec.errors[0], rtol=1e-6
    )
    assert rec.shapes.shape == (rec.steps + 1, N, 3)
    np.testing.assert_allclose(rec.shapes[-1], goal, atol=1e-5)


def test_a_run_that_cannot_arrive_uses_its_budget():
    rec, _ = law_11_run(STRAIGHT, ASAPModel3D(STRAIGHT), tol=0.0, steps=40)
    assert rec.outcome == "out of budget" and rec.steps == 40 and rec.arrived_at is None
    assert len(rec.errors) == 41 and len(rec.settle_converged) == 40


def test_law_13_moves_each_gripper_rigidly_and_arrives_on_a_curved_rod():
    rest = helix()
    model = ASAPModel3D(rest, twist=1.0)
    grippers, anchored, servoed = [(N - 2, N - 1)], [0, 1], [5, 8]
    held = [N - 2, N - 1]
    rod = ASAPRod3D(model, held + anchored)
    turn = rotate_about(rest[held], rest[held].mean(axis=0), [0.2, -0.1, 0.3]) + [0.05, 0, 0.02]
    goal = rod.equilibrium(np.vstack([turn, rest[anchored]]))
    start = rod.equilibrium(rest[held + anchored])
    ctrl = ShapeController3D(model, servoed, grippers=grippers, anchored=anchored)
    rec = simulate_3d(ctrl, rod, goal[servoed], tol=1e-6, steps=400, initial=start)
    assert rec.converged
    grip = np.linalg.norm(rec.shapes[:, N - 1] - rec.shapes[:, N - 2], axis=1)
    np.testing.assert_allclose(grip, np.linalg.norm(rest[N - 1] - rest[N - 2]), rtol=1e-12)
    np.testing.assert_allclose(
        rec.shapes[:, anchored], np.broadcast_to(rest[anchored], (rec.steps + 1, 2, 3))
    )


def test_the_plant_must_hold_the_controllers_nodes_in_order():
    model = ASAPModel3D(STRAIGHT)
    ctrl = ShapeController3D(model, [4, 8], gripped=[0, N - 1])
    with pytest.raises(ValueError, match="give initial"):
        simulate_3d(ctrl, ASAPRod3D(model, [0, N - 1]), STRAIGHT[[4, 8]])
    with pytest.raises(ValueError, match="constrained nodes"):
        simulate_3d(ctrl, ASAPRod3D(model, [N - 1, 0]), STRAIGHT[[4, 8]])
    with pytest.raises(ValueError, match="ShapeController3D"):
        simulate_3d(object(), ASAPRod3D(model, [0, N - 1]), STRAIGHT[[4, 8]])
    with pytest.raises(ValueError, match="targets"):
        simulate_3d(ctrl, ASAPRod3D(model, [0, N - 1]), STRAIGHT[[4]], initial=STRAIGHT)
    with pytest.raises(ValueError, match="settle"):
        simulate_3d(
            ctrl, ASAPRod3D(model, [0, N - 1]), STRAIGHT[[4, 8]], settle=0, initial=STRAIGHT
        )


@pytest.mark.skipif(not HAS_MUJOCO, reason="MuJoCo is not installed (pip install asap[mujoco])")
def test_the_offline_jacobian_drives_mujocos_rod_in_space_to_reachable_targets():
    from asap.space import MujocoRod3D

    gripped, servoed = [0, N - 1], [4, 8]
    arrived = 0
    for seed in range(3):
        rng = np.random.default_rng(seed)
        rod = MujocoRod3D(STRAIGHT, gripped)
        start = STRAIGHT[gripped]
        goal = start + rng.uniform(-0.15, 0.15, size=start.shape)
        for s in np.linspace(0.0, 1.0, 11)[1:]:
            q = rod.equilibrium((1 - s) * start + s * goal)
        targets = q[servoed]
        rod.reset()
        rod.equilibrium(start)
        ctrl = ShapeController3D(STRAIGHT, servoed, gripped=gripped, max_speed=0.1)
        rec = simulate_3d(ctrl, rod, targets, steps=600, tol=1e-3, settle=20)
        assert rec.errors[0] > 0.05
        arrived += rec.converged
    assert arrived == 3
