"""X-means (Pelleg & Moore 2000) on top of scikit-learn's KMeans, with the BIC of eq. 12.

The model of K clusters on R points in M dimensions is a mixture of spherical Gaussians with one
shared variance and hard assignments, the mixing weight of cluster j being R_j / R:

    log-likelihood  l = sum_j R_j log(R_j / R) - (R M / 2) log(2 pi s2) - M (R - K) / 2
    variance        s2 = SSE / (M (R - K))   (per dimension; SSE = sum of squared distances)
    parameters      p = (K - 1) + K M + 1    (weights, means, the variance)
    BIC             = l - (p / 2) log R      (the penalty counted once for the whole model)

(The middle term of l is the Gaussian normalizer; the last is -SSE / (2 s2) with s2 inserted.)
Pitfalls avoided: the penalty is not counted once per cluster; s2 is floored at `min_variance`
so duplicate points do not give log 0; every KMeans call and every split is seeded, so the same
data and seed give the same clusters.

Algorithm (Pelleg & Moore, sec. 3): start from k_min clusters; repeat (1) improve-params: KMeans
from the current centres, and note the model's BIC; (2) improve-structure: split each cluster into
two (2-means on its points, started at the centre +- its principal direction) and keep the splits
where the children's BIC beats the parent's, both computed on the parent's points. When more
splits win than k_max leaves room for, the largest BIC gains are taken first. Stop when no split
wins or k_max is reached, and return the model of best BIC among all those visited (not the last).

What K means here: on data with structure at every scale, such as the visited states of a
trajectory (a curve through the space, cut into pieces by any number of centres), every split
raises the BIC once there are a few thousand points, and X-means then runs to k_max: the cap,
not the criterion, sets K. On well-separated blobs it stops at their number
(tests/test_xmeans.py shows both).
"""

import math
from dataclasses import dataclass

import numpy as np
from sklearn.cluster import KMeans

__all__ = ["XMeansResult", "bic", "xmeans"]


def bic(X: np.ndarray, labels: np.ndarray, centres: np.ndarray, min_variance: float = 1e-6):
    """BIC of the hard-assignment spherical-Gaussian model (see the module docstring)."""
    X = np.asarray(X, dtype=float)
    R, M = X.shape
    K = len(centres)
    if R <= K:
        return -math.inf
    sse = float(np.sum((X - centres[labels]) ** 2))
    s2 = max(sse / (M * (R - K)), min_variance)
    counts = np.bincount(labels, minlength=K)
    counts = counts[counts > 0]
    loglik = float(np.sum(counts * np.log(counts / R)))
    loglik -= 0.5 * R * M * math.log(2.0 * math.pi * s2)
    loglik -= 0.5 * sse / s2
    p = (K - 1) + K * M + 1
    return loglik - 0.5 * p * math.log(R)


@dataclass(frozen=True)
class XMeansResult:
    centres: np.ndarray
    labels: np.ndarray
    bic: float
    path: tuple[tuple[int, float], ...] = ()
    """(K, BIC) of every model improve-params produced, in order; the result is the best."""


def _kmeans(X, init, seed):
    km = KMeans(n_clusters=len(init), init=init, n_init=1, random_state=seed, max_iter=300)
    km.fit(X)
    return km.cluster_centers_, km.labels_


def _split(points: np.ndarray, centre: np.ndarray, seed: int):
    """Two children of one cluster: 2-means started along the cluster's principal direction."""
    if len(np.unique(points, axis=0)) < 2:
        return None
    d = points - centre
    _, s, vt = np.linalg.svd(d, full_matrices=False)
    spread = s[0] / math.sqrt(len(points)) if len(points) > 1 else 0.0
    if spread == 0.0:
        return None
    off = vt[0] * spread
    return _kmeans(points, np.array([centre + off, centre - off]), seed)


def _winning_splits(X, centres, labels, seed, min_variance) -> list[tuple[float, int, np.ndarray]]:
    """(BIC gain, cluster index, the two child centres) of every split that raises the BIC on
    the parent's points, largest gain first (ties by index)."""
    wins = []
    for j, c in enumerate(centres):
        pts = X[labels == j]
        child = _split(pts, c, seed) if len(pts) >= 4 else None
        if child is None:
            continue
        cc, cl = child
        parent = bic(pts, np.zeros(len(pts), dtype=int), c[None, :], min_variance)
        gain = bic(pts, cl, cc, min_variance) - parent
        if gain > 0:
            wins.append((gain, j, cc))
    wins.sort(key=lambda w: (-w[0], w[1]))
    return wins


def xmeans(
    X: np.ndarray, k_min: int = 1, k_max: int = 20, seed: int = 0, min_variance: float = 1e-6
) -> XMeansResult:
    """Cluster X (R x M), choosing the number of clusters in [k_min, k_max] by BIC: the best-BIC
    model X-means visits (see the module docstring)."""
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or len(X) < 2:
        raise ValueError(f"xmeans needs a 2-D array of at least 2 points, got shape {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError("xmeans: data hold a non-finite value")
    if not 1 <= k_min <= k_max:
        raise ValueError(f"xmeans needs 1 <= k_min <= k_max, got {k_min}, {k_max}")
    if len(np.unique(X, axis=0)) < k_min:
        raise ValueError(f"xmeans: fewer distinct points than k_min = {k_min}")
    km = KMeans(n_clusters=k_min, n_init=10, random_state=seed).fit(X)
    centres = km.cluster_centers_
    best, path = None, []
    while True:
        centres, labels = _kmeans(X, centres, seed)  # improve-params
        score = bic(X, labels, centres, min_variance)
        path.append((len(centres), score))
        if best is None or score > best[2]:
            best = (centres, labels, score)
        room = k_max - len(centres)
        wins = _winning_splits(X, centres, labels, seed, min_variance) if room > 0 else []
        if not wins:  # improve-structure found nothing to split, or k_max is reached
            break
        split = {j: cc for _, j, cc in wins[:room]}
        centres = np.array([c for j, c0 in enumerate(centres) for c in split.get(j, [c0])])
    return XMeansResult(best[0], best[1], best[2], tuple(path))
