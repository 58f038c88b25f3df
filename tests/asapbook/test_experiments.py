"""The validity map and the grasp-selection suite (asapbook.experiments.validity_map, .grasp_selection)."""

import numpy as np
import pytest

import asap
from asapbook.experiments import grasp_selection as G
from asapbook.experiments import validity_map as V


def test_rest_shapes_are_one_metre():
    for name, st in V.SETUPS.items():
        c = V.rest_shape(name)
        assert c.shape == (V.N, 2)
        # a ring's nodes are on a circle of circumference 1 m: the polygon is shorter by
        # 1 - (N / pi) sin(pi / N) (0.1 % for 40 nodes)
        polygon = V.N / np.pi * np.sin(np.pi / V.N) if st.closed else 1.0
        assert asap.rod_length(c, st.closed) == pytest.approx(V.LENGTH * polygon, rel=1e-5)
        st.rig.check(c, servoed=list(st.servoed_pool))  # the pool holds no gripped node


def test_goal_states_move_as_documented():
    start = V.SETUPS["ends"].rig.state(V.rest_shape("ends"))
    goal = V.goal_state("ends", -0.2, 0.1)
    np.testing.assert_allclose(goal - start, [[0, 0], [-0.2, 0.1]])
    clamp = V.goal_state("clamp", 0.5, 0.05) - V.SETUPS["clamp"].rig.state(V.rest_shape("clamp"))
    np.testing.assert_allclose(clamp, [[-0.1, 0.05, 0.5]])
    ring = V.SETUPS["ring"]
    c = V.rest_shape("ring")
    g = V.goal_state("ring", -0.05, 0.0)
    # squeezing moves the second gripper towards the centre by 5 cm
    r0, r1 = np.linalg.norm(ring.rig.state(c)[1]), np.linalg.norm(g[1])
    assert r1 == pytest.approx(r0 - 0.05, abs=1e-12)


def test_the_paper_grasp_at_rest_is_stable_and_a_far_lift_of_the_clamp_is_not():
    # at the rest state the rates are those of the ARAP plant linearised at rest: positive
    rest_cell = V.map_cell("arap", "ends", (13, 26), 0.0, 0.0, points=3)
    assert rest_cell["valid"] and rest_cell["worst"] > 0
    assert rest_cell["strain"] < 1e-9 and rest_cell["s_min"] > 0.9999
    # the robot's grasp: pushed 0.1 m towards the clamp and moved 0.3 m sideways without a
    # turn, the offline law has a negative rate at the goal (a red cell of the map)
    far = V.map_cell("arap", "clamp", (20,), 0.0, -0.3, points=5)
    assert far["valid"] and far["goal_rate"] < 0 < rest_cell["goal_rate"]


def test_a_single_node_pulled_along_the_rod_is_predicted_to_stop_at_the_force_limit():
    # one servoed node of a rod held at its ends, moved towards an end: the cheapest way for
    # the ASAP model (which scales for free) pulls the grippers apart, beyond the 2 % a
    # force-limited robot allows, although the loop is locally stable at the target
    cell = V.map_cell("arap", "ends", (5,), -0.4, 0.15, points=5)
    assert cell["valid"] and cell["goal_rate"] > 0 and cell["stretch"] > V.LOOP.max_strain
    assert V.predicts_arrival(cell, with_stretch=False)
    assert not V.predicts_arrival(cell)
    assert V.predicts_arrival(cell, max_strain=cell["stretch"] + 1e-9)
    # two servoed nodes pin the similarity: no pull, predicted to arrive
    two = V.map_cell("arap", "ends", (13, 26), -0.1, 0.05, points=3)
    assert two["stretch"] < V.LOOP.max_strain and V.predicts_arrival(two)
    assert not V.predicts_arrival({"goal_rate": -0.1, "stretch": 0.0})
    with pytest.raises(KeyError):
        V.predicts_arrival({"goal_rate": 0.5})


def test_an_overstretched_goal_is_not_a_task():
    # pulling the far end 0.3 m outwards along the rod strains it far beyond MAX_STRAIN
    cell = V.map_cell("arap", "ends", (13, 26), 0.3, 0.0, points=3)
    assert not cell["valid"] and cell["strain"] > V.MAX_STRAIN


def test_cases_are_seeded_and_spread_over_the_setups():
    a, b = V.sample_cases(20, seed=3), V.sample_cases(20, seed=3)
    assert a == b and a != V.sample_cases(20, seed=4)
    assert [c.setup for c in a[:5]] == list(V.SETUPS)
    for c in a:
        st = V.SETUPS[c.setup]
        assert set(c.servoed) <= set(st.servoed_pool) and 1 <= len(c.servoed) <= 3
        assert all(np.diff(c.servoed) >= 3)
        (lo_u, hi_u), (lo_v, hi_v) = st.ranges
        assert lo_u <= c.u <= hi_u and lo_v <= c.v <= hi_v


def test_a_checked_case_runs_the_loop_to_the_map_targets():
    case = V.Case(0, "ends", (13, 26), -0.1, 0.05)
    out = V.run_case("arap", case, loop=V.LOOP.replace(steps=600), every=100)
    assert out["valid"] and out["run_ok"]
    # a stable path on the paper's grasp: the loop arrives within the tolerance
    assert out["worst"] > 0 and out["converged"] and out["final_error"] < V.LOOP.tol
    assert np.isfinite(out["own_worst"]) and out["own_end"] > 0
    assert out["initial_error"] > out["final_error"]
    # two servoed nodes, two end grippers: as many features as coordinates, no slice
    assert out["slice_arrives"] is None and out["slice_length"] is None
    assert V.predicts_on_slice(out)


