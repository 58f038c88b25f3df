"""Run the whole controller benchmark and write its results file.

    python scripts/run_benchmark.py                  # the full benchmark (see the README for its time)
    python scripts/run_benchmark.py --tasks 10 --tuning-tasks 4   # a quick smaller run, elsewhere
    python scripts/run_benchmark.py --workers 1                  # in this process, no Dask
    python scripts/run_benchmark.py --scheduler tcp://HOST:8786  # on an existing Dask cluster
    python scripts/run_benchmark.py --declared                   # the second benchmark, as declared

The default is the first benchmark: seven controllers, a success at the first step within 1 mm.
``--declared`` runs the second with the choices fixed before its runs in
:mod:`asapbook.benchmark.declared`: the arrival rule (within 1 mm on ``SETTLE_STEPS`` consecutive
steps), the tolerance sweep and the no-progress rule (``PATIENCE`` steps; all in
``DECLARED_SETTINGS``), ``TEST_TASKS`` test tasks per rod, the controllers ``RUN_CONTROLLERS``
(the deployed one among them, tuned as its two parts are, its runs its chosen part's) under
``RUN_CONDITIONS``, the equal tuning grids ``EQUAL_GRIDS`` on ``TUNING_TASKS`` tuning tasks per
rod, and Yu et al.'s 100 desired shapes on every rod beside the test suite (ids from
``EXTERNAL_FIRST_ID``, with ``EXTERNAL_CONTROLLERS`` under ``EXTERNAL_CONDITIONS``, a budget of
``EXTERNAL_STEPS``). It writes to
``data/benchmark-declared`` (``data/benchmark-declared-small`` for a smaller run), never over the
first benchmark's files.

Steps (:func:`asapbook.benchmark.run_suite`): (1) draw the tuning and the test suites of every plant
(seeds fixed before tuning) and save them in ``data/benchmark/tasks_<plant>.json``; (2) tune every
controller's parameters, the gain included, per plant on the tuning suite only; (3) run every test
task with every controller under every sensing condition, with a budget of 1200 steps; (4) write
``data/benchmark/results.json`` (settings, the tuning set-up, sweeps and chosen parameters, every
test run's metrics and the headline). Progress goes to stderr.

The runs go to a local Dask cluster of ``--workers`` processes (default: one per CPU), to an
existing cluster with ``--scheduler``, or stay in this process with ``--workers 1``
(:mod:`asapbook.runner`); the results are the same.
"""

from __future__ import annotations

import argparse
import os
import sys

# One BLAS thread, as every Dask worker has (asapbook.runner), set before NumPy is imported:
# with --workers 1 the runs are made in this process, and a threaded LAPACK solve rounds
# differently (MuJoCo's oracle and warm-start Jacobians solve 111 x 111 systems).
for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

from asapbook import benchmark as B  # noqa: E402
from asapbook.benchmark import declared as D  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--tasks",
        type=int,
        default=None,
        help="test tasks per plant (default 200; with --declared, its TEST_TASKS)",
    )
    ap.add_argument(
        "--tuning-tasks",
        type=int,
        default=None,
        help="tuning tasks per plant (default 20; with --declared, its TUNING_TASKS)",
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
        "--out",
        default=None,
        help="results folder (default data/benchmark for the full run; with --declared, "
        "data/benchmark-declared)",
    )
    ap.add_argument(
        "--declared",
        action="store_true",
        help="run the second benchmark with the choices of asapbook.benchmark.declared",
    )
    ap.add_argument(
        "--external-tasks",
        type=int,
        default=None,
        metavar="N",
        help="with --declared: only the first N of Yu et al.'s shapes (default all 100)",
    )
    args = ap.parse_args(argv)
    if args.external_tasks is not None and not args.declared:
        ap.error("--external-tasks is for the declared benchmark: give --declared too")
    if args.external_tasks is not None and args.external_tasks < 1:
        ap.error(f"--external-tasks must be at least 1, got {args.external_tasks}")
    if args.scheduler is not None and args.workers is not None:
        ap.error("--workers and --scheduler exclude each other: a cluster brings its own workers")
    if args.workers is not None and args.workers < 1:
        ap.error(f"--workers must be at least 1, got {args.workers}")
    if args.tuning_tasks is None:
        args.tuning_tasks = D.TUNING_TASKS if args.declared else 20
    if args.tasks is None:
        args.tasks = D.TEST_TASKS if args.declared else 200
    full = args.tasks >= (D.TEST_TASKS if args.declared else 200)
    if args.declared:  # a smaller declared run never takes the full run's folder
        full = full and args.tuning_tasks >= D.TUNING_TASKS and args.external_tasks is None
    folder = "benchmark-declared" if args.declared else "benchmark"
    out = args.out or os.path.join(ROOT, "data", folder if full else f"{folder}-small")
    os.makedirs(out, exist_ok=True)
    if args.declared:
        settings = D.DECLARED_SETTINGS
        tuning, test, payload = B.run_suite(
            args.tasks, args.tuning_tasks, args.workers, settings=settings,
            scheduler=args.scheduler, controllers=D.RUN_CONTROLLERS, grids=D.EQUAL_GRIDS,
            conditions=D.RUN_CONDITIONS, external=True,
            external_conditions=D.EXTERNAL_CONDITIONS, external_tasks=args.external_tasks,
            external_controllers=D.EXTERNAL_CONTROLLERS, external_steps=D.EXTERNAL_STEPS,
        )  # fmt: skip
    else:
        settings = B.SETTINGS
        tuning, test, payload = B.run_suite(
            args.tasks, args.tuning_tasks, args.workers, scheduler=args.scheduler
        )
    for plant in test:
        B.save_tasks(
            tuning[plant] + test[plant], os.path.join(out, f"tasks_{plant}.json"), settings
        )
    path = os.path.join(out, "results.json")
    B.write_results(payload, path)
    print(
        f"wrote {path} ({len(payload['results'])} runs, {payload['wall_time_s'] / 60:.1f} min)",
        file=sys.stderr,
    )
    for row in payload["table"]:
        print(
            f"{row['plant']:8} {row['controller']:14} {row['condition']:6} "
            + " ".join(f"{row[f'success_{b}']:5.0%}" for b in B.BUDGETS)
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
