"""Policy compression (sec. 4): run the greedy learned policy, label every visited state with its
v_target, cluster (d, phi, h, v) with X-means, and keep the cluster means and mean velocities;
then choose how many clusters to keep by the time they cost.

Normalization: d, phi, h clamped to their discretization ranges (those of the learned policy's RBF
grid, which clamps them too), then scaled into [0, 1], as in the paper; v by the range of the
action set, into [0, v_weight]. The runtime looks up only (d, phi, h), so v's weight sets how far a
cluster may reach across states for the sake of one velocity: at 1 (the paper's [0, 1]) X-means
splits states of like (d, phi, h) by v, and the nearest mean in (d, phi, h) then often belongs to a
slow cluster (docs/choices.md: 0.5 was chosen on worlds 101..200). h can be stretched too, into [0,
h_weight] (default 1): the lookup then weighs entropy differences more, so the boundaries between
the clusters' cells turn to follow the policy's entropy thresholds (docs/research/midpoint.md). It
is folded into the stored scale of h, so the lookup (Python and C) is unchanged.

phi is an angle, periodic as in the learner's RBF grid: it is clustered on the circle (as the
point (cos, sin) of 2 pi phi_n, over 2 pi so that small differences keep their size), each
cluster's phi is the circular mean, and the lookup measures phi differences the shorter way round.

Refinement (refine="q_regret", the default): X-means places the means by where the samples
lie, not by where the policy's velocity changes, and a few nearest-mean cells then cut the
entropy threshold at the wrong places (`make compression`: X-means alone leaves 14-centre
policies 1.033 x slower on held-out worlds, up to 1.156 x). So each X-means model is then
refined against the learned policy itself: every sample's Q-regret (max_a Q(s, a) - Q(s, a'),
from the learned Q-function, for each action a') says what choosing a' there costs; each
cluster's velocity is the action of least summed regret over the samples it looks up, and a
deterministic pattern search moves the means (steps REFINE_STEPS in the normalized lookup space)
while that sum falls. The lookup, the file and the C runtime are unchanged; the velocities are
then actions.
refine="none" keeps X-means' means and mean velocities (the paper's).

Tuning (tune_episodes > 0, what make compress ships): the Q-regret is the learned policy's own
judgement, and where it learned cautious (far states, docs/research/building.md) the clusters
inherit that caution. So the kept model is then tuned on the time it takes: a coordinate search
(see tune) over each cluster's velocity (the neighbouring actions) and the d and h of its mean,
judged by the geometric mean time of `tune_episodes` episodes on tuning worlds (seeds
tune_seed.., apart from the sampled, validation and reported worlds), run on `runtime`, at no
lower success, within `tune_evaluations` policies. The tuned model is kept only if it is no
slower on the validation worlds than the untuned one at no lower success; the file says how many
policies were tried and what was kept.

How many clusters: X-means on these samples splits every cluster the cap leaves room for (the
samples lie along trajectories; see trainer/xmeans.py), so K is chosen by measurement: for
K = 1, 2, ... up to `max_clusters`, the best-BIC model with at most K clusters is evaluated on
validation worlds (seeds disjoint from the sampled worlds, and from those a report uses), and the
smallest K whose mean time is within `tolerance` of the full learned policy's on the same worlds,
at the same success rate, is kept. `clusters` fixes K instead. A K that fails more validation
episodes than the full policy cannot be kept, so it stops there (its row says after how many
episodes); if no K is kept that way, those stopped run all the validation worlds before the
fastest is chosen, so the choice is that of full evaluations.
One sample per policy decision (every policy.decision_period).

The state it clusters is the one the policy reads: a policy learned with learning.room reads h
against the leg's room (the samples are those features), and one learned with learning.last_leg
tells the destination's leg from the legs before it, so each of the two is clustered apart (the
same cap for both; K counts both) and the lookup searches the set of the state's leg. The
samples come from the worlds the policy learned over: a scenario, or its families' generated
worlds (world seed+i of each, disjoint from the learning episodes' worlds, whose seeds are drawn
by trainer.train.episode_seed).
"""

