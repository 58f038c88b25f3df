"""The second benchmark as declared (:mod:`asapbook.benchmark.declared`), wired into the code.

The arrival rule's fields of a run (``arrived_at``, ``hover_share``, ``settled``) and
the deployed controller's ``choice`` must be what an independent closed loop gives,
be checked in a results file where they are and be absent without harm from the
runs stored before them (those still load and still compare equal to their
re-runs). The deployed controller must deploy what :func:`asap.choose_controller`
chooses, and run exactly as the part it deployed. The declared suite must tune
every controller on the same number of runs and add Yu et al.'s tasks with ids
of their own. Tuning and the suite are checked with a stand-in runner that
records every job (the pattern of ``tests/asapbook/test_benchmark.py``); one tiny
declared suite is run for real and re-made by ``scripts/check_reproducibility.py``.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib.util
import json
import os
import types
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import asap
import asapbook.runner
from asap.prediction import PREDICT_LOOP
from asapbook import benchmark as B
from asapbook.benchmark import declared as D
from asapbook.benchmark import run as run_module
from asapbook.benchmark.yu_tasks import yu_tasks
from tests.asapbook.test_file_schema import run as stored_run

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data" / "benchmark"
#: the declared arrival rule and sweep on a budget short enough for tests
DECLARED_SHORT = dataclasses.replace(
    D.DECLARED_SETTINGS, loop=D.DECLARED_SETTINGS.loop.replace(steps=200)
)
#: the deployed controller's parameters in the tests: ASAP's gain, adaptive ASAP's three
PARAMS = {
    "asap.gain": 2.0,
    "asap-adaptive.gain": 1.0,
    "asap-adaptive.alpha": 0.5,
    "asap-adaptive.min_step": 0.01,
}


@pytest.fixture(scope="module")
def arap_tasks():
    return B.generate_tasks(6, "arap")  # the test seed: the stored suite's first tasks


def old_run(**kw) -> dict:
    """A run as the first benchmark stored it: no field of the arrival rule."""
    return stored_run(**{"steps": 30, **kw})


def new_run(settle: int = D.SETTLE_STEPS, **kw) -> dict:
    """A run of the declared benchmark: the arrival rule's fields, consistent with the run."""
    r = old_run(steps=50)
    r.update(kw)
    success = r["success"]
    r.setdefault("arrived_at", r["steps"] - settle + 1 if success else None)
    r.setdefault("hover_share", 1.0 if success else None)
    r.setdefault("settled", [[tol, r["steps"] if success else None] for tol in D.SWEEP])
    r.setdefault("choice", None)
    return r


def payload(runs: list[dict], controllers=("asap", "asap-adaptive"), **extra) -> dict:
    """A valid payload of the declared settings (budget 200) holding ``runs``."""
    chosen = {"arap": {c: {"gain": 1.0} for c in controllers if c != D.DEPLOYED}}
    if D.DEPLOYED in controllers:
        chosen["arap"][D.DEPLOYED] = dict(PARAMS)
    out = B.results_payload(
        DECLARED_SHORT, {}, chosen, runs, 1.0, tuning_tasks=1, plants=["arap"],
        controllers=list(controllers), grids=D.EQUAL_GRIDS, **extra,
    )  # fmt: skip
    return json.loads(json.dumps(out))


def refused(tmp_path, p: dict) -> str:
    path = tmp_path / "results.json"
    path.write_text(json.dumps(p))
    with pytest.raises(ValueError) as info:
        B.load_results(str(path))
    return str(info.value)


def accepted(tmp_path, p: dict) -> dict:
    path = tmp_path / "results.json"
    B.write_results(p, str(path))
    return B.load_results(str(path))


# --------------------------------------------------------------------------
# the declared settings
# --------------------------------------------------------------------------


def test_the_declared_settings_round_trip_and_the_old_ones_keep_their_form():
    s = D.DECLARED_SETTINGS
    assert (s.loop.settle, s.loop.sweep) == (D.SETTLE_STEPS, D.SWEEP)
    assert dataclasses.replace(s, loop=B.SETTINGS.loop) == B.SETTINGS  # the rods and the robot
    back = B.Settings.from_dict(json.loads(json.dumps(s.to_dict())))
    assert back == s and back.loop.sweep == D.SWEEP
    assert s.to_dict()["loop"]["settle"] == D.SETTLE_STEPS
    # settings without the rule store no key of it: the stored ones read back equal
    assert not {"settle", "sweep"} & set(B.SETTINGS.to_dict()["loop"])
    stored = json.loads((DATA / "results.json").read_text())["settings"]
    assert B.Settings.from_dict(stored) == B.SETTINGS
    assert set(D.EXTERNAL_CONDITIONS) <= set(D.PRIMARY_CONDITIONS)
    assert D.DEPLOYED_PARTS == ("asap", "asap-adaptive") and D.EXTERNAL_FIRST_ID >= 200


# --------------------------------------------------------------------------
# old and new runs in a results file
# --------------------------------------------------------------------------


