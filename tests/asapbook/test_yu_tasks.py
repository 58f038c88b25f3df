"""Yu et al.'s 100 planar desired shapes as benchmark tasks: the mapping onto the book's rod (frame,
scale, nodes, grasp, target gripper state estimate), the reachability figures, the schema, and a
short run."""

from __future__ import annotations

import dataclasses
import doctest

import numpy as np
import pytest

import asap
from asapbook.benchmark import (
    MAX_TASK_STRAIN,
    SETTINGS,
    Settings,
    load_tasks,
    run_one,
    same_task,
    save_tasks,
)
from asapbook.benchmark import yu_tasks as YT
from asapbook.datasets import yu2023 as Y

N = SETTINGS.n
L = SETTINGS.length


@pytest.fixture(scope="module")
def raw() -> np.ndarray:
    """The desired shapes read straight from the archive's member, ``(100, 10, 3)``."""
    with np.load(Y.ARCHIVE) as z:
        return z["desired_positions_2D"].astype(float).reshape(100, 10, 3)


@pytest.fixture(scope="module")
def tasks() -> list:
    return YT.yu_tasks("elastic")


def _expected(raw: np.ndarray, scale: str = "nominal") -> np.ndarray:
    """The declared rule, written out: Yu's left end at the start (0, -0.25) to the origin, +y to
    +x by a quarter turn clockwise, then scaled by L / 0.5 m (or by L / the polyline)."""
    x, y = raw[..., 0], raw[..., 1]
    moved = np.stack([y + 0.25, -x], axis=-1)
    if scale == "nominal":
        return moved * (L / 0.5)
    poly = np.linalg.norm(np.diff(raw[..., :2], axis=1), axis=2).sum(axis=1)
    return moved * (L / poly)[:, None, None]


def _nearest_nodes(f: np.ndarray) -> list[int]:
    seg = np.linalg.norm(np.diff(f, axis=0), axis=1)
    c = np.r_[0.0, np.cumsum(seg)]
    return [int(np.floor(v)) for v in c / c[-1] * (N - 1) + 0.5]


def _tangent(p: np.ndarray) -> float:
    """Angle at p[0] of the quadratic through three points, by arc length, pointing to p[1]."""
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))]
    dx = np.polyfit(s, p[:, 0], 2)[1]  # derivative at s = 0
    dy = np.polyfit(s, p[:, 1], 2)[1]
    return float(np.arctan2(dy, dx))


# ---------------------------------------------------------------- the mapping


def test_one_test_task_per_desired_shape(tasks):
    assert len(tasks) == 100
    assert [t.id for t in tasks] == list(range(100))
    assert {(t.plant, t.family, t.split, t.curvature) for t in tasks} == {
        ("elastic", YT.FAMILY, "test", 0.0)
    }
    assert [t.id for t in YT.yu_tasks("arap", first_id=500)][:2] == [500, 501]


def test_the_start_pose_is_that_of_every_vendored_run():
    # the frame's anchor: row 0 of every run, the rod straight along +y centred on the origin
    for k in Y.DLOS:
        run = Y.load(k)
        np.testing.assert_allclose(
            run.poses[0], [[0, -run.length / 2, np.pi / 2], [0, run.length / 2, np.pi / 2]],
            atol=1e-6,
        )  # fmt: skip
    assert YT.START == (0.0, -0.25, np.pi / 2) and YT.NOMINAL_LENGTH == 0.5


