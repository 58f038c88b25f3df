"""Run the whole controller benchmark and write its results file.

    python benchmarks/run_benchmark.py            # the full benchmark (minutes on 2 cores)
    python benchmarks/run_benchmark.py --tasks 10 # a quick smaller run, written elsewhere
    python benchmarks/run_benchmark.py --workers 1                  # in this process, no Dask
    python benchmarks/run_benchmark.py --scheduler tcp://HOST:8786  # on an existing Dask cluster

Steps (:func:`asap.benchmark.run_suite`): (1) generate the task suites (fixed
seed) and save them in ``data/benchmark/tasks_<plant>.json``; (2) sweep the
diminishing-rigidity decay k and then the Broyden rate alpha on the first tasks
of each plant (clean sensing) and keep the best value per plant; (3) run every
task with every controller under every sensing condition; (4) write
``data/benchmark/results.json`` (settings, tuning grids and sweeps, chosen
parameters, every run's metrics and the headline table). Progress goes to stderr.

The runs go to a local Dask cluster of ``--workers`` processes (default: one
per CPU), to an existing cluster with ``--scheduler``, or stay in this process
with ``--workers 1`` (:mod:`asap.benchmark.runner`); the results are the same.
"""

from __future__ import annotations

import argparse
import os
import sys

from asap import benchmark as B

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--tasks", type=int, default=100, help="tasks per plant (default 100)")
    ap.add_argument(
        "--sweep-tasks", type=int, default=20, help="tasks per plant used to pick k and alpha"
    )
    ap.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes of a local cluster (default: the CPUs); 1: in this process",
    )
    ap.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="address of an existing Dask scheduler to run on (instead of --workers)",
    )
    ap.add_argument(
        "--out", default=None, help="results folder (default data/benchmark for the full run)"
    )
    args = ap.parse_args(argv)
    if args.scheduler is not None and args.workers is not None:
        ap.error("--workers and --scheduler exclude each other: a cluster brings its own workers")
    if args.workers is not None and args.workers < 1:
        ap.error(f"--workers must be at least 1, got {args.workers}")
    full = args.tasks >= 100
    out = args.out or os.path.join(ROOT, "data", "benchmark" if full else "benchmark-small")
    os.makedirs(out, exist_ok=True)
    suites, payload = B.run_suite(
        args.tasks, args.sweep_tasks, args.workers, scheduler=args.scheduler
    )
    for plant, tasks in suites.items():
        B.save_tasks(tasks, os.path.join(out, f"tasks_{plant}.json"))
    path = os.path.join(out, "results.json")
    B.write_results(payload, path)
    print(
        f"wrote {path} ({len(payload['results'])} runs, {payload['wall_time_s'] / 60:.1f} min)",
        file=sys.stderr,
    )
    print(f"{'plant':8} {'controller':9} {'condition':9} {'success':>8} {'median steps':>13}")
    for row in payload["table"]:
        print(
            f"{row['plant']:8} {row['controller']:9} {row['condition']:9} "
            f"{row['success_rate']:8.0%} {row['median_steps']:13.0f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
