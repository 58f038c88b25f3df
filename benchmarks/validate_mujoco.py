"""Validate MuJoCo's rod (asap.plants.MujocoRod) and print the numbers.

A rod of L = 0.8 m, n = 40 nodes, EI = 1 N m^2, EA = 1e4 N:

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
5. an unstable simulation (EI = 1e30) becomes asap.PlantError.

Run:  python benchmarks/validate_mujoco.py
"""

from __future__ import annotations

import os
import tempfile

import numpy as np

import asap
from asap.plants import MujocoRod

N, L, EI, EA = 40, 0.8, 1.0, 1e4


def rigid(q: np.ndarray, angle: float, shift) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return q @ np.array([[c, -s], [s, c]]).T + np.asarray(shift, dtype=float)


def position_motions():
    """(rest, rig, list of constrained positions) for law (11): end grippers moved in 10 steps."""
    rest = asap.imperfect_rest(asap.straight_rod(N, L), 1e-6, seed=3)
    rig = asap.Rig.both_ends(N)
    ends = rest[[0, -1]]
    out = []
    for end in ([[0.0, 0.1], [0.65, -0.1]], [[0.1, 0.05], [0.7, 0.1]], [[0.0, 0.0], [0.6, 0.3]]):
        goal = np.array(end)
        out.append((rest, rig, [ends + s * (goal - ends) for s in np.linspace(0.1, 1.0, 10)]))
    return out


def pose_motions():
    """(rest, rig, list of constrained positions) for law (13): a clamp and a pose gripper."""
    rest = asap.straight_rod(N, L)
    rig = asap.Rig.clamped(N)
    st0 = rig.state(rest)
    out = []
    for d in ([0.0, 0.1, 0.3], [-0.1, 0.2, 1.0], [-0.3, 0.3, 2.0], [0.0, -0.2, -1.0]):
        seq = [rig.positions(st0 + s * np.array(d), rest) for s in np.linspace(0.1, 1.0, 10)]
        out.append((rest, rig, seq))
    return out


def against_elastic(cases) -> tuple[float, float]:
    """Largest node distance to ElasticRod over every equilibrium of the cases, and mean steps."""
    worst, steps = 0.0, []
    for rest, rig, seq in cases:
        mj = MujocoRod(rest, rig, EI=EI, EA=EA)
        el = asap.ElasticRod(rest, rig, EI=EI, EA=EA)
        for p in seq:
            q = mj.equilibrium(p)
            steps.append(mj.steps)
            worst = max(worst, float(np.linalg.norm(q - el.equilibrium(p), axis=1).max()))
    return worst, float(np.mean(steps))


def polygon_arc(phi: float) -> np.ndarray:
    """Nodes of the regular polygon of N - 1 sides of length L / (N - 1), turning phi in all."""
    l = L / (N - 1)
    turn = phi / (N - 2)
    ang = turn * np.arange(N - 1)
    return np.vstack([[0.0, 0.0], np.cumsum(l * np.c_[np.cos(ang), np.sin(ang)], axis=0)])


