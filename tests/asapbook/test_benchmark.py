"""The benchmark's machinery (:mod:`asapbook.benchmark`): task suites, runs and tuning.

Suites must be fixed by their seeds, tuning and test suites must not share a
task, every target must be reachable on the plant that made it, and a run must
give the same numbers twice. Tuning must try exactly the grids, one parameter
at a time, on the tuning tasks only: it is checked with a stand-in runner that
records every job and answers with made-up results, so the best values are
known in advance.
"""

from __future__ import annotations

import dataclasses
import inspect
import itertools
import json
import re
import types
import warnings

import numpy as np
import pytest

import asap
import asapbook.runner
from asap.plants import ARAPRod, ElasticRod
from asapbook import benchmark as B
from asapbook.benchmark import run as run_module

N = B.SETTINGS.n
SHORT = dataclasses.replace(B.SETTINGS, loop=B.SETTINGS.loop.replace(steps=40))


@pytest.fixture(scope="module")
def arap_tasks():
    return B.generate_tasks(10, "arap")  # two of each family, the test seed


@pytest.fixture(scope="module")
def elastic_tasks():
    return B.generate_tasks(5, "elastic")


@pytest.fixture(scope="module")
def arap_suites():
    return B.suites(3, 3, "arap")


def wrap(a):
    return np.angle(np.exp(1j * np.asarray(a, dtype=float)))


# --------------------------------------------------------------------------
# constants and settings
# --------------------------------------------------------------------------


def test_the_constants_agree_with_each_other():
    assert B.SETTINGS == B.Settings()
    assert B.SETTINGS.loop.tol == B.SUCCESS_TOL
    # every run gets the largest budget; the headline's budgets are cut from it
    assert B.SETTINGS.loop.steps == B.STEP_BUDGET == max(B.BUDGETS)
    assert list(B.BUDGETS) == sorted(B.BUDGETS) and B.TUNING_STEPS == B.BUDGETS[0]
    assert B.TUNING_SEED != B.TEST_SEED
    assert set(B.TUNING_CONDITIONS) <= set(B.CONDITIONS)
    assert B.CONDITIONS["clean"] == {"noise": 0.0, "delay": 0}
    assert B.CONDITIONS["noise"]["noise"] > 0 and B.CONDITIONS["noise"]["delay"] == 0
    assert B.CONDITIONS["delay"]["delay"] > 0 and B.CONDITIONS["delay"]["noise"] == 0
    assert 0 < B.MAX_TASK_STRAIN < B.SETTINGS.loop.max_strain
    # the benchmark runs the seven controllers of its stored results by default, the first
    # seven of the library's in its order; every controller the library knows has a grid
    assert B.CONTROLLERS == asap.CONTROLLERS[: len(B.CONTROLLERS)] and len(B.CONTROLLERS) == 7
    assert set(B.GRIDS) == set(asap.CONTROLLERS)


def test_every_controller_tunes_its_gain_first_from_the_library_defaults():
    # the library's defaults: the law's (the gain) and each Jacobian source's own options
    defaults: dict[str, set] = {}
    for cls in (asap.ShapeController, *asap.control.registry.SOURCES.values()):
        for name, p in inspect.signature(cls.__init__).parameters.items():
            if p.default is not inspect.Parameter.empty:
                defaults.setdefault(name, set()).add(p.default)
    for c, grid in B.GRIDS.items():
        assert next(iter(grid)) == "gain", c
        for name, values in grid.items():
            assert name in B.DEFAULTS and len(values) >= 2, (c, name)
            assert list(values) == sorted(set(values)), (c, name)
    # DEFAULTS are where the tuning starts: the defaults of the classes asap.make_controller builds
    for name, value in B.DEFAULTS.items():
        assert defaults[name] == {value}, name


def test_settings_round_trip_and_refuse_a_bad_dict():
    s = B.Settings(n=21, length=0.7, gain=2.0, EA=1e3, EI=0.5, loop=SHORT.loop.replace(seed=(1, 2)))
    back = B.Settings.from_dict(json.loads(json.dumps(s.to_dict())))
    assert back == s and back != B.SETTINGS
    d = s.to_dict()
    del d["EA"]
    with pytest.raises(ValueError, match="benchmark settings must be a dict with the keys"):
        B.Settings.from_dict(d)
    with pytest.raises(ValueError, match="unknown loop setting"):
        B.Settings.from_dict({**s.to_dict(), "loop": {**s.loop.to_dict(), "speed": 1}})


# --------------------------------------------------------------------------
# task suites
# --------------------------------------------------------------------------


def content(t: B.Task) -> B.Task:
    """The task without its split label, to compare draws across suites."""
    return dataclasses.replace(t, split="test")


