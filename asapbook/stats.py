"""The statistics the book reports rates with: intervals, paired tests, and a correction for many tests.

* :func:`wilson_interval`: a confidence interval for a success rate;
* :func:`bootstrap_median`: a percentile bootstrap interval for a median (seeded);
* :func:`mcnemar`: the exact McNemar test of two controllers on the same tasks;
* :func:`paired_difference_interval`: a confidence interval for the difference of two
  success rates on the same tasks (Newcombe's method 10);
* :func:`holm`: Holm's step-down adjustment of a family of p-values;
* :func:`above`: the exact one-sided binomial test that a rate exceeds a given one;
* :func:`paired_noninferiority`: Tango's score test that one controller is not worse
  than another by more than a margin on the same tasks, with its confidence bound;
* :func:`declared_family`: one declared family of paired tests (primary and secondary
  comparisons, :class:`Comparison`), Holm-adjusted, as rows of a table (:class:`FamilyRow`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import brentq
from scipy.stats import binomtest, norm

from asap._checks import as_array, as_choice, as_count, as_finite_number

__all__ = [
    "Comparison",
    "FamilyRow",
    "NonInferiority",
    "above",
    "bootstrap_median",
    "declared_family",
    "holm",
    "mcnemar",
    "paired_difference_interval",
    "paired_noninferiority",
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

    Raises
    ------
    ValueError
        If ``a`` and ``b`` are not paired, or hold anything but success indicators
        (True/False, or the integers 0 and 1).
    """
    x = _indicators(a, "a")
    y = _indicators(b, "b")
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
        If ``a`` and ``b`` are not paired or empty, or hold anything but success
        indicators (True/False, or the integers 0 and 1).

    Examples
    --------
    >>> d, lo, hi = paired_difference_interval([1] * 8 + [0] * 2, [1] * 5 + [0] * 5)
    >>> round(d, 2), round(lo, 3), round(hi, 3)
    (0.3, 0.011, 0.528)
    """
    x = _indicators(a, "a")
    y = _indicators(b, "b")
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


# --------------------------------------------------------------- non-inferiority


def _indicators(x: object, name: str) -> NDArray[np.bool_]:
    """``x`` as a flat boolean array of success indicators (True/False, or the integers 0/1)."""
    if x is None or isinstance(x, (str, bytes)):
        raise ValueError(f"{name} must be a sequence of success indicators (True/False), got {x!r}")
    try:
        arr = np.asarray(x)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name} must be a flat sequence of success indicators (True/False), one per task"
        ) from exc
    if arr.ndim != 1:
        raise ValueError(
            f"{name} must be a flat sequence of success indicators, one per task, "
            f"got an array of shape {arr.shape}"
        )
    if arr.size == 0 or arr.dtype == bool:
        return arr.astype(bool)
    if arr.dtype.kind in "iu" and bool(np.all((arr == 0) | (arr == 1))):
        return arr.astype(bool)
    flags = (bool, int, np.bool_, np.integer)
    bad = next((v for v in arr.tolist() if not isinstance(v, flags) or v not in (0, 1)), x)
    raise ValueError(
        f"{name} must hold success indicators: True/False (or the integers 0 and 1), "
        f"got {repr(bad)[:80]}"
    )


def _paired(a: object, b: object, of: str = "") -> tuple[NDArray, NDArray]:
    """Two indicator vectors of the same non-zero length (``of``: whose, for the messages)."""
    x, y = _indicators(a, f"a{of}"), _indicators(b, f"b{of}")
    what = f"a and b{of}"
    if x.shape != y.shape:
        raise ValueError(
            f"{what} must be paired: one outcome per task each, got {x.size} and {y.size} outcomes"
        )
    if x.size == 0:
        raise ValueError(f"{what} hold no task (n = 0): a paired test needs at least one")
    return x, y


def _margin(margin: object) -> float:
    m = as_finite_number(margin, "margin")
    if not 0 <= m < 1:
        raise ValueError(
            f"margin must be in [0, 1) (a difference of success rates), got {margin!r}"
        )
    return m


def _alpha(alpha: object) -> float:
    a = as_finite_number(alpha, "alpha")
    if not 0 < a < 0.5:
        raise ValueError(f"alpha must be in (0, 0.5) (a one-sided level), got {alpha!r}")
    return a


def _tango_cell(b10: int, b01: int, n: int, delta: float) -> float:
    """Tango's restricted MLE of the discordant cell that ``delta`` makes the smaller one.

    For ``delta >= 0`` the probability of (a fails, b succeeds); for ``delta < 0``, by the
    symmetry of the table, the probability of (a succeeds, b fails). The root of
    ``A p^2 + B p + C`` is taken in the form that does not cancel (``C <= 0``, so it is real
    and not negative).
    """
    if delta < 0:
        b10, b01, delta = b01, b10, -delta
    A = 2.0 * n
    B = -(b10 + b01) + (2.0 * n - b10 + b01) * delta
    C = -b01 * delta * (1.0 - delta)
    root = float(np.sqrt(B * B - 4.0 * A * C))
    return (root - B) / (2.0 * A) if B <= 0 else -2.0 * C / (B + root)


def _tango_statistic(b10: int, b01: int, n: int, delta: float) -> float:
    """Tango's score statistic for ``H0: p_a - p_b = delta`` (0 where its numerator is 0)."""
    num = b10 - b01 - n * delta
    if num == 0:
        return 0.0  # also the 0/0 of delta = 0 with no discordant task
    var = 2.0 * _tango_cell(b10, b01, n, delta) + abs(delta) * (1.0 - abs(delta))
    return float(num / np.sqrt(n * var))