def test_the_targets_are_the_interior_features_moved_and_scaled(raw, tasks):
    want = _expected(raw)
    for i, t in enumerate(tasks):
        np.testing.assert_allclose(t.targets, want[i, 1:9], rtol=0, atol=1e-12)
    np.testing.assert_allclose(YT.to_rod_frame(), want, rtol=0, atol=1e-12)
    # the map is a similarity (a rotation, no mirror): distances scale by 2, orientation is kept
    d_raw = np.linalg.norm(raw[:, 3, :2] - raw[:, 6, :2], axis=1)
    d_new = np.linalg.norm(want[:, 3] - want[:, 6], axis=1)
    np.testing.assert_allclose(d_new, 2 * d_raw, rtol=1e-12)
    cross = lambda u, v: u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    a = cross(raw[:, 1, :2] - raw[:, 0, :2], raw[:, 2, :2] - raw[:, 0, :2])
    b = cross(want[:, 1] - want[:, 0], want[:, 2] - want[:, 0])
    assert np.all(np.sign(a) == np.sign(b))


def test_the_polyline_scale_makes_every_feature_polyline_the_rods_length(raw):
    f = YT.to_rod_frame(scale="polyline")
    np.testing.assert_allclose(f, _expected(raw, "polyline"), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(np.diff(f, axis=1), axis=2).sum(axis=1), L)
    longer = YT.to_rod_frame(settings=Settings(length=2.0))
    np.testing.assert_allclose(longer, 2 * YT.to_rod_frame(), rtol=1e-12)


def test_the_servoed_nodes_are_the_nearest_by_relative_arc_length(raw, tasks):
    want = _expected(raw)
    for i, t in enumerate(tasks):
        nodes = _nearest_nodes(want[i])
        assert nodes[0] == 0 and nodes[-1] == N - 1
        assert t.servoed == nodes[1:-1]
        assert len(t.servoed) == 8 and all(np.diff([0, *t.servoed, N - 1]) > 0)
        assert 2 <= min(t.servoed) and max(t.servoed) <= N - 3  # interior, off the gripped nodes


def test_pose_grippers_hold_the_two_ends_and_nothing_is_anchored(tasks):
    for t in tasks:
        assert t.grippers == [[0, 1], [N - 2, N - 1]]
        assert t.gripped is None and t.anchored == []
        assert t.rig.law == 13
        np.testing.assert_allclose(t.rest(), asap.straight_rod(N, L), rtol=0, atol=1e-5)


def test_the_waypoint_is_the_target_gripper_state_estimate(raw, tasks):
    want = _expected(raw)
    for i, t in enumerate(tasks):
        assert len(t.waypoints) == 1 and np.shape(t.waypoints[0]) == (2, 3)
        g = t.rig.grip_lengths(t.rest())
        (x0, y0, b0), (x9, y9, b9) = t.waypoints[0]
        assert b0 == pytest.approx(_tangent(want[i, :3]), abs=1e-9)
        b = _tangent(want[i, [9, 8, 7]]) + np.pi  # pointing the way the features are numbered
        assert np.cos(b9 - b) == pytest.approx(1.0, abs=1e-12) and -np.pi <= b9 < np.pi
        # midpoints of the gripped pairs: half a grip length into the rod from each end
        np.testing.assert_allclose([x0, y0], want[i, 0] + g[0] / 2 * np.r_[np.cos(b0), np.sin(b0)])
        np.testing.assert_allclose([x9, y9], want[i, 9] - g[1] / 2 * np.r_[np.cos(b9), np.sin(b9)])
        np.testing.assert_allclose(YT.task_features(t), want[i], rtol=0, atol=1e-12)


def test_the_tangent_estimate_beats_the_chord_on_the_runs_with_recorded_angles():
    # the estimate's claim in the module's docstring, on a vendored run
    run = Y.load(3)
    rows = np.arange(0, run.rows, 25)
    g = 0.5 / (N - 1)
    err_q, err_c = [], []
    for r in rows:
        f = run.features[r]
        est = YT.end_states(f, [g, g])[:, 2]
        chord = np.arctan2(*(f[[1, 9]] - f[[0, 8]]).T[::-1])
        err_q.append(np.abs(np.angle(np.exp(1j * (est - run.poses[r, :, 2])))))
        err_c.append(np.abs(np.angle(np.exp(1j * (chord - run.poses[r, :, 2])))))
    assert np.median(err_q) < 0.15 < np.median(err_c)