def test_the_stored_first_benchmark_still_loads_and_lacks_the_new_fields():
    stored = B.load_results(str(DATA / "results.json"))
    assert not any(set(B.LATER_FIELDS) & set(r) for r in stored["results"])
    assert D.DEPLOYED not in stored["controllers"] and "external" not in stored


def test_same_result_ignores_the_fields_a_stored_run_lacks_and_compares_them_otherwise():
    old = old_run()
    fresh = new_run(settle=1, steps=30)
    assert fresh["arrived_at"] == 30
    assert B.same_result(old, fresh) and B.same_result(fresh, old)
    assert not B.same_result(old, {**fresh, "steps": 31})  # the old fields still count
    changes = {
        "arrived_at": 29,
        "hover_share": 0.5,
        "settled": [[D.SWEEP[0], 30], [D.SWEEP[1], 29]],
        "choice": "asap",
    }
    assert set(changes) == set(B.LATER_FIELDS) <= set(B.DETERMINISTIC_FIELDS)
    again = new_run()
    assert B.same_result(again, json.loads(json.dumps(again)))  # tuples and lists alike
    for k, v in changes.items():
        assert not B.same_result(again, {**again, k: v}), k
        assert B.same_result(old_run(steps=50), {**again, k: v}), k  # an old run has no k
    assert not B.same_result(again, {**again, "hover_share": None})
    assert B.same_result(again, {**again, "hover_share": 1.0 + 1e-12})  # round-off


def test_a_stored_run_reruns_the_same_and_the_rerun_has_the_new_fields():
    stored = B.load_results(str(DATA / "results.json"))
    tasks = {(t.split, t.id): t for t in B.load_tasks(str(DATA / "tasks_arap.json"))}
    runs = [r for r in stored["results"] if r["plant"] == "arap" and r["steps"] <= 40]
    for r in runs[:3]:
        fresh = dataclasses.asdict(
            B.run_one(tasks[r["split"], r["task"]], r["controller"], r["condition"],
                      B.SETTINGS, r["params"])
        )  # fmt: skip
        assert B.same_result(r, fresh)
        assert fresh["settled"] == [] and fresh["choice"] is None
        assert fresh["arrived_at"] == (fresh["steps"] if fresh["success"] else None)


def test_a_declared_file_with_every_new_field_round_trips(tmp_path):
    runs = [
        new_run(task=0, condition=cond, controller=c, **extra)
        for cond in B.CONDITIONS
        for c, extra in (
            ("asap", {}),
            ("asap-adaptive", {"success": False, "steps": 200, "final_error": 0.01}),
            (D.DEPLOYED, {"choice": "asap", "params": dict(PARAMS)}),
        )
    ]
    choices = {"arap": [{"task": 0, "choice": "asap", "reason": "arrives", "time_s": 0.1}]}
    p = payload(runs, ("asap", "asap-adaptive", D.DEPLOYED), choices=choices)
    back = accepted(tmp_path, p)
    assert back["results"] == p["results"] and back["choices"] == choices
    assert back["tuning_setup"]["grids"][D.DEPLOYED] == {}
    assert back["tuning_setup"]["grids"]["asap"] == {"gain": list(D.EQUAL_GRIDS["asap"]["gain"])}
    assert back["settings"]["loop"]["settle"] == D.SETTLE_STEPS


LABEL = " (arap test task 0, asap, clean)"


@pytest.mark.parametrize(
    "change, words",
    [
        (lambda r: r.pop("choice"), "and all or none of"),
        (lambda r: r.update(arrived_at="31"), f"run 0 has a non-integer 'arrived_at'{LABEL}"),
        (lambda r: r.update(arrived_at=True), "non-integer 'arrived_at'"),
        (lambda r: r.update(arrived_at=30), "arrived at 31 (steps - settle + 1)"),
        (lambda r: r.update(arrived_at=None), f"'arrived_at' = None{LABEL}: a success"),
        (lambda r: r.update(hover_share=1.5), f"run 0 has 'hover_share' = 1.5{LABEL}"),
        (lambda r: r.update(hover_share="1"), "'hover_share' = '1'"),
        (lambda r: r.update(hover_share=None), "a success was within its tolerance"),
        (lambda r: r.update(settled=[[0.002, 40]]), "not the settings' sweep [0.002, 0.003]"),
        (lambda r: r.update(settled=[[0.003, 40], [0.002, 40]]), "not the settings' sweep"),
        (
            lambda r: r.update(settled={"0.002": 40}),
            f"run 0 has 'settled' = {{'0.002': 40}}{LABEL}",
        ),
        (lambda r: r.update(settled=[[0.002, 51], [0.003, 1]]), "each step in [0, 50]"),
        (lambda r: r.update(settled=[[0.002, 4.0], [0.003, 1]]), "[tolerance, step or None]"),
        (lambda r: r.update(settled=[[0.002, None], [0.003, 50]]), "settled within every"),
        (lambda r: r.update(choice="asap"), "only the deployed controller (asap-deployed)"),
    ],
)
def test_a_bad_new_field_is_refused_naming_the_run_and_the_key(tmp_path, change, words):
    r = new_run()
    change(r)
    msg = refused(tmp_path, payload([r]))
    assert msg.startswith(f"{tmp_path / 'results.json'}: run 0") and words in msg, msg


