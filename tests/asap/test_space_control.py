"""Laws (11) and (13) in 3-D (asap.space.control): the planar law in the plane, convergence on
the model's own rod, rigid motions, units, the bounded command and bad input."""

from __future__ import annotations

import numpy as np
import pytest

import asap
from asap.space import ASAPModel3D
from asap.space.control import ASAPRod3D, ShapeController3D, limit_command_3d


def embed(c2: np.ndarray) -> np.ndarray:
    return np.c_[c2, np.zeros(len(c2))]


def rodrigues(w) -> np.ndarray:
    """The rotation by the rotation vector ``w`` (angle |w| about w / |w|)."""
    w = np.asarray(w, float)
    angle = float(np.linalg.norm(w))
    if angle == 0.0:
        return np.eye(3)
    x, y, z = w / angle
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * K @ K


def helix(n: int = 14) -> np.ndarray:
    t = np.linspace(0.0, 3.0, n)
    return np.c_[0.3 * np.cos(t), 0.3 * np.sin(t), 0.1 * t]


def move_grippers(nodes: np.ndarray, twists: np.ndarray, dt: float) -> np.ndarray:
    """Each gripper's two nodes ``(n_e, 2, 3)`` moved rigidly by the twist ``[v, omega] dt``
    (the midpoint by ``v dt``, the nodes turned about it by ``omega dt``)."""
    out = np.empty_like(nodes)
    for h, (pair, tw) in enumerate(zip(nodes, twists)):
        c = pair.mean(axis=0)
        out[h] = c + dt * tw[:3] + (pair - c) @ rodrigues(dt * tw[3:]).T
    return out


R0 = rodrigues([0.4, -0.9, 0.3])
T0 = np.array([0.3, -1.2, 0.7])
PLANAR_TWIST = [0, 1, 5]  # v_x, v_y, omega_z of a 3-D twist
OUT_OF_PLANE = [2, 3, 4]  # v_z, omega_x, omega_y


# ------------------------------------------------------------------ the planar reduction


@pytest.mark.parametrize(
    "c2, twist, gripped, anchored, servoed, closed",
    [
        (asap.straight_rod(12, 1.0, angle=0.3), 0.0, [0, 11], [], [4, 8], False),
        (asap.arc_rod(13, 1.0, 2.0), 1.0, [0, 6, 12], [], [3, 9], False),
        (asap.arc_rod(14, 1.0, 1.5), 2.0, [13, 7], [0], [4, 10], False),
        (asap.ring_rod(12, 1.0), 1.0, [0, 3, 7], [], [2, 5, 10], True),
    ],
)
def test_law_11_in_the_plane_is_the_planar_law(c2, twist, gripped, anchored, servoed, closed):
    rng = np.random.default_rng(1)
    gain = 1.7
    planar = asap.ShapeController(
        c2, servoed, asap.Rig(gripped=gripped, anchored=anchored, closed=closed), gain=gain
    )
    ctrl = ShapeController3D(
        embed(c2),
        servoed,
        gripped=gripped,
        anchored=anchored,
        closed=closed,
        twist=twist,
        gain=gain,
    )
    q_s = c2[servoed] + 0.02 * rng.standard_normal((len(servoed), 2))
    q_sd = c2[servoed] + 0.02 * rng.standard_normal((len(servoed), 2))
    v2 = planar.velocity(q_s, q_sd)
    v3 = ctrl.velocity(embed(q_s), embed(q_sd))
    assert v3.shape == (len(gripped), 3)
    assert ctrl.last_condition > ctrl.damping  # undamped, as the planar one
    assert np.abs(v2).max() > 1e-3
    np.testing.assert_allclose(v3[:, :2], v2, atol=1e-10)
    assert np.abs(v3[:, 2]).max() < 1e-12


