"""`make frontier`: how fast can a hand-made policy over (d, phi, h) drive the hallway?

The learner's target is <= 10.7 s, 1.28 x the blur-free floor (`make oracle`). This probe measures
a family of hand-made policies that see exactly what the learner sees, on the same 100 seeds as
every other hallway figure: the dual-mode rule with other localizing speeds than the paper's
0.1 m/s, and with a slower speed within `d_near` of the next waypoint (braking for it). It is a
bounded search, not a proof: it says how far below the hand-made policies a target lies.

Spec `hand:H,LOW,HIGH,DNEAR,VNEAR`: LOW while h > H; else VNEAR while d < DNEAR; else HIGH.
Spec `turn:H,LOW,HIGH,PHI,VPHI`: LOW while h > H; else VPHI while |phi| > PHI (turning toward the
goal after a fix); else HIGH.
Spec `tier:H1,H2,LOW,MID,S`: three speeds, thresholds moving with d: LOW while h > H2 + S (4 - d);
else MID while h > H1 + S (4 - d); else the fastest action (S > 0: more tolerant of uncertainty
nearer the goal, as the learned policies are, see `make transfer`).

Each row also gives the learner's own objective, the discounted return of eq. 11 with gamma per
policy decision, estimated from the episode times (`discounted_return`), beside the learned
policy's: it tells whether a learned policy is slower because it optimizes something else (the
discounted return is not the mean time) or because it falls short of its own objective.
Writes results/frontier/frontier.md (and .json).
"""

import argparse
import json
import math
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from blurnav.runtime_py.features import Features
from blurnav.runtime_py.params import PolicyParams
from blurnav.runtime_py.policies import PolicyError, parse_policy
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import positive_int, seed_int, workers_int
from blurnav.trainer.config import load_config
from blurnav.trainer.env import GOAL_REWARD
from blurnav.trainer.evaluate import evaluate
from blurnav.trainer.loop import run_episode
from blurnav.trainer.report import write_tables
from blurnav.trainer.stats import welch
from blurnav.trainer.sweep import read_sweep

__all__ = ["HandPolicy", "TierPolicy", "TurnPolicy", "discounted_return", "family", "main"]


class HandPolicy:
    """The dual-mode rule with a free localizing speed and braking near the next waypoint."""

    def __init__(self, h_thres: float, low: float, high: float, d_near: float, v_near: float):
        self.h_thres, self.low, self.high = h_thres, low, high
        self.d_near, self.v_near = d_near, v_near
        self.spec = f"hand:{h_thres:g},{low:g},{high:g},{d_near:g},{v_near:g}"

    def __call__(self, f: Features) -> float:
        if f.h > self.h_thres:
            return self.low
        return self.v_near if f.d < self.d_near else self.high


def _hand(arg: str, p: PolicyParams) -> HandPolicy:
    try:
        h, low, high, d_near, v_near = (float(x) for x in arg.split(","))
    except ValueError:
        raise PolicyError(
            f"policy 'hand:{arg}': expected five numbers H,LOW,HIGH,DNEAR,VNEAR"
        ) from None
    return HandPolicy(h, low, high, d_near, v_near)


class TurnPolicy:
    """The dual-mode rule with its own speed while the heading error is large."""

    def __init__(self, h_thres: float, low: float, high: float, phi: float, v_phi: float):
        self.h_thres, self.low, self.high, self.phi, self.v_phi = h_thres, low, high, phi, v_phi
        self.spec = f"turn:{h_thres:g},{low:g},{high:g},{phi:g},{v_phi:g}"

    def __call__(self, f: Features) -> float:
        if f.h > self.h_thres:
            return self.low
        return self.v_phi if abs(f.phi) > self.phi else self.high


class TierPolicy:
    """Three speeds by entropy, with thresholds that move by `slope` per metre of d below 4 m."""

    def __init__(self, h1: float, h2: float, low: float, mid: float, slope: float, high: float):
        self.h1, self.h2, self.low, self.mid, self.slope, self.high = h1, h2, low, mid, slope, high
        self.spec = f"tier:{h1:g},{h2:g},{low:g},{mid:g},{slope:g}"

    def __call__(self, f: Features) -> float:
        shift = self.slope * (4.0 - f.d)
        if f.h > self.h2 + shift:
            return self.low
        return self.mid if f.h > self.h1 + shift else self.high


