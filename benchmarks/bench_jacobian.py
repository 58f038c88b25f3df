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

Memory (second part, peak traced by ``tracemalloc`` during the call): all
nodes but one gripped (n = 8000 and 10^5), every free node servoed
(n = 10^5), both against the size of the output itself; and a plain sparse A
of n = 10^5 with 1000 servoed nodes, which ``schur_servo_jacobian`` refuses
up front. Goal: the all-but-one case at n = 8000 in at most a few seconds
with memory bounded by a small multiple of O(n).

Run:  python benchmarks/bench_jacobian.py
"""

from __future__ import annotations

import sys
import time
import tracemalloc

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
    memory()
    return 0


def traced(fn, *args):
    """``(result or exception, seconds, peak bytes)`` of one call."""
    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        out = fn(*args)
    except ValueError as exc:
        out = exc
    dt = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return out, dt, peak


def memory() -> None:
    print()
    print("memory: peak traced during the call (tracemalloc), against the output's own size")
    print(f"{'case':<44} {'time [s]':>9} {'peak [MB]':>10} {'output [MB]':>12} {'bytes/node':>11}")
    results = {}
    for label, n, kind in [
        ("all nodes but one gripped", 8000, "allbutone"),
        ("all nodes but one gripped", 100_000, "allbutone"),
        ("every free node servoed", 100_000, "allservoed"),
    ]:
        c = arc(n)
        model = asap.ASAPModel(c)
        if kind == "allbutone":
            s = [n // 2]
            g = [i for i in range(n) if i != n // 2]
        else:
            g, s = [0, n - 1], list(range(1, n - 1))
        J, dt, peak = traced(asap.servo_jacobian, model, g, s)
        check = ""
        if kind == "allbutone":  # no free node: -A_ss^-1 A_sg exactly (cheap on the plain A)
            ref = asap.schur_servo_jacobian(model.A, g, s)
            check = f"  (max |J - J_plain| = {np.abs(J - ref).max():.1e})"
        else:
            check = f"  (max |J - J_exact| = {np.abs(J - exact_jacobian(c, g, s)).max():.1e})"
        results[kind, n] = (dt, peak)
        print(
            f"{label + f', n = {n}':<44} {dt:>9.3f} {peak / 1e6:>10.1f} {J.nbytes / 1e6:>12.2f} "
            f"{peak / n:>11.0f}{check}"
        )
    n = 100_000
    A = asap.asap_matrix(arc(n))
    servoed = list(np.linspace(1, n - 2, 1000).astype(int))
    out, dt, peak = traced(asap.schur_servo_jacobian, A, [0, n - 1], servoed)
    refused = isinstance(out, ValueError)
    print(
        f"{'plain sparse A, n = 1e5, 1000 servoed':<44} {dt:>9.3f} {peak / 1e6:>10.1f} "
        f"{'-':>12} {peak / n:>11.0f}  ({'refused: ' + str(out)[:60] + '...' if refused else 'computed'})"
    )
    dt, peak = results["allbutone", 8000]
    print(
        f"goal (all but one gripped, n = 8000: a few seconds, memory O(n)): "
        f"{'met' if dt <= 5.0 and peak <= 2000 * 8000 else 'NOT met'} "
        f"({dt:.3f} s, {peak / 1e6:.1f} MB; it was 53-102 s and 4.1 GB)"
    )


if __name__ == "__main__":
    sys.exit(main())
