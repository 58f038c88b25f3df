"""Time the offline model: ASAPModel + servo_jacobian for long rods.

Set-up: a curved rod (an arc of 1 rad), two position grippers at the end
nodes, three servoed nodes at 1/4, 1/2 and 3/4 of its length. Prints, for
n = 10^3, 10^4, 10^5, the best-of-k wall time of building A (eq. 3) and
the servo Jacobian (eq. 9), the log-log slope of time against n, and, in
the same run, a dense formulation (dense A, dense solves of the Schur
complement) at n = 2000 against the sparse one. Also prints the error of
J against the exact answer: with two gripped nodes the equilibrium is the
similarity of the rest shape through them, J = N_s N_g^-1 with N the null
space of A.

Run:  python benchmarks/bench_jacobian.py
"""

from __future__ import annotations

import sys
import time

import numpy as np

import asap
from asap._checks import dofs


def arc(n: int, turn: float = 1.0) -> np.ndarray:
    t = np.linspace(0.0, turn, n)
    return np.c_[np.sin(t), 1.0 - np.cos(t)] / turn


def setup(n: int):
    return [0, n - 1], [n // 4, n // 2, (3 * n) // 4]


def sparse_jacobian(c, g, s):
    return asap.servo_jacobian(asap.ASAPModel(c), g, s)


def dense_jacobian(c, g, s):
    """Eq. (9) with dense linear algebra throughout (the baseline)."""
    A = asap.asap_matrix(c).toarray()
    gi, si = dofs(g), dofs(s)
    mask = np.ones(len(A), dtype=bool)
    mask[gi] = mask[si] = False
    fi = np.flatnonzero(mask)
    Aff_inv = np.linalg.inv(A[np.ix_(fi, fi)])
    Asf = A[np.ix_(si, fi)]
    Sss = A[np.ix_(si, si)] - Asf @ Aff_inv @ A[np.ix_(fi, si)]
    Ssg = A[np.ix_(si, gi)] - Asf @ Aff_inv @ A[np.ix_(fi, gi)]
    return -np.linalg.solve(Sss, Ssg)


def exact_jacobian(c, g, s):
    N = asap.null_space_basis(c)
    return N[dofs(s)] @ np.linalg.inv(N[dofs(g)])


def best_time(fn, *args, repeats: int):
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn(*args)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> int:
    print(f"numpy {np.__version__}; best of k runs; curved rod, 2 end grippers, 3 servoed nodes")
    print(f"{'n':>8} {'k':>3} {'time [s]':>10} {'max |J - J_exact|':>18}")
    sizes, times = [1_000, 10_000, 100_000], []
    for n in sizes:
        c = arc(n)
        g, s = setup(n)
        k = 5 if n < 100_000 else 3
        t, J = best_time(sparse_jacobian, c, g, s, repeats=k)
        times.append(t)
        err = np.abs(J - exact_jacobian(c, g, s)).max()
        print(f"{n:>8} {k:>3} {t:>10.4f} {err:>18.2e}")
    slope = np.polyfit(np.log(sizes), np.log(times), 1)[0]
    print(f"log-log slope of time vs n from 1e3 to 1e5: {slope:.3f}")

    n = 2000
    c = arc(n)
    g, s = setup(n)
    ts, Js = best_time(sparse_jacobian, c, g, s, repeats=5)
    td, Jd = best_time(dense_jacobian, c, g, s, repeats=2)
    Je = exact_jacobian(c, g, s)
    print(
        f"n = {n}: sparse {ts:.4f} s (err {np.abs(Js - Je).max():.1e}), "
        f"dense {td:.3f} s (err {np.abs(Jd - Je).max():.1e}), dense/sparse = {td / ts:.0f}x"
    )
    goal = times[-1] <= 1.0 and slope <= 1.1 and td / ts >= 100
    print(
        "goals (n=1e5 <= 1 s, slope <= 1.1, >= 100x faster than dense at n=2000): "
        + ("met" if goal else "NOT met")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
