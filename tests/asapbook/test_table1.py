"""Table I of the paper (Sect. V-B): the data, the reconstructed set-ups and the replay of experiment 1.

The checks are independent of the code under test where it matters: Table I
is compared with a verbatim copy of the paper's table parsed here, the
reconstructed initial shapes are checked to be ARAP equilibria with the
package's gradient of eq. (1) (not the plant's Newton solver), and features
are recomputed from node positions by hand.
"""

from __future__ import annotations

import re
from dataclasses import replace

import numpy as np
import pytest

import asap
from asapbook.experiments import table1 as T

# Table I as printed in the paper (Sect. V-B), copied verbatim.
PAPER_TABLE = """
1	[0.086, 0.650, 1.609]	[0.296, 0.502, 1.915]
2	[-0.027, 0.266, 1.467]	[-0.146, 0.198, 1.258]
3	[0.019, 0.678, 1.571]	[-0.283, 0.551, 1.144]
4	Initial position ( $m, m$ )	Target position ( $m, m$ )
	[0.047, 0.601]	[0.096, 0.505]
	[0.072, 0.772]	[0.226, 0.619]
5	[0.037, 0.564]	[-0.345, 0.425]
	[0.072, 0.735]	[-0.273, 0.584]
6	[-0.065, 0.529]	[0.040, 0.519]
	[-0.044, 0.640]	[0.101, 0.614]
	[-0.012, 0.753]	[0.177, 0.715]
7	[-0.044, 0.529]	[-0.232, 0.470]
	[-0.024, 0.659]	[-0.234, 0.601]
	[-0.006, 0.787]	[-0.204, 0.719]
"""


def _parse_paper_table():
    rows: dict[int, list] = {}
    current = None
    for line in PAPER_TABLE.strip().splitlines():
        head = re.match(r"^(\d)\t", line)
        if head:
            current = int(head.group(1))
            rows.setdefault(current, [])
        vectors = re.findall(r"\[([^\]]+)\]", line)
        if len(vectors) == 2:
            rows[current].append([[float(v) for v in vec.split(",")] for vec in vectors])
    return rows


def test_table_matches_the_paper():
    rows = _parse_paper_table()
    assert sorted(rows) == [e.number for e in T.TABLE1] == list(range(1, 8))
    for e in T.TABLE1:
        paper = rows[e.number]
        assert e.n_points == len(paper)
        assert e.initial == tuple(tuple(p[0]) for p in paper)
        assert e.target == tuple(tuple(p[1]) for p in paper)
        assert e.feature == ("pose" if e.number <= 3 else "position")
    assert [e.n_points for e in T.TABLE1] == [1, 1, 1, 2, 2, 3, 3]
    assert [len(e.target_vector) for e in T.TABLE1] == [3, 3, 3, 4, 4, 6, 6]


def test_experiment_lookup_rejects_unknown_numbers():
    assert T.experiment(5).number == 5
    with pytest.raises(ValueError, match="experiments 1-7"):
        T.experiment(8)


def _free_gradient(geo, q):
    """ARAP gradient (eq. (1) with rotations) on the nodes that are not held."""
    g = asap.arap_gradient(q, geo.rest)
    free = np.setdiff1d(np.arange(geo.n), geo.constrained)
    return g[free]


@pytest.mark.parametrize("number", range(1, 8))
def test_stored_geometry_reproduces_the_initial_values(number):
    e, geo = T.experiment(number), T.GEOMETRIES[number]
    q = geo.shape()
    # the rod holds its anchor and gripper where the set-up says ...
    np.testing.assert_allclose(q[list(geo.anchored)], geo.anchor_positions(), atol=1e-12)
    mid = 0.5 * (q[geo.gripper[0]] + q[geo.gripper[1]])
    d = q[geo.gripper[1]] - q[geo.gripper[0]]
    np.testing.assert_allclose(mid, geo.grip[:2], atol=1e-12)
    assert abs(asap.wrap_angle(np.arctan2(d[1], d[0]) - geo.grip[2])) < 1e-9
    # ... is an equilibrium of the ARAP energy (checked with the energy's own gradient) ...
    assert np.abs(_free_gradient(geo, q)).max() < 1e-8
    # ... and, with hand-computed features, shows Table I's initial values
    s = list(geo.servoed)
    tol_pos, tol_ang = T.INITIAL_TOLERANCE[number]
    if e.feature == "pose":
        i, j = s
        pos = 0.5 * (q[i] + q[j])
        ang = np.arctan2(q[j, 1] - q[i, 1], q[j, 0] - q[i, 0])
        assert np.hypot(*(pos - e.initial_array[0, :2])) < tol_pos
        assert abs(asap.wrap_angle(ang - e.initial_array[0, 2])) < tol_ang
    else:
        # a point at a fractional index lies on the segment between its two closest nodes
        pts = np.array([(1 - (a - int(a))) * q[int(a)] + (a - int(a)) * q[int(a) + 1] for a in s])
        dist = np.hypot(*(pts - e.initial_array).T)
        assert dist.max() < tol_pos
    # the rod is not stretched: the paper's s ~ 1 regime
    assert abs(asap.rod_length(q) / geo.length - 1.0) < 5e-3


