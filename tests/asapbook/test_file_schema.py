"""The benchmark's two file kinds checked whole, and a campaign of bad input to the book's code.

One table of cases, each saying what it checks, in three groups: task files
(:func:`asapbook.benchmark.load_tasks`), results files
(:func:`asapbook.benchmark.load_results`), and the runner, the runs and the
statistics. A case damages a small valid file (or calls a function) and says what
must happen: a refusal (``Refuse``: the exception type and words of its sentence,
which name the file, the task or run, and the key) or an answer a check accepts
(``Accept``), within a time limit. The classes of failure are those of the
library's campaign (``tests/asap/test_input_campaign.py``): silently wrong,
unhelpful crash, false refusal, slow, hang, memory. A few unit tests of the
schema follow the table.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
import pickle
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from asapbook import benchmark as B
from asapbook import runner as R
from asapbook import stats
from asapbook.benchmark import tasks as T
from tests.campaign import Accept, Case, Refuse, misbehaviour

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data" / "benchmark"


# ---------------------------------------------------------------------------------------
# small valid files, damaged one way per case
# ---------------------------------------------------------------------------------------

FOLDER = tempfile.TemporaryDirectory(prefix="asap-schema-")
#: five stored tasks, one of each family (they come in turn)
TASKS = json.loads((DATA / "tasks_arap.json").read_text())[:5]
SHORT = dataclasses.replace(B.SETTINGS, loop=B.SETTINGS.loop.replace(steps=40))
PLANTS, CONTROLLERS = ["arap", "elastic"], ["asap", "dr"]


def run(plant="arap", task=0, controller="asap", condition="clean", **kw):
    r = dict(
        task=task, plant=plant, family="line-ends", controller=controller, condition=condition,
        success=True, steps=10, final_error=5e-4, path_length=0.1, max_stretch=0.0,
        max_compression=0.0, step_time_us=30.0, sensed_nodes=1, run_time_s=0.5, blocked=False,
        unsettled=0, split="test", params={"gain": 1.0},
    )  # fmt: skip
    r.update(kw)
    return r


def payload() -> dict:
    """A small valid results payload: 2 plants x 2 tasks x 2 controllers x 3 conditions."""
    runs = [
        run(p, t, c, cond, steps=5 + t)
        for p in PLANTS
        for t in (0, 1)
        for c in CONTROLLERS
        for cond in B.CONDITIONS
    ]
    chosen = {p: {c: {"gain": 1.0} for c in CONTROLLERS} for p in PLANTS}
    sweeps = {
        p: {c: {"gain": [{"value": 1.0, "success_rate": 1.0, "median_final_error": 1e-4}]}
            for c in CONTROLLERS}
        for p in PLANTS
    }  # fmt: skip
    out = B.results_payload(
        SHORT, sweeps, chosen, runs, 12.5, tuning_tasks=3, plants=PLANTS,
        controllers=CONTROLLERS, tuning_time_s=2.5,
    )  # fmt: skip
    return json.loads(json.dumps(out))


_count = iter(range(10**9))


def _path(name: str) -> str:
    return os.path.join(FOLDER.name, f"{next(_count)}-{name}")


def tasks_file(damage: Callable[[list], object] | None = None, text: bytes | None = None) -> str:
    """A task file: the five tasks, damaged; or the given bytes."""
    path = _path("tasks.json")
    if text is None:
        data = copy.deepcopy(TASKS)
        if damage is not None:
            damage(data)
        text = json.dumps(data).encode()
    Path(path).write_bytes(text)
    return path


def results_file(damage: Callable[[dict], object] | None = None, text: bytes | None = None) -> str:
    """A results file: the small payload, damaged; or the given bytes."""
    path = _path("results.json")
    if text is None:
        data = payload()
        if damage is not None:
            damage(data)
        text = json.dumps(data).encode()
    Path(path).write_bytes(text)
    return path


def load_tasks(damage=None, **kw):
    return B.load_tasks(tasks_file(damage, **kw))


def load_results(damage=None, **kw):
    return B.load_results(results_file(damage, **kw))


def task(i: int, **changes) -> Callable[[list], None]:
    """A damage: task ``i``'s keys changed."""
    return lambda data: data[i].update(changes)


def deep(n: int) -> bytes:
    return b"[" * n + b"]" * n


def _small_cap(make):
    old = T.MAX_FILE_BYTES
    T.MAX_FILE_BYTES = 100
    try:
        return make()
    finally:
        T.MAX_FILE_BYTES = old


def _write_refused_then_exists(write) -> bool:
    path = _path("never.json")
    try:
        write(path)
    except ValueError:
        pass
    return os.path.exists(path)


def _round_trip_tasks():
    tasks = B.load_tasks(tasks_file())
    path = _path("again.json")
    B.save_tasks(tasks, path)
    return B.load_tasks(path) == tasks


def _round_trip_results():
    p = payload()
    path = _path("again.json")
    B.write_results(p, path)
    return B.load_results(path) == json.loads(json.dumps(p))


