"""Control laws (11) and (13) with ShapeController, run against the linear ASAP plant."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import asap
from tests.conftest import (
    arc_points,
    central_difference,
    dofs,
    minimised_equilibrium,
    polyline_points,
    ring_points,
)


def _curved(n: int = 12) -> np.ndarray:
    return arc_points(n, 1.0, 2.0, 0.4, (0.3, -0.2))


# --------------------------------------------------------------------------
# law (11): exact exponential decay on the linear plant
# --------------------------------------------------------------------------


def _run_law_11(
    rest, gripped, servoed, anchored=(), closed=False, gain=1.0, dt=0.1, steps=400, seed=0
):
    rng = np.random.default_rng(seed)
    ctrl = asap.ShapeController(
        rest, servoed, asap.Rig(gripped=gripped, anchored=anchored, closed=closed), gain=gain
    )
    plant = asap.ASAPRod(rest, list(gripped) + list(anchored), closed=closed)
    q_g = rest[list(gripped)].copy()
    q_a = rest[list(anchored)].reshape(-1, 2)
    size = np.ptp(rest, axis=0).max()
    q_sd = rest[list(servoed)] + 0.1 * size * rng.standard_normal((len(servoed), 2))
    errors = []
    for _ in range(steps):
        shape = plant.equilibrium(np.vstack([q_g, q_a]))
        np.testing.assert_allclose(shape[list(anchored)].reshape(-1, 2), q_a)  # anchors never move
        q_s = shape[list(servoed)]
        errors.append(np.linalg.norm(q_s - q_sd))
        v = ctrl.velocity(q_s, q_sd)
        assert v.shape == (len(gripped), 2)
        q_g = q_g + dt * v
    return np.array(errors), ctrl


@pytest.mark.parametrize(
    "case",
    [
        # square J_sg: n_s = n_g
        dict(rest=_curved(12), gripped=[0, 11], servoed=[3, 8]),
        dict(rest=_curved(12), gripped=[0, 4, 11], servoed=[2, 6, 9]),
        # one gripper plus an anchor: J_sg is 2 x 2
        dict(rest=_curved(15), gripped=[14], servoed=[7], anchored=[0]),
        # a ring held at two opposite nodes
        dict(
            rest=ring_points(16, 1.0, 0.1, 3, (0, 0)), gripped=[0, 8], servoed=[4, 12], closed=True
        ),
        # fewer servoed coordinates than gripped ones: J_sg J_sg^+ = I still
        dict(rest=_curved(20), gripped=[0, 19], servoed=[10]),
    ],
)
@pytest.mark.parametrize("gain,dt", [(1.0, 0.1), (2.5, 0.2)])
def test_law_11_error_decays_at_the_exact_discrete_rate(case, gain, dt):
    rate = 1.0 - gain * dt
    steps = int(np.ceil(np.log(1e-12) / np.log(rate)))  # long enough to pass 1e-9 from e_0 ~ 0.1
    errors, _ = _run_law_11(gain=gain, dt=dt, steps=steps, **case)
    k = np.arange(len(errors))
    expected = rate**k * errors[0]
    # relative agreement while the error is large, rounding of O(1) positions at the end
    np.testing.assert_allclose(errors, expected, rtol=1e-6, atol=1e-14)
    assert errors[-1] < 1e-9
    assert errors[0] > 1e-3


def test_law_11_with_a_diagonal_gain_matrix_converges():
    rest = polyline_points([0.2, -0.1, 0.3, 0.0, -0.2, 0.1, 0.2, -0.3], [0.5] * 9, 0.0, (0, 0))
    errors, _ = _run_law_11(rest, [0, 9], [3, 6], gain=[1.0, 2.0, 0.5, 1.5], dt=0.1, steps=400)
    assert errors[-1] < 1e-9 and np.all(np.diff(errors[errors > 1e-12]) < 0)


# --------------------------------------------------------------------------
# law (13): pose grippers
# --------------------------------------------------------------------------


def test_gripper_poses_jacobian_is_derivative_of_gripped_nodes():
    rest = _curved(10)
    grippers = [(0, 1), (9, 8)]  # the second pair is given in reverse order: g1 is node 9
    ctrl = asap.ShapeController(rest, [5], asap.Rig(grippers=grippers))
    lengths = [np.hypot(*(rest[j] - rest[i])) for i, j in grippers]
    poses = np.array([asap.gripper_pose(rest[i], rest[j]) for i, j in grippers]) + [
        [0.1, 0.0, 0.3],
        [0, -0.2, -0.5],
    ]

    def nodes(p):
        p = p.reshape(-1, 3)
        return np.concatenate(
            [asap.gripped_nodes_from_pose(p[h], lengths[h]).ravel() for h in range(len(p))]
        )

    J_gp = ctrl.gripper_poses_jacobian(poses)
    assert J_gp.shape == (8, 6)
    np.testing.assert_allclose(J_gp, central_difference(nodes, poses.ravel(), 1e-6), atol=1e-8)
    np.testing.assert_allclose(ctrl.jacobian(poses), ctrl.J_sg @ J_gp)
    assert ctrl.gripped == [0, 1, 9, 8]


def test_J_sp_is_derivative_of_the_servoed_nodes_wrt_gripper_poses():
    """J_sp = J_sg J_gp of law (13) against differences of the minimised equilibrium."""
    rest = _curved(8)
    grippers, servoed = [(0, 1), (6, 7)], [3, 4]
    ctrl = asap.ShapeController(rest, servoed, asap.Rig(grippers=grippers))
    lengths = [np.hypot(*(rest[j] - rest[i])) for i, j in grippers]
    poses = np.array([asap.gripper_pose(rest[i], rest[j]) for i, j in grippers])

    def servoed_at(p):
        p = p.reshape(-1, 3)
        held = np.vstack([asap.gripped_nodes_from_pose(p[h], lengths[h]) for h in range(2)])
        return minimised_equilibrium(rest, [0, 1, 6, 7], held)[servoed]

    J_fd = central_difference(servoed_at, poses.ravel(), 1e-3)
    # central differences of the pose -> node map have an O(h^2) error in beta
    np.testing.assert_allclose(ctrl.jacobian(poses), J_fd, atol=1e-5)


@pytest.mark.parametrize("gain", [1.0, [1.0, 1.0, 0.5]])
def test_law_13_drives_a_servoed_node_to_its_target(gain):
    n = 12
    rest = _curved(n)
    ctrl = asap.ShapeController(
        rest, [n // 2], asap.Rig(grippers=[(n - 2, n - 1)], anchored=[0]), gain=gain
    )
    plant = asap.ASAPRod(rest, [n - 2, n - 1, 0])
    lg = np.hypot(*(rest[n - 1] - rest[n - 2]))
    pose = asap.gripper_pose(rest[n - 2], rest[n - 1])

    def servoed_at(p):
        shape = plant.equilibrium(np.vstack([asap.gripped_nodes_from_pose(p, lg), rest[:1]]))
        assert np.allclose(shape[0], rest[0])
        return shape[n // 2]

    target = servoed_at(pose + [-0.15, 0.1, 0.4])  # reachable by construction
    dt, errors = 0.2, []
    for _ in range(200):
        e = servoed_at(pose) - target
        errors.append(np.linalg.norm(e))
        v = ctrl.velocity(servoed_at(pose)[None], target[None], gripper_poses=pose[None])
        assert v.shape == (1, 3)
        pose = pose + dt * v[0]
    errors = np.array(errors)
    assert errors[0] > 0.05
    assert errors[-1] < 1e-9
    # near the target the plant is linear in the pose: the rate tends to 1 - k dt
    if np.ndim(gain) == 0:
        tail = errors[(errors < 1e-4) & (errors > 1e-11)]
        assert tail.size > 20
        np.testing.assert_allclose(tail[1:] / tail[:-1], 1 - dt, rtol=1e-3)


# --------------------------------------------------------------------------
# ShapeController details
# --------------------------------------------------------------------------


def test_velocity_shapes_and_zero_error():
    rest = _curved(10)
    c11 = asap.ShapeController(rest, [3, 6], asap.Rig(gripped=[0, 5, 9]))
    q_s = rest[[3, 6]]
    v = c11.velocity(q_s + 0.01, q_s)
    assert v.shape == (3, 2)
    np.testing.assert_array_equal(c11.velocity(q_s, q_s), np.zeros((3, 2)))
    np.testing.assert_allclose(c11.velocity((q_s + 0.01).ravel(), q_s.ravel()), v)  # flat stacking
    assert c11.jacobian() is c11.J_sg and c11.J_sg.shape == (4, 6)
    c13 = asap.ShapeController(rest, [3, 6], asap.Rig(grippers=[(0, 1), (8, 9)]))
    poses = np.array([asap.gripper_pose(rest[0], rest[1]), asap.gripper_pose(rest[8], rest[9])])
    w = c13.velocity(q_s + 0.01, q_s, gripper_poses=poses)
    assert w.shape == (2, 3)
    np.testing.assert_array_equal(c13.velocity(q_s, q_s, gripper_poses=poses), np.zeros((2, 3)))


@given(k=st.floats(0.01, 100.0), seed=st.integers(0, 1000))
def test_scalar_gain_equals_its_matrix(k, seed):
    rng = np.random.default_rng(seed)
    rest = _curved(10)
    q_s, q_sd = rest[[2, 7]] + 0.05 * rng.standard_normal((2, 2)), rest[[2, 7]]
    v_scalar = asap.ShapeController(rest, [2, 7], asap.Rig(gripped=[0, 9]), gain=k).velocity(
        q_s, q_sd
    )
    v_matrix = asap.ShapeController(
        rest, [2, 7], asap.Rig(gripped=[0, 9]), gain=k * np.eye(4)
    ).velocity(q_s, q_sd)
    v_diag = asap.ShapeController(rest, [2, 7], asap.Rig(gripped=[0, 9]), gain=[k] * 4).velocity(
        q_s, q_sd
    )
    v_unit = asap.ShapeController(rest, [2, 7], asap.Rig(gripped=[0, 9])).velocity(q_s, q_sd)
    np.testing.assert_allclose(v_matrix, v_scalar, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(v_diag, v_scalar, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(v_scalar, k * v_unit, rtol=1e-10, atol=1e-15)


def test_matrix_gains_weight_the_velocity():
    rng = np.random.default_rng(7)
    rest = _curved(10)
    M = asap.ASAPModel(rest)
    e = 0.05 * rng.standard_normal((2, 2))
    # law (11): v = -K J^+ e with a non-uniform (symmetric positive definite) gain
    K = np.diag([1.0, 2.0, 3.0, 4.0]) + 0.3 * (np.eye(4, k=1) + np.eye(4, k=-1))
    ctrl = asap.ShapeController(rest, [2, 7], asap.Rig(gripped=[0, 9]), gain=K)
    J = asap.servo_jacobian(M, [0, 9], [2, 7])
    np.testing.assert_allclose(
        ctrl.velocity(rest[[2, 7]] + e, rest[[2, 7]]).ravel(), -K @ np.linalg.pinv(J) @ e.ravel()
    )
    # law (13): v = -K J_sp^+ e, K weighting translation and rotation differently
    Kp = np.diag([1.0, 1.0, 0.2])
    ctrl13 = asap.ShapeController(
        rest, [4], asap.Rig(grippers=[(8, 9)], anchored=[0]), gain=[1.0, 1.0, 0.2]
    )
    pose = asap.gripper_pose(rest[8], rest[9])
    lg = np.hypot(*(rest[9] - rest[8]))
    J_sp = asap.servo_jacobian(M, [8, 9, 0], [4])[:, :4] @ asap.gripper_jacobian(pose[2], lg)
    v = ctrl13.velocity(rest[[4]] + e[:1], rest[[4]], gripper_poses=[pose])
    np.testing.assert_allclose(v.ravel(), -Kp @ np.linalg.pinv(J_sp) @ e[0], atol=1e-12)


def test_rows_follow_servoed_and_columns_follow_gripped():
    rest = polyline_points(
        [0.3, -0.2, 0.5, 0.1, -0.4, 0.2, 0.3, -0.1, 0.2], [1.0] * 10, 0.2, (0, 0)
    )
    servoed, gripped = [2, 5, 8], [0, 4, 10]
    J = asap.ShapeController(rest, servoed, asap.Rig(gripped=gripped)).J_sg
    ps, pg = [2, 0, 1], [1, 2, 0]
    Jp = asap.ShapeController(
        rest, [servoed[i] for i in ps], asap.Rig(gripped=[gripped[i] for i in pg])
    ).J_sg
    np.testing.assert_allclose(Jp, J[dofs(ps)][:, dofs(pg)], atol=1e-12)
    assert not np.allclose(Jp, J)  # the permutation is visible


def test_anchored_nodes_are_held_still_but_not_commanded():
    n = 9
    rest = _curved(n)
    servoed, gripped, anchored = [2, 6], [0, n - 1], [4]
    ctrl = asap.ShapeController(rest, servoed, asap.Rig(gripped=gripped, anchored=anchored))
    v = ctrl.velocity(rest[servoed] + 0.01, rest[servoed])
    assert v.shape == (2, 2)  # one row per gripped node; none for the anchor
    M = asap.ASAPModel(rest)
    np.testing.assert_allclose(
        ctrl.J_sg, asap.servo_jacobian(M, gripped + anchored, servoed)[:, :4], atol=1e-12
    )
    free_ctrl = asap.ShapeController(rest, servoed, asap.Rig(gripped=gripped))
    assert np.abs(ctrl.J_sg - free_ctrl.J_sg).max() > 1e-2  # the anchor changes J
    # independent check: differences of the minimised equilibrium with the anchor held at rest
    held = gripped + anchored

    def servoed_at(qg):
        return minimised_equilibrium(rest, held, np.vstack([qg.reshape(-1, 2), rest[anchored]]))[
            servoed
        ]

    h = 0.05
    J_fd = np.column_stack(
        [
            (servoed_at(rest[gripped].ravel() + h * np.eye(4)[j]) - rest[servoed]).ravel() / h
            for j in range(4)
        ]
    )
    np.testing.assert_allclose(ctrl.J_sg, J_fd, atol=1e-6)


def test_ring_controller():
    rest = ring_points(12, 2.0, 0.2, 11, (1.0, 1.0))
    gripped, servoed = [0, 4, 8], [2, 10]
    ctrl = asap.ShapeController(rest, servoed, asap.Rig(gripped=gripped, closed=True))
    M = asap.ASAPModel(rest, closed=True)
    np.testing.assert_allclose(ctrl.J_sg, asap.servo_jacobian(M, gripped, servoed))
    # the open rod through the same nodes behaves differently (no closing triads)
    open_ctrl = asap.ShapeController(rest, servoed, asap.Rig(gripped=gripped))
    assert np.abs(open_ctrl.J_sg - ctrl.J_sg).max() > 1e-3


# --------------------------------------------------------------------------
# pose feature: the pose [x, y, beta] of the point between two servoed nodes
# --------------------------------------------------------------------------


def test_pose_feature_error_and_jacobian():
    n = 12
    rest = _curved(n)
    servoed = [5, 6]
    ctrl = asap.ShapeController(rest, servoed, asap.Rig(gripped=[0, n - 1]), feature="pose")
    assert ctrl.n_features == 3
    plant = asap.ASAPRod(rest, [0, n - 1])
    q_g = rest[[0, n - 1]] + [[0.05, -0.1], [0.1, 0.2]]
    q_s = plant.equilibrium(q_g)[servoed]
    mid, d = (q_s[0] + q_s[1]) / 2, q_s[1] - q_s[0]
    beta = np.arctan2(d[1], d[0])
    target = np.array(
        [0.1, 0.2, beta - 2 * np.pi + 0.3]
    )  # the angle error is wrapped: 2 pi apart is 0.3 away
    np.testing.assert_allclose(
        ctrl.error(q_s, target), [mid[0] - 0.1, mid[1] - 0.2, -0.3], atol=1e-12
    )
    # the Jacobian is d(pose)/d(q_g) through the plant
    J = ctrl.jacobian(q_s=q_s)
    assert J.shape == (3, 4)

    def pose_at(qg):
        s = plant.equilibrium(qg.reshape(-1, 2))[servoed]
        return asap.point_pose(s[0], s[1])

    np.testing.assert_allclose(J, central_difference(pose_at, q_g.ravel(), 1e-6), atol=1e-7)


def test_pose_feature_law_11_converges_to_a_reachable_pose():
    n = 12
    rest = _curved(n)
    servoed = [6, 7]
    ctrl = asap.ShapeController(
        rest, servoed, asap.Rig(gripped=[0, n - 1], anchored=[3]), feature="pose"
    )
    plant = asap.ASAPRod(rest, [0, n - 1, 3])
    q_g = rest[[0, n - 1]].copy()
    anchor = rest[[3]]

    def pose_at(qg):
        s = plant.equilibrium(np.vstack([qg, anchor]))[servoed]
        return asap.point_pose(s[0], s[1])

    target = pose_at(q_g + [[0.1, -0.05], [-0.1, 0.15]])
    errs = []
    for _ in range(150):
        q_s = plant.equilibrium(np.vstack([q_g, anchor]))[servoed]
        errs.append(np.linalg.norm(ctrl.error(q_s, target)))
        q_g = q_g + 0.2 * ctrl.velocity(q_s, target)
    assert errs[0] > 0.01 and errs[-1] < 1e-9


# --------------------------------------------------------------------------
# the lean per-step path of velocity() against the plain pseudo-inverse
# --------------------------------------------------------------------------


def _reference_velocity(ctrl, q_s, q_sd, poses=None):
    """-K J^+ e from the public pieces, with numpy's own pinv (no lean path involved)."""
    J = ctrl.jacobian(poses)
    e = (np.asarray(q_s, float) - np.asarray(q_sd, float)).ravel()
    return -(ctrl.gain @ (np.linalg.pinv(J) @ e))


