"""blurnav reproduce: the paper's experiments with K policies per cell (trainer.reproduce)."""

import argparse
import sys
from pathlib import Path

from blurnav.trainer.argtypes import (
    positive_int,
    workers_int,
)
from blurnav.trainer.commands._args import HelpFormatter, backend_args
from blurnav.trainer.config import load_config

NAME = "reproduce"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("reproduce", help="the paper's experiments with K policies per cell")
    p.add_argument("--policies", type=positive_int, default=50, help="K (the paper: 50)")
    p.add_argument("--episodes", type=positive_int, default=None, help="learning episodes")
    p.add_argument(
        "--eval-episodes", type=positive_int, default=100, help="evaluation episodes per policy"
    )
    p.add_argument("--out", default="results/reproduce", help="folder of the tables")
    p.add_argument(
        "--cache",
        default=None,
        help="folder of the learned policies and evaluations (default: build/cache/...)",
    )
    p.add_argument("--config", default=None, help="config TOML (default configs/blurnav.toml)")
    p.add_argument("--workers", type=workers_int, default=1, help="local processes (joblib)")
    p.add_argument(
        "--runtime", choices=["py", "c"], default="py", help="onboard runtime of every job"
    )
    backend_args(p)
    p.formatter_class = HelpFormatter
    return p


def run(args) -> int:
    import time

    from blurnav.trainer.jobs import Backend
    from blurnav.trainer.report import default_cache
    from blurnav.trainer.reproduce import reproduce, write_report

    load_config(args.config)  # refuse a bad config before any job starts
    t0 = time.perf_counter()
    res = reproduce(
        args.config,
        args.policies,
        args.cache or default_cache(args.out),
        Backend.from_args(args),
        args.episodes,
        args.eval_episodes,
        runtime=args.runtime,
    )
    print(f"reproduce: {time.perf_counter() - t0:.0f} s wall time", file=sys.stderr)
    cmd = f"blurnav reproduce --policies {args.policies}"
    if args.episodes:
        cmd += f" --episodes {args.episodes}"
    for p in write_report(res, args.out, cmd):
        print(f"wrote {p}")
    print(Path(args.out, "reproduce.md").read_text())
    return 0
