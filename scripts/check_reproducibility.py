"""Re-run a seeded choice of the stored benchmark runs and count how many come out the same.

    python scripts/check_reproducibility.py --runs 10            # 10 runs (the default)
    python scripts/check_reproducibility.py --runs 50 --seed 3   # another, larger choice
    python scripts/check_reproducibility.py --max-steps 60       # only runs of <= 60 steps
    OPENBLAS_CORETYPE=Sandybridge python scripts/check_reproducibility.py

Floating-point round-off differs between CPUs and BLAS kernels (OpenBLAS picks
its kernels for the CPU at run time; ``OPENBLAS_CORETYPE`` forces another one,
``NPY_DISABLE_CPU_FEATURES`` turns NumPy's own SIMD paths off), so this is how
to see whether the stored results hold on another machine. The runs are read
from ``results.json`` and their tasks from the ``tasks_<plant>.json`` files that
``scripts/run_benchmark.py`` writes next to it (default folder
``data/benchmark``). The runs to re-make are chosen by
:func:`asapbook.benchmark.pick_reruns` (seeded, spread over plants, controllers and
sensing conditions); each is made again with :func:`asapbook.benchmark.run_one`
with its stored parameters and compared field by field with
:func:`asapbook.benchmark.same_result` (success, steps, final error, path length,
worst strain, nodes sensed, blocked; not the timings).

Exit status: 0 if every chosen run was reproduced, 1 if one differs (each is
listed), 2 if the results or task files are missing or invalid.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import asdict

# one BLAS thread, as the benchmark's runs had (unless set otherwise), before NumPy is imported
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

from asapbook import benchmark as B  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _fail(msg: str) -> int:
    print(f"check_reproducibility: {msg}", file=sys.stderr)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Re-run the chosen stored runs and report how many are the same.

    Parameters
    ----------
    argv : list of str, optional
        Command-line arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 if every chosen run was reproduced, 1 if one differs, 2 if the files
        are missing or invalid or no stored run fits the choice.
    """
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--runs", type=int, default=10, help="stored runs to re-make (default 10)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the choice (default 0)")
    ap.add_argument(
        "--max-steps",
        type=int,
        default=None,
        help="choose only runs of at most this many steps (default: any run)",
    )
    ap.add_argument(
        "--data",
        default=os.path.join(ROOT, "data", "benchmark"),
        help="folder of results.json and the task files (default data/benchmark)",
    )
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error(f"--runs must be at least 1, got {args.runs}")
    path = os.path.join(args.data, "results.json")
    if not os.path.exists(path):
        return _fail(
            f"no results file at {path}: make one with python scripts/run_benchmark.py "
            "(it writes results.json and tasks_<plant>.json there), or give its folder with --data"
        )
    try:
        payload = B.load_results(path)
    except ValueError as exc:
        return _fail(f"{path} cannot be checked: {exc}")
    tasks = {}
    for plant in payload["plants"]:
        task_path = os.path.join(args.data, f"tasks_{plant}.json")
        if not os.path.exists(task_path):
            return _fail(f"no task file {task_path} for the {plant} runs of {path}")
        try:
            for t in B.load_tasks(task_path):
                tasks[(t.plant, t.split, t.id)] = t
        except ValueError as exc:
            return _fail(str(exc))
    settings = B.Settings.from_dict(payload["settings"])
    max_steps = settings.loop.steps if args.max_steps is None else args.max_steps
    chosen = B.pick_reruns(payload["results"], args.runs, seed=args.seed, max_steps=max_steps)
    if not chosen:
        return _fail(f"no stored run of at most {max_steps} steps to re-make")
    env = {
        k: os.environ[k]
        for k in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")
        if k in os.environ
    }
    print(
        f"re-running {len(chosen)} of {len(payload['results'])} stored runs (seed {args.seed}); "
        f"environment: {env or 'default'}",
        flush=True,
    )
    t0 = time.perf_counter()
    differ = []
    for i, stored in enumerate(chosen, 1):
        key = (stored["plant"], stored["split"], stored["task"])
        if key not in tasks:
            return _fail(f"the task of a stored run ({key[0]} {key[1]} task {key[2]}) is not saved")
        fresh = asdict(
            B.run_one(
                tasks[key],
                stored["controller"],
                stored["condition"],
                settings,
                stored["params"],
                steps=B.run_budget(payload, stored),
            )
        )
        if not B.same_result(stored, fresh):
            differ.append((stored, fresh))
        if i % 25 == 0 or i == len(chosen):
            print(
                f"  {i}/{len(chosen)} runs, {len(differ)} different "
                f"({time.perf_counter() - t0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    same = len(chosen) - len(differ)
    print(
        f"{same} of {len(chosen)} runs reproduced in every deterministic field "
        f"({100 * same / len(chosen):.1f} %)"
    )
    for stored, fresh in differ:
        print(
            f"  DIFFERENT: {stored['plant']} task {stored['task']} {stored['controller']} "
            f"{stored['condition']}: stored {stored['steps']} steps, success {stored['success']}, "
            f"final error {1e3 * stored['final_error']:.4f} mm; now {fresh['steps']} steps, "
            f"success {fresh['success']}, {1e3 * fresh['final_error']:.4f} mm"
        )
    return 1 if differ else 0


if __name__ == "__main__":
    sys.exit(main())