def test_suites_are_fixed_by_their_seeds_and_never_share_a_task(arap_suites, arap_tasks):
    tuning, test = arap_suites
    again_tuning, again_test = B.suites(3, 3, "arap")
    assert all(B.same_task(a, b) for a, b in zip(tuning + test, again_tuning + again_test))
    # the test suite is the test seed's draw (a shorter list is a prefix of a longer one)
    assert all(B.same_task(a, b) for a, b in zip(test, arap_tasks[:3]))
    direct = B.generate_tasks(3, "arap", B.TUNING_SEED, split="tuning")
    assert all(B.same_task(a, b) for a, b in zip(tuning, direct))
    assert [t.split for t in tuning] == ["tuning"] * 3 and [t.split for t in test] == ["test"] * 3
    assert [t.id for t in tuning] == [t.id for t in test] == [0, 1, 2]
    # different draws: no tuning task is a test task, not even its gripper moves
    for a in tuning:
        for b in arap_tasks:
            assert not B.same_task(content(a), content(b))
            wa, wb = np.asarray(a.waypoints[0]), np.asarray(b.waypoints[0])
            assert wa.shape != wb.shape or not np.allclose(wa, wb)
    # another seed, other tasks; the same seed on another plant, another draw too
    other = B.generate_tasks(3, "arap", seed=B.TEST_SEED + 1)
    assert not any(B.same_task(a, b) for a, b in zip(other, test))
    elastic = B.generate_tasks(1, "elastic")
    assert not np.allclose(elastic[0].waypoints[0], test[0].waypoints[0])


def start_state(t: B.Task) -> np.ndarray:
    return t.rig.state(t.rest())


def test_the_families_come_in_turn_with_the_announced_grasps(arap_tasks, elastic_tasks):
    tasks = arap_tasks + elastic_tasks
    assert [t.family for t in arap_tasks] == [B.FAMILIES[i % 5] for i in range(10)]
    assert [t.family for t in elastic_tasks] == list(B.FAMILIES)
    assert [t.id for t in arap_tasks] == list(range(10))
    assert {t.plant for t in arap_tasks} == {"arap"} and {t.split for t in tasks} == {"test"}
    curv = np.array([t.curvature for t in tasks])
    assert np.any(curv == 0.0) and np.any(curv != 0.0) and np.all(np.abs(curv) <= 2.0)
    for t in tasks:
        rest, start = t.rest(), start_state(t)
        wps = np.asarray(t.waypoints)
        if t.family.endswith("ends"):  # law (11): position grippers at both ends
            assert (t.gripped, t.grippers, t.anchored) == ([0, N - 1], None, [])
            assert all(2 <= i <= N - 3 for i in t.servoed)
        elif t.family.endswith("pose"):  # law (13): a pose gripper and a clamped end
            assert (t.gripped, t.grippers, t.anchored) == (None, [[N - 2, N - 1]], [0, 1])
            assert all(4 <= i <= N - 4 for i in t.servoed)
        else:  # hard: two pose grippers at the ends
            assert (t.gripped, t.grippers, t.anchored) == (None, [[0, 1], [N - 2, N - 1]], [])
            assert all(4 <= i <= N - 5 for i in t.servoed)
        k = len(t.servoed)
        assert 3 <= k <= 4 if t.family == "hard" else 1 <= k <= 3
        assert t.servoed == sorted(t.servoed) and min(np.diff(t.servoed), default=99) >= 3
        assert np.asarray(t.targets).shape == (k, 2)
        assert len(t.waypoints) == (B.WALK_LEGS if t.family.startswith("walk") else 1)
        assert wps.shape[1:] == start.shape
        # the moves: each leg from the previous state, within the announced ranges
        legs = np.diff(np.concatenate([start[None], wps]), axis=0)
        if t.family == "line-ends":
            bound = np.full(start.shape, 0.25)
        elif t.family == "line-pose":
            bound = np.array([[0.2, 0.2, 0.8]])
        elif t.family == "walk-ends":
            bound = np.full(start.shape, 0.1)
        elif t.family == "walk-pose":
            bound = np.array([[0.08, 0.08, 0.35]])
        else:
            bound = np.array([[0.15, 0.15, 0.6]] * 2)
        assert np.all(np.abs(legs) <= bound), t.id
        for w in wps:  # every state passed through: not taut, not over-turned
            if t.rig.n_grippers == 2:
                chord = np.hypot(*(rest[-1] - rest[0]))
                assert np.hypot(*(w[1, :2] - w[0, :2])) <= 0.97 * chord
            if t.rig.law == 13:
                assert np.all(np.abs(w[:, 2] - start[:, 2]) <= 1.2)


def drive_by_hand(task: B.Task, plant) -> np.ndarray:
    """The plant from rest through the task's waypoints: straight legs in gripper space,
    40 equal moves each, every solve settled."""
    rest, rig = task.rest(), task.rig
    anchors, lengths = rest[task.anchored], rig.grip_lengths(rest)
    a, q = rig.state(rest), rest
    for w in task.waypoints:
        b = np.asarray(w)
        for s in np.arange(1, 41) / 40:
            q = plant.equilibrium(rig.place((1 - s) * a + s * b, anchors, lengths))
            assert plant.converged
        a = b
    return q