def _tango_lower(b10: int, b01: int, n: int, alpha: float) -> float:
    """The one-sided ``1 - alpha`` lower confidence bound: ``Z(L) = z_(1 - alpha)``."""
    if b01 == n:
        return -1.0  # b succeeded and a failed on every task: the estimate is -1
    z = float(norm.isf(alpha))
    lo = -1.0 + 1e-12
    if _tango_statistic(b10, b01, n, lo) <= z:
        return -1.0
    # the statistic falls from above z near -1 to 0 at the estimate
    return float(
        brentq(lambda d: _tango_statistic(b10, b01, n, d) - z, lo, (b10 - b01) / n, xtol=1e-13)
    )


@dataclass(frozen=True)
class NonInferiority:
    """The result of :func:`paired_noninferiority`: is ``a`` not worse than ``b`` by ``margin``?

    Attributes
    ----------
    n : int
        Tasks (pairs of outcomes).
    successes_a : int
        Successes of ``a`` (the candidate).
    successes_b : int
        Successes of ``b`` (the reference).
    b10 : int
        Discordant tasks where only ``a`` succeeded.
    b01 : int
        Discordant tasks where only ``b`` succeeded.
    margin : float
        The non-inferiority margin: ``a`` may be worse than ``b`` by less than this.
    alpha : float
        The one-sided level of the test and of the bound.
    estimate : float
        ``(b10 - b01) / n``, the difference of the two success rates.
    lower : float
        Tango's one-sided ``1 - alpha`` lower confidence bound for the difference (the
        lower end of his two-sided ``1 - 2 alpha`` score interval).
    statistic : float
        Tango's score statistic at the margin, ``Z(-margin)``.
    p : float
        The one-sided p-value ``1 - Phi(Z(-margin))``.
    non_inferior : bool
        ``p < alpha`` (the same as ``lower > -margin``).
    verdict : str
        ``"non-inferior"`` or ``"non-inferiority not shown"``.
    """

    n: int
    successes_a: int
    successes_b: int
    b10: int
    b01: int
    margin: float
    alpha: float
    estimate: float
    lower: float
    statistic: float
    p: float
    non_inferior: bool
    verdict: str


