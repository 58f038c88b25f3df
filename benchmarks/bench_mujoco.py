"""Cost per settle of MuJoCo's rod (asap.plants.MujocoRod) against asap.ElasticRod, same run.

Set-up: a rod of L = 0.8 m, n = 40 nodes, EI = 1 N m^2, EA = 1e4 N, held in
two ways, each following a control-loop-like sequence of 300 gripper motions
(dt = 0.05 s, speeds about 0.1 m/s, warm-started from the previous shape):

* two position grippers at the ends (law (11)); the rest is a straight rod
  a micrometre off straight (asap.imperfect_rest) so that it buckles when
  the ends approach;
* a clamp at nodes 0, 1 and a pose gripper at the other end (law (13)),
  moving and turning.

The sequences are asapbook.experiments.mujoco_validation.position_sequence and
pose_sequence. Both plants settle the same sequence of constrained positions.
Prints the median and mean milliseconds per settle, MuJoCo's steps per settle, the ratio
MuJoCo / ElasticRod, the largest distance between the two plants' shapes and
the largest strain of the rod's length.
The goal is a few milliseconds per warm-started settle at n = 40.

Then the warm start itself, on the benchmark's own runs: a seeded sample of
the stored MuJoCo test tasks (data/benchmark/tasks_mujoco.json), each run with
every controller under every sensing condition (asapbook.benchmark.run_one), once
with MuJoCo's rod warm-started from ASAP's response only (refresh_after=None)
and once as the benchmark runs it (MuJoCo's own equilibrium Jacobian after a
slow settle). Prints the process time and the MuJoCo steps of both, their
ratio, and how many runs changed their outcome.

Run:  python benchmarks/bench_mujoco.py [--tasks K]   (K = 8 by default, about 3 min)
"""

from __future__ import annotations

import argparse
import json
import os
import random
import time

import numpy as np

import asap
from asap.plants import MujocoRod
from asapbook import benchmark as B
from asapbook.experiments.mujoco_validation import pose_sequence, position_sequence

N, L, STEPS, DT = 40, 0.8, 300, 0.05
DATA = os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "benchmark"
)


def run(rest, rig, seq) -> None:
    mj = MujocoRod(rest, rig)
    el = asap.ElasticRod(rest, rig)
    t_mj, t_el, steps, diff, strain = [], [], [], 0.0, -np.inf
    for p in seq:
        t0 = time.perf_counter()
        q = mj.equilibrium(p)
        t_mj.append(time.perf_counter() - t0)
        steps.append(mj.steps)
        t0 = time.perf_counter()
        qe = el.equilibrium(p)
        t_el.append(time.perf_counter() - t0)
        diff = max(diff, float(np.linalg.norm(q - qe, axis=1).max()))
        strain = max(strain, el.length() / el.rest_length() - 1.0)
    a, b = 1e3 * np.array(t_mj), 1e3 * np.array(t_el)
    print(
        f"   MujocoRod   median {np.median(a):6.2f} ms, mean {a.mean():6.2f} ms per settle "
        f"({np.median(steps):.0f} median, {np.mean(steps):.1f} mean, {max(steps)} most MuJoCo steps)"
    )
    print(f"   ElasticRod  median {np.median(b):6.2f} ms, mean {b.mean():6.2f} ms per settle")
    print(
        f"   ratio MujocoRod / ElasticRod: {np.median(a) / np.median(b):.1f} (medians), "
        f"{a.mean() / b.mean():.1f} (means); largest distance between the shapes "
        f"{1e3 * diff:.3f} mm (largest length strain {strain:.1e})"
    )


def benchmark_runs(tasks, chosen, refresh_after) -> tuple[float, int, list[bool]]:
    """Process time, MuJoCo steps and outcomes of every run of the tasks, with this warm start."""
    defaults = MujocoRod.__init__.__kwdefaults__
    saved, defaults["refresh_after"] = defaults["refresh_after"], refresh_after
    steps = [0]
    settle = MujocoRod.equilibrium

    def counted(self, p):
        out = settle(self, p)
        steps[0] += self.steps
        return out

    MujocoRod.equilibrium = counted
    try:
        t0, outcomes = time.process_time(), []
        for task in tasks:
            for c in chosen:
                for cond in B.CONDITIONS:
                    outcomes.append(B.run_one(task, c, cond, params=chosen[c]).success)
        return time.process_time() - t0, steps[0], outcomes
    finally:
        defaults["refresh_after"] = saved
        MujocoRod.equilibrium = settle


def warm_start(k: int) -> None:
    tasks = [t for t in B.load_tasks(os.path.join(DATA, "tasks_mujoco.json")) if t.split == "test"]
    with open(os.path.join(DATA, "results.json")) as f:
        chosen = json.load(f)["chosen"]["mujoco"]
    sample = random.Random(11).sample(tasks, k)
    runs = k * len(chosen) * len(B.CONDITIONS)
    print(
        f"\nWarm start on {k} stored MuJoCo test tasks (seed 11), {runs} runs of 1200 steps at most:"
    )
    t_asap, s_asap, ok_asap = benchmark_runs(sample, chosen, None)
    print(
        f"   ASAP's response only:       {t_asap:7.1f} s, {s_asap:8d} MuJoCo steps, {sum(ok_asap)} succeed"
    )
    t_mj, s_mj, ok_mj = benchmark_runs(sample, chosen, 100)
    print(
        f"   MuJoCo's Jacobian when slow: {t_mj:7.1f} s, {s_mj:8d} MuJoCo steps, {sum(ok_mj)} succeed"
    )
    changed = sum(a != b for a, b in zip(ok_asap, ok_mj))
    print(
        f"   ratio: {t_asap / t_mj:.2f}x less time, {s_asap / s_mj:.2f}x fewer MuJoCo steps; "
        f"{changed} of {runs} runs changed their outcome"
    )


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--tasks", type=int, default=8, help="stored MuJoCo test tasks to time (default 8)"
    )
    k = ap.parse_args().tasks
    print(f"Cost per warm-started settle, n = {N}, L = {L} m, {STEPS} gripper motions each")
    rest = asap.imperfect_rest(asap.straight_rod(N, L), 1e-6, seed=0)
    print("\nPosition grippers at both ends (law (11)):")
    run(rest, asap.Rig.both_ends(N), position_sequence(rest, STEPS, DT))
    rest = asap.straight_rod(N, L)
    rig = asap.Rig.clamped(N)
    print("\nClamp + pose gripper (law (13)):")
    run(rest, rig, pose_sequence(rest, rig, STEPS, DT))
    warm_start(k)


if __name__ == "__main__":
    main()