def test_a_failure_must_not_have_arrived_and_the_deployed_run_must_say_what_it_deployed(tmp_path):
    fail = new_run(success=False, steps=200, final_error=0.01)
    assert accepted(tmp_path, payload([fail]))
    msg = refused(tmp_path, payload([{**fail, "arrived_at": 181}]))
    assert "a failure of 200 steps under settle = 20 arrived at None" in msg
    ctrls = ("asap", "asap-adaptive", D.DEPLOYED)
    deployed = new_run(controller=D.DEPLOYED, choice="asap", params=dict(PARAMS))
    assert accepted(tmp_path, payload([deployed], ctrls))
    for change, words in (
        (
            {"choice": None},
            "'choice' = None (arap test task 0, asap-deployed, clean): the deployed",
        ),
        ({"choice": "dr"}, "deploys one of asap, asap-adaptive"),
        ({"params": {"gain": 1.0}}, "named asap.<name>, asap-adaptive.<name>"),
    ):
        assert words in refused(tmp_path, payload([{**deployed, **change}], ctrls))
    old = {k: v for k, v in deployed.items() if k not in B.LATER_FIELDS}
    assert "of the deployed controller lacks" in refused(tmp_path, payload([old], ctrls))


def test_the_external_and_choices_entries_are_checked_against_the_runs(tmp_path):
    ctrls = ("asap", "asap-adaptive", D.DEPLOYED)
    ext = {"family": "yu2023", "tasks": 2, "first_id": 1000, "conditions": ["clean", "noise"]}
    runs = [
        new_run(task=0),
        new_run(task=1001, family="yu2023", condition="noise"),
        new_run(task=1001, family="yu2023", controller=D.DEPLOYED, choice="asap-adaptive",
                params=dict(PARAMS)),
    ]  # fmt: skip
    rows = [{"task": 1001, "choice": "asap-adaptive", "reason": "slow", "time_s": 3.0}]
    good = payload(runs, ctrls, external=ext, choices={"arap": rows})
    assert accepted(tmp_path, good)["external"] == ext

    def damaged(fn):
        p = copy.deepcopy(good)
        fn(p)
        return refused(tmp_path, p)

    assert "'external' must be" in damaged(lambda p: p["external"].update(family="mine"))
    assert "'external' must be" in damaged(lambda p: p["external"].update(conditions=["fog"]))
    msg = damaged(lambda p: p["results"][1].update(task=1002))
    assert "run 1 (arap test task 1002, asap, noise) is of the family 'yu2023'" in msg
    msg = damaged(lambda p: p["results"][1].update(condition="delay"))
    assert "whose tasks are 1000..1001 under clean, noise" in msg
    msg = damaged(lambda p: p["results"][0].update(task=1000))
    assert "their ids must not clash" in msg
    msg = damaged(lambda p: p["choices"]["arap"][0].update(choice="asap"))
    assert (
        "run 2" in msg and "deployed 'asap-adaptive', but 'choices' gives the choice 'asap'" in msg
    )
    assert "gives no choice" in damaged(lambda p: p["choices"]["arap"][0].update(task=7))
    assert "'reason': one of" in damaged(lambda p: p["choices"]["arap"][0].update(reason="luck"))
    assert "gives task 1001 twice" in damaged(lambda p: p["choices"]["arap"].append(rows[0]))
    no_deployed = payload(runs[:2], ("asap", "asap-adaptive"), choices={"arap": []})
    assert "the file must run it" in refused(tmp_path, no_deployed)


def test_success_within_a_budget_is_a_window_completed_by_it():
    r = new_run(steps=50, settled=[[0.002, 45], [0.003, 40]])
    assert r["arrived_at"] == 31
    assert B.success_at(r, 50) and not B.success_at(r, 49)  # the window ends at step 50
    assert not B.success_at(r, 40)  # it started before 40, but had not arrived by then
    assert B.success_at(r, 45, tol=0.002) and not B.success_at(r, 44, tol=0.002)
    assert B.success_at(r, 40, tol=0.003)
    assert not B.success_at(new_run(success=False, steps=200, settled=[[0.002, None]] * 2), 200)
    with pytest.raises(ValueError, match="not judged at the tolerance 0.005: its sweep lists"):
        B.success_at(r, 50, tol=0.005)
    with pytest.raises(ValueError, match="its sweep lists none"):
        B.success_at(old_run(), 50, tol=0.002)
    curve = B.budget_curve([r, new_run(steps=100)], [40, 50, 100], tol=0.003)
    assert curve["rate"].tolist() == [0.5, 0.5, 1.0]


# --------------------------------------------------------------------------
# runs under the arrival rule
# --------------------------------------------------------------------------