@pytest.mark.parametrize("servoed", [[4, 9], [3, 7, 10], [2, 5, 8, 11]])
@pytest.mark.parametrize("law", [11, 13])
@pytest.mark.parametrize("gain", [0.7, "diag"])
def test_lean_velocity_equals_the_pseudo_inverse_law(servoed, law, gain):
    rest = _curved(14)
    kw = dict(gripped=[0, 13]) if law == 11 else dict(grippers=[(12, 13)], anchored=[0, 1])
    size = 4 if law == 11 else 3
    g = np.linspace(0.5, 1.5, size) if gain == "diag" else gain
    ctrl = asap.ShapeController(rest, servoed, asap.Rig(**kw), gain=g)
    if law == 11 or gain != "diag":
        assert ctrl._step is not None  # the set-ups the lean path is for
    rng = np.random.default_rng(len(servoed) + law)
    for _ in range(50):
        q_s = rest[servoed] + 0.1 * rng.standard_normal((len(servoed), 2))
        q_sd = rest[servoed] + 0.1 * rng.standard_normal((len(servoed), 2))
        poses = None if law == 11 else rng.normal(size=(1, 3)) * [0.5, 0.5, 4.0]
        v = ctrl.velocity(q_s, q_sd, poses)
        assert v.shape == ((2, 2) if law == 11 else (1, 3))
        np.testing.assert_allclose(
            v.ravel(), _reference_velocity(ctrl, q_s, q_sd, poses), rtol=1e-9, atol=1e-12
        )
        # other valid spellings of the same input (lists, flat stacking) take the checked path: same answer
        v2 = ctrl.velocity(q_s.tolist(), q_sd.ravel(), None if poses is None else poses.tolist())
        np.testing.assert_allclose(v2, v, rtol=1e-9, atol=1e-13)