@pytest.mark.parametrize(
    "c2, twist, grippers, anchored, servoed",
    [
        (asap.straight_rod(14, 1.0, angle=0.4), 0.0, [(0, 1), (12, 13)], [], [4, 9]),
        (asap.arc_rod(14, 1.0, 2.0), 1.0, [(12, 13)], [0, 1], [5, 9]),
        (asap.arc_rod(16, 1.2, -1.5), 1.0, [(1, 0), (14, 15)], [], [4, 8, 11]),
    ],
)
def test_law_13_in_the_plane_is_the_planar_law(c2, twist, grippers, anchored, servoed):
    rng = np.random.default_rng(2)
    gain = 0.8
    planar = asap.ShapeController(
        c2, servoed, asap.Rig(grippers=grippers, anchored=anchored), gain=gain
    )
    ctrl = ShapeController3D(
        embed(c2), servoed, grippers=grippers, anchored=anchored, twist=twist, gain=gain
    )
    # the grippers somewhere else in the plane, each holding its nodes at their rest distance
    poses = np.array([asap.gripper_pose(c2[i], c2[j]) for i, j in grippers])
    poses += rng.normal(0.0, [0.03, 0.03, 0.2], poses.shape)
    lengths = [np.linalg.norm(c2[j] - c2[i]) for i, j in grippers]
    nodes2 = np.array([asap.gripped_nodes_from_pose(p, l) for p, l in zip(poses, lengths)])
    q_s = c2[servoed] + 0.02 * rng.standard_normal((len(servoed), 2))
    q_sd = c2[servoed] + 0.02 * rng.standard_normal((len(servoed), 2))
    v2 = planar.velocity(q_s, q_sd, poses)
    v3 = ctrl.velocity(
        embed(q_s), embed(q_sd), np.concatenate([nodes2, np.zeros((*nodes2.shape[:2], 1))], 2)
    )
    assert v3.shape == (len(grippers), 6)
    assert ctrl.last_condition > ctrl.damping
    assert np.abs(v2).max() > 1e-3
    np.testing.assert_allclose(v3[:, PLANAR_TWIST], v2, atol=1e-10)
    assert np.abs(v3[:, OUT_OF_PLANE]).max() < 1e-12


# ------------------------------------------------------------------ the laws themselves


def test_law_11_is_minus_k_times_the_pseudo_inverse_of_J_sg_times_the_error():
    rng = np.random.default_rng(3)
    c = helix(12)
    ctrl = ShapeController3D(c, [3, 8], gripped=[0, 5, 11], twist=1.0, gain=2.5)
    q_s, q_sd = c[[3, 8]] + 0.01 * rng.standard_normal((2, 2, 3))
    e = (q_s - q_sd).ravel()
    np.testing.assert_allclose(ctrl.error(q_s, q_sd), e, atol=0)
    expected = -2.5 * np.linalg.pinv(ctrl.J_sg) @ e
    np.testing.assert_allclose(ctrl.velocity(q_s, q_sd).ravel(), expected, rtol=1e-10, atol=1e-14)
    # a diagonal gain multiplies each component of the command
    k = np.linspace(0.5, 2.0, 9)
    diag = ShapeController3D(c, [3, 8], gripped=[0, 5, 11], twist=1.0, gain=k)
    np.testing.assert_allclose(diag.velocity(q_s, q_sd).ravel(), k * expected / 2.5, rtol=1e-10)