def test_run_one_under_the_rule_gives_what_an_independent_loop_gives(arap_tasks):
    task = arap_tasks[3]  # the offline law arrives on it with a gain of 2
    for cond in ("clean", "noise"):
        result, rec = B.replay(task, "asap", cond, DECLARED_SHORT, {"gain": 2.0})
        rest = task.rest(DECLARED_SHORT)
        plant = B.make_plant(task.plant, rest, task.rig, DECLARED_SHORT, run=True)
        ctrl = asap.make_controller("asap", rest, task.servoed, task.rig, gain=2.0)
        loop = asap.LoopSettings(
            dt=0.1, steps=200, tol=B.SUCCESS_TOL, max_speed=0.1, max_rate=0.5, max_strain=0.02,
            settle=D.SETTLE_STEPS, sweep=D.SWEEP, seed=(0, task.id, sorted(B.CONDITIONS).index(cond)),
            **B.CONDITIONS[cond],
        )  # fmt: skip
        alone = asap.simulate(ctrl, plant, np.asarray(task.targets), loop)
        assert (result.success, result.steps) == (alone.converged, alone.steps)
        assert result.arrived_at == alone.arrived_at and result.hover_share == alone.hover_share
        assert result.settled == [[t, k] for t, k in alone.settled]
        assert np.array_equal(rec.errors, alone.errors)
        if result.success:
            assert result.arrived_at == result.steps - D.SETTLE_STEPS + 1
            assert all(k is not None and k <= result.steps for _, k in result.settled)
            assert np.all(alone.error_norm[result.arrived_at :] <= B.SUCCESS_TOL)
        else:
            assert result.arrived_at is None
    clean = B.run_one(task, "asap", "clean", DECLARED_SHORT, {"gain": 2.0})
    assert clean.success and clean.choice is None  # the case the rule is about is covered


# --------------------------------------------------------------------------
# the deployed controller
# --------------------------------------------------------------------------


def test_the_prediction_sees_the_robots_limits_and_nothing_of_the_run():
    assert B.prediction_loop(B.SETTINGS) == PREDICT_LOOP
    loop = B.prediction_loop(DECLARED_SHORT, steps=50)
    assert (loop.steps, loop.settle, loop.sweep, loop.noise) == (50, 1, (), 0.0)
    assert loop.tol == B.SUCCESS_TOL and loop.max_strain == B.SETTINGS.loop.max_strain


def test_deployed_params_name_the_parts_and_split_back():
    chosen = {"asap": {"gain": 2.0}, "asap-adaptive": {"gain": 1.0, "alpha": 0.5, "min_step": 0.01}}
    assert B.deployed_params(chosen) == PARAMS
    assert B.split_deployed(PARAMS, 1.0) == chosen
    assert B.split_deployed({}, 1.5) == {"asap": {"gain": 1.5}, "asap-adaptive": {"gain": 1.5}}
    with pytest.raises(ValueError, match="parameters of asap-adaptive are missing"):
        B.deployed_params({"asap": {"gain": 1.0}})
    with pytest.raises(ValueError, match="must be named '<part>.<name>'"):
        B.split_deployed({"gain": 1.0}, 1.0)
    with pytest.raises(ValueError, match="must be named '<part>.<name>'"):
        B.split_deployed({"dr.k": 1.0}, 1.0)
    with pytest.raises(ValueError, match="takes only its gain, not alpha"):
        B.split_deployed({"asap.alpha": 1.0}, 1.0)


def test_the_deployed_controller_deploys_what_choose_controller_chooses(arap_tasks):
    seen = set()
    for task in arap_tasks:
        rest = task.rest(DECLARED_SHORT)
        ctrl, p = asap.choose_controller(
            rest, task.rig, task.servoed, np.asarray(task.targets), gain=2.0,
            settings=B.prediction_loop(DECLARED_SHORT), alpha=0.5, min_step=0.01,
        )  # fmt: skip
        expect = "asap" if p.arrives is True else "asap-adaptive"
        choice, prediction = B.deployed_choice(task, DECLARED_SHORT, PARAMS)
        assert choice == expect and prediction.reason == p.reason
        seen.add(choice)
        if choice == "asap":  # the offline law of choose_controller is the benchmark's "asap"
            plain = asap.make_controller("asap", rest, task.servoed, task.rig, gain=2.0)
            state = task.rig.state(rest)
            assert np.array_equal(
                ctrl.jacobian(state if task.rig.law == 13 else None),
                plain.jacobian(state if task.rig.law == 13 else None),
            )
        for cond in ("clean", "noise"):
            deployed = dataclasses.asdict(B.run_one(task, D.DEPLOYED, cond, DECLARED_SHORT, PARAMS))
            assert deployed["choice"] == expect and deployed["params"] == PARAMS
            part = B.split_deployed(PARAMS, DECLARED_SHORT.gain)[expect]
            alone = dataclasses.asdict(B.run_one(task, expect, cond, DECLARED_SHORT, part))
            for k in B.DETERMINISTIC_FIELDS:  # the run of the part it deployed, bit for bit
                if k != "choice":
                    assert deployed[k] == alone[k], (task.id, cond, k)
            given = B.run_one(task, D.DEPLOYED, cond, DECLARED_SHORT, PARAMS, choice=expect)
            assert B.same_result(dataclasses.asdict(given), deployed)
    assert seen == set(D.DEPLOYED_PARTS)  # both parts were deployed on these tasks


