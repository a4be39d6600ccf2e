"""blurnav firmware: build the node firmware for a board, with its memory report, or build and
program it (trainer.firmware)."""

import argparse
from pathlib import Path

from blurnav.trainer.commands._args import HelpFormatter, config_args, config_of
from blurnav.trainer.config import load_drives

NAME = "firmware"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "firmware",
        help="build the controller node's firmware for a board and report its memory (build), "
        "or build it and program it through an ST-LINK with OpenOCD (flash)",
    )
    p.add_argument("what", choices=["build", "flash"], help="build, or build and flash")
    p.add_argument(
        "--board",
        choices=["stm32f405"],
        default="stm32f405",
        help="the board: an STM32F405/407 with an 8 MHz crystal (STM32F4DISCOVERY, Netduino "
        "Plus 2)",
    )
    p.add_argument(
        "--drives",
        default=None,
        help="a drive file (configs/drives/*.toml): the node as CiA 402 master of those drives "
        "(default: blurnav's own motor drivers)",
    )
    p.add_argument(
        "--policy-header",
        default=None,
        help="the policy header to build in, or 'fixture' for the tests' (default: make "
        "compress's runtime_c/generated/nav_policy_data.h, which must exist)",
    )
    config_args(p)
    p.formatter_class = HelpFormatter
    return p


def run(args) -> int:
    from blurnav.trainer.firmware import stm32

    cfg = config_of(args)  # the parameters the image carries
    drives = load_drives(args.drives) if args.drives is not None else None
    policy = None if args.policy_header is None else Path(args.policy_header)
    return stm32(args.what, drives, policy, cfg)
