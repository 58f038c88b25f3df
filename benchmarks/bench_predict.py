"""The cost of an offline prediction (:func:`asap.predict`) per task, at n = 40.

On the benchmark's tuning tasks (20 per rod, both laws, straight and curved rests)
each task is predicted (the offline law run on the nominal model rod, both buckling
sides where the first does not arrive) and, for comparison, run once in closed loop
on the ARAP rod of the same rest (the cheapest plant: the baseline of the ratio). The
process time of each is measured once per task (a prediction is deterministic; its
cost varies with the task, so the spread over tasks is what is printed: median, 90th
percentile and largest), and the median of the ratio prediction / loop.

Goal: a median at most 1 s per task at n = 40.

Run:  python benchmarks/bench_predict.py
"""

from __future__ import annotations

import os
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

import asap
from asapbook import benchmark as B
from asapbook.experiments.prediction import nominal_rest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main() -> int:
    predict_s, loop_s = [], []
    for plant in B.PLANTS:
        tasks = B.load_tasks(os.path.join(ROOT, "data", "benchmark", f"tasks_{plant}.json"))
        for t in (t for t in tasks if t.split == "tuning"):
            rest = nominal_rest("benchmark", t)
            t0 = time.process_time()
            asap.predict(rest, t.rig, t.servoed, t.targets, gain=2.0, settings=B.SETTINGS.loop)
            predict_s.append(time.process_time() - t0)
            ctrl = asap.ShapeController(rest, t.servoed, t.rig, gain=2.0)
            rod = asap.ARAPRod(t.rest(B.SETTINGS), t.rig, strict=False)
            t0 = time.process_time()
            asap.simulate(ctrl, rod, t.targets, B.SETTINGS.loop)
            loop_s.append(time.process_time() - t0)
    p, lp = np.array(predict_s), np.array(loop_s)
    print(f"asap.predict on {p.size} benchmark tasks (n = 40), process time per task:")
    print(f"  median {np.median(p):.3f} s, 90th percentile {np.percentile(p, 90):.3f} s, "
          f"largest {p.max():.3f} s (goal: median <= 1 s)")  # fmt: skip
    print(f"  one closed loop on the ARAP rod: median {np.median(lp):.3f} s")
    print(f"  ratio prediction / loop, median over tasks: {np.median(p / lp):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
