"""Tango's non-inferiority test and the declared family of asapbook.stats, against independent
computations: a published interval, the restricted maximum-likelihood estimate found numerically,
the exact distribution of the paired cells, and Holm's adjustment written out by hand."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import minimize_scalar
from scipy.special import gammaln, xlogy
from scipy.stats import binomtest, chi2, norm

from asapbook.stats import (
    Comparison,
    FamilyRow,
    NonInferiority,
    declared_family,
    paired_noninferiority,
)


def arms(n11: int, n10: int, n01: int, n00: int) -> tuple[list[bool], list[bool]]:
    """Outcome vectors of a (candidate) and b (reference) with the four paired cells given."""
    a = [True] * (n11 + n10) + [False] * (n01 + n00)
    b = [True] * n11 + [False] * n10 + [True] * n01 + [False] * n00
    return a, b


# ------------------------------------------------------------ brute-force references


def restricted_mle(b10: int, b01: int, n: int, delta: float) -> float:
    """The probability of (a fails, b succeeds) maximising the likelihood under p_a - p_b = delta.

    Found numerically, not by Tango's closed form. With the cells (a, b) = (1, 1), (1, 0),
    (0, 1), (0, 0) of probabilities pi11, pi01 + delta, pi01, pi00, the two concordant cells
    share their mass 1 - 2 pi01 - delta in proportion to their counts at the maximum, which
    leaves the concave profile log-likelihood of pi01 maximised here.
    """
    rest = n - b10 - b01
    lo, hi = max(0.0, -delta), (1.0 - delta) / 2.0

    def nll(q: float) -> float:
        return -(xlogy(b10, q + delta) + xlogy(b01, q) + xlogy(rest, 1.0 - 2.0 * q - delta))

    with np.errstate(divide="ignore", invalid="ignore"):
        res = minimize_scalar(nll, bounds=(lo, hi), method="bounded", options={"xatol": 1e-13})
        # the bounded search never evaluates the ends; an end can be the maximum (an empty cell)
        candidates = [(nll(res.x), res.x), (nll(lo), lo), (nll(hi), hi)]
    return float(min((v, q) for v, q in candidates if np.isfinite(v))[1])


def score_statistic(b10: int, b01: int, n: int, delta: float) -> float:
    """The score statistic from its definition: (b10 - b01 - n delta) over its standard error
    under the null, sqrt(n (pi10 + pi01 - delta^2)) at the restricted estimates."""
    q01 = restricted_mle(b10, b01, n, delta)
    q10 = q01 + delta
    return (b10 - b01 - n * delta) / math.sqrt(n * (q10 + q01 - delta**2))


def lower_bound_by_bisection(b10: int, b01: int, n: int, alpha: float) -> float:
    """The delta where the brute-force statistic crosses z_(1 - alpha), by bisection."""
    z = norm.isf(alpha)
    lo, hi = -1.0 + 1e-12, (b10 - b01) / n
    for _ in range(60):
        mid = (lo + hi) / 2
        if score_statistic(b10, b01, n, mid) > z:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


def log_trinomial(n: int, k10, k01, p10: float, p01: float):
    """log P(b10 = k10, b01 = k01) for n pairs (the concordant cells merged)."""
    rest = n - k10 - k01
    return (
        gammaln(n + 1) - gammaln(k10 + 1) - gammaln(k01 + 1) - gammaln(rest + 1)
        + xlogy(k10, p10) + xlogy(k01, p01) + xlogy(rest, 1.0 - p10 - p01)
    )  # fmt: skip


def hand_holm(p: list[float]) -> list[float]:
    """Holm (1979) step-down, written out: the i-th smallest of m times (m - i + 1), running max."""
    m = len(p)
    order = sorted(range(m), key=lambda i: p[i])
    out, running = [0.0] * m, 0.0
    for rank, i in enumerate(order):
        running = max(running, (m - rank) * p[i])
        out[i] = min(1.0, running)
    return out


# ------------------------------------------------------------ the test against references


def test_tango_interval_reproduces_a_published_table():
    # Complete response before and after consolidation therapy (Cavo et al. 2012), the
    # paired table 59, 6, 16, 80 of Fagerland, Lydersen and Laake's "Statistical Analysis of
    # Contingency Tables" (2017, chapter 8). The test suite of its companion R package
    # contingencytables (tests/testthat/test-ch8.R) expects "Tango asymptotic score CI:
    # estimate = -0.0621 (95% CI -0.1240 to -0.0054)". A one-sided 97.5 % bound is the end of
    # the two-sided 95 % interval; the upper end is minus the lower bound with the sides swapped.
    a, b = arms(59, 6, 16, 80)
    r = paired_noninferiority(a, b, margin=0.1, alpha=0.025)
    assert isinstance(r, NonInferiority)
    assert (r.n, r.successes_a, r.successes_b, r.b10, r.b01) == (161, 65, 75, 6, 16)
    assert r.estimate == pytest.approx(-10 / 161)
    assert r.lower == pytest.approx(-0.1240, abs=5e-5)
    upper = -paired_noninferiority(b, a, margin=0.1, alpha=0.025).lower
    assert upper == pytest.approx(-0.0054, abs=5e-5)
    # the bound decides the verdict at either side of it
    assert paired_noninferiority(a, b, 0.13, 0.025).non_inferior
    assert not paired_noninferiority(a, b, 0.12, 0.025).non_inferior


@pytest.mark.parametrize(
    "cells",
    [(59, 6, 16, 80), (1, 1, 7, 12), (0, 9, 3, 20), (43, 0, 1, 0), (3, 5, 0, 2), (0, 0, 4, 0),
     (10, 0, 0, 10), (2, 7, 7, 4)],
)  # fmt: skip
@pytest.mark.parametrize("margin", [0.0, 0.05, 0.2, 0.5])
def test_statistic_and_p_from_the_definition_with_a_numerical_mle(cells, margin):
    n11, n10, n01, n00 = cells
    n = sum(cells)
    r = paired_noninferiority(*arms(*cells), margin=margin)
    if n10 + n01 == 0 and margin == 0:  # 0/0: no discordant task and no margin
        assert (r.statistic, r.p) == (0.0, 0.5)
        return
    expected = score_statistic(n10, n01, n, -margin)
    assert r.statistic == pytest.approx(expected, rel=1e-6, abs=1e-9)
    assert r.p == pytest.approx(norm.sf(expected), rel=1e-5, abs=1e-12)
    assert r.non_inferior == (norm.sf(expected) < 0.05)


@pytest.mark.parametrize("cells", [(59, 6, 16, 80), (1, 1, 7, 12), (0, 9, 3, 20), (30, 0, 0, 0)])
@pytest.mark.parametrize("alpha", [0.025, 0.05, 0.1])
def test_lower_bound_is_where_the_statistic_crosses_z(cells, alpha):
    n11, n10, n01, n00 = cells
    r = paired_noninferiority(*arms(*cells), margin=0.1, alpha=alpha)
    assert r.lower == pytest.approx(lower_bound_by_bisection(n10, n01, sum(cells), alpha), abs=1e-7)


@pytest.mark.parametrize("n", [20, 30, 50])
@pytest.mark.parametrize("margin", [0.05, 0.1, 0.2])
def test_size_at_the_boundary_by_exact_enumeration(n, margin):
    """The level holds approximately: exact rejection probability at delta = -margin.

    The null is composite: at the boundary the probability pi01 of (a fails, b succeeds)
    is a nuisance parameter in [margin, (1 + margin) / 2]. Over a grid of it, the exact
    size (the multinomial probability of the tables the test rejects) must average
    within 0.04 to 0.06 and never exceed 0.075: the asymptotic test is known to run a
    little above its level in small samples (about 0.07 at 20 to 30 tasks), and a size
    beyond 0.075 at these n would mean a wrong statistic, not the approximation.
    """
    alpha = 0.05
    k10, k01 = [], []
    for b10 in range(n + 1):
        for b01 in range(n + 1 - b10):
            if paired_noninferiority(*arms(0, b10, b01, n - b10 - b01), margin, alpha).p < alpha:
                k10.append(b10)
                k01.append(b01)
    k10, k01 = np.array(k10), np.array(k01)
    sizes = []
    for q01 in np.linspace(margin + 1e-3, (1 + margin) / 2 - 1e-3, 41):
        sizes.append(float(np.exp(log_trinomial(n, k10, k01, q01 - margin, q01)).sum()))
    assert max(sizes) <= 0.075, max(sizes)
    assert 0.04 <= float(np.mean(sizes)) <= 0.06, np.mean(sizes)
    # the enumeration is complete: the probabilities of all the tables add up to 1
    every = [(i, j) for i in range(n + 1) for j in range(n + 1 - i)]
    total = np.exp(log_trinomial(n, *map(np.array, zip(*every)), 0.1, 0.3)).sum()
    assert total == pytest.approx(1.0, abs=1e-9)


def test_margin_zero_is_the_one_sided_mcnemar_test():
    for cells in [(10, 12, 3, 5), (0, 3, 9, 1), (4, 6, 6, 4), (0, 1, 0, 0), (20, 0, 15, 3)]:
        n11, n10, n01, n00 = cells
        r = paired_noninferiority(*arms(*cells), margin=0.0)
        z = (n10 - n01) / math.sqrt(n10 + n01)  # McNemar's statistic, no continuity correction
        assert r.statistic == pytest.approx(z, rel=1e-12, abs=1e-12)
        # twice the one-sided tail in the direction of the data is McNemar's chi-square p-value
        assert 2 * min(r.p, 1 - r.p) == pytest.approx(chi2.sf(z * z, 1), rel=1e-9)
        assert (r.p < 0.5) == (n10 > n01)
    # the same direction as the exact McNemar test: a clear win is shown by both
    a, b = arms(5, 14, 1, 0)
    assert paired_noninferiority(a, b, 0.0).p < 0.025
    assert binomtest(14, 15, 0.5).pvalue < 0.05


def test_edge_cases_by_hand():
    z = norm.isf(0.05)
    for n in (1, 10, 25, 200):
        for a, b in [([True] * n, [True] * n), ([False] * n, [False] * n)]:
            r = paired_noninferiority(a, b, margin=0.1)
            # no discordant task: pi10 = 0 and pi01 = delta0 at the restricted maximum, so
            # Z(-m) = n m / sqrt(n m (1 - m)) and Z(L) = z gives L = -z^2 / (n + z^2)
            assert (r.b10, r.b01, r.estimate) == (0, 0, 0.0)
            assert r.statistic == pytest.approx(math.sqrt(n * 0.1 / 0.9), rel=1e-12)
            assert r.lower == pytest.approx(-(z * z) / (n + z * z), rel=1e-9)
            assert r.non_inferior == (n * 0.1 / 0.9 > z * z)
    # no discordant task and no margin: no evidence either way
    r = paired_noninferiority([True, False, True], [True, False, True], margin=0.0)
    assert (r.statistic, r.p, r.non_inferior) == (0.0, 0.5, False)
    # b succeeded and a failed on every task: the estimate and the bound are -1
    r = paired_noninferiority([False] * 8, [True] * 8, margin=0.2)
    assert (r.estimate, r.lower, r.non_inferior) == (-1.0, -1.0, False)
    # at the restricted maximum pi01 = (1 + m) / 2 (the concordant cells are empty):
    # Z = -n (1 - m) / sqrt(n (1 - m)(1 + m))
    assert r.statistic == pytest.approx(-math.sqrt(8 * 0.8 / 1.2), rel=1e-9)
    # the reverse: a clear winner, its bound by bisection
    r = paired_noninferiority([True] * 8, [False] * 8, margin=0.2)
    assert r.estimate == 1.0 and r.non_inferior and r.verdict == "non-inferior"
    assert r.lower == pytest.approx(lower_bound_by_bisection(8, 0, 8, 0.05), abs=1e-7)


def test_inputs_that_are_accepted_and_refused():
    a, b = arms(3, 2, 1, 4)
    reference = paired_noninferiority(a, b, 0.1)
    assert paired_noninferiority(np.array(a), np.array(b), 0.1) == reference
    assert paired_noninferiority([int(v) for v in a], [int(v) for v in b], 0.1) == reference
    assert paired_noninferiority(tuple(a), [np.bool_(v) for v in b], np.float64(0.1)) == reference
    with pytest.raises(ValueError, match="n = 0"):
        paired_noninferiority([], [], 0.1)
    with pytest.raises(ValueError, match="paired.*3 and 2"):
        paired_noninferiority([True, False, True], [True, False], 0.1)
    for bad in ([0.5, 1.0], [1.0, 0.0], [2, 1], ["yes", "no"], [None, True], "TF", None, [[True]]):
        with pytest.raises(ValueError, match="success indicators"):
            paired_noninferiority(bad, [True, False], 0.1)
    for margin in (-0.1, 1.0, math.nan, "0.1", True):
        with pytest.raises(ValueError, match="margin"):
            paired_noninferiority(a, b, margin)
    for alpha in (0.0, 0.5, 0.7, math.inf):
        with pytest.raises(ValueError, match="alpha"):
            paired_noninferiority(a, b, 0.1, alpha)


tables = st.tuples(*[st.integers(0, 15)] * 4).filter(lambda c: sum(c) > 0)


@given(tables, st.floats(0.01, 0.6), st.floats(0.0, 0.3))
def test_the_bound_and_the_p_value_move_the_right_way(c, margin, more):
    a, b = arms(*c)
    r = paired_noninferiority(a, b, margin)
    wider = paired_noninferiority(a, b, min(margin + more, 0.99))
    assert -1.0 <= r.lower <= r.estimate <= 1.0
    assert wider.lower == r.lower  # the bound does not depend on the margin
    assert wider.p <= r.p + 1e-12  # a wider margin is easier to meet
    if abs(r.lower + margin) > 1e-9:  # away from the tie, the test and the bound agree
        assert r.non_inferior == (r.lower > -margin)
    # a stricter level moves the bound down
    assert paired_noninferiority(a, b, margin, alpha=0.01).lower <= r.lower + 1e-12


# ------------------------------------------------------------ the declared family


def _vectors():
    rng = np.random.default_rng(7)
    base = rng.random(60) < 0.7
    better = base.copy()
    better[np.flatnonzero(~base)[:9]] = True  # wins on 9 tasks
    worse = base.copy()
    worse[np.flatnonzero(base)[:4]] = False  # loses 4
    mixed = base.copy()
    mixed[np.flatnonzero(~base)[:3]] = True
    mixed[np.flatnonzero(base)[:2]] = False
    return base, better, worse, mixed


def exact_mcnemar(x, y) -> float:
    """Two-sided exact McNemar p-value from the binomial tail, by hand."""
    b10, b01 = int(np.sum(x & ~y)), int(np.sum(~x & y))
    k, m = max(b10, b01), b10 + b01
    return min(1.0, 2 * sum(math.comb(m, j) for j in range(k, m + 1)) / 2**m)


def test_identical_pairs_are_left_out_and_holm_is_over_the_primary_tests():
    base, better, worse, mixed = _vectors()
    comps = [
        Comparison("better vs base", better, base, names=("ASAP", "DR")),
        Comparison("base vs itself", base, base.copy()),
        Comparison("worse vs base", worse, base),
        Comparison("mixed vs base", mixed, base),
    ]
    rows = declared_family(comps)
    assert [r.label for r in rows] == [c.label for c in comps]
    assert all(isinstance(r, FamilyRow) for r in rows)
    same = rows[1]
    assert same.holm_p is None and "identical on every task" in same.note
    assert (same.b10, same.b01, same.p, same.verdict) == (0, 0, 1.0, "no detectable difference")
    kept = [rows[0], rows[2], rows[3]]
    p = [exact_mcnemar(better, base), exact_mcnemar(worse, base), exact_mcnemar(mixed, base)]
    assert [r.p for r in kept] == pytest.approx(p, rel=1e-12)
    assert [r.holm_p for r in kept] == pytest.approx(hand_holm(p), rel=1e-12)
    assert {r.family_size for r in rows} == {3}  # the identical pair is not counted
    # the verdicts follow the adjusted p-values: 9 wins out of 9 discordant tasks
    assert rows[0].verdict == "ASAP succeeds more" and rows[0].holm_p < 0.05
    assert rows[3].verdict == "no detectable difference"
    # a table is a list of dicts away
    table = [dataclasses.asdict(r) for r in rows]
    assert set(table[0]) >= {"label", "kind", "p", "holm_p", "verdict", "note"}


def test_the_same_pair_of_vectors_is_one_test():
    base, better, worse, _ = _vectors()
    rows = declared_family([
        {"label": "first", "a": better, "b": base},
        {"label": "again", "a": better.copy(), "b": base.copy()},
        {"label": "swapped", "a": base, "b": better},
        {"label": "other", "a": worse, "b": base},
    ])  # fmt: skip
    p = [exact_mcnemar(better, base), exact_mcnemar(worse, base)]
    holm_p = hand_holm(p)  # two distinct tests, not four
    assert [r.holm_p for r in rows] == pytest.approx([holm_p[0], holm_p[0], holm_p[0], holm_p[1]])
    assert {r.family_size for r in rows} == {2}
    assert "same outcomes as 'first': counted once" in rows[1].note
    assert "sides swapped" in rows[2].note
    assert rows[0].verdict == "a succeeds more" and rows[2].verdict == "b succeeds more"


def test_secondary_tests_have_their_own_holm():
    base, better, worse, mixed = _vectors()
    primary = [Comparison("better", better, base), Comparison("worse", worse, base)]
    secondary = [
        Comparison("mixed", mixed, base, kind="secondary"),
        Comparison("worse vs better", worse, better, kind="secondary"),
        Comparison("better again", better, base, kind="secondary"),  # also a primary: own family
    ]
    alone = declared_family(primary)
    rows = declared_family(primary + secondary)
    # adding secondary tests changes no primary result
    assert [r.holm_p for r in rows[:2]] == [r.holm_p for r in alone]
    assert [r.verdict for r in rows[:2]] == [r.verdict for r in alone]
    p = [exact_mcnemar(mixed, base), exact_mcnemar(worse, better), exact_mcnemar(better, base)]
    assert [r.holm_p for r in rows[2:]] == pytest.approx(hand_holm(p), rel=1e-12)
    for r in rows[2:]:
        assert r.kind == "secondary" and r.family_size == 3
        assert r.note.startswith("secondary: Holm over the 3 secondary tests only")
    assert all(r.kind == "primary" and r.note == "" for r in rows[:2])


def test_non_inferiority_comparisons_in_the_family():
    base, better, worse, _ = _vectors()
    rows = declared_family([
        Comparison("worse vs base", worse, base),
        Comparison("worse ni base", worse, base, margin=0.15, names=("ASAP", "oracle")),
        Comparison("base ni itself", base, base.copy(), margin=0.15),  # agreement is evidence here
        Comparison("base vs itself at 0", base, base.copy(), margin=0.0),  # but not at margin 0
    ])  # fmt: skip
    ni = paired_noninferiority(worse, base, 0.15)
    same = paired_noninferiority(base, base, 0.15)
    p = [exact_mcnemar(worse, base), ni.p, same.p]
    assert [r.p for r in rows[:3]] == pytest.approx(p, rel=1e-12)
    assert [r.holm_p for r in rows[:3]] == pytest.approx(hand_holm(p), rel=1e-12)
    assert rows[3].holm_p is None and "identical on every task" in rows[3].note
    assert rows[1].test == "non-inferiority (Tango), margin 0.15"
    # shown on its own (p < 0.05) but not after Holm over the family: the verdict is Holm's
    assert rows[1].p < 0.05 < rows[1].holm_p
    assert rows[1].verdict == "non-inferiority not shown"
    assert rows[2].verdict == "a non-inferior to b"
    (alone,) = declared_family(
        [Comparison("ni", worse, base, margin=0.15, names=("ASAP", "oracle"))]
    )
    assert alone.holm_p == alone.p < 0.05 and alone.verdict == "ASAP non-inferior to oracle"


def test_family_inputs_that_are_refused():
    base, better, *_ = _vectors()
    assert declared_family([]) == []
    with pytest.raises(ValueError, match="unique.*twice"):
        declared_family([Comparison("twice", better, base), Comparison("twice", base, better)])
    with pytest.raises(ValueError, match="kind"):
        Comparison("x", better, base, kind="tertiary")
    with pytest.raises(ValueError, match="a and b of 'short' must be paired"):
        Comparison("short", better, base[:-1])
    with pytest.raises(ValueError, match="a of 'floats' must hold success indicators"):
        Comparison("floats", better.astype(float) * 0.5, base)
    with pytest.raises(ValueError, match="margin"):
        Comparison("m", better, base, margin=1.5)
    with pytest.raises(ValueError, match="names"):
        Comparison("n", better, base, names="ab")
    with pytest.raises(ValueError, match="label"):
        Comparison("", better, base)
    with pytest.raises(ValueError, match="needs label, a and b"):
        declared_family([{"label": "x", "a": better}])
    with pytest.raises(ValueError, match="mapping"):
        declared_family([(better, base)])
    with pytest.raises(ValueError, match="alpha"):
        declared_family([Comparison("x", better, base)], alpha=0.5)
