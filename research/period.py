"""`make period`: does the learner gain from deciding more often, once its discount is per second?

The paper's learner decides every 0.5 s with gamma = 0.95 per decision. Deciding every 0.1 s with
the same gamma per decision would shorten its horizon fivefold (about 2 s), a different problem.
With `learning.discount_period` = 0.5 s (the shipped value), gamma and lambda are per 0.5 s: a
decision of length P discounts by gamma^(P / 0.5) and decays its traces by lambda^(P / 0.5), so
the decision period changes without changing the problem. The reward is the paper's (-P per
decision, +100 at the goal).

At each decision period (`--periods`), on the hallway's worlds 1..episodes (C core):
- the dual-mode thresholds of `make sweep`, deciding at that period: the baseline at that period;
- K policies learned with the shipped config at that period (training seeds 1..K), their
  discount per `--discount-period` seconds; and, at the periods in `--per-decision`, K policies
  whose gamma and lambda stay per decision (the discount tied to the period), for comparison.
`--first-seed` and `--first-world` move the training seeds and the worlds, so that a variant
chosen on the first ones can be confirmed on seeds and worlds that took no part in choosing it.
`--d-centres` repeats the rows for each number of RBF centres along d (the config's along phi
and h), against the same baselines.

Per row: the policies' mean time and 95 % CI, success, learned / best dual-mode at the same period
(paired t-test over the worlds of the policies' mean per world; the policies one by one, paired
at 95 %), and Welch's t-test of the per-policy means against the first period's; the blur-free
floor of `make oracle` for the ratio to it. Jobs are cached under `<cache>/runs`, named by their
inputs. Writes `<out>/period.md` (and with `--json` its numbers, period.json).
"""

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.runtime_py.policies import parse_policy
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import positive_int, workers_int
from blurnav.trainer.config import ConfigError, load_config
from blurnav.trainer.evaluate import scored_times
from blurnav.trainer.jobs import Backend, inputs_digest, run_jobs
from blurnav.trainer.loop import run_episode
from blurnav.trainer.report import add_cache_argument, default_cache, write_tables
from blurnav.trainer.stats import mean_ci95, paired, welch
from blurnav.trainer.sweep import DEFAULT_THRESHOLDS
from blurnav.trainer.train import train

__all__ = ["TARGET_S", "main"]

SCENARIO = "hallway"
TARGET_S = 10.7
"""The time-consistent learner's target on the hallway, s (1.28 x the blur-free floor)."""


def _evaluate(config, overrides, spec: str, worlds: range, path: Path) -> dict:
    if path.is_file():
        return json.loads(path.read_text())
    cfg = load_config(config, overrides)
    scenario = load_scenario(SCENARIO)
    policy = parse_policy(spec, cfg.policy)
    results = [run_episode(cfg, scenario, policy, s, runtime="c") for s in worlds]
    out = {
        "policy": spec,
        "times_s": scored_times(results, scenario).tolist(),
        "success": [bool(r.success) for r in results],
        "stops": [int(r.stops) for r in results],
    }
    write_text_atomic(path, json.dumps(out))
    return out


def _worlds_tag(worlds: range) -> str:
    """The evaluation's part of a cache name: the number of worlds, and the first if not 1."""
    return f"{len(worlds)}" if worlds.start == 1 else f"{len(worlds)}from{worlds.start}"


def _learn(config, overrides, seed: int, episodes: int, worlds: range, runs: Path) -> dict:
    cfg = load_config(config, overrides)
    doc = {"config": cfg.cache_raw, "scenario": SCENARIO, "seed": seed, "episodes": episodes}
    policy = runs / f"policy-{seed}-{inputs_digest(doc)}.json"
    result = policy.with_suffix(f".eval{_worlds_tag(worlds)}.json")
    if not result.is_file():
        art = train(cfg, load_scenario(SCENARIO), episodes, seed, policy, runtime="c")
        tail = float(np.mean(art["curve"]["time_s"][-100:]))
    else:
        tail = None
    r = _evaluate(config, overrides, f"learned:{policy}", worlds, result)
    if tail is not None:
        r["learning_tail_s"] = tail
        write_text_atomic(result, json.dumps(r))
    return {**r, "seed": seed}


