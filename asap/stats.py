"""The statistics the book reports rates with: intervals, paired tests, and a correction for many tests.

* :func:`wilson_interval`: a confidence interval for a success rate;
* :func:`bootstrap_median`: a percentile bootstrap interval for a median (seeded);
* :func:`mcnemar`: the exact McNemar test of two controllers on the same tasks;
* :func:`holm`: Holm's step-down adjustment of a family of p-values.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import binomtest, norm

__all__ = ["bootstrap_median", "holm", "mcnemar", "wilson_interval"]


def wilson_interval(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion.

    Parameters
    ----------
    successes : int
        Number of successes, ``0 <= successes <= trials``.
    trials : int
        Number of trials, at least 1.
    confidence : float, optional
        Coverage in (0, 1).

    Returns
    -------
    (float, float)
        Lower and upper bound in [0, 1].

    Examples
    --------
    >>> [round(x, 4) for x in wilson_interval(8, 10)]
    [0.4902, 0.9433]
    """
    if not (0 < confidence < 1):
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if trials < 1 or not (0 <= successes <= trials):
        raise ValueError(f"need 0 <= successes <= trials and trials >= 1, got {successes}/{trials}")
    z = float(norm.ppf(0.5 + confidence / 2))
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * np.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def bootstrap_median(
    values: ArrayLike, confidence: float = 0.95, resamples: int = 2000, seed: int = 0
) -> tuple[float, float, float]:
    """The median of ``values`` and a percentile bootstrap interval for it (seeded).

    Parameters
    ----------
    values : array_like
        The sample (at least one value).
    confidence : float, optional
        Coverage of the interval.
    resamples : int, optional
        Bootstrap resamples.
    seed : int, optional
        Seed of ``numpy.random.default_rng``.

    Returns
    -------
    (float, float, float)
        Median, lower bound, upper bound.
    """
    x = np.asarray(values, dtype=float).ravel()
    if x.size == 0:
        raise ValueError("bootstrap_median needs at least one value")
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, x.size, size=(resamples, x.size))
    meds = np.median(x[idx], axis=1)
    lo, hi = np.quantile(meds, [(1 - confidence) / 2, (1 + confidence) / 2])
    return float(np.median(x)), float(lo), float(hi)


def mcnemar(a: Sequence[bool], b: Sequence[bool]) -> dict:
    """Exact McNemar test: do two controllers succeed equally often on the same tasks?

    Only the discordant tasks count: ``b10`` where ``a`` succeeded and ``b`` did not,
    ``b01`` the reverse. Under the null hypothesis each discordant task is a fair
    coin, so the two-sided p-value is that of a binomial test of ``b10`` out of
    ``b10 + b01`` with p = 1/2 (1 when there is no discordant task).

    Parameters
    ----------
    a, b : sequence of bool
        Success of each controller on the same tasks, in the same order.

    Returns
    -------
    dict
        ``b10``, ``b01``, ``n`` (tasks), ``p`` (two-sided p-value).
    """
    x = np.asarray(a, dtype=bool)
    y = np.asarray(b, dtype=bool)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError(
            f"a and b must be paired: one outcome per task each, got {x.shape} and {y.shape}"
        )
    b10 = int(np.sum(x & ~y))
    b01 = int(np.sum(~x & y))
    p = 1.0 if b10 + b01 == 0 else float(binomtest(b10, b10 + b01, 0.5).pvalue)
    return {"b10": b10, "b01": b01, "n": int(x.size), "p": p}


def holm(pvalues: ArrayLike) -> NDArray[np.float64]:
    """Holm's step-down adjusted p-values (family-wise error control).

    Parameters
    ----------
    pvalues : array_like
        The family's p-values.

    Returns
    -------
    numpy.ndarray
        Adjusted p-values in the original order: reject a hypothesis at level a
        when its adjusted value is below a.

    Examples
    --------
    >>> holm([0.01, 0.04, 0.03]).round(3)
    array([0.03, 0.06, 0.06])
    """
    p = np.asarray(pvalues, dtype=float).ravel()
    m = p.size
    order = np.argsort(p, kind="stable")
    adj = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, (m - rank) * p[i])
        adj[i] = min(1.0, running)
    return adj
