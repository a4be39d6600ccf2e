"""`make oracle`: how much of the time the blur costs could any speed rule win back?

The learner's target on `hallway` is at most TARGET_FLOOR_RATIO x the floor measured below.
`make frontier` searches rules over the learner's own features (d, phi, h). This probe measures,
on the same 100 seeds, with what no robot has:

- the floor: the fastest constant velocity with a perfect camera (every landmark in view detected
  at every speed, `PERFECT_CAMERA`). What any policy loses above it is the blur's cost;
- privileged rules, `oracle:E,LOW`: LOW while the estimate is more than E m from the true
  position, else the fastest action. They know exactly when the estimate is wrong, which the
  entropy only predicts, so they bound what a better uncertainty feature could win;
- both privileged and dual-mode rules deciding every world tick instead of every
  `policy.decision_period`: what a finer decision period could win;
- where the time goes: the slow spells (runs of ticks below the fastest action) per episode and
  their length;
- what one spell needs: `pulse:K,N,LOW` cruises at the fastest action but for N decisions at LOW
  from decision K on; how often such a spell brings a fix, by N. A learner exploring with
  epsilon-greedy tries one slow decision at a time.

A bounded search with more information than the learner has, not a proof.
Writes results/oracle/oracle.md (and .json).
"""

import argparse
import math

import numpy as np
from joblib import Parallel, delayed

from blurnav.runtime_py.features import Features
from blurnav.runtime_py.params import PolicyParams
from blurnav.runtime_py.policies import PolicyError, parse_policy
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import positive_int, seed_int, workers_int
from blurnav.trainer.config import load_config
from blurnav.trainer.evaluate import summarize
from blurnav.trainer.loop import run_episode
from blurnav.trainer.report import write_tables
from blurnav.trainer.sweep import DEFAULT_THRESHOLDS, read_sweep

__all__ = [
    "PERFECT_CAMERA",
    "PULSE_AT_S",
    "PULSE_LENGTHS",
    "OraclePolicy",
    "PulsePolicy",
    "main",
    "pulse_fixes",
    "pulse_start",
    "slow_spells",
]

TARGET_FLOOR_RATIO = 1.28
"""The learner's target: at most this many times the floor (docs/research/period.md)."""
PULSE_AT_S = 2.5
"""s: the pulse spells start at the first decision from this time on, cruising at 1.0 m/s."""

PULSE_LENGTHS = (1, 2, 3, 5, 8)
"""Slow decisions per pulse spell."""


def pulse_start(decision_period: float) -> int:
    """The first decision at or after PULSE_AT_S."""
    return math.ceil(PULSE_AT_S / decision_period - 1e-9)


PERFECT_CAMERA = ("blur.s1=0", "blur.s4=1")
"""Config overrides that make eq. 13 give p(z|v) = 1 at every speed."""


class OraclePolicy:
    """A privileged probe, not a robot policy: LOW while the pose estimate is more than `err` m
    from the true position, else HIGH. `run_episode` hands it the world and the navigator
    (`attach`) before the first tick; it reads the simulator's true pose."""

    def __init__(self, err: float, low: float, high: float):
        self.err, self.low, self.high = err, low, high
        self.spec = f"oracle:{err:g},{low:g}"
        self._world = self._nav = None

    def attach(self, world, nav) -> None:
        self._world, self._nav = world, nav

    def __call__(self, f: Features) -> float:
        if self._world is None:
            raise RuntimeError(f"{self.spec} reads the true pose: attach(world, nav) first")
        x, p = self._nav.ukf.x, self._world.pose
        return self.low if math.hypot(x[0] - p[0], x[1] - p[1]) > self.err else self.high


def _oracle(arg: str, p: PolicyParams) -> OraclePolicy:
    try:
        err, low = (float(x) for x in arg.split(","))
    except ValueError:
        err = low = math.nan
    if not (math.isfinite(err) and err >= 0.0 and math.isfinite(low) and low > 0.0):
        raise PolicyError(
            f"policy 'oracle:{arg}': expected E,LOW with an error E >= 0 m and a speed LOW > 0"
        )
    return OraclePolicy(err, low, max(p.actions))


class PulsePolicy:
    """A scripted probe: HIGH but for `n` decisions at LOW from decision `k0` on (it counts its
    own calls, one per decision, so it is built per episode)."""

    def __init__(self, k0: int, n: int, low: float, high: float):
        self.k0, self.n, self.low, self.high = k0, n, low, high
        self.spec = f"pulse:{k0},{n},{low:g}"
        self._calls = 0

    def __call__(self, f: Features) -> float:
        k, self._calls = self._calls, self._calls + 1
        return self.low if self.k0 <= k < self.k0 + self.n else self.high