def test_initial_tolerance_is_the_chapter_claim_for_every_experiment():
    for k in range(1, 8):
        assert T.INITIAL_TOLERANCE[k] == (2e-3, 0.02)


def test_stored_targets_are_reachable_equilibria_for_experiments_1_to_5():
    for k in range(1, 6):
        e, geo = T.experiment(k), T.GEOMETRIES[k]
        assert geo.target_grip is not None
        m = T.mismatch(e, geo, "target")
        assert m[: e.n_points].max() < 1e-3
        if e.feature == "pose":
            assert m[-1] < 0.01


def test_geometry_roles_and_servoed_nodes():
    for k, geo in T.GEOMETRIES.items():
        e = T.experiment(k)
        held = set(geo.constrained)
        assert len(held) == 4 and not held & set(geo.servoed)
        assert all(1 + T.MARGIN <= i <= geo.n - 2 - T.MARGIN for i in geo.servoed)
        if e.feature == "pose":
            assert len(geo.servoed) == 2 and geo.servoed[1] == geo.servoed[0] + 1
        else:
            assert len(geo.servoed) == e.n_points and list(geo.servoed) == sorted(geo.servoed)
            # points between nodes only where nodes cannot fit (experiments 6 and 7)
            assert geo.between_nodes == (k in (6, 7))
        assert geo.length in set(T.RODS.values())


def test_bending_of_a_uniform_arc_is_its_turning_angle():
    # E grows as the square of the turning angle, so sqrt(E/E_1) of a uniform arc
    # bent by theta is theta (to the accuracy of the quadratic law for small angles)
    n, L = T.N_NODES, 0.87
    for theta in (0.05, 0.3, 0.6):
        phi = np.linspace(0.0, theta, n)
        arc = (L / theta) * np.column_stack([np.sin(phi), 1.0 - np.cos(phi)])
        assert T.bending(arc, L) == pytest.approx(theta, rel=2e-3)
    assert T.bending(asap.straight_rod(n, L, angle=0.3, origin=(1.0, 2.0)), L) == pytest.approx(
        0.0, abs=1e-7
    )


def test_features_by_hand():
    q = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 2.0]])
    np.testing.assert_allclose(T.features(q, (1, 2), "pose"), [[1.0, 0.5, np.pi / 2]])
    np.testing.assert_allclose(T.features(q, (0, 3), "position"), [[0.0, 0.0], [0.0, 2.0]])
    err = T.feature_error([[1.0, 0.5, np.pi - 0.1]], [[1.0, 0.6, -np.pi + 0.1]], "pose")
    np.testing.assert_allclose(err, [0.1, 0.2], atol=1e-12)
    with pytest.raises(ValueError, match="feature"):
        T.features(q, (0, 1), "curvature")


def test_refit_of_experiment_1_from_a_straight_rod():
    # the search, re-run for the stored servoed nodes: from a straight rod laid along the
    # initial tangent, the least-squares fit finds a set-up showing Table I's initial and
    # target values
    e, stored = T.experiment(1), T.GEOMETRIES[1]
    guess = T.straight_guess(e, stored.length, stored.anchored_end, stored.servoed)
    assert T.mismatch(e, guess)[0] < 1e-9  # the straight rod already passes through the point
    geo, r = T.fit(e, guess, max_nfev=60)
    assert T.mismatch(e, geo).max() < 1e-3
    m = T.mismatch(e, geo, "target")
    assert m[0] < 1e-3 and m[1] < 0.01

    # ... and the stored set-up, made by this search with an earlier solver, still fits as
    # well with this one. The 60-evaluation fit stops in a flat valley of the cost, at a
    # point the solver's round-off moves (by up to 0.09 in the base angle), so the refit is
    # not compared with the stored numbers, only held to the same criteria
    assert T.mismatch(e, stored).max() < 1e-3
    ms = T.mismatch(e, stored, "target")
    assert ms[0] < 1e-3 and ms[1] < 0.01


