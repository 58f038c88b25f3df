"""Run reachable shape-servoing tasks in space with the offline 3-D Jacobian on MuJoCo's rod.

    python scripts/run_space.py                 # 100 tasks per family (a few minutes on 2 cores)
    python scripts/run_space.py --tasks 6 --out /tmp/s   # a quick smaller run

Draws the tasks of every family of :mod:`asapbook.experiments.space_tasks` (targets reached by
driving MuJoCo's rod in space from rest, seed ``SEED``), runs each with law (11) or (13) in 3-D
and the constant Jacobian of the 3-D ASAP model, and writes ``data/space/results.json``: the
settings and every run's outcome. Prints the arrivals per family with 95 % Wilson intervals.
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

for _name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_name] = "1"

import numpy as np  # noqa: E402

from asapbook.experiments import space_tasks as S  # noqa: E402
from asapbook.runner import Runner  # noqa: E402
from asapbook.stats import wilson_interval  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: The seed of the stored tasks.
SEED = 303


def _draw(job: tuple[int, str, int]) -> list:
    count, family, seed = job
    return S.draw_space_tasks(count, family, seed)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--tasks", type=int, default=100, help="tasks per family (default 100)")
    ap.add_argument("--workers", type=int, default=None, help="worker processes (default: CPUs)")
    ap.add_argument("--out", default=None, help="results folder (default data/space)")
    args = ap.parse_args(argv)
    if args.tasks < 1:
        ap.error(f"--tasks must be at least 1, got {args.tasks}")
    out = args.out or os.path.join(ROOT, "data", "space" if args.tasks >= 100 else "space-small")
    os.makedirs(out, exist_ok=True)
    t0 = time.perf_counter()
    with Runner(args.workers) as runner:
        drawn = runner.map(
            _draw, [(args.tasks, f, SEED) for f in S.SPACE_FAMILIES], label="drawing tasks"
        )
        tasks = [t for ts in drawn for t in ts]
        runs = runner.map(S.run_space_task, tasks, label="runs")
    wall = time.perf_counter() - t0
    payload = {
        "about": "Reachable tasks in space run with the offline 3-D Jacobian on MuJoCo's rod "
        "(asapbook.experiments.space_tasks).",
        "seed": SEED,
        "families": list(S.SPACE_FAMILIES),
        "loop": {"dt": S.DT, "steps": S.STEPS, "tol": S.TOL, "settle": S.SETTLE,
                 "max_speed": S.MAX_SPEED, "max_rate": S.MAX_RATE},
        "rod": {"n": S.N, "EI": S.EI, "EA": S.EA, "settle_steps": S.RUN_SETTLE_STEPS},
        "machine": {"python": platform.python_version(), "numpy": np.__version__,
                    "cpus": os.cpu_count()},
        "wall_time_s": wall,
        "tasks": [asdict(t) for t in tasks],
        "runs": runs,
    }  # fmt: skip
    path = os.path.join(out, "results.json")
    with open(path, "w") as f:
        json.dump(payload, f, indent=1)
        f.write("\n")
    print(f"wrote {path} ({len(runs)} runs, {wall / 60:.1f} min)", file=sys.stderr)
    for fam in S.SPACE_FAMILIES:
        rs = [r for r in runs if r["family"] == fam]
        k = sum(r["success"] for r in rs)
        lo, hi = wilson_interval(k, len(rs))
        print(f"{fam:11} arrived {k:3d} / {len(rs):3d} = {100 * k / len(rs):3.0f} % "
              f"[{100 * lo:.0f}-{100 * hi:.0f} %]")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