def test_law_13_is_the_pseudo_inverse_of_J_sp_and_never_spins_a_gripper_about_its_axis():
    rng = np.random.default_rng(4)
    c = helix(14)
    ctrl = ShapeController3D(c, [4, 9], grippers=[(0, 1), (12, 13)], twist=1.0, gain=1.5)
    nodes = ctrl.grip_nodes(c + 0.01 * rng.standard_normal(c.shape))
    q_s, q_sd = c[[4, 9]] + 0.01 * rng.standard_normal((2, 2, 3))
    J = ctrl.jacobian(nodes)
    assert J.shape == (6, 12)
    # the spin about each gripper's axis moves no node: J_sp has a zero column combination
    for h, (g1, g2) in enumerate(nodes):
        spin = np.zeros(12)
        spin[6 * h + 3 : 6 * h + 6] = g2 - g1
        assert np.abs(J @ spin).max() < 1e-14
    v = ctrl.velocity(q_s, q_sd, nodes)
    e = (q_s - q_sd).ravel()
    np.testing.assert_allclose(v.ravel(), -1.5 * np.linalg.pinv(J, rcond=1e-10) @ e, atol=1e-12)
    axes = nodes[:, 1] - nodes[:, 0]
    assert np.abs(np.einsum("hi,hi->h", v[:, 3:], axes)).max() < 1e-14
    # the condition is that of the five motions each gripper can make, not 0
    assert 1e-3 < ctrl.last_condition < 1.0
    np.testing.assert_allclose(ctrl.velocity(q_s, q_sd, nodes.reshape(4, 3)), v, atol=0)


# ------------------------------------------------------------------ closing the loop


def _errors_law_11(model, gripped, anchored, servoed, steps, dt=0.1, gain=1.0, seed=0):
    rng = np.random.default_rng(seed)
    rod = ASAPRod3D(model, list(gripped) + list(anchored))
    ctrl = ShapeController3D(model, servoed, gripped=gripped, anchored=anchored, gain=gain)
    c = model.rest
    q_g, q_a = c[gripped].copy(), c[anchored].reshape(-1, 3)
    goal = q_g + 0.03 * rng.standard_normal(q_g.shape)  # reachable: a shape of this rod
    q_sd = rod.equilibrium(np.vstack([goal, q_a]))[servoed]
    errors = []
    for _ in range(steps):
        q_s = rod.equilibrium(np.vstack([q_g, q_a]))[servoed]
        errors.append(np.linalg.norm(q_s - q_sd))
        q_g = q_g + dt * ctrl.velocity(q_s, q_sd)
    return np.array(errors)


@pytest.mark.parametrize(
    "model, gripped, anchored, servoed",
    [
        (ASAPModel3D(embed(asap.straight_rod(12, 1.0)) @ R0.T), [0, 11], [], [4, 8]),
        (ASAPModel3D(helix(14), twist=1.0), [0, 7, 13], [], [3, 10]),
        (ASAPModel3D(helix(14), twist=0.5), [13], [0, 1, 2], [7]),
    ],
)
def test_law_11_converges_on_the_models_own_rod_at_the_exact_rate(
    model, gripped, anchored, servoed
):
    # 3 n_s <= 3 n_g and J_sg of full row rank: J_sg J_sg^+ = I, so e_{k+1} = (1 - k dt) e_k
    errors = _errors_law_11(model, gripped, anchored, servoed, steps=300)
    assert errors[0] > 1e-3
    assert errors[-1] < 1e-6
    np.testing.assert_allclose(errors, 0.9 ** np.arange(300) * errors[0], rtol=1e-6, atol=1e-13)


def _errors_law_13(model, grippers, anchored, servoed, steps, dt=0.1, seed=0):
    rng = np.random.default_rng(seed)
    held = [i for p in grippers for i in p]
    rod = ASAPRod3D(model, held + list(anchored))
    ctrl = ShapeController3D(model, servoed, grippers=grippers, anchored=anchored)
    c = model.rest
    nodes = c[np.array(grippers)]  # (n_e, 2, 3)
    q_a = c[anchored].reshape(-1, 3)
    move = np.c_[
        0.03 * rng.standard_normal((len(grippers), 3)),
        0.3 * rng.standard_normal((len(grippers), 3)),
    ]
    goal = move_grippers(nodes, move, 1.0)  # a reachable shape: the grippers moved rigidly
    q_sd = rod.equilibrium(np.vstack([goal.reshape(-1, 3), q_a]))[servoed]
    errors, lengths = [], []
    for _ in range(steps):
        q_s = rod.equilibrium(np.vstack([nodes.reshape(-1, 3), q_a]))[servoed]
        errors.append(np.linalg.norm(q_s - q_sd))
        nodes = move_grippers(nodes, ctrl.velocity(q_s, q_sd, nodes), dt)
        lengths.append(np.linalg.norm(nodes[:, 1] - nodes[:, 0], axis=1))
    return np.array(errors), np.array(lengths)