def paired_noninferiority(
    a: Sequence[bool], b: Sequence[bool], margin: float, alpha: float = 0.05
) -> NonInferiority:
    r"""Tango's score test that ``a`` is not worse than ``b`` by ``margin`` on the same tasks.

    With ``n`` tasks, ``b10`` where only ``a`` (the candidate) succeeded and ``b01`` where
    only ``b`` (the reference) did, the difference of the success rates is
    :math:`\delta = p_a - p_b`, estimated by :math:`\hat\delta = (b_{10} - b_{01})/n`. The
    test is of

    .. math::

       H_0:\ \delta \le -m \quad\text{against}\quad H_1:\ \delta > -m

    for the margin :math:`m`. Tango's (1998) score statistic for :math:`\delta = \delta_0` is

    .. math::

       Z(\delta_0) = \frac{b_{10} - b_{01} - n\,\delta_0}
                          {\sqrt{n\,\bigl(2\tilde p_{01} + \delta_0 (1 - \delta_0)\bigr)}},

    where :math:`\tilde p_{01}` is the maximum-likelihood estimate, under
    :math:`\delta = \delta_0`, of the probability that only ``b`` succeeds:

    .. math::

       \tilde p_{01} = \frac{\sqrt{B^2 - 4AC} - B}{2A},\quad A = 2n,\quad
       C = -b_{01}\,\delta_0 (1 - \delta_0),

       B = -b_{10} - b_{01} + (2n - b_{10} + b_{01})\,\delta_0.

    The p-value is :math:`1 - \Phi(Z(-m))`, and ``a`` is declared non-inferior when it is
    below ``alpha``. The matching confidence bound is the lower end of Tango's score
    interval: the :math:`L` with :math:`Z(L) = z_{1-\alpha}`, a one-sided
    :math:`1 - \alpha` bound (the lower end of the two-sided :math:`1 - 2\alpha`
    interval). :math:`Z` decreases as :math:`\delta_0` grows, so the verdict (taken from
    the p-value) agrees with :math:`L > -m`. At :math:`m = 0` the statistic is McNemar's
    :math:`(b_{10} - b_{01}) / \sqrt{b_{10} + b_{01}}` and the test is the one-sided
    asymptotic McNemar test that ``a`` succeeds more often.

    Reference: T. Tango (1998), Equivalence test and confidence interval for the
    difference in proportions for the paired-sample design, *Statistics in Medicine*
    17: 891-908; J. Nam (1997, *Biometrics* 53: 1422-1430) derived the same score test.

    Parameters
    ----------
    a, b : sequence of bool
        Success of the candidate ``a`` and of the reference ``b`` on the same tasks, in
        the same order (True/False, or the integers 0 and 1).
    margin : float
        The margin :math:`m` in [0, 1): how much lower ``a``'s success rate may be.
    alpha : float, optional
        One-sided level in (0, 0.5).

    Returns
    -------
    NonInferiority
        The counts, the estimate, the lower bound, the statistic, the p-value and the
        verdict.

    Raises
    ------
    ValueError
        If ``a`` or ``b`` is not a flat sequence of success indicators (a float, a string
        or None among them), they are not of the same length, they hold no task, the
        margin is not in [0, 1) or ``alpha`` not in (0, 0.5).

    Notes
    -----
    The test is asymptotic. Computed exactly over the multinomial distribution of the
    paired cells at the boundary :math:`\delta = -m`, its size at ``alpha = 0.05`` is near
    0.05 on average over the nuisance (the discordance rate) but reaches about 0.07 at its
    worst for 20 to 30 tasks and stays below 0.06 at 50 and 100 tasks (margins 0.05 to
    0.2).

    Edge cases: with no discordant task the statistic at a margin :math:`m > 0` is
    :math:`\sqrt{n m / (1 - m)}` and the bound is :math:`-z^2 / (n + z^2)`; at
    :math:`m = 0` there is then no evidence either way (the statistic is 0/0, taken as 0,
    so p = 1/2). When ``b`` succeeded and ``a`` failed on every task, the bound is -1.
    Agreement on every task is where the asymptotic test is most generous: at the
    boundary the chance of no discordant task can reach :math:`(1 - m)^n`, above the
    p-value (25 tasks, :math:`m = 0.1`: p = 0.048 while :math:`0.9^{25} = 0.072`).

    Examples
    --------
    On 161 tasks, both controllers succeed on 59, only the candidate on 6, only the
    reference on 16, neither on 80: the estimate is (6 - 16) / 161 = -0.062 and the
    one-sided 97.5 % lower bound (``alpha = 0.025``) is -0.124, the lower end of the 95 %
    score interval -0.124 to -0.005 that the R package contingencytables (the companion
    of Fagerland, Lydersen and Laake's *Statistical Analysis of Contingency Tables*, 2017)
    gives for this table. With a margin of 0.15 the candidate is non-inferior
    (``p < 0.025``); with a margin of 0.10 it is not.
    """
    x, y = _paired(a, b)
    m, alpha = _margin(margin), _alpha(alpha)
    n = int(x.size)
    b10, b01 = int(np.sum(x & ~y)), int(np.sum(~x & y))
    z = _tango_statistic(b10, b01, n, -m)
    p = float(norm.sf(z))
    ok = p < alpha
    return NonInferiority(
        n=n, successes_a=int(x.sum()), successes_b=int(y.sum()), b10=b10, b01=b01, margin=m,
        alpha=alpha, estimate=(b10 - b01) / n, lower=_tango_lower(b10, b01, n, alpha),
        statistic=z, p=p, non_inferior=ok,
        verdict="non-inferior" if ok else "non-inferiority not shown",
    )  # fmt: skip


