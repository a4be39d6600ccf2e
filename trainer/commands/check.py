"""blurnav check: the shipped cluster policy on the C runtime against the rules swept on your
worlds (trainer.check)."""

import argparse

from blurnav.trainer.argtypes import (
    positive_int,
    seed_int,
)
from blurnav.trainer.commands._args import (
    HelpFormatter,
    common,
    config_of,
)

NAME = "check"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "check",
        help="is the shipped policy worth it on your worlds? its cluster policy on the C runtime "
        "against the constants and the dual-mode rule swept on them",
    )
    p.add_argument(
        "--clusters",
        default="results/policy.clusters.json",
        help="the cluster policy to check (what the board runs)",
    )
    p.add_argument(
        "--scenario", nargs="+", default=[], help="scenario names or TOML paths, a set each"
    )
    p.add_argument(
        "--family", nargs="+", default=[], help="family names or TOML paths, a set of worlds each"
    )
    p.add_argument("--episodes", type=positive_int, default=50, help="episodes per set")
    p.add_argument(
        "--seed",
        type=seed_int,
        default=5001,
        help="episode i uses seed SEED+i (and world SEED+i of a family); the default lies "
        "apart from the seeds compression samples and validates on",
    )
    p.add_argument(
        "--also",
        action="append",
        default=[],
        metavar="SPEC",
        help="another policy to run beside it on the same episodes (learned:PATH, ...); repeatable",
    )
    p.add_argument(
        "--out", default=None, help="also write the tables (check.md) and numbers (check.json) here"
    )
    p.add_argument(
        "--cache",
        default="build/cache/check",
        help="folder where each finished run of episodes is kept: an interrupted check run "
        "again resumes there to the same numbers, and one run again reads them",
    )
    p.add_argument("--no-cache", action="store_true", help="keep no runs, read none")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    common(p)
    p.formatter_class = HelpFormatter
    return p


def run(args) -> int:
    import json
    import sys
    from pathlib import Path

    from blurnav.runtime_py.fileio import write_text_atomic
    from blurnav.trainer.check import run_check

    cfg = config_of(args)
    progress = None if args.json else (lambda m: print(f"  running {m}", file=sys.stderr))
    cache = None if args.no_cache else args.cache
    try:
        out, lines = run_check(
            cfg,
            args.clusters,
            args.scenario,
            args.family,
            args.also,
            args.episodes,
            args.seed,
            args.workers,
            progress,
            cache,
        )
    except KeyboardInterrupt:
        where = f"; the same command resumes from the runs kept in {cache}" if cache else ""
        print(f"blurnav: interrupted{where}", file=sys.stderr)
        return 130
    hint = ship_rule_hint(out, args)
    report = lines + ([hint] if hint is not None else [])
    if args.out:
        folder = Path(args.out)
        folder.mkdir(parents=True, exist_ok=True)
        write_text_atomic(folder / "check.json", json.dumps(out) + "\n")
        write_text_atomic(folder / "check.md", "\n".join(report) + "\n")
    print(json.dumps(out) if args.json else "\n".join(report))
    return 0


def ship_rule_hint(out: dict, args) -> str | None:
    """Where the check finds the cluster policy not worth it on the first group of sets, the
    command that writes the rule to use instead as a policy header (trainer.rules): the one
    set's best rule, or the one threshold for every set where it is at least as fast as the
    policy; None otherwise."""
    from blurnav.trainer.check import plain_verdict

    if not out["groups"]:
        return None
    v = out["groups"][0]["verdicts"][f"clusters:{out['clusters']}"]
    if plain_verdict(v).startswith("worth it"):
        return None
    if len(v["rows"]) == 1:
        spec = v["rows"][0]["dual"]["spec"]
    elif v.get("one_rule") is not None and v["ratio_to_one_rule"] >= 1.0:
        spec = v["one_rule"]  # one threshold for the building, as fast as the policy or more
    else:
        return None
    import shlex

    cmd = ["blurnav", "header", "--rule", spec]
    cmd += ["--config", args.config] if args.config else []
    cmd += ["--robot", args.robot] if args.robot else []
    cmd += [x for o in args.set for x in ("--set", o)]
    return (
        f"to run {spec} on the board instead: {shlex.join([*cmd, '--out', 'rule.h'])} "
        "(then make flash POLICY=rule.h; docs/your-robot.md)"
    )