@pytest.mark.parametrize(
    "model, grippers, anchored, servoed",
    [
        # two pose grippers, fewer servoed coordinates than gripper motions
        (ASAPModel3D(embed(asap.straight_rod(14, 1.0)) @ R0.T), [(0, 1), (12, 13)], [], [4, 9]),
        # one pose gripper and a clamped end, more servoed coordinates than its five motions
        (ASAPModel3D(helix(14), twist=1.0), [(12, 13)], [0, 1], [6, 9]),
        (ASAPModel3D(helix(12), twist=2.0), [(0, 1), (10, 11)], [], [4, 7]),
    ],
)
def test_law_13_converges_on_the_models_own_rod(model, grippers, anchored, servoed):
    errors, lengths = _errors_law_13(model, grippers, anchored, servoed, steps=300)
    assert errors[0] > 1e-2
    assert errors[-1] < 1e-6
    assert errors[-1] < 1e-5 * errors[0]
    # monotone: every step brings the servoed nodes closer to their targets
    assert np.all(np.diff(errors) <= 1e-12)
    rest_lengths = np.linalg.norm(np.diff(model.rest[np.array(grippers)], axis=1)[:, 0], axis=1)
    np.testing.assert_allclose(lengths, np.broadcast_to(rest_lengths, lengths.shape), rtol=1e-12)


# ------------------------------------------------------------------ rigid motions and units


def test_turning_and_moving_the_rod_and_the_targets_turns_the_law_11_command():
    rng = np.random.default_rng(5)
    c, gripped, servoed = helix(13), [0, 6, 12], [3, 9]
    q_s, q_sd = c[servoed] + 0.02 * rng.standard_normal((2, 2, 3))
    v = ShapeController3D(c, servoed, gripped=gripped, twist=1.0).velocity(q_s, q_sd)
    moved = ShapeController3D(c @ R0.T + T0, servoed, gripped=gripped, twist=1.0)
    v_moved = moved.velocity(q_s @ R0.T + T0, q_sd @ R0.T + T0)
    assert np.abs(v).max() > 1e-3
    np.testing.assert_allclose(v_moved, v @ R0.T, atol=1e-10)


@pytest.mark.parametrize("servoed", [[4, 8], [3, 6, 9]])
def test_turning_and_moving_the_rod_and_the_targets_turns_the_law_13_twist(servoed):
    rng = np.random.default_rng(6)
    c, grippers = helix(13), [(0, 1), (11, 12)]
    shape = c + 0.01 * rng.standard_normal(c.shape)
    q_sd = c[servoed] + 0.02 * rng.standard_normal((len(servoed), 3))
    ctrl = ShapeController3D(c, servoed, grippers=grippers, twist=1.0)
    v = ctrl.velocity(shape[servoed], q_sd, ctrl.grip_nodes(shape))
    moved = ShapeController3D(c @ R0.T + T0, servoed, grippers=grippers, twist=1.0)
    shape2 = shape @ R0.T + T0
    v_moved = moved.velocity(shape2[servoed], q_sd @ R0.T + T0, moved.grip_nodes(shape2))
    assert np.abs(v).max() > 1e-3
    np.testing.assert_allclose(v_moved[:, :3], v[:, :3] @ R0.T, atol=1e-10)
    np.testing.assert_allclose(v_moved[:, 3:], v[:, 3:] @ R0.T, atol=1e-10)


