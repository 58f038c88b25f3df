"""Time the simulated ARAP rod: Newton (asap.ARAPRod) against a local-global solver.

Set-up (the paper's simulation, Sect. V-A): a straight rod of L = 1 m with
n = 60 nodes, two position grippers at the end nodes. The grippers follow a
control-loop-like sequence of 300 steps at dt = 0.05 s with speeds of about
0.1 m/s: the ends first approach each other (the rod bends), then wander.

At every step the quasi-static shape is computed twice from the same
previous shape (warm start), to the same tolerance: the largest free
coordinate of the ARAP energy gradient at most ``ARAPRod.tol``.

* Newton: ``ARAPRod.equilibrium`` (closed-form rotations eliminated from the
  energy, banded Cholesky of the Hessian, line search).
* Local-global (Sorkine and Alexa's "as-rigid-as-possible" iteration): the
  local step fits each triad's rotation in closed form (the angle of the
  cross-covariance, ``atan2``); the global step solves the constant
  Laplacian system ``L_ff q_f = rhs`` with a banded Cholesky factor computed
  once. It starts from the previous shape with the gripped nodes moved.
  It needs about 10^4 iterations per step at this tolerance (its
  convergence rate degrades like the bending stiffness, ~1/n^2), so it is
  timed on every tenth step only.

Prints per-step median and mean times, iteration counts, their ratio, the
largest difference between the two solutions, and whether the goal of at
most 1 ms per warm-started equilibrium at n = 60 is met.

Scaling (second part): the same control-like gripper path (its first
``--steps`` steps) on straight rods of n = 10^3 ... 3 x 10^4 nodes, and a closed
ring (circumference 1 m, three grippers moving at about 0.1 m/s) of
n = 10^3 and 4 x 10^3 nodes. Per size: median and largest time per
warm-started solve, Newton iterations (median, largest), how many solves
converged, and the peak memory of one solve (``tracemalloc``, a separate
pass over a few steps) in total and per node. Goals: ARAPRod n = 10^4 and
the ring n = 4000 within 0.2 s and 0.5 s a solve (median and largest), and
memory per node about constant.

Run:  python benchmarks/bench_plant.py [--steps K] [--skip-n60]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import tracemalloc

import numpy as np
import scipy
import scipy.linalg as la
import scipy.sparse as sp

import asap

N, LENGTH, DT, STEPS, REPEATS = 60, 1.0, 0.05, 300, 3
#: local-global needs ~10^4 iterations per step: it is timed on every LG_EVERY-th step only, once
LG_EVERY = 10
GOAL_MS = 1.0


def gripper_path(c: np.ndarray) -> np.ndarray:
    """Positions of the two end grippers at steps 0..STEPS, ``(STEPS + 1, 2, 2)``."""
    t = DT * np.arange(STEPS)
    approach = np.where(t < 5.0, 0.04, 0.0)  # 0.4 m of compression in the first 5 s
    vl = np.stack([approach + 0.03 * np.sin(0.7 * t), 0.08 * np.cos(0.5 * t)], axis=1)
    vr = np.stack([-approach - 0.03 * np.sin(0.9 * t), 0.08 * np.sin(0.6 * t + 0.3)], axis=1)
    v = np.stack([vl, vr], axis=1)  # (STEPS, 2, 2), speeds up to ~0.1 m/s
    return c[[0, len(c) - 1]][None] + np.concatenate(
        [np.zeros((1, 2, 2)), DT * np.cumsum(v, axis=0)]
    )


class LocalGlobal:
    """ARAP by alternating per-triad rotation fits and one prefactored linear solve."""

    def __init__(self, rest: np.ndarray, constrained, max_iter: int = 200_000) -> None:
        self.c = np.asarray(rest, dtype=float)
        n = len(self.c)
        tri = asap.triads(n)
        self.tri = tri
        cb = self.c[tri] - self.c[tri].mean(
            axis=1, keepdims=True
        )  # (m, 3, 2) rest triads about their centroid
        self.cx, self.cy = cb[..., 0], cb[..., 1]
        self.constrained = np.asarray(constrained)
        mask = np.ones(n, dtype=bool)
        mask[self.constrained] = False
        self.free = np.flatnonzero(mask)
        m = len(tri)
        # scatter: node i collects the entries of every triad it belongs to
        self.S = sp.csr_matrix((np.ones(3 * m), (tri.ravel(), np.arange(3 * m))), shape=(n, 3 * m))
        # scalar Laplacian: sum over triads of the 3x3 centring projector I - 11^T/3 (same for x and y)
        P = np.eye(3) - 1.0 / 3.0
        rows = np.repeat(tri, 3, axis=1).ravel()
        cols = np.tile(tri, (1, 3)).ravel()
        L = sp.csr_matrix((np.tile(P.ravel(), m), (rows, cols)), shape=(n, n))
        self.L = L
        self.L_fc = L[self.free][:, self.constrained].toarray()
        Lff = L[self.free][:, self.free].toarray()
        u = 2  # bandwidth of a chain of triads
        ab = np.zeros((u + 1, len(self.free)))
        for d in range(u + 1):
            ab[u - d, d:] = np.diagonal(Lff, d)
        t0 = time.perf_counter()
        self.cf = la.cholesky_banded(ab, lower=False)
        self.factor_time = time.perf_counter() - t0
        self.max_iter = max_iter
        self.iterations = 0

    def _rotated_rest(self, q: np.ndarray) -> np.ndarray:
        """Local step: the optimal rotation R_k of each triad (angle of its cross-covariance);
        returns R_k (c_i - c_k) stacked as (3 m, 2)."""
        p = q[self.tri]
        qx = p[..., 0] - p[..., 0].mean(axis=1, keepdims=True)
        qy = p[..., 1] - p[..., 1].mean(axis=1, keepdims=True)
        cx, cy = self.cx, self.cy
        a = (cx * qx + cy * qy).sum(axis=1)
        b = (cx * qy - cy * qx).sum(axis=1)
        phi = np.arctan2(b, a)
        cs, sn = np.cos(phi)[:, None], np.sin(phi)[:, None]
        return np.stack([(cs * cx - sn * cy).ravel(), (sn * cx + cs * cy).ravel()], axis=1)

    def gradient(self, q: np.ndarray) -> np.ndarray:
        """ARAP energy gradient ``L q - sum_k scatter(R_k (c_i - c_k))``, (n, 2)."""
        return self.L @ q - self.S @ self._rotated_rest(q)

    def solve(self, q0: np.ndarray, positions: np.ndarray, tol: float) -> np.ndarray:
        q = np.array(q0, dtype=float)
        q[self.constrained] = positions
        fixed = self.L_fc @ q[self.constrained]
        f = self.free
        for it in range(self.max_iter + 1):
            r = self.S @ self._rotated_rest(q)
            if np.abs((self.L @ q - r)[f]).max() <= tol:  # the gradient at q
                break
            if it == self.max_iter:
                raise RuntimeError("local-global did not converge")
            # global step: L_ff q_f = sum_k scatter(R_k (c_i - c_k))_f - L_fc q_c
            q[f] = la.cho_solve_banded((self.cf, False), r[f] - fixed, check_finite=False)
        self.iterations = it
        return q


def mirrored(q: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``q`` reflected across the line through ``a`` and ``b``."""
    u = (b - a) / np.linalg.norm(b - a)
    d = q - a
    return a + 2 * np.outer(d @ u, u) - d