def test_targets_are_reachable_on_the_plant_that_made_them(arap_tasks, elastic_tasks):
    for task in arap_tasks + elastic_tasks:
        rest = task.rest()
        if task.plant == "arap":
            plant = ARAPRod(rest, task.rig)
        else:
            plant = ElasticRod(rest, task.rig, EA=B.SETTINGS.EA, EI=B.SETTINGS.EI)
        q = drive_by_hand(task, plant)
        assert np.allclose(q[task.servoed], task.targets, rtol=0.0, atol=1e-9), task.id
        # the grippers ended at the goal state
        goal, reached = np.asarray(task.goal_state), task.rig.state(q)
        assert np.allclose(reached[:, :2], goal[:, :2], atol=1e-9)
        assert np.allclose(wrap(reached[:, 2:] - goal[:, 2:]), 0.0, atol=1e-9)
        # a shape-servoing task, not a pulled or crushed rod
        strain = np.hypot(*np.diff(q, axis=0).T) / np.hypot(*np.diff(rest, axis=0).T) - 1
        assert np.abs(strain).max() <= B.MAX_TASK_STRAIN, task.id


def test_drive_follows_the_waypoints(arap_tasks):
    task = arap_tasks[3]  # walk-pose: several legs, a pose gripper
    rest, rig = task.rest(), task.rig
    ours = drive_by_hand(task, ARAPRod(rest, rig))
    plant = B.make_plant("arap", rest, rig)
    theirs = B.drive(plant, task, rig.state(rest), task.waypoints, 40, rig.grip_lengths(rest))
    assert np.allclose(theirs, ours, rtol=0.0, atol=1e-12)
    # stopping after the first leg leaves the grippers at the first waypoint
    plant.reset()
    q1 = B.drive(plant, task, rig.state(rest), task.waypoints[:1], 5, rig.grip_lengths(rest))
    assert np.allclose(rig.state(q1)[:, :2], np.asarray(task.waypoints[0])[:, :2], atol=1e-12)


def rejections(msg: str) -> dict[str, int]:
    """``{reason: draws}`` from generate_tasks' message "... draws were rejected (a 3, b 2); ..."."""
    listed = re.search(r"draws were rejected \((.*?)\);", msg).group(1)
    return {why: int(k) for why, k in (item.rsplit(" ", 1) for item in listed.split(", "))}


def test_a_stretchy_rod_makes_generate_tasks_give_up_with_the_reasons():
    # EA = 1 N: stretching is as cheap as bending, so every settled goal strains the rod
    with pytest.raises(ValueError) as info:
        B.generate_tasks(1, "elastic", settings=B.Settings(EA=1.0))
    msg = str(info.value)
    for word in ("elastic task 0", "'line-ends'", "MAX_DRAWS_PER_TASK = 50", "EA=1.0"):
        assert word in msg, word
    assert f"MAX_TASK_STRAIN = {B.MAX_TASK_STRAIN:.1%}" in msg
    why = rejections(msg)
    assert why.get("strain above the cap", 0) > 0
    assert sum(why.values()) == 50  # every draw accounted for


def test_a_short_rod_makes_generate_tasks_give_up_and_say_why():
    # length = 1 mm: the gripper moves, drawn in metres, never fit; it used to redraw forever
    with pytest.raises(ValueError) as info:
        B.generate_tasks(1, "arap", settings=B.Settings(length=1e-3))
    msg = str(info.value)
    assert "arap task 0" in msg and "length=0.001" in msg
    assert "a length of 0.001 m is too short" in msg
    assert "stiffer" not in msg  # no strain was at fault
    import asapbook.benchmark.tasks as T

    assert sum(rejections(msg).values()) == T.MAX_DRAWS_PER_TASK


@pytest.mark.parametrize(
    "kw, word",
    [
        (dict(count=2.5), "count \\(the number of tasks\\) must be a whole number"),
        (dict(count="3"), "count \\(the number of tasks\\) must be an integer"),
        (dict(count=-1), "count \\(the number of tasks\\) must be >= 0"),
        (dict(seed=1.5), "seed must be a whole number"),
        (dict(settings={}), "settings must be an asapbook.benchmark.Settings"),
        (dict(families="hard"), "families must be a tuple of family names"),
    ],
)
def test_generate_tasks_names_a_bad_argument(kw, word):
    args = {"count": 1, "plant": "arap", **kw}
    with pytest.raises(ValueError, match=word):
        B.generate_tasks(**args)


@pytest.mark.parametrize(
    "kw, word",
    [
        (dict(n=2), "Settings n"),
        (dict(n=40.0), "Settings n"),
        (dict(n="40"), "Settings n"),
        (dict(length=-1.0), "Settings length"),
        (dict(length=np.inf), "Settings length"),
        (dict(gain=0.0), "Settings gain"),
        (dict(EA="4e5"), "Settings EA"),
        (dict(EI=1j), "Settings EI"),
        (dict(loop={}), "Settings loop"),
        (dict(settle_steps=0), "Settings settle_steps"),
        (dict(settle_steps=2.5), "Settings settle_steps"),
    ],
)
def test_settings_name_a_bad_field(kw, word):
    with pytest.raises(ValueError, match=word):
        B.Settings(**kw)


