"""The two Jacobian sources the benchmark added (:mod:`asap.control.sources`).

* :class:`asap.control.RestARAP`: the ARAP rod's Jacobian linearised at rest, constant;
  compared with central finite differences of the ARAP plant's own equilibrium there.
* :class:`asap.control.AdaptiveASAP`: the offline ASAP Jacobian plus a Broyden
  correction; it starts as the offline Jacobian, and one update meets the secant
  condition, both worked out here by hand.

Both must refuse bad inputs with a sentence, and neither may keep a reference to an
array its caller can still change.
"""

from __future__ import annotations

import numpy as np
import pytest

import asap
from asap.control import AdaptiveASAP, Broyden, OfflineASAP, RestARAP
from asap.plants import ARAPRod, fd_equilibrium_jacobian

N = 14
SERVOED = [4, 9]


def arc(curvature: float = 1.0) -> np.ndarray:
    return asap.arc_rod(N, 1.0, curvature)


RIGS = {11: asap.Rig.both_ends(N), 13: asap.Rig.clamped(N)}


def fd_arap_at_rest(rest: np.ndarray, rig: asap.Rig, servoed) -> np.ndarray:
    """d(servoed positions)/d(gripper state) of the ARAP plant at rest, by central differences."""
    plant = ARAPRod(rest, rig)
    anchors = rest[list(rig.anchored)]
    lengths = rig.grip_lengths(rest)
    state = rig.state(rest)
    return fd_equilibrium_jacobian(
        plant,
        rest,
        state.ravel(),
        lambda x: rig.place(x.reshape(state.shape), anchors, lengths),
        lambda q: q[list(servoed)].ravel(),
        h=1e-6,
    )


# --------------------------------------------------------------------------
# RestARAP
# --------------------------------------------------------------------------


@pytest.mark.parametrize("law", [11, 13])
@pytest.mark.parametrize("curvature", [0.0, 1.5])
def test_rest_arap_is_the_arap_plants_jacobian_at_rest(law, curvature):
    rest, rig = arc(curvature), RIGS[law]
    src = RestARAP(rest, rig, SERVOED)
    J = src.jacobian(None, rig.state(rest) if law == 13 else None)
    fd = fd_arap_at_rest(rest, rig, SERVOED)
    assert J.shape == fd.shape == (2 * len(SERVOED), rig.state_size)
    assert np.allclose(J, fd, rtol=0.0, atol=1e-6), np.abs(J - fd).max()
    assert src.constant == (law == 11)


def test_rest_arap_does_not_follow_the_rod_and_differs_from_asap_on_a_curved_rod():
    rest, rig = arc(1.5), RIGS[11]
    src = RestARAP(rest, rig, SERVOED)
    J0 = np.array(src.jacobian(None, None))
    # a constant Jacobian: the sensed positions do not change it
    assert np.array_equal(src.jacobian(rest[SERVOED] + 0.1, None), J0)
    assert not hasattr(src, "observe")
    # a different model from the paper's: the two offline Jacobians are not the same matrix
    asap_J = OfflineASAP(rest, rig, SERVOED).J_sg
    assert np.abs(J0 - asap_J).max() > 1e-3


def test_rest_arap_for_pose_grippers_turns_with_the_gripper():
    # law (13): J_rest J_gp(beta); at another angle only the rotation columns change
    rest, rig = arc(1.0), RIGS[13]
    src = RestARAP(rest, rig, SERVOED)
    state = rig.state(rest)
    turned = state.copy()
    turned[0, 2] += 0.4
    a, b = src.jacobian(None, state), src.jacobian(None, turned)
    assert np.array_equal(a[:, :2], b[:, :2]) and not np.allclose(a[:, 2], b[:, 2])
    # the rotation column: the held nodes swing about the gripper centre, by hand
    grip = float(np.hypot(*(rest[N - 1] - rest[N - 2])))
    J1, J2 = src.J_rest[:, 0:2], src.J_rest[:, 2:4]
    beta = turned[0, 2]
    # node 1 at centre - (l/2)(cos, sin) beta, node 2 at centre + (l/2)(cos, sin) beta:
    d = 0.5 * grip * np.array([np.sin(beta), -np.cos(beta)])  # = d(node 1)/d(beta) = -d(node 2)/...
    assert np.allclose(b[:, 2], J1 @ d - J2 @ d, atol=1e-12)