# --------------------------------------------------------------- a declared family

#: The kinds of comparison in a declared family (:func:`declared_family`).
_KINDS = ("primary", "secondary")


@dataclass(frozen=True)
class Comparison:
    """One paired comparison of a declared family (:func:`declared_family`).

    Parameters
    ----------
    label : str
        Its name in the table (unique in the family).
    a, b : sequence of bool
        Success of the two controllers on the same tasks, in the same order (stored as
        tuples of bool).
    kind : str, optional
        ``"primary"`` (a claim of the chapter: Holm over all the primary comparisons) or
        ``"secondary"`` (Holm over the secondary ones only).
    margin : float or None, optional
        None: the exact McNemar test of a difference (:func:`mcnemar`). A number in
        [0, 1): Tango's test that ``a`` is not worse than ``b`` by that margin
        (:func:`paired_noninferiority`).
    names : (str, str), optional
        What ``a`` and ``b`` are called in the verdict.

    Raises
    ------
    ValueError
        If the label is not a non-empty string, ``a`` and ``b`` are not paired success
        indicators, the kind is unknown, the margin out of range or ``names`` not two
        strings.
    """

    label: str
    a: tuple[bool, ...]
    b: tuple[bool, ...]
    kind: str = "primary"
    margin: float | None = None
    names: tuple[str, str] = ("a", "b")

    def __post_init__(self) -> None:
        if not isinstance(self.label, str) or not self.label:
            raise ValueError(f"a comparison's label must be a non-empty string, got {self.label!r}")
        x, y = _paired(self.a, self.b, f" of {self.label!r}")
        object.__setattr__(self, "a", tuple(bool(v) for v in x))
        object.__setattr__(self, "b", tuple(bool(v) for v in y))
        as_choice(self.kind, f"kind of {self.label!r}", _KINDS)
        if self.margin is not None:
            object.__setattr__(self, "margin", _margin(self.margin))
        names = self.names
        if (
            isinstance(names, str)
            or not isinstance(names, Sequence)
            or len(names) != 2
            or not all(isinstance(v, str) and v for v in names)
        ):
            raise ValueError(
                f"names of {self.label!r} must be two non-empty strings, got {names!r}"
            )
        object.__setattr__(self, "names", (names[0], names[1]))


