"""Local convergence rates of the law and their evaluation along paths (asap.validity)."""

from __future__ import annotations

import numpy as np
import pytest

import asap
from asap.validity import (
    SliceReport,
    commanded_stretch,
    convergence_rates,
    gradient_angles,
    path_report,
    plant_jacobian,
    slice_path,
)

RNG = np.random.default_rng(11)


@pytest.mark.parametrize("shape", [(4, 4), (2, 3), (6, 3), (3, 6)])
def test_rates_of_the_exact_and_the_opposite_jacobian(shape):
    J = RNG.standard_normal(shape)
    lam = convergence_rates(J, J)
    assert lam.shape == (min(shape),)
    np.testing.assert_allclose(lam, np.ones(min(shape)), atol=1e-12)
    np.testing.assert_allclose(convergence_rates(-J, J), -np.ones(min(shape)), atol=1e-12)
    np.testing.assert_allclose(convergence_rates(J, J, gain=2.5).real, 2.5, atol=1e-12)


def test_rates_are_the_eigenvalues_of_the_smaller_product():
    # wide: de/dt = -J* K J^+ e; tall: du/dt = -J^+ J* K u (the non-zero spectra agree)
    for m, k in ((2, 3), (5, 2)):
        Jm = RNG.standard_normal((m, k))
        Jp = Jm + 0.3 * RNG.standard_normal((m, k))
        K = np.diag(RNG.uniform(0.5, 2.0, k))
        lam = convergence_rates(Jp, Jm, K)
        big = np.linalg.eigvals(Jp @ K @ np.linalg.pinv(Jm))
        nonzero = np.sort_complex(big[np.abs(big) > 1e-10])
        np.testing.assert_allclose(np.sort_complex(lam), nonzero, atol=1e-10)
        assert np.all(np.diff(lam.real) >= 0)


def test_a_rotated_plant_jacobian_has_rates_cos_and_sin():
    # J* = R(phi) J for a 2x2 J: rates cos(phi) +- i sin(phi); unstable past 90 degrees
    J = np.array([[1.0, 0.3], [-0.2, 0.8]])
    for phi in (0.3, 1.2, 2.0):
        R = np.array([[np.cos(phi), -np.sin(phi)], [np.sin(phi), np.cos(phi)]])
        lam = convergence_rates(R @ J, J)
        np.testing.assert_allclose(lam.real, [np.cos(phi)] * 2, atol=1e-12)
        np.testing.assert_allclose(np.sort(np.abs(lam.imag)), [np.sin(phi)] * 2, atol=1e-12)


@pytest.mark.parametrize(
    "bad, message",
    [
        (dict(J_plant=np.ones((2, 2)), J_model=np.ones((2, 3))), "same shape"),
        (dict(J_plant=np.ones((2, 2)), J_model=np.full((2, 2), np.nan)), "NaN"),
        (dict(J_plant=np.ones((2, 2)), J_model=np.eye(2), gain=-1.0), "positive"),
        (dict(J_plant=np.ones((2, 2)), J_model=np.eye(2), gain=np.eye(3)), "2x2"),
    ],
)
def test_bad_input(bad, message):
    with pytest.raises(ValueError, match=message):
        convergence_rates(**bad)


def _pose_setup(n=20, plant_kind="arap"):
    rest = asap.arc_rod(n, 1.0, 0.8)
    rig = asap.Rig.clamped(n)
    plant = asap.ARAPRod(rest, rig) if plant_kind == "arap" else asap.ElasticRod(rest, rig, EA=1e4)
    return rest, rig, plant