@pytest.mark.parametrize("scale", [3.0, 0.01])
def test_scaling_the_rod_scales_the_velocities_and_keeps_the_angular_rates(scale):
    rng = np.random.default_rng(7)
    c = helix(14)
    shape = c + 0.01 * rng.standard_normal(c.shape)
    q_sd = c + 0.02 * rng.standard_normal(c.shape)
    # law (11): J_sg has no unit, e_s is in metres
    s11 = [3, 10]
    a = ShapeController3D(c, s11, gripped=[0, 7, 13], twist=1.0)
    b = ShapeController3D(scale * c, s11, gripped=[0, 7, 13], twist=1.0)
    v = a.velocity(shape[s11], q_sd[s11])
    np.testing.assert_allclose(
        b.velocity(scale * shape[s11], scale * q_sd[s11]), scale * v, rtol=1e-8
    )
    # law (13), one gripper and a clamped end: J_sp has full column rank (five motions, six
    # servoed coordinates), so the command is unique and v scales while omega does not. The
    # rotation columns of J_sp carry a length, so its condition, and with it the damped
    # inverse's threshold, changes with the scale: the plain law is compared (damping=0)
    s13 = [6, 9]
    kw = dict(grippers=[(12, 13)], anchored=[0, 1], twist=1.0, damping=0.0)
    a = ShapeController3D(c, s13, **kw)
    b = ShapeController3D(scale * c, s13, **kw)
    nodes = a.grip_nodes(shape)
    w = a.velocity(shape[s13], q_sd[s13], nodes)
    assert np.linalg.matrix_rank(a.jacobian(nodes), tol=1e-8) == 5
    w_scaled = b.velocity(scale * shape[s13], scale * q_sd[s13], scale * nodes)
    assert np.abs(w[:, 3:]).max() > 1e-2
    np.testing.assert_allclose(w_scaled[:, :3], scale * w[:, :3], rtol=1e-7)
    np.testing.assert_allclose(w_scaled[:, 3:], w[:, 3:], rtol=1e-7)


# ------------------------------------------------------------------ the bounded command


def _assert_same_direction(bounded: np.ndarray, free: np.ndarray, factor: float) -> None:
    np.testing.assert_allclose(bounded, factor * free, rtol=1e-12, atol=1e-15)


def test_a_bounded_law_11_command_keeps_its_direction_and_its_speed_limit():
    rng = np.random.default_rng(8)
    c = helix(12)
    q_s, q_sd = c[[3, 8]] + 0.05 * rng.standard_normal((2, 2, 3))
    free = ShapeController3D(c, [3, 8], gripped=[0, 5, 11], twist=1.0).velocity(q_s, q_sd)
    fastest = np.linalg.norm(free, axis=1).max()
    limit = 0.3 * fastest
    bounded = ShapeController3D(
        c, [3, 8], gripped=[0, 5, 11], twist=1.0, max_speed=limit, max_rate=1e-9
    ).velocity(q_s, q_sd)
    assert np.linalg.norm(bounded, axis=1).max() <= limit * (1 + 1e-12)
    _assert_same_direction(bounded, free, limit / fastest)  # max_rate has no say in law (11)
    loose = ShapeController3D(c, [3, 8], gripped=[0, 5, 11], twist=1.0, max_speed=2 * fastest)
    np.testing.assert_allclose(loose.velocity(q_s, q_sd), free, atol=0)


@pytest.mark.parametrize("which", ["speed", "rate", "both"])
def test_a_bounded_law_13_command_keeps_its_direction_and_both_limits(which):
    rng = np.random.default_rng(9)
    c = helix(14)
    shape = c + 0.02 * rng.standard_normal(c.shape)
    q_sd = c[[4, 9]] + 0.05 * rng.standard_normal((2, 3))
    kw = dict(grippers=[(0, 1), (12, 13)], twist=1.0)
    ctrl = ShapeController3D(c, [4, 9], **kw)
    nodes = ctrl.grip_nodes(shape)
    free = ctrl.velocity(shape[[4, 9]], q_sd, nodes)
    speed = np.linalg.norm(free[:, :3], axis=1).max()
    rate = np.linalg.norm(free[:, 3:], axis=1).max()
    max_speed = 0.5 * speed if which != "rate" else 10 * speed
    max_rate = 0.2 * rate if which != "speed" else 10 * rate
    bounded = ShapeController3D(c, [4, 9], max_speed=max_speed, max_rate=max_rate, **kw).velocity(
        shape[[4, 9]], q_sd, nodes
    )
    assert np.linalg.norm(bounded[:, :3], axis=1).max() <= max_speed * (1 + 1e-12)
    assert np.linalg.norm(bounded[:, 3:], axis=1).max() <= max_rate * (1 + 1e-12)
    factor = {"speed": 0.5, "rate": 0.2, "both": min(0.5, 0.2)}[which]
    _assert_same_direction(bounded, free, factor)


