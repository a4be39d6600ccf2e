"""`make oracle-building`: how fast could any speed rule be on `make building`'s world sets?

`make building` (results/building/check.json) compares the shipped cluster policy with the
dual-mode rule tuned per world set and with one threshold for every set. This probe runs the
privileged rules of research/oracle.py, `oracle:E,LOW` (LOW while the pose estimate is more than
E m from the true position, else the fastest action: they know when the estimate is wrong, which
no robot does), on the same sets, seeds and runtime, over a grid of E and LOW, and keeps per set
the best of the grid on those very episodes (which favours the oracle, as the per-set rule is
favoured there). Per set: its time against the set's in-sample rule (paired over the episodes,
with check.json's times), the rule tuned apart and the one rule; over the sets, the geometric
mean of its ratio to the one rule: how much any rule tuned per set, with more information than
the robot has, wins over one threshold for all. Beside it, the same privileged rules tuned per
set on the other half of the episodes (as check.json's rule tuned apart), one for every set and
one per side of the building (research.leg_rule.side_of), each chosen as `blurnav check` chooses
its one threshold: what that information buys without a rule per set.

Beside them, the learner that knows which set it is in: per set, a policy learned on that set's
worlds alone, as the main job learns (`train_runs`: the config's episodes, SPECIALIST_RUNS runs
from seed 1, their weights averaged), run greedily on the same episodes and runtime. The
cluster policy, one for every set, would have to be faster than these to beat the rule per set
where they do not. Per set, and over the sets, the better of the specialist and the rule tuned
apart, picked per set on the episodes it is scored on: what knowing the set buys with either.

A bounded search, not a proof. Writes results/oracle/building.md (its rows as JSON in
build/cache/oracle/building.json); the specialists are kept with the runs (their learning runs
resume as `make train`'s do).
"""

import argparse
import math

import numpy as np

from blurnav.trainer.argtypes import positive_int
from blurnav.trainer.check import SetResult
from blurnav.trainer.report import write_tables
from blurnav.trainer.stats import paired
from blurnav.trainer.train import train_runs
from research.building_check import (
    add_arguments,
    check_rows,
    interrupted,
    kept_run,
    kept_runs,
    load,
    write_rows,
)
from research.leg_rule import side_of
from research.oracle import KINDS

__all__ = [
    "ERRORS",
    "LOWS",
    "SPECIALIST_RUNS",
    "main",
    "one_for_every_set",
    "oracle_sets",
    "specialists",
]

ERRORS = (0.06, 0.08, 0.1, 0.13, 0.16, 0.2, 0.25, 0.3)
"""m: the estimate errors above which the oracle drives slow."""
LOWS = (0.1, 0.2, 0.3)
"""m/s: its slow speeds."""
SPECIALIST_RUNS = 2
"""Learning runs averaged per specialist, seeds 1.. (the main job's `make train`)."""


def oracle_sets(cfg, check: dict, sets: list, specs: list[str], workers: int, store=None) -> dict:
    """Every oracle spec on every (name, worlds) of `sets`, on check.json's seeds; per set the
    fastest against check.json's rules of the first group (the sets learned over). Runs read
    from and kept in `store` (building_check.kept_run; None: none)."""
    rows, kept = check_rows(check, sets, "oracle-building")
    group = check["groups"][0]
    label = f"clusters:{check['clusters']}"
    seeds = list(range(check["seed"], check["seed"] + check["episodes"]))
    out, mean_times = [], {}
    for name, worlds in sets:
        runs = {}
        for spec in specs:
            runs[spec] = kept_run(store, cfg, worlds, spec, seeds, workers, KINDS)
        mean_times[name] = {s: float(t.mean()) for s, (t, _) in runs.items()}
        per_episode = {s: t.tolist() for s, (t, _) in runs.items()}
        apart, _ = SetResult(name, len(seeds), per_episode, {}, {}, {}).tuned_apart("oracle")
        best = min(runs, key=lambda s: runs[s][0].mean())
        times, success = runs[best]
        row, dual = rows[name], rows[name]["dual"]
        vs = paired(times, kept[name]["times"][dual["spec"]])
        out.append(
            {
                "set": name,
                "oracle": best,
                "time_s": float(times.mean()),
                "success": success,
                "dual": dual["spec"],
                "dual_time_s": dual["time_s"],
                "ratio_dual": vs.ratio,
                "p_dual": vs.p,
                "ratio_apart": float(times.mean()) / row["dual_apart"]["time_s"],
                "ratio_one_rule": float(times.mean()) / row["one_rule"]["time_s"],
                "apart_ratio_one_rule": float(np.mean(apart)) / row["one_rule"]["time_s"],
                "policy_ratio_one_rule": row["one_rule"]["ratio"],
            }
        )

    one = one_for_every_set(mean_times)
    side = {name: side_of(worlds) for name, worlds in sets}
    by_side = {
        k: one_for_every_set({n: t for n, t in mean_times.items() if side[n] == k})
        for k in sorted(set(side.values()))
    }
    for r in out:
        t, rule = mean_times[r["set"]], rows[r["set"]]["one_rule"]["time_s"]
        r["one_oracle_ratio_one_rule"] = t[one] / rule
        r["side_oracle_ratio_one_rule"] = t[by_side[side[r["set"]]]] / rule

    return {
        "check": "results/building/check.json",
        "seed": check["seed"],
        "episodes": check["episodes"],
        "one_rule": group["verdicts"][label]["one_rule"],
        "grid": specs,
        "rows": out,
        "oracle_ratio_one_rule": _gmean(out, "ratio_one_rule"),
        "apart_ratio_one_rule": _gmean(out, "apart_ratio_one_rule"),
        "one_oracle": one,
        "one_oracle_ratio_one_rule": _gmean(out, "one_oracle_ratio_one_rule"),
        "side_oracles": by_side,
        "side_oracle_ratio_one_rule": _gmean(out, "side_oracle_ratio_one_rule"),
        "oracle_ratio_dual": _gmean(out, "ratio_dual"),
        "policy_ratio_one_rule": _gmean(out, "policy_ratio_one_rule"),
    }


