"""blurnav compare: the ratio and significance of two `eval --json` outputs (trainer.compare)."""

import argparse

from blurnav.trainer.commands._args import (
    HelpFormatter,
)

NAME = "compare"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "compare",
        help="ratio and significance of two `eval --json` outputs: paired tests (t and Wilcoxon) "
        "when both ran the same seeds, else Welch's t-test",
    )
    p.add_argument("a", help="eval JSON of policy A")
    p.add_argument("b", help="eval JSON of policy B (or a sweep.json: its best constant/dual)")
    p.add_argument(
        "--pick",
        choices=["best_constant", "best_dual"],
        default=None,
        help="with a sweep.json as B: which of its baselines to compare with",
    )
    p.add_argument(
        "--paired",
        action="store_true",
        help="require the paired tests (refuse runs over different seeds); without it they are "
        "used whenever the seeds agree",
    )
    p.formatter_class = HelpFormatter
    return p


def run(args) -> int:
    from blurnav.trainer.compare import compare, read_result

    a, b = read_result(args.a), read_result(args.b, args.pick)
    print(compare(a, b, (args.a, args.b), args.paired))
    return 0