def test_lean_velocity_rejects_what_the_checked_path_rejects():
    rest = _curved(14)
    for kw, poses in (
        (dict(gripped=[0, 13]), None),
        (dict(grippers=[(12, 13)], anchored=[0, 1]), np.zeros((1, 3))),
    ):
        ctrl = asap.ShapeController(rest, [4, 9], asap.Rig(**kw))
        q = rest[[4, 9]].copy()
        for bad in (np.nan, np.inf, -np.inf):
            b = q.copy()
            b[1, 0] = bad
            with pytest.raises(ValueError, match="NaN or infinite"):
                ctrl.velocity(b, q, poses)
            with pytest.raises(ValueError, match="NaN or infinite"):
                ctrl.velocity(q, b, poses)
        with pytest.raises(ValueError, match="must hold 2 points"):
            ctrl.velocity(q[:1], q[:1], poses)
        if poses is not None:
            for k in range(3):
                p = poses.copy()
                p[0, k] = np.nan
                with pytest.raises(ValueError, match="NaN or infinite"):
                    ctrl.velocity(q, q, p)
            with pytest.raises(ValueError, match="shape"):
                ctrl.velocity(q, q, np.zeros((2, 3)))


def test_lean_law_13_falls_back_when_the_rotation_column_is_in_the_translation_span():
    # a J_sg whose rotation columns a, b lie in range(T): J_sp is rank 2 for every beta, so the
    # lean step must decline (return None) and leave J_sp^+ to the checked SVD path
    from types import SimpleNamespace

    from asap.control import OfflineStep
    from asap.features import Positions

    rng = np.random.default_rng(3)
    T = rng.standard_normal((4, 2))
    D = T @ rng.standard_normal((2, 2))  # J1 - J2 in range(T)
    J_sg = np.hstack([(T + D) / 2, (T - D) / 2])
    rig = asap.Rig(grippers=[(12, 13)], anchored=[0, 1])
    source = SimpleNamespace(J_sg=J_sg, rig=rig, servoed=(4, 9), grip_lengths=np.array([0.1]))
    step = OfflineStep.build(source, Positions(2), 0.8 * np.eye(3))
    assert step is not None
    q_s = np.zeros((2, 2))
    q_sd = q_s + 0.05
    for beta in (0.0, 0.7, -2.0):
        poses = np.array([[0.1, 0.2, beta]])
        J = J_sg @ asap.gripper_poses_jacobian(poses, [0.1])
        assert np.linalg.matrix_rank(J) == 2
        assert step(q_s, q_sd, poses) is None
    # and where J_sp has full rank, the step is the pseudo-inverse law
    full = SimpleNamespace(
        J_sg=rng.standard_normal((4, 4)), rig=rig, servoed=(4, 9), grip_lengths=np.array([0.1])
    )
    step = OfflineStep.build(full, Positions(2), 0.8 * np.eye(3))
    poses = np.array([[0.1, 0.2, 0.7]])
    J = full.J_sg @ asap.gripper_poses_jacobian(poses, [0.1])
    expected = -0.8 * np.linalg.pinv(J) @ (q_s - q_sd).ravel()
    np.testing.assert_allclose(step(q_s, q_sd, poses).ravel(), expected, rtol=1e-9, atol=1e-12)


