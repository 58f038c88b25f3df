"""Re-make the stored data of the chapter "Where the offline Jacobian works".

    python scripts/run_validity.py              # maps and checked cases (minutes on 2 cores)
    python scripts/run_validity.py --cases 24 --points 5 --out /tmp/v   # a quick small run

Writes ``data/validity/maps.json`` (every map of :func:`asapbook.experiments.validity_map.map_specs`:
for each cell the worst convergence rate along the path, the paper's indicators s and alpha, the
model Jacobian's conditioning, the strain, the stretch the offline law's goal asks for),
``data/validity/cases.json`` (per plant, the sampled cases, each predicted from its path and
checked in closed loop), ``data/validity/cases_second.json`` and
``data/validity/cases_third.json`` (a second and a third draw of as many cases, with other seeds).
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

from asapbook.experiments import validity_map as V
from asapbook.runner import Runner

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: The seed of the stored cases. The criterion the chapter asserts (local stability at the target)
#: was chosen on an earlier draw of 240 cases per plant with seed 31 (``--seed 31``).
SEED = 53
#: The seed of the second draw: the test of the second criterion (the rates and the stretch the
#: offline law's goal asks for), which was written after the draw of ``SEED`` had been seen.
SECOND_SEED = 97
#: The seed of the third draw: the test of the slice criterion (the rates on the gripper slice the
#: loop keeps to, :func:`asap.validity.slice_path`), which was written after the draws of ``SEED``
#: and ``SECOND_SEED`` had been seen.
THIRD_SEED = 131


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--cases", type=int, default=240, help="checked cases per plant (default 240)")
    ap.add_argument("--points", type=int, default=V.MAP_POINTS, help="grid points per map axis")
    ap.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: the CPUs)"
    )
    ap.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    ap.add_argument("--seed", type=int, default=SEED, help=f"seed of the cases (default {SEED})")
    ap.add_argument(
        "--second-seed",
        type=int,
        default=SECOND_SEED,
        help=f"seed of the second draw (default {SECOND_SEED}; negative: no second draw)",
    )
    ap.add_argument(
        "--third-seed",
        type=int,
        default=THIRD_SEED,
        help=f"seed of the third draw (default {THIRD_SEED}; negative: no third draw)",
    )
    ap.add_argument("--out", default=os.path.join(ROOT, "data", "validity"))
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    specs = V.map_specs(args.points)
    cases = V.sample_cases(args.cases, seed=args.seed)
    second = V.sample_cases(args.cases, seed=args.second_seed) if args.second_seed >= 0 else []
    third = V.sample_cases(args.cases, seed=args.third_seed) if args.third_seed >= 0 else []
    with Runner(args.workers, args.scheduler) as runner:
        jobs = [job for spec in specs for job in V.map_jobs(spec)]
        cells = iter(runner.map(V.map_job, jobs, label="map cells"))
        maps = []
        for spec in specs:
            maps.append({**asdict(spec), "cells": [next(cells) for _ in V.map_jobs(spec)]})
        t_maps = time.perf_counter() - t0
        checked = runner.map(V.case_job, [(p, c) for p in V.PLANTS for c in cases], label="cases")
        again = runner.map(
            V.case_job, [(p, c) for p in V.PLANTS for c in second], label="second draw"
        )
        last = runner.map(V.case_job, [(p, c) for p in V.PLANTS for c in third], label="third draw")
    meta = {
        "seed": args.seed, "cases_per_plant": args.cases, "points": args.points, "loop": V.LOOP.to_dict(),
        "machine": {"python": platform.python_version(), "numpy": np.__version__, "cpus": os.cpu_count()},
        "maps_time_s": t_maps, "wall_time_s": time.perf_counter() - t0,
    }  # fmt: skip
    with open(os.path.join(args.out, "maps.json"), "w") as fh:
        json.dump({"meta": meta, "maps": maps}, fh)
    with open(os.path.join(args.out, "cases.json"), "w") as fh:
        json.dump({"meta": meta, "cases": checked}, fh)
    if second:
        with open(os.path.join(args.out, "cases_second.json"), "w") as fh:
            json.dump({"meta": {**meta, "seed": args.second_seed}, "cases": again}, fh)
    if third:
        with open(os.path.join(args.out, "cases_third.json"), "w") as fh:
            json.dump({"meta": {**meta, "seed": args.third_seed}, "cases": last}, fh)
    print(
        f"wrote {args.out}: {len(maps)} maps, {len(checked)} cases in {meta['wall_time_s'] / 60:.1f} min"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