@pytest.mark.parametrize("feature", ["position", "pose"])
def test_plant_jacobian_is_the_derivative_of_the_features(feature):
    rest, rig, plant = _pose_setup()
    servoed = [9, 10]
    ctrl = asap.ShapeController(rest, servoed, rig, feature=feature)
    state = rig.state(rest) + np.array([[0.05, -0.1, 0.6]])
    anchors = rest[list(rig.anchored)]
    plant.equilibrium(rig.place(state, anchors, ctrl.grip_lengths))
    J = plant_jacobian(plant, ctrl, state)
    q0 = plant.shape.copy()

    def features(q):
        return ctrl.features.error(
            q[servoed],
            ctrl.features.check_target(np.zeros(3) if feature == "pose" else q0[servoed]),
        )

    def difference(a, b):
        d = a - b
        if feature == "pose":
            d[2] = asap.wrap_angle(a[2] - b[2])
        return d

    Jfd = asap.fd_equilibrium_jacobian(
        plant,
        q0,
        state.ravel(),
        lambda x: rig.place(x.reshape(1, 3), anchors, ctrl.grip_lengths),
        features,
        h=1e-6,
        difference=difference,
    )
    np.testing.assert_allclose(J, Jfd, atol=1e-6 * np.abs(Jfd).max())


def test_on_the_asap_plant_the_offline_law_is_exact_everywhere():
    # the ASAP rod's Jacobian is the model's own: every rate is 1 at every point of any path
    n = 16
    rest = asap.arc_rod(n, 1.0, -1.0)
    for rig, servoed in ((asap.Rig.both_ends(n), [5, 10]), (asap.Rig.clamped(n), [7])):
        plant = asap.ASAPRod(rest, rig)
        ctrl = asap.ShapeController(rest, servoed, rig)
        start = rig.state(rest)
        goal = start + (
            np.array([[0.1, -0.2], [0.05, 0.1]]) if rig.law == 11 else np.array([[0.1, 0.1, 1.2]])
        )
        rep = path_report(plant, ctrl, start, goal, points=7)
        np.testing.assert_allclose(rep.rates, 1.0, atol=1e-9)
        assert rep.stable and rep.worst == pytest.approx(1.0) and rep.unstable_fraction == 0.0


def test_path_report_on_the_arap_rod_follows_the_drive():
    rest, rig, plant = _pose_setup(n=24)
    ctrl = asap.ShapeController(rest, [12, 18], rig)
    start = rig.state(rest)
    goal = start + np.array([[-0.1, 0.1, 0.9]])
    rep = path_report(plant, ctrl, start, goal, points=9)
    assert rep.rates.shape == (9, 3) and rep.states.shape == (9, 1, 3) and rep.converged.all()
    np.testing.assert_allclose(rep.states[-1], goal)
    np.testing.assert_allclose(rig.state(plant.shape), goal, atol=1e-12)  # left at the goal
    # each point's rates are those of the plant's Jacobian at that point's equilibrium
    plant.shape = rep.shapes[4]
    plant.equilibrium(rig.place(rep.states[4], rest[list(rig.anchored)], ctrl.grip_lengths))
    Jm = ctrl.jacobian(rep.states[4], rep.shapes[4][[12, 18]])
    np.testing.assert_allclose(
        rep.rates[4], convergence_rates(plant_jacobian(plant, ctrl), Jm), atol=1e-9
    )
    np.testing.assert_allclose(rep.s_min[4], asap.triad_scales(rep.shapes[4], rest).min())
    assert 0 < rep.condition.min() <= 1.0


def _fd_gradient(energy, q, rest, h=1e-7):
    g = np.zeros(q.size)
    x = q.ravel()
    for j in range(x.size):
        e = np.zeros(x.size)
        e[j] = h
        g[j] = (energy((x + e).reshape(-1, 2), rest) - energy((x - e).reshape(-1, 2), rest)) / (
            2 * h
        )
    return g.reshape(-1, 2)


def test_gradient_angles_against_finite_differences_of_the_energies():
    # a rigid rotation of the rest shape: ARAP's gradient vanishes (NaN angle), ASAP's too
    rest = asap.arc_rod(12, 1.0, 0.5)
    c, s_ = np.cos(0.7), np.sin(0.7)
    assert np.all(np.isnan(gradient_angles(rest @ np.array([[c, s_], [-s_, c]]) + 3.0, rest)))
    # a uniform arc of a straight rod: at the interior nodes the node totals point opposite ways
    # (each triad's own angle stays below 90 degrees; their sums need not)
    rest = asap.straight_rod(15, 1.0)
    q = asap.arc_rod(15, 1.0, 0.4)
    gR, gH = _fd_gradient(asap.arap_energy, q, rest), _fd_gradient(asap.asap_energy, q, rest)
    cos = np.einsum("ij,ij->i", gR, gH) / (np.hypot(*gR.T) * np.hypot(*gH.T))
    ang = gradient_angles(q, rest)
    np.testing.assert_allclose(np.cos(ang), cos, atol=1e-4)
    assert np.all(ang[3:-3] > np.pi / 2) and np.all(ang[[0, -1]] < np.pi / 2)
    assert np.all(np.isnan(gradient_angles(rest, rest)))  # both gradients vanish at rest