def test_a_single_servoed_node_is_predicted_from_its_slice():
    # the loop keeps to g0 + range(J^+), which meets the target only with the rod stretched
    # beyond the strain limit: predicted to stop, and the force-limited loop does stop,
    # although the rates at the targets' own grippers are positive
    case = V.Case(0, "ends", (5,), -0.45, 0.15)
    out = V.run_case("arap", case, loop=V.LOOP.replace(steps=300), every=100)
    assert out["goal_rate"] > 0 and out["slice_reached"] == 1.0
    assert out["slice_length"] > 1.0 + V.LOOP.max_strain and out["slice_arrives"] is False
    assert not V.predicts_on_slice(out) and out["blocked"] and not out["converged"]


def test_predicts_on_slice_uses_the_slice_where_there_is_one():
    assert V.predicts_on_slice({"goal_rate": 0.4, "slice_arrives": None})
    assert not V.predicts_on_slice({"goal_rate": -0.4})
    assert not V.predicts_on_slice({"goal_rate": 0.4, "slice_arrives": False})
    assert V.predicts_on_slice({"goal_rate": -0.4, "slice_arrives": True})
    with pytest.raises(KeyError):
        V.predicts_on_slice({"slice_arrives": None})


def test_map_specs_and_jobs_cover_every_plant_and_setup():
    specs = V.map_specs(points=3)
    assert len(specs) == len(V.PLANTS) * (len(V.SETUPS) + 1)
    assert {(s.plant, s.setup) for s in specs if s.kind == "targets"} == {
        (p, n) for p in V.PLANTS for n in V.SETUPS
    }
    jobs = V.map_jobs(specs[0])
    assert len(jobs) == 9 and jobs[0][3:] == (specs[0].us[0], specs[0].vs[0])
    servoed = next(s for s in specs if s.kind == "servoed")
    assert all(len(j[2]) == 1 and j[4] == servoed.fixed for j in V.map_jobs(servoed))


def test_unknown_plant_is_named():
    with pytest.raises(ValueError, match="unknown plant 'steel'"):
        V.make_plant("steel", V.rest_shape("ends"), V.SETUPS["ends"].rig)


@pytest.fixture(scope="module")
def grasp_tasks():
    return G.generate(3, "arap", seed=5)


def test_grasp_tasks_are_seeded_and_drawn_as_documented(grasp_tasks):
    assert grasp_tasks == G.generate(3, "arap", seed=5)
    assert grasp_tasks != G.generate(3, "arap", seed=6)
    for t in grasp_tasks:
        i, j = t.generating
        assert j - i >= 6 and 1 <= len(t.servoed) <= 3
        assert all(min(abs(k - i), abs(k - j)) >= 2 for k in t.servoed)
        assert not set(t.random) & set(t.servoed)
        assert np.shape(t.targets) == (len(t.servoed), 2)


def test_grasp_task_targets_are_where_the_generating_grasp_puts_the_rod(grasp_tasks):
    # redo the documented drive: rest to the goal along the straight path, 40 equal steps
    rest = G.rest_shape()
    for t in grasp_tasks:
        rig = asap.Rig(gripped=t.generating)
        plant = asap.ARAPRod(rest, rig)
        start, goal = rig.state(rest), np.asarray(t.goal)
        for s in np.linspace(0.0, 1.0, 41)[1:]:
            q = plant.equilibrium(rig.positions((1 - s) * start + s * goal, rest))
        np.testing.assert_allclose(q[list(t.servoed)], t.targets, atol=1e-9)
        assert np.abs(goal - start).max() <= 0.2 and asap.edge_strain(q, rest) <= V.MAX_STRAIN


def test_evaluate_runs_the_four_grasps(grasp_tasks):
    t = grasp_tasks[0]
    out = G.evaluate(t, loop=V.LOOP.replace(steps=50), stride=13, keep=1)
    assert set(G.GRASPS) <= {k[: -len("_run")] for k in out if k.endswith("_run")}
    for g in G.GRASPS:
        run = out[g + "_run"]
        assert isinstance(run["success"], bool) and run["steps"] <= 50
    assert out["chosen"] is None or not set(out["chosen"]) & set(t.servoed)


def test_slice_of_a_case_only_where_it_has_one():
    rest = V.rest_shape("ends")
    one = asap.ShapeController(rest, [5], V.SETUPS["ends"].rig)
    targets = rest[[5]] + np.array([[0.0, 0.05]])
    rep, plant = V.slice_of("arap", rest, one, targets)
    assert rep.reached == 1.0 and rep.error < 1e-6
    np.testing.assert_allclose(plant.shape[5], targets[0], atol=1e-6)  # left at its end
    two = asap.ShapeController(rest, [13, 26], V.SETUPS["ends"].rig)
    assert V.slice_of("arap", rest, two, rest[[13, 26]]) is None  # as many features as inputs
    clamp = V.SETUPS["clamp"].rig
    pose = asap.ShapeController(V.rest_shape("clamp"), [20], clamp)
    assert V.slice_of("arap", V.rest_shape("clamp"), pose, rest[[20]]) is None  # law (13)