def test_experiment_1_converges_in_simulation():
    e, geo = T.experiment(1), T.GEOMETRIES[1]
    rec = T.replay(1)
    assert rec.converged and bool(np.all(rec.plant_converged))
    q = rec.shapes[-1]
    i, j = geo.servoed
    pos = 0.5 * (q[i] + q[j])
    ang = np.arctan2(q[j, 1] - q[i, 1], q[j, 0] - q[i, 0])
    assert np.hypot(*(pos - e.target_array[0, :2])) < 1e-3
    assert abs(asap.wrap_angle(ang - e.target_array[0, 2])) < 0.01
    assert np.abs(_free_gradient(geo, q)).max() < 1e-8
    # the anchor never moved and the robot respected its speed limits
    np.testing.assert_allclose(q[list(geo.anchored)], geo.anchor_positions(), atol=1e-12)
    v = rec.velocities[:, 0, :]
    assert np.hypot(v[:, 0], v[:, 1]).max() <= T.SETTINGS.max_speed * (1 + 1e-12)
    assert np.abs(v[:, 2]).max() <= T.SETTINGS.max_rate * (1 + 1e-12)
    # the rod stays in the regime the paper's analysis assumes (s_k close to 1)
    assert rec.s_min.min() > 0.99 and rec.s_max.max() < 1.01


def test_range_split_is_an_orthogonal_decomposition():
    e, geo = T.experiment(4), T.GEOMETRIES[4]
    ctrl = geo.controller(e.feature)
    q = geo.shape()
    Pe, Qe = T.range_split(ctrl, q, geo.grip, e.target_vector)
    err = ctrl.error(q[list(geo.servoed)], e.target_vector)
    np.testing.assert_allclose(Pe + Qe, err, atol=1e-15)
    J = ctrl.jacobian(np.array([geo.grip]), q[list(geo.servoed)])
    assert np.abs(J.T @ Qe).max() < 1e-10 * np.abs(J).max() * np.linalg.norm(err)
    # P e is in range(J): J x = P e has an exact solution
    x, *_ = np.linalg.lstsq(J, Pe, rcond=None)
    np.testing.assert_allclose(J @ x, Pe, atol=1e-12)


def test_arap_jacobian_matches_a_finite_step():
    e, geo = T.experiment(5), T.GEOMETRIES[5]
    q = geo.shape()
    J = T.arap_jacobian(geo, e, q, geo.grip)
    dg = np.array([1e-4, -2e-4, 5e-4])
    plant = geo.plant()
    plant.shape = q.copy()
    q1 = plant.equilibrium(geo.constrained_positions(np.asarray(geo.grip) + dg))
    df = (T.features(q1, geo.servoed, e.feature) - T.features(q, geo.servoed, e.feature)).ravel()
    np.testing.assert_allclose(J @ dg, df, atol=2e-3 * np.abs(df).max())


def test_arap_jacobian_matches_the_plants_implicit_derivative():
    # central differences of the equilibrium against -H_ff^-1 H_fc of the plant, composed with eq. (12)
    e, geo = T.experiment(7), T.GEOMETRIES[7]
    plant = geo.plant()
    q = geo.shape(plant=plant)
    Jq = (
        plant.equilibrium_jacobian()
    )  # (2n, 8): columns x, y of the gripped pair, then the anchored pair
    assert plant.constrained == [*geo.gripper, *geo.anchored]
    Jgp = asap.gripper_jacobian(geo.grip[2], geo.segment)
    nodes, W = asap.rod_points(geo.servoed, geo.n)  # the points between nodes: W @ q[nodes]
    rows = np.ravel([[2 * i, 2 * i + 1] for i in nodes])
    expected = np.kron(W, np.eye(2)) @ Jq[rows][:, 0:4] @ Jgp
    J = T.arap_jacobian(geo, e, q, geo.grip)
    np.testing.assert_allclose(J, expected, atol=1e-5 * np.abs(expected).max())


