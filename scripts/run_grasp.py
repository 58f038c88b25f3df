"""Re-make the stored held-out evaluation of grasp selection (chapter "Where to grip").

    python scripts/run_grasp.py                   # 100 held-out tasks per plant (about an hour on 2 cores)
    python scripts/run_grasp.py --development --tasks 20   # the development suite
    python scripts/run_grasp.py --tasks 4 --out /tmp/g    # a quick small run

For each plant (the ARAP rod, the elastic rod and MuJoCo's rod) the held-out suite of
:func:`asapbook.experiments.grasp_selection.generate` (seed ``HELD_OUT_SEED``, fixed before the
selection was developed on ``DEVELOPMENT_SEED``) is drawn; every task gets a grasp chosen by
:func:`asap.choose_grasp` from its rest shape, servoed nodes and targets only, and the chosen,
ends, generating and random grasps are run in closed loop. Writes ``data/grasp/heldout.json``
(``development.json`` with ``--development``).
Progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

import numpy as np

from asapbook.experiments import grasp_selection as G
from asapbook.runner import Runner

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PLANTS = G.PLANTS


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--tasks", type=int, default=100, help="held-out tasks per plant (default 100)")
    ap.add_argument(
        "--workers", type=int, default=None, help="worker processes (default: the CPUs)"
    )
    ap.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    ap.add_argument("--out", default=os.path.join(ROOT, "data", "grasp"))
    ap.add_argument(
        "--development", action="store_true", help="the development suite (DEVELOPMENT_SEED)"
    )
    args = ap.parse_args(argv)
    os.makedirs(args.out, exist_ok=True)
    t0 = time.perf_counter()
    seed = G.DEVELOPMENT_SEED if args.development else G.HELD_OUT_SEED
    name = "development.json" if args.development else "heldout.json"
    tasks = [t for p in PLANTS for t in G.generate(args.tasks, p, seed)]
    with Runner(args.workers, args.scheduler) as runner:
        rows = runner.map(G.evaluate, tasks, label="held-out tasks")
    meta = {
        "seed": seed, "tasks_per_plant": args.tasks, "plants": list(PLANTS), "goals": G.GOALS,
        "machine": {"python": platform.python_version(), "numpy": np.__version__, "cpus": os.cpu_count()},
        "wall_time_s": time.perf_counter() - t0,
    }  # fmt: skip
    with open(os.path.join(args.out, name), "w") as fh:
        json.dump({"meta": meta, "tasks": rows}, fh)
    for p in PLANTS:
        sel = [r for r in rows if r["plant"] == p]
        rates = {g: np.mean([r[g + "_run"]["success"] for r in sel]) for g in G.GRASPS}
        print(p, " ".join(f"{g} {100 * v:.0f} %" for g, v in rates.items()))
    print(f"wrote {args.out}/{name} ({len(rows)} tasks, {meta['wall_time_s'] / 60:.1f} min)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
