"""The options and helpers the subcommands share: a config with its robot file and overrides,
the workers and runtime, the job backend, and the number formats of their output."""

import argparse
import math

from blurnav.trainer.argtypes import workers_int
from blurnav.trainer.config import load_config
from blurnav.trainer.stats import pm

__all__ = [
    "HelpFormatter",
    "backend_args",
    "common",
    "config_args",
    "config_of",
    "floats",
    "pm",
]


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's defaults in the help, as cantools shows them, where they say something: not
    for an option without a default (None, False, an empty list) nor one whose help already
    names its default."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default in (None, False, [], ()) or "default" in text:
            return text
        return super()._get_help_string(action)


def floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected one or more finite numbers, got {text!r}")
    return values


def config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default=None, help="config TOML (default configs/blurnav.toml)")
    p.add_argument(
        "--robot",
        default=None,
        help="robot file (a name in configs/robots/ or a path): body, wheels, limits, camera "
        "and odometry over the config's, before --set (default: the config's robot)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config value (repeatable), e.g. --set world.landmark_density=10",
    )


def config_of(args):
    """The config of a command's --config, --robot and --set."""
    return load_config(args.config, args.set, args.robot)


def common(p: argparse.ArgumentParser) -> None:
    config_args(p)
    p.add_argument("--workers", type=workers_int, default=1, help="local processes (joblib)")
    p.add_argument(
        "--runtime",
        choices=["py", "c"],
        default="py",
        help="onboard runtime: filterpy (py) or the C core through cffi (c)",
    )


def backend_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--backend",
        choices=["joblib", "dask"],
        default="joblib",
        help="where the jobs run: local processes (joblib) or dask.distributed "
        "(a LocalCluster of --workers processes unless --scheduler is given)",
    )
    p.add_argument("--scheduler", default=None, help="dask scheduler address, tcp://HOST:PORT")
