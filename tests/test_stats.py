import numpy as np
import pytest
from scipy import stats

from blurnav.trainer.stats import mean_ci95, welch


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
    ref = stats.ttest_ind(a, b, equal_var=False)
    assert w.p == pytest.approx(ref.pvalue) and w.t == pytest.approx(ref.statistic)
    assert not welch(rng.normal(10, 1, 100), rng.normal(10, 1, 100)).significant


def test_welch_constant_samples():
    assert not welch([3.0, 3.0], [3.0, 3.0]).significant
    assert welch([3.0, 3.0], [4.0, 4.0]).significant


def test_welch_takes_rounding_noise_for_no_spread():
    import warnings

    noisy = [8.2, 8.200000000000001]  # 82 ticks of 0.1 s, summed in two orders
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # scipy warns of precision loss on such samples
        same = welch(noisy, [8.2, 8.2])
        also_same = welch(noisy, [8.200000000000001, 8.200000000000001])
        spread = welch(noisy, [7.0, 9.5])
    assert same.p == also_same.p == 1.0 and not (same.significant or also_same.significant)
    assert spread.p == pytest.approx(welch([8.2, 8.2], [7.0, 9.5]).p)
    # a real spread, however small against the mean, is still tested as one
    w = welch([1000.0, 1000.001, 1000.002], [1000.0, 1000.001, 1000.002])
    assert w.p == pytest.approx(1.0) and w.t == pytest.approx(0.0)


def test_paired_matches_scipys_ttest_rel_and_counts_identical_pairs():
    from scipy import stats as st

    from blurnav.trainer.stats import paired

    rng = np.random.default_rng(5)
    b = rng.normal(11.0, 1.0, 100)
    a = b + rng.normal(0.05, 0.2, 100)
    a[:30] = b[:30]  # the same episode outcome, to the tick
    r, ref = paired(a, b), st.ttest_rel(a, b)
    assert r.t == pytest.approx(ref.statistic, rel=1e-12)
    assert r.p == pytest.approx(ref.pvalue, rel=1e-9)
    assert r.identical == 30 and r.ratio == pytest.approx(a.mean() / b.mean())
    d = a - b
    assert r.p_wilcoxon == pytest.approx(st.wilcoxon(d[d != 0]).pvalue, rel=1e-12)
    assert r.p_wilcoxon < 0.05  # a shift of 0.05 s in 70 of 100 pairs
    same = paired(b, b + 1e-12)  # rounding noise only
    assert (same.t, same.p, same.significant, same.identical) == (0.0, 1.0, False, 100)
    assert same.p_wilcoxon == 1.0
    with pytest.raises(ValueError, match="equal length"):
        paired(a, b[:-1])