def _gmean(rows: list[dict], key: str) -> float:
    return float(math.exp(np.mean([math.log(r[key]) for r in rows])))


def specialists(cfg, check: dict, sets: list, episodes: int, workers: int, store) -> dict:
    """Per (name, worlds) of `sets`, the policy learned on those worlds alone (SPECIALIST_RUNS
    runs of `episodes`, averaged; kept under `store`'s folder, in specialists/<name>/) on
    check.json's seeds, C runtime, against check.json's rules of the first group."""
    rows, kept = check_rows(check, sets, "oracle-building")
    seeds = list(range(check["seed"], check["seed"] + check["episodes"]))
    folder = store.folder / "specialists"
    out = []
    for name, worlds in sets:
        path = folder / f"{name}.json"
        train_runs(cfg, worlds, episodes, 1, SPECIALIST_RUNS, path, folder / name, workers, "c")
        times, success = kept_run(store, cfg, worlds, f"learned:{path}", seeds, workers)
        row, dual = rows[name], rows[name]["dual"]
        apart, _ = SetResult(name, len(seeds), kept[name]["times"], {}, {}, {}).tuned_apart()
        vs, vs_apart = paired(times, kept[name]["times"][dual["spec"]]), paired(times, apart)
        one = row["one_rule"]["time_s"]
        out.append(
            {
                "set": name,
                "time_s": float(times.mean()),
                "success": success,
                "ratio_dual": vs.ratio,
                "p_dual": vs.p,
                "ratio_apart": vs_apart.ratio,
                "p_apart": vs_apart.p,
                "ratio_one_rule": float(times.mean()) / one,
                "best_of_ratio_one_rule": min(float(times.mean()), float(np.mean(apart))) / one,
            }
        )
    return {
        "episodes": episodes,
        "runs": SPECIALIST_RUNS,
        "rows": out,
        "ratio_one_rule": _gmean(out, "ratio_one_rule"),
        "ratio_dual": _gmean(out, "ratio_dual"),
        "ratio_apart": _gmean(out, "ratio_apart"),
        "best_of_ratio_one_rule": _gmean(out, "best_of_ratio_one_rule"),
    }


