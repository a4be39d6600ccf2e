"""blurnav hil: the C runtime as a CAN controller node against the simulated robot's devices
(trainer.hil)."""

import argparse
import json

from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import (
    positive_int,
    probability,
    seed_int,
)
from blurnav.trainer.commands._args import (
    HelpFormatter,
    common,
    config_of,
    pm,
)
from blurnav.trainer.config import load_drives

NAME = "hil"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("hil", help="hardware-in-the-loop: the C runtime as a CAN node")
    p.add_argument("--policy", required=True, help="clusters:PATH")
    p.add_argument("--scenario", default="hallway", help="scenario name or TOML path")
    p.add_argument("--episodes", type=positive_int, default=100, help="episodes to run")
    p.add_argument("--seed", type=seed_int, default=1, help="episode i uses seed SEED+i")
    p.add_argument(
        "--interface", default="virtual", help="python-can interface (virtual, socketcan)"
    )
    p.add_argument("--channel", default=None, help="bus channel (socketcan: vcan0)")
    p.add_argument("--loss", type=probability, default=0.0, help="random frame loss on every node")
    p.add_argument("--log", metavar="FILE", help="write the bus traffic (.asc or .blf)")
    p.add_argument(
        "--mcap",
        metavar="FILE",
        help="the episode as MCAP for Foxglove: the world's and the C node's topics as eval "
        "--mcap writes them, and every bus frame decoded by the DBC (/can/<MESSAGE>)",
    )
    p.add_argument(
        "--motor-profile",
        choices=("blurnav", "cia402"),
        default="blurnav",
        help="the wheel drives: blurnav's own frames, or CANopen CiA 402 drives",
    )
    p.add_argument(
        "--drives",
        metavar="TOML",
        default=None,
        help="the CiA 402 drive file (default configs/drives/cia402.toml)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    common(p)
    p.formatter_class = HelpFormatter
    return p


def run(args) -> int:
    from blurnav.runtime_py.policies.clusters import ClusterPolicy
    from blurnav.trainer.hil import run_hil

    if not args.policy.startswith("clusters:"):
        raise ValueError(
            f"hil runs the C runtime with a cluster policy: clusters:PATH, got {args.policy!r}"
        )
    if args.interface != "virtual" and args.workers > 1:
        raise ValueError("one kernel CAN bus carries one run at a time: use --workers 1")
    if (args.log or args.mcap) and args.episodes != 1:
        raise ValueError("--log and --mcap record one run: use them with --episodes 1")
    if args.drives is not None and args.motor_profile != "cia402":
        raise ValueError("--drives describes CiA 402 drives: use it with --motor-profile cia402")
    cfg = config_of(args)
    drives = load_drives(args.drives) if args.motor_profile == "cia402" else None
    scenario = load_scenario(args.scenario)
    policy = ClusterPolicy.load(args.policy.split(":", 1)[1])
    s, doc = run_hil(
        cfg,
        scenario,
        policy,
        args.policy,
        args.seed,
        args.episodes,
        args.workers,
        progress=not args.json,
        interface=args.interface,
        channel=args.channel,
        loss=args.loss,
        log_path=args.log,
        drives=drives,
        mcap_path=args.mcap,
    )
    if args.json:
        print(json.dumps(doc))
    else:
        print(
            f"{s.policy} on {s.scenario} over CAN ({args.interface}, {args.motor_profile} "
            f"drives), {s.episodes} episodes "
            f"(seeds {s.seed}..):\n"
            f"  success rate     {s.success_rate:.1%}\n"
            f"  time to goal     {s.time_mean_s:.2f} {pm(s.time_ci95_s)} s (95 % CI)\n"
            f"  frames / tick    {doc['frames_per_tick']:.2f}\n"
            f"  controller       {doc['controller_rx_frames']} frames taken, "
            f"faults {doc['controller_faults']}"
        )
    return 0
