"""``scripts/recheck_mujoco_convergence.py`` on the stored runs of one cheap MuJoCo task.

The script re-makes stored MuJoCo runs and reports which change. Here it gets
the 21 stored runs (7 controllers x 3 sensing conditions) of test task 55, the
cheapest MuJoCo task of the stored benchmark (15 steps at most), once as stored
and once with one run's final error altered: only the altered run may be
reported, and ``--save`` must write it.
"""

from __future__ import annotations

import importlib.util
import json
import shutil
from pathlib import Path

import pytest

from asapbook import benchmark as B

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "data" / "benchmark"
TASK = 55


def _script():
    spec = importlib.util.spec_from_file_location(
        "recheck_mujoco_convergence", ROOT / "scripts" / "recheck_mujoco_convergence.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def one_task(tmp_path_factory):
    """A results file holding the stored runs of MuJoCo's test task 55, and its task file."""
    payload = json.loads((DATA / "results.json").read_text())
    runs = [
        r for r in payload["results"]
        if r["plant"] == "mujoco" and r["split"] == "test" and r["task"] == TASK
    ]  # fmt: skip
    assert len(runs) == 21 and max(r["steps"] for r in runs) <= 15
    payload.update(results=runs, plants=["mujoco"], table=B.summarise(runs))
    for key in ("sweeps", "chosen"):  # the tuning of the other plants goes with them
        payload[key] = {"mujoco": payload[key]["mujoco"]}
    folder = tmp_path_factory.mktemp("recheck")
    shutil.copy(DATA / "tasks_mujoco.json", folder)
    return folder, payload


def _write(folder: Path, payload: dict) -> None:
    (folder / "results.json").write_text(json.dumps(payload))


@pytest.mark.parametrize("altered", [None, 7])
def test_the_recheck_reports_and_saves_exactly_the_runs_that_changed(one_task, altered, capsys):
    folder, payload = one_task
    payload = json.loads(json.dumps(payload))
    if altered is not None:
        payload["results"][altered]["final_error"] *= 1.5
    _write(folder, payload)
    saved = folder / "changed.json"
    code = _script().main(["--data", str(folder), "--save", str(saved)])
    out = capsys.readouterr().out
    changed = json.loads(saved.read_text())["changed"]
    if altered is None:
        assert "runs that change in any reproduced field: 0" in out and changed == []
        assert code == 0
    else:
        assert "runs that change in any reproduced field: 1" in out
        assert [c["index"] for c in changed] == [altered]
        assert changed[0]["fields"] == ["final_error"]
        stored, remade = changed[0]["stored"], changed[0]["remade"]
        assert stored["final_error"] == pytest.approx(1.5 * remade["final_error"], rel=1e-6)
        assert code in (0, 1)  # 1 if the altered error moves a headline cell


def test_the_recheck_refuses_a_missing_folder(tmp_path, capsys):
    assert _script().main(["--data", str(tmp_path / "nowhere")]) == 2
    assert "no file" in capsys.readouterr().err