def _fake_task(plant="arap"):
    return B.Task(0, plant, "line-ends", 0.0, [10], [0, 39], None, [], [[[0.0, 0.0], [0.9, 0.0]]],
                  [[0.3, 0.01]], "test")  # fmt: skip


def _at(keys: list, value):
    """A damage: the entry at the path ``keys`` of a payload set to ``value``."""

    def change(d):
        for k in keys[:-1]:
            d = d[k]
        d[keys[-1]] = value

    return change


def _unreachable_scheduler():
    with R.Runner(scheduler="tcp://127.0.0.1:1", progress=False):
        pass


class _Spy:
    def map(self, fn, jobs, label="", cost=None):
        return [fn(j) for j in jobs]


CASES: list[Case] = []


def add(area: str, what: str, make, expect, limit: float = 10.0) -> None:
    CASES.append(Case(area, what, make, expect, limit))


# ---------------------------------------------------------------------------------------
# task files
# ---------------------------------------------------------------------------------------
F = "benchmark files"

# numbers: finite, of the right kind, in range
add(
    F,
    "a NaN target",
    lambda: load_tasks(lambda d: d[0]["targets"][0].__setitem__(0, math.nan)),
    Refuse(r"task 0: task key 'targets' holds a NaN"),
)
add(
    F,
    "an infinite waypoint",
    lambda: load_tasks(lambda d: d[1]["waypoints"][0][0].__setitem__(0, math.inf)),
    Refuse(r"task 1: task key 'waypoints\[0\]' holds a NaN"),
)
add(
    F,
    "a string servoed node",
    lambda: load_tasks(task(0, servoed=["10"])),
    Refuse(r"'servoed' must be a list of node numbers"),
)
add(
    F,
    "a negative servoed node",
    lambda: load_tasks(task(0, servoed=[-1])),
    Refuse(r"'servoed' holds node -1"),
)
add(
    F,
    "a servoed node beyond the rod",
    lambda: load_tasks(task(0, servoed=[40])),
    Refuse(r"'servoed' holds node 40"),
)
add(
    F,
    "a float servoed node",
    lambda: load_tasks(task(0, servoed=[10.0])),
    Refuse(r"'servoed' must be a list of node numbers"),
)
add(
    F,
    "a boolean servoed node",
    lambda: load_tasks(task(0, servoed=[True])),
    Refuse(r"'servoed' must be a list of node numbers"),
)
add(
    F,
    "no servoed node",
    lambda: load_tasks(task(0, servoed=[], targets=[])),
    Refuse(r"'servoed' is empty"),
)
add(
    F,
    "a servoed node listed twice",
    lambda: load_tasks(lambda d: d[0].update(servoed=[10, 10], targets=[[0, 0], [0, 0]])),
    Refuse(r"lists a node twice"),
)
add(
    F,
    "an anchored node beyond the rod",
    lambda: load_tasks(task(1, anchored=[0, 99])),
    Refuse(r"'anchored' holds node 99"),
)
add(
    F,
    "a ragged target",
    lambda: load_tasks(lambda d: d[0]["targets"][0].append(1.0)),
    Refuse(r"'targets' must be \d+ row\(s\) of 2 numbers"),
)
add(
    F,
    "a target of strings",
    lambda: load_tasks(lambda d: d[0]["targets"].__setitem__(0, ["a", "b"])),
    Refuse(r"'targets' must be"),
)
add(
    F,
    "one target more than servoed nodes",
    lambda: load_tasks(lambda d: d[0]["targets"].append([0.0, 0.0])),
    Refuse(r"'targets' must be"),
)
add(
    F,
    "a curvature that is NaN",
    lambda: load_tasks(task(0, curvature=math.nan)),
    Refuse(r"'curvature'"),
)
add(F, "a curvature of 1e9 rad", lambda: load_tasks(task(0, curvature=1e9)), Refuse(r"'curvature'"))
add(
    F,
    "a curvature given as a string",
    lambda: load_tasks(task(0, curvature="1.0")),
    Refuse(r"'curvature' has the wrong type"),
)
add(F, "a negative id", lambda: load_tasks(task(0, id=-3)), Refuse(r"'id' must be >= 0"))
add(F, "a float id", lambda: load_tasks(task(0, id=1.0)), Refuse(r"'id' has the wrong type"))
add(
    F,
    "two tasks of one id in one split",
    lambda: load_tasks(task(1, id=TASKS[0]["id"], split=TASKS[0]["split"])),
    Refuse(r"task 1: .*is already task 0"),
)
# the grasp: one kind of gripper, the family's, adjacent pairs, one role per node, pinned
add(
    F,
    "both grasp kinds at once",
    lambda: load_tasks(task(1, gripped=[0, 39])),
    Refuse(r"exactly one of 'gripped'"),
)
add(
    F,
    "neither grasp kind",
    lambda: load_tasks(task(0, gripped=None)),
    Refuse(r"exactly one of 'gripped'"),
)
add(
    F,
    "pose grippers for an ends family",
    lambda: load_tasks(task(0, gripped=None, grippers=[[38, 39]])),
    Refuse(r"has position grippers"),
)
add(
    F,
    "position grippers for a pose family",
    lambda: load_tasks(task(1, grippers=None, gripped=[38, 39])),
    Refuse(r"has pose grippers"),
)
add(
    F,
    "a pose gripper of nodes that are not adjacent",
    lambda: load_tasks(task(1, grippers=[[36, 39]])),
    Refuse(r"not adjacent"),
)
add(
    F,
    "a pose gripper of three nodes",
    lambda: load_tasks(task(1, grippers=[[37, 38, 39]])),
    Refuse(r"node pairs"),
)
add(
    F,
    "a servoed node that is also held",
    lambda: load_tasks(lambda d: d[0].update(servoed=[39], targets=[[1.0, 0.0]])),
    Refuse(r"'servoed' holds node 39, which has another role"),
)
add(
    F,
    "a servoed node that is also anchored",
    lambda: load_tasks(lambda d: d[1].update(servoed=[1], targets=[[0.0, 0.0]])),
    Refuse(r"'servoed' holds node 1"),
)
add(
    F,
    "an anchored node that is also held",
    lambda: load_tasks(task(1, anchored=[0, 38])),
    Refuse(r"'anchored' holds node 38"),
)
add(
    F,
    "one gripped node: the rod is not pinned",
    lambda: load_tasks(lambda d: d[0].update(gripped=[0], waypoints=[[[0.0, 0.0]]])),
    Refuse(r"task 0: the task's grasp: .*pin"),
)
add(
    F,
    "a waypoint of the wrong shape",
    lambda: load_tasks(lambda d: d[0]["waypoints"].__setitem__(0, [[0, 0, 0], [1, 0, 0]])),
    Refuse(r"'waypoints\[0\]' must be 2 row\(s\) of 2 numbers"),
)
add(F, "no waypoint", lambda: load_tasks(task(0, waypoints=[])), Refuse(r"'waypoints' is empty"))
# keys and names
add(
    F,
    "an unknown key",
    lambda: load_tasks(task(2, colour="red")),
    Refuse(r"task 2: .*unknown \['colour'\]"),
)
add(
    F,
    "a missing key",
    lambda: load_tasks(lambda d: d[3].pop("targets")),
    Refuse(r"task 3: .*missing \['targets'\]"),
)
add(F, "an unknown plant", lambda: load_tasks(task(0, plant="fem")), Refuse(r"unknown plant 'fem'"))
add(F, "an unknown split", lambda: load_tasks(task(0, split="train")), Refuse(r"split 'train'"))
add(
    F,
    "a task that is not an object",
    lambda: load_tasks(lambda d: d.append([1, 2])),
    Refuse(r"task 5: a task must be a JSON object"),
)
# the file itself: bounded, valid JSON, a list
add(
    F,
    "a file nested 100 000 deep",
    lambda: load_tasks(text=deep(100_000)),
    Refuse(r"nests lists and objects 100000 deep"),
    limit=5.0,
)
add(
    F,
    "a file that is not JSON",
    lambda: load_tasks(text=b"[{'id': 0}]"),
    Refuse(r"is not valid JSON \(.* at line 1"),
)
add(
    F,
    "a key given twice in one task",
    lambda: load_tasks(text=json.dumps(TASKS).replace('"id": 0,', '"id": 7, "id": 0,', 1).encode()),
    Refuse(r"the key 'id' is given twice"),
)
add(F, "a file that is not UTF-8", lambda: load_tasks(text=b"[\xff\xfe]"), Refuse(r"is not UTF-8"))
add(
    F,
    "a file above the size cap",
    lambda: _small_cap(lambda: load_tasks()),
    Refuse(r"more than MAX_FILE_BYTES"),
)
add(
    F,
    "a file that is an object, not a list",
    lambda: load_tasks(text=b'{"tasks": []}'),
    Refuse(r"is not a task suite"),
)
add(
    F,
    "a path that is not a string",
    lambda: B.load_tasks(None),
    Refuse(r"path of a task suite must be a string"),
)
add(
    F,
    "a path to no file",
    lambda: B.load_tasks(_path("missing.json")),
    Refuse(r"cannot read a task suite"),
)
# what is valid stays valid
add(F, "an empty suite loads", lambda: load_tasks(text=b"[]"), Accept(lambda ts: ts == []))
add(
    F,
    "the five tasks load as Tasks",
    lambda: load_tasks(),
    Accept(lambda ts: [t.family for t in ts] == list(B.FAMILIES)),
)
add(
    F,
    "saved and loaded again, the tasks are the same",
    _round_trip_tasks,
    Accept(lambda same: same is True),
)
add(
    F,
    "the stored MuJoCo suite loads",
    lambda: B.load_tasks(str(DATA / "tasks_mujoco.json")),
    Accept(lambda ts: len(ts) == 220),
)
add(
    F,
    "save_tasks refuses a NaN target",
    lambda: B.save_tasks(
        [dataclasses.replace(_fake_task(), targets=[[math.nan, 0.0]])], _path("t.json")
    ),
    Refuse(r"task 0: task key 'targets' holds a NaN"),
)
add(
    F,
    "save_tasks writes nothing when it refuses",
    lambda: _write_refused_then_exists(
        lambda p: B.save_tasks([dataclasses.replace(_fake_task(), servoed=[99])], p)
    ),
    Accept(lambda exists: exists is False),
)
add(
    F,
    "save_tasks refuses what is not a Task",
    lambda: B.save_tasks([{"id": 0}], _path("t.json")),
    Refuse(r"must be an asapbook.benchmark.Task"),
)