def test_the_draw_cap_counts_the_draws_of_one_task(monkeypatch):
    import asapbook.benchmark.tasks as T

    draws: list[str] = []  # the family of every draw (each draw asks for its grasp once)
    grasp = T._grasp
    monkeypatch.setattr(T, "_grasp", lambda family, n: draws.append(family) or grasp(family, n))
    tasks = B.generate_tasks(10, "arap")
    # draws per task: families come in turn, so a task's draws are a run of one family
    per_task = [len(list(g)) for _, g in itertools.groupby(draws)]
    assert len(per_task) == 10 and sum(per_task) == len(draws)
    worst = max(per_task)
    assert worst < len(draws)  # the suite needs more draws in all than its worst task
    # a cap of the worst task's draws is enough: the cap is per task, not per suite
    monkeypatch.setattr(T, "MAX_DRAWS_PER_TASK", worst)
    draws.clear()
    assert all(B.same_task(a, b) for a, b in zip(B.generate_tasks(10, "arap"), tasks))
    # one less, and it gives up on that task, every one of its draws accounted for
    monkeypatch.setattr(T, "MAX_DRAWS_PER_TASK", worst - 1)
    at = per_task.index(worst)
    with pytest.raises(
        ValueError, match=f"arap task {at} \\(family '{B.FAMILIES[at % 5]}'\\)"
    ) as info:
        B.generate_tasks(10, "arap")
    assert sum(rejections(str(info.value)).values()) == worst - 1


def test_generate_tasks_refuses_unknown_names_and_draws_a_family_subset():
    with pytest.raises(ValueError, match="unknown plant 'fem'"):
        B.generate_tasks(1, "fem")
    with pytest.raises(ValueError, match="split must be 'tuning' or 'test'"):
        B.generate_tasks(1, "arap", split="train")
    with pytest.raises(ValueError, match="unknown families \\['ends'\\]"):
        B.generate_tasks(1, "arap", families=("ends",))
    with pytest.raises(ValueError, match="unknown families"):
        B.generate_tasks(1, "arap", families=())
    hard = B.generate_tasks(2, "arap", families=("hard",))
    assert [t.family for t in hard] == ["hard", "hard"]
    assert B.generate_tasks(0, "arap") == []


def test_save_and_load_round_trip(arap_suites, tmp_path):
    tasks = arap_suites[0] + arap_suites[1]
    path = tmp_path / "tasks_arap.json"
    B.save_tasks(tasks, str(path))
    assert isinstance(json.loads(path.read_text()), list)
    back = B.load_tasks(str(path))
    assert all(isinstance(t, B.Task) for t in back)
    assert [dataclasses.asdict(t) for t in back] == [dataclasses.asdict(t) for t in tasks]
    assert np.array_equal(back[4].rest(), tasks[4].rest())


@pytest.mark.parametrize(
    "damage, message",
    [
        (lambda d: d.pop("servoed"), "missing \\['servoed'\\]"),
        (lambda d: d.update(colour="red"), "unknown \\['colour'\\]"),
        (lambda d: d.update(id="3"), "task key 'id' has the wrong type \\(str\\)"),
        (lambda d: d.update(id=True), "task key 'id' has the wrong type \\(bool\\)"),
        (lambda d: d.update(curvature="1.0"), "'curvature' has the wrong type"),
        (lambda d: d.update(targets=None), "'targets' has the wrong type"),
        (lambda d: d.update(plant="fem"), "unknown plant 'fem'"),
        (lambda d: d.update(family="ends"), "family 'ends'"),
        (lambda d: d.update(split="train"), "split 'train'"),
    ],
)
def test_load_tasks_names_the_task_and_key_at_fault(arap_suites, tmp_path, damage, message):
    path = tmp_path / "tasks.json"
    B.save_tasks(arap_suites[1], str(path))
    data = json.loads(path.read_text())
    damage(data[1])
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=re.escape(str(path)) + ", task 1: .*" + message):
        B.load_tasks(str(path))


def test_load_tasks_refuses_a_file_that_is_not_a_list(tmp_path):
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps({"tasks": []}))
    with pytest.raises(ValueError, match="is not a task suite"):
        B.load_tasks(str(path))
    path.write_text(json.dumps([1]))
    with pytest.raises(ValueError, match="task 0: a task must be a JSON object, got int"):
        B.load_tasks(str(path))


def test_a_tasks_rest_rig_and_goal(arap_tasks):
    t = arap_tasks[1]  # line-pose
    for settings in (B.SETTINGS, B.Settings(n=20, length=0.5)):
        arc = asap.arc_rod(settings.n, settings.length, t.curvature)
        rest = t.rest(settings)
        assert np.array_equal(rest, asap.imperfect_rest(arc, B.IMPERFECTION))
        off = np.hypot(*(rest - arc).T)
        assert off[0] == off[-1] == 0.0 and 0.1 * B.IMPERFECTION < off.max() < 10 * B.IMPERFECTION
        assert rest.shape == (settings.n, 2)
        length = np.hypot(*np.diff(rest, axis=0).T).sum()
        assert length == pytest.approx(np.hypot(*np.diff(arc, axis=0).T).sum(), rel=1e-6)
        assert length == pytest.approx(settings.length, rel=1e-4)  # a polyline on the arc
    assert t.goal_state == t.waypoints[-1]
    assert t.rig.law == 13 and t.constrained == [N - 2, N - 1, 0, 1]
    e = arap_tasks[0]  # line-ends
    assert e.rig.law == 11 and e.constrained == [0, N - 1]
    h = arap_tasks[4]
    assert h.rig.law == 13 and h.rig.n_grippers == 2 and h.constrained == [0, 1, N - 2, N - 1]


