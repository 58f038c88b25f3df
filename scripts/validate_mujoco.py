"""Validate MuJoCo's rod (asap.plants.MujocoRod) and print the numbers.

The checks are those of asapbook.experiments.mujoco_validation, at its default
sizes (a rod of L = 0.8 m, n = 40 nodes, EI = 1 N m^2, EA = 1e4 N):

1. equilibria against asap.ElasticRod at the same EI and EA, same rest, same
   grippers: two position grippers at the ends (law (11); the rest is
   asap.imperfect_rest of the straight rod, so neither plant sits on the
   pitchfork of a rod pushed end to end) and a clamp with a pose gripper
   (law (13)), each moved in 10 increments along several motions;
2. a curved rest (asap.arc_rod, total turning 1 and 3 rad) held at its rest
   positions, and moved rigidly (rotated and translated) by two pose
   grippers: how far it moves from the (moved) rest;
3. a pure end moment: both end edges held by pose grippers placed on the
   regular polygon of side l turning by Phi (the discrete circular arc of
   curvature Phi / length); with no end force the equilibrium is that arc;
4. settling precision: distance to MuJoCo's own static equilibrium (settled
   to tol = 1e-11 m) and to ElasticRod's Newton solution, against tol;
5. an unstable simulation (EI = 1e30) becomes asap.PlantError;
6. the wall time per warm-started settle of a control-like sequence.

Run:  python scripts/validate_mujoco.py
"""

from __future__ import annotations

import time

from asapbook.experiments import mujoco_validation as mv


def main() -> None:
    start = time.perf_counter()
    print(f"MuJoCo's rod: n = {mv.N}, L = {mv.L} m, EI = {mv.EI} N m^2, EA = {mv.EA:g} N")
    print("\n1. Equilibria against asap.ElasticRod (same EI, EA, rest, grippers)")
    names = {"position": "position grippers, law (11)", "pose": "clamp + pose gripper, law (13)"}
    for key, a in mv.against_elastic().items():
        print(
            f"   {names[key]:32s} largest distance {1e3 * a.largest:.4f} mm, median "
            f"{1e3 * a.median:.4f} mm over {a.equilibria} equilibria (mean {a.mean_steps:.1f} steps)"
        )

    print("\n2. Curved rest shapes stay stress free")
    for c in mv.curved_rest():
        print(
            f"   arc turning {c.turning} rad: held at rest, largest move {c.held:.2e} m; "
            f"moved rigidly by pose grippers, largest deviation {c.moved:.2e} m"
        )

    print("\n3. A pure end moment gives a circular arc (polygon of side l, curvature Phi / L)")
    for e in mv.end_moment():
        print(
            f"   Phi = {e.phi} rad: MuJoCo's largest distance to the arc {e.mujoco:.2e} m "
            f"(ElasticRod {e.elastic:.2e} m)"
        )

    print("\n4. Settling precision against tol (law (13) motions, last equilibrium of each)")
    print("   tol [m]   to MuJoCo's equilibrium [m]   to ElasticRod [m]   mean steps")
    for p in mv.settling_precision():
        print(
            f"   {p.tol:7.0e}   {p.to_mujoco:27.2e}   {p.to_elastic:17.2e}   {p.mean_steps:10.1f}"
        )

    print("\n5. MuJoCo's silent reset on instability becomes an error")
    u = mv.unstable_raises()
    if u.raised:
        print(f"   EI = {mv.UNSTABLE_EI:g}: asap.PlantError: {u.message}")
    else:
        print(f"   EI = {mv.UNSTABLE_EI:g}: no error (unexpected)")
    for w in u.warnings:
        print(f"   MuJoCo's warning: {w}")

    print(f"\n6. Cost per warm-started settle ({mv.SETTLE_STEPS} control-like steps each)")
    for key, c in mv.settle_cost().items():
        print(
            f"   {names[key]:32s} median {c.median_ms:5.2f} ms, mean {c.mean_ms:5.2f} ms "
            f"({c.mean_steps:.1f} mean, {c.max_steps} most steps); "
            f"ElasticRod median {c.elastic_median_ms:5.2f} ms"
        )

    print(f"\nTotal time {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