import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from blurnav.protocol.inputs import load_json
from blurnav.runtime_py.features import Features
from blurnav.runtime_py.policies import PolicyError
from blurnav.runtime_py.policies.artifact import write_artifact
from blurnav.runtime_py.policies.clusters import (
    CLUSTER_FORMAT,
    CLUSTER_VERSION,
    MAX_CLUSTERS,
    TWO_PI_F32,
    ClusterPolicy,
    wrapped_size,
)
from blurnav.runtime_py.policies.learned import LearnedPolicy
from blurnav.sim.generator import world_for
from blurnav.sim.scenario import Scenario
from blurnav.trainer.cgen import policy_header, write_header
from blurnav.trainer.config import Config
from blurnav.trainer.evaluate import EvalSummary, run_many, scored_times, summarize, worlds_name
from blurnav.trainer.loop import run_episode
from blurnav.trainer.stats import paired
from blurnav.trainer.xmeans import xmeans

__all__ = [
    "MIN_SAMPLES",
    "REFINE",
    "REFINE_STEPS",
    "Candidate",
    "cells",
    "collect_samples",
    "compress",
    "q_regret",
    "refine",
    "table_sizes",
    "tune",
]

MIN_SAMPLES = 20
TWO_PI = 2.0 * math.pi
REFINE = ("q_regret", "none")
REFINE_STEPS = (0.2, 0.1, 0.05, 0.02, 0.01)
"""The refinement's step sizes, largest first, in the normalized lookup space (d and phi span
1, h spans h_weight)."""
REFINE_SWEEPS = 50
"""At most this many sweeps over the clusters per step size (a sweep that improves nothing ends
the step size earlier)."""
REJECT_CHUNK = 10
"""Validation episodes a candidate runs between checks of its failures."""
TUNE_STEPS = (0.2, 0.1)
"""The tuning's steps of a mean's d and h, largest first, in the normalized lookup space."""


def _samples_of(cfg: Config, scenario, policy, s: int, runtime: str):
    """(d, phi, h), the last-leg flag and v_target at every decision of episode s."""
    n = cfg.decision_ticks
    tr = run_episode(cfg, world_for(scenario, s), policy, s, record=True, runtime=runtime).trace
    return (
        np.column_stack([tr["d"], tr["phi"], tr["h"]])[::n],
        np.asarray(tr["last"], dtype=bool)[::n],
        tr["v"][::n],
    )


def collect_samples(
    cfg: Config, scenario, policy, episodes: int, seed: int, runtime: str = "py", workers: int = 1
):
    """(d, phi, h), the last-leg flag and v_target at every decision of `episodes` greedy
    episodes (seeds seed+i) on `scenario` or, for families, on world seed+i of each
    (sim.generator.world_for); in seed order on `workers` processes (the same for any number)."""
    seeds = range(seed, seed + episodes)
    if not seeds:
        return np.empty((0, 3)), np.empty(0, dtype=bool), np.empty(0)
    if workers <= 1:
        parts = [_samples_of(cfg, scenario, policy, s, runtime) for s in seeds]
    else:
        from joblib import Parallel, delayed

        parts = Parallel(n_jobs=workers)(
            delayed(_samples_of)(cfg, scenario, policy, s, runtime) for s in seeds
        )
    X, last, v = zip(*parts, strict=True)
    return np.concatenate(X), np.concatenate(last), np.concatenate(v)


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


def q_regret(learned: LearnedPolicy, X: np.ndarray, last=None) -> np.ndarray:
    """n x A: at each sample (d, phi, h) (heading for the destination where `last`, default
    all), what the learned Q-function says each action loses against the greedy one (0 for the
    greedy action, >= 0 for the others)."""
    if len(X) == 0:
        return np.empty((0, len(learned.actions)))
    last = np.ones(len(X), dtype=bool) if last is None else last
    Q = np.array([learned.q(Features(*x, bool(f))) for x, f in zip(X, last, strict=True)])
    return Q.max(axis=1, keepdims=True) - Q


