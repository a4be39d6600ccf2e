"""blurnav train: learn a velocity policy with Sarsa(lambda) (trainer.train), one run or several
averaged."""

import argparse
from pathlib import Path

from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import (
    positive_int,
    seed_int,
)
from blurnav.trainer.commands._args import (
    HelpFormatter,
    common,
    config_of,
)

NAME = "train"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("train", help="learn a velocity policy with Sarsa(lambda)")
    where = p.add_mutually_exclusive_group()
    where.add_argument(
        "--scenario", default="hallway", help="scenario name or TOML path to learn in"
    )
    where.add_argument(
        "--family",
        nargs="+",
        default=None,
        help="learn over families of generated worlds (configs/families/NAME.toml or paths): "
        "episode k in a world of family k mod their number, drawn from the episode's seed",
    )
    p.add_argument("--episodes", type=positive_int, default=None, help="default: learning.episodes")
    p.add_argument("--seed", type=seed_int, default=1, help="seed of the run (episode k: SEED, k)")
    p.add_argument(
        "--runs",
        type=positive_int,
        default=1,
        help="learn this many runs (seeds SEED.., on --workers processes) and write their mean "
        "weights; each run is kept in --runs-dir, an interrupted one resumes on the next call",
    )
    p.add_argument(
        "--runs-dir",
        default=None,
        help="where --runs keeps its runs (default build/runs/<OUT's name>)",
    )
    p.add_argument("--out", required=True, help="policy artifact to write (JSON)")
    p.add_argument("--resume", action="store_true", help="continue from OUT.ckpt")
    common(p)
    p.formatter_class = HelpFormatter
    return p


def run(args) -> int:
    from blurnav.trainer.plots import plot_curve
    from blurnav.trainer.train import checkpoint_path, train

    ckpt = checkpoint_path(args.out)
    if ckpt.is_file() and not args.resume:
        # a fresh start would overwrite the interrupted run's progress
        raise ValueError(
            f"{ckpt}: an interrupted run's checkpoint; --resume continues it, "
            "deleting it starts over"
        )
    cfg = config_of(args)
    if args.family is not None:
        from blurnav.sim.generator import load_family

        scenario = tuple(load_family(f) for f in args.family)
    else:
        scenario = load_scenario(args.scenario)
    episodes = args.episodes if args.episodes is not None else cfg.learning.episodes
    if args.runs > 1:
        from blurnav.trainer.train import train_runs

        runs_dir = Path(args.runs_dir or Path("build") / "runs" / Path(args.out).stem)
        try:
            doc = train_runs(
                cfg,
                scenario,
                episodes,
                args.seed,
                args.runs,
                args.out,
                runs_dir,
                args.workers,
                args.runtime,
            )
        except KeyboardInterrupt:
            print(f"blurnav: interrupted; the same command resumes the runs in {runs_dir}")
            return 130
        print(
            f"wrote {args.out} (sha256 {doc['sha256'][:12]}): the mean of {args.runs} runs, "
            f"seeds {doc['seeds']}, each of {episodes} episodes (kept in {runs_dir})"
        )
        return 0
    try:
        doc = train(
            cfg,
            scenario,
            episodes,
            args.seed,
            args.out,
            args.resume,
            progress=True,
            runtime=args.runtime,
        )
    except KeyboardInterrupt:
        print(f"blurnav: interrupted; resume with --resume (checkpoint {ckpt})")
        return 130
    png = Path(args.out).with_suffix(".curve.png")
    plot_curve(doc["curve"], png, f"{doc['scenario']}, seed {args.seed}")
    c = doc["curve"]
    last = c["time_s"][-50:]
    print(
        f"wrote {args.out} (sha256 {doc['sha256'][:12]}), learning curve {png}\n"
        f"  {episodes} episodes, {sum(c['steps'])} decisions; mean time of the last "
        f"{len(last)} episodes {sum(last) / len(last):.2f} s (with exploration)"
    )
    return 0