def test_gradient_angles_have_no_direction_where_the_arap_rod_is_in_equilibrium():
    rest = asap.imperfect_rest(asap.straight_rod(20, 1.0))
    rig = asap.Rig.both_ends(20)
    plant = asap.ARAPRod(rest, rig)
    q = plant.equilibrium(rig.positions(rig.state(rest) + [[0.0, 0.0], [-0.2, 0.1]], rest))
    angles = gradient_angles(q, rest)
    # free nodes: the ARAP gradient is the solver's residual; held nodes: the grip forces
    assert np.isnan(angles[2:-2]).all()
    assert np.isfinite(angles[[0, -1]]).all()


def _similar(rest, servoed, scale=1.0, turn=0.0, shift=(0.0, 0.0)):
    """Targets: the servoed nodes of a similarity of the rest shape about its centroid."""
    c = rest.mean(axis=0)
    R = scale * np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    return (rest[servoed] - c) @ R.T + c + np.asarray(shift)


@pytest.mark.parametrize("rest", [asap.straight_rod(30, 1.0), asap.arc_rod(30, 1.0, 1.5)])
def test_commanded_stretch_of_a_similarity_is_its_scale(rest):
    # the ASAP model reproduces similarities exactly (eqs. (1)-(3)), so with as many servoed
    # coordinates as gripper coordinates the law's goal is the similarity of the grippers:
    # their distance is scaled, the rod between them is not
    rig, servoed = asap.Rig.both_ends(30), [9, 20]
    ctrl = asap.ShapeController(rest, servoed, rig)
    chord = float(np.hypot(*(rest[-1] - rest[0])))
    rod = asap.rod_length(rest)
    for scale, turn, shift in ((1.0, 0.0, (0.1, -0.2)), (1.0, 0.7, (0, 0)), (1.1, 0.3, (0, 0.1))):
        got = commanded_stretch(ctrl, _similar(rest, servoed, scale, turn, shift))
        assert got == pytest.approx(scale * chord / rod - 1.0, abs=1e-9)
    # from another start: the same targets, the same goal of the model
    start = rig.state(rest) + 0.01
    got = commanded_stretch(ctrl, _similar(rest, servoed, 1.1), start)
    assert got == pytest.approx(1.1 * chord / rod - 1.0, abs=1e-9)


def test_commanded_stretch_of_a_ring_compares_each_arc():
    n = 40
    angle = 2 * np.pi * np.arange(n) / n
    rest = np.column_stack([np.cos(angle), np.sin(angle)]) / 6.0
    rig = asap.Rig.ring(n, 2)  # position grippers at nodes 0 and 20
    ctrl = asap.ShapeController(rest, [10, 30], rig)
    diameter = float(np.hypot(*(rest[20] - rest[0])))
    half = asap.rod_length(rest, closed=True) / 2
    got = commanded_stretch(ctrl, _similar(rest, [10, 30], 1.5))
    assert got == pytest.approx(1.5 * diameter / half - 1.0, abs=1e-9)


def test_commanded_stretch_skips_the_two_nodes_of_one_pose_gripper():
    # two pose grippers pushed together: every distance between grippers shrinks; the two
    # nodes of one gripper keep their rest spacing and are not compared (they would give 0)
    n = 30
    rest = asap.straight_rod(n, 1.0)
    rig = asap.Rig(grippers=((0, 1), (n - 2, n - 1)))
    ctrl = asap.ShapeController(rest, [10, 19], rig)
    assert commanded_stretch(ctrl, _similar(rest, [10, 19], 0.9)) < -0.05
    assert commanded_stretch(ctrl, _similar(rest, [10, 19], 1.1)) > 0.05