def test_run_one_refuses_a_bad_choice_or_deployed_parameters(arap_tasks):
    task = arap_tasks[0]
    with pytest.raises(ValueError, match="choice is the deployed controller's"):
        B.run_one(task, "asap", "clean", DECLARED_SHORT, choice="asap")
    with pytest.raises(ValueError, match="unknown choice of the deployed controller 'dr'"):
        B.run_one(task, D.DEPLOYED, "clean", DECLARED_SHORT, choice="dr")
    with pytest.raises(ValueError, match="must be named '<part>.<name>'"):
        B.run_one(task, D.DEPLOYED, "clean", DECLARED_SHORT, {"gain": 2.0})
    with pytest.raises(ValueError, match="unknown controller 'asap-deploy'"):
        B.run_one(task, "asap-deploy", "clean", DECLARED_SHORT)


# --------------------------------------------------------------------------
# the declared suite, with a stand-in runner
# --------------------------------------------------------------------------

#: the made-up landscape: success iff every parameter of a controller has its "best" value
BEST = {
    "asap": {"gain": 1.4},
    "arap-rest": {"gain": 0.7},
    "asap-adaptive": {"gain": 2.0, "alpha": 0.2, "min_step": 0.03},
    "dr": {"gain": 0.5, "k": 20.0},
    "broyden": {"gain": 1.0, "alpha": 0.05},
    "arap": {"gain": 4.0},
    "oracle": {"gain": 0.25},
    "broyden-safe": {"gain": 0.5, "alpha": 1.0, "min_step": 0.002},
}


class Spy:
    """Records every batch; answers tuning runs from :data:`BEST`, the deployed
    controller's choices and the test runs with made-up rows (no simulation)."""

    instances: list = []

    def __init__(self, workers=None, scheduler=None, progress=True):
        self.batches: list[tuple[str, object, list]] = []
        self.environments = [asapbook.runner.worker_environment() | {"processes": 1}]
        self.busy_time = 0.0
        self.distributed = False
        Spy.instances.append(self)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        pass

    def submit(self, fn, job):
        value = fn(job)  # the suites are drawn for real
        return types.SimpleNamespace(result=lambda: value)

    def map(self, fn, jobs, label="runs", cost=None):
        assert fn in (run_module._run, run_module._choose) and callable(cost)
        self.batches.append((label, fn, list(jobs)))
        return [self.answer(fn, job) for job in jobs]

    @staticmethod
    def answer(fn, job):
        if fn is run_module._choose:
            task, params, settings = job
            choice = D.DEPLOYED_PARTS[task.id % 2]
            reason = "arrives" if choice == "asap" else "stalls"
            return {"task": task.id, "choice": choice, "reason": reason, "time_s": 0.5}
        task, controller, condition, params, settings, steps, *choice = job
        if steps is not None:  # a tuning run
            hits = sum(params[name] == v for name, v in BEST[controller].items())
            return {"success": hits == len(BEST[controller]), "final_error": 1e-3 / (1 + hits)}
        return dataclasses.asdict(
            B.Result(
                task=task.id, plant=task.plant, family=task.family, controller=controller,
                condition=condition, success=True, steps=40, final_error=1e-4, path_length=0.1,
                max_stretch=0.0, max_compression=0.0, step_time_us=10.0, sensed_nodes=1,
                split=task.split, params=params, arrived_at=40 - settings.loop.settle + 1,
                hover_share=1.0, settled=[[t, 40] for t in settings.loop.sweep],
                choice=choice[0] if choice else None,
            )
        )  # fmt: skip


#: Yu et al.'s shapes run here with the deployed controller too (the declared run leaves it
#: out), so that its predictions on them, shared between rods, are exercised.
YU_CONTROLLERS = ("asap", "asap-adaptive", "oracle", D.DEPLOYED)


def spied_suite(external_controllers, plants=("arap", "elastic")):
    """The declared suite, tiny: 2 test and 1 tuning task, 3 of Yu's shapes (no simulation)."""
    Spy.instances.clear()
    patch = pytest.MonkeyPatch()
    patch.setattr(run_module, "Runner", Spy)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "run_suite runs in this process", RuntimeWarning)
            out = B.run_suite(
                2, 1, workers=1, settings=DECLARED_SHORT, log=None, plants=plants,
                controllers=D.CONTROLLERS_V2, grids=D.EQUAL_GRIDS, external=True,
                external_conditions=D.EXTERNAL_CONDITIONS, external_tasks=3,
                conditions=D.RUN_CONDITIONS, external_controllers=external_controllers,
                external_steps=120,
            )  # fmt: skip
    finally:
        patch.undo()
    (spy,) = Spy.instances
    return (*out, spy)


@pytest.fixture(scope="module")
def declared_suite():
    return spied_suite(YU_CONTROLLERS)


