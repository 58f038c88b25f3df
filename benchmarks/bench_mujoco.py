"""Cost per settle of MuJoCo's rod (asap.plants.MujocoRod) against asap.ElasticRod, same run.

Set-up: a rod of L = 0.8 m, n = 40 nodes, EI = 1 N m^2, EA = 1e4 N, held in
two ways, each following a control-loop-like sequence of 300 gripper motions
(dt = 0.05 s, speeds about 0.1 m/s, warm-started from the previous shape):

* two position grippers at the ends (law (11)); the rest is a straight rod
  a micrometre off straight (asap.imperfect_rest) so that it buckles when
  the ends approach;
* a clamp at nodes 0, 1 and a pose gripper at the other end (law (13)),
  moving and turning.

The sequences are asap.experiments.mujoco_validation.position_sequence and
pose_sequence. Both plants settle the same sequence of constrained positions.
Prints the median and mean milliseconds per settle, MuJoCo's steps per settle, the ratio
MuJoCo / ElasticRod, the largest distance between the two plants' shapes and
the largest strain of the rod's length.
The goal is a few milliseconds per warm-started settle at n = 40.

Run:  python benchmarks/bench_mujoco.py
"""

from __future__ import annotations

import time

import numpy as np

import asap
from asap.experiments.mujoco_validation import pose_sequence, position_sequence
from asap.plants import MujocoRod

N, L, STEPS, DT = 40, 0.8, 300, 0.05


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


def main() -> None:
    print(f"Cost per warm-started settle, n = {N}, L = {L} m, {STEPS} gripper motions each")
    rest = asap.imperfect_rest(asap.straight_rod(N, L), 1e-6, seed=0)
    print("\nPosition grippers at both ends (law (11)):")
    run(rest, asap.Rig.both_ends(N), position_sequence(rest, STEPS, DT))
    rest = asap.straight_rod(N, L)
    rig = asap.Rig.clamped(N)
    print("\nClamp + pose gripper (law (13)):")
    run(rest, rig, pose_sequence(rest, rig, STEPS, DT))


if __name__ == "__main__":
    main()