def test_commanded_stretch_names_bad_targets():
    rest = asap.straight_rod(20, 1.0)
    ctrl = asap.ShapeController(rest, [5, 14], asap.Rig.both_ends(20))
    with pytest.raises(ValueError, match="targets"):
        commanded_stretch(ctrl, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="targets"):
        commanded_stretch(ctrl, np.full((2, 2), np.nan))


def _settled(plant, rig, rest, state):
    return rig.settle(plant, np.asarray(state), rest[list(rig.anchored)], np.zeros(0))


def _one_node_task(n, node, move):
    # a straight ARAP rod held at its ends, one servoed node; the targets are where the node
    # goes when the right gripper moves by `move`
    rest = asap.straight_rod(n, 1.0)
    rig = asap.Rig.both_ends(n)
    ctrl = asap.ShapeController(rest, [node], rig)
    made = rig.state(rest) + np.array([[0.0, 0.0], move])
    targets = _settled(asap.ARAPRod(rest, rig), rig, rest, made)[[node]]
    return rest, rig, ctrl, made, targets


def test_on_the_asap_plant_the_slice_ends_at_the_model_goal():
    # the ASAP rod responds linearly with the model's own Jacobian: the slice is followed
    # to g0 - J^+ e0 in one straight line, every rate 1, the rod's length as the model's
    n = 16
    rest = asap.arc_rod(n, 1.0, -1.0)
    rig = asap.Rig.both_ends(n)
    plant = asap.ASAPRod(rest, rig)
    ctrl = asap.ShapeController(rest, [6], rig)
    targets = rest[[6]] + np.array([[0.05, -0.08]])
    rep = slice_path(plant, ctrl, targets, steps=4)
    J = ctrl.jacobian()
    expected = rig.state(rest).ravel() - np.linalg.pinv(J) @ (rest[6] - targets[0])
    assert rep.reached == 1.0 and rep.error < 1e-9 and rep.states.shape == (5, 2, 2)
    np.testing.assert_allclose(rep.states[-1].ravel(), expected, atol=1e-10)
    np.testing.assert_allclose(rep.rates, 1.0, atol=1e-9)
    np.testing.assert_allclose(plant.shape[6], targets[0], atol=1e-9)  # left at the end


def test_the_slice_of_an_arap_rod_is_not_where_the_targets_came_from():
    # one servoed node, two end grippers (2 features, 4 coordinates): the grippers that
    # made the targets are off the slice g0 + range(J^+); the slice meets the targets
    # elsewhere, and every state of it is on the slice
    rest, rig, ctrl, made, targets = _one_node_task(20, 7, (-0.15, 0.12))
    plant = asap.ARAPRod(rest, rig)
    rep = slice_path(plant, ctrl, targets)
    assert rep.reached == 1.0 and rep.error < 1e-8 and rep.end_rate > 0
    J = ctrl.jacobian()
    off_slice = np.eye(4) - np.linalg.pinv(J) @ J  # the projector onto null(J)
    g0 = rig.state(rest).ravel()
    for g in rep.states:
        assert np.abs(off_slice @ (g.ravel() - g0)).max() < 1e-10
    assert np.abs(off_slice @ (made.ravel() - g0)).max() > 0.05
    # the plant is left at the slice's end, and its length there is the last recorded
    np.testing.assert_allclose(plant.shape[7], targets[0], atol=1e-8)
    fresh = asap.ARAPRod(rest, rig)
    q = _settled(fresh, rig, rest, rep.states[-1])
    assert rep.lengths[-1] == pytest.approx(asap.rod_length(q) / asap.rod_length(rest), abs=1e-9)


def test_a_slice_that_stretches_the_rod_is_predicted_to_stop():
    # one node near a gripper moved far along the rod: the slice reaches the target only by
    # stretching the rod by several per cent (ASAP scales for free); a force-limited loop stops
    rest, rig, ctrl, _, targets = _one_node_task(40, 5, (-0.45, 0.15))
    rep = slice_path(asap.ARAPRod(rest, rig), ctrl, targets)
    assert rep.reached == 1.0 and rep.end_rate > 0 and rep.max_length > 1.03
    assert rep.arrives() and not rep.arrives(max_strain=0.02)
    assert rep.arrives(max_strain=rep.max_length - 1.0 + 1e-9)