def distances(N: np.ndarray, means: np.ndarray, period: np.float32) -> np.ndarray:
    """n x K squared distances of normalized samples (float32) to the means as the runtime
    computes them: phi the shorter way round `period`, summed in the C loop's order."""
    diff = N[:, None, :] - means[None, :, :]
    diff[..., 1] = wrapped_size(diff[..., 1], period)
    sq = diff * diff
    return (sq[..., 0] + sq[..., 1]) + sq[..., 2]


def cells(N: np.ndarray, means: np.ndarray, period: np.float32) -> np.ndarray:
    """The nearest mean of each normalized sample (n x 3, float32) as the runtime looks it up."""
    return np.argmin(distances(N, means, period), axis=1)


def _set_lookup(N, last, means, period, last_count):
    """Within each sample's cluster set (the first `last_count` means for the samples heading
    for the destination, the others for the rest; last_count None: one set): its nearest mean,
    and the squared distances to the nearest and the second nearest (inf with one mean)."""
    parts = [(np.ones(len(N), dtype=bool), 0, len(means))]
    if last_count is not None:
        parts = [(last, 0, last_count), (~last, last_count, len(means))]
    c = np.zeros(len(N), dtype=int)
    d1, d2 = np.zeros(len(N)), np.full(len(N), np.inf)
    for rows, lo, hi in parts:
        if not rows.any():
            continue
        d = distances(N[rows], means[lo:hi], period)
        c[rows] = lo + d.argmin(axis=1)
        two = np.partition(d, 1, axis=1)[:, :2] if hi - lo > 1 else d[:, :1]
        d1[rows] = two[:, 0]
        if hi - lo > 1:
            d2[rows] = two[:, 1]
    return c, d1, d2


def _set_cells(N, last, means, period, last_count) -> np.ndarray:
    """cells() within each sample's cluster set (see _set_lookup)."""
    return _set_lookup(N, last, means, period, last_count)[0]


def refine(
    N: np.ndarray,
    regret: np.ndarray,
    period: np.float32,
    means: np.ndarray,
    steps=REFINE_STEPS,
) -> tuple[np.ndarray, np.ndarray, float]:
    """Pattern search on the summed regret of the nearest-mean lookup. For given means each
    cluster's action is the one of least summed regret over its cell (so a move is judged with
    the velocities it calls for); per cluster, each mean coordinate is tried one step up and
    down, and a change that lowers the sum is kept; sweeps repeat until none does, then the next,
    smaller step. Deterministic; never ends above where it started. Returns (means, action
    indices, summed regret)."""
    k, n_actions = len(means), regret.shape[1]

    def best_actions(m):
        c = cells(N, m, period)  # per action, the samples' regret summed by cell, in order
        per_cell = np.stack(
            [np.bincount(c, weights=regret[:, a], minlength=k) for a in range(n_actions)], axis=1
        )
        return per_cell.argmin(axis=1), float(per_cell.min(axis=1).sum())

    means = np.array(means, dtype=np.float32)
    action, best = best_actions(means)
    for step in steps:
        for _ in range(REFINE_SWEEPS):
            improved = False
            for j in range(k):
                for dim in range(3):
                    for sign in (1.0, -1.0):
                        m = means.copy()
                        m[j, dim] += np.float32(sign * step)
                        if dim == 1:
                            m[j, 1] %= period
                        a, c = best_actions(m)
                        if c < best:
                            best, means, action, improved = c, m, a, True
            if not improved:
                break
    return means, action, best