@dataclass(frozen=True)
class FamilyRow:
    """One row of :func:`declared_family`'s table.

    Attributes
    ----------
    label : str
        The comparison's label.
    kind : str
        ``"primary"`` or ``"secondary"``.
    test : str
        ``"exact McNemar"`` or ``"non-inferiority (Tango), margin m"``.
    n : int
        Tasks.
    rate_a : float
        The success rate of ``a``.
    rate_b : float
        The success rate of ``b``.
    b10 : int
        Discordant tasks where only ``a`` succeeded.
    b01 : int
        Discordant tasks where only ``b`` succeeded.
    p : float
        The test's p-value (two-sided for McNemar, one-sided for non-inferiority).
    holm_p : float or None
        Holm's adjusted p-value within the comparison's family; None for a comparison
        left out of it (identical on every task).
    family_size : int
        The number of distinct tests in the family of this kind.
    verdict : str
        From ``holm_p`` at the family's level: ``"<a> succeeds more"``, ``"<b> succeeds
        more"`` or ``"no detectable difference"``; ``"<a> non-inferior to <b>"`` or
        ``"non-inferiority not shown"``.
    note : str
        Empty, or why the row is special: ``"identical on every task: ..."``, ``"same
        outcomes as ...: counted once"``, ``"secondary: ..."`` (joined by ``"; "``).
    """

    label: str
    kind: str
    test: str
    n: int
    rate_a: float
    rate_b: float
    b10: int
    b01: int
    p: float
    holm_p: float | None
    family_size: int
    verdict: str
    note: str


