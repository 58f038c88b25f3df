"""Per-step cost of the controller: offline ASAP against an online ARAP Jacobian.

Set-ups (a curved rod, an arc of 1 rad and length 1 m, two servoed nodes at
1/3 and 2/3 of its length):

* law (11): position grippers at the two end nodes;
* law (13): a pose gripper holding the last two nodes, the first two anchored.

For each, one control step is timed at a deformed shape (an ARAP equilibrium
with the grippers moved):

* ASAP: ``velocity(q_s, q_sd[, poses])`` with the constant J_sg of eq. (9),
  computed once before the loop (law (11): one small matrix-vector product
  with the constant -k J_sg^+; law (13): J_sp^+ e with J_sp = J_sg J_gp(beta)
  from one constant 4 x m matrix and a few scalars, see
  :class:`asap.control.OfflineStep`);
* online ARAP (``asap.make_controller("arap", ...)``, :class:`asap.OnlineARAP`):
  ``observe(shape)`` (the Schur complement of the ARAP Hessian at the sensed
  shape, banded Cholesky, O(n)) then ``velocity(...)``.

Each is timed with ``timeit`` (best of several repeats of many calls) at
n = 50, 200 and 1000, and the ratio online / ASAP is printed. Two more columns: "general",
the same controller with the lean path off (every input checked, J^+ e by an
SVD: what non-array inputs cost), and "floor", the lean path's arithmetic
with no input checks at all (a handful of NumPy calls: the least a
NumPy implementation of the law can cost).

Run:  python benchmarks/bench_controllers.py
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import timeit

import numpy as np

import asap

REPEATS = 7


def arc(n: int, turn: float = 1.0) -> np.ndarray:
    t = np.linspace(0.0, turn, n)
    return np.c_[np.sin(t), 1.0 - np.cos(t)] / turn


def setups(n: int):
    servoed = [n // 3, (2 * n) // 3]
    return {
        11: dict(servoed=servoed, gripped=[0, n - 1]),
        13: dict(servoed=servoed, grippers=[(n - 2, n - 1)], anchored=[0, 1]),
    }


def deformed(rest: np.ndarray, law: int, kw: dict):
    """An ARAP equilibrium with the grippers moved a few centimetres (and turned)."""
    n = len(rest)
    if law == 11:
        plant = asap.ARAPRod(rest, kw["gripped"])
        q = plant.equilibrium(rest[kw["gripped"]] + [[0.02, 0.03], [-0.05, 0.04]])
        return q, None
    i, j = kw["grippers"][0]
    pose = asap.gripper_pose(rest[i], rest[j]) + np.array([-0.04, 0.05, 0.3])
    grip = float(np.hypot(*(rest[j] - rest[i])))
    plant = asap.ARAPRod(rest, [i, j, 0, 1])
    q = plant.equilibrium(np.vstack([asap.gripped_nodes_from_pose(pose, grip), rest[[0, 1]]]))
    assert n == len(q)
    return q, pose[None]


def best_us(fn) -> tuple[float, int]:
    """Best time per call (µs) over REPEATS repeats of ``number`` calls (number chosen so
    that one repeat lasts at least 0.2 s)."""
    timer = timeit.Timer(fn)
    number, _ = timer.autorange()
    number = max(number, 10)
    best = min(timer.repeat(repeat=REPEATS, number=number)) / number
    return 1e6 * best, number


def measure(n: int, law: int):
    rest = arc(n)
    kw = setups(n)[law]
    q, poses = deformed(rest, law, kw)
    q_s = q[kw["servoed"]].copy()
    q_sd = q_s + 0.01  # any target: the cost does not depend on it
    servoed = kw["servoed"]
    rig = asap.Rig(**{k: v for k, v in kw.items() if k != "servoed"})
    asap_ctrl = asap.ShapeController(rest, servoed, rig)
    online = asap.make_controller("arap", rest, servoed, rig)
    v_a = asap_ctrl.velocity(q_s, q_sd, poses)  # warm up (law 11 caches -k J^+ on first call)
    online.observe(q)
    v_o = online.velocity(q_s, q_sd, poses)
    assert v_a.shape == v_o.shape and np.all(np.isfinite(v_a)) and np.all(np.isfinite(v_o))

    def asap_step():
        asap_ctrl.velocity(q_s, q_sd, poses)

    def online_step():
        online.observe(q)
        online.velocity(q_s, q_sd, poses)

    # the same controller with its lean path switched off: every input checked, J^+ e by SVD
    general = asap.ShapeController(rest, servoed, rig)
    general._step = None

    def general_step():
        general.velocity(q_s, q_sd, poses)

    # the floor: the lean path's arithmetic alone, with no input checks at all
    e = (q_s - q_sd).ravel()
    lean = asap_ctrl._step
    if law == 11:
        K3 = lean.F

        def floor_step():
            K3.dot((q_s - q_sd).ravel())

    else:
        F, pa0, pa1, pb0, pb1 = lean.F, lean.pa0, lean.pa1, lean.pb0, lean.pb1
        aa, ab2, bb = lean.aa, lean.ab2, lean.bb
        sin, cos = math.sin, math.cos

        def floor_step():
            f0, f1, fa, fb = F.dot((q_s - q_sd).ravel()).tolist()
            beta = poses.item(2)
            sn, cs = sin(beta), cos(beta)
            w = (sn * fa - cs * fb) / (sn * sn * aa - sn * cs * ab2 + cs * cs * bb)
            return np.array(((f0 - (sn * pa0 - cs * pb0) * w, f1 - (sn * pa1 - cs * pb1) * w, w),))

        assert np.allclose(floor_step(), v_a)
    assert np.allclose(general.velocity(q_s, q_sd, poses), v_a, rtol=1e-9, atol=1e-12)
    assert np.allclose(
        -(asap_ctrl.gain @ np.linalg.pinv(asap_ctrl.jacobian(poses)) @ e), v_a.ravel()
    )

    t_a, n_a = best_us(asap_step)
    t_g, _ = best_us(general_step)
    t_f, _ = best_us(floor_step)
    t_o, n_o = best_us(online_step)
    return t_a, n_a, t_g, t_f, t_o, n_o


def main() -> int:
    load = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    print(f"numpy {np.__version__}, python {sys.version.split()[0]}, {os.cpu_count()} cores")
    print(f"uptime: {load}")
    print(f"per-step controller cost, best of {REPEATS} repeats; 2 servoed points")
    print(
        "ASAP = ShapeController.velocity; general = the same with its lean path off (checks + SVD);"
    )
    print("floor = the lean path's arithmetic alone, no input checks")
    print(
        f"{'n':>5} {'law':>4} {'ASAP [us]':>10} {'(calls)':>8} {'general [us]':>13} {'floor [us]':>11} "
        f"{'online ARAP [us]':>17} {'(calls)':>8} {'online/ASAP':>12} {'online/floor':>13}"
    )
    for n in (50, 200, 1000):
        for law in (11, 13):
            t_a, n_a, t_g, t_f, t_o, n_o = measure(n, law)
            print(
                f"{n:>5} {law:>4} {t_a:>10.1f} {n_a:>8} {t_g:>13.1f} {t_f:>11.1f} {t_o:>17.1f} {n_o:>8} "
                f"{t_o / t_a:>12.0f} {t_o / t_f:>13.0f}"
            )
    print(f"uptime: {subprocess.run(['uptime'], capture_output=True, text=True).stdout.strip()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
