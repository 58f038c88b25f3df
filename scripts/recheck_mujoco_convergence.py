"""Re-run the stored MuJoCo runs of the benchmark under MuJoCo's force-balance rule.

    python scripts/recheck_mujoco_convergence.py --workers 2 # every stored MuJoCo run
    python scripts/recheck_mujoco_convergence.py --runs 5    # a quick look: 5 runs
    python scripts/recheck_mujoco_convergence.py --runs 50 --seed 3
    python scripts/recheck_mujoco_convergence.py --workers 2 --save changed.json

``asap.plants.MujocoRod`` calls a settle converged only when, besides its last
step being small, the force balance holds (the largest net force on a free node
within ``force_tol`` of the rod's force scale) and no edge collapsed. What a
settle computes is unchanged; a benchmark run depends on the flag only through
its ``unsettled`` count (control steps whose settle did not converge). This script
re-makes the stored MuJoCo runs (``data/benchmark/results.json`` and
``tasks_mujoco.json``) with :func:`asapbook.benchmark.run_one`, exactly as the
benchmark ran them, and reports

* how many runs change, in any field a re-run must reproduce
  (:data:`asapbook.benchmark.DETERMINISTIC_FIELDS`), field by field, and in outcome
  (success or the strain limit);
* whether any cell of the headline (:func:`asapbook.benchmark.headline`, every
  sensing condition) or any verdict of the chapter's paired tests
  (:func:`asapbook.benchmark.paired_tests`: ASAP against each other controller, and
  adaptive ASAP against each other under noise) moves, with the re-made runs in
  place of the stored ones;
* the chapter's count of runs with an unfinished settle and their share of the
  control steps, before and after.

With ``--save PATH`` the changed runs are written to a JSON file (their index in the
results file, the stored run and the re-made one), so that each change can be traced,
for instance by re-making the same runs with an older version of the code.

Progress goes to stderr. Exit status: 0 if no headline cell or verdict moves, 1 if
one does, 2 if the files are missing or invalid.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections import Counter

# one BLAS thread, as the benchmark's runs had (unless set otherwise), before NumPy is imported
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

from asapbook import benchmark as B  # noqa: E402
from asapbook.benchmark import run as run_module  # noqa: E402
from asapbook.runner import Runner  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLANT = "mujoco"


def _fail(msg: str) -> int:
    print(f"recheck_mujoco_convergence: {msg}", file=sys.stderr)
    return 2


def _say(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def chapter_families(plants, conditions, controllers) -> list[tuple]:
    """The paired tests the benchmark chapter reports: ASAP against every other controller
    under every condition, and adaptive ASAP against every other one under noise."""
    return [
        (p, cond, "asap", c) for p in plants for cond in conditions for c in controllers
        if c != "asap"
    ] + [
        (p, "noise", "asap-adaptive", c) for p in plants for c in controllers
        if c != "asap-adaptive"
    ]  # fmt: skip


def headline_cells(runs: list[dict], conditions) -> dict:
    """Every cell of the headline of every condition, by (condition, row, column)."""
    cells = {}
    for cond in conditions:
        table = B.headline(runs, condition=cond)
        for i, row in enumerate(table.rows):
            for j, cell in enumerate(row):
                cells[(cond, i, j)] = cell
    return cells


def unsettled_summary(runs: list[dict], controllers) -> tuple[int, float]:
    """The chapter's check of MuJoCo's rod: the most runs (of one controller) with an
    unfinished settle, and the largest share [%] of control steps that ended with one."""
    most_runs, most_share = 0, 0.0
    for c in controllers:
        rs = B.select(runs, plant=PLANT, controller=c)
        steps = sum(r["steps"] for r in rs)
        most_runs = max(most_runs, sum(1 for r in rs if r["unsettled"]))
        if steps:
            most_share = max(most_share, 100 * sum(r["unsettled"] for r in rs) / steps)
    return most_runs, most_share


def main(argv: list[str] | None = None) -> int:
    """Re-make the stored MuJoCo runs and report what changes.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 if no headline cell or verdict moves, 1 if one does, 2 if the files are
        missing or invalid.
    """
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--runs",
        type=int,
        default=None,
        help="re-make only this many stored MuJoCo runs, a seeded choice spread over the "
        "controllers and conditions (default: all of them)",
    )
    ap.add_argument("--seed", type=int, default=0, help="seed of the choice (default 0)")
    ap.add_argument(
        "--workers",
        type=int,
        default=1,
        help="worker processes (default 1: in this process); the benchmark's runner",
    )
    ap.add_argument(
        "--data",
        default=os.path.join(ROOT, "data", "benchmark"),
        help="folder of results.json and tasks_mujoco.json (default data/benchmark)",
    )
    ap.add_argument(
        "--save",
        default=None,
        metavar="PATH",
        help="write the changed runs (index, stored, re-made) to this JSON file",
    )
    args = ap.parse_args(argv)
    if args.runs is not None and args.runs < 1:
        ap.error(f"--runs must be at least 1, got {args.runs}")
    path = os.path.join(args.data, "results.json")
    task_path = os.path.join(args.data, f"tasks_{PLANT}.json")
    for p in (path, task_path):
        if not os.path.exists(p):
            return _fail(f"no file {p}: give the benchmark's folder with --data")
    try:
        payload = B.load_results(path)
        settings = B.Settings.from_dict(payload["settings"])
        tasks = {(t.split, t.id): t for t in B.load_tasks(task_path, settings)}
    except ValueError as exc:
        return _fail(str(exc))
    stored = payload["results"]
    mine = [i for i, r in enumerate(stored) if r["plant"] == PLANT]
    if not mine:
        return _fail(f"{path} holds no {PLANT} run")
    if args.runs is not None:
        picked = B.pick_reruns(
            [stored[i] for i in mine], args.runs, seed=args.seed, max_steps=settings.loop.steps
        )
        ids = {id(r) for r in picked}
        mine = [i for i in mine if id(stored[i]) in ids]
    _say(
        f"re-making {len(mine)} of the {sum(r['plant'] == PLANT for r in stored)} stored {PLANT} runs"
    )
    if len(mine) <= 20:
        for i in mine:
            r = stored[i]
            _say(
                f"  run {i}: {PLANT} {r['split']} task {r['task']}, {r['controller']}, {r['condition']}"
            )
    fresh_runs = list(stored)
    changed: Counter = Counter()
    outcome, any_change, listed, saved = 0, 0, [], []
    jobs = []
    for i in mine:
        old = stored[i]
        key = (old["split"], old["task"])
        if key not in tasks:
            return _fail(f"the task of run {i} ({PLANT} {key[0]} task {key[1]}) is not saved")
        jobs.append(
            (tasks[key], old["controller"], old["condition"], old["params"], settings, None)
        )
    with Runner(args.workers) as runner:
        made = runner.map(run_module._run, jobs, label="MuJoCo runs", cost=run_module._cost)
    for i, new in zip(mine, made):
        old = stored[i]
        # a field differs if putting the new value alone in the stored run makes them differ
        fields = [f for f in B.DETERMINISTIC_FIELDS if not B.same_result(old, {**old, f: new[f]})]
        changed.update(fields)
        any_change += bool(fields)
        if new["success"] != old["success"] or new["blocked"] != old["blocked"]:
            outcome += 1
        if fields and len(listed) < 20:
            listed.append((i, old, new, fields))
        if fields:
            saved.append({"index": i, "fields": fields, "stored": old, "remade": new})
        fresh_runs[i] = {**old, **{g: new[g] for g in B.DETERMINISTIC_FIELDS}}
    if args.save is not None:
        with open(args.save, "w", encoding="utf-8") as fh:
            json.dump({"results": path, "changed": saved}, fh, indent=1, default=str)
        _say(f"{len(saved)} changed runs written to {args.save}")
    print(f"{len(mine)} stored {PLANT} runs re-made under the force-balance rule")
    print(f"  runs that change in any reproduced field: {any_change}")
    for f in B.DETERMINISTIC_FIELDS:
        print(f"    {f}: {changed.get(f, 0)}")
    print(f"  runs whose outcome changes (success or the strain limit): {outcome}")
    for i, old, new, fields in listed:
        print(
            f"  CHANGED: run {i}, {PLANT} task {old['task']} {old['controller']} "
            f"{old['condition']}: " + ", ".join(f"{f} {old[f]!r} -> {new[f]!r}" for f in fields)
        )
    conditions = list(payload["conditions"])
    before, after = headline_cells(stored, conditions), headline_cells(fresh_runs, conditions)
    moved_cells = [k for k in before if before[k] != after.get(k)]
    family = chapter_families(payload["plants"], conditions, payload["controllers"])
    budget = settings.loop.steps
    v0 = B.paired_tests(stored, family, budget=budget)
    v1 = B.paired_tests(fresh_runs, family, budget=budget)
    moved_verdicts = [(a, b) for a, b in zip(v0, v1) if a["verdict"] != b["verdict"]]
    print(f"  headline cells that move: {len(moved_cells)} of {len(before)}")
    for k in moved_cells[:20]:
        print(f"    {k}: {before[k]} -> {after[k]}")
    print(f"  paired-test verdicts that move: {len(moved_verdicts)} of {len(v0)}")
    for a, b in moved_verdicts[:20]:
        print(
            f"    {a['plant']} {a['condition']} {a['a']} vs {a['b']}: {a['verdict']} -> {b['verdict']}"
        )
    (r0, s0), (r1, s1) = (
        unsettled_summary(stored, payload["controllers"]),
        unsettled_summary(fresh_runs, payload["controllers"]),
    )
    print(
        f"  {PLANT} runs with an unfinished settle, most of one controller: {r0} -> {r1}; "
        f"largest share of control steps: {s0:.2f} % -> {s1:.2f} %"
    )
    return 1 if moved_cells or moved_verdicts else 0


if __name__ == "__main__":
    sys.exit(main())
