"""Re-make the stored runs of the chapter "The paper's other claims" (asapbook.experiments.claims).

    python scripts/run_claims.py              # everything: a few minutes, then the suite
    python scripts/run_claims.py --tasks 5    # a smaller suite, for a quick look

Runs, in one process and in order: the swept tasks (Fig. 3's stages and Table I's
experiment 5, on the ARAP rod of the controller's n and on the fine elastic rod, for
every n and every length of the chapter; :func:`asapbook.experiments.claims.run`), then
the suite of random tasks of the clamped rod on the fine elastic rod
(:func:`asapbook.experiments.claims.generate_suite`,
:func:`asapbook.experiments.claims.run_suite_task`). Everything is seeded; BLAS runs on
one thread. Writes ``data/claims/results.json`` (or ``--out``), with the Python,
NumPy and SciPy versions; progress on stderr.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import platform
import sys
import time
from dataclasses import asdict

import numpy as np
import scipy

from asapbook.experiments import claims as C

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--tasks", type=int, default=C.SUITE_COUNT, help="tasks of the suite")
    ap.add_argument(
        "--out", default=os.path.join(ROOT, "data", "claims", "results.json"), help="output file"
    )
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    sweep = []
    for k, (name, kind, n, length) in enumerate(C.sweep_runs(), start=1):
        out, _ = C.run(name, kind, n, length)
        sweep.append(out.to_dict())
        print(f"sweep {k}/{len(C.sweep_runs())}: {name} {kind} n={n} L={length}", file=sys.stderr)
    tasks = C.generate_suite(args.tasks, C.SUITE_SEED)
    runs = []
    combos = C.suite_runs()
    for j, t in enumerate(tasks, start=1):
        targets = {}
        for n, length in combos:
            if length not in targets:
                targets[length] = C.suite_targets(t, length)[0]
            runs.append(C.run_suite_task(t, n, length, targets[length]))
        print(f"suite task {j}/{len(tasks)} ({time.perf_counter() - t0:.0f} s)", file=sys.stderr)
    payload = {
        "about": "asapbook.experiments.claims: the swept tasks and the suite (scripts/run_claims.py)",
        "settings": {
            "segments": list(C.SEGMENTS),
            "lengths": list(C.LENGTHS),
            "fine_nodes": C.FINE_NODES,
            "length_sweep_nodes": C.LENGTH_SWEEP_NODES,
            "suite_count": len(tasks),
            "suite_seed": C.SUITE_SEED,
        },
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "scipy": scipy.__version__,
        },
        "sweep": sweep,
        "suite": {"tasks": [asdict(t) for t in tasks], "runs": runs},
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    with open(args.out, "w", encoding="utf-8") as fh:
        json.dump(payload, fh, indent=1)
        fh.write("\n")
    print(f"wrote {args.out} in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
