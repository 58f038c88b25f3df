"""Re-make the stored checks of the offline predictor (chapter 9, "Where the offline Jacobian works").

    python scripts/run_prediction.py --part development   # the tasks the predictor was shaped on
    python scripts/run_prediction.py --part test          # the held-out tasks (scored once)

Predicts, with :func:`asap.predict` (which never sees the rod), the benchmark's tasks on its
three rods and the cases of chapter 9, and writes each prediction beside the loop's outcome on
the rod to ``data/prediction/<part>.json``. The development part runs the loops of the
benchmark's tuning tasks here; the test part reads the stored runs of the benchmark
(``data/benchmark/results.json``) and of chapter 9 (``data/validity/cases_third.json``).
Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from dataclasses import asdict

import numpy as np

from asapbook import benchmark as B
from asapbook.experiments import prediction as P
from asapbook.runner import Runner

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: the draws of chapter 9 each part reads, and the plants (the rod under its weight is not one)
DRAWS = {"development": ("cases.json", "cases_second.json"), "test": ("cases_third.json",)}
PLANTS = ("arap", "elastic")


def benchmark_jobs(part: str) -> list[tuple]:
    payload = B.load_results(os.path.join(ROOT, "data", "benchmark", "results.json"))
    split = "tuning" if part == "development" else "test"
    stored = {
        (r["plant"], r["task"]): r
        for r in payload["results"]
        if r["controller"] == "asap" and r["condition"] == "clean" and r["split"] == "test"
    }
    jobs = []
    for plant in B.PLANTS:
        gain = payload["chosen"][plant]["asap"]["gain"]
        for t in B.load_tasks(os.path.join(ROOT, "data", "benchmark", f"tasks_{plant}.json")):
            if t.split == split:
                found = stored.get((plant, t.id)) if split == "test" else None
                jobs.append((plant, asdict(t), gain, found))
    return jobs


def validity_jobs(part: str) -> list[tuple]:
    jobs = []
    for name in DRAWS[part]:
        with open(os.path.join(ROOT, "data", "validity", name)) as f:
            cases = json.load(f)["cases"]
        draw = name.removesuffix(".json")
        jobs += [
            (c, draw) for c in cases if c["plant"] in PLANTS and c["valid"] and c.get("run_ok")
        ]
    return jobs


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--part", choices=("development", "test"), required=True)
    ap.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: the CPUs)"
    )
    ap.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    ap.add_argument("--limit", type=int, default=None, help="only the first N jobs of each kind")
    ap.add_argument("--out", default=os.path.join(ROOT, "data", "prediction"))
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    bench = benchmark_jobs(args.part)[: args.limit]
    cases = validity_jobs(args.part)[: args.limit]
    with Runner(args.workers, args.scheduler) as runner:
        rows = runner.map(P.benchmark_job, bench, label="benchmark tasks")
        rows += runner.map(P.validity_job, cases, label="chapter 9 cases")
    payload = {
        "about": "asapbook.experiments.prediction: predictions and loop outcomes "
        "(scripts/run_prediction.py)",
        "part": args.part,
        "goals": P.GOALS,
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "cpus": os.cpu_count(),
        },
        "wall_time_s": time.perf_counter() - t0,
        "rows": rows,
    }
    path = os.path.join(args.out, f"{args.part}.json")
    with open(path, "w") as f:
        json.dump(payload, f, indent=1)
    print(f"wrote {path}: {len(rows)} rows in {payload['wall_time_s']:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