def _overrides(period: float, discount_period: float, extra=(), counts=None) -> list[str]:
    """The overrides of a row: `extra` (--set), its period and discount, and with `counts` its
    RBF grid."""
    grid = [] if counts is None else [f"learning.rbf_counts={list(counts)!r}"]
    return [
        *extra,
        *grid,
        f"policy.decision_period={period!r}",
        f"learning.discount_period={discount_period!r}",
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.period")
    ap.add_argument("--config", default=None, help="the config (default configs/blurnav.toml)")
    ap.add_argument("--periods", type=float, nargs="+", default=[0.5, 0.2, 0.1], help="s")
    ap.add_argument(
        "--discount-period", type=float, default=0.5, help="s: gamma and lambda are per this"
    )
    ap.add_argument(
        "--per-decision",
        type=float,
        nargs="*",
        default=[0.1],
        help="periods also learned with gamma and lambda per decision",
    )
    ap.add_argument("--seeds", type=positive_int, default=8, help="policies per row")
    ap.add_argument("--first-seed", type=positive_int, default=1, help="the first training seed")
    ap.add_argument("--episodes", type=positive_int, default=100, help="worlds per evaluation")
    ap.add_argument("--first-world", type=positive_int, default=1, help="the first world's seed")
    ap.add_argument("--train-episodes", type=positive_int, default=None, help="the config's")
    ap.add_argument("--thresholds", type=float, nargs="+", default=list(DEFAULT_THRESHOLDS))
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument("--oracle", default="results/oracle/oracle.json", help="the floor's table")
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        help="a config override for every row, e.g. learning.rbf_counts=[10,3,8] (repeatable)",
    )
    ap.add_argument(
        "--d-centres",
        type=positive_int,
        nargs="+",
        default=None,
        help="the rows for each of these numbers of RBF centres along d (default: the config's)",
    )
    ap.add_argument("--out", default="results/period")
    ap.add_argument("--json", action="store_true", help="also write the numbers, period.json")
    add_cache_argument(ap)
    args = ap.parse_args(argv)
    if args.seeds < 2:
        ap.error("--seeds must be at least 2 (the CI over policies)")
    if args.episodes < 2:
        ap.error("--episodes must be at least 2 (the paired tests)")
    if not (math.isfinite(args.discount_period) and args.discount_period > 0.0):
        ap.error(f"--discount-period must be > 0 s, got {args.discount_period!r}")
    for p in args.per_decision:
        if p not in args.periods:
            ap.error(f"--per-decision {p:g} is not one of --periods")
    try:
        base = load_config(args.config, args.set)
    except ConfigError as e:
        ap.error(str(e))
    grids = [None]
    if args.d_centres is not None:
        _, n_phi, n_h = base.learning.rbf_counts
        grids = [(n, n_phi, n_h) for n in args.d_centres]
    rows_in = [(p, args.discount_period, g) for g in grids for p in args.periods]
    rows_in += [(p, 0.0, g) for g in grids for p in args.per_decision]
    for p, dp, g in rows_in:  # a period that is no whole number of ticks fails here, before any run
        try:
            load_config(args.config, _overrides(p, dp, args.set, g))
        except ConfigError as e:
            ap.error(str(e))
    train_episodes = args.train_episodes or base.learning.episodes
    runs = Path(args.cache or default_cache(args.out)) / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    worlds = range(args.first_world, args.first_world + args.episodes)
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    t0 = time.monotonic()

    def dual_call(p: float, t: float):
        ov = _overrides(p, 0.0, args.set)
        cfg = load_config(args.config, ov)
        spec = f"dual:{t:g}"
        # a dual-mode rule does not learn: its name leaves [learning] out, so that variants of
        # the learner share their baselines
        raw = {k: v for k, v in cfg.cache_raw.items() if k != "learning"}
        doc = {"config": raw, "spec": spec, "episodes": args.episodes}
        if worlds.start != 1:
            doc["first_world"] = worlds.start
        return _evaluate, (args.config, ov, spec, worlds, runs / f"dual-{inputs_digest(doc)}.json")

    calls = [dual_call(p, t) for p in args.periods for t in args.thresholds]
    flat = run_jobs(calls, Backend("joblib", args.workers), "period, dual-mode")
    n = len(args.thresholds)
    duals = {
        p: min(flat[i * n : (i + 1) * n], key=lambda r: np.mean(r["times_s"]))
        for i, p in enumerate(args.periods)
    }
    calls = [
        (_learn, (args.config, _overrides(p, dp, args.set, g), s, train_episodes, worlds, runs))
        for p, dp, g in rows_in
        for s in seeds
    ]
    flat = run_jobs(calls, Backend("joblib", args.workers), "period, learning")
    learned = {row: flat[i * args.seeds : (i + 1) * args.seeds] for i, row in enumerate(rows_in)}
    wall = time.monotonic() - t0
    floor = None
    if Path(args.oracle).is_file():
        floor = json.loads(Path(args.oracle).read_text())["rows"][0]["time_mean_s"]
    first = learned[rows_in[0]]
    table = []
    for (p, dp, g), rs in learned.items():
        cfg = load_config(args.config, _overrides(p, dp, args.set, g))
        per_policy = [float(np.mean(r["times_s"])) for r in rs]
        mean, ci = mean_ci95(per_policy)
        per_world = np.mean([r["times_s"] for r in rs], axis=0)
        dual = duals[p]
        vs = paired(per_world, dual["times_s"])
        one = [paired(r["times_s"], dual["times_s"]) for r in rs]
        w = welch(per_policy, [float(np.mean(r["times_s"])) for r in first])
        table.append(
            {
                "decision_period_s": p,
                "discount_period_s": dp,
                "rbf_counts": list(cfg.learning.rbf_counts),
                "gamma_per_decision": cfg.learning_per_decision.gamma,
                "lambda_per_decision": cfg.learning_per_decision.lambda_,
                "time_mean_s": mean,
                "time_ci95_s": ci,
                "per_policy_s": per_policy,
                "success_rate": float(np.mean([r["success"] for r in rs])),
                "best_dual": {
                    "policy": dual["policy"],
                    "time_mean_s": float(np.mean(dual["times_s"])),
                    "success_rate": float(np.mean(dual["success"])),
                },
                "vs_dual": {"ratio": vs.ratio, "p": vs.p, "p_wilcoxon": vs.p_wilcoxon},
                "faster": sum(o.significant and o.mean_diff < 0 for o in one),
                "slower": sum(o.significant and o.mean_diff > 0 for o in one),
                "vs_first": {"ratio": w.ratio, "p": w.p},
                "to_floor": None if floor is None else mean / floor,
                "meets_target": bool(mean <= TARGET_S and all(all(r["success"]) for r in rs)),
            }
        )
    changed = {k: v for k, v in vars(args).items() if v != ap.get_default(k)}
    lines = _lines(args, changed, table, train_episodes, floor, wall)
    doc = {"floor_s": floor, "target_s": TARGET_S, "rows": table}
    write_tables(args.out, "period", lines, doc if args.json else None)
    return 0