def _numbers(kind: str, arg: str, n: int, names: str) -> list[float]:
    try:
        xs = [float(x) for x in arg.split(",")]
    except ValueError:
        xs = []
    if len(xs) != n or not all(map(math.isfinite, xs)):
        raise PolicyError(f"policy '{kind}:{arg}': expected {n} finite numbers {names}")
    return xs


def _turn(arg: str, p: PolicyParams) -> TurnPolicy:
    return TurnPolicy(*_numbers("turn", arg, 5, "H,LOW,HIGH,PHI,VPHI"))


def _tier(arg: str, p: PolicyParams) -> TierPolicy:
    h1, h2, low, mid, slope = _numbers("tier", arg, 5, "H1,H2,LOW,MID,S")
    if h1 >= h2:
        raise PolicyError(f"policy 'tier:{arg}': H1 must be below H2")
    return TierPolicy(h1, h2, low, mid, slope, max(p.actions))


KINDS = {"hand": _hand, "turn": _turn, "tier": _tier}
"""This probe's policy kinds, passed to parse_policy and evaluate (never registered globally)."""


def discounted_return(time_s: float, gamma: float, period: float, goal: float) -> float:
    """The return of eq. 11 for an episode of `time_s` seconds: -period for each of its policy
    decisions but the last, which earns `goal`; discounted by gamma per decision. A failed
    episode scored at the timeout counts as if it had reached the goal then (a small bonus)."""
    n = max(1, math.ceil(time_s / period - 1e-9))
    return -period * (1.0 - gamma ** (n - 1)) / (1.0 - gamma) + goal * gamma ** (n - 1)


def family() -> list[str]:
    """The probed specs: thresholds around the best dual-mode one, the action set's localizing
    speeds, and braking to 0.4 or 0.3 m/s within 0.6 or 1.0 m of a waypoint; a turning speed;
    three speeds, with thresholds fixed or moving with d."""
    specs = [
        f"hand:{h:g},{low:g},1,0,1"
        for h in (-7.0, -6.5, -6.0, -5.5, -5.0)
        for low in (0.1, 0.2, 0.3)
    ]
    specs += [
        f"hand:-6,{low:g},1,{d:g},{v:g}"
        for low in (0.1, 0.2)
        for d in (0.6, 1.0)
        for v in (0.3, 0.4)
    ]
    specs += [f"turn:-6,0.2,1,{phi:g},{v:g}" for phi in (0.3, 0.6, 1.0) for v in (0.2, 0.4)]
    specs += [
        f"tier:{h1:g},{h2:g},0.2,0.4,{s:g}"
        for h1, h2 in ((-7.0, -6.0), (-6.5, -5.5), (-6.0, -5.0))
        for s in (-0.25, 0.0, 0.25)
    ]
    return specs


def _eval(spec: str, episodes: int, seed: int) -> dict:
    cfg = load_config(None)
    s = evaluate(cfg, load_scenario("hallway"), spec, episodes, seed, runtime="c", kinds=KINDS)
    return s.to_json()


H_BANDS = (-16.0, -10.0, -8.0, -7.0, -6.0, -5.0, -4.0, -2.0)