def main() -> None:
    print(f"MuJoCo's rod: n = {N}, L = {L} m, EI = {EI} N m^2, EA = {EA:g} N")
    print("\n1. Equilibria against asap.ElasticRod (same EI, EA, rest, grippers)")
    for name, cases in (
        ("position grippers, law (11)", position_motions()),
        ("clamp + pose gripper, law (13)", pose_motions()),
    ):
        worst, steps = against_elastic(cases)
        print(f"   {name:32s} largest distance {1e3 * worst:.4f} mm (mean {steps:.1f} steps)")

    print("\n2. Curved rest shapes stay stress free")
    for turning in (1.0, 3.0):
        rest = asap.arc_rod(N, L, turning)
        rod = MujocoRod(rest, asap.Rig.both_ends(N), EI=EI, EA=EA)
        q = rod.equilibrium(rest[[0, -1]])
        held = float(np.abs(q - rest).max())
        rig = asap.Rig.pose_ends(N)
        rod = MujocoRod(rest, rig, EI=EI, EA=EA)
        worst = 0.0
        for angle, shift in ((0.3, (0.1, -0.05)), (1.5, (-0.2, 0.3)), (-2.5, (0.0, 0.4))):
            moved = rigid(rest, angle, shift)
            rod.reset()
            qm = rod.equilibrium(moved[list(rig.constrained)])
            worst = max(worst, float(np.linalg.norm(qm - moved, axis=1).max()))
        print(
            f"   arc turning {turning} rad: held at rest, largest move {held:.2e} m; "
            f"moved rigidly by pose grippers, largest deviation {worst:.2e} m"
        )

    print("\n3. A pure end moment gives a circular arc (polygon of side l, curvature Phi / L)")
    straight = asap.straight_rod(N, L)
    rig = asap.Rig.pose_ends(N)
    for phi in (1.0, 2.0, 4.0):
        arc = polygon_arc(phi)
        rod = MujocoRod(straight, rig, EI=EI, EA=EA)
        el = asap.ElasticRod(straight, rig, EI=EI, EA=EA)
        seq = [
            rig.positions(rig.state(polygon_arc(s * phi)), straight)
            for s in np.linspace(0.1, 1, 10)
        ]
        for p in seq:
            q = rod.equilibrium(p)
            qe = el.equilibrium(p)
        dev = float(np.linalg.norm(q - arc, axis=1).max())
        dev_e = float(np.linalg.norm(qe - arc, axis=1).max())
        print(
            f"   Phi = {phi} rad: MuJoCo's largest distance to the arc {dev:.2e} m "
            f"(ElasticRod {dev_e:.2e} m)"
        )

    print("\n4. Settling precision against tol (law (13) motions, last equilibrium of each)")
    cases = pose_motions()
    refs, elastic = [], []
    for rest, rig, seq in cases:
        tight = MujocoRod(rest, rig, EI=EI, EA=EA, tol=1e-11, max_steps=100000)
        el = asap.ElasticRod(rest, rig, EI=EI, EA=EA)
        for p in seq:
            ref = tight.equilibrium(p)
            qe = el.equilibrium(p)
        refs.append(ref)
        elastic.append(qe)
    print("   tol [m]   to MuJoCo's equilibrium [m]   to ElasticRod [m]   mean steps")
    for tol in (1e-4, 1e-5, 1e-6, 1e-7, 1e-8):
        own, other, steps = 0.0, 0.0, []
        for (rest, rig, seq), ref, qe in zip(cases, refs, elastic):
            rod = MujocoRod(rest, rig, EI=EI, EA=EA, tol=tol, max_steps=100000)
            for p in seq:
                q = rod.equilibrium(p)
                steps.append(rod.steps)
            own = max(own, float(np.linalg.norm(q - ref, axis=1).max()))
            other = max(other, float(np.linalg.norm(q - qe, axis=1).max()))
        print(f"   {tol:7.0e}   {own:27.2e}   {other:17.2e}   {np.mean(steps):10.1f}")

    print("\n5. MuJoCo's silent reset on instability becomes an error")
    rest = asap.straight_rod(20, L)
    rig = asap.Rig.clamped(20)
    rod = MujocoRod(rest, rig, EI=1e30, EA=EA)
    here = os.getcwd()
    with tempfile.TemporaryDirectory() as tmp:
        os.chdir(tmp)  # MuJoCo appends its warning to MUJOCO_LOG.TXT in the working directory
        try:
            rod.equilibrium(rig.positions(rig.state(rest) + [0.05, 0.1, 0.5], rest))
        except asap.PlantError as exc:
            print(f"   EI = 1e30: asap.PlantError: {exc}")
        else:
            print("   EI = 1e30: no error (unexpected)")
        finally:
            os.chdir(here)


if __name__ == "__main__":
    main()