def _pulse(arg: str, p: PolicyParams) -> PulsePolicy:
    try:
        k0, n, low = arg.split(",")
        k0, n, low = int(k0), int(n), float(low)
    except ValueError:
        k0 = n = -1
        low = math.nan
    if k0 < 0 or n < 0 or not (math.isfinite(low) and low > 0.0):
        raise PolicyError(
            f"policy 'pulse:{arg}': expected K,N,LOW with decisions K >= 0, N >= 0 and LOW > 0"
        )
    return PulsePolicy(k0, n, low, max(p.actions))


KINDS = {"oracle": _oracle, "pulse": _pulse}
"""This probe's policy kinds, passed to parse_policy (never registered globally)."""


def slow_spells(v: np.ndarray, fast: float, dt: float) -> list[float]:
    """Durations (s) of the runs of ticks whose target velocity is below `fast`."""
    slow = np.r_[0, (np.asarray(v) < fast).astype(int), 0]
    edges = np.flatnonzero(np.diff(slow))
    return [float((b - a) * dt) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def pulse_fixes(spec: str, episodes: int, seed: int, overrides=()) -> dict:
    """For `pulse:K,N,LOW` on hallway: the share of episodes with a landmark fused between the
    first slow decision and the end of the decision after the last, and the entropy change over
    that window (mean; negative: h fell). `overrides`: config overrides (the decision period)."""
    cfg = load_config(None, list(overrides))
    scenario = load_scenario("hallway")
    policy = parse_policy(spec, cfg.policy, KINDS)
    a = policy.k0 * cfg.decision_ticks
    b = a + (policy.n + 1) * cfg.decision_ticks
    fixed, dh = [], []
    for s in range(seed, seed + episodes):
        tr = run_episode(cfg, scenario, parse_policy(spec, cfg.policy, KINDS), s, True, "c").trace
        fixed.append(bool(tr["fused"][a:b].sum() > 0))
        dh.append(float(tr["h"][b - 1] - tr["h"][a]))
    return {"policy": spec, "fix_rate": float(np.mean(fixed)), "h_change": float(np.mean(dh))}


def _overrides(tick: bool, perfect: bool, dt: float) -> list[str]:
    out = list(PERFECT_CAMERA) if perfect else []
    return out + ([f"policy.decision_period={dt!r}"] if tick else [])


def _eval(spec: str, tick: bool, perfect: bool, episodes: int, seed: int) -> dict:
    dt = load_config(None).world.dt
    cfg = load_config(None, _overrides(tick, perfect, dt))
    scenario = load_scenario("hallway")
    policy = parse_policy(spec, cfg.policy, KINDS)
    fast = max(cfg.policy.actions)
    results, spells, per_episode = [], [], []
    for s in range(seed, seed + episodes):  # recorded once: the times and the spells
        r = run_episode(cfg, scenario, policy, s, record=True, runtime="c")
        results.append(r)
        sp = slow_spells(r.trace["v"], fast, cfg.world.dt)
        spells += sp
        per_episode.append(len(sp))
    row = summarize(spec, scenario, seed, results).to_json()
    row.update(
        tick=tick,
        perfect_camera=perfect,
        decision_period_s=cfg.policy.decision_period,
        spells_per_episode=float(np.mean(per_episode)),
        spell_mean_s=float(np.mean(spells)) if spells else 0.0,
    )
    return row


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.oracle")
    ap.add_argument("--episodes", type=positive_int, default=100)
    ap.add_argument("--seed", type=seed_int, default=1)
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument(
        "--errors", type=float, nargs="+", default=[0.04, 0.06, 0.08, 0.1, 0.13, 0.16, 0.2]
    )
    ap.add_argument("--lows", type=float, nargs="+", default=[0.1, 0.2, 0.3, 0.4])
    ap.add_argument(
        "--duals",
        type=float,
        nargs="+",
        default=[t for t in DEFAULT_THRESHOLDS if t >= -8.0],
        help="dual-mode thresholds decided every tick (default: the sweep's from -8 up)",
    )
    ap.add_argument(
        "--pulse-episodes", type=positive_int, default=40, help="episodes per pulse spell"
    )
    ap.add_argument("--dual", default="results/sweep_hallway/sweep.json", help="the sweep's JSON")
    ap.add_argument("--out", default="results/oracle")
    args = ap.parse_args(argv)
    best_dual = read_sweep(ap, args.dual)["best_dual"]
    oracles = [f"oracle:{e:g},{low:g}" for e in args.errors for low in args.lows]
    jobs = [("constant:1", False, True), (best_dual["policy"], False, False)]
    jobs += [(s, tick, False) for tick in (False, True) for s in oracles]
    jobs += [(f"dual:{h:g}", True, False) for h in args.duals]
    rows = Parallel(n_jobs=args.workers)(
        delayed(_eval)(spec, tick, perfect, args.episodes, args.seed)
        for spec, tick, perfect in jobs
    )
    period = load_config(None).policy.decision_period
    k0 = pulse_start(period)
    pulses = Parallel(n_jobs=args.workers)(
        delayed(pulse_fixes)(f"pulse:{k0},{n},{low:g}", args.pulse_episodes, args.seed)
        for low in (0.1, 0.2, 0.3)
        for n in PULSE_LENGTHS
    )
    floor, dual = rows[0], rows[1]
    target = TARGET_FLOOR_RATIO * floor["time_mean_s"]

    def best(pred) -> dict:
        return min((r for r in rows[2:] if pred(r)), key=lambda r: r["time_mean_s"])

    picks = {
        "oracle, shipped decision period": best(
            lambda r: r["policy"].startswith("oracle:") and not r["tick"]
        ),
        "oracle, every tick": best(lambda r: r["policy"].startswith("oracle:") and r["tick"]),
        "dual-mode, every tick": best(lambda r: r["policy"].startswith("dual:") and r["tick"]),
    }
    lines = [
        f"`python -m research.oracle`: hallway, {args.episodes} episodes from seed {args.seed}, "
        "C core. `oracle:E,LOW` drives LOW while the estimate is more than E m from the true "
        "position, else the fastest action (it reads the simulator's true pose). A spell is a "
        "run of ticks below the fastest action.",
        "",
        f"Floor (perfect camera, constant:1): {floor['time_mean_s']:.2f} s. Best dual-mode "
        f"{dual['policy']}: {dual['time_mean_s']:.2f} s, "
        f"{dual['time_mean_s'] - floor['time_mean_s']:.2f} s above the floor in "
        f"{dual['spells_per_episode']:.2f} spells per episode of {dual['spell_mean_s']:.2f} s. "
        f"The learner's target, {TARGET_FLOOR_RATIO:g} x the floor: {target:.2f} s, "
        f"{target - dual['time_mean_s']:+.2f} s from the best dual-mode.",
        "",
        "| best of | policy | decision period [s] | time to goal [s] | 95 % CI | lower end "
        "- target [s] | success | stops / episode | spells / episode | spell [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, r in [("floor", floor), ("sweep", dual), *picks.items()]:
        lines.append(
            f"| {label} | {r['policy']} | {r['decision_period_s']:g} | {r['time_mean_s']:.2f} | "
            f"{r['time_ci95_s']:.2f} | {r['time_mean_s'] - r['time_ci95_s'] - target:+.2f} | "
            f"{100 * r['success_rate']:.0f} % | {r['stops_mean']:.2f} | "
            f"{r['spells_per_episode']:.2f} | {r['spell_mean_s']:.2f} |"
        )
    lines += [
        "",
        "Every rule probed (time to goal, s, and 95 % CI):",
        "",
        "| policy | decision period [s] | time to goal [s] | 95 % CI | spells / episode |",
        "|---|---|---|---|---|",
    ]
    for r in sorted(rows[2:], key=lambda r: (r["tick"], r["time_mean_s"])):
        lines.append(
            f"| {r['policy']} | {r['decision_period_s']:g} | {r['time_mean_s']:.2f} | "
            f"{r['time_ci95_s']:.2f} | {r['spells_per_episode']:.2f} |"
        )
    lines += [
        "",
        f"One spell from cruising: `pulse:{k0},N,LOW` drives the fastest action but for N "
        f"decisions of {period:g} s at LOW from decision {k0} on ({k0 * period:g} s in; "
        f"{args.pulse_episodes} episodes from seed {args.seed}); a fix: a landmark fused from the "
        "first slow decision to the end of the decision after the last; h change over the same "
        "window.",
        "",
        "| policy | slow decisions | slow [s] | episodes with a fix | h change [nats] |",
        "|---|---|---|---|---|",
    ]
    for r in pulses:
        n = int(r["policy"].split(",")[1])
        lines.append(
            f"| {r['policy']} | {n} | {n * period:g} | {100 * r['fix_rate']:.0f} % "
            f"| {r['h_change']:+.2f} |"
        )
    write_tables(args.out, "oracle", lines, {"target_s": target, "rows": rows, "pulses": pulses})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
