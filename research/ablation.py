"""`make ablation`: the learner's open choices, measured side by side.

Each variant trains policies on `hallway` from several seeds (500 episodes each) and evaluates
each greedily on the same worlds. Variants differ only by config overrides: the RBF grid's
entropy range, the RBF width, the policy decision period (0.1 s or 0.5 s), the RBF grid
(10 x 6 x 8, finer grids along h, or 10 x 3 x 4) and the initial Q (0 or the goal reward 100).
Training and evaluation run on the C core (`--runtime c`: the same learning curve as the
filterpy path, as `make bench` checks, in half the time). Prints a table; writes
results/ablation/ablation.md, or ablation_selected.md for an `--only` subset.
"""

import argparse
import json
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import positive_int, workers_int
from blurnav.trainer.config import load_config
from blurnav.trainer.evaluate import evaluate
from blurnav.trainer.jobs import inputs_digest
from blurnav.trainer.report import add_cache_argument, default_cache
from blurnav.trainer.train import train

__all__ = ["VARIANTS", "main"]

VARIANTS = {
    "base: 0.5 s, 10x3x4, h in [-16, -2], width 1, Q0 = 100": (),
    "h in [-16, -6] (the range before the gate)": ("learning.h_range=[-16.0, -6.0]",),
    "RBF width 0.5": ("learning.rbf_width=0.5",),
    "decision 0.1 s": ("policy.decision_period=0.1",),
    "grid 10x6x8": ("learning.rbf_counts=[10, 6, 8]",),
    "grid 10x3x6 (h centres 2.8 nats apart)": ("learning.rbf_counts=[10, 3, 6]",),
    "grid 10x3x8 (h centres 2 nats apart)": ("learning.rbf_counts=[10, 3, 8]",),
    "grid 5x3x8 (d centres 2.25 m apart)": ("learning.rbf_counts=[5, 3, 8]",),
    "RBF width 0.5, grid 10x3x8": ("learning.rbf_width=0.5", "learning.rbf_counts=[10, 3, 8]"),
    "Q0 = 0": ("learning.initial_q=0.0",),
}


def _job(
    name: str, overrides, seed: int, episodes: int, eval_episodes: int, out: Path, config=None
) -> dict:
    # cached under the hash of every input, so a changed config never reuses an old result
    cfg = load_config(config, overrides)
    doc = {"config": cfg.cache_raw, "seed": seed, "episodes": episodes, "eval": eval_episodes}
    tag = inputs_digest(doc)
    path = out / f"{tag}_{seed}.json"
    result = path.with_suffix(".eval.json")
    if result.is_file():  # (named by its inputs: the variant's label may have changed since)
        return {**json.loads(result.read_text()), "variant": name}
    hallway = load_scenario("hallway")
    train(cfg, hallway, episodes, seed, path, runtime="c")
    s = evaluate(cfg, hallway, f"learned:{path}", eval_episodes, 1, runtime="c")
    r = {"variant": name, "seed": seed, "time_mean_s": s.time_mean_s, "success": s.success_rate}
    write_text_atomic(result, json.dumps(r))
    return r


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.ablation")
    ap.add_argument("--config", default=None, help="the base config (default configs/blurnav.toml)")
    ap.add_argument("--seeds", type=positive_int, default=3)
    ap.add_argument("--episodes", type=positive_int, default=500)
    ap.add_argument("--eval-episodes", type=positive_int, default=60)
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument("--out", default="results/ablation")
    add_cache_argument(ap)
    ap.add_argument(
        "--only",
        action="append",
        metavar="TEXT",
        help="run only the variants whose name contains TEXT (repeatable)",
    )
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(args.cache or default_cache(out))
    cache.mkdir(parents=True, exist_ok=True)
    variants = {
        n: ov for n, ov in VARIANTS.items() if not args.only or any(t in n for t in args.only)
    }
    if not variants:
        ap.error(f"no variant matches {args.only}; variants: {', '.join(VARIANTS)}")
    jobs = [(name, ov, seed) for name, ov in variants.items() for seed in range(1, args.seeds + 1)]
    it = Parallel(n_jobs=args.workers, return_as="generator")(
        delayed(_job)(n, ov, s, args.episodes, args.eval_episodes, cache, args.config)
        for n, ov, s in jobs
    )
    rows = list(tqdm(it, total=len(jobs), desc="ablation"))
    config = f" --config {args.config}" if args.config else ""
    flags = "".join(f" --only '{t}'" for t in args.only or ())
    # the options that change the numbers, as a reader must type them to get these
    for key in ("episodes", "eval_episodes"):
        value = getattr(args, key)
        flags += f" --{key.replace('_', '-')} {value}" if value != ap.get_default(key) else ""
    lines = [
        f"`python -m research.ablation{config} --seeds {args.seeds}{flags}`: hallway, "
        f"{args.episodes} learning episodes per policy, each policy evaluated on seeds "
        f"1..{args.eval_episodes}.",
        "",
        "| variant | time to goal per seed [s] | mean [s] |",
        "|---|---|---|",
    ]
    for name in variants:
        t = [r["time_mean_s"] for r in rows if r["variant"] == name]
        lines.append(f"| {name} | {', '.join(f'{x:.2f}' for x in t)} | {np.mean(t):.2f} |")
    md = "\n".join(lines) + "\n"
    name = "ablation.md" if len(variants) == len(VARIANTS) else "ablation_selected.md"
    (out / name).write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