def test_candidate_servoed_by_brute_force():
    # every pair (i, j) of nodes within the margins whose gap can span the two points of
    # experiment 4 (initial and target distance, 0.5 % stretch allowed) but is at most
    # 1.3 times that distance
    e = T.experiment(4)
    seg = 0.87 / 49
    d = max(
        np.linalg.norm(np.diff(e.initial_array, axis=0)),
        np.linalg.norm(np.diff(e.target_array, axis=0)),
    )
    lo, hi = 1 + T.MARGIN, 48 - T.MARGIN
    expected = {
        (i, j)
        for i in range(lo, hi + 1)
        for j in range(i + 1, hi + 1)
        if (j - i) * seg * 1.005 >= d and (j - i) * seg <= 1.3 * d
    }
    got = T.candidate_servoed(e, 0.87)
    assert len(got) == len(set(got)) and set(got) == expected
    pose = T.candidate_servoed(T.experiment(1), 0.87)
    assert pose == [(i, i + 1) for i in range(lo, hi)]


def test_is_robust_detects_a_jump_between_mirror_equilibria():
    # a fit of experiment 7 that ended with the target gripper pose parallel to the clamp
    # (beta_g = phi): on either side of it the equilibrium solved from rest is a different
    # branch, and the target mismatch jumps by many centimetres

    e = T.experiment(7)
    phi = 2.0042414713102885
    geo = T.Geometry(
        0.87,
        "first",
        base=(-0.048886, 0.276558),
        base_angle=phi,
        grip=(0.069575, 1.128372, 1.111463),
        servoed=(14, 22, 29),
        target_grip=(-0.092808, 1.018824, phi),
    )
    below = T.mismatch(e, replace(geo, target_grip=(-0.092808, 1.018824, phi - 1e-3)), "target")
    above = T.mismatch(e, replace(geo, target_grip=(-0.092808, 1.018824, phi + 1e-3)), "target")
    assert np.abs(above - below).max() > 0.1
    assert not T.is_robust(e, geo)
    assert all(T.is_robust(T.experiment(k), g) for k, g in T.GEOMETRIES.items())


def test_features_and_controller_for_points_between_nodes():
    e, geo = T.experiment(6), T.GEOMETRIES[6]
    assert geo.between_nodes
    q = geo.shape()
    f = T.features(q, geo.servoed, "position")
    np.testing.assert_allclose(f, asap.points_at(q, geo.servoed))
    ctrl = geo.controller("position")
    nodes, W = asap.rod_points(geo.servoed, geo.n)
    assert ctrl.servoed == nodes and np.array_equal(ctrl.weights, W)
    np.testing.assert_allclose(
        ctrl.error(q[nodes], e.target_vector), (f - e.target_array).ravel(), atol=1e-15
    )
    with pytest.raises(ValueError, match="pose"):
        geo.controller("pose")
    # integral indices keep the plain node controller
    g4 = T.GEOMETRIES[4]
    assert not g4.between_nodes and g4.controller("position").weights is None


@pytest.mark.parametrize("number", [6, 7])
def test_fit_points_recovers_the_stored_set_up_within_two_millimetres(number):
    # from the node-based fit (which misses Table I by several millimetres), freeing the
    # points along the rod gives the stored set-up, within 2 mm of Table I
    e, start = T.experiment(number), T.NODE_FITS[number]
    assert not start.between_nodes
    before = T.mismatch(e, start).max()
    geo, r = T.fit_points(e, start)
    after = T.mismatch(e, geo).max()
    assert before > 4e-3 and after < 1e-3, (before, after)
    assert geo.between_nodes and all(1 + T.MARGIN <= a <= geo.n - 2 - T.MARGIN for a in geo.servoed)
    assert abs(asap.rod_length(geo.shape()) / geo.length - 1.0) < 1e-3
    stored = T.GEOMETRIES[number]

    def numbers(g):
        return np.array([*g.base, g.base_angle, *g.grip, *g.target_grip, *g.servoed])

    np.testing.assert_allclose(numbers(geo), numbers(stored), atol=1e-4)
    assert T.is_robust(e, stored)


def test_fit_points_needs_position_features():
    with pytest.raises(ValueError, match="position"):
        T.fit_points(T.experiment(1), T.GEOMETRIES[1])
