"""`make bench`: throughput of the simulation loop, measured side by side in one run.

Prints simulated control ticks per second for the whole loop on the filterpy runtime, and the
split between the world (pymunk, sensors) and the onboard runtime (UKF predict + update,
features, policy, controller).
"""

import argparse
import tempfile
import time
from pathlib import Path

from runtime_py.policies import parse_policy
from sim.scenario import load_scenario
from trainer.config import load_config
from trainer.episode import make_navigator, make_world

__all__ = ["bench_loop", "main"]


def bench_loop(cfg, scenario, spec: str, episodes: int, seed: int) -> dict:
    """Run whole episodes, timing the world and the runtime parts of each tick separately."""
    policy = parse_policy(spec, cfg.policy)
    t_world = t_nav = 0.0
    ticks = 0
    max_ticks = int(scenario.timeout_s / cfg.world.dt)
    for s in range(seed, seed + episodes):
        world = make_world(cfg, scenario, s)
        nav = make_navigator(cfg, scenario, policy)
        for _ in range(max_ticks):
            t0 = time.perf_counter()
            r = world.sense()
            t1 = time.perf_counter()
            out = nav.step(r.odometry[0], r.odometry[1], r.observation.rows)
            t2 = time.perf_counter()
            world.step(out.command.v_left, out.command.v_right)
            t3 = time.perf_counter()
            t_world += (t1 - t0) + (t3 - t2)
            t_nav += t2 - t1
            ticks += 1
            if world.at_goal():
                break
    total = t_world + t_nav
    return {
        "policy": spec,
        "episodes": episodes,
        "ticks": ticks,
        "ticks_per_s": ticks / total,
        "runtime_us_per_tick": 1e6 * t_nav / ticks,
        "world_us_per_tick": 1e6 * t_world / ticks,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m trainer.bench")
    ap.add_argument("--config", default=None)
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--train-episodes", type=int, default=500, help="the paper's 500")
    args = ap.parse_args(argv)
    cfg = load_config(args.config)
    scenario = load_scenario("hallway")
    print("blurnav bench — hallway, one process")
    print(
        f"{'policy':<14} {'ticks':>7} {'ticks/s':>9} {'runtime us/tick':>16} {'world us/tick':>14}"
    )
    for spec in ("constant:0.2", "dual:-10"):
        r = bench_loop(cfg, scenario, spec, args.episodes, args.seed)
        print(
            f"{r['policy']:<14} {r['ticks']:>7} {r['ticks_per_s']:>9.0f} "
            f"{r['runtime_us_per_tick']:>16.1f} {r['world_us_per_tick']:>14.1f}"
        )
    print("runtime = filterpy UKF predict + stacked update, features, policy, controller")
    print()
    from trainer.train import train

    n = args.train_episodes
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        doc = train(cfg, scenario, n, args.seed, Path(d) / "p.json")
        wall = time.perf_counter() - t0
    decisions = sum(doc["curve"]["steps"])
    ticks = decisions * cfg.decision_ticks
    print(f"training (filterpy runtime): {n} episodes in {wall:.1f} s")
    print(
        f"  {n / wall:.2f} episodes/s, {decisions / wall:.0f} decisions/s, "
        f"about {ticks / wall:.0f} control ticks/s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
