"""The statistics of asapbook.stats against textbook values and their definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from asapbook import stats
from asapbook.stats import bootstrap_median, holm, mcnemar, wilson_interval


def test_wilson_interval_textbook_values():
    # Newcombe (1998), table I: 81/263 -> 0.2553 to 0.3662 (95 %); 15/148 -> 0.0624 to 0.1605
    lo, hi = wilson_interval(81, 263)
    assert (round(lo, 4), round(hi, 4)) == (0.2553, 0.3662)
    lo, hi = wilson_interval(15, 148)
    assert (round(lo, 4), round(hi, 4)) == (0.0624, 0.1605)
    # the bounds at 0 and at n successes stay inside [0, 1] and are not degenerate
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and 0.1 < hi < 0.2
    lo, hi = wilson_interval(20, 20)
    assert hi == 1.0 and 0.8 < lo < 0.9
    with pytest.raises(ValueError):
        wilson_interval(5, 3)
    with pytest.raises(ValueError):
        wilson_interval(1, 3, confidence=1.5)


def test_wilson_coverage_by_simulation():
    rng = np.random.default_rng(0)
    p, n = 0.7, 60
    hits = 0
    for _ in range(2000):
        lo, hi = wilson_interval(int(rng.binomial(n, p)), n)
        hits += lo <= p <= hi
    assert 0.92 < hits / 2000 < 0.97  # Wilson coverage oscillates near the nominal 0.95 with n


def test_mcnemar_counts_only_the_discordant_tasks():
    a = [True] * 10 + [False] * 5 + [True] * 7 + [False] * 3
    b = [True] * 10 + [False] * 5 + [False] * 7 + [True] * 3
    r = mcnemar(a, b)
    assert (r["b10"], r["b01"], r["n"]) == (7, 3, 25)
    # two-sided exact binomial p for 7 of 10: 2 * P(X >= 7) = 2 * 176 / 1024
    assert r["p"] == pytest.approx(2 * sum(math.comb(10, k) for k in range(7, 11)) / 1024)
    assert mcnemar([True, False], [True, False])["p"] == 1.0
    assert mcnemar([True] * 12, [False] * 12)["p"] == pytest.approx(2 / 4096)
    with pytest.raises(ValueError, match="paired"):
        mcnemar([True], [True, False])


def test_holm_step_down():
    np.testing.assert_allclose(holm([0.01, 0.04, 0.03]), [0.03, 0.06, 0.06])
    np.testing.assert_allclose(holm([0.2, 0.001]), [0.2, 0.002])
    np.testing.assert_allclose(holm([0.5, 0.6, 0.9]), [1.0, 1.0, 1.0])  # monotone in the p order
    assert holm([]).size == 0


def test_bootstrap_median_is_seeded_and_brackets_the_median():
    x = np.random.default_rng(1).exponential(size=101)
    m, lo, hi = bootstrap_median(x, seed=3)
    assert m == np.median(x) and lo <= m <= hi
    assert bootstrap_median(x, seed=3) == (m, lo, hi)
    assert bootstrap_median([5.0]) == (5.0, 5.0, 5.0)
    with pytest.raises(ValueError):
        bootstrap_median([])


def test_paired_difference_interval_by_hand():
    from asapbook.stats import paired_difference_interval

    # 10 tasks: both succeed on 5, only a on 3, neither on 2
    a = [True] * 8 + [False] * 2
    b = [True] * 5 + [False] * 5
    d, lo, hi = paired_difference_interval(a, b)
    # Wilson 95 %: 8/10 -> [0.4902, 0.9433], 5/10 -> [0.2366, 0.7634];
    # phi = (5 * 2 - 3 * 0) / sqrt(8 * 2 * 5 * 5) = 0.5
    l1, u1, l2, u2 = 0.49016, 0.94331, 0.23659, 0.76341
    low = 0.3 - np.sqrt((0.8 - l1) ** 2 - (0.8 - l1) * (u2 - 0.5) + (u2 - 0.5) ** 2)
    high = 0.3 + np.sqrt((u1 - 0.8) ** 2 - (u1 - 0.8) * (0.5 - l2) + (0.5 - l2) ** 2)
    assert d == pytest.approx(0.3)
    assert lo == pytest.approx(low, abs=2e-4) and hi == pytest.approx(high, abs=2e-4)
    # swapping the methods mirrors the interval
    d2, lo2, hi2 = paired_difference_interval(b, a)
    assert (d2, lo2, hi2) == pytest.approx((-d, -hi, -lo))


def test_paired_difference_interval_edges():
    from asapbook.stats import paired_difference_interval

    same = [True, False] * 20
    d, lo, hi = paired_difference_interval(same, same)
    # identical outcomes (phi = 1): the interval shrinks to the difference of the Wilson
    # intervals' asymmetries, zero at a rate of one half
    assert d == 0 and lo == pytest.approx(0, abs=1e-12) and hi == pytest.approx(0, abs=1e-12)
    d, lo, hi = paired_difference_interval([True] * 30, [False] * 30)
    assert d == 1 and hi == 1 and 0.8 < lo < 1  # phi = 0: an empty margin
    wide = paired_difference_interval([True] * 4 + [False] * 4, [False] * 4 + [True] * 4)
    narrow = paired_difference_interval([True] * 40 + [False] * 40, [False] * 40 + [True] * 40)
    assert wide[2] - wide[1] > narrow[2] - narrow[1]
    with pytest.raises(ValueError, match="paired"):
        paired_difference_interval([True, False], [True])
    with pytest.raises(ValueError, match="paired"):
        paired_difference_interval([], [])


def test_above_is_the_binomial_tail():
    from math import comb

    from asapbook.stats import above

    # P(X >= 9 | n = 10, p = 0.9) = 10 * 0.9^9 * 0.1 + 0.9^10, summed by hand
    expected = comb(10, 9) * 0.9**9 * 0.1 + 0.9**10
    assert above(9, 10, 0.9) == pytest.approx(expected, rel=1e-12)
    assert above(0, 10, 0.3) == pytest.approx(1.0)
    assert above(200, 200, 0.9) < 1e-9
    for bad in [(11, 10, 0.5), (5, 0, 0.5), (5, 10, 1.0), (2.5, 10, 0.5)]:
        with pytest.raises(ValueError):
            above(*bad)


@pytest.mark.parametrize("fn", [stats.mcnemar, stats.paired_difference_interval])
@pytest.mark.parametrize("bad", [[0.5, 1.0], ["False", "True"], [2, 0], [None, True]])
def test_the_paired_tests_take_only_success_indicators(fn, bad):
    # np.asarray(..., dtype=bool) would read 0.5, 2 and "False" as successes
    with pytest.raises(ValueError, match="success indicators"):
        fn(bad, [True, False])


@pytest.mark.parametrize("fn", [stats.mcnemar, stats.paired_difference_interval])
def test_the_paired_tests_take_booleans_and_zeros_and_ones_alike(fn):
    a, b = [True, True, False, True], [False, True, False, False]
    assert fn(a, b) == fn([1, 1, 0, 1], np.array([0, 1, 0, 0]))
