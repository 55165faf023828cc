"""Statistics over seeds, checked against scipy (a test-only dependency) and by hand."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy import stats as scipy_stats

from fesrl.eval.stats import mean_std, paired_t, paired_test, student_t_two_sided_p, wilcoxon_exact


@pytest.mark.parametrize("df", [1, 2, 3, 4, 5, 8, 9, 29])
@pytest.mark.parametrize("t", [0.0, 0.3, -1.0, 2.0, 4.5, -12.0])
def test_student_t_matches_scipy(t: float, df: int) -> None:
    assert student_t_two_sided_p(t, df) == pytest.approx(2 * scipy_stats.t.sf(abs(t), df), rel=1e-9, abs=1e-12)


def test_student_t_edges() -> None:
    assert student_t_two_sided_p(math.inf, 3) == 0.0
    assert math.isnan(student_t_two_sided_p(math.nan, 3))
    assert student_t_two_sided_p(0.0, 1) == 1.0
    with pytest.raises(ValueError, match="df"):
        student_t_two_sided_p(1.0, 0)


def test_mean_std() -> None:
    assert mean_std([1.0, 2.0, 3.0]) == pytest.approx((2.0, 1.0))
    mean, std = mean_std([4.0])
    assert mean == 4.0 and math.isnan(std)
    assert all(math.isnan(x) for x in mean_std([]))


def test_paired_t_matches_scipy() -> None:
    rng = np.random.default_rng(0)
    for n in (2, 3, 5, 10):
        a, b = rng.normal(1.0, 0.3, n), rng.normal(1.2, 0.3, n)
        expected = scipy_stats.ttest_rel(a, b)
        test = paired_test(a, b)
        assert test.n == n and test.t == pytest.approx(expected.statistic, rel=1e-10)
        assert test.p_t == pytest.approx(expected.pvalue, rel=1e-8)
        assert test.mean_difference == pytest.approx(np.mean(a - b))


def test_paired_t_degenerate_cases() -> None:
    assert all(math.isnan(x) for x in paired_t([0.5]))  # n < 2: undefined
    assert all(math.isnan(x) for x in paired_t([0.0, 0.0, 0.0]))  # no difference at all
    t, p = paired_t([-0.1, -0.1, -0.1])  # the same non-zero difference on every seed
    assert t == -math.inf and p == 0.0
    with pytest.raises(ValueError, match="equal"):
        paired_test([1.0, 2.0], [1.0])


def test_wilcoxon_exact_matches_scipy_without_ties() -> None:
    rng = np.random.default_rng(1)
    for n in (1, 2, 4, 5, 7, 10):
        d = rng.normal(0.3, 1.0, n)
        w_plus, p = wilcoxon_exact(d)
        ranks = scipy_stats.rankdata(np.abs(d))
        assert w_plus == pytest.approx(ranks[d > 0].sum())
        assert p == pytest.approx(scipy_stats.wilcoxon(d, method="exact").pvalue, rel=1e-12)


def test_wilcoxon_exact_by_hand() -> None:
    assert wilcoxon_exact([-1.0, -2.0, -3.0, -4.0, -5.0]) == (0.0, pytest.approx(2 / 32))  # all one sign, n = 5
    # n = 3: W+ over the 8 sign patterns is 0, 1, 2, 3, 3, 4, 5, 6 (centre 3); |W+ - 3| >= 1 in 6 of them
    assert wilcoxon_exact([1.0, -2.0, 3.0]) == (4.0, pytest.approx(0.75))
    # Zero differences are dropped; tied magnitudes share mid-ranks (1.5, 1.5, 3). W+ over the 8 sign patterns:
    # 0, 1.5, 1.5, 3, 3, 4.5, 4.5, 6 (centre 3).
    assert wilcoxon_exact([0.0, 1.0, 1.0, 2.0]) == (6.0, pytest.approx(2 / 8))
    w_plus, p = wilcoxon_exact([1.0, 0.0, -1.0, 2.0])
    patterns = [np.dot(signs, [1.5, 1.5, 3.0]) for signs in itertools.product((0, 1), repeat=3)]
    assert w_plus == 4.5 and p == pytest.approx(np.mean([abs(w - 3.0) >= 1.5 for w in patterns])) == 0.75
    assert all(math.isnan(x) for x in wilcoxon_exact([0.0, 0.0]))
    assert all(math.isnan(x) for x in wilcoxon_exact(np.arange(1.0, 18.0)))  # beyond the exact limit