# --------------------------------------------------------------------------
# points between nodes: rod_points, points_at and weights=
# --------------------------------------------------------------------------


def test_rod_points_and_points_at_interpolate_between_the_two_closest_nodes():
    q = np.random.default_rng(0).standard_normal((12, 2))
    at = [2.25, 5.0, 7.5, 11.0, 0.0]
    nodes, W = asap.rod_points(at, 12)
    assert nodes == [0, 2, 3, 5, 7, 8, 11]
    expected = np.array([0.75 * q[2] + 0.25 * q[3], q[5], 0.5 * q[7] + 0.5 * q[8], q[11], q[0]])
    np.testing.assert_allclose(W @ q[nodes], expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(asap.points_at(q, at), expected, rtol=0, atol=1e-15)
    np.testing.assert_allclose(W.sum(axis=1), 1.0)  # each point is on the segment between its nodes
    # two points on one segment share its nodes
    nodes2, W2 = asap.rod_points([3.2, 3.7], 12)
    assert nodes2 == [3, 4] and W2.shape == (2, 2)


@pytest.mark.parametrize(
    "at, match",
    [
        ([], "non-empty"),
        ([1.0, np.nan], "NaN"),
        ([-0.1], "on the rod"),
        ([11.5], "on the rod"),
        ([[1.0, 2.0]], "list"),
    ],
)
def test_rod_points_rejects_bad_positions(at, match):
    with pytest.raises(ValueError, match=match):
        asap.rod_points(at, 12)
    with pytest.raises(ValueError, match=match):
        asap.points_at(np.zeros((12, 2)) + np.arange(12)[:, None], at)


def test_weighted_points_jacobian_is_the_derivative_of_the_points():
    rest = _curved(16)
    at = [4.3, 8.0, 10.6]
    nodes, W = asap.rod_points(at, 16)
    gripped = [0, 15]
    ctrl = asap.ShapeController(rest, nodes, asap.Rig(gripped=gripped), weights=W)
    plant = asap.ASAPRod(rest, gripped)
    q_g = rest[gripped] + [[0.05, -0.02], [-0.1, 0.07]]

    def points(x):
        return asap.points_at(plant.equilibrium(x.reshape(-1, 2)), at).ravel()

    J_fd = central_difference(points, q_g.ravel(), 1e-6)
    np.testing.assert_allclose(ctrl.jacobian(), J_fd, rtol=1e-6, atol=1e-8)
    assert ctrl.n_features == 6 and ctrl.sensed_nodes == len(nodes)
    q = plant.equilibrium(q_g)
    np.testing.assert_allclose(ctrl.points(q[nodes]), asap.points_at(q, at))
    np.testing.assert_allclose(
        ctrl.error(q[nodes], asap.points_at(rest, at)),
        (asap.points_at(q, at) - asap.points_at(rest, at)).ravel(),
    )


def test_law_11_servoes_points_between_nodes_at_the_exact_rate():
    # two points between nodes, two position grippers: J is 4 x 4 and invertible, so on the
    # linear ASAP plant the error of the points shrinks by exactly (1 - k dt) per step
    rest = _curved(16)
    at = [5.4, 9.7]
    nodes, W = asap.rod_points(at, 16)
    k, dt = 1.5, 0.1
    ctrl = asap.ShapeController(rest, nodes, asap.Rig(gripped=[0, 15]), gain=k, weights=W)
    plant = asap.ASAPRod(rest, [0, 15])
    target = asap.points_at(rest, at) + [[0.03, -0.05], [-0.04, 0.02]]
    q_g = rest[[0, 15]].copy()
    errs = []
    for _ in range(30):
        q = plant.equilibrium(q_g)
        errs.append(np.linalg.norm(asap.points_at(q, at) - target))
        q_g = q_g + dt * ctrl.velocity(q[nodes], target)
    np.testing.assert_allclose(np.array(errs[1:]) / np.array(errs[:-1]), 1 - k * dt, rtol=1e-8)


@pytest.mark.parametrize("at", [[17.25], [12.5, 21.8]])
def test_law_13_servoes_points_between_nodes_on_the_arap_rod(at):
    # a target made by the plant itself (an equilibrium with the gripper moved and turned);
    # the ASAP Jacobian is not the ARAP one, so the error shrinks fast, then slowly
    rest = asap.straight_rod(30, 0.6, angle=np.pi / 2)
    nodes, W = asap.rod_points(at, 30)
    ctrl = asap.ShapeController(
        rest, nodes, asap.Rig(grippers=[(28, 29)], anchored=[0, 1]), weights=W
    )
    plant = asap.ARAPRod(rest, [0, 1, 28, 29])
    # a reachable target: the points of an equilibrium with the gripper moved and turned
    pose = asap.gripper_pose(rest[28], rest[29]) + [0.03, -0.02, 0.2]
    seg = 0.6 / 29
    goal = plant.equilibrium(np.vstack([rest[[0, 1]], asap.gripped_nodes_from_pose(pose, seg)]))
    target = asap.points_at(goal, at)
    plant.reset()
    rec = asap.simulate(ctrl, plant, target, dt=0.1, steps=400, tol=1e-5)
    assert rec.errors.shape[1] == 2 * len(at)
    pe = rec.point_errors().max(axis=1)
    assert pe[0] > 0.05 and pe[-1] < 3e-4 and pe[-1] < pe[0] / 200, pe[[0, -1]]
    np.testing.assert_allclose(asap.points_at(rec.shapes[-1], at), target, atol=3e-4)


def test_weights_are_checked():
    rest = _curved(16)
    nodes, W = asap.rod_points([4.5, 9.5], 16)
    kw = dict(rig=asap.Rig(gripped=[0, 15]))
    with pytest.raises(ValueError, match=r"\(p, 4\) matrix"):
        asap.ShapeController(rest, nodes, weights=W[:, :3], **kw)
    with pytest.raises(ValueError, match="NaN or infinite"):
        asap.ShapeController(rest, nodes, weights=np.where(W > 0, np.nan, 0.0), **kw)
    with pytest.raises(ValueError, match="all zero"):
        asap.ShapeController(rest, nodes, weights=np.vstack([W, np.zeros(4)]), **kw)
    with pytest.raises(ValueError, match="feature='position'"):
        asap.ShapeController(rest, [4, 5], weights=[[0.5, 0.5]], feature="pose", **kw)
    ctrl = asap.ShapeController(rest, nodes, weights=W, **kw)
    with pytest.raises(ValueError, match="must hold 2 points"):
        ctrl.velocity(rest[nodes], rest[nodes])  # one target per point, not per node
