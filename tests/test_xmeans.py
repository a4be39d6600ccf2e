"""X-means as Pelleg & Moore describe it: the BIC of the hard-assignment spherical-Gaussian
model, the best-BIC model visited, splits by largest BIC gain when k_max binds; and why, on the
samples of a trajectory, the cap and not the criterion sets K."""

import math

import numpy as np
import pytest
from scipy import stats

from blurnav.trainer.xmeans import bic, xmeans


def _blobs(k: int, seed: int, dims: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 10, size=(k, dims))
    while min(np.linalg.norm(a - b) for i, a in enumerate(centres) for b in centres[i + 1 :]) < 3:
        centres = rng.uniform(0, 10, size=(k, dims))
    return np.concatenate([c + rng.normal(0, 0.3, size=(150, dims)) for c in centres])


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("k", [2, 3, 5, 8])
def test_xmeans_finds_the_number_of_separated_blobs(k, seed):
    """Known K, for several data and clustering seeds, with room to spare (k_max 20)."""
    assert len(xmeans(_blobs(k, 10 * k + seed), k_max=20, seed=seed).centres) == k


def test_xmeans_keeps_one_blob_whole():
    X = np.random.default_rng(0).normal(size=(500, 4))
    assert len(xmeans(X, seed=0).centres) == 1


def test_xmeans_is_seeded_and_survives_duplicates():
    rng = np.random.default_rng(3)
    X = np.concatenate(
        [c + rng.normal(0, 0.2, (100, 3)) for c in ((0, 0, 0), (4, 0, 0), (0, 4, 0))]
    )
    a, b = xmeans(X, seed=5), xmeans(X, seed=5)
    assert np.array_equal(a.centres, b.centres) and np.array_equal(a.labels, b.labels)
    dup = np.repeat(np.array([[0.0, 0, 0], [1, 1, 1]]), 40, axis=0)
    r = xmeans(dup, seed=0)
    assert len(r.centres) == 2 and math.isfinite(r.bic)


def test_bic_matches_a_direct_computation():
    rng = np.random.default_rng(1)
    X = np.concatenate([rng.normal(0, 1, (7, 2)), rng.normal(5, 1, (5, 2))])
    labels = np.array([0] * 7 + [1] * 5)
    centres = np.array([X[:7].mean(0), X[7:].mean(0)])
    R, M, K = 12, 2, 2
    s2 = sum(np.sum((X[labels == j] - centres[j]) ** 2) for j in range(K)) / (M * (R - K))
    direct = sum(
        math.log(np.sum(labels == labels[i]) / R)
        + stats.multivariate_normal(centres[labels[i]], s2 * np.eye(M)).logpdf(X[i])
        for i in range(R)
    )
    direct -= (K - 1 + K * M + 1) / 2 * math.log(R)
    assert bic(X, labels, centres) == pytest.approx(direct, rel=1e-12)


def test_the_best_bic_model_visited_is_returned_not_the_last():
    """Four overlapping blobs: after K = 2 the splits win on their parents' points but lose on
    the whole, and X-means goes on to 5 clusters; the model returned is the K = 2 one, the best of
    its path."""
    rng = np.random.default_rng(9)
    k = rng.integers(2, 6)
    c = rng.uniform(0, 4, (k, 2))
    X = np.concatenate(
        [m + rng.normal(0, rng.uniform(0.2, 0.8), (rng.integers(20, 200), 2)) for m in c]
    )
    r = xmeans(X, k_max=20, seed=9)
    ks, scores = zip(*r.path, strict=True)
    assert ks[-1] > len(r.centres) and scores[-1] < r.bic, r.path
    assert r.bic == max(scores) and len(r.centres) == ks[scores.index(r.bic)] == 2
    assert bic(X, r.labels, r.centres) == r.bic


@pytest.mark.parametrize("wide_first", [True, False])
def test_when_k_max_binds_the_largest_bic_gain_is_split_first(wide_first):
    """Two pairs of blobs, one pair 6 apart, the other 1.6: from K = 2 with room for one split,
    the wide pair is split whichever index its cluster has (the two layouts order them both
    ways); taking splits in index order splits the close pair in one of them."""
    rng = np.random.default_rng(4)
    wide = [np.array([0.0, 0.0]), np.array([0.0, 6.0])]
    close = [np.array([20.0, 0.0]), np.array([20.0, 1.6])]
    groups = wide + close if wide_first else close + wide
    X = np.concatenate([g + rng.normal(0, 0.3, (200, 2)) for g in groups])
    r = xmeans(X, k_min=2, k_max=3, seed=0)
    found = sorted(map(tuple, np.round(r.centres)))
    assert found == [(0.0, 0.0), (0.0, 6.0), (20.0, 1.0)], r.centres
    assert len(xmeans(X, k_min=2, k_max=4, seed=0).centres) == 4


def test_a_curve_shaped_cloud_is_split_until_the_cap():
    """2,000 points along a smooth curve (as a trajectory's visited states are), 1 cm of noise:
    every split of a piece of the curve into two shorter pieces raises the BIC, so X-means keeps
    splitting, each model's BIC above the last, to whatever cap it is given."""
    rng = np.random.default_rng(0)
    t = rng.uniform(0, 1, 2000)
    X = np.column_stack([t, np.sin(3 * t), 0.3 * t**2]) + rng.normal(0, 0.01, (2000, 3))
    for cap in (6, 16):
        r = xmeans(X, k_max=cap, seed=0)
        scores = [b for _, b in r.path]
        assert len(r.centres) == cap and r.path[-1][0] == cap
        assert all(b > a for a, b in zip(scores, scores[1:], strict=False))