def test_rest_arap_refuses_bad_inputs():
    rest, rig = arc(), RIGS[11]
    with pytest.raises(ValueError, match="rig must be an asap.Rig"):
        RestARAP(rest, (0, N - 1), SERVOED)
    with pytest.raises(ValueError, match="rest shape must have shape"):
        RestARAP(np.zeros((N, 3)), rig, SERVOED)
    with pytest.raises(ValueError, match="servoed"):
        RestARAP(rest, rig, [4, N + 3])
    with pytest.raises(ValueError, match="servoed"):
        RestARAP(rest, rig, [0, 5])  # node 0 is gripped
    src13 = RestARAP(rest, RIGS[13], SERVOED)
    with pytest.raises(ValueError, match="needs gripper_poses"):
        src13.jacobian(None, None)
    with pytest.raises(ValueError, match="gripper poses must have shape"):
        src13.jacobian(None, np.zeros((2, 3)))


def test_rest_arap_keeps_no_reference_to_its_inputs():
    rest, rig = arc(), RIGS[11]
    servoed = list(SERVOED)
    src = RestARAP(rest, rig, servoed)
    J = np.array(src.jacobian(None, None))
    rest += 0.3
    servoed[0] = 6
    assert np.array_equal(src.jacobian(None, None), J)
    assert src.servoed == tuple(SERVOED)
    # and what it hands out cannot be written into
    with pytest.raises(ValueError, match="read-only"):
        src.jacobian(None, None)[0, 0] = 1.0


# --------------------------------------------------------------------------
# AdaptiveASAP
# --------------------------------------------------------------------------


def moved(rest, dx):
    q = rest.copy()
    q[SERVOED] += np.asarray(dx).reshape(-1, 2)
    return q


@pytest.mark.parametrize("law", [11, 13])
def test_adaptive_asap_starts_as_the_offline_jacobian(law):
    rest, rig = arc(1.0), RIGS[law]
    src = AdaptiveASAP(rest, rig, SERVOED)
    off = OfflineASAP(rest, rig, SERVOED)
    state = rig.state(rest)
    for s in (state, state + 0.05):  # law (13): also at another gripper angle
        g = s if law == 13 else None
        assert np.array_equal(src.jacobian(None, g), off.jacobian(None, g))
    src.observe(rest, state)  # the first observation only sets the baseline
    g = state if law == 13 else None
    assert np.array_equal(src.jacobian(None, g), off.jacobian(None, g))
    assert src.updates == 0 and not src.constant


def test_one_broyden_update_meets_the_secant_condition_law_11():
    rest, rig = arc(1.0), RIGS[11]
    J0 = OfflineASAP(rest, rig, SERVOED).J_sg
    g0 = rig.state(rest)
    dq = np.array([0.02, -0.01, 0.0, 0.03])  # gripped-node motion [m]
    dx = np.array([0.004, 0.001, -0.002, 0.006])  # observed servoed motion [m]
    src = AdaptiveASAP(rest, rig, SERVOED, alpha=1.0, trust=1e6)
    src.observe(rest, g0)
    src.observe(moved(rest, dx), g0 + dq.reshape(2, 2))
    J1 = src.jacobian(None, None)
    assert src.updates == 1
    assert np.allclose(J1 @ dq, dx, atol=1e-14)  # the secant condition
    # Broyden's rank-one change: nothing changes along directions orthogonal to dq
    w = np.array([1.0, 2.0, 0.0, 0.0])
    w -= (w @ dq) / (dq @ dq) * dq
    assert np.allclose(J1 @ w, J0 @ w, atol=1e-14)
    # by hand: J1 = J0 + (dx - J0 dq) dq^T / dq^T dq
    assert np.allclose(J1, J0 + np.outer(dx - J0 @ dq, dq) / (dq @ dq), atol=1e-14)
    # alpha = 1/2 goes half way: J dq = J0 dq + (dx - J0 dq) / 2
    half = AdaptiveASAP(rest, rig, SERVOED, alpha=0.5, trust=1e6)
    half.observe(rest, g0)
    half.observe(moved(rest, dx), g0 + dq.reshape(2, 2))
    assert np.allclose(half.jacobian(None, None) @ dq, 0.5 * (J0 @ dq + dx), atol=1e-14)


