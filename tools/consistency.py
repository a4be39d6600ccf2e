"""UKF consistency on the simulator: average NEES over Monte-Carlo runs, and entropy growth.

`python -m tools.consistency` prints both (the README quotes it); the tests assert on them.
"""

import argparse
import math

import numpy as np
from scipy import stats

from blurnav.runtime_py.policies import ConstantPolicy
from blurnav.sim.scenario import Scenario, load_scenario
from blurnav.trainer.argtypes import positive_int
from blurnav.trainer.config import Config, load_config
from blurnav.trainer.loop import run_episode

__all__ = ["entropy_percentiles", "entropy_rise", "nees_band", "nees_runs"]


def nees_runs(cfg: Config, scenario: Scenario, v: float, runs: int, ticks: int, seed0: int):
    """NEES e^T P^-1 e of the pose estimate per tick, `runs` episodes at constant v: (runs, T)."""
    out = []
    for s in range(runs):
        tr = run_episode(cfg, scenario, ConstantPolicy(v), seed0 + s, record=True).trace
        e = tr["true"] - tr["est"]
        e[:, 2] = (e[:, 2] + math.pi) % (2 * math.pi) - math.pi
        out.append(np.einsum("ti,tij,tj->t", e, np.linalg.inv(tr["P"]), e)[:ticks])
    n = min(len(x) for x in out)
    return np.array([x[:n] for x in out])


def nees_band(runs: int, dof: int = 3) -> tuple[float, float]:
    """Two-sided 95 % band of the average NEES over `runs` runs of a consistent filter."""
    lo, hi = stats.chi2.ppf([0.025, 0.975], dof * runs) / runs
    return float(lo), float(hi)


def entropy_rise(cfg: Config, scenario: Scenario, v: float, runs: int, seed0: int) -> float:
    """Mean change of the pose entropy h from t = 1 s to t = 4 s at constant v, nats."""
    rises = []
    for s in range(runs):
        tr = run_episode(cfg, scenario, ConstantPolicy(v), seed0 + s, record=True).trace
        rises.append(tr["h"][40] - tr["h"][10])
    return float(np.mean(rises))


def entropy_percentiles(
    cfg: Config, scenario: Scenario, v: float, runs: int, seed0: int, q=(1, 50, 99)
) -> np.ndarray:
    """Percentiles `q` of the pose entropy h over every tick of `runs` episodes at constant v,
    nats: what the RBF grid's h range (learning.h_range, to which h is clamped) must cover."""
    hs = [
        run_episode(cfg, scenario, ConstantPolicy(v), seed0 + s, record=True, runtime="c").trace[
            "h"
        ]
        for s in range(runs)
    ]
    return np.percentile(np.concatenate(hs), q)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.consistency")
    ap.add_argument("--runs", type=positive_int, default=25)
    args = ap.parse_args(argv)
    hallway = load_scenario("hallway")
    no_bias = load_config(overrides=["world.yaw_error_deg_per_m=0", "filter.yaw_noise_per_m=0"])
    lo, hi = nees_band(args.runs)
    print(f"UKF consistency on hallway, {args.runs} runs, no systematic yaw error:")
    for v in (0.1, 0.2, 0.3):
        a = nees_runs(no_bias, hallway, v, args.runs, 150, 100).mean(axis=0)
        inside = np.mean((a > lo) & (a < hi))
        print(
            f"  {v:.1f} m/s: average NEES {a.mean():.2f} (95 % band [{lo:.2f}, {hi:.2f}], 3 dof); "
            f"{inside:.0%} of ticks inside"
        )
    cfg = load_config()
    print("entropy change from t = 1 s to 4 s, with the 5 deg/m yaw error and blur (8 runs):")
    for v in (0.2, 1.0):
        print(f"  {v:.1f} m/s: {entropy_rise(cfg, hallway, v, 8, 300):+.2f} nats")
    lo, hi = cfg.learning.h_range
    print(f"entropy h over every tick (20 runs); learning.h_range = [{lo:g}, {hi:g}]:")
    for v in (0.1, 1.0):
        p1, p50, p99 = entropy_percentiles(cfg, hallway, v, 20, 500)
        print(f"  {v:.1f} m/s: 1 % {p1:.2f}, median {p50:.2f}, 99 % {p99:.2f} nats")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