# ---------------------------------------------------------------------------------------
# results files
# ---------------------------------------------------------------------------------------

# a run's values: types, finiteness, ranges, names of the file
add(
    F,
    "a plant given as a number",
    lambda: load_results(lambda p: p["results"][0].update(plant=5)),
    Refuse(r"run 0 has a non-string 'plant'"),
)
add(
    F,
    "a NaN final error",
    lambda: load_results(lambda p: p["results"][3].update(final_error=math.nan)),
    Refuse(r"run 3 has 'final_error' = nan \(arap test task 0, dr, clean\)"),
)
add(
    F,
    "negative steps",
    lambda: load_results(lambda p: p["results"][2].update(steps=-3)),
    Refuse(r"run 2 has 'steps' = -3"),
)
add(
    F,
    "more steps than the budget",
    lambda: load_results(lambda p: p["results"][2].update(steps=41)),
    Refuse(r"run 2 has 'steps' = 41 .*in \[0, 40\]"),
)
add(
    F,
    "more unsettled steps than steps",
    lambda: load_results(lambda p: p["results"][1].update(unsettled=11)),
    Refuse(r"run 1 has 'unsettled' = 11"),
)
add(
    F,
    "no node sensed",
    lambda: load_results(lambda p: p["results"][1].update(sensed_nodes=0)),
    Refuse(r"'sensed_nodes' = 0"),
)
add(
    F,
    "more nodes sensed than the rod has",
    lambda: load_results(lambda p: p["results"][1].update(sensed_nodes=41)),
    Refuse(r"'sensed_nodes' = 41"),
)
add(
    F,
    "an unknown controller",
    lambda: load_results(lambda p: p["results"][0].update(controller="fem")),
    Refuse(r"run 0 has 'controller' = 'fem'"),
)
add(
    F,
    "a controller the file does not list",
    lambda: load_results(lambda p: p["results"][0].update(controller="oracle")),
    Refuse(r"not one of the file's"),
)
add(
    F,
    "an unknown condition",
    lambda: load_results(lambda p: p["results"][0].update(condition="fog")),
    Refuse(r"'condition' = 'fog'"),
)
add(
    F,
    "an unknown family",
    lambda: load_results(lambda p: p["results"][0].update(family="ends")),
    Refuse(r"'family' = 'ends'"),
)
add(
    F,
    "a run of an unknown split",
    lambda: load_results(lambda p: p["results"][0].update(split="train")),
    Refuse(r"'split' = 'train'"),
)
add(
    F,
    "a float step count",
    lambda: load_results(lambda p: p["results"][2].update(steps=12.0)),
    Refuse(r"run 2 has a non-integer 'steps'"),
)
add(
    F,
    "a success given as 1",
    lambda: load_results(lambda p: p["results"][0].update(success=1)),
    Refuse(r"run 0 has a non-boolean 'success'"),
)
add(
    F,
    "a negative run time",
    lambda: load_results(lambda p: p["results"][0].update(run_time_s=-1.0)),
    Refuse(r"'run_time_s' = -1.0"),
)
add(
    F,
    "an infinite step time",
    lambda: load_results(lambda p: p["results"][0].update(step_time_us=math.inf)),
    Refuse(r"'step_time_us' = inf"),
)
add(
    F,
    "a compression above the edge's length",
    lambda: load_results(lambda p: p["results"][0].update(max_compression=2.0)),
    Refuse(r"'max_compression' = 2.0"),
)
add(
    F,
    "a NaN parameter",
    lambda: load_results(lambda p: p["results"][0].update(params={"gain": math.nan})),
    Refuse(r"run 0 has 'params'"),
)
add(
    F,
    "parameters given as a list",
    lambda: load_results(lambda p: p["results"][0].update(params=[1.0])),
    Refuse(r"run 0 has 'params'"),
)
# consistency of a run and of the runs
add(
    F,
    "a success far from the targets",
    lambda: load_results(lambda p: p["results"][0].update(final_error=0.5)),
    Refuse(r"run 0 \(arap test task 0, asap, clean\) is a success .*above the success tolerance"),
)
add(
    F,
    "a success stopped by the strain limit",
    lambda: load_results(lambda p: p["results"][0].update(blocked=True)),
    Refuse(r"both a success and 'blocked'"),
)
add(
    F,
    "a run listed twice",
    lambda: load_results(lambda p: p["results"].append(dict(p["results"][0]))),
    Refuse(r"run 24 .* repeats run 0"),
)
add(
    F,
    "a run without its keys",
    lambda: load_results(lambda p: p["results"][0].pop("steps")),
    Refuse(r"run 0 must have the keys"),
)
# the table and the rest of the file
add(
    F,
    "a table row that miscounts its runs",
    lambda: load_results(lambda p: p["table"][0].update(tasks=99)),
    Refuse(r"'table' row 0 .* counts 99 tasks"),
)
add(
    F,
    "a table without one of its rows",
    lambda: load_results(lambda p: p["table"].pop()),
    Refuse(r"'table' lacks a row"),
)
add(
    F,
    "a table row for no group of runs",
    lambda: load_results(lambda p: p["table"].append({**p["table"][0], "condition": "fog"})),
    Refuse(r"no group of runs"),
)
add(
    F,
    "a success rate of 1.5 in the table",
    lambda: load_results(lambda p: p["table"][0].update(success_300=1.5)),
    Refuse(r"'table' row 0 .* out of range"),
)
add(
    F,
    "a table row without a key",
    lambda: load_results(lambda p: p["table"][0].pop("median_steps")),
    Refuse(r"'table' row 0 must have the keys"),
)
add(
    F,
    "a success tolerance that is not the loop's",
    lambda: load_results(_at(["success_tol"], 0.5)),
    Refuse(r"'success_tol' = 0.5 must be the settings' loop tolerance"),
)
add(
    F,
    "budgets out of order",
    lambda: load_results(_at(["budgets"], [1200, 300])),
    Refuse(r"'budgets' must be increasing"),
)
add(
    F,
    "a plant listed twice",
    lambda: load_results(_at(["plants"], ["arap", "arap"])),
    Refuse(r"'plants' must name .*each once"),
)
add(
    F,
    "an unknown controller in the list",
    lambda: load_results(_at(["controllers"], ["asap", "fem"])),
    Refuse(r"'controllers' must name"),
)
add(
    F,
    "a negative sensing noise",
    lambda: load_results(_at(["conditions", "noise", "noise"], -1.0)),
    Refuse(r"condition 'noise' must be"),
)
add(
    F,
    "a tuning grid missing for a controller",
    lambda: load_results(lambda p: p["tuning_setup"]["grids"].pop("dr")),
    Refuse(r"one grid per controller"),
)
add(
    F,
    "a tuning budget of 0 steps",
    lambda: load_results(_at(["tuning_setup", "steps"], 0)),
    Refuse(r"'tuning_setup' must hold"),
)
add(
    F,
    "a NaN success rate in a sweep",
    lambda: load_results(
        lambda p: p["sweeps"]["arap"]["asap"]["gain"][0].update(success_rate=math.nan)
    ),
    Refuse(r"'sweeps' 'arap' 'asap' 'gain' row 0"),
)
add(
    F,
    "a NaN chosen parameter",
    lambda: load_results(_at(["chosen", "arap", "asap", "gain"], math.nan)),
    Refuse(r"'chosen' 'arap' 'asap'"),
)
add(
    F,
    "parameters chosen for a plant the file does not run",
    lambda: load_results(_at(["chosen", "mujoco"], {})),
    Refuse(r"'chosen' names a plant"),
)
add(
    F,
    "an unknown top-level key",
    lambda: load_results(_at(["colour"], "red")),
    Refuse(r"unknown top-level key\(s\) \['colour'\]"),
)
add(
    F,
    "a machine that is not an object",
    lambda: load_results(_at(["machine"], "x86")),
    Refuse(r"'machine' must be a dict"),
)
add(
    F,
    "a negative wall time",
    lambda: load_results(_at(["wall_time_s"], -5.0)),
    Refuse(r"'wall_time_s' must be a number of seconds"),
)
add(
    F,
    "settings with a fractional step budget",
    lambda: load_results(_at(["settings", "loop", "steps"], 2.5)),
    Refuse(r"'settings': .*steps must be a whole number"),
)
add(
    F,
    "a results file nested 100 000 deep",
    lambda: load_results(text=deep(100_000)),
    Refuse(r"nests lists and objects"),
    limit=5.0,
)
add(
    F,
    "a results file that is not JSON",
    lambda: load_results(text=b"{results: []}"),
    Refuse(r"is not valid JSON"),
)
add(
    F,
    "a key given twice in the results",
    lambda: load_results(
        text=json.dumps(payload())
        .replace('"success_tol"', '"success_tol": 0.5, "success_tol"', 1)
        .encode()
    ),
    Refuse(r"the key 'success_tol' is given twice"),
)
# what is valid stays valid
add(
    F,
    "a NaN tuning time is allowed (it was not measured)",
    lambda: load_results(_at(["tuning_time_s"], math.nan)),
    Accept(lambda p: math.isnan(p["tuning_time_s"])),
)
add(
    F,
    "written and loaded again, the results are the same",
    _round_trip_results,
    Accept(lambda same: same is True),
)
add(
    F,
    "the stored benchmark loads, and its table is summarised",
    lambda: B.summarise(B.load_results(str(DATA / "results.json"))["results"]),
    Accept(lambda rows: len(rows) == 63),
    limit=15.0,
)
add(
    F,
    "write_results refuses a NaN final error",
    lambda: B.write_results(
        _at(["results", 0, "final_error"], math.nan)(p := payload()) or p, _path("r.json")
    ),
    Refuse(r"run 0 has 'final_error' = nan"),
)
add(
    F,
    "write_results writes nothing when it refuses",
    lambda: _write_refused_then_exists(
        lambda path: B.write_results({**payload(), "budgets": []}, path)
    ),
    Accept(lambda exists: exists is False),
)

