"""blurnav sweep: constant-velocity and dual-mode threshold sweeps (trainer.sweep)."""

import argparse
from pathlib import Path

from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import (
    positive_int,
    seed_int,
)
from blurnav.trainer.commands._args import (
    HelpFormatter,
    backend_args,
    common,
    config_of,
    floats,
)

NAME = "sweep"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("sweep", help="constant-velocity and dual-mode threshold sweeps")
    p.add_argument("--scenario", default="hallway", help="scenario name or TOML path")
    p.add_argument("--episodes", type=positive_int, default=100, help="episodes per baseline")
    p.add_argument("--seed", type=seed_int, default=1, help="episode i uses seed SEED+i")
    p.add_argument("--constants", type=floats, default=None, help="e.g. 0.1,0.2,0.4,1.0")
    p.add_argument("--thresholds", type=floats, default=None, help="e.g. -12,-10,-8")
    p.add_argument("--out", default="results/sweep", help="output folder")
    common(p)
    backend_args(p)
    p.formatter_class = HelpFormatter
    return p


def run(args) -> int:
    from blurnav.trainer.jobs import Backend
    from blurnav.trainer.sweep import DEFAULT_CONSTANTS, DEFAULT_THRESHOLDS, run_sweep, write_sweep

    if args.episodes < 2:
        raise ValueError("a sweep compares policies by Welch's test: it needs --episodes >= 2")
    cfg = config_of(args)
    scenario = load_scenario(args.scenario)
    result = run_sweep(
        cfg,
        scenario,
        args.episodes,
        args.seed,
        args.constants if args.constants is not None else DEFAULT_CONSTANTS,
        args.thresholds if args.thresholds is not None else DEFAULT_THRESHOLDS,
        args.workers,
        progress=True,
        backend=Backend.from_args(args),
    )
    for p in write_sweep(result, args.out):
        print(f"wrote {p}")
    print(Path(args.out, "sweep.md").read_text())
    return 0