def run_newton(c, path):
    rod = asap.ARAPRod(c, [0, len(c) - 1])
    prev, times, iters, shapes = [], [], [], []
    for p in path[1:]:
        prev.append(rod.shape.copy())
        t0 = time.perf_counter()
        q = rod.equilibrium(p)
        times.append(time.perf_counter() - t0)
        iters.append(rod.iterations)
        assert rod.converged
        shapes.append(q)
    return rod.tol, np.array(times), np.array(iters), np.array(shapes), np.array(prev)


def run_local_global(c, path, prev, tol, steps):
    lg = LocalGlobal(c, [0, len(c) - 1])
    times, iters, shapes = [], [], []
    for k in steps:
        t0 = time.perf_counter()
        q = lg.solve(prev[k], path[k + 1], tol)
        times.append(time.perf_counter() - t0)
        iters.append(lg.iterations)
        shapes.append(q)
    return np.array(times), np.array(iters), np.array(shapes), lg.factor_time


def make_plant(rest, constrained, closed=False):
    """An ARAPRod that reports, rather than raises, an unconverged solve."""
    try:
        return asap.ARAPRod(rest, constrained, closed=closed, strict=False)
    except TypeError:  # a version of the package without the strict option
        return asap.ARAPRod(rest, constrained, closed=closed)


def ring_path(c: np.ndarray, held, steps: int) -> np.ndarray:
    """Positions of three ring grippers for ``steps`` control-like steps, ``(steps + 1, 3, 2)``."""
    t = DT * np.arange(steps)
    v = 0.08 * np.stack(
        [
            np.stack([np.cos(0.5 * t), np.sin(0.7 * t)], axis=1),
            np.stack([-np.sin(0.6 * t + 1), 0.5 * np.cos(0.4 * t)], axis=1),
            np.stack([0.3 * np.sin(0.9 * t), -np.cos(0.5 * t + 2)], axis=1),
        ],
        axis=1,
    )
    return c[held][None] + np.concatenate([np.zeros((1, 3, 2)), DT * np.cumsum(v, axis=0)])