def test_slice_report_arrives_needs_every_condition():
    base = dict(
        reached=1.0,
        states=np.zeros((2, 2, 2)),
        lengths=np.array([1.0, 1.01]),
        rates=np.array([[0.5 + 0j], [0.3 + 0j]]),
        error=1e-6,
    )
    assert SliceReport(**base).arrives(0.02)
    assert not SliceReport(**{**base, "reached": 0.5}).arrives(0.02)
    assert not SliceReport(**{**base, "error": 2e-3}).arrives(0.02)
    assert not SliceReport(**{**base, "rates": np.array([[0.5 + 0j], [-0.1 + 0j]])}).arrives()
    assert not SliceReport(**base).arrives(0.005)
    assert SliceReport(**base).end_rate == pytest.approx(0.3)
    assert SliceReport(**base).max_length == pytest.approx(1.01)


def test_slice_path_refuses_what_has_no_slice():
    n = 12
    rest = asap.straight_rod(n, 1.0)
    ends = asap.Rig.both_ends(n)
    with pytest.raises(ValueError, match="law \\(11\\)"):
        rig = asap.Rig.clamped(n)
        slice_path(asap.ARAPRod(rest, rig), asap.ShapeController(rest, [5], rig), rest[[5]])
    with pytest.raises(ValueError, match="6 > 4"):
        ctrl = asap.ShapeController(rest, [3, 5, 8], ends)
        slice_path(asap.ARAPRod(rest, ends), ctrl, rest[[3, 5, 8]])
    with pytest.raises(ValueError, match="steps"):
        slice_path(asap.ARAPRod(rest, ends), asap.ShapeController(rest, [5], ends), rest[[5]], 0)


def test_a_slice_step_that_jumps_to_another_equilibrium_is_halved():
    # the same slice, followed with a tiny allowance for the rod's length to change between
    # two accepted states: it takes more, shorter steps and ends at the same place
    n = 16
    rest = asap.arc_rod(n, 1.0, -1.0)
    rig = asap.Rig.both_ends(n)
    ctrl = asap.ShapeController(rest, [6], rig)
    targets = rest[[6]] + np.array([[0.05, -0.08]])
    free = slice_path(asap.ASAPRod(rest, rig), ctrl, targets, steps=4)
    tight = slice_path(asap.ASAPRod(rest, rig), ctrl, targets, steps=4, max_jump=0.005)
    assert len(tight.states) > len(free.states) == 5
    assert np.abs(np.diff(tight.lengths)).max() <= 0.005
    np.testing.assert_allclose(tight.states[-1], free.states[-1], atol=1e-9)
    with pytest.raises(ValueError, match="max_jump"):
        slice_path(asap.ASAPRod(rest, rig), ctrl, targets, max_jump=0.0)


def test_with_a_matrix_gain_the_slice_is_the_range_of_k_j_plus():
    # the law's commands -K J^+ e span range(K J^+): with K = diag(1, 1, 3, 3) every state
    # of the slice is g0 + K J^+ w
    rest, rig, ctrl, made, targets = _one_node_task(20, 7, (-0.15, 0.12))
    K = np.diag([1.0, 1.0, 3.0, 3.0])
    ctrl_k = asap.ShapeController(rest, [7], rig, gain=K)
    rep = slice_path(asap.ARAPRod(rest, rig), ctrl_k, targets)
    assert rep.reached == 1.0
    P = K @ np.linalg.pinv(ctrl_k.jacobian())
    g0 = rig.state(rest).ravel()
    for g in rep.states:
        d = g.ravel() - g0
        w = np.linalg.lstsq(P, d, rcond=None)[0]
        np.testing.assert_allclose(P @ w, d, atol=1e-9)
    # and it is not the slice of a scalar gain
    plain = slice_path(asap.ARAPRod(rest, rig), ctrl, targets)
    assert np.abs(plain.states[-1] - rep.states[-1]).max() > 1e-3
