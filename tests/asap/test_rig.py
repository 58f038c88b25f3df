"""asap.Rig: who holds which node, the law, the plants' order, and gripper state <-> positions."""

from __future__ import annotations

import numpy as np
import pytest

import asap


def test_factories_and_what_they_know():
    n = 10
    ends = asap.Rig.both_ends(n)
    assert (ends.law, ends.held, ends.constrained, ends.state_size) == (11, (0, 9), (0, 9), 4)
    clamp = asap.Rig.clamped(n)
    assert (clamp.law, clamp.held, clamp.anchored, clamp.constrained) == (
        13,
        (8, 9),
        (0, 1),
        (8, 9, 0, 1),
    )
    assert clamp.n_grippers == 1 and clamp.gripper_dof == 3 and clamp.state_size == 3
    last = asap.Rig.clamped(n, "last")
    assert last.grippers == ((0, 1),) and last.anchored == (9, 8)
    both = asap.Rig.pose_ends(n)
    assert both.grippers == ((0, 1), (8, 9)) and both.state_size == 6
    ring = asap.Rig.ring(12, 3)
    assert ring.closed and ring.gripped == (0, 4, 8)
    pring = asap.Rig.ring(12, 2, pose=True)
    assert pring.grippers == ((0, 1), (6, 7))
    with pytest.raises(ValueError, match="'first' or 'last'"):
        asap.Rig.clamped(n, "middle")


def test_the_rig_is_frozen_and_normalised():
    rig = asap.Rig(gripped=[np.int64(0), 9.0], anchored=np.array([4]))
    assert rig.gripped == (0, 9) and rig.anchored == (4,)
    assert rig == asap.Rig(gripped=(0, 9), anchored=(4,)) and hash(rig) == hash(
        asap.Rig(gripped=(0, 9), anchored=(4,))
    )
    with pytest.raises(AttributeError):
        rig.gripped = (1, 2)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(), "exactly one of"),
        (dict(gripped=(0, 9), grippers=((7, 8),)), "exactly one of"),
        (dict(gripped=(0, 0, 9)), "listed twice"),
        (dict(gripped=(0, 9), anchored=(9,)), "also gripped"),
        (dict(grippers=((7, 8), (8, 9))), "held by two grippers"),
        (dict(grippers=((7, 8, 9),)), "two adjacent nodes"),
        (dict(gripped=(0, 1.5)), "integer"),
        (dict(grippers="ab"), "node pairs"),
    ],
)
def test_structural_errors_name_the_problem(kwargs, message):
    with pytest.raises(ValueError, match=message):
        asap.Rig(**kwargs)


def test_check_against_a_rest_shape():
    rest = asap.straight_rod(10, 1.0)
    assert np.array_equal(asap.Rig.both_ends(10).check(rest), rest)
    with pytest.raises(ValueError, match="out of range"):
        asap.Rig(gripped=(0, 10)).check(rest)
    with pytest.raises(ValueError, match="adjacent"):
        asap.Rig(grippers=((5, 7),)).check(rest)
    with pytest.raises(ValueError, match="pin"):
        asap.Rig(gripped=(3,)).check(rest)
    with pytest.raises(ValueError, match="also servoed"):
        asap.Rig.both_ends(10).check(rest, servoed=[9])
    # a pose gripper across the seam of a ring
    phi = 2 * np.pi * np.arange(10) / 10
    ring = np.c_[np.cos(phi), np.sin(phi)]
    asap.Rig(grippers=((9, 0),), anchored=(5,), closed=True).check(ring)
    with pytest.raises(ValueError, match="adjacent"):
        asap.Rig(grippers=((9, 0),), anchored=(5,)).check(ring)


def test_state_and_positions_are_inverse():
    rng = np.random.default_rng(0)
    q = asap.arc_rod(12, 1.0, 1.0) + 0.01 * rng.standard_normal((12, 2))
    for rig in (asap.Rig.both_ends(12), asap.Rig.clamped(12), asap.Rig.pose_ends(12)):
        state = rig.state(q)
        placed = rig.positions(state, q)
        np.testing.assert_allclose(placed, q[list(rig.constrained)], atol=1e-15)
        if rig.law == 13:
            for h, (i, j) in enumerate(rig.grippers):
                np.testing.assert_allclose(state[h], asap.gripper_pose(q[i], q[j]))
        # a moved state moves the held nodes and leaves the anchors alone
        moved = rig.positions(state + 0.1, q)
        np.testing.assert_allclose(moved[len(rig.held) :], q[list(rig.anchored)])
        assert not np.allclose(moved[: len(rig.held)], q[list(rig.held)])
    with pytest.raises(ValueError, match="gripper state must have shape"):
        asap.Rig.clamped(12).positions(np.zeros((1, 2)), q)


def test_grip_lengths_are_given_by_the_shape_or_the_caller():
    rest = asap.straight_rod(11, 1.0)
    rig = asap.Rig.clamped(11)
    np.testing.assert_allclose(rig.grip_lengths(rest), [0.1])
    pose = rig.state(rest)
    np.testing.assert_allclose(
        rig.positions(pose, rest, [0.2])[:2], [[0.85, 0.0], [1.05, 0.0]], atol=1e-15
    )
    assert asap.Rig.both_ends(11).grip_lengths(rest).size == 0


def test_a_closed_rig_makes_every_plant_a_ring():
    # the rig's closed flag reaches the plant's triads, edges and hinges
    phi = 2 * np.pi * np.arange(20) / 20
    ring = 0.2 * np.c_[np.cos(phi), np.sin(phi)]
    rig = asap.Rig.ring(20, 2)
    for plant in (asap.ARAPRod(ring, rig), asap.ElasticRod(ring, rig), asap.ASAPRod(ring, rig)):
        assert plant.closed
        q = plant.equilibrium(rig.positions(rig.state(ring) + [[0.0, 0.0], [-0.005, 0.0]], ring))
        e = np.hypot(*np.diff(q, axis=0, append=q[:1]).T) / np.hypot(
            *np.diff(ring, axis=0, append=ring[:1]).T
        )
        assert np.abs(e - 1).max() < 0.02, type(
            plant
        ).__name__  # no edge of the closed ring torn open


def test_settle_places_the_held_nodes_in_the_plants_order():
    # a clamped rod whose plant lists its constrained nodes in another order than the rig
    n = 12
    rest = asap.straight_rod(n, 1.0)
    rig = asap.Rig.clamped(n)
    plant = asap.ARAPRod(rest, list(reversed(rig.constrained)))
    state = rig.state(rest) + np.array([[-0.1, 0.2, 0.6]])
    q = rig.settle(plant, state, rest[list(rig.anchored)], rig.grip_lengths(rest))
    np.testing.assert_allclose(q[list(rig.anchored)], rest[list(rig.anchored)], atol=1e-12)
    np.testing.assert_allclose(rig.state(q), state, atol=1e-12)
    with pytest.raises(ValueError, match="same nodes"):
        rig.settle(asap.ARAPRod(rest, [0, n - 1]), state, rest[[0, 1]], [0.1])
