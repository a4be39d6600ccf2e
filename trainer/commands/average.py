"""blurnav average: one learned policy from runs that differ only in their seed
(trainer.train.average_policies)."""

import argparse

from blurnav.trainer.commands._args import HelpFormatter

NAME = "average"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "average",
        help="one learned policy from runs that differ only in their seed: their mean weights",
    )
    p.add_argument("policies", nargs="+", help="learned policy files (JSON), two or more")
    p.add_argument("--out", required=True, help="policy artifact to write (JSON)")
    p.formatter_class = HelpFormatter
    return p


def run(args) -> int:
    from blurnav.trainer.train import average_policies

    doc = average_policies(args.policies, args.out)
    print(f"wrote {args.out} (sha256 {doc['sha256'][:12]}): the mean of seeds {doc['seeds']}")
    return 0