# ---------------------------------------------------------------- reachability


def test_the_reachability_figures(tasks):
    s = YT.reachability_summary(tasks)
    assert s == {
        "plausible": 0.56,
        "no_stretch": 0.5,
        "polyline": 1.0,
        "ends": 1.0,
        "within_bounds": 0.28,
    }
    r = [YT.reachability(t) for t in tasks]
    assert 0.75 < min(x.polyline for x in r) < max(x.polyline for x in r) < 0.99
    assert 0.2 < min(x.ends for x in r) < max(x.ends for x in r) < 0.7
    # scaled to the polyline, every shape needs the rod stretched between two features
    assert YT.reachability_summary(YT.yu_tasks("elastic", scale="polyline"))["plausible"] == 0.0


def test_the_feasible_placement_moves_nodes_only_where_the_nearest_needs_stretch(tasks):
    feasible = YT.yu_tasks("elastic", placement="feasible")
    moved = 0
    for a, b in zip(tasks, feasible):
        np.testing.assert_array_equal(a.targets, b.targets)
        ra, rb = YT.reachability(a), YT.reachability(b)
        if ra.stretch <= MAX_TASK_STRAIN:
            assert a.servoed == b.servoed
        elif a.servoed != b.servoed:
            moved += 1
            assert rb.stretch <= MAX_TASK_STRAIN
            assert max(abs(i - j) for i, j in zip(a.servoed, b.servoed)) == 1
    assert moved == 22
    assert YT.reachability_summary(feasible)["plausible"] == 0.78


# ---------------------------------------------------------------- the schema, and a run


def test_the_tasks_pass_the_schema(tasks, tmp_path):
    path = str(tmp_path / "yu.json")
    save_tasks(tasks, path)
    back = load_tasks(path)
    assert len(back) == 100 and all(same_task(a, b) for a, b in zip(tasks, back))


def test_everything_but_the_family_name_passes_the_schema(tasks, tmp_path):
    # under the name of the family of the same grasp, the schema takes the tasks whole
    hard = [dataclasses.replace(t, family="hard") for t in tasks]
    path = str(tmp_path / "yu_as_hard.json")
    save_tasks(hard, path)
    back = load_tasks(path)
    assert len(back) == 100 and all(same_task(a, b) for a, b in zip(hard, back))


def test_a_short_run_on_the_elastic_rod(tasks):
    result, rec = run_one(tasks[0], "oracle", "clean", steps=20, return_record=True)
    assert result.family == YT.FAMILY and result.steps == 20 and result.unsettled == 0
    e = rec.point_errors().max(axis=1)
    assert e[-1] < 0.95 * e[0]


# ---------------------------------------------------------------- refusals and examples


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"plant": "obi"}, "unknown plant"),
        ({"scale": "chord"}, "unknown scale"),
        ({"placement": "best"}, "unknown placement"),
        ({"shapes": np.zeros((3, 9, 2))}, r"\(m, 10, 2\)"),
        ({"shapes": np.zeros((0, 10, 2))}, r"m >= 1"),
        ({"shapes": np.ones((1, 10, 3)).cumsum(axis=1)}, "off the x-y plane"),
        ({"shapes": np.zeros((1, 10, 2))}, "at one place"),
        ({"settings": Settings(n=12)}, "too coarse"),
        ({"first_id": -1}, "first_id"),
        ({"settings": "SETTINGS"}, "must be an asapbook.benchmark.Settings"),
    ],
)
def test_bad_arguments_are_refused(kwargs, match):
    args = {"plant": "elastic", **kwargs}
    with pytest.raises(ValueError, match=match):
        YT.yu_tasks(**args)


def test_the_docstring_example_runs_as_shown():
    finder = doctest.DocTestFinder()
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
    for test in finder.find(YT, YT.__name__):
        runner.run(test)
    failed, attempted = runner.summarize(verbose=False)
    assert attempted > 0 and failed == 0
