"""asapbook.experiments.claims: material points, the fine plant seen coarsely, length as units, rings."""

from __future__ import annotations

import numpy as np
import pytest

import asap
from asap.plants import fd_equilibrium_jacobian
from asapbook.experiments import claims as C

# ------------------------------------------------------------------ material points


def test_material_nodes_are_the_same_points_for_every_n():
    assert C.material_nodes((0.3, 0.7), 21) == [6, 14]
    assert C.material_nodes((0.3, 0.7), 201) == [60, 140]
    for s in C.SEGMENTS:  # every swept rod has the chapter's points on nodes
        for pts in (*C.FIG3_POINTS, C.TABLE1_POINTS, C.SUITE_POINTS):
            nodes = C.material_nodes(pts, s + 1)
            np.testing.assert_allclose(np.array(nodes) / s, pts, atol=1e-12)
    with pytest.raises(ValueError, match="not a node"):
        C.material_nodes((0.33,), 21)
    with pytest.raises(ValueError, match="not a node"):
        C.material_nodes((1.2,), 11)


def test_fig3_model_jacobian_is_the_interpolation_for_every_n():
    # a straight rod held at its two ends: ASAP's equilibrium is the similarity that carries
    # the ends (zero energy), so a point at u moves as (1 - u) q_0 + u q_end
    expected = np.kron([[0.7, 0.3], [0.3, 0.7]], np.eye(2))
    for n in (11, 31, 201):
        np.testing.assert_allclose(C.model_jacobian("fig3", n), expected, atol=1e-10)


def test_table1_model_jacobian_converges_with_n():
    ref = C.model_jacobian("table1", 401)
    gaps = [np.abs(C.model_jacobian("table1", n) - ref).max() for n in (11, 21, 41, 81)]
    assert np.all(np.diff(gaps) < 0)
    assert gaps[-1] < 0.3 * gaps[0]
    # translations of the rod's end: the x column moves the points along x only
    J = C.model_jacobian("table1", 41)
    assert np.abs(J[1::2, 0]).max() < 1e-12 and np.abs(J[0::2, 1]).max() < 1e-12
    with pytest.raises(ValueError, match="unknown task"):
        C.model_jacobian("ring", 11)


def test_end_frame_pose_keeps_the_rod_end():
    pose = np.array([0.3, -0.2, 0.7])
    moved = C._end_frame_pose(pose, 0.05, 0.01)
    t = np.array([np.cos(0.7), np.sin(0.7)])
    np.testing.assert_allclose(moved[:2] + 0.005 * t, pose[:2] + 0.025 * t, atol=1e-15)
    assert moved[2] == pose[2]


# ------------------------------------------------------------------------ Resampled


def _clamped(n, nf, kind=asap.ARAPRod):
    rig = asap.Rig(grippers=((n - 2, n - 1),), anchored=(0, 1))
    fine = kind(asap.straight_rod(nf, 1.0), C.Resampled.fine_constrained(rig, n, nf))
    return rig, C.Resampled(fine, rig, n)


def test_resampled_maps_the_roles_to_the_fine_rod():
    rig, pl = _clamped(6, 21)
    assert pl.fine.constrained == [19, 20, 0, 1] and pl.r == 4
    assert C.Resampled.fine_constrained(asap.Rig.both_ends(11), 11, 101) == [0, 100]
    np.testing.assert_array_equal(pl.shape, asap.straight_rod(6, 1.0))
    state = rig.state(pl.rest) + [[-0.1, 0.15, 0.6]]
    q = pl.equilibrium(rig.place(state, pl.rest[[0, 1]], rig.grip_lengths(pl.rest)))
    f = pl.fine.shape
    # the end node is shared; the fine pair has the coarse pair's direction, one fine segment
    np.testing.assert_allclose(f[20], q[5], atol=1e-15)
    d, df = q[5] - q[4], f[20] - f[19]
    assert np.arctan2(d[1], d[0]) == pytest.approx(0.6) and np.arctan2(df[1], df[0]) == (
        pytest.approx(0.6)
    )
    assert np.hypot(*df) == pytest.approx(0.05)
    # the free coarse nodes are the fine rod's points at the same place along the rod
    np.testing.assert_allclose(q[2:4], f[[8, 12]], atol=1e-15)
    assert pl.length() == pytest.approx(asap.rod_length(f))
    np.testing.assert_allclose(pl.scales(), asap.triad_scales(q, pl.rest))


def test_resampled_jacobian_matches_finite_differences():
    for rig, pl in (
        _clamped(6, 21),
        (
            asap.Rig.both_ends(6),
            C.Resampled(
                asap.ElasticRod(asap.straight_rod(21, 1.0), [0, 20]), asap.Rig.both_ends(6), 6
            ),
        ),
    ):
        if rig.law == 13:
            st = rig.state(pl.rest) + [[-0.1, 0.15, 0.6]]
            p = rig.place(st, pl.rest[[0, 1]], rig.grip_lengths(pl.rest))
        else:
            p = np.array([[0.1, 0.05], [0.8, 0.1]])
        q = pl.equilibrium(p)
        J = pl.equilibrium_jacobian()
        Jfd = fd_equilibrium_jacobian(
            pl, q, p.ravel(), lambda x: x.reshape(-1, 2), lambda qq: qq.ravel(), h=1e-6
        )
        np.testing.assert_allclose(J, Jfd, atol=1e-7)