def test_no_prediction_is_made_where_the_deployed_controller_does_not_run():
    tuning, test, payload, spy = spied_suite(D.EXTERNAL_CONTROLLERS, plants=("arap",))
    assert D.DEPLOYED not in D.EXTERNAL_CONTROLLERS
    (choose_jobs,) = [batch for _, fn, batch in spy.batches if fn is run_module._choose]
    generated = [t.id for t in test["arap"] if t.family != "yu2023"]
    assert sorted(job[0].id for job in choose_jobs) == generated == [0, 1]
    assert [r["task"] for r in payload["choices"]["arap"]] == generated
    yu = {r["controller"] for r in payload["results"] if r["task"] >= D.EXTERNAL_FIRST_ID}
    assert yu == set(D.EXTERNAL_CONTROLLERS)


def test_every_controller_is_tuned_on_the_same_number_of_runs(declared_suite):
    tuning, test, payload, spy = declared_suite
    tuning_jobs = [job for label, fn, batch in spy.batches if label.startswith("tuning")
                   for job in batch]  # fmt: skip
    per_controller = Counter(job[1] for job in tuning_jobs)
    n_tasks = sum(len(ts) for ts in tuning.values())
    expect = D.TUNING_EVALUATIONS * n_tasks * len(B.TUNING_CONDITIONS)
    assert per_controller == {c: expect for c in D.CONTROLLERS_V2 if c != D.DEPLOYED}
    assert all(job[0].split == "tuning" and job[5] == B.TUNING_STEPS for job in tuning_jobs)
    assert all(job[4] is DECLARED_SHORT for job in tuning_jobs)  # under the arrival rule
    # the equal grids, value for value, and the made-up optimum found on them
    for p in tuning:
        for c in BEST:
            rows = payload["sweeps"][p][c]
            assert {k: [r["value"] for r in v] for k, v in rows.items()} == {
                k: list(v) for k, v in D.EQUAL_GRIDS[c].items()
            }
            expect_params = dict(BEST[c])
            if c in ("broyden", "broyden-safe"):
                expect_params["k"] = BEST["dr"]["k"]
            assert payload["chosen"][p][c] == expect_params, (p, c)
        # the deployed controller: its parts' tuned parameters, no tuning of its own
        assert payload["chosen"][p][D.DEPLOYED] == B.deployed_params(payload["chosen"][p])
        assert D.DEPLOYED not in payload["sweeps"][p]
    assert payload["tuning_setup"]["grids"] == {
        **{c: {k: list(v) for k, v in g.items()} for c, g in D.EQUAL_GRIDS.items()},
        D.DEPLOYED: {},
    }


def test_yus_tasks_join_the_test_suite_with_ids_of_their_own(declared_suite):
    tuning, test, payload, spy = declared_suite
    (label, _, jobs) = spy.batches[-1]
    assert label == "test runs"
    for plant, ts in test.items():
        generated = [t for t in ts if t.family in B.FAMILIES]
        external = [t for t in ts if t.family == "yu2023"]
        assert [t.id for t in generated] == [0, 1]
        assert [t.id for t in external] == [D.EXTERNAL_FIRST_ID + k for k in range(3)]
        for mine, theirs in zip(external, yu_tasks(plant, DECLARED_SHORT)[:3], strict=True):
            assert B.same_task(mine, theirs, ignore=("id",))
        assert len({(t.split, t.id) for t in ts}) == len(ts)
    keys = Counter((j[0].plant, j[0].id, j[1], j[2]) for j in jobs)
    assert set(keys.values()) == {1}  # each run once
    expect = {
        (plant, t.id, c, cond)
        for plant, ts in test.items()
        for t in ts
        for yu in [t.family == "yu2023"]
        for c in (YU_CONTROLLERS if yu else D.CONTROLLERS_V2)
        for cond in (D.EXTERNAL_CONDITIONS if yu else D.RUN_CONDITIONS)
    }
    made = {k for k in expect if k[2] != D.DEPLOYED}
    assert set(keys) == made  # the deployed controller's runs are not made again
    assert {(r["plant"], r["task"], r["controller"], r["condition"])
            for r in payload["results"]} == expect  # fmt: skip
    # Yu's runs get their own budget; the generated tasks' runs the loop's
    for job in jobs:
        yu = job[0].family == "yu2023"
        assert job[4].loop.steps == (120 if yu else DECLARED_SHORT.loop.steps)
        assert job[4].loop.replace(steps=200) == DECLARED_SHORT.loop
    assert payload["external"] == {
        "family": "yu2023", "tasks": 3, "first_id": D.EXTERNAL_FIRST_ID,
        "conditions": list(D.EXTERNAL_CONDITIONS),
        "controllers": list(YU_CONTROLLERS), "steps": 120,
    }  # fmt: skip
    assert payload["controllers"] == list(D.CONTROLLERS_V2)