def tune(
    cost, means: np.ndarray, vel: np.ndarray, actions, budget: int, steps=TUNE_STEPS, on_keep=None
):
    """Coordinate search on measured episodes. `cost(means, vel)` -> (score, success), lower
    score better (the mean log time). Per cluster in turn: its velocity to the next slower and the
    next faster action, its mean's d and h one step up and down; the first change that lowers the
    score at no lower success is kept and the search goes on from it; sweeps repeat until one
    keeps nothing, then the next smaller step. Stops after `budget` evaluations (the start counts
    one). Deterministic given cost. `on_keep()`, if given, is called after the start and after
    each change kept, before the next evaluation (the cost's last call is then the kept one).
    Returns (means, vel, {"evaluations", "start", "score", "kept"}: the scores and each kept
    change in words)."""
    acts = np.sort(np.unique(np.asarray(actions, dtype=np.float32)))
    means, vel = np.array(means, dtype=np.float32), np.array(vel, dtype=np.float32)
    best, success = cost(means, vel)
    if on_keep is not None:
        on_keep()
    log = {"evaluations": 1, "start": best, "score": best, "kept": []}

    def moves(j, step):
        i = int(np.abs(acts - vel[j]).argmin())
        for k in (i - 1, i + 1):
            if 0 <= k < len(acts) and acts[k] != vel[j]:
                v = vel.copy()
                v[j] = acts[k]
                yield means, v, f"v[{j}] {vel[j]:g} -> {acts[k]:g} m/s"
        for dim, name in ((0, "d"), (2, "h")):
            for sign in (1.0, -1.0):
                m = means.copy()
                m[j, dim] += np.float32(sign * step)
                yield m, vel, f"mean[{j}].{name} {sign * step:+g}"

    for step in steps:
        for _ in range(REFINE_SWEEPS):
            kept = False
            for j in range(len(vel)):
                for m, v, what in list(moves(j, step)):
                    if log["evaluations"] >= budget:
                        return means, vel, log
                    score, s = cost(m, v)
                    log["evaluations"] += 1
                    if score < best and s >= success:
                        best, success, means, vel, kept = score, s, m, v, True
                        log["score"] = best
                        log["kept"].append(what)
                        if on_keep is not None:
                            on_keep()
            if not kept:
                break
    return means, vel, log


class _Recorded:
    """A cluster policy that keeps the state and velocity of every decision it makes, looked up
    as the navigator would look it up (in C on the C runtime)."""

    def __init__(self, policy: ClusterPolicy, runtime: str):
        self.policy, self.runtime = policy, runtime
        self.spec, self.room, self.goal_distance = policy.spec, policy.room, policy.goal_distance
        self.seen = policy.seen
        self.rows: list[tuple] = []
        self._lookup = None

    def __call__(self, f: Features) -> float:
        if self._lookup is None:
            from blurnav.runtime_py.c_core import CClusterPolicy

            self._lookup = CClusterPolicy(self.policy) if self.runtime == "c" else self.policy
        v = self._lookup(f)
        self.rows.append((f.d, f.phi, f.h, f.last, v))
        return v


def _tuning_episode(cfg: Config, scenario, policy: ClusterPolicy, seed: int, runtime: str):
    """One tuning episode: its result and the states, leg flags and velocities of its
    decisions."""
    rec = _Recorded(policy, runtime)
    r = run_episode(cfg, world_for(scenario, seed), rec, seed, runtime=runtime)
    rows = np.array([x[:3] for x in rec.rows], dtype=np.float64).reshape(-1, 3)
    last = np.array([x[3] for x in rec.rows], dtype=bool)
    return r, rows, last, np.array([x[4] for x in rec.rows], dtype=np.float64)


TIE = 1e-6
"""Squared lookup distances closer than this (relative) to another cluster's count as a tie: the
runtime might pick either, so the episode is run again."""