# ---------------------------------------------------------------------------------------
# the runner, the runs and the statistics
# ---------------------------------------------------------------------------------------
S = "runner/stats"

# one check for an integer, one for a flag: NumPy integers are integers, strings are not flags
add(
    S,
    "Runner(workers=np.int64(2)) is accepted",
    lambda: R.Runner(workers=np.int64(2)),
    Accept(lambda r: r.workers == 2),
)
add(
    S,
    "Runner(workers=2.0) is refused",
    lambda: R.Runner(workers=2.0),
    Refuse(r"workers must be a positive integer"),
)
add(
    S,
    "Runner(workers='2') is refused",
    lambda: R.Runner(workers="2"),
    Refuse(r"workers must be a positive integer"),
)
add(
    S,
    "Runner(workers=True) is refused",
    lambda: R.Runner(workers=True),
    Refuse(r"workers must be a positive integer"),
)
add(
    S,
    "Runner(chunksize=np.int64(3)) is accepted",
    lambda: R.Runner(workers=1, chunksize=np.int64(3)),
    Accept(lambda r: r.chunksize == 3),
)
add(
    S,
    "Runner(chunksize=0) is refused",
    lambda: R.Runner(workers=1, chunksize=0),
    Refuse(r"chunksize must be a positive integer"),
)
add(
    S,
    "Runner(progress='yes') is refused",
    lambda: R.Runner(workers=1, progress="yes"),
    Refuse(r"progress must be True or False"),
)
add(
    S,
    "chunk_size of np.int64 jobs works",
    lambda: R.chunk_size(np.int64(100), np.int64(2)),
    Accept(lambda k: k == 8),
)
add(S, "chunk_size of 10.0 jobs is refused", lambda: R.chunk_size(10.0, 2), Refuse(r"jobs"))
# a scheduler's address: its form at once, whether it answers quickly
add(
    S,
    "a scheduler address without a port",
    lambda: R.Runner(scheduler="localhost"),
    Refuse(r"must name a host and a port"),
)
add(
    S,
    "a scheduler address with a port that is not a number",
    lambda: R.Runner(scheduler="tcp://host:port"),
    Refuse(r"port that is not a number"),
)
add(
    S,
    "a scheduler that does not answer is refused quickly",
    _unreachable_scheduler,
    Refuse(r"no Dask scheduler answers"),
    limit=8.0,
)
add(
    S,
    "another address scheme is left to Dask",
    lambda: R.Runner(scheduler="inproc://x"),
    Accept(lambda r: r.distributed),
)
add(
    S,
    "map_jobs in this process works",
    lambda: R.map_jobs(abs, [-1, 2], workers=1, progress=False),
    Accept(lambda out: out == [1, 2]),
)
add(
    S,
    "Runner.map of a string of jobs",
    lambda: R.Runner(workers=1, progress=False).map(abs, "abc"),
    Refuse(r"jobs must be a sequence"),
)
# statistics: a NaN p-value is no p-value; counts are integers
add(
    S,
    "holm with a NaN p-value",
    lambda: stats.holm([0.01, math.nan, 0.04]),
    Refuse(r"p-value 1 of the family is NaN"),
)
add(
    S,
    "holm with a p-value of 2",
    lambda: stats.holm([0.5, 2.0]),
    Refuse(r"p-value 1 .* outside \[0, 1\]"),
)
add(S, "holm with a negative p-value", lambda: stats.holm([-0.1]), Refuse(r"outside \[0, 1\]"))
add(S, "holm of a string", lambda: stats.holm("0.1"), Refuse(r"pvalues must be an array"))
add(S, "holm of no p-value", lambda: stats.holm([]), Accept(lambda a: a.size == 0))
add(
    S,
    "holm of a NumPy array works",
    lambda: stats.holm(np.array([0.01, 0.04, 0.03])),
    Accept(lambda a: np.allclose(a, [0.03, 0.06, 0.06])),
)
add(
    S,
    "wilson_interval of True successes",
    lambda: stats.wilson_interval(True, 10),
    Refuse(r"successes must be an integer"),
)
add(
    S,
    "wilson_interval of NumPy counts works",
    lambda: stats.wilson_interval(np.int64(8), np.int64(10)),
    Accept(lambda iv: round(iv[0], 4) == 0.4902),
)
add(
    S,
    "wilson_interval with a NaN confidence",
    lambda: stats.wilson_interval(8, 10, confidence=math.nan),
    Refuse(r"confidence must be"),
)
add(
    S,
    "wilson_interval of more successes than trials",
    lambda: stats.wilson_interval(11, 10),
    Refuse(r"successes <= trials"),
)
add(
    S,
    "bootstrap_median of a NaN value",
    lambda: stats.bootstrap_median([1.0, math.nan]),
    Refuse(r"NaN"),
)
add(
    S,
    "bootstrap_median with no resample",
    lambda: stats.bootstrap_median([1.0, 2.0], resamples=0),
    Refuse(r"resamples must be >= 1"),
)
add(
    S,
    "bootstrap_median of nothing",
    lambda: stats.bootstrap_median([]),
    Refuse(r"at least one value"),
)
add(
    S,
    "bootstrap_median with a NumPy seed works",
    lambda: stats.bootstrap_median([1.0, 2.0, 3.0], seed=np.int64(1)),
    Accept(lambda m: m[0] == 2.0),
)
add(
    S,
    "mcnemar of unpaired outcomes",
    lambda: stats.mcnemar([True], [True, False]),
    Refuse(r"paired"),
)
add(
    S,
    "paired_difference_interval of no task",
    lambda: stats.paired_difference_interval([], []),
    Refuse(r"paired"),
)
add(S, "above with a rate of 1.5", lambda: stats.above(10, 10, 1.5), Refuse(r"rate must be in"))
# runs and suites: checked before anything is drawn or run
add(
    S,
    "run_one of a string task",
    lambda: B.run_one("task", "asap", "clean"),
    Refuse(r"task must be an asapbook.benchmark.Task"),
)
add(
    S,
    "run_one of an unknown controller",
    lambda: B.run_one(_fake_task(), "fem", "clean"),
    Refuse(r"unknown controller 'fem'"),
)
add(
    S,
    "run_one of an unknown condition",
    lambda: B.run_one(_fake_task(), "asap", "fog"),
    Refuse(r"unknown condition 'fog'"),
)
add(
    S,
    "run_one of a task of an unknown plant",
    lambda: B.run_one(_fake_task("fem"), "asap", "clean"),
    Refuse(r"plant"),
)
add(
    S,
    "run_one with parameters given as a list",
    lambda: B.run_one(_fake_task(), "asap", "clean", params=[1]),
    Refuse(r"params must be a dict"),
)
add(
    S,
    "run_one with a fractional seed",
    lambda: B.run_one(_fake_task(), "asap", "clean", seed=1.5),
    Refuse(r"seed must be a whole number"),
)
add(
    S,
    "run_one with a dict as the settings",
    lambda: B.run_one(_fake_task(), "asap", "clean", settings={}),
    Refuse(r"settings must be an asapbook.benchmark.Settings"),
)
add(
    S,
    "run_one giving the oracle a plant of its own",
    lambda: B.run_one(_fake_task(), "oracle", "clean", params={"plant": 1}),
    Refuse(r"params cannot give the plant"),
)
add(
    S,
    "run_one with a NumPy step budget works",
    lambda: B.run_one(_fake_task(), "asap", "clean", SHORT, steps=np.int64(2)),
    Accept(lambda r: r.steps <= 2),
)
add(
    S,
    "run_suite with a controller given as a bare string",
    lambda: B.run_suite(1, 1, workers=1, log=None, plants=("arap",), controllers="asap"),
    Refuse(r"controllers must be a list of names, got the string 'asap'"),
    limit=3.0,
)
add(
    S,
    "run_suite with an unknown controller",
    lambda: B.run_suite(1, 1, workers=1, log=None, plants=("arap",), controllers=("fem",)),
    Refuse(r"unknown name in controllers 'fem'"),
    limit=3.0,
)
add(
    S,
    "run_suite with no tuning task",
    lambda: B.run_suite(1, 0, workers=1, log=None, plants=("arap",), controllers=("asap",)),
    Refuse(r"tuning_tasks .* must be >= 1"),
    limit=3.0,
)
add(
    S,
    "run_suite with a plant given as a bare string",
    lambda: B.run_suite(1, 1, workers=1, log=None, plants="arap"),
    Refuse(r"plants must be a list of names"),
    limit=3.0,
)
add(
    S,
    "run_suite with a fractional task count",
    lambda: B.run_suite(2.0, 1, workers=1, log=None),
    Refuse(r"tasks_per_plant must be a whole number"),
    limit=3.0,
)
add(
    S,
    "run_suite with rods too short for the families",
    lambda: B.run_suite(1, 1, workers=1, log=None, settings=B.Settings(n=6)),
    Refuse(r"too small for the family"),
    limit=3.0,
)
add(
    S,
    "run_suite with a string log",
    lambda: B.run_suite(1, 1, workers=1, log="stderr"),
    Refuse(r"log must be a function"),
    limit=3.0,
)
add(
    S,
    "generate_tasks on rods of 6 nodes",
    lambda: B.generate_tasks(1, "arap", settings=B.Settings(n=6)),
    Refuse(r"Settings n = 6 is too small"),
    limit=3.0,
)
add(S, "tuning_score of no run", lambda: B.tuning_score([]), Refuse(r"at least one tuning run"))
add(
    S,
    "tune with a string as the runner",
    lambda: B.tune("runner", {"arap": [_fake_task()]}),
    Refuse(r"runner must be"),
)
add(
    S,
    "tune with no tuning task for a plant",
    lambda: B.tune(_Spy(), {"arap": []}),
    Refuse(r"tuning tasks of 'arap'"),
)
add(
    S,
    "Settings of np.int64 nodes works",
    lambda: B.Settings(n=np.int64(40)),
    Accept(lambda s: s.n == 40 and type(s.n) is int),
)
add(
    S,
    "Settings survive pickling",
    lambda: pickle.loads(pickle.dumps(SHORT)),
    Accept(lambda s: s == SHORT),
)