def test_the_deployed_controller_is_chosen_once_per_question_and_its_runs_carry_it(
    declared_suite, tmp_path
):
    tuning, test, payload, spy = declared_suite
    (choose_jobs,) = [batch for _, fn, batch in spy.batches if fn is run_module._choose]
    # a generated task once per rod; Yu's shapes pose the same question on both rods (the
    # same ASAP gain was chosen on both): one prediction each
    assert len(choose_jobs) == 2 * 2 + 3
    assert all(job[1] == payload["chosen"][job[0].plant][D.DEPLOYED] for job in choose_jobs)
    # the predictions on Yu's shapes get their runs' budget
    assert all(job[2].loop.steps == (120 if job[0].family == "yu2023" else 200)
               for job in choose_jobs)  # fmt: skip
    (_, _, jobs) = spy.batches[-1]
    assert all(len(job) == 6 and job[1] != D.DEPLOYED for job in jobs)
    for plant, rows in payload["choices"].items():
        assert [r["task"] for r in rows] == [t.id for t in test[plant]]
    deployed = [r for r in payload["results"] if r["controller"] == D.DEPLOYED]
    assert {r["choice"] for r in deployed} == set(D.DEPLOYED_PARTS)
    # each deployed run is its chosen part's run, relabelled
    index = {(r["plant"], r["task"], r["controller"], r["condition"]): r
             for r in payload["results"]}  # fmt: skip
    for r in deployed:
        assert r["choice"] == D.DEPLOYED_PARTS[r["task"] % 2]
        part = index[r["plant"], r["task"], r["choice"], r["condition"]]
        assert r == {**part, "controller": D.DEPLOYED, "choice": r["choice"],
                     "params": payload["chosen"][r["plant"]][D.DEPLOYED]}  # fmt: skip
    # the payload is a valid results file
    path = tmp_path / "results.json"
    B.write_results(payload, str(path))
    assert B.load_results(str(path))["choices"] == payload["choices"]


def test_the_suite_and_the_tuning_refuse_the_deployed_controller_without_its_parts():
    with pytest.raises(ValueError, match="run it with asap and asap-adaptive"):
        B.run_suite(1, 1, workers=1, log=None, controllers=("asap", D.DEPLOYED))
    runner = types.SimpleNamespace(map=lambda *args, **kwargs: [])
    with pytest.raises(ValueError, match="is tuned as its parts are"):
        B.tune(runner, {"arap": []}, controllers=("asap", D.DEPLOYED))
    with pytest.raises(ValueError, match="grids has no grid for the 'broyden-safe' controller"):
        B.run_suite(1, 1, workers=1, log=None, controllers=("broyden-safe",), grids={})
    with pytest.raises(ValueError, match="tunes 'speed'"):
        B.run_suite(1, 1, workers=1, log=None, controllers=("asap",),
                    grids={"asap": {"speed": (1.0,)}})  # fmt: skip
    with pytest.raises(ValueError, match="distinct finite numbers"):
        B.run_suite(1, 1, workers=1, log=None, controllers=("asap",),
                    grids={"asap": {"gain": (1.0, 1.0)}})  # fmt: skip
    with pytest.raises(ValueError, match="the generated test tasks' must stay below them"):
        B.run_suite(1001, 1, workers=1, log=None, external=True)
    with pytest.raises(ValueError, match="external_conditions"):
        B.run_suite(1, 1, workers=1, log=None, external=True, external_conditions=("fog",))
    with pytest.raises(ValueError, match="conditions"):
        B.run_suite(1, 1, workers=1, log=None, conditions=("fog",))
    with pytest.raises(ValueError, match="external_controllers"):
        B.run_suite(1, 1, workers=1, log=None, external=True, external_controllers=("dr2",))
    with pytest.raises(ValueError, match="without both its parts"):
        B.run_suite(1, 1, workers=1, log=None, external=True,
                    controllers=("asap", "asap-adaptive", D.DEPLOYED),
                    external_controllers=("asap", D.DEPLOYED))  # fmt: skip
    with pytest.raises(ValueError, match="exceeds the loop's budget"):
        B.run_suite(1, 1, workers=1, log=None, external=True, external_steps=5000)


def test_derived_runs_copy_the_chosen_part_and_refuse_a_missing_one(arap_tasks):
    t = arap_tasks[0]
    runs = [
        new_run(task=t.id, controller=c, condition=cond, params={"gain": g})
        for c, g in (("asap", 2.0), ("asap-adaptive", 1.0))
        for cond in ("clean", "noise")
    ]
    chosen = {"arap": {D.DEPLOYED: dict(PARAMS)}}
    out = B.derived_runs(runs, {("arap", t.id, D.DEPLOYED): ("asap-adaptive",)}, chosen,
                         [("arap", t)])  # fmt: skip
    assert [r["condition"] for r in out] == ["clean", "noise"]
    for r, part in zip(out, runs[2:], strict=True):
        assert r["controller"] == D.DEPLOYED and r["choice"] == "asap-adaptive"
        assert r["params"] == PARAMS and part["params"] == {"gain": 1.0}  # not shared
        assert {k: v for k, v in r.items() if k not in ("controller", "choice", "params")} == {
            k: v for k, v in part.items() if k not in ("controller", "choice", "params")
        }
    with pytest.raises(ValueError, match="no choice on arap task"):
        B.derived_runs(runs, {}, chosen, [("arap", t)])
    with pytest.raises(ValueError, match="which has no run under noise"):
        B.derived_runs(runs[:3], {("arap", t.id, D.DEPLOYED): ("asap-adaptive",)}, chosen,
                       [("arap", t)])  # fmt: skip