class _Replays:
    """The tuning's cost: the geometric mean time and the success of the tuning episodes, where
    an episode is run again only if the changed clusters would make another decision somewhere
    along it. Every decision of the last kept policy's episodes is stored (its state and the
    velocity chosen); where the new lookup gives each of them the same velocity, and no state
    lies on a tie between two clusters, the episode's decisions, hence its whole run (the seed
    fixes every draw), are the same, and its result is taken as it was."""

    def __init__(self, cfg, scenario, seeds, workers, runtime, normalize, period, k_last):
        self.cfg, self.scenario, self.seeds = cfg, scenario, list(seeds)
        self.workers, self.runtime = workers, runtime
        self.normalize, self.period, self.k_last = normalize, period, k_last
        self.kept: dict[int, tuple] | None = None
        self.last: dict[int, tuple] | None = None
        self.runs = 0
        """Episodes run (the evaluations' total would be evaluations x episodes)."""

    def _run(self, policy, seeds: list[int]) -> list[tuple]:
        """The episodes of `seeds`, in that order; on the workers the longest first (by the
        kept policy's times), so that no long one is left to run alone at the end."""
        self.runs += len(seeds)
        if self.workers <= 1 or len(seeds) < 2:
            return [
                _tuning_episode(self.cfg, self.scenario, policy, s, self.runtime) for s in seeds
            ]
        from joblib import Parallel, delayed

        kept = self.kept or {}
        order = sorted(seeds, key=lambda s: -kept[s][0].time_s if s in kept else 0.0)
        done = Parallel(n_jobs=self.workers, batch_size=1)(
            delayed(_tuning_episode)(self.cfg, self.scenario, policy, s, self.runtime)
            for s in order
        )
        by_seed = dict(zip(order, done, strict=True))
        return [by_seed[s] for s in seeds]

    def _same(self, policy: ClusterPolicy, episode: tuple) -> bool:
        _, X, last, v = episode
        if len(X) == 0:
            return True
        c, d1, d2 = _set_lookup(self.normalize(X), last, policy.means, self.period, self.k_last)
        if np.any(np.abs(policy.velocities[c] - v) > 1e-6):
            return False
        return not np.any(d2 - d1 <= TIE * (1.0 + d1))

    def __call__(self, policy: ClusterPolicy) -> tuple[float, float]:
        if self.kept is None:
            again = self.seeds
        else:
            again = [s for s in self.seeds if not self._same(policy, self.kept[s])]
        episodes = dict(self.kept or {})
        episodes.update(zip(again, self._run(policy, again), strict=True))
        self.last = episodes
        rs = [episodes[s][0] for s in self.seeds]
        times = scored_times(rs, self.scenario)
        return float(np.log(times).mean()), float(np.mean([r.success for r in rs]))

    def keep(self) -> None:
        """The last policy evaluated is the one kept."""
        self.kept = self.last


def _mean_regret(R, N, last, means, vel, actions, period, last_count) -> float:
    """Mean Q-regret per sample of a cluster lookup; a velocity that is not an action (an X-means
    mean) counts as the nearest action."""
    nearest = np.abs(actions[None, :] - vel[:, None]).argmin(axis=1)
    picked = nearest[_set_cells(N, last, means, period, last_count)]
    return float(R[np.arange(len(N)), picked].mean())