def test_limit_command_3d_scales_the_whole_command_by_one_factor():
    v = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(limit_command_3d(v, 1.0), [[0.6, 0.8, 0.0], [0.0, 0.0, 0.2]])
    np.testing.assert_allclose(limit_command_3d(v, 10.0), v, atol=0)
    np.testing.assert_allclose(limit_command_3d(v, None, 1e-6), v, atol=0)  # no rate in (k, 3)
    tw = np.array([[1.0, 0.0, 0.0, 0.0, 3.0, 4.0], [0.0, 2.0, 0.0, 0.0, 0.0, 0.0]])
    np.testing.assert_allclose(limit_command_3d(tw, 1.0, 10.0), 0.5 * tw)  # speed 2 -> 1
    np.testing.assert_allclose(limit_command_3d(tw, 10.0, 1.0), 0.2 * tw)  # rate 5 -> 1
    np.testing.assert_allclose(limit_command_3d(tw, 1.0, 1.0), 0.2 * tw)  # the tighter one


# ------------------------------------------------------------------ the model's own rod


def test_the_models_rod_places_its_nodes_and_settles_the_others_at_least_energy():
    rng = np.random.default_rng(10)
    model = ASAPModel3D(helix(10), twist=1.0)
    rod = ASAPRod3D(model, [0, 4, 9])
    placed = model.rest[[0, 4, 9]] + 0.05 * rng.standard_normal((3, 3))
    q = rod.equilibrium(placed)
    np.testing.assert_allclose(q[[0, 4, 9]], placed, atol=0)
    np.testing.assert_array_equal(rod.free, [1, 2, 3, 5, 6, 7, 8])
    # the energy's gradient in the free coordinates vanishes (central differences) ...
    h = 1e-6
    for i in rod.free:
        for k in range(3):
            d = np.zeros_like(q)
            d[i, k] = h
            grad = (model.energy(q + d) - model.energy(q - d)) / (2 * h)
            assert abs(grad) < 1e-8
    # ... and any other position of the free nodes costs more
    for _ in range(5):
        d = np.zeros_like(q)
        d[rod.free] = 0.01 * rng.standard_normal((len(rod.free), 3))
        assert model.energy(q + d) > model.energy(q)


def test_the_models_rod_follows_a_translation_a_scaling_and_a_turn_of_its_rest_shape():
    c = helix(11)
    rod = ASAPRod3D(ASAPModel3D(c, twist=1.0), [10, 0, 5])
    moved = 1.7 * c + T0  # a similarity of the rest shape costs nothing: exactly it
    np.testing.assert_allclose(rod.equilibrium(moved[[10, 0, 5]]), moved, atol=1e-12)
    straight = embed(asap.straight_rod(9, 1.0))
    rod = ASAPRod3D(ASAPModel3D(straight), [0, 8])
    turned = 0.8 * straight @ R0.T + T0  # a straight rod follows finite turns exactly
    np.testing.assert_allclose(rod.equilibrium(turned[[0, 8]]), turned, atol=1e-12)
    assert repr(rod) == "ASAPRod3D(ASAPModel3D(n=9, closed=False), constrained=[0, 8])"
    full = ASAPRod3D(ASAPModel3D(straight), range(9))
    np.testing.assert_allclose(full.equilibrium(turned), turned, atol=0)


# ------------------------------------------------------------------ what it is