# --------------------------------------------------------------------------
# a tiny declared suite, run for real and re-made
# --------------------------------------------------------------------------


def load_script(name: str, monkeypatch):
    """A script as a module; the BLAS variables it sets are restored after the test."""
    for var in asapbook.runner.BLAS_THREAD_VARIABLES:
        if var in os.environ:
            monkeypatch.setenv(var, os.environ[var])
        else:
            monkeypatch.delenv(var, raising=False)
    spec = importlib.util.spec_from_file_location(name, ROOT / "scripts" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_tiny_declared_suite_is_valid_and_its_runs_reproduce(tmp_path, capsys, monkeypatch):
    short = dataclasses.replace(DECLARED_SHORT, loop=DECLARED_SHORT.loop.replace(steps=60))
    grids = {"asap": {"gain": (1.0, 2.0)}, "asap-adaptive": {"gain": (1.0,)}}
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", "run_suite runs in this process", RuntimeWarning)
        tuning, test, payload = B.run_suite(
            2, 1, workers=1, settings=short, log=None, plants=["arap"],
            controllers=["asap", "asap-adaptive", D.DEPLOYED], grids=grids, external=True,
            external_conditions=D.EXTERNAL_CONDITIONS, external_tasks=1,
            conditions=D.RUN_CONDITIONS, external_steps=40,
        )  # fmt: skip
    runs = payload["results"]
    assert len(runs) == 3 * (2 * len(D.RUN_CONDITIONS) + len(D.EXTERNAL_CONDITIONS))
    assert all(r["steps"] <= 40 for r in runs if r["family"] == "yu2023")
    assert all(set(B.LATER_FIELDS) <= set(r) for r in payload["results"])
    folder = tmp_path / "declared"
    folder.mkdir()
    B.save_tasks(tuning["arap"] + test["arap"], str(folder / "tasks_arap.json"), short)
    B.write_results(payload, str(folder / "results.json"))
    script = load_script("check_reproducibility", monkeypatch)
    # one run of each (plant, controller, condition) group: the deployed ones among them
    assert script.main(["--data", str(folder), "--runs", "6"]) == 0
    assert "6 of 6 runs reproduced in every deterministic field" in capsys.readouterr().out
    # and Yu's runs with their own budget, the deployed controller's among them
    yu = [r for r in runs if r["family"] == "yu2023"]
    folder2 = tmp_path / "yu"
    folder2.mkdir()
    B.save_tasks(tuning["arap"] + test["arap"], str(folder2 / "tasks_arap.json"), short)
    only = dict(payload, results=yu, table=B.summarise(yu))
    B.write_results(only, str(folder2 / "results.json"))
    assert script.main(["--data", str(folder2), "--runs", "3"]) == 0
    assert "3 of 3 runs reproduced" in capsys.readouterr().out


def test_run_benchmark_declared_passes_the_declared_choices(tmp_path, monkeypatch):
    script = load_script("run_benchmark", monkeypatch)
    calls = []

    def fake(*args, **kwargs):
        calls.append((args, kwargs))
        runs = [new_run(task=0, condition=cond) for cond in B.CONDITIONS]
        return {}, {}, payload(runs, ("asap",))

    monkeypatch.setattr(script.B, "run_suite", fake)
    assert script.main(["--declared", "--out", str(tmp_path / "d"), "--workers", "2"]) == 0
    (args, kwargs), *_ = calls
    assert args == (D.TEST_TASKS, D.TUNING_TASKS, 2) and kwargs["settings"] is D.DECLARED_SETTINGS
    assert kwargs["controllers"] == D.RUN_CONTROLLERS and kwargs["grids"] is D.EQUAL_GRIDS
    assert kwargs["conditions"] == D.RUN_CONDITIONS
    assert kwargs["external"] is True and kwargs["external_conditions"] == D.EXTERNAL_CONDITIONS
    assert kwargs["external_controllers"] == D.EXTERNAL_CONTROLLERS
    assert kwargs["external_steps"] == D.EXTERNAL_STEPS
    assert (tmp_path / "d" / "results.json").exists()
    # the default invocation is the first benchmark's, as it was
    calls.clear()
    assert script.main(["--out", str(tmp_path / "first"), "--tasks", "3"]) == 0
    (args, kwargs), *_ = calls
    assert args == (3, 20, None) and kwargs == {"scheduler": None}
    with pytest.raises(SystemExit):
        script.main(["--external-tasks", "3"])


def test_run_budget_is_the_external_tasks_own_and_none_elsewhere():
    runs = [new_run(task=0), new_run(task=1000, family="yu2023")]
    p = payload(runs, external={"family": "yu2023", "tasks": 1, "first_id": 1000,
                                "conditions": ["clean"], "steps": 300})  # fmt: skip
    assert [B.run_budget(p, r) for r in runs] == [None, 300]
    del p["external"]["steps"]
    assert [B.run_budget(p, r) for r in runs] == [None, None]
    assert B.run_budget(payload(runs[:1]), runs[0]) is None
