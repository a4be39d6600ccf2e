"""blurnav eval: a policy's time to goal, success and stops over episodes (trainer.evaluate), and
its first episode drawn, animated or written as MCAP."""

import argparse
import json
import sys

from blurnav.trainer.argtypes import (
    positive_int,
    seed_int,
)
from blurnav.trainer.commands._args import (
    HelpFormatter,
    common,
    config_of,
    pm,
)

NAME = "eval"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("eval", help="evaluate a policy: time to goal, success, stops")
    p.add_argument(
        "--policy", required=True, help="constant:V | dual:H | learned:PATH | clusters:PATH"
    )
    evw = p.add_mutually_exclusive_group()
    evw.add_argument(
        "--scenario",
        default=None,
        help="scenario name or TOML path (default: the worlds a learned: or clusters: policy "
        "file learned over, else the hallway)",
    )
    evw.add_argument(
        "--family",
        nargs="+",
        default=None,
        help="generated worlds instead: episode SEED+i in world SEED+i of family (SEED+i) mod N",
    )
    p.add_argument("--episodes", type=positive_int, default=100, help="episodes to run")
    p.add_argument("--seed", type=seed_int, default=1, help="episode i uses seed SEED+i")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--plot", metavar="PNG", help="draw the first episode like Fig. 6")
    p.add_argument(
        "--animate",
        metavar="GIF",
        help="the first episode as an animated GIF: the robot, its estimate and 2-sigma ellipse, "
        "the landmarks detected, v_target and h over time",
    )
    p.add_argument(
        "--mcap",
        metavar="FILE",
        help="the first episode as MCAP for Foxglove: true and estimated pose, covariance, "
        "landmarks seen, d, phi, h, the target velocity (docs/results.md: Looking at an episode)",
    )
    common(p)
    p.formatter_class = HelpFormatter
    return p


def run(args) -> int:
    from blurnav.runtime_py.policies import parse_policy
    from blurnav.sim.generator import world_for
    from blurnav.trainer.evaluate import evaluate
    from blurnav.trainer.loop import run_episode
    from blurnav.trainer.worlds import resolve_worlds

    cfg = config_of(args)
    parse_policy(args.policy, cfg.policy)  # a bad policy file is refused first
    kind, _, path = args.policy.partition(":")
    from_file = path if kind in ("learned", "clusters") else None
    scenario, which = resolve_worlds(args.scenario, args.family, from_file)
    if args.scenario is None and not args.family and from_file is not None:
        print(f"eval: on {which}", file=sys.stderr)  # the file's worlds, said once
    s = evaluate(
        cfg,
        scenario,
        args.policy,
        args.episodes,
        args.seed,
        args.workers,
        progress=not args.json,
        runtime=args.runtime,
    )
    if args.plot or args.mcap or args.animate:
        first = world_for(scenario, args.seed)
        res = run_episode(cfg, first, parse_policy(args.policy, cfg.policy), args.seed, True)
        if args.plot:
            from blurnav.trainer.plots import plot_episode

            plot_episode(res, first, args.plot, f"{args.policy} on {first.name}")
        if args.animate:
            from blurnav.trainer.plots import animate_episode

            body = (cfg.robot.length, cfg.robot.width)
            n = animate_episode(res, first, args.animate, body, f"{args.policy} on {first.name}")
            if not args.json:
                print(f"wrote {args.animate}: {n} frames of episode seed {args.seed}")
        if args.mcap:
            from blurnav.trainer.mcap_log import write_mcap

            n = write_mcap(res, args.mcap)
            if not args.json:
                print(f"wrote {args.mcap}: {n} messages of episode seed {args.seed}")
    if args.json:
        print(json.dumps(s.to_json()))
    else:
        print(
            f"{s.policy} on {s.scenario}, {s.episodes} episodes (seeds {s.seed}..):\n"
            f"  success rate     {s.success_rate:.1%}\n"
            f"  time to goal     {s.time_mean_s:.2f} {pm(s.time_ci95_s)} s (95 % CI; "
            "failures count at their world's timeout)\n"
            f"  stops / episode  {s.stops_mean:.2f}\n"
            f"  timeouts         {s.timeouts}\n"
            f"  lost             {s.lost}"
            + (
                f"\n  outside learned {s.outside:.2%} of the decisions in a state beyond the "
                "ranges it learned from"
                if s.outside is not None
                else ""
            )
        )
    return 0
