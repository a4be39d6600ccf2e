"""Policy compression (sec. 4): run the greedy learned policy, label every visited state with its
v_target, cluster (d, phi, h, v) with X-means, and keep the cluster means and mean velocities;
then choose how many clusters to keep by the time they cost.

Normalization: d, phi, h by their discretization ranges (those of the learned policy's RBF grid),
into [0, 1], as in the paper; v by the range of the action set, into [0, v_weight]. The runtime
looks up only (d, phi, h), so v's weight sets how far a cluster may reach across states for the
sake of one velocity: at 1 (the paper's [0, 1]) X-means splits states of like (d, phi, h) by v,
and the nearest mean in (d, phi, h) then often belongs to a slow cluster (docs/choices.md: 0.5
was chosen on worlds 101..200). h can be stretched too, into [0, h_weight] (default 1): the lookup
then weighs entropy differences more, so the boundaries between the clusters' cells turn to
follow the policy's entropy thresholds (docs/research/midpoint.md). It is folded into the
stored scale of h, so the lookup (Python and C) is unchanged.

phi is an angle, periodic as in the learner's RBF grid: it is clustered on the circle (as the
point (cos, sin) of 2 pi phi_n, over 2 pi so that small differences keep their size), each
cluster's phi is the circular mean, and the lookup measures phi differences the shorter way round.

How many clusters: X-means on these samples splits every cluster the cap leaves room for (the
samples lie along trajectories; see trainer/xmeans.py), so K is chosen by measurement: for
K = 1, 2, ... up to `max_clusters`, the best-BIC model with at most K clusters is evaluated on
validation worlds (seeds disjoint from the sampled worlds, and from those a report uses), and the
smallest K whose mean time is within `tolerance` of the full learned policy's on the same worlds,
at the same success rate, is kept. `clusters` fixes K instead.
One sample per policy decision (every policy.decision_period).
"""

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from blurnav.runtime_py.policies import PolicyError
from blurnav.runtime_py.policies.artifact import write_artifact
from blurnav.runtime_py.policies.clusters import (
    CLUSTER_FORMAT,
    CLUSTER_VERSION,
    MAX_CLUSTERS,
    ClusterPolicy,
)
from blurnav.runtime_py.policies.learned import LearnedPolicy
from blurnav.sim.scenario import Scenario
from blurnav.trainer.cgen import policy_header, write_header
from blurnav.trainer.config import Config
from blurnav.trainer.evaluate import EvalSummary, run_many, summarize
from blurnav.trainer.loop import run_episode
from blurnav.trainer.stats import paired
from blurnav.trainer.xmeans import xmeans

__all__ = ["MIN_SAMPLES", "Candidate", "collect_samples", "compress", "table_sizes"]

MIN_SAMPLES = 20
TWO_PI = 2.0 * math.pi


def collect_samples(
    cfg: Config, scenario: Scenario, policy, episodes: int, seed: int, runtime: str = "py"
):
    """(d, phi, h) and v_target at every decision of `episodes` greedy episodes (seeds seed+i)."""
    X, v = [], []
    n = cfg.decision_ticks
    for s in range(seed, seed + episodes):
        tr = run_episode(cfg, scenario, policy, s, record=True, runtime=runtime).trace
        X.append(np.column_stack([tr["d"], tr["phi"], tr["h"]])[::n])
        v.append(tr["v"][::n])
    if not X:
        return np.empty((0, 3)), np.empty(0)
    return np.concatenate(X), np.concatenate(v)


def _embed(X, v, offset, scale, v_lo, v_span, v_weight) -> np.ndarray:
    """Samples in the clustered space: d_n, phi_n on the circle (two columns), h_n, v_n."""
    n = (X - offset) * scale
    a = 2.0 * math.pi * n[:, 1]
    return np.column_stack(
        [n[:, 0], np.cos(a) / TWO_PI, np.sin(a) / TWO_PI, n[:, 2], v_weight * (v - v_lo) / v_span]
    )