def one_for_every_set(mean_times: dict[str, dict[str, float]]) -> str:
    """The spec of least mean log-ratio to each set's best, as `blurnav check` chooses its one
    rule; `mean_times[set][spec]` the mean time."""
    best = {n: min(t.values()) for n, t in mean_times.items()}
    specs = next(iter(mean_times.values()))
    return min(
        specs,
        key=lambda s: float(np.mean([math.log(t[s] / best[n]) for n, t in mean_times.items()])),
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.oracle_building")
    add_arguments(ap, "results/oracle")
    ap.add_argument("--errors", type=float, nargs="+", default=list(ERRORS))
    ap.add_argument("--lows", type=float, nargs="+", default=list(LOWS))
    ap.add_argument(
        "--specialist-episodes",
        type=positive_int,
        help="learning episodes of each specialist's runs (default: the config's)",
    )
    args = ap.parse_args(argv)
    cfg, check, sets = load(args)
    specs = [f"oracle:{e:g},{low:g}" for e in args.errors for low in args.lows]
    episodes = args.specialist_episodes or cfg.learning.episodes
    try:
        check_rows(check, sets, "oracle-building")  # before any folder is made
        store = kept_runs(args, cfg)
        doc = oracle_sets(cfg, check, sets, specs, args.workers, store)
        doc["specialists"] = specialists(cfg, check, sets, episodes, args.workers, store)
    except ValueError as e:
        ap.exit(2, f"{e}\n")
    except KeyboardInterrupt:
        interrupted(ap, "oracle-building", store)
    sides = ", ".join(f"{k} `{v}`" for k, v in doc["side_oracles"].items())
    lines = [
        f"`python -m research.oracle_building`: `make building`'s sets, {doc['episodes']} "
        f"episodes from seed {doc['seed']}, C runtime. Per set the fastest of {len(specs)} "
        "privileged rules `oracle:E,LOW` (LOW while the estimate is more than E m from the true "
        "position, else the fastest action), picked on these episodes; against the set's best "
        "dual-mode rule (paired p), the rule tuned apart and the one rule "
        f"`{doc['one_rule']}` of results/building/check.json.",
        "",
        "| set | oracle | time [s] | success | best dual-mode | ratio (paired p) | "
        "ratio to the rule tuned apart | ratio to the one rule | the oracle tuned apart's | "
        "the one oracle's | the cluster policy's |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in doc["rows"]:
        lines.append(
            f"| {r['set']} | `{r['oracle']}` | {r['time_s']:.2f} | {r['success']:.0%} | "
            f"`{r['dual']}` {r['dual_time_s']:.2f} s | {r['ratio_dual']:.3f} ({r['p_dual']:.2g}) | "
            f"{r['ratio_apart']:.3f} | {r['ratio_one_rule']:.3f} | "
            f"{r['apart_ratio_one_rule']:.3f} | {r['one_oracle_ratio_one_rule']:.3f} | "
            f"{r['policy_ratio_one_rule']:.3f} |"
        )
    lines += [
        "",
        f"Geometric mean over the sets: the oracle {doc['oracle_ratio_one_rule']:.3f} x the one "
        f"rule and {doc['oracle_ratio_dual']:.3f} x the rule tuned per set; tuned per set on "
        "the other half of the episodes (as the check's rule tuned apart) "
        f"{doc['apart_ratio_one_rule']:.3f} x the one rule; one oracle for every "
        f"set (`{doc['one_oracle']}`, chosen as the one rule is: least mean log-ratio to each "
        f"set's best) {doc['one_oracle_ratio_one_rule']:.3f} x the one rule, one per side of "
        f"the building ({sides}, as research.leg_rule's pairs per side) "
        f"{doc['side_oracle_ratio_one_rule']:.3f} x; the cluster policy "
        f"{doc['policy_ratio_one_rule']:.3f} x the one rule.",
    ]
    sp = doc["specialists"]
    lines += [
        "",
        f"The learner that knows its set: per set, a policy learned on that set's worlds alone "
        f"(`train_runs`, {sp['runs']} runs of {sp['episodes']} episodes from seed 1, averaged, "
        f"configs/building.toml), on the same episodes; against the set's best dual-mode rule, "
        "the rule tuned apart (paired p) and the one rule; and the better of the specialist and "
        "the rule tuned apart, picked per set on these episodes.",
        "",
        "| set | specialist [s] | success | ratio to the best dual-mode (paired p) | "
        "to the rule tuned apart (paired p) | to the one rule | the better of the two, to "
        "the one rule |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in sp["rows"]:
        lines.append(
            f"| {r['set']} | {r['time_s']:.2f} | {r['success']:.0%} | {r['ratio_dual']:.3f} "
            f"({r['p_dual']:.2g}) | {r['ratio_apart']:.3f} ({r['p_apart']:.2g}) | "
            f"{r['ratio_one_rule']:.3f} | {r['best_of_ratio_one_rule']:.3f} |"
        )
    lines += [
        "",
        f"Geometric mean over the sets: the specialists {sp['ratio_one_rule']:.3f} x the one "
        f"rule, {sp['ratio_dual']:.3f} x the rule tuned per set, {sp['ratio_apart']:.3f} x the "
        f"rule tuned apart; the better of a specialist and the rule tuned apart, per set, "
        f"{sp['best_of_ratio_one_rule']:.3f} x the one rule.",
    ]
    write_tables(args.out, "building", lines)
    write_rows(args, "building", doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
