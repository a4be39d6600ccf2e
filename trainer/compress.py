"""Policy compression (sec. 4): run the greedy learned policy, label every visited state with its
v_target, cluster (d, phi, h, v) with X-means, and keep the cluster means and mean velocities.

Normalization: d, phi, h by their discretization ranges (those of the learned policy's RBF grid),
into [0, 1], as in the paper; v by the range of the action set, into [0, v_weight]. The runtime
looks up only (d, phi, h), so v's weight sets how far a cluster may reach across states for the
sake of one velocity: at 1 (the paper's [0, 1]) X-means splits states of like (d, phi, h) by v,
and the nearest mean in (d, phi, h) then often belongs to a slow cluster (docs/choices.md: 0.5
was chosen on worlds 101..200). h can be stretched too, into [0, h_weight] (default 1): the lookup
then weighs entropy differences more, so the boundaries between the clusters' cells turn to
follow the policy's entropy thresholds (docs/research/midpoint.md). It is folded into the
stored scale of h, so the lookup (Python and C) is unchanged.
One sample per policy decision (every policy.decision_period).
"""

import json
from pathlib import Path

import numpy as np

from blurnav.runtime_py.policies import PolicyError
from blurnav.runtime_py.policies.artifact import write_artifact
from blurnav.runtime_py.policies.clusters import CLUSTER_FORMAT, CLUSTER_VERSION
from blurnav.runtime_py.policies.learned import LearnedPolicy
from blurnav.sim.scenario import Scenario
from blurnav.trainer.cgen import policy_header, write_header
from blurnav.trainer.config import Config
from blurnav.trainer.loop import run_episode
from blurnav.trainer.xmeans import xmeans

__all__ = ["MIN_SAMPLES", "collect_samples", "compress", "table_sizes"]

MIN_SAMPLES = 20


def collect_samples(cfg: Config, scenario: Scenario, policy, episodes: int, seed: int):
    """(d, phi, h) and v_target at every decision of `episodes` greedy episodes (seeds seed+i)."""
    X, v = [], []
    n = cfg.decision_ticks
    for s in range(seed, seed + episodes):
        tr = run_episode(cfg, scenario, policy, s, record=True).trace
        X.append(np.column_stack([tr["d"], tr["phi"], tr["h"]])[::n])
        v.append(tr["v"][::n])
    if not X:
        return np.empty((0, 3)), np.empty(0)
    return np.concatenate(X), np.concatenate(v)


def compress(
    cfg: Config,
    scenario: Scenario,
    policy_path: str | Path,
    out: str | Path,
    header: str | Path | None,
    command: str,
    episodes: int = 100,
    seed: int = 1,
    k_max: int = 12,
    v_weight: float = 0.5,
    h_weight: float = 1.0,
) -> tuple[dict, tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Compress a learned policy; write the cluster policy (JSON) and, if given, the C header.

    Returns the cluster-policy document and the samples behind it: states (n x 3), their
    v_target (n) and cluster labels (n), for plots.
    """
    if not (v_weight > 0 and np.isfinite(v_weight)):
        raise ValueError(f"compress: v_weight must be a finite number > 0, got {v_weight!r}")
    if not (h_weight > 0 and np.isfinite(h_weight)):
        raise ValueError(f"compress: h_weight must be a finite number > 0, got {h_weight!r}")
    outputs = [Path(out)] + ([Path(header)] if header is not None else [])
    for o in outputs:
        if o.resolve() == Path(policy_path).resolve():
            raise ValueError(f"compress: {o} is the learned policy itself; name another output")
    if len(outputs) == 2 and outputs[0].resolve() == outputs[1].resolve():
        raise ValueError(f"compress: the cluster policy and the header are both {out}")
    learned = LearnedPolicy.load(policy_path)  # refuses anything that is not a learned policy
    source = json.loads(Path(policy_path).read_text())
    X, v = collect_samples(cfg, scenario, learned, episodes, seed)
    if len(X) < MIN_SAMPLES:
        raise PolicyError(f"compress: {len(X)} samples, need at least {MIN_SAMPLES} to cluster")
    g = learned.grid
    offset = g.lows
    scale = np.array([1.0, 1.0, h_weight]) / (g.highs - g.lows)
    acts = np.array(learned.actions)
    v_lo, v_span = acts.min(), max(acts.max() - acts.min(), 1e-9)
    Z = np.column_stack([(X - offset) * scale, v_weight * (v - v_lo) / v_span])
    res = xmeans(Z, k_min=1, k_max=k_max, seed=seed)
    keep = [j for j in range(len(res.centres)) if np.any(res.labels == j)]
    means = np.array([Z[res.labels == j, :3].mean(axis=0) for j in keep], dtype=np.float32)
    vel = np.array([v[res.labels == j].mean() for j in keep], dtype=np.float32)
    counts = [int(np.sum(res.labels == j)) for j in keep]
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
        "offset": np.asarray(offset, dtype=np.float32).tolist(),
        "scale": np.asarray(scale, dtype=np.float32).tolist(),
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
    return doc, (X, v, res.labels)


def table_sizes(learned: LearnedPolicy, clusters: int) -> dict:
    """Bytes of the full RBF weight table (float32), the paper's hand-reduced 120-entry table
    (one float32 velocity per entry) and the cluster header's data (float32 offset, scale,
    means, velocities)."""
    return {
        "rbf_weights": 4 * learned.weights.size,
        "hand_reduced_120": 4 * 10 * 3 * 4,
        "cluster_data": 4 * (3 + 3 + 3 * clusters + clusters),
    }
