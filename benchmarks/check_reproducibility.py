"""Re-run a share of the stored benchmark runs and count how many come out the same.

    python benchmarks/check_reproducibility.py              # every 10th stored run
    python benchmarks/check_reproducibility.py --every 1    # all of them (minutes)
    OPENBLAS_CORETYPE=Sandybridge python benchmarks/check_reproducibility.py

Floating-point round-off differs between CPUs and BLAS kernels (OpenBLAS picks
its kernels for the CPU at run time; ``OPENBLAS_CORETYPE`` forces another one,
``NPY_DISABLE_CPU_FEATURES`` turns NumPy's own SIMD paths off), so this is how
to see whether the stored results in ``data/benchmark/results.json`` hold on
another machine. Each chosen run is made again with
:func:`asap.benchmark.run_one` and compared field by field with
:func:`asap.benchmark.same_result` (success, steps, final error, path length,
worst strain, nodes sensed; not the timings). Prints the share reproduced and
every run that differs. Exit status 0 in any case: a difference is a finding,
not an error.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import asdict

from asap import benchmark as B

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--every", type=int, default=10, help="re-run every k-th stored run (default 10)"
    )
    ap.add_argument(
        "--data",
        default=os.path.join(ROOT, "data", "benchmark"),
        help="folder of results.json and the task files",
    )
    args = ap.parse_args(argv)
    if args.every < 1:
        ap.error("--every must be at least 1")
    payload = B.load_results(os.path.join(args.data, "results.json"))
    tasks = {p: B.load_tasks(os.path.join(args.data, f"tasks_{p}.json")) for p in B.PLANTS}
    by_id = {(p, t.id): t for p, ts in tasks.items() for t in ts}
    settings = B.Settings.from_dict(payload["settings"])
    chosen = payload["results"][:: args.every]
    env = {
        k: os.environ[k]
        for k in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")
        if k in os.environ
    }
    print(
        f"re-running {len(chosen)} of {len(payload['results'])} stored runs; environment: {env or 'default'}",
        flush=True,
    )
    t0 = time.perf_counter()
    differ = []
    for i, stored in enumerate(chosen, 1):
        task = by_id[(stored["plant"], stored["task"])]
        fresh = asdict(
            B.run_one(task, stored["controller"], stored["condition"], settings, stored["params"])
        )
        if not B.same_result(stored, fresh):
            differ.append((stored, fresh))
        if i % 25 == 0 or i == len(chosen):
            print(
                f"  {i}/{len(chosen)} runs, {len(differ)} different ({time.perf_counter() - t0:.0f} s)",
                file=sys.stderr,
                flush=True,
            )
    same = len(chosen) - len(differ)
    print(
        f"{same} of {len(chosen)} runs reproduced in every deterministic field ({100 * same / len(chosen):.1f} %)"
    )
    for stored, fresh in differ:
        print(
            f"  {stored['plant']:7s} task {stored['task']:3d} {stored['controller']:7s} {stored['condition']:5s}: "
            f"stored {stored['steps']:3d} steps, success {stored['success']!s:5s}, "
            f"final error {1e3 * stored['final_error']:.4f} mm; "
            f"now {fresh['steps']:3d} steps, success {fresh['success']!s:5s}, {1e3 * fresh['final_error']:.4f} mm"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
