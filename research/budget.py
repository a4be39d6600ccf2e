"""`make budget`: does the learner get better with more learning episodes than the paper's 500?

The learner's target (<= 10.7 s on the hallway, 1.28 x the blur-free floor of `make oracle`) is met
with little to spare, and on the short paths the learned policies brake for the goal less than
would pay (`make transfer`). Either could be a learner that has not converged in 500 episodes. This
probe trains policies from the same seeds with several episode budgets, with the shipped config on
the C core, on the hallway and on the 2 m path (the cells of `make reproduce-shipped`), and
evaluates each greedily on the tables' worlds (seeds 1..100), recorded: the time to goal, the
episodes that slow down near the goal (below the fastest action within `NEAR_GOAL_D` of it) and
those that miss it (`research.transfer`); and the mean time of the last CURVE_TAIL learning
episodes (exploring), which shows whether learning has levelled off. Each budget's policies are
compared with the first budget's by Welch's t-test over the per-policy means; the hallway's with
the sweep's best dual-mode controller. Table 2's short paths at each budget: the hallway policies
are also tested on the 4 m and 2 m paths (TRANSFER_TESTS), beside the policies learned there with
the same budget: do the paper's losses at the short paths (12 % and 28 %), smaller in our
reproduction, grow with more learning?

Training seed s of a cell is the same at every budget, so a longer run starts as the shorter one
(its episodes 1..500 are the same), except that the shipped weights are the mean over the last
`learning.average_last` episodes. Results are cached under `<cache>/runs`, named by their inputs.
Writes `<out>/budget.md` (and .json).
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
from blurnav.trainer.jobs import inputs_digest
from blurnav.trainer.report import add_cache_argument, default_cache, write_tables
from blurnav.trainer.reproduce import CELLS, EVAL_SEED, pooled_over_policies
from blurnav.trainer.stats import welch
from blurnav.trainer.sweep import read_sweep
from blurnav.trainer.train import train
from research.transfer import NEAR_GOAL_D, profile_policy, summarize_profiles

__all__ = ["CELLS_PROBED", "CURVE_TAIL", "TRANSFER_TESTS", "main"]

CELLS_PROBED = ("hallway", "length4", "length2")
"""The main job's path, and Table 2's two short paths: braking for the goal pays most on the
2 m path (`make transfer`)."""
TRANSFER_TESTS = ("length4", "length2")
"""Where the hallway policies are tested beside the policies learned there (Table 2)."""
CURVE_TAIL = 250
"""Episodes at the end of the learning curve whose mean time (exploring, epsilon-greedy) is
reported: has learning levelled off, or does it drift?"""


def _policy_path(config, cell: str, seed: int, episodes: int, runs: Path) -> Path:
    cfg = load_config(config, CELLS[cell].overrides)
    doc = {"config": cfg.cache_raw, "scenario": CELLS[cell].scenario, "seed": seed}
    doc["episodes"] = episodes
    return runs / f"{cell}-{episodes}-{seed}-{inputs_digest(doc)}.json"


def _job(config, cell: str, seed: int, episodes: int, eval_episodes: int, runs: Path) -> dict:
    c = CELLS[cell]
    cfg = load_config(config, c.overrides)
    path = _policy_path(config, cell, seed, episodes, runs)
    result = path.with_suffix(f".eval{eval_episodes}.json")
    if result.is_file():
        return json.loads(result.read_text())
    art = train(cfg, load_scenario(c.scenario), episodes, seed, path, runtime="c")
    s = summarize_profiles(profile_policy(config, path, cell, eval_episodes, "c"))
    r = {**s, "eval_episodes": s["episodes"], "cell": cell, "seed": seed, "episodes": episodes}
    r["learning_tail_s"] = float(np.mean(art["curve"]["time_s"][-CURVE_TAIL:]))
    write_text_atomic(result, json.dumps(r))
    return r


def _transfer_job(config, seed: int, episodes: int, tested: str, eval_episodes: int, runs) -> dict:
    """The hallway policy of (seed, episodes), learned by `_job`, tested on the cell `tested`."""
    path = _policy_path(config, "hallway", seed, episodes, runs)
    result = path.with_suffix(f".on-{tested}.eval{eval_episodes}.json")
    if result.is_file():
        return json.loads(result.read_text())
    s = summarize_profiles(profile_policy(config, path, tested, eval_episodes, "c"))
    r = {**s, "eval_episodes": s["episodes"], "cell": tested, "seed": seed, "episodes": episodes}
    r["learned_on"] = "hallway"
    write_text_atomic(result, json.dumps(r))
    return r


def _row(rows: list[dict], first: list[dict]) -> dict:
    pooled = pooled_over_policies(rows)
    w = welch(pooled["per_policy_s"], [r["time_mean_s"] for r in first])
    return {
        **pooled,
        "slow_near_goal": float(np.mean([r["slow_near_goal"] for r in rows])),
        "missed_goal": float(np.mean([r["missed_goal"] for r in rows])),
        "learning_tails_s": [r["learning_tail_s"] for r in rows],
        "ratio_to_first": w.ratio,
        "p_vs_first": w.p,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.budget")
    ap.add_argument("--config", default=None, help="the config (default configs/blurnav.toml)")
    ap.add_argument("--seeds", type=positive_int, default=8, help="policies per cell and budget")
    ap.add_argument(
        "--budgets", type=positive_int, nargs="+", default=[500, 1000, 2000], help="episodes"
    )
    ap.add_argument("--eval-episodes", type=positive_int, default=100)
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument("--dual", default="results/sweep_hallway/sweep.json", help="the sweep's JSON")
    ap.add_argument(
        "--main-eval",
        default="results/eval_learned.json",
        help="the main policy's evaluation (training seed 1, 500 episodes): a cross-check",
    )
    ap.add_argument("--out", default="results/budget")
    add_cache_argument(ap)
    args = ap.parse_args(argv)
    if args.seeds < 2:
        ap.error("--seeds must be at least 2 (the t-test needs two policies per budget)")
    best_dual = read_sweep(ap, args.dual)["best_dual"]
    runs = Path(args.cache or default_cache(args.out)) / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    jobs = [(c, s, n) for c in CELLS_PROBED for n in args.budgets for s in range(1, args.seeds + 1)]
    it = Parallel(n_jobs=args.workers, return_as="generator")(
        delayed(_job)(args.config, c, s, n, args.eval_episodes, runs) for c, s, n in jobs
    )
    results = list(tqdm(it, total=len(jobs), desc="budget"))
    tjobs = [
        (s, n, t) for t in TRANSFER_TESTS for n in args.budgets for s in range(1, args.seeds + 1)
    ]
    it = Parallel(n_jobs=args.workers, return_as="generator")(
        delayed(_transfer_job)(args.config, s, n, t, args.eval_episodes, runs) for s, n, t in tjobs
    )
    transferred = list(tqdm(it, total=len(tjobs), desc="budget, Table 2"))
    table = {}
    for cell in CELLS_PROBED:
        by = {
            n: [r for r in results if (r["cell"], r["episodes"]) == (cell, n)] for n in args.budgets
        }
        table[cell] = {n: _row(by[n], by[args.budgets[0]]) for n in args.budgets}
    config = f" --config {args.config}" if args.config else ""
    budgets = " ".join(str(n) for n in args.budgets)
    lines = [
        f"`python -m research.budget{config} --seeds {args.seeds} --budgets {budgets} "
        f"--eval-episodes {args.eval_episodes}`: per cell and budget, {args.seeds} policies "
        f"(training seeds 1..{args.seeds}), each evaluated greedily on seeds "
        f"{EVAL_SEED}..{EVAL_SEED + args.eval_episodes - 1}, C core. Mean and 95 % CI over the "
        "policies' mean times; Welch's t-test against the first budget over the same. Slows near "
        f"the goal: below the fastest action within {NEAR_GOAL_D:g} m of it (by the estimate).",
        "",
        f"Best dual-mode on the hallway (`make sweep`): {best_dual['policy']}, "
        f"{best_dual['time_mean_s']:.2f} s.",
        "",
    ]
    main_eval = Path(args.main_eval)
    first = [r for r in results if (r["cell"], r["seed"], r["episodes"]) == ("hallway", 1, 500)]
    if first and args.config is None and main_eval.is_file():
        want = json.loads(main_eval.read_text())
        lines += [
            f"Cross-check: the hallway policy of seed 1 at 500 episodes takes "
            f"{first[0]['time_mean_s']:.3f} s here; the main policy (`make train`, the same seed "
            f"and episodes, on filterpy) {want['time_mean_s']:.3f} s in `{main_eval}`.",
            "",
        ]
    lines += [
        "| cell | learning episodes | time [s] (95 % CI) | per policy [s] | / first budget (p) "
        "| / best dual-mode | success | slows near the goal | misses the goal | while learning, "
        f"last {CURVE_TAIL} episodes, per policy [s] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cell, rows in table.items():
        for n, r in rows.items():
            dual = r["time_mean_s"] / best_dual["time_mean_s"] if cell == "hallway" else None
            lines.append(
                f"| {cell} | {n} | {r['time_mean_s']:.2f} ± {r['time_ci95_s']:.2f} | "
                f"{', '.join(f'{x:.2f}' for x in r['per_policy_s'])} | "
                f"{r['ratio_to_first']:.3f} ({r['p_vs_first']:.2g}) | "
                f"{'—' if dual is None else f'{dual:.3f}'} | {100 * r['success_rate']:.0f} % | "
                f"{100 * r['slow_near_goal']:.0f} % | {100 * r['missed_goal']:.1f} % | "
                f"{', '.join(f'{x:.2f}' for x in r['learning_tails_s'])} |"
            )
    lines += [
        "",
        "Table 2 at each budget: the hallway policies tested on the short paths, beside the "
        "policies learned there with the same budget (Welch over the per-policy means).",
        "",
        "| test path | learning episodes | learned on the 8 m hallway [s] | learned on the test "
        "path [s] | hallway / matching (p) | slows near the goal: hallway, matching "
        "| misses the goal: hallway, matching |",
        "|---|---|---|---|---|---|---|",
    ]
    table2 = {}
    for t in TRANSFER_TESTS:
        table2[t] = {}
        for n in args.budgets:
            rows = [r for r in transferred if (r["cell"], r["episodes"]) == (t, n)]
            a, b = pooled_over_policies(rows), table[t][n]
            w = welch(a["per_policy_s"], b["per_policy_s"])
            a["slow_near_goal"] = float(np.mean([r["slow_near_goal"] for r in rows]))
            a["missed_goal"] = float(np.mean([r["missed_goal"] for r in rows]))
            table2[t][n] = {"hallway": a, "ratio": w.ratio, "p": w.p}
            lines.append(
                f"| {t} | {n} | {a['time_mean_s']:.2f} ± {a['time_ci95_s']:.2f} | "
                f"{b['time_mean_s']:.2f} ± {b['time_ci95_s']:.2f} | {w.ratio:.3f} ({w.p:.2g}) | "
                f"{100 * a['slow_near_goal']:.0f} %, {100 * b['slow_near_goal']:.0f} % | "
                f"{100 * a['missed_goal']:.1f} %, {100 * b['missed_goal']:.1f} % |"
            )
    doc = {
        "best_dual": best_dual,
        "cells": {c: {str(n): r for n, r in t.items()} for c, t in table.items()},
        "table2": {c: {str(n): r for n, r in t.items()} for c, t in table2.items()},
    }
    write_tables(args.out, "budget", lines, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
