"""The statistics the book reports rates with: intervals, paired tests, and a correction for many tests.

* :func:`wilson_interval`: a confidence interval for a success rate;
* :func:`bootstrap_median`: a percentile bootstrap interval for a median (seeded);
* :func:`mcnemar`: the exact McNemar test of two controllers on the same tasks;
* :func:`paired_difference_interval`: a confidence interval for the difference of two
  success rates on the same tasks (Newcombe's method 10);
* :func:`holm`: Holm's step-down adjustment of a family of p-values;
* :func:`above`: the exact one-sided binomial test that a rate exceeds a given one.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.stats import binomtest, norm

from asap._checks import as_array, as_count, as_finite_number

__all__ = [
    "above",
    "bootstrap_median",
    "holm",
    "mcnemar",
    "paired_difference_interval",
    "wilson_interval",
]


def _confidence(confidence: object) -> float:
    c = as_finite_number(confidence, "confidence")
    if not 0 < c < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    return c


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

    Raises
    ------
    ValueError
        If a count is not a whole number (NumPy integers are; floats and bools are
        not), ``successes`` is outside ``[0, trials]`` or ``confidence`` not a finite
        number in (0, 1).

    Examples
    --------
    >>> [round(x, 4) for x in wilson_interval(8, 10)]
    [0.4902, 0.9433]
    """
    confidence = _confidence(confidence)
    trials = as_count(trials, "trials", minimum=1)
    successes = as_count(successes, "successes")
    if successes > trials:
        raise ValueError(f"need 0 <= successes <= trials and trials >= 1, got {successes}/{trials}")
    z = float(norm.ppf(0.5 + confidence / 2))
    p = successes / trials
    denom = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denom
    half = z * np.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denom
    return float(max(0.0, centre - half)), float(min(1.0, centre + half))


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

    Raises
    ------
    ValueError
        If ``values`` is empty or holds a NaN, infinite or non-real value, or
        ``confidence``, ``resamples`` or ``seed`` is out of range.
    """
    x = as_array(values, "values (the sample)").ravel()
    if x.size == 0:
        raise ValueError("bootstrap_median needs at least one value")
    confidence = _confidence(confidence)
    resamples = as_count(resamples, "resamples", minimum=1)
    rng = np.random.default_rng(as_count(seed, "seed"))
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


def paired_difference_interval(
    a: Sequence[bool], b: Sequence[bool], confidence: float = 0.95
) -> tuple[float, float, float]:
    """The difference of two success rates on the same tasks, with Newcombe's interval.

    With ``n`` tasks, ``n11`` where both succeed, ``n10`` where only ``a`` does,
    ``n01`` where only ``b`` does and ``n00`` where neither does, the difference is
    ``d = (n10 - n01) / n``. The interval is method 10 of Newcombe (1998,
    *Statistics in Medicine* 17: 2635-2650): the Wilson intervals ``[l1, u1]`` and
    ``[l2, u2]`` of the two rates combined with the correlation ``phi`` of the
    paired outcomes,
    ``d - sqrt((p1 - l1)^2 - 2 phi (p1 - l1)(u2 - p2) + (u2 - p2)^2)`` to
    ``d + sqrt((u1 - p1)^2 - 2 phi (u1 - p1)(p2 - l2) + (p2 - l2)^2)``,
    with ``phi = 0`` when a margin is empty.

    Parameters
    ----------
    a, b : sequence of bool
        Success of each method on the same tasks, in the same order.
    confidence : float, optional
        Coverage in (0, 1).

    Returns
    -------
    (float, float, float)
        The difference ``rate(a) - rate(b)`` and the lower and upper bound.

    Raises
    ------
    ValueError
        If ``a`` and ``b`` are not paired or empty.

    Examples
    --------
    >>> d, lo, hi = paired_difference_interval([1] * 8 + [0] * 2, [1] * 5 + [0] * 5)
    >>> round(d, 2), round(lo, 3), round(hi, 3)
    (0.3, 0.011, 0.528)
    """
    x = np.asarray(a, dtype=bool)
    y = np.asarray(b, dtype=bool)
    if x.shape != y.shape or x.ndim != 1 or x.size == 0:
        raise ValueError(
            f"a and b must be paired: one outcome per task each, got {x.shape} and {y.shape}"
        )
    n = x.size
    n11, n10 = int(np.sum(x & y)), int(np.sum(x & ~y))
    n01, n00 = int(np.sum(~x & y)), int(np.sum(~x & ~y))
    p1, p2 = (n11 + n10) / n, (n11 + n01) / n
    l1, u1 = wilson_interval(n11 + n10, n, confidence)
    l2, u2 = wilson_interval(n11 + n01, n, confidence)
    margins = (n11 + n10) * (n01 + n00) * (n11 + n01) * (n10 + n00)
    phi = 0.0 if margins == 0 else (n11 * n00 - n10 * n01) / np.sqrt(float(margins))
    d = p1 - p2
    lower = d - np.sqrt(max(0.0, (p1 - l1) ** 2 - 2 * phi * (p1 - l1) * (u2 - p2) + (u2 - p2) ** 2))
    upper = d + np.sqrt(max(0.0, (u1 - p1) ** 2 - 2 * phi * (u1 - p1) * (p2 - l2) + (p2 - l2) ** 2))
    return float(d), float(max(-1.0, lower)), float(min(1.0, upper))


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

    Raises
    ------
    ValueError
        If a p-value is NaN or outside [0, 1] (a test that could not be computed has no
        p-value: sorting a NaN would silently adjust the others as if it were not there).

    Examples
    --------
    >>> holm([0.01, 0.04, 0.03]).round(3)
    array([0.03, 0.06, 0.06])
    """
    try:
        p = as_array(pvalues, "pvalues").ravel()
    except ValueError as exc:
        raw = np.asarray(pvalues, dtype=object).ravel() if not isinstance(pvalues, str) else []
        bad = [i for i, v in enumerate(raw) if isinstance(v, float) and v != v]
        if bad:
            raise ValueError(
                f"p-value {bad[0]} of the family is NaN: a test that could not be computed has "
                "no p-value; leave it out of the family (or count it as p = 1)"
            ) from exc
        raise
    outside = np.flatnonzero((p < 0) | (p > 1))
    if outside.size:
        raise ValueError(
            f"p-value {outside[0]} of the family is {float(p[outside[0]])!r}, outside [0, 1]"
        )
    m = p.size
    order = np.argsort(p, kind="stable")
    adj = np.empty(m)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, (m - rank) * p[i])
        adj[i] = min(1.0, running)
    return adj


def above(successes: int, trials: int, rate: float) -> float:
    """One-sided exact binomial p-value that the true success rate exceeds ``rate``.

    The probability, were the rate exactly ``rate``, of at least ``successes`` successes
    in ``trials``: below 0.05, the data show the rate above ``rate``; otherwise the
    rate is "not shown to exceed" it.

    Parameters
    ----------
    successes, trials : int
        Counts, ``0 <= successes <= trials``, ``trials >= 1``.
    rate : float
        The rate to exceed, in (0, 1).

    Returns
    -------
    float
        The p-value.

    Examples
    --------
    >>> round(above(10, 10, 0.5), 6)  # ten heads of ten
    0.000977
    """
    if not (isinstance(trials, (int, np.integer)) and trials >= 1):
        raise ValueError(f"trials must be a positive whole number, got {trials!r}")
    if not (isinstance(successes, (int, np.integer)) and 0 <= successes <= trials):
        raise ValueError(f"successes must be a whole number in [0, {trials}], got {successes!r}")
    if not 0.0 < float(rate) < 1.0:
        raise ValueError(f"rate must be in (0, 1), got {rate!r}")
    return float(binomtest(int(successes), int(trials), float(rate), alternative="greater").pvalue)