def _ratio(x) -> str:
    return "—" if x is None else f"{x:.3f}"


def _lines(args, changed: dict, table, train_episodes, floor, wall) -> list[str]:
    """The table's page; its first line is the command, with every option `changed` from its
    default."""
    config = f" --config {args.config}" if args.config else ""
    config += "".join(f" --set {o}" for o in args.set)
    periods = " ".join(f"{p:g}" for p in args.periods)
    if "per_decision" in changed:
        config += " --per-decision" + "".join(f" {p:g}" for p in args.per_decision)
    if "discount_period" in changed:
        config += f" --discount-period {args.discount_period:g}"
    if "d_centres" in changed:
        config += " --d-centres" + "".join(f" {n}" for n in args.d_centres)
    seeds = f"{args.first_seed}..{args.first_seed + args.seeds - 1}"
    worlds = f"{args.first_world}..{args.first_world + args.episodes - 1}"
    runs = f" --first-seed {args.first_seed}" if "first_seed" in changed else ""
    runs += f" --first-world {args.first_world}" if "first_world" in changed else ""
    runs += f" --train-episodes {args.train_episodes}" if "train_episodes" in changed else ""
    runs += f" --out {args.out}" if "out" in changed else ""
    lines = [
        f"`python -m research.period{config} --periods {periods} --seeds {args.seeds} "
        f"--episodes {args.episodes}{runs}`: hallway, per row {args.seeds} policies "
        f"({train_episodes} episodes, training seeds {seeds}) evaluated greedily on worlds "
        f"{worlds}, C core; the dual-mode thresholds "
        f"{args.thresholds[0]:g}..{args.thresholds[-1]:g} swept at the same period. Learned: "
        "mean and 95 % CI over the policies' mean times; / dual: the paired t-test over the "
        "worlds of the policies' mean per world, and the policies one by one (paired, 95 %); "
        "/ first row: Welch over the per-policy means. "
        + (f"Floor (`make oracle`): {floor:.2f} s. " if floor is not None else "")
        + f"Target: <= {TARGET_S:g} s at 100 % success.",
        "",
        f"Wall time of this run: {wall / 60:.1f} min on {args.workers} workers (cached jobs are "
        "read, not rerun).",
        "",
        "| decision period [s] | gamma, lambda per decision | RBF grid (d, phi, h) | learned [s] "
        "| per policy [s] | success | best dual-mode at the period [s] "
        "| learned / dual (p; Wilcoxon) | faster, slower of K | / first row (p) | / floor "
        "| target met |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in table:
        dp = r["discount_period_s"]
        kind = f"per {dp:g} s" if dp > 0 else "per decision"
        d = r["best_dual"]
        lines.append(
            f"| {r['decision_period_s']:g} | {r['gamma_per_decision']:.4f}, "
            f"{r['lambda_per_decision']:.4f} ({kind}) | {' × '.join(map(str, r['rbf_counts']))} "
            f"| {r['time_mean_s']:.2f} ± "
            f"{r['time_ci95_s']:.2f} | {', '.join(f'{x:.2f}' for x in r['per_policy_s'])} "
            f"| {100 * r['success_rate']:.0f} % | {d['policy']}: {d['time_mean_s']:.2f} "
            f"| **{r['vs_dual']['ratio']:.3f}** ({r['vs_dual']['p']:.2g}; "
            f"{r['vs_dual']['p_wilcoxon']:.2g}) | {r['faster']}, {r['slower']} "
            f"| {r['vs_first']['ratio']:.3f} ({r['vs_first']['p']:.2g}) "
            f"| {_ratio(r['to_floor'])} "
            f"| {'yes' if r['meets_target'] else 'no'} |"
        )
    return lines


if __name__ == "__main__":
    raise SystemExit(main())
