"""Record the sensor log of one simulated episode, for replay tests of the runtimes.

`python -m trainer.record --policy dual:-10 --seed 1 --out tests/data/trace_hallway_dual.json`
writes, per control tick, the wheel travel and the camera detections the runtime received, and the
initial belief. JSON, so a changed simulator shows up as a diff.
"""

import argparse
import json

from runtime_py.policies import parse_policy
from sim.scenario import load_scenario
from trainer.config import load_config
from trainer.episode import make_navigator, make_world

__all__ = ["record", "main"]


def record(cfg, scenario, spec: str, seed: int, max_ticks: int) -> dict:
    world = make_world(cfg, scenario, seed)
    nav = make_navigator(cfg, scenario, parse_policy(spec, cfg.policy))
    ticks = []
    x0, P0 = nav.ukf.x.tolist(), nav.ukf.P.tolist()
    for _ in range(max_ticks):
        r = world.sense()
        ticks.append({"odometry": list(r.odometry), "rows": r.observation.rows.tolist()})
        out = nav.step(r.odometry[0], r.odometry[1], r.observation.rows)
        world.step(out.command.v_left, out.command.v_right)
        if world.at_goal():
            break
    return {
        "scenario": scenario.name,
        "policy": spec,
        "seed": seed,
        "x0": x0,
        "P0": P0,
        "ticks": ticks,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m trainer.record")
    ap.add_argument("--policy", default="dual:-10")
    ap.add_argument("--scenario", default="hallway")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--ticks", type=int, default=400)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    cfg = load_config()
    doc = record(cfg, load_scenario(args.scenario), args.policy, args.seed, args.ticks)
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=0)
        f.write("\n")
    print(f"wrote {args.out}: {len(doc['ticks'])} ticks")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