def test_the_controller_reports_its_grasp_and_law():
    c = helix(12)
    model = ASAPModel3D(c, twist=1.0)
    a = ShapeController3D(model, [3, 8], gripped=[0, 5, 11])
    assert (a.law, a.servoed, a.gripped, a.anchored, a.grippers) == (
        11,
        [3, 8],
        [0, 5, 11],
        [],
        None,
    )
    assert a.model is model and a.J_sg.shape == (6, 9) and not a.J_sg.flags.writeable
    np.testing.assert_array_equal(a.gain, np.eye(9))
    assert np.isnan(a.last_condition)
    assert repr(a) == (
        "ShapeController3D(law 11, servoed=[3, 8], gripped=[0, 5, 11], "
        "ASAPModel3D(n=12, closed=False, twist=1))"
    )
    b = ShapeController3D(model, [5, 8], grippers=[(11, 10)], anchored=[0, 1], gain=2.0)
    assert (b.law, b.gripped, b.grippers, b.anchored) == (13, [11, 10], [(11, 10)], [0, 1])
    assert b.J_sg.shape == (6, 6) and b.gain.shape == (6, 6) and b.gain[0, 0] == 2.0
    np.testing.assert_array_equal(b.grip_nodes(c), c[[11, 10]][None])
    assert repr(b) == (
        "ShapeController3D(law 13, servoed=[5, 8], grippers=[(11, 10)], anchored=[0, 1], "
        "ASAPModel3D(n=12, closed=False, twist=1))"
    )
    ring = asap.ring_rod(10, 1.0)
    r = ShapeController3D(embed(ring), [4, 7], grippers=[(9, 0), (2, 3)], closed=True, twist=1.0)
    assert r.closed and r.gripped == [9, 0, 2, 3]


# ------------------------------------------------------------------ bad input


STRAIGHT = embed(asap.straight_rod(10, 1.0))


@pytest.mark.parametrize(
    "args, kwargs, match",
    [
        ((STRAIGHT[:, :2], [4]), dict(gripped=[0, 9]), "planar points"),
        ((np.where(np.eye(10, 3) > 0, np.nan, STRAIGHT), [4]), dict(gripped=[0, 9]), "NaN"),
        (("rod", [4]), dict(gripped=[0, 9]), "model must be"),
        ((STRAIGHT, [4]), dict(), "exactly one of gripped"),
        ((STRAIGHT, [4]), dict(gripped=[0], grippers=[(8, 9)]), "exactly one of gripped"),
        ((STRAIGHT, [12]), dict(gripped=[0, 9]), "servoed node 12 is out of range"),
        ((STRAIGHT, [4]), dict(gripped=[0, 1.5]), "gripped must hold integer"),
        ((STRAIGHT, [4]), dict(gripped=[0, 4]), "gripped node 4 is also servoed"),
        ((STRAIGHT, [4]), dict(gripped=[0, 9], anchored=[9]), "anchored node 9 is also gripped"),
        ((STRAIGHT, [4]), dict(grippers=[(0, 2)]), "does not hold two consecutive nodes"),
        ((STRAIGHT, [4]), dict(grippers=[(9, 0)]), "does not hold two consecutive nodes"),
        ((STRAIGHT, [4]), dict(grippers=[(0, 1, 2)]), "exactly two consecutive nodes"),
        ((STRAIGHT, [4]), dict(grippers=[(0, 1), (1, 2)]), "node 1 is held by two grippers"),
        ((STRAIGHT, [4]), dict(gripped=[0, 9], gain=0.0), "gain must be a positive"),
        ((STRAIGHT, [4]), dict(gripped=[0, 9], gain=-1.0), "gain must be a positive"),
        ((STRAIGHT, [4]), dict(gripped=[0, 9], gain=np.nan), "gain must be a positive"),
        ((STRAIGHT, [4]), dict(gripped=[0, 9], gain=np.eye(3)), "gain matrix .* must be 6x6"),
        ((STRAIGHT, [4]), dict(gripped=[0, 9], damping=1.5), "damping"),
        ((STRAIGHT, [4]), dict(gripped=[0, 9], max_speed=-1.0), "max_speed"),
        ((STRAIGHT, [4]), dict(gripped=[0, 9], max_rate=0.0), "max_rate"),
        ((STRAIGHT, [4]), dict(gripped=[0, 9], twist=-1.0), "twist must be"),
        ((ASAPModel3D(STRAIGHT), [4]), dict(gripped=[0, 9], twist=1.0), "twist=1.0 was given"),
        ((ASAPModel3D(STRAIGHT), [4]), dict(gripped=[0, 9], closed=True), "closed=True was given"),
        ((STRAIGHT, [4]), dict(gripped=[0]), "do not pin"),
        ((helix(10), [4]), dict(grippers=[(8, 9)], anchored=[0, 1]), "do not pin"),
    ],
)
def test_a_bad_controller_is_refused_with_a_sentence_naming_it(args, kwargs, match):
    with pytest.raises(ValueError, match=match):
        ShapeController3D(*args, **kwargs)