def test_resampled_shape_goes_back_exactly_or_lifts():
    rig, pl = _clamped(6, 21)
    st = rig.state(pl.rest)
    lengths, anchors = rig.grip_lengths(pl.rest), pl.rest[[0, 1]]
    q1 = pl.equilibrium(rig.place(st + [[-0.05, 0.1, 0.3]], anchors, lengths))
    f1 = pl.fine.shape.copy()
    pl.equilibrium(rig.place(st + [[-0.1, 0.2, 0.6]], anchors, lengths))
    pl.shape = q1  # a shape it returned: the fine shape comes back too
    np.testing.assert_array_equal(pl.fine.shape, f1)
    pl.shape = pl.rest  # any other coarse shape: interpolated along the rod
    np.testing.assert_allclose(pl.fine.shape, asap.straight_rod(21, 1.0), atol=1e-15)


def test_resampled_refuses_what_it_cannot_map():
    rig = asap.Rig.both_ends(7)
    with pytest.raises(ValueError, match="not a multiple"):
        C.Resampled(asap.ARAPRod(asap.straight_rod(21, 1.0), [0, 20]), rig, 7)
    with pytest.raises(ValueError, match="must constrain"):
        C.Resampled(asap.ARAPRod(asap.straight_rod(19, 1.0), [0, 17]), rig, 7)
    ring = asap.Rig.ring(12, 2)
    with pytest.raises(ValueError, match="open rods"):
        C.Resampled(asap.ARAPRod(asap.ring_rod(12, 1.0), ring), ring, 12)


# ------------------------------------------------------------------- the swept tasks


def test_length_is_a_change_of_units_on_the_arap_rod():
    # ARAP and ASAP are invariant to scaling the rest shape; with targets, tolerance and
    # speed limits scaled, the whole closed loop is the same in rod lengths
    for name, n, base in (("fig3", 11, 1.0), ("table1", 21, 0.87)):
        a, ra = C.run(name, "arap", n, base)
        b, rb = C.run(name, "arap", n, base / 2)
        assert a.steps == b.steps and a.converged == b.converged
        for x, y in zip(ra, rb):
            np.testing.assert_allclose(y.shapes / (base / 2), x.shapes / base, atol=1e-8)
        np.testing.assert_allclose(np.array(b.final_error) * 2, a.final_error, rtol=1e-6)


def test_the_fine_plant_does_not_see_the_controllers_n_in_fig3():
    # the Fig. 3 controller is the same matrix for every n (the interpolation), so on the
    # one fine plant the runs of two n are the same run
    a, ra = C.run("fig3", "elastic", 11, 1.0)
    b, rb = C.run("fig3", "elastic", 21, 1.0)
    assert a.steps == b.steps
    for x, y in zip(ra, rb):
        np.testing.assert_allclose(x.errors, y.errors, atol=1e-7)  # the solver tolerance


def test_tasks_and_errors():
    t = C.task("table1", 21, 0.87)
    assert t.rig.law == 13 and t.stages[0][0] == (12, 16)
    # the clamp is one segment of the n's rod long
    assert np.hypot(*(t.anchors[1] - t.anchors[0])) == pytest.approx(0.87 / 20)
    assert C.task("fig3", 31, 2.0).settings.tol == pytest.approx(2e-4)
    with pytest.raises(ValueError, match="unknown task"):
        C.task("nope", 11, 1.0)
    with pytest.raises(ValueError, match="unknown plant"):
        C.make_plant("mujoco", t)


def test_sweep_lists():
    runs = C.sweep_runs()
    assert len(runs) == 2 * 2 * (len(C.SEGMENTS) + len(C.LENGTHS))
    assert len(set(runs)) == len(runs) - 2  # fig3 at 1 m with 51 nodes appears in both sweeps
    assert (C.LENGTH_SWEEP_NODES, 1.0) in C.suite_runs()


def test_same_run():
    a = {"converged": [True], "steps": [10], "final_error": [1e-4], "s_min": 0.99}
    assert C.same_run(a, dict(a))
    assert not C.same_run(a, {**a, "steps": [11]})
    assert not C.same_run(a, {**a, "final_error": [1.0001e-4]})
    assert C.same_run(a, {**a, "s_min": 0.99 * (1 + 1e-12)})


def test_suite_is_seeded_and_valid():
    a = C.generate_suite(2, seed=3)
    assert a == C.generate_suite(2, seed=3)
    for t in a:
        targets, strain, ok = C.suite_targets(t)
        assert ok and strain <= C.MAX_STRAIN and targets.shape == (len(t.points), 2)
        (lo_x, hi_x), (lo_y, hi_y), (lo_b, hi_b) = C.SUITE_MOVES
        assert lo_x <= t.move[0] <= hi_x and lo_y <= t.move[1] <= hi_y
        assert lo_b <= t.move[2] <= hi_b


