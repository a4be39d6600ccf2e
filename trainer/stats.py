"""Statistics of evaluation runs: mean with a 95 % confidence interval, Welch's t-test."""

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["WelchResult", "mean_ci95", "welch"]


def mean_ci95(values) -> tuple[float, float]:
    """Mean and half-width of its two-sided 95 % confidence interval (Student t)."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        raise ValueError("mean_ci95 needs at least one value")
    if a.size == 1:
        return float(a[0]), math.inf
    sem = a.std(ddof=1) / math.sqrt(a.size)
    return float(a.mean()), float(stats.t.ppf(0.975, a.size - 1) * sem)


@dataclass(frozen=True)
class WelchResult:
    t: float
    p: float
    significant: bool
    """p < alpha (two-sided)."""
    ratio: float
    """mean(a) / mean(b)"""


def welch(a, b, alpha: float = 0.05) -> WelchResult:
    """Welch's unequal-variance t-test of mean(a) against mean(b), two-sided."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size < 2 or b.size < 2:
        raise ValueError("welch needs at least two values in each sample")
    if np.ptp(a) == 0.0 and np.ptp(b) == 0.0:
        same = a[0] == b[0]
        return WelchResult(0.0 if same else math.inf, 1.0 if same else 0.0, not same, a[0] / b[0])
    t, p = stats.ttest_ind(a, b, equal_var=False)
    return WelchResult(float(t), float(p), bool(p < alpha), float(a.mean() / b.mean()))