CASE_IDS = [f"{c.area}: {c.what}" for c in CASES]


def test_the_table_has_its_size_and_areas():
    assert len(CASES) >= 100
    assert len(set(CASE_IDS)) == len(CASE_IDS), "every case says what it checks, once"
    assert {c.area for c in CASES} == {F, S}


@pytest.mark.parametrize("case", CASES, ids=CASE_IDS)
def test_bad_and_extreme_input(case):
    failure, detail = misbehaviour(case)
    assert failure is None, f"{failure}: {detail}"


# ---------------------------------------------------------------------------------------
# the schema's own units
# ---------------------------------------------------------------------------------------


def test_every_error_of_a_task_file_names_the_file_the_task_and_the_key(tmp_path):
    path = tmp_path / "tasks.json"
    data = copy.deepcopy(TASKS)
    data[2]["servoed"] = [-1]
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError) as info:
        B.load_tasks(str(path))
    msg = str(info.value)
    assert msg.startswith(f"{path}, task 2: ") and "'servoed'" in msg


def test_every_error_of_a_results_file_names_the_file_the_run_and_the_key(tmp_path):
    path = tmp_path / "results.json"
    p = payload()
    p["results"][5]["path_length"] = -1.0
    path.write_text(json.dumps(p))
    with pytest.raises(ValueError) as info:
        B.load_results(str(path))
    msg = str(info.value)
    r = p["results"][5]
    label = f"({r['plant']} {r['split']} task {r['task']}, {r['controller']}, {r['condition']})"
    assert msg.startswith(f"{path}: run 5 has 'path_length' = -1.0 {label}")