def declared_family(
    comparisons: Sequence[Comparison | Mapping], alpha: float = 0.05
) -> list[FamilyRow]:
    r"""One declared family of paired tests, Holm-adjusted, as the rows of a table.

    Each comparison is tested on its own (the exact McNemar test, or Tango's
    non-inferiority test when it has a margin). Before Holm's adjustment
    (:func:`holm`) the family is reduced to its distinct, informative tests:

    * a difference test of two controllers whose outcomes agree on every task (no
      discordant task) is left out: its p-value is 1 whatever happened, it can never
      reject, and counting it would only weaken the others (the argument of Tarone's
      1990 modified Bonferroni method for discrete tests, *Biometrics* 46: 1071-1085).
      The same holds for a non-inferiority test at margin 0. At a margin above 0,
      agreement on every task is evidence (the difference is then small), and the test
      is kept;
    * comparisons of the same kind with exactly the same pair of outcome vectors (and
      the same test; for McNemar's symmetric test also with the sides swapped) are one
      test: it is counted once and its result given to each of them.

    Holm's adjustment is then applied over all the primary tests together (one family),
    and separately over the secondary ones, whose rows say so in their note; a
    secondary result never changes a primary one.

    With :math:`m` distinct tests in a family and their p-values in increasing order
    :math:`p_{(1)} \le \dots \le p_{(m)}`, the adjusted value of the :math:`i`-th is
    :math:`\min\bigl(1, \max_{j \le i} (m - j + 1)\, p_{(j)}\bigr)`.

    Parameters
    ----------
    comparisons : sequence of Comparison or dict
        The comparisons, each a :class:`Comparison` or a mapping of its fields
        (``label``, ``a``, ``b`` and optionally ``kind``, ``margin``, ``names``).
    alpha : float, optional
        The family-wise level of the verdicts, in (0, 0.5).

    Returns
    -------
    list of FamilyRow
        One row per comparison, in the order given.

    Raises
    ------
    ValueError
        If a comparison is malformed (see :class:`Comparison`), two have the same label
        or ``alpha`` is not in (0, 0.5).

    Examples
    --------
    Three primary comparisons on the same 40 tasks: ASAP against DR (ASAP alone succeeds
    on 12 tasks, DR alone on 1), ASAP against Broyden (their outcomes agree on every
    task), and ASAP non-inferior to the oracle with a margin of 0.1 (3 and 2 tasks
    discordant). The second is noted "identical on every task" and left out, so Holm
    multiplies the smaller of the two remaining p-values by 2, not 3: McNemar's
    2 (1 + 13) / 2^13 = 0.0034 becomes 0.0068 ("ASAP succeeds more"), and the
    non-inferiority p-value 0.029, the larger, stays 0.029 ("ASAP non-inferior to
    oracle"). A secondary comparison added to the list is adjusted on its own and leaves
    these numbers as they are.
    """
    alpha = _alpha(alpha)
    comps = [c if isinstance(c, Comparison) else _comparison(c) for c in comparisons]
    labels = [c.label for c in comps]
    repeated = sorted({v for v in labels if labels.count(v) > 1})
    if repeated:
        raise ValueError(f"labels must be unique in a family; repeated: {', '.join(repeated)}")
    tested = []  # per comparison: (p, test name, b10, b01, informative, key)
    for c in comps:
        x, y = np.array(c.a), np.array(c.b)
        b10, b01 = int(np.sum(x & ~y)), int(np.sum(~x & y))
        if c.margin is None:
            p, test = mcnemar(x, y)["p"], "exact McNemar"
            key = (c.kind, None, min((c.a, c.b), (c.b, c.a)))
        else:
            p = paired_noninferiority(x, y, c.margin, alpha).p
            test = f"non-inferiority (Tango), margin {c.margin:g}"
            key = (c.kind, c.margin, (c.a, c.b))
        informative = b10 + b01 > 0 or (c.margin is not None and c.margin > 0)
        tested.append((p, test, b10, b01, informative, key))
    first: dict[tuple, int] = {}  # the first comparison of each distinct informative test
    for i, (*_, informative, key) in enumerate(tested):
        if informative:
            first.setdefault(key, i)
    adjusted: dict[int, float] = {}
    size = {}
    for kind in _KINDS:
        members = [i for key, i in first.items() if key[0] == kind]
        size[kind] = len(members)
        if members:
            for i, q in zip(members, holm([tested[i][0] for i in members])):
                adjusted[i] = float(q)
    rows = []
    for i, (c, (p, test, b10, b01, informative, key)) in enumerate(zip(comps, tested)):
        notes = []
        if not informative:
            holm_p = None
            notes.append("identical on every task: no information, left out of the family")
        else:
            j = first[key]
            holm_p = adjusted[j]
            if j != i:
                swapped = " (sides swapped)" if comps[j].a != c.a else ""
                notes.append(f"same outcomes as {comps[j].label!r}{swapped}: counted once")
        if c.kind == "secondary":
            notes.append(
                f"secondary: Holm over the {size['secondary']} secondary tests only, "
                "apart from the primary family"
            )
        rows.append(
            FamilyRow(
                label=c.label,
                kind=c.kind,
                test=test,
                n=len(c.a),
                rate_a=sum(c.a) / len(c.a),
                rate_b=sum(c.b) / len(c.b),
                b10=b10,
                b01=b01,
                p=float(p),
                holm_p=holm_p,
                family_size=size[c.kind],
                verdict=_verdict(c, b10, b01, holm_p, alpha),
                note="; ".join(notes),
            )
        )
    return rows


def _comparison(c: object) -> Comparison:
    if not isinstance(c, Mapping):
        raise ValueError(
            f"a comparison must be a Comparison or a mapping of its fields, got {repr(c)[:80]}"
        )
    unknown = sorted(set(c) - {"label", "a", "b", "kind", "margin", "names"})
    if unknown or not {"label", "a", "b"} <= set(c):
        raise ValueError(
            "a comparison needs label, a and b (and may have kind, margin, names); "
            f"got the keys {sorted(map(str, c))}"
        )
    return Comparison(**c)


def _verdict(c: Comparison, b10: int, b01: int, holm_p: float | None, alpha: float) -> str:
    shown = holm_p is not None and holm_p < alpha
    if c.margin is not None:
        return (
            f"{c.names[0]} non-inferior to {c.names[1]}" if shown else "non-inferiority not shown"
        )
    if not shown:
        return "no detectable difference"
    return f"{c.names[0] if b10 > b01 else c.names[1]} succeeds more"
