"""`make compression`: does the default compression hold for every learned policy?

Learns the hallway policy with several seeds (`blurnav train --episodes 500 --seed S --runtime c`),
compresses each with the main job's command (`make compress`: the fewest clusters, at most 8,
within 1 % of the full policy on validation worlds 1001..1100), and evaluates the full and the
cluster policy on held-out worlds (101..200, neither sampled nor used for the choice): cluster
time / full time, paired over the same worlds, and both success rates. Writes a Markdown table
(OUT) and, with --json, its numbers (OUT with .json) for a table made from them.
The learned policies and cluster files are caches (build/cache/compression), named by their
inputs (the config, the seed, the episodes): a rerun reuses them, a changed config learns anew.

    python -m tools.compression --seeds 1-16 --json --out results/compression.md
"""

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from blurnav.runtime_py.policies import PolicyError
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.runtime_py.policies.learned import LearnedPolicy
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import positive_int
from blurnav.trainer.compress import REFINE, compress
from blurnav.trainer.config import ConfigError, load_config
from blurnav.trainer.evaluate import run_many, summarize
from blurnav.trainer.jobs import inputs_digest
from blurnav.trainer.stats import mean_ci95, paired
from blurnav.trainer.train import train

__all__ = ["main", "policy_path"]

ROOT = Path(__file__).resolve().parent.parent
CACHE = ROOT / "build" / "cache" / "compression"
H_WEIGHT = 3.0
"""The main job's (Makefile H_WEIGHT)."""
TARGET_MEAN, TARGET_MAX = 1.02, 1.04


def _seeds(text: str) -> list[int]:
    """'1-8' or '1,3,5'."""
    try:
        if "-" in text:
            a, b = (int(x) for x in text.split("-", 1))
            seeds = list(range(a, b + 1))
        else:
            seeds = [int(x) for x in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"seeds: '1-8' or '1,3,5', got {text!r}") from None
    if not seeds or min(seeds) < 0:
        raise argparse.ArgumentTypeError(f"seeds: at least one, none negative, got {text!r}")
    return seeds


def _mean_ci(values) -> str:
    """'10.731 ± 0.034 s': the mean and its 95 % CI over policies (trainer.stats.mean_ci95)."""
    m, ci = mean_ci95(values)
    return f"{m:.3f} ± {ci:.3f} s"


def policy_path(cfg, scenario, seed: int, episodes: int) -> Path:
    """Where the policy learned with `seed` is cached: named by everything it is learned from."""
    doc = {"config": cfg.cache_raw, "scenario": scenario.name, "seed": seed, "episodes": episodes}
    return CACHE / f"policy_s{seed}_e{episodes}-{inputs_digest(doc)}.json"


