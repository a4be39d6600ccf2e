"""Statistics of evaluation runs: mean with a 95 % confidence interval, Welch's t-test, the paired
t-test of two policies (or two runtimes) over the same episodes."""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["PairedResult", "WelchResult", "mean_ci95", "paired", "pm", "welch"]


def mean_ci95(values) -> tuple[float, float]:
    """Mean and half-width of its two-sided 95 % confidence interval (Student t). The t quantile
    and tail come from scipy.special (stdtrit, stdtr): the functions scipy.stats.t calls, without
    importing scipy.stats."""
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        raise ValueError("mean_ci95 needs at least one value")
    if a.size == 1:
        return float(a[0]), math.inf
    sem = a.std(ddof=1) / math.sqrt(a.size)
    from scipy import special  # on first use: importing it costs a command's start-up

    return float(a.mean()), float(special.stdtrit(a.size - 1, 0.975) * sem)


@dataclass(frozen=True)
class WelchResult:
    t: float
    p: float
    significant: bool
    """p < alpha (two-sided)."""
    ratio: float
    """mean(a) / mean(b)"""


NOISE = 1e-9
"""Differences below this fraction of the values are rounding noise (`_snap`, `welch`)."""


def _noise(*values: float) -> float:
    return NOISE * max(1.0, *(abs(v) for v in values))


def _snap(x: np.ndarray) -> np.ndarray:
    """A sample whose spread is rounding noise (times summed tick by tick: 8.2 and
    8.200000000000001) as the constant it is; any real spread is left alone."""
    m = float(x.mean())
    return np.full_like(x, m) if np.ptp(x) <= _noise(m) else x


def welch(a, b, alpha: float = 0.05) -> WelchResult:
    """Welch's unequal-variance t-test of mean(a) against mean(b), two-sided. A sample whose
    spread is rounding noise counts as constant (`_snap`)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.size < 2 or b.size < 2:
        raise ValueError("welch needs at least two values in each sample")
    a, b = _snap(a), _snap(b)
    if np.ptp(a) == 0.0 and np.ptp(b) == 0.0:
        same = abs(a[0] - b[0]) <= _noise(a[0], b[0])
        ratio = float(a[0] / b[0])
        return WelchResult(0.0 if same else math.inf, 1.0 if same else 0.0, not same, ratio)
    # the t statistic and the Welch-Satterthwaite degrees of freedom, as scipy's ttest_ind with
    # equal_var=False computes them, without its precision warning for a constant sample
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    t = (a.mean() - b.mean()) / math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    from scipy import special

    p = 2.0 * special.stdtr(df, -abs(t))
    return WelchResult(float(t), float(p), bool(p < alpha), float(a.mean() / b.mean()))


@dataclass(frozen=True)
class PairedResult:
    t: float
    p: float
    significant: bool
    """p < alpha (two-sided)."""
    ratio: float
    """mean(a) / mean(b)"""
    mean_diff: float
    """mean(a - b)"""
    ci95_diff: float
    """half-width of the 95 % confidence interval of mean(a - b) (Student t)"""
    identical: int
    """pairs whose difference is rounding noise"""
    p_wilcoxon: float
    """two-sided p of the Wilcoxon signed-rank test of the same differences (zero differences
    dropped, as Wilcoxon proposed; 1 when every difference is zero)"""


def paired(a, b, alpha: float = 0.05) -> PairedResult:
    """Paired t-test of a against b, episode by episode (the same seeds in the same order),
    two-sided, and the Wilcoxon signed-rank test of the same differences (which does not assume
    they are normal: episode times are skewed by the slow re-localizations). Differences that are
    rounding noise count as zero; when every difference is zero, t = 0 and both p = 1."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 1 or a.size < 2:
        raise ValueError(f"paired needs two samples of equal length >= 2, got {a.shape}, {b.shape}")
    d = a - b
    noise = np.array([_noise(x, y) for x, y in zip(a, b, strict=True)])
    d[np.abs(d) <= noise] = 0.0
    identical = int(np.count_nonzero(d == 0.0))
    ratio = float(a.mean() / b.mean())
    mean, ci = mean_ci95(d)
    p_w = _wilcoxon(d)
    if np.ptp(d) == 0.0:
        t = 0.0 if d[0] == 0.0 else math.copysign(math.inf, d[0])
        p = 1.0 if d[0] == 0.0 else 0.0
        return PairedResult(t, p, p < alpha, ratio, float(mean), 0.0, identical, p_w)
    t = float(mean / (d.std(ddof=1) / math.sqrt(d.size)))
    from scipy import special

    p = float(2.0 * special.stdtr(d.size - 1, -abs(t)))
    return PairedResult(t, p, bool(p < alpha), ratio, float(mean), ci, identical, p_w)


def _wilcoxon(d: np.ndarray) -> float:
    """Two-sided p of the Wilcoxon signed-rank test (scipy.stats.wilcoxon, zero differences
    dropped); 1 when no difference is left."""
    if np.count_nonzero(d) == 0:
        return 1.0
    from scipy import stats  # on first use: importing it costs a command's start-up

    return float(stats.wilcoxon(d[d != 0.0]).pvalue)


def pm(ci) -> str:
    """'± 0.18', or what stands in for it when one episode gives no interval (inf, or null in
    JSON)."""
    if ci is None or not math.isfinite(ci):
        return "± n/a (one episode)"
    return f"± {ci:.2f}"