def scaling_case(kind: str, n: int, steps: int):
    """Times, iterations, convergence and peak memory of warm-started solves."""
    if kind == "open":
        c = asap.straight_rod(n, LENGTH)
        held, closed = [0, n - 1], False
        path = gripper_path(c)[: steps + 1]
    else:
        phi = 2 * np.pi * np.arange(n) / n
        c = (LENGTH / (2 * np.pi)) * np.c_[np.cos(phi), np.sin(phi)]
        held, closed = [0, n // 3, (2 * n) // 3], True
        path = ring_path(c, held, steps)
    rod = make_plant(c, held, closed)
    times, iters, ok = [], [], []
    for p in path[1:]:
        prev, best = rod.shape.copy(), np.inf
        for r in range(REPEATS):  # the same solve from the same previous shape: best of REPEATS
            if r:
                rod.shape = prev
            t0 = time.perf_counter()
            rod.equilibrium(p)
            best = min(best, time.perf_counter() - t0)
        times.append(best)
        iters.append(rod.iterations)
        ok.append(bool(rod.converged))
    # peak memory of a solve: a second pass over the last few steps, from the shapes reached
    rod2 = make_plant(c, held, closed)
    peaks = []
    for k, p in enumerate(path[1:]):
        if k >= steps - 3:
            tracemalloc.start()
            rod2.equilibrium(p)
            peaks.append(tracemalloc.get_traced_memory()[1])
            tracemalloc.stop()
        else:
            rod2.equilibrium(p)
    return np.array(times), np.array(iters), np.array(ok), max(peaks)


def scaling(steps: int) -> None:
    print()
    print(
        f"scaling: warm-started control-like steps ({steps} per size, dt = {DT} s, ~0.1 m/s; "
        f"each step's time the best of {REPEATS} solves from the same previous shape); "
        "straight rods with two end grippers (the path above), rings (1 m) with three"
    )
    print(
        f"{'case':<14} {'median [s]':>11} {'max [s]':>9} {'iter med':>9} {'iter max':>9} "
        f"{'converged':>10} {'peak [MB]':>10} {'bytes/node':>11}"
    )
    rows = {}
    for kind, n in [("open", 60), ("open", 1000), ("open", 3000), ("open", 10000),
                    ("open", 30000), ("ring", 1000), ("ring", 4000)]:  # fmt: skip
        t, it, ok, peak = scaling_case(kind, n, steps)
        rows[kind, n] = (t, it, ok, peak)
        print(
            f"{kind + ' n=' + str(n):<14} {np.median(t):>11.4f} {t.max():>9.4f} "
            f"{np.median(it):>9.0f} {it.max():>9d} {f'{ok.sum()}/{ok.size}':>10} "
            f"{peak / 1e6:>10.2f} {peak / n:>11.0f}"
        )
    t_open, t_ring = rows["open", 10000][0], rows["ring", 4000][0]
    met = t_open.max() <= 0.2 and t_ring.max() <= 0.5
    print(
        "goals (ARAPRod n = 1e4 <= 0.2 s and ring n = 4000 <= 0.5 s per solve, largest "
        f"of {steps}): {'met' if met else 'NOT met'} (n = 1e4: median {np.median(t_open):.3f} s, "
        f"max {t_open.max():.3f} s; ring: median {np.median(t_ring):.3f} s, max {t_ring.max():.3f} s)"
    )
    per = [rows["open", n][3] / n for n in (1000, 3000, 10000, 30000)]
    print(
        "memory per node (open rods, n = 1e3 .. 3e4): "
        + ", ".join(f"{b:.0f}" for b in per)
        + f" bytes; ratio largest / smallest {max(per) / min(per):.2f} (1 = linear in n)"
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=40, help="steps per size in the scaling part")
    ap.add_argument("--skip-n60", action="store_true", help="only the scaling part")
    args = ap.parse_args(argv)
    if args.steps < 4:
        ap.error("--steps must be at least 4")
    cores = os.cpu_count()
    load = os.getloadavg()
    print(
        f"numpy {np.__version__}, scipy {scipy.__version__}, python {sys.version.split()[0]}; {cores} cores"
    )
    print(f"load average (1, 5, 15 min) at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    if args.skip_n60:
        scaling(args.steps)
        load = os.getloadavg()
        print(f"load average (1, 5, 15 min) at end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
        return 0
    c = asap.straight_rod(N, LENGTH)
    path = gripper_path(c)
    gap = np.linalg.norm(path[:, 1] - path[:, 0], axis=1)
    speed = np.linalg.norm(np.diff(path, axis=0), axis=2).max() / DT
    print(
        f"n = {N}, L = {LENGTH} m, two end grippers, {STEPS} steps of dt = {DT} s, "
        f"gripper speed <= {speed:.3f} m/s, end distance {gap.min():.3f}..{gap.max():.3f} m"
    )

    # Newton, several repeats; the per-step time is the best of the repeats
    nt = []
    for _ in range(REPEATS):
        tol, t, n_it, q_newton, prev = run_newton(c, path)
        nt.append(t)
    t_newton = np.min(nt, axis=0)
    fd = slice(1, N - 1)
    g_max = max(np.abs(asap.arap_gradient(q, c)[fd]).max() for q in q_newton)
    assert g_max <= tol

    sub = np.arange(0, STEPS, LG_EVERY)
    t_lg, lg_it, q_lg, factor_time = run_local_global(c, path, prev, tol, sub)
    g_lg = max(np.abs(asap.arap_gradient(q, c)[fd]).max() for q in q_lg)
    # local-global stops on its own gradient; asap.arap_gradient sums in another order (round-off)
    assert g_lg <= 1.05 * tol

    # A straight rod held at two points is symmetric about the line through them: when it is
    # first compressed (step 0) it meets a pitchfork, and either solver may take either of the
    # two mirror-image buckles (equal energy). Compare each solution with Newton's or its mirror.
    same = np.abs(q_newton[sub] - q_lg).max(axis=(1, 2))
    mirror = np.array(
        [
            np.abs(mirrored(q_newton[k], path[k + 1, 0], path[k + 1, 1]) - q).max()
            for k, q in zip(sub, q_lg)
        ]
    )
    flipped = mirror < same
    diff = np.minimum(same, mirror).max()
    dE = max(
        abs(asap.arap_energy(q_newton[k], c) - asap.arap_energy(q, c)) for k, q in zip(sub, q_lg)
    )
    lengths = np.array([asap.rod_length(q) for q in q_newton])
    print(f"tolerance: max |free-coordinate gradient| <= ARAPRod.tol = {tol:.3e}")
    print(
        f"rod length during the run: {lengths.min():.4f}..{lengths.max():.4f} m (rest {LENGTH} m)"
    )
    print(
        f"Newton: all {STEPS} steps, best of {REPEATS} runs per step; local-global: "
        f"{sub.size} steps (every {LG_EVERY}th), one run, from the same previous shapes"
    )
    print()
    print(
        f"{'solver':<28} {'median [ms]':>12} {'mean [ms]':>10} {'max [ms]':>9} "
        f"{'iter median':>12} {'iter mean':>10} {'iter max':>9}"
    )
    rows = (
        ("Newton (ARAPRod), all", t_newton, n_it),
        ("Newton (ARAPRod), subset", t_newton[sub], n_it[sub]),
        ("local-global, subset", t_lg, lg_it),
    )
    for name, t, it in rows:
        print(
            f"{name:<28} {1e3 * np.median(t):>12.3f} {1e3 * t.mean():>10.3f} {1e3 * t.max():>9.3f} "
            f"{np.median(it):>12.1f} {it.mean():>10.1f} {it.max():>9d}"
        )
    print(f"local-global prefactorisation (once): {1e3 * factor_time:.3f} ms")
    tn = t_newton[sub]
    print(
        f"ratio local-global / Newton on the same steps: median time {np.median(t_lg) / np.median(tn):.0f}x, "
        f"mean time {t_lg.mean() / tn.mean():.0f}x, mean iterations {lg_it.mean() / n_it[sub].mean():.0f}x"
    )
    print(
        f"max |q_Newton - q_local-global| over those steps and all nodes: {diff:.2e} m "
        f"(largest energy difference {dE:.1e} m^2)"
    )
    if flipped.any():
        print(
            f"  at step(s) {[int(k) for k in sub[flipped]]} local-global took the mirror-image buckle "
            f"(the same shape {same[flipped].max():.3f} m away, reflected across the grippers' line)"
        )
    print(f"largest gradient entry at the solutions: Newton {g_max:.2e}, local-global {g_lg:.2e}")
    met = np.median(t_newton) * 1e3 <= GOAL_MS
    print(
        f"goal <= {GOAL_MS:g} ms per warm-started equilibrium at n = {N}: "
        f"{'met' if met else 'NOT met'} (median {1e3 * np.median(t_newton):.3f} ms, "
        f"mean {1e3 * t_newton.mean():.3f} ms, {np.mean(t_newton * 1e3 <= GOAL_MS):.0%} of steps within)"
    )
    scaling(args.steps)
    load = os.getloadavg()
    print(f"load average (1, 5, 15 min) at end: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