def test_bad_positions_are_refused_with_a_sentence_naming_them():
    a = ShapeController3D(STRAIGHT, [3, 6], gripped=[0, 9])
    ok = STRAIGHT[[3, 6]]
    with pytest.raises(ValueError, match="servoed positions q_s must hold 2 points"):
        a.velocity(STRAIGHT[[3]], ok)
    with pytest.raises(ValueError, match="servoed positions q_s has shape .* planar points"):
        a.velocity(ok[:, :2], ok)
    with pytest.raises(ValueError, match="targets q_sd contains a NaN"):
        a.velocity(ok, np.where(np.eye(2, 3) > 0, np.inf, ok))
    with pytest.raises(ValueError, match="grip_nodes only apply to pose grippers"):
        a.grip_nodes(STRAIGHT)
    b = ShapeController3D(STRAIGHT, [3, 6], grippers=[(0, 1), (8, 9)])
    nodes = b.grip_nodes(STRAIGHT)
    with pytest.raises(ValueError, match="law \\(13\\) needs grip_nodes"):
        b.velocity(ok, ok)
    with pytest.raises(ValueError, match="grip_nodes must have shape \\(2, 2, 3\\)"):
        b.velocity(ok, ok, nodes[:1])
    with pytest.raises(ValueError, match="grip_nodes contains a NaN"):
        b.velocity(ok, ok, np.where(nodes > 0.5, np.nan, nodes))
    with pytest.raises(ValueError, match="gripper 1 are at the same place"):
        b.velocity(ok, ok, np.stack([nodes[0], nodes[1, [0, 0]]]))
    with pytest.raises(ValueError, match="shape must hold 10 points"):
        b.grip_nodes(STRAIGHT[:5])


def test_a_bad_rod_or_command_is_refused_with_a_sentence_naming_it():
    with pytest.raises(ValueError, match="model must be an asap.space.ASAPModel3D"):
        ASAPRod3D(STRAIGHT, [0, 9])
    with pytest.raises(ValueError, match="constrained node 10 is out of range"):
        ASAPRod3D(ASAPModel3D(STRAIGHT), [0, 10])
    with pytest.raises(ValueError, match="do not pin"):
        ASAPRod3D(ASAPModel3D(STRAIGHT), [4])
    rod = ASAPRod3D(ASAPModel3D(STRAIGHT), [0, 9])
    with pytest.raises(ValueError, match="placed .* must hold 2 points"):
        rod.equilibrium(STRAIGHT[:3])
    with pytest.raises(ValueError, match="placed .* contains a NaN"):
        rod.equilibrium([[0.0, 0.0, np.nan], [1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="the command v must have one row"):
        limit_command_3d(np.ones((2, 2)), 1.0)
    with pytest.raises(ValueError, match="the command v contains a NaN"):
        limit_command_3d([[np.nan, 0.0, 0.0]], 1.0)
    with pytest.raises(ValueError, match="max_speed must be a positive"):
        limit_command_3d(np.ones((2, 3)), 0.0)