def test_one_broyden_update_meets_the_secant_condition_law_13():
    # pose grippers: J = J_ASAP(beta) + C, the secant met with J_ASAP at the new pose
    rest, rig = arc(1.0), RIGS[13]
    off = OfflineASAP(rest, rig, SERVOED)
    g0 = rig.state(rest)
    dq = np.array([0.01, -0.02, 0.05])  # [m, m, rad]
    dx = np.array([0.003, -0.004, 0.001, 0.002])
    src = AdaptiveASAP(rest, rig, SERVOED, alpha=1.0, trust=1e6)
    src.observe(rest, g0)
    g1 = g0 + dq[None]
    src.observe(moved(rest, dx), g1)
    assert src.updates == 1
    assert np.allclose(src.jacobian(None, g1) @ dq, dx, atol=1e-14)
    C = np.outer(dx - off.jacobian(None, g1) @ dq, dq) / (dq @ dq)
    assert np.allclose(src.jacobian(None, g0), off.jacobian(None, g0) + C, atol=1e-14)


def test_adaptive_asap_waits_for_the_minimum_motion_and_bounds_the_correction():
    rest, rig = arc(1.0), RIGS[11]
    J0 = OfflineASAP(rest, rig, SERVOED).J_sg
    g0 = rig.state(rest)
    src = AdaptiveASAP(rest, rig, SERVOED, alpha=1.0, min_step=0.01, trust=1e6)
    src.observe(rest, g0)
    small = np.array([0.003, 0.0, 0.0, 0.004])  # |dq| = 5 mm < 10 mm: no update
    src.observe(moved(rest, [0.001, 0, 0, 0]), g0 + small.reshape(2, 2))
    assert src.updates == 0 and np.array_equal(src.jacobian(None, None), J0)
    # the next motion is measured from the last update's baseline (the first observation)
    dq = np.array([0.009, 0.0, 0.0, 0.012])  # 15 mm in all
    dx = np.array([0.002, 0.001, 0.0, 0.003])
    src.observe(moved(rest, dx), g0 + dq.reshape(2, 2))
    assert src.updates == 1 and np.allclose(src.jacobian(None, None) @ dq, dx, atol=1e-14)
    # trust: a correction larger than trust * ||J_ASAP|| is scaled down to that size
    tight = AdaptiveASAP(rest, rig, SERVOED, alpha=1.0, trust=0.1)
    tight.observe(rest, g0)
    tight.observe(moved(rest, [0.2, -0.2, 0.3, 0.1]), g0 + dq.reshape(2, 2))
    C = tight.jacobian(None, None) - J0
    assert np.linalg.norm(C) == pytest.approx(0.1 * np.linalg.norm(J0), rel=1e-12)
    full = np.outer(np.array([0.2, -0.2, 0.3, 0.1]) - J0 @ dq, dq) / (dq @ dq)
    assert np.allclose(C / np.linalg.norm(C), full / np.linalg.norm(full), atol=1e-12)


def test_adaptive_asap_resets_when_the_error_grows():
    rest, rig = arc(1.0), RIGS[11]
    J0 = OfflineASAP(rest, rig, SERVOED).J_sg
    g0 = rig.state(rest)
    src = AdaptiveASAP(rest, rig, SERVOED, alpha=1.0, trust=1e6, reset=0.5, window=3)
    src.observe(rest, g0)
    src.observe(moved(rest, [0.01, 0, 0, 0.01]), g0 + 0.02)
    assert not np.allclose(src.jacobian(None, None), J0)
    for e in (1.0, 1.1, 1.2, 1.4):  # growth 1.4 / 1.0 = 40 % < 50 % over 3 steps: kept
        src.error(np.array([e, 0.0, 0.0, 0.0]))
    assert src.resets == 0 and not np.allclose(src.jacobian(None, None), J0)
    src.error(np.array([1.7, 0.0, 0.0, 0.0]))  # 1.7 / 1.1 = 1.55: more than 50 %
    assert src.resets == 1 and np.array_equal(src.jacobian(None, None), J0)