def speed_by_entropy(spec: str, episodes: int, seed: int) -> list[float]:
    """Share of ticks at the fastest action in each entropy band of H_BANDS (NaN: none there),
    over `episodes` recorded episodes of `spec` on hallway."""
    cfg = load_config(None)
    scenario = load_scenario("hallway")
    policy = parse_policy(spec, cfg.policy, KINDS)
    h, v = [], []
    for s in range(seed, seed + episodes):
        tr = run_episode(cfg, scenario, policy, s, record=True, runtime="c").trace
        h.append(tr["h"])
        v.append(tr["v"])
    h, fast = np.concatenate(h), np.concatenate(v) == max(cfg.policy.actions)
    band = np.digitize(h, H_BANDS[1:-1])
    return [float(fast[band == b].mean()) if np.any(band == b) else math.nan for b in range(7)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.frontier")
    ap.add_argument("--episodes", type=positive_int, default=100)
    ap.add_argument("--seed", type=seed_int, default=1)
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument("--dual", default="results/sweep_hallway/sweep.json", help="the sweep's JSON")
    ap.add_argument("--learned", default="results/eval_learned.json", help="the main policy's eval")
    ap.add_argument("--out", default="results/frontier")
    ap.add_argument(
        "--band-episodes", type=positive_int, default=40, help="episodes of the h-band table"
    )
    args = ap.parse_args(argv)
    best_dual = read_sweep(ap, args.dual)["best_dual"]
    if not Path(args.learned).is_file():
        ap.error(f"{args.learned}: no evaluation of the main policy; run `make results` first")
    rows = Parallel(n_jobs=args.workers)(
        delayed(_eval)(spec, args.episodes, args.seed) for spec in family()
    )
    rows.sort(key=lambda r: r["time_mean_s"])
    best = rows[0]
    cfg = load_config(None)
    gamma, period = cfg.learning_per_decision.gamma, cfg.policy.decision_period

    def ret(r: dict) -> str:
        g = [discounted_return(t, gamma, period, GOAL_REWARD) for t in r["times_s"]]
        return f"{np.mean(g):.2f} ± {1.96 * np.std(g, ddof=1) / math.sqrt(len(g)):.2f}"

    learned = json.loads(Path(args.learned).read_text())
    banded = [learned["policy"], best_dual["policy"], best["policy"]]
    bands = Parallel(n_jobs=args.workers)(
        delayed(speed_by_entropy)(spec, args.band_episodes, args.seed) for spec in banded
    )
    w = welch(best["times_s"], best_dual["times_s"])
    lines = [
        f"`python -m research.frontier`: hallway, {args.episodes} episodes from seed {args.seed}; "
        "`hand:H,LOW,HIGH,DNEAR,VNEAR` drives LOW while h > H, else VNEAR within DNEAR of the "
        "next waypoint, else HIGH; `turn:H,LOW,HIGH,PHI,VPHI` drives VPHI instead of HIGH while "
        "|phi| > PHI; `tier:H1,H2,LOW,MID,S` drives LOW while h > H2 + S (4 - d), else MID while "
        "h > H1 + S (4 - d), else the fastest action.",
        "",
        f"Best dual-mode of the sweep: {best_dual['policy']} {best_dual['time_mean_s']:.2f} s. "
        f"Best here: {best['policy']} {best['time_mean_s']:.2f} s, "
        f"{best['time_mean_s'] / best_dual['time_mean_s']:.3f} x the best dual-mode "
        f"(Welch p = {w.p:.2g}).",
        "",
        f"Discounted return: eq. 11 with gamma = {gamma:g} per {period:g} s decision, mean and "
        "95 % CI over the episodes (`discounted_return`); the learner maximizes it.",
        "",
        "| policy | time to goal [s] | 95 % CI | success | discounted return |",
        "|---|---|---|---|---|",
    ]
    for r in [learned, *rows]:
        lines.append(
            f"| {r['policy']} | {r['time_mean_s']:.2f} | {r['time_ci95_s']:.2f} | "
            f"{100 * r['success_rate']:.0f} % | {ret(r)} |"
        )
    edges = [f"[{a:g}, {b:g})" for a, b in zip(H_BANDS[:-1], H_BANDS[1:], strict=True)]
    edges[0], edges[-1] = f"< {H_BANDS[1]:g}", f">= {H_BANDS[-2]:g}"
    lines += [
        "",
        f"Share of ticks at {max(cfg.policy.actions):g} m/s by entropy band (nats), "
        f"{args.band_episodes} episodes from seed {args.seed}:",
        "",
        "| policy | " + " | ".join(edges) + " |",
        "|---|" + "---|" * len(edges),
    ]
    for spec, row in zip(banded, bands, strict=True):
        cells = ["—" if math.isnan(x) else f"{x:.2f}" for x in row]
        lines.append(f"| {spec} | " + " | ".join(cells) + " |")
    write_tables(args.out, "frontier", lines, rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