def test_make_plant_builds_the_named_rod_with_the_settings_stiffness():
    rest, rig = asap.arc_rod(12, 1.0, 0.5), asap.Rig.both_ends(12)
    assert isinstance(B.make_plant("arap", rest, rig), ARAPRod)
    el = B.make_plant("elastic", rest, rig, B.Settings(EA=123.0, EI=4.5))
    assert isinstance(el, ElasticRod) and (el.EA, el.EI) == (123.0, 4.5)
    assert list(el.constrained) == [0, 11]
    with pytest.raises(ValueError, match="unknown plant 'fem': use one of arap, elastic, mujoco"):
        B.make_plant("fem", rest, rig)


def test_same_task_tolerates_rounding_only(arap_tasks):
    a = arap_tasks[2]
    b = B.Task(**json.loads(json.dumps(dataclasses.asdict(a))))
    assert B.same_task(a, b)
    b.targets[0][0] += 1e-12
    assert B.same_task(a, b)
    b.targets[0][0] += 1e-6
    assert not B.same_task(a, b)
    assert B.same_task(a, b, atol=1e-5)
    for change in (
        {"servoed": [*a.servoed, 30]},
        {"curvature": a.curvature + 1e-6},
        {"split": "tuning"},
        {"id": a.id + 1},
        {"waypoints": a.waypoints[:-1]},
    ):
        assert not B.same_task(a, dataclasses.replace(a, **change)), change


# --------------------------------------------------------------------------
# runs
# --------------------------------------------------------------------------


def test_run_one_is_reproducible_and_replay_is_the_same_run(arap_tasks):
    task = arap_tasks[0]
    for ctrl, cond in (
        ("asap", "clean"),
        ("asap-adaptive", "noise"),
        ("arap-rest", "delay"),
        ("broyden", "noise"),
    ):
        a = dataclasses.asdict(B.run_one(task, ctrl, cond, SHORT))
        b = dataclasses.asdict(B.run_one(task, ctrl, cond, SHORT))
        for k in B.DETERMINISTIC_FIELDS:
            assert a[k] == b[k], (ctrl, cond, k)  # bit for bit
        result, rec = B.replay(task, ctrl, cond, SHORT)
        assert B.same_result(dataclasses.asdict(result), a), (ctrl, cond)
        assert rec.steps == result.steps and rec.converged == result.success
    # the noise is drawn from the run's seed: another seed, another run
    a = dataclasses.asdict(B.run_one(task, "asap", "noise", SHORT, seed=0))
    b = dataclasses.asdict(B.run_one(task, "asap", "noise", SHORT, seed=1))
    assert a["final_error"] != b["final_error"] and not B.same_result(a, b)


def test_run_one_measures_what_it_says(arap_tasks):
    task = arap_tasks[1]  # a pose gripper
    result, rec = B.replay(task, "dr", "delay", SHORT, params={"k": 2.0}, seed=3)
    # the loop ran with the condition and the seed of the run
    assert rec.settings.delay == B.CONDITIONS["delay"]["delay"] and rec.settings.noise == 0.0
    assert rec.settings.seed == (3, task.id, sorted(B.CONDITIONS).index("delay"))
    assert rec.settings.steps == 40
    rest = task.rest()
    final = np.hypot(*(rec.shapes[-1][task.servoed] - np.asarray(task.targets)).T).max()
    assert result.final_error == pytest.approx(final, rel=1e-12)
    centre = rec.grippers[:, 0, :2]
    path = np.hypot(*np.diff(centre, axis=0).T).sum()
    assert result.path_length == pytest.approx(path, rel=1e-12)
    rest_len = np.hypot(*np.diff(rest, axis=0).T)
    strain = np.hypot(*np.diff(rec.shapes, axis=1).transpose(2, 0, 1)) / rest_len - 1
    assert result.max_stretch == pytest.approx(max(strain.max(), 0.0), abs=1e-15)
    assert result.max_compression == pytest.approx(max(-strain.min(), 0.0), abs=1e-15)
    assert result.steps == rec.steps and result.blocked == rec.blocked
    assert (result.task, result.plant, result.family, result.split) == (
        task.id,
        "arap",
        "line-pose",
        "test",
    )
    assert (result.controller, result.condition, result.params) == ("dr", "delay", {"k": 2.0})
    assert result.sensed_nodes == len(task.servoed) and result.step_time_us > 0
    assert result.run_time_s > 0  # the process time of the run, set by run_one
    assert B.run_one(task, "arap", "clean", SHORT, steps=2).sensed_nodes == N