def _cluster_means(Z: np.ndarray, v: np.ndarray, labels: np.ndarray):
    """Per non-empty cluster: the normalized (d, phi, h) mean, phi's the circular mean in [0, 1),
    its mean v and its sample count."""
    means, vel, counts = [], [], []
    for j in np.unique(labels):
        z = Z[labels == j]
        phi = (math.atan2(z[:, 2].mean(), z[:, 1].mean()) / (2.0 * math.pi)) % 1.0
        means.append([z[:, 0].mean(), phi, z[:, 3].mean()])
        vel.append(v[labels == j].mean())
        counts.append(int(len(z)))
    return np.array(means, dtype=np.float32), np.array(vel, dtype=np.float32), counts


@dataclass(frozen=True)
class Candidate:
    clusters: int
    time_s: float
    success: float
    ratio: float
    """mean time / the full learned policy's on the same validation worlds"""
    p_paired: float
    p_wilcoxon: float


def compress(
    cfg: Config,
    scenario: Scenario,
    policy_path: str | Path,
    out: str | Path,
    header: str | Path | None,
    command: str,
    episodes: int = 100,
    seed: int = 1,
    max_clusters: int = 8,
    v_weight: float = 0.5,
    h_weight: float = 1.0,
    clusters: int | None = None,
    tolerance: float = 0.01,
    validation_seed: int = 1001,
    validation_episodes: int = 100,
    workers: int = 1,
    runtime: str = "py",
    progress: bool = False,
) -> tuple[dict, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Compress a learned policy; write the cluster policy (JSON) and, if given, the C header.

    Returns the cluster-policy document (its "selection" says which K was kept and why) and the
    samples behind it: states (n x 3), their v_target (n) and cluster labels (n), for plots.
    """
    if not (v_weight > 0 and np.isfinite(v_weight)):
        raise ValueError(f"compress: v_weight must be a finite number > 0, got {v_weight!r}")
    if not (h_weight > 0 and np.isfinite(h_weight)):
        raise ValueError(f"compress: h_weight must be a finite number > 0, got {h_weight!r}")
    if not (tolerance >= 0 and np.isfinite(tolerance)):
        raise ValueError(f"compress: tolerance must be a finite number >= 0, got {tolerance!r}")
    if not 1 <= max_clusters <= MAX_CLUSTERS:
        raise ValueError(f"compress: max_clusters must be in 1..{MAX_CLUSTERS}, got {max_clusters}")
    if clusters is not None and not 1 <= clusters <= MAX_CLUSTERS:
        raise ValueError(f"compress: clusters must be in 1..{MAX_CLUSTERS}, got {clusters}")
    if validation_episodes < 2:
        raise ValueError(f"compress: needs >= 2 validation episodes, got {validation_episodes}")
    sampled = range(seed, seed + episodes)
    validation = range(validation_seed, validation_seed + validation_episodes)
    if sampled.start < validation.stop and validation.start < sampled.stop:
        raise ValueError(
            f"compress: the validation worlds {validation.start}..{validation.stop - 1} overlap "
            f"the sampled worlds {sampled.start}..{sampled.stop - 1}; choose another seed"
        )
    outputs = [Path(out)] + ([Path(header)] if header is not None else [])
    for o in outputs:
        if o.resolve() == Path(policy_path).resolve():
            raise ValueError(f"compress: {o} is the learned policy itself; name another output")
    if len(outputs) == 2 and outputs[0].resolve() == outputs[1].resolve():
        raise ValueError(f"compress: the cluster policy and the header are both {out}")
    learned = LearnedPolicy.load(policy_path)  # refuses anything that is not a learned policy
    source = json.loads(Path(policy_path).read_text())
    X, v = collect_samples(cfg, scenario, learned, episodes, seed, runtime)
    if len(X) < MIN_SAMPLES:
        raise PolicyError(f"compress: {len(X)} samples, need at least {MIN_SAMPLES} to cluster")
    g = learned.grid
    offset = g.lows
    scale = np.array([1.0, 1.0, h_weight]) / (g.highs - g.lows)
    acts = np.array(learned.actions)
    v_lo, v_span = acts.min(), max(acts.max() - acts.min(), 1e-9)
    Z = _embed(X, v, offset, scale, v_lo, v_span, v_weight)
    off32, scale32 = np.asarray(offset, np.float32), np.asarray(scale, np.float32)

    seeds = list(validation)

    def scored(policy) -> EvalSummary:
        rs = run_many(cfg, scenario, policy, seeds, workers, progress, runtime=runtime)
        return summarize(getattr(policy, "spec", "policy"), scenario, validation_seed, rs)

    full = scored(learned)
    tried: dict[int, tuple] = {}
    candidates: list[Candidate] = []
    chosen = None
    for cap in [clusters] if clusters is not None else range(1, max_clusters + 1):
        res = xmeans(Z, k_min=1, k_max=cap, seed=seed)
        means, vel, counts = _cluster_means(Z, v, res.labels)
        k = len(vel)
        if k in tried:  # the cap did not bind: the same best-BIC model as a smaller cap
            continue
        ev = scored(ClusterPolicy(off32, scale32, means, vel, f"clusters(K={k})"))
        pr = paired(ev.times_s, full.times_s)
        c = Candidate(k, ev.time_mean_s, ev.success_rate, pr.ratio, pr.p, pr.p_wilcoxon)
        tried[k] = (res, means, vel, counts)
        candidates.append(c)
        if clusters is None and c.ratio <= 1.0 + tolerance and c.success >= full.success_rate:
            chosen = c
            break
    if clusters is not None:
        chosen = candidates[0]
        reason = f"--clusters {clusters}: as asked"
    elif chosen is not None:
        reason = (
            f"the smallest K within {100 * tolerance:g} % of the full policy on the validation "
            f"worlds at its success rate"
        )
    else:
        chosen = min(candidates, key=lambda c: (c.success < full.success_rate, c.ratio))
        reason = (
            f"no K <= {max_clusters} came within {100 * tolerance:g} % of the full policy; kept "
            f"the fastest"
        )
    res, means, vel, counts = tried[chosen.clusters]
    doc = {
        "format": CLUSTER_FORMAT,
        "format_version": CLUSTER_VERSION,
        "source_policy_sha256": source["sha256"],
        "episodes": episodes,
        "seed": seed,
        "samples": len(X),
        "v_weight": v_weight,
        "h_weight": h_weight,
        "bic": res.bic,
        "selection": {
            "reason": reason,
            "tolerance": tolerance,
            "max_clusters": max_clusters,
            "validation_seed": validation_seed,
            "validation_episodes": validation_episodes,
            "runtime": runtime,
            "full_time_s": full.time_mean_s,
            "full_success": full.success_rate,
            "chosen": chosen.clusters,
            "candidates": [asdict(c) for c in candidates],
        },
        "offset": off32.tolist(),
        "scale": scale32.tolist(),
        "means": means.tolist(),
        "velocities": vel.tolist(),
        "counts": counts,
    }
    if header is not None:
        # refuse bad data or an unusable folder before writing anything
        policy_header(dict(doc, sha256="0" * 64), command)
        Path(header).parent.mkdir(parents=True, exist_ok=True)
    doc["sha256"] = write_artifact(doc, out)
    if header is not None:
        write_header(policy_header(doc, command), header)
    labels = np.unique(res.labels, return_inverse=True)[1]
    return doc, (X, v, labels)


def table_sizes(learned: LearnedPolicy, clusters: int) -> dict:
    """Bytes of the full RBF weight table (float32), the paper's hand-reduced 120-entry table
    (one float32 velocity per entry) and the cluster header's data (float32 offset, scale,
    means, velocities)."""
    return {
        "rbf_weights": 4 * learned.weights.size,
        "hand_reduced_120": 4 * 10 * 3 * 4,
        "cluster_data": 4 * (3 + 3 + 3 * clusters + clusters),
    }
