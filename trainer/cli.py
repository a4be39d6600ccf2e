"""The `blurnav` command line."""

import argparse
import json
import sys
from pathlib import Path

from sim.scenario import load_scenario
from trainer.config import load_config

__all__ = ["main"]


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    return v


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default=None, help="config TOML (default configs/blurnav.toml)")
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config value (repeatable), e.g. --set world.landmark_density=10",
    )
    p.add_argument("--workers", type=_positive_int, default=1, help="local processes (joblib)")
    p.add_argument("--debug", action="store_true", help="show tracebacks")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="blurnav", description=__doc__)
    sub = ap.add_subparsers(dest="cmd", required=True)

    ev = sub.add_parser("eval", help="evaluate a policy: time to goal, success, stops")
    ev.add_argument("--policy", required=True, help="constant:V | dual:H")
    ev.add_argument("--scenario", default="hallway", help="scenario name or TOML path")
    ev.add_argument("--episodes", type=_positive_int, default=100)
    ev.add_argument("--seed", type=int, default=1, help="episode i uses seed SEED+i")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.add_argument("--plot", metavar="PNG", help="draw the first episode like Fig. 6")
    _common(ev)

    sw = sub.add_parser("sweep", help="constant-velocity and dual-mode threshold sweeps")
    sw.add_argument("--scenario", default="hallway")
    sw.add_argument("--episodes", type=_positive_int, default=100)
    sw.add_argument("--seed", type=int, default=1)
    sw.add_argument("--constants", type=_floats, default=None, help="e.g. 0.1,0.2,0.4,1.0")
    sw.add_argument("--thresholds", type=_floats, default=None, help="e.g. -12,-10,-8")
    sw.add_argument("--out", default="results/sweep", help="output folder")
    _common(sw)
    return ap


def _cmd_eval(args) -> int:
    from runtime_py.policies import parse_policy
    from trainer.episode import run_episode
    from trainer.evaluate import evaluate
    from trainer.plots import plot_episode

    cfg = load_config(args.config, args.set)
    scenario = load_scenario(args.scenario)
    parse_policy(args.policy, cfg.policy)
    s = evaluate(
        cfg, scenario, args.policy, args.episodes, args.seed, args.workers, progress=not args.json
    )
    if args.plot:
        res = run_episode(cfg, scenario, parse_policy(args.policy, cfg.policy), args.seed, True)
        plot_episode(res, scenario, args.plot, f"{args.policy} on {scenario.name}")
    if args.json:
        print(json.dumps(s.to_json()))
    else:
        print(
            f"{s.policy} on {s.scenario}, {s.episodes} episodes (seeds {s.seed}..):\n"
            f"  success rate     {s.success_rate:.1%}\n"
            f"  time to goal     {s.time_mean_s:.2f} ± {s.time_ci95_s:.2f} s (95 % CI; "
            f"failures count at the {scenario.timeout_s:g} s timeout)\n"
            f"  stops / episode  {s.stops_mean:.2f}\n"
            f"  timeouts         {s.timeouts}\n"
            f"  lost             {s.lost}"
        )
    return 0


def _cmd_sweep(args) -> int:
    from trainer.sweep import DEFAULT_CONSTANTS, DEFAULT_THRESHOLDS, run_sweep, write_sweep

    cfg = load_config(args.config, args.set)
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
    )
    for p in write_sweep(result, args.out):
        print(f"wrote {p}")
    print(Path(args.out, "sweep.md").read_text())
    return 0


COMMANDS = {"eval": _cmd_eval, "sweep": _cmd_sweep}


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return COMMANDS[args.cmd](args)
    except (ValueError, OSError) as e:
        if args.debug:
            raise
        print(f"blurnav: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("blurnav: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