def test_run_one_gain_budget_and_condition(arap_tasks):
    task = arap_tasks[0]
    doubled = dataclasses.replace(SHORT, gain=2.0)
    by_settings = dataclasses.asdict(B.run_one(task, "asap", "clean", doubled))
    by_params = dataclasses.asdict(B.run_one(task, "asap", "clean", SHORT, params={"gain": 2.0}))
    assert B.same_result(by_settings, by_params)
    assert not B.same_result(by_params, dataclasses.asdict(B.run_one(task, "asap", "clean", SHORT)))
    short = B.run_one(task, "asap", "clean", SHORT, steps=5)
    assert short.steps == 5 and not short.success
    with pytest.raises(ValueError, match="unknown condition 'fog': use one of clean, noise, delay"):
        B.run_one(task, "asap", "fog", SHORT)


# --------------------------------------------------------------------------
# tuning
# --------------------------------------------------------------------------


def test_tuning_score_by_hand():
    runs = [
        {"success": True, "final_error": 1e-4},
        {"success": False, "final_error": 5e-2},
        {"success": True, "final_error": 3e-4},
        {"success": True, "final_error": 2e-4},
    ]
    rate, err = B.tuning_score(runs)
    assert rate == 0.75 and err == pytest.approx(-2.5e-4, rel=1e-12)  # median of 1, 2, 3, 500 (e-4)
    # a higher success rate beats a lower error; at equal rates the lower error wins
    better = B.tuning_score([{"success": True, "final_error": 9e-4}] * 4)
    assert better > (rate, err)
    assert B.tuning_score(runs) > B.tuning_score([*runs[:3], {"success": True, "final_error": 1}])


#: the made-up landscape the stand-in runner answers with: success iff every listed
#: parameter has its "best" value; a unique optimum per controller, on the grid
BEST = {
    "asap": {"gain": 2.0},
    "arap-rest": {"gain": 0.5},
    "asap-adaptive": {"gain": 1.0, "alpha": 0.2, "min_step": 0.03},
    "dr": {"gain": 0.5, "k": 10.0},
    "broyden": {"gain": 2.0, "alpha": 0.6},
    "arap": {"gain": 1.0},
    "oracle": {"gain": 0.5},
    "broyden-safe": {"gain": 0.5, "alpha": 1.0, "min_step": 0.002},
}


def made_up(job) -> dict:
    task, controller, condition, params, settings, steps = job
    hits = sum(params[name] == v for name, v in BEST[controller].items())
    return {"success": hits == len(BEST[controller]), "final_error": 1e-3 / (1 + hits)}


class SpyRunner:
    """Records every batch of jobs; answers with :func:`made_up` (no simulation)."""

    def __init__(self, workers=None, scheduler=None, progress=True):
        self.batches: list[tuple[str, list]] = []
        self.costs: list = []
        self.submitted: list = []
        self.environments = [asapbook.runner.worker_environment() | {"processes": 1}]
        self.busy_time = 0.0
        self.distributed = False  # the jobs run here, as with Runner(workers=1)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def map(self, fn, jobs, label="runs", cost=None):
        assert fn is run_module._run
        self.batches.append((label, list(jobs)))
        self.costs.append(cost)
        return [self.answer(job) for job in jobs]

    def submit(self, fn, job):
        """Runs ``fn(job)`` at once (the suites are drawn for real)."""
        self.submitted.append(job)
        value = fn(job)
        return types.SimpleNamespace(result=lambda: value)

    def answer(self, job):
        return made_up(job)


def tuning_task(i: int, plant: str = "arap", pose: bool = False) -> B.Task:
    """A tuning task the stand-in runner never runs (only its identity matters)."""
    if pose:
        return B.Task(
            i, plant, "line-pose", 0.0, [10], None, [[N - 2, N - 1]], [0, 1], [], [], "tuning"
        )
    return B.Task(i, plant, "line-ends", 0.0, [10], [0, N - 1], None, [], [], [], "tuning")


def test_tune_searches_each_grid_one_parameter_at_a_time_on_the_tuning_tasks():
    tuning = {
        "arap": [tuning_task(0), tuning_task(1)],
        "elastic": [tuning_task(0, "elastic", True)],
    }
    spy = SpyRunner()
    chosen, sweeps = B.tune(spy, tuning, SHORT)
    # the made-up optimum is found for every controller and plant, from the grids only
    assert chosen["arap"]["dr"] == BEST["dr"] and chosen["elastic"]["asap"] == BEST["asap"]
    for p in tuning:
        for c in B.CONTROLLERS:
            expect = dict(BEST[c])
            if c == "broyden":
                expect["k"] = BEST["dr"]["k"]  # started from the decay chosen for DR
            assert chosen[p][c] == expect, (p, c)
            assert {k: [row["value"] for row in v] for k, v in sweeps[p][c].items()} == {
                k: list(v) for k, v in B.GRIDS[c].items()
            }
    jobs = [job for _, batch in spy.batches for job in batch]
    ids = {id(t) for ts in tuning.values() for t in ts}
    assert all(id(job[0]) in ids for job in jobs)  # the tuning tasks, nothing else
    assert {job[2] for job in jobs} == set(B.TUNING_CONDITIONS)
    assert {job[5] for job in jobs} == {B.TUNING_STEPS} and all(job[4] is SHORT for job in jobs)
    # one parameter at a time: the gain round runs every other parameter at its default,
    # the next round at the gain chosen, ...
    first = spy.batches[0][1]
    assert all(
        job[3] == {**{n: B.DEFAULTS[n] for n in B.GRIDS[job[1]]}, "gain": job[3]["gain"]}
        for job in first
    )
    assert {job[1] for job in first} == set(B.CONTROLLERS) - {"broyden"}
    second = [job for job in spy.batches[1][1] if job[1] == "asap-adaptive"]
    assert {job[3]["gain"] for job in second} == {BEST["asap-adaptive"]["gain"]}
    assert {job[3]["min_step"] for job in second} == {B.DEFAULTS["min_step"]}
    # every value of a grid on every tuning task under every tuning condition
    n_tasks = sum(len(ts) for ts in tuning.values())
    per_value = n_tasks * len(B.TUNING_CONDITIONS)
    assert len(jobs) == per_value * sum(len(v) for c in B.CONTROLLERS for v in B.GRIDS[c].values())
    # a success rate in a sweep row is the share of those runs that succeeded
    row = sweeps["arap"]["asap"]["gain"][2]
    assert row == {"value": 2.0, "success_rate": 1.0, "median_final_error": 5e-4}