# ----------------------------------------------------------------------------- rings


def test_ring_rest_and_servoed():
    rest = asap.ring_rod(60, 1.0)
    assert asap.rod_length(rest, closed=True) == pytest.approx(1.0)
    assert C.ring_servoed(2, 15, 60) == [15, 45]
    assert C.ring_servoed(3, 8, 60) == [8, 28, 48]


def test_ring_theory_rate():
    # the pinched ring: the loaded diameter shortens by (pi/4 - 2/pi) P R^3/EI, the other
    # lengthens by (2/pi - 1/2) P R^3/EI
    expected = -(2 / np.pi - 0.5) / (np.pi / 4 - 2 / np.pi)
    assert C.ring_theory_rate(np.pi / 2, 2) == pytest.approx(expected, abs=1e-9)
    assert C.ring_theory_rate(0.0, 3) == pytest.approx(1.0)
    a = np.linspace(0.1, 1.0, 5)
    np.testing.assert_allclose(C.ring_theory_rate(a, 3), C.ring_theory_rate(-a + 2 * np.pi / 3, 3))


def test_asap_ring_held_at_two_points_only_moves_as_a_similarity():
    rest = asap.ring_rod(20, 1.0)
    rig = asap.Rig.ring(20, 2)
    plant = asap.ASAPRod(rest, rig)
    g = rest[[0, 10]] + [[0.03, 0.01], [-0.02, 0.04]]
    q = plant.equilibrium(g)
    # the similarity z -> a z + b (complex numbers) that carries the two gripped nodes
    z, w = rest[:, 0] + 1j * rest[:, 1], q[:, 0] + 1j * q[:, 1]
    a = (w[10] - w[0]) / (z[10] - z[0])
    b = w[0] - a * z[0]
    np.testing.assert_allclose(w, a * z + b, atol=1e-12)


def test_two_position_grippers_on_a_ring_have_one_rate_off_one():
    # with two position grippers the model's Jacobian is a similarity's: translations and
    # the rotation are exact (rates 1); the fourth rate is the plant's relative change of the
    # servoed points' distance per relative change of the grippers' distance
    n = 40
    rest = asap.ring_rod(n, 1.0)
    servoed = [7, 23]
    rates = C.ring_rates("arap", 2, False, servoed, n)[0]
    assert np.abs(rates.imag).max() < 1e-9
    np.testing.assert_allclose(np.sort(rates.real)[1:], 1.0, atol=1e-8)
    plant = asap.ARAPRod(rest, asap.Rig.ring(n, 2))
    g0 = rest[[0, 20]]
    eps = 1e-6
    d = []
    for s in (eps, -eps):
        plant.shape = rest.copy()
        q = plant.equilibrium(g0 * (1 + s))  # the grippers apart (or together) about the centre
        d.append(np.hypot(*(q[23] - q[7])))
    lam = (d[0] - d[1]) / (2 * eps) / np.hypot(*(rest[23] - rest[7]))
    assert np.sort(rates.real)[0] == pytest.approx(lam, abs=1e-5)


def test_ring_rates_follow_the_inextensible_ring_theory():
    for count, offset in ((2, 15), (2, 5), (3, 8)):
        rate = C.ring_rates("elastic", count, False, C.ring_servoed(count, offset))[0].real.min()
        theory = C.ring_theory_rate(2 * np.pi * offset / C.RING_NODES, count)
        assert rate == pytest.approx(theory, abs=0.02)


def test_ring_cases_converge_near_the_grippers_and_not_far():
    near = C.run_ring(C.RingCase(2, False, 5), "arap")
    far = C.run_ring(C.RingCase(2, False, 15), "arap")
    assert near.converged and not far.converged
    assert far.error_norm.max() > 3 * far.error_norm[0]


def test_compare_counts_pairs_and_adjusts():
    # three settings on four tasks; runs made up so that every number is known
    runs = {}
    flags = {(1,): [True, True, False, True], (2,): [True, False, False, True], (3,): [False] * 4}
    for key, fl in flags.items():
        for i, f in enumerate(fl):
            runs[(i, *key)] = {"converged": f, "steps": 10 * key[0] + i}
    rows = C.compare(runs, range(4), [(1,), (2,), (3,)], (1,))
    assert [r["successes"] for r in rows] == [3, 2, 0]
    assert rows[0]["test"] is None and rows[0]["p_holm"] is None
    assert rows[1]["test"]["b10"] == 0 and rows[1]["test"]["b01"] == 1
    assert rows[2]["test"]["b01"] == 3
    # Holm: the smaller p (0.25, setting 3) times 2, the larger (1.0) kept
    assert rows[2]["p_holm"] == pytest.approx(0.5) and rows[1]["p_holm"] == pytest.approx(1.0)
    # steps of setting 2 over setting 1 on tasks 0 and 3: 20/10 and 23/13
    assert rows[1]["ratio"][0] == pytest.approx(np.median([2.0, 23 / 13]))
    assert np.isnan(rows[2]["ratio"][0])