def _learned(cfg, scenario, seed: int, episodes: int) -> tuple[Path, bool]:
    """The policy learned with `seed` (from the cache if it is there), and whether it was
    learned in this run."""
    out = policy_path(cfg, scenario, seed, episodes)
    try:
        LearnedPolicy.load(out)
        return out, False
    except (OSError, PolicyError):
        pass
    resume = out.with_name(out.name + ".ckpt").exists()
    train(cfg, scenario, episodes, seed, out, resume=resume, runtime="c")
    return out, True


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=_seeds, default=_seeds("1-8"), help="training seeds (1-8)")
    ap.add_argument("--episodes", type=positive_int, default=500, help="training episodes")
    ap.add_argument("--eval-seed", type=int, default=101, help="held-out worlds: S..S+N-1")
    ap.add_argument("--eval-episodes", type=positive_int, default=100)
    ap.add_argument("--workers", type=positive_int, default=2)
    ap.add_argument("--out", type=Path, default=None, help="Markdown table to write")
    ap.add_argument("--json", action="store_true", help="also write its numbers, OUT with .json")
    ap.add_argument(
        "--set", action="append", default=[], help="a config override (repeatable), e.g. "
        "learning.rbf_counts=[20,3,4]: another learner compressed the same way",
    )  # fmt: skip
    ap.add_argument(
        "--h-weight", type=float, default=H_WEIGHT,
        help=f"h's weight in the compression (blurnav compress --h-weight; default {H_WEIGHT:g}, "
        "the main job's)",
    )  # fmt: skip
    ap.add_argument(
        "--refine", choices=REFINE, default=REFINE[0],
        help="how the X-means models are refined (blurnav compress --refine; default q_regret)",
    )  # fmt: skip
    ap.add_argument(
        "--compare", action="store_true",
        help="exit 0 whether or not the targets are met: a comparison, not the benchmark",
    )  # fmt: skip
    args = ap.parse_args(argv)
    if args.eval_episodes < 2:
        ap.error("--eval-episodes must be >= 2 for a paired test")
    if args.json and args.out is None:
        ap.error("--json writes beside --out; name the table to write")
    if not (args.h_weight > 0 and np.isfinite(args.h_weight)):
        ap.error(f"--h-weight must be a finite number > 0, got {args.h_weight:g}")
    t0 = time.monotonic()
    try:
        cfg = load_config(None, args.set)
    except ConfigError as e:
        ap.error(str(e))
    scenario = load_scenario("hallway")
    CACHE.mkdir(parents=True, exist_ok=True)
    learned = Parallel(n_jobs=args.workers)(
        delayed(_learned)(cfg, scenario, s, args.episodes) for s in args.seeds
    )
    policies = [p for p, _ in learned]
    trained = sum(t for _, t in learned)
    seeds = list(range(args.eval_seed, args.eval_seed + args.eval_episodes))
    rows = []
    for s, path in zip(args.seeds, policies, strict=True):
        clusters = path.with_name(  # named as the policy it compresses, and how
            f"clusters_{args.refine}_h{args.h_weight:g}" + path.name.removeprefix("policy")
        )
        doc, _ = compress(
            cfg, scenario, path, clusters, None, "tools.compression",
            episodes=100, seed=1, h_weight=args.h_weight, refine_with=args.refine,
            workers=args.workers, runtime="c",
        )  # fmt: skip
        full = summarize("learned", scenario, args.eval_seed, run_many(
            cfg, scenario, LearnedPolicy.load(path), seeds, args.workers, runtime="c"))  # fmt: skip
        clus = summarize("clusters", scenario, args.eval_seed, run_many(
            cfg, scenario, ClusterPolicy.load(clusters), seeds, args.workers,
            runtime="c"))  # fmt: skip
        pr = paired(clus.times_s, full.times_s)
        sel = doc["selection"]
        val = next(c for c in sel["candidates"] if c["clusters"] == sel["chosen"])
        within = "no K" not in sel["reason"]
        rows.append((s, sel["chosen"], val["ratio"], within, full, clus, pr))
        print(f"seed {s}: K = {sel['chosen']}, held-out ratio {pr.ratio:.3f}", file=sys.stderr)
    ratios = np.array([r[6].ratio for r in rows])
    ok_mean, ok_max = ratios.mean() <= TARGET_MEAN, ratios.max() <= TARGET_MAX
    ok_success = all(r[5].success_rate == 1.0 for r in rows)
    e0, e1 = args.eval_seed, args.eval_seed + args.eval_episodes - 1
    sets = "".join(f" --set {o}" for o in args.set)
    if args.refine != REFINE[0]:
        sets += f" --refine {args.refine}"
    if args.h_weight != H_WEIGHT:
        sets += f" --h-weight {args.h_weight:g}"
    lines = [
        "# Compression across learned policies",
        "",
        f"`python -m tools.compression --seeds {args.seeds[0]}-{args.seeds[-1]}{sets}`, wall "
        f"time {time.monotonic() - t0:.0f} s on {args.workers} workers, "
        f"{trained} of {len(args.seeds)} policies learned in the run (the others from "
        "build/cache/compression).",
        f"Each policy: `blurnav train --episodes {args.episodes} --seed S --runtime c`, compressed "
        f"as `make compress` does (h weight {args.h_weight:g}, refined by {args.refine}, at most 8 "
        "clusters, the fewest within "
        f"1 % on validation worlds 1001..1100), evaluated on worlds {e0}..{e1}; ratio = cluster "
        "time / full time, paired over the same worlds (paired t and Wilcoxon signed-rank).",
        "",
        "| seed | K | validation ratio | K kept as | full [s] | clusters [s] | held-out ratio "
        "| mean diff [s] (95 % CI) | paired p | Wilcoxon p | success full / clusters |",
        "|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for s, k, vr, within, full, clus, pr in rows:
        how = "the fewest within 1 %" if within else "the fastest (none within 1 %)"
        lines.append(
            f"| {s} | {k} | {vr:.3f} | {how} | {full.time_mean_s:.2f} | {clus.time_mean_s:.2f} | "
            f"{pr.ratio:.3f} | {pr.mean_diff:+.3f} ± {pr.ci95_diff:.3f} | {pr.p:.2g} | "
            f"{pr.p_wilcoxon:.2g} | {100 * full.success_rate:.0f} % / "
            f"{100 * clus.success_rate:.0f} % |"
        )
    lines += [
        "",
        f"Held-out ratio: mean **{ratios.mean():.3f}** (target <= {TARGET_MEAN}: "
        f"{'met' if ok_mean else 'NOT met'}), largest **{ratios.max():.3f}** (target <= "
        f"{TARGET_MAX}: {'met' if ok_max else 'NOT met'}); cluster success 100 % in every row: "
        f"{'yes' if ok_success else 'NO'}. K kept: {', '.join(str(r[1]) for r in rows)}.",
        f"Mean time over the {len(rows)} policies on worlds {e0}..{e1}: full "
        f"{_mean_ci([r[4].time_mean_s for r in rows])}, clusters "
        f"{_mean_ci([r[5].time_mean_s for r in rows])} (95 % CI over policies).",
    ]
    text = "\n".join(lines) + "\n"
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
    if args.json:
        doc = {
            "eval_seed": args.eval_seed,
            "eval_episodes": args.eval_episodes,
            "rows": [
                {
                    "seed": s, "clusters": k, "validation_ratio": vr, "within_tolerance": within,
                    "full_time_s": full.time_mean_s, "clusters_time_s": clus.time_mean_s,
                    "ratio": pr.ratio, "p_paired": pr.p, "p_wilcoxon": pr.p_wilcoxon,
                    "success_full": full.success_rate, "success_clusters": clus.success_rate,
                }
                for s, k, vr, within, full, clus, pr in rows
            ],
        }  # fmt: skip
        args.out.with_suffix(".json").write_text(json.dumps(doc, indent=1) + "\n")
    print(text)
    return 0 if args.compare or (ok_mean and ok_max and ok_success) else 1


if __name__ == "__main__":
    sys.exit(main())