def test_broyden_without_dr_starts_from_the_default_decay():
    tuning = {"arap": [tuning_task(0)]}
    spy = SpyRunner()
    chosen, _ = B.tune(spy, tuning, SHORT, controllers=("asap", "broyden"))
    assert chosen["arap"]["broyden"] == {**BEST["broyden"], "k": B.DEFAULTS["k"]}
    assert set(chosen["arap"]) == {"asap", "broyden"}
    assert {job[1] for _, batch in spy.batches for job in batch} == {"asap", "broyden"}


def test_the_guarded_broyden_is_tuned_when_asked_for_after_dr_and_from_its_decay():
    tuning = {"arap": [tuning_task(0)]}
    spy = SpyRunner()
    chosen, sweeps = B.tune(spy, tuning, SHORT, controllers=("dr", "broyden", "broyden-safe"))
    assert chosen["arap"]["broyden-safe"] == {**BEST["broyden-safe"], "k": BEST["dr"]["k"]}
    assert chosen["arap"]["broyden"] == {**BEST["broyden"], "k": BEST["dr"]["k"]}
    # DR's rounds first, then the two that start from it; the guarded one on adaptive ASAP's grid
    assert {job[1] for job in spy.batches[0][1]} == {"dr"}
    assert {job[1] for _, batch in spy.batches[2:] for job in batch} == {"broyden", "broyden-safe"}
    assert B.GRIDS["broyden-safe"] == B.GRIDS["asap-adaptive"]
    assert set(sweeps["arap"]["broyden-safe"]) == set(B.GRIDS["broyden-safe"])


@pytest.mark.filterwarnings("ignore:run_suite runs in this process:RuntimeWarning")
def test_run_suite_tunes_on_the_tuning_suite_and_tests_on_the_test_suite(monkeypatch):
    spies = []

    class Spy(SpyRunner):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            spies.append(self)

        def answer(self, job):
            task, controller, condition, params, settings, steps = job
            if steps is not None:  # a tuning run
                return made_up(job)
            return dataclasses.asdict(
                B.Result(
                    task=task.id, plant=task.plant, family=task.family, controller=controller,
                    condition=condition, success=True, steps=7, final_error=1e-4, path_length=0.1,
                    max_stretch=0.0, max_compression=0.0, step_time_us=10.0, sensed_nodes=1,
                    split=task.split, params=params,
                )
            )  # fmt: skip

    monkeypatch.setattr(run_module, "Runner", Spy)
    controllers = ("asap", "dr")
    tuning, test, payload = B.run_suite(
        2, 1, workers=1, settings=SHORT, log=None, plants=("arap",), controllers=controllers
    )
    expect_tuning, expect_test = B.suites(2, 1, "arap", SHORT)
    assert all(B.same_task(a, b) for a, b in zip(tuning["arap"], expect_tuning))
    assert all(B.same_task(a, b) for a, b in zip(test["arap"], expect_test))
    assert len(tuning["arap"]) == 1 and len(test["arap"]) == 2
    (spy,) = spies
    *tune_batches, (label, test_jobs) = spy.batches
    assert label == "test runs" and len(tune_batches) == 2  # two rounds: gain, then DR's k
    for _, batch in tune_batches:
        assert {job[0].split for job in batch} == {"tuning"}
        assert {id(job[0]) for job in batch} == {id(t) for t in tuning["arap"]}
    # every test task with every controller (its tuned parameters) under every condition
    assert {job[0].split for job in test_jobs} == {"test"}
    assert sorted((j[0].id, j[1], j[2]) for j in test_jobs) == sorted(
        (t.id, c, cond) for t in test["arap"] for c in controllers for cond in B.CONDITIONS
    )
    assert all(j[3] == BEST[j[1]] and j[5] is None for j in test_jobs)
    assert payload["chosen"] == {"arap": {c: BEST[c] for c in controllers}}
    assert len(payload["results"]) == len(test_jobs) == 12
    assert payload["plants"] == ["arap"] and payload["controllers"] == list(controllers)
    assert payload["tuning_setup"]["tasks"] == 1 and payload["machine"]["workers"]
    # the suites were drawn as jobs, the tuning suite first; every batch went with a cost
    assert [(j[0], j[1], j[2], j[4]) for j in spy.submitted] == [
        (1, "arap", B.TUNING_SEED, "tuning"),
        (2, "arap", B.TEST_SEED, "test"),
    ]
    assert all(c is run_module._cost for c in spy.costs)
    assert payload["compute_time_s"] == spy.busy_time