def test_the_depth_cap_is_measured_on_the_text_not_by_parsing_it(tmp_path):
    # brackets inside strings do not count; a file just at the cap is read
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps([{"x": "[[[[[[[[[[[[[[[[[["}]))
    with pytest.raises(ValueError, match="missing"):  # read, and refused for its keys
        B.load_tasks(str(path))
    at_cap = "[" * T.MAX_DEPTH + "]" * T.MAX_DEPTH
    path.write_text(at_cap)
    assert T._read_json(str(path), "x") is not None
    path.write_text("[" + at_cap + "]")
    with pytest.raises(ValueError, match=f"nests lists and objects {T.MAX_DEPTH + 1} deep"):
        T._read_json(str(path), "x")


def test_the_stored_files_pass_the_schema_unchanged():
    settings = B.Settings.from_dict(B.load_results(str(DATA / "results.json"))["settings"])
    for plant in B.PLANTS:
        raw = json.loads((DATA / f"tasks_{plant}.json").read_text())
        loaded = B.load_tasks(str(DATA / f"tasks_{plant}.json"), settings)
        assert [dataclasses.asdict(t) for t in loaded] == raw


def test_load_tasks_checks_nodes_against_the_settings_rods(tmp_path):
    path = tmp_path / "tasks.json"
    path.write_text(json.dumps(TASKS))
    assert len(B.load_tasks(str(path), B.Settings(n=40))) == 5
    with pytest.raises(ValueError, match="not a node of the benchmark's rods \\(0..19\\)"):
        B.load_tasks(str(path), B.Settings(n=20))
    with pytest.raises(ValueError, match="settings must be"):
        B.load_tasks(str(path), settings={})


@pytest.mark.parametrize(
    "n, families, smallest",
    [(6, ("line-pose",), 8), (14, ("hard",), 15), (4, ("line-ends",), 5)],
)
def test_check_rod_size_names_the_family_and_the_smallest_rod(n, families, smallest):
    with pytest.raises(ValueError, match=f"which needs n >= {smallest}"):
        T.check_rod_size(n, families)
    T.check_rod_size(smallest, families)  # the smallest rod is enough