@pytest.mark.parametrize(
    "kwargs, word",
    [
        ({"alpha": 0.0}, "alpha"),
        ({"alpha": -0.5}, "alpha"),
        ({"alpha": 1.5}, "alpha must be in \\(0, 1\\]"),
        ({"alpha": "fast"}, "alpha"),
        ({"min_step": -1e-3}, "min_step"),
        ({"trust": 0.0}, "trust"),
        ({"trust": -1.0}, "trust"),
        ({"reset": -0.1}, "reset"),
        ({"window": 0}, "window"),
        ({"window": 2.5}, "window"),
    ],
)
def test_adaptive_asap_refuses_bad_parameters(kwargs, word):
    with pytest.raises(ValueError, match=word):
        AdaptiveASAP(arc(), RIGS[11], SERVOED, **kwargs)


def test_adaptive_asap_refuses_bad_arrays():
    rest, rig = arc(), RIGS[11]
    with pytest.raises(ValueError, match="rig must be an asap.Rig"):
        AdaptiveASAP(rest, "both ends", SERVOED)
    with pytest.raises(ValueError, match="rest shape"):
        AdaptiveASAP(rest[:, :1], rig, SERVOED)
    with pytest.raises(ValueError, match="servoed"):
        AdaptiveASAP(rest, rig, [N - 1])  # a gripped node
    src = AdaptiveASAP(rest, rig, SERVOED)
    with pytest.raises(ValueError, match=f"shape must hold {N} points"):
        src.observe(rest[:-1], rig.state(rest))
    with pytest.raises(ValueError, match="gripper_state must have shape \\(2, 2\\)"):
        src.observe(rest, np.zeros(3))
    with pytest.raises(ValueError, match="needs the grippers' state"):
        src.observe(rest, None)
    with pytest.raises(ValueError, match="gripper_state contains a NaN"):
        src.observe(rest, np.full((2, 2), np.nan))
    src13 = AdaptiveASAP(rest, RIGS[13], SERVOED)
    with pytest.raises(ValueError, match="gripper_state must have shape \\(1, 3\\)"):
        src13.observe(rest, np.zeros((1, 2)))
    with pytest.raises(ValueError, match="needs gripper_poses"):
        src13.jacobian(None, None)


@pytest.mark.parametrize("law", [11, 13])
def test_adaptive_asap_keeps_no_reference_to_its_inputs(law):
    """Arrays the caller edits in place after handing them over do not change the source:
    the same sequence with fresh copies gives the same Jacobian."""
    rest, rig = arc(1.0), RIGS[law]
    g0 = rig.state(rest)
    g1 = g0 + 0.02
    q1 = moved(rest, [0.004, 0.001, -0.002, 0.006])

    fresh = AdaptiveASAP(rest.copy(), rig, list(SERVOED), alpha=1.0, trust=1e6)
    fresh.observe(rest.copy(), g0.copy())
    fresh.observe(q1.copy(), g1.copy())

    r, sv, shape, state = rest.copy(), list(SERVOED), rest.copy(), g0.copy()
    src = AdaptiveASAP(r, rig, sv, alpha=1.0, trust=1e6)
    r += 0.5
    sv[0] = 6
    src.observe(shape, state)
    shape += 0.1  # the caller reuses its buffers for the next step
    state += 0.1
    shape[:], state[:] = q1, g1
    src.observe(shape, state)
    shape += 0.3
    state += 0.3
    g = g1 if law == 13 else None
    assert np.array_equal(src.jacobian(None, g), fresh.jacobian(None, g))
    # what it hands out is its own: editing it does not edit the source
    J = src.jacobian(None, g)
    J += 1.0
    assert np.array_equal(src.jacobian(None, g), fresh.jacobian(None, g))


def test_broyden_keeps_no_reference_to_the_gripper_state():
    # the same fix as AdaptiveASAP: the previous state is a copy
    rest, rig = arc(1.0), RIGS[11]
    g0, q1 = rig.state(rest), moved(rest, [0.004, 0.001, -0.002, 0.006])
    fresh = Broyden(rest, rig, SERVOED)
    fresh.observe(rest, g0.copy())
    fresh.observe(q1, g0 + 0.02)
    src, state = Broyden(rest, rig, SERVOED), g0.copy()
    src.observe(rest, state)
    state += 0.02  # in place: the previous state must not move with it
    src.observe(q1, state)
    assert np.array_equal(src.jacobian(None, None), fresh.jacobian(None, None))