@dataclass(frozen=True)
class Candidate:
    clusters: int
    time_s: float
    success: float
    ratio: float
    """mean time / the full learned policy's on the same validation worlds"""
    p_paired: float
    p_wilcoxon: float
    regret: float
    """mean Q-regret per sample of the cluster lookup (see q_regret)"""
    episodes: int
    """validation episodes it ran: all, or fewer where it failed more often than the full policy
    (then it cannot be kept, and the selection stopped it)"""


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
    refine_with: str = "q_regret",
    clusters: int | None = None,
    tolerance: float = 0.01,
    validation_seed: int = 1001,
    validation_episodes: int = 100,
    tune_episodes: int = 0,
    tune_seed: int = 2001,
    tune_evaluations: int = 48,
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
    if refine_with not in REFINE:
        raise ValueError(
            f"compress: refine must be one of {', '.join(REFINE)}, got {refine_with!r}"
        )
    if not (tolerance >= 0 and np.isfinite(tolerance)):
        raise ValueError(f"compress: tolerance must be a finite number >= 0, got {tolerance!r}")
    if not 1 <= max_clusters <= MAX_CLUSTERS:
        raise ValueError(f"compress: max_clusters must be in 1..{MAX_CLUSTERS}, got {max_clusters}")
    if clusters is not None and not 1 <= clusters <= MAX_CLUSTERS:
        raise ValueError(f"compress: clusters must be in 1..{MAX_CLUSTERS}, got {clusters}")
    if validation_episodes < 2:
        raise ValueError(f"compress: needs >= 2 validation episodes, got {validation_episodes}")
    if tune_episodes < 0 or (tune_episodes > 0 and tune_episodes < 2):
        raise ValueError(f"compress: tuning needs 0 (none) or >= 2 episodes, got {tune_episodes}")
    if tune_evaluations < 1:
        raise ValueError(f"compress: tune_evaluations must be >= 1, got {tune_evaluations}")
    sampled = range(seed, seed + episodes)
    validation = range(validation_seed, validation_seed + validation_episodes)
    tuning = range(tune_seed, tune_seed + tune_episodes)
    worlds = [("sampled", sampled), ("validation", validation), ("tuning", tuning)]
    for i, (a, ra) in enumerate(worlds):
        for b, rb in worlds[i + 1 :]:
            if len(ra) and len(rb) and ra.start < rb.stop and rb.start < ra.stop:
                raise ValueError(
                    f"compress: the {b} worlds {rb.start}..{rb.stop - 1} overlap the {a} worlds "
                    f"{ra.start}..{ra.stop - 1}; choose another seed"
                )
    outputs = [Path(out)] + ([Path(header)] if header is not None else [])
    for o in outputs:
        if os.path.realpath(o) == os.path.realpath(policy_path):
            raise ValueError(f"compress: {o} is the learned policy itself; name another output")
    if len(outputs) == 2 and os.path.realpath(outputs[0]) == os.path.realpath(outputs[1]):
        raise ValueError(f"compress: the cluster policy and the header are both {out}")
    learned = LearnedPolicy.load(policy_path)  # refuses anything that is not a learned policy
    if header is not None and learned.goal_distance != "waypoint":
        raise ValueError(
            f"compress: {policy_path} was learned with goal_distance = {learned.goal_distance!r};"
            " the C runtime computes d to the current waypoint (eq. 7): no header for it"
        )
    source = load_json(policy_path, "policy")
    X, last, v = collect_samples(cfg, scenario, learned, episodes, seed, runtime, workers)
    if len(X) < MIN_SAMPLES:
        raise PolicyError(f"compress: {len(X)} samples, need at least {MIN_SAMPLES} to cluster")
    two_sets = learned.grid.last_leg
    if two_sets and min(last.sum(), (~last).sum()) < MIN_SAMPLES:
        raise PolicyError(
            f"compress: {policy_path} tells the destination's leg from the legs before it "
            f"(learning.last_leg), but the sampled worlds gave {int(last.sum())} and "
            f"{int((~last).sum())} samples of each; need {MIN_SAMPLES} of both (worlds with turns)"
        )
    g = learned.grid
    offset = g.lows
    scale = np.array([1.0, 1.0, h_weight]) / (g.highs - g.lows)
    acts = np.array(learned.actions)
    v_lo, v_span = acts.min(), max(acts.max() - acts.min(), 1e-9)
    Z = _embed(X, v, offset, scale, v_lo, v_span, v_weight)
    off32, scale32 = np.asarray(offset, np.float32), np.asarray(scale, np.float32)
    lo32, hi32 = np.asarray(g.lows, np.float32), np.asarray(g.highs, np.float32)
    # as the lookup normalizes: clamped to the learner's ranges, then scaled
    N = (np.minimum(np.maximum(X.astype(np.float32), lo32), hi32) - off32) * scale32
    period = TWO_PI_F32 * scale32[1]
    R = q_regret(learned, X, last)
    act32 = np.asarray(learned.actions, dtype=np.float32)
    sets = [last, ~last] if two_sets else [np.ones(len(X), dtype=bool)]

    seeds = list(validation)

    def scored(policy) -> EvalSummary:
        rs = run_many(cfg, scenario, policy, seeds, workers, progress, runtime=runtime)
        return summarize(getattr(policy, "spec", "policy"), scenario, validation_seed, rs)

    def model(cap: int):
        """Each set's X-means model of at most `cap` clusters (refined), joined: means,
        velocities, counts, labels, the first set's size, the BICs."""
        parts, bics = [], []
        for m in sets:
            res = xmeans(Z[m], k_min=1, k_max=cap, seed=seed)
            means, vel, counts = _cluster_means(Z[m], v[m], res.labels)
            labels = res.labels
            if refine_with == "q_regret":
                means, a, _ = refine(N[m], R[m], period, means)
                vel = act32[a]
                labels = cells(N[m], means, period)
                counts = [int(n) for n in np.bincount(labels, minlength=len(vel))]
            parts.append((means, vel, counts, labels))
            bics.append(res.bic)
        means = np.concatenate([p[0] for p in parts]).astype(np.float32)
        vel = np.concatenate([p[1] for p in parts]).astype(np.float32)
        counts = [c for p in parts for c in p[2]]
        labels = np.empty(len(X), dtype=int)
        offset_k = 0
        for m, p in zip(sets, parts, strict=True):
            labels[m] = offset_k + np.asarray(p[3])
            offset_k += len(p[1])
        return means, vel, counts, labels, (len(parts[0][1]) if two_sets else None), bics

    def policy_of(means, vel, k_last, label: str) -> ClusterPolicy:
        return ClusterPolicy(
            off32,
            scale32,
            means,
            vel,
            label,
            learned.goal_distance,
            lo32,
            hi32,
            k_last,
            learned.room,
        )

    full = scored(learned)
    full_failures = round((1.0 - full.success_rate) * full.episodes)

    def candidate(k, means, vel, k_last, regret, failures) -> tuple[Candidate, EvalSummary]:
        """Model k on the validation worlds, REJECT_CHUNK episodes at a time; with `failures`
        (not None) it stops once it has failed more often than that, when it can no longer
        match the full policy's success (the selection below would not keep it)."""
        policy = policy_of(means, vel, k_last, f"clusters(K={k})")
        rs: list = []
        step = len(seeds) if failures is None else REJECT_CHUNK
        for i in range(0, len(seeds), step):
            rs += run_many(
                cfg, scenario, policy, seeds[i : i + step], workers, progress, runtime=runtime
            )
            if failures is not None and len(rs) >= 2 and sum(not r.success for r in rs) > failures:
                break
        ev = summarize(policy.spec, scenario, validation_seed, rs)
        pr = paired(ev.times_s, full.times_s[: len(rs)])
        c = Candidate(
            k, ev.time_mean_s, ev.success_rate, pr.ratio, pr.p, pr.p_wilcoxon, regret, len(rs)
        )
        return c, ev

    tried: dict[int, tuple] = {}
    candidates: list[Candidate] = []
    chosen = None
    select = clusters is None
    for cap in [clusters] if clusters is not None else range(1, max_clusters + 1):
        means, vel, counts, labels, k_last, bics = model(cap)
        k = len(vel)
        if k in tried:  # the cap did not bind: the same best-BIC model as a smaller cap
            continue
        regret = _mean_regret(R, N, last, means, vel, act32, period, k_last)
        c, ev = candidate(k, means, vel, k_last, regret, full_failures if select else None)
        tried[k] = (means, vel, counts, labels, k_last, bics, ev)
        candidates.append(c)
        if select and c.ratio <= 1.0 + tolerance and c.success >= full.success_rate:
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
        # the fastest is chosen on all the validation worlds: finish those stopped early
        for i, c in enumerate(candidates):
            if c.episodes < len(seeds):
                means, vel, counts, labels, k_last, bics, _ = tried[c.clusters]
                candidates[i], ev = candidate(c.clusters, means, vel, k_last, c.regret, None)
                tried[c.clusters] = (means, vel, counts, labels, k_last, bics, ev)
        chosen = min(candidates, key=lambda c: (c.success < full.success_rate, c.ratio))
        reason = (
            f"no K <= {max_clusters * len(sets)} came within {100 * tolerance:g} % of the full "
            "policy; kept the fastest"
        )
    means, vel, counts, labels, k_last, bics, chosen_ev = tried[chosen.clusters]
    tuned = None
    if tune_episodes:
        probe = policy_of(means, vel, k_last, "tuning")
        replays = _Replays(
            cfg, scenario, list(tuning), workers, runtime, probe.normalized, period, k_last
        )

        def cost(m, v):
            return replays(policy_of(m, v, k_last, "tuning"))

        m2, v2, log = tune(
            cost, means, vel, learned.actions, tune_evaluations, on_keep=replays.keep
        )
        before = chosen_ev
        after = scored(policy_of(m2, v2, k_last, "tuned"))
        keep = after.time_mean_s <= before.time_mean_s and after.success_rate >= before.success_rate
        tuned = {
            "seed": tune_seed,
            "episodes": tune_episodes,
            "budget": tune_evaluations,
            "evaluations": log["evaluations"],
            "episodes_run": replays.runs,
            "start_gmean_s": round(math.exp(log["start"]), 6),
            "tuned_gmean_s": round(math.exp(log["score"]), 6),
            "changes": log["kept"],
            "validation_untuned_s": before.time_mean_s,
            "validation_tuned_s": after.time_mean_s,
            "validation_untuned_success": before.success_rate,
            "validation_tuned_success": after.success_rate,
            "kept": bool(keep),
        }
        if keep:
            means, vel = m2, v2
            labels = _set_cells(N, last, means, period, k_last)
            counts = [int(n) for n in np.bincount(labels, minlength=len(vel))]
    doc = {
        "format": CLUSTER_FORMAT,
        "format_version": CLUSTER_VERSION,
        "source_policy_sha256": source["sha256"],
        "worlds": worlds_name(scenario),
        "episodes": episodes,
        "seed": seed,
        "samples": len(X),
        "v_weight": v_weight,
        "h_weight": h_weight,
        "refine": refine_with,
        "bic": bics[0] if len(bics) == 1 else bics,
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
        "lo": lo32.tolist(),
        "hi": hi32.tolist(),
        "offset": off32.tolist(),
        "scale": scale32.tolist(),
        "means": means.tolist(),
        "velocities": vel.tolist(),
        "counts": counts,
    }
    if tuned is not None:  # absent: not tuned
        doc["tuning"] = tuned
    if k_last is not None:  # absent: one set of clusters for every leg
        doc["last_count"] = k_last
    if learned.room:  # absent: eq. 9's h
        doc["room"] = True
    if learned.seen is not None:
        doc["seen"] = {name: list(r) for name, r in learned.seen.items()}
    if "families" in source:
        doc["families"] = source["families"]
    if learned.goal_distance != "waypoint":  # absent means eq. 7's distance
        doc["goal_distance"] = learned.goal_distance
    if header is not None:
        # refuse bad data or an unusable folder before writing anything
        policy_header(dict(doc, sha256="0" * 64), command)
        Path(header).parent.mkdir(parents=True, exist_ok=True)
    doc["sha256"] = write_artifact(doc, out)
    if header is not None:
        write_header(policy_header(doc, command), header)
    return doc, (X, v, np.unique(labels, return_inverse=True)[1])


def table_sizes(learned: LearnedPolicy, clusters: int) -> dict:
    """Bytes of the full RBF weight table (float32), the paper's hand-reduced 120-entry table
    (one float32 velocity per entry) and the cluster header's data (float32 offset, scale,
    means, velocities)."""
    return {
        "rbf_weights": 4 * learned.weights.size,
        "hand_reduced_120": 4 * 10 * 3 * 4,
        "cluster_data": 4 * (4 * 3 + 3 * clusters + clusters),
    }