def test_the_cost_estimate_sends_the_slow_runs_first():
    def job(plant, controller, family="line-ends", steps=None):
        task = B.Task(0, plant, family, 0.0, [10], [0, N - 1], None, [], [], [], "test")
        return (task, controller, "clean", {}, B.SETTINGS, steps)

    cost = run_module._cost
    assert cost(job("mujoco", "oracle")) > cost(job("mujoco", "asap")) > cost(job("arap", "asap"))
    assert cost(job("elastic", "arap")) > cost(job("elastic", "asap"))
    assert cost(job("arap", "asap", "hard")) == 2 * cost(job("arap", "asap"))
    assert cost(job("arap", "asap", steps=300)) == cost(job("arap", "asap")) / 4  # of 1200


def test_run_suite_checks_its_runner_arguments_first():
    with pytest.raises(ValueError, match="workers must be a positive integer"):
        B.run_suite(1, 1, workers=0, log=None)
    with pytest.raises(ValueError, match="both given"):
        B.run_suite(1, 1, workers=2, scheduler="tcp://localhost:1", log=None)


def test_tuning_runs_are_real_runs_with_the_tuning_budget(arap_suites, monkeypatch):
    """The jobs tune builds are what the worker function runs: real runs, cut at TUNING_STEPS."""
    monkeypatch.setattr(run_module, "TUNING_STEPS", 3)
    results = []

    class PassThrough(SpyRunner):
        def answer(self, job):
            out = run_module._run(job)
            results.append((job, out))
            return out

    tuning = {"arap": arap_suites[0][:1]}
    chosen, sweeps = B.tune(PassThrough(), tuning, SHORT, controllers=("asap",))
    assert len(results) == len(B.GRIDS["asap"]["gain"]) * len(B.TUNING_CONDITIONS)
    for job, out in results:
        assert out["steps"] == 3 and not out["success"]  # no task is solved in 3 steps
        assert (out["task"], out["split"], out["controller"]) == (0, "tuning", "asap")
        assert out["params"] == job[3] and out["condition"] == job[2]
    # the best gain is the one whose runs end closest to the targets
    errors = {v: [o["final_error"] for j, o in results if j[3]["gain"] == v] for v in (0.5, 1, 2)}
    best = min(errors, key=lambda v: np.median(errors[v]))
    assert chosen["arap"]["asap"] == {"gain": best}


def test_same_task_can_compare_what_a_task_poses_apart_from_its_id_and_split():
    rest_of = B.generate_tasks(2, "elastic", B.TEST_SEED, B.SETTINGS)
    t = rest_of[0]
    relabelled = dataclasses.replace(t, split="tuning", id=t.id + 1000)
    # with the labels compared, a relabelled copy looks like another task ...
    assert not B.same_task(t, relabelled)
    # ... without them it is the same problem, and another draw is not
    assert B.same_task(t, relabelled, ignore=("id", "split"))
    assert not B.same_task(rest_of[1], relabelled, ignore=("id", "split"))
    moved = dataclasses.replace(relabelled, targets=[[x + 1e-6, y] for x, y in t.targets])
    assert not B.same_task(t, moved, ignore=("id", "split"))
    with pytest.raises(ValueError, match="colour"):
        B.same_task(t, t, ignore=("colour",))


@pytest.mark.parametrize("threads", ["1", "4", None])
def test_run_suite_in_this_process_warns_unless_blas_is_pinned_to_one_thread(monkeypatch, threads):
    from asapbook.runner import BLAS_THREAD_VARIABLES

    for name in BLAS_THREAD_VARIABLES:
        monkeypatch.setenv(name, "1")
    if threads is None:
        monkeypatch.delenv("MKL_NUM_THREADS")
    else:
        monkeypatch.setenv("OPENBLAS_NUM_THREADS", threads)

    class Stop(Exception):
        pass

    def stop(*args, **kwargs):
        raise Stop  # the suites are not drawn: only what run_suite says before them

    monkeypatch.setattr(run_module, "_suite", stop)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises((Stop, RuntimeError)):  # the stopped draw, perhaps through the runner
            B.run_suite(1, 1, workers=1, log=None, plants=("arap",), controllers=("asap",))
    said = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    if threads == "1":
        assert said == []
    else:
        (msg,) = said
        unpinned = "OPENBLAS_NUM_THREADS" if threads == "4" else "MKL_NUM_THREADS"
        assert unpinned in msg and "scripts/run_benchmark.py" in msg
