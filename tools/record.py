"""Record the sensor log of one simulated episode, for replay tests of the runtimes.

`python -m tools.record --policy dual:-10 --seed 1 --out tests/data/trace_hallway_dual.json`
writes, per control tick, the wheel travel and the camera detections the runtime received, and the
initial belief. JSON, so a changed simulator shows up as a diff.
`python -m tools.record --replay TRACE [--set filter.gate_chi2=13.82]` replays one through the
Python UKF and counts the landmarks fused and refused by the gate.
"""

import argparse
import json

from blurnav.runtime_py.policies import parse_policy
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import positive_int, seed_int
from blurnav.trainer.config import load_config
from blurnav.trainer.loop import make_navigator, make_world

__all__ = ["main", "record", "replay"]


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


STATE_COLUMNS = ["tick", "x", "y", "theta", "Pxx", "Pxy", "Pxt", "Pyy", "Pyt", "Ptt", "h", "fused"]


def replay(cfg, trace: dict) -> dict:
    """Run a recorded sensor log through the Python UKF: the state after every tick, and the
    landmarks fused and refused by the gate, and the filter's re-localizations."""
    import numpy as np

    from blurnav.runtime_py.features import pose_entropy
    from blurnav.runtime_py.ukf import PoseUKF

    f = PoseUKF(cfg.filter, cfg.robot.wheel_base, trace["x0"], trace["P0"])
    fused, states = 0, []
    for k, tick in enumerate(trace["ticks"]):
        f.predict(*tick["odometry"])
        n = f.update(np.array(tick["rows"]).reshape(-1, 4))
        fused += n
        P = f.P
        states.append(
            [k, *f.x, P[0, 0], P[0, 1], P[0, 2], P[1, 1], P[1, 2], P[2, 2], pose_entropy(P), n]
        )
    return {
        "ticks": len(trace["ticks"]),
        "fused": fused,
        "rejected_gate": f.rejected_gate,
        "recoveries": f.recoveries,
        "states": states,
    }


def write_states(states, path) -> None:
    """The replayed states as CSV, 17 significant digits: kept in tests/data/ so that a change
    of the runtime's behaviour shows up as a diff."""
    with open(path, "w") as f:
        f.write(",".join(STATE_COLUMNS) + "\n")
        for row in states:
            f.write(",".join([str(row[0])] + [f"{v:.17g}" for v in row[1:-1]] + [str(row[-1])]))
            f.write("\n")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.record")
    ap.add_argument("--policy", default="dual:-10")
    ap.add_argument("--scenario", default="hallway")
    ap.add_argument("--seed", type=seed_int, default=1)
    ap.add_argument("--ticks", type=positive_int, default=400)
    ap.add_argument("--out", help="trace to write")
    ap.add_argument("--replay", help="replay this trace instead, and count fused/gated landmarks")
    ap.add_argument("--set", action="append", default=[], help="config override, as in blurnav")
    ap.add_argument("--states", help="with --replay: write the state after every tick (CSV)")
    args = ap.parse_args(argv)
    cfg = load_config(None, args.set)
    if args.replay:
        with open(args.replay) as f:
            r = replay(cfg, json.load(f))
        print(
            f"{args.replay}: {r['ticks']} ticks, {r['fused']} landmarks fused, "
            f"{r['rejected_gate']} refused by the gate, {r['recoveries']} re-localizations"
        )
        if args.states:
            write_states(r["states"], args.states)
            print(f"wrote {args.states}")
        return 0
    if not args.out:
        ap.error("--out is required when recording")
    doc = record(cfg, load_scenario(args.scenario), args.policy, args.seed, args.ticks)
    with open(args.out, "w") as f:
        json.dump(doc, f, indent=0)
        f.write("\n")
    print(f"wrote {args.out}: {len(doc['ticks'])} ticks")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
