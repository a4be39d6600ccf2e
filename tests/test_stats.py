import numpy as np
import pytest
from scipy import stats

from trainer.stats import mean_ci95, welch


def test_mean_ci95_matches_t_interval():
    x = np.random.default_rng(0).normal(10, 2, 40)
    m, h = mean_ci95(x)
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert m == pytest.approx(x.mean()) and h == pytest.approx((hi - lo) / 2)


def test_welch_detects_a_difference_and_not_a_non_difference():
    rng = np.random.default_rng(1)
    a, b = rng.normal(10, 1, 100), rng.normal(11, 3, 100)
    w = welch(a, b)
    assert w.significant and w.ratio < 1
    assert w.p == pytest.approx(stats.ttest_ind(a, b, equal_var=False).pvalue)
    assert not welch(rng.normal(10, 1, 100), rng.normal(10, 1, 100)).significant


def test_welch_constant_samples():
    assert not welch([3.0, 3.0], [3.0, 3.0]).significant
    assert welch([3.0, 3.0], [4.0, 4.0]).significant
