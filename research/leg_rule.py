"""`make leg-rule`: the dual-mode rule with one threshold for the legs before the destination and
one for the destination's leg, against what `make building` measured.

The learned policy reads the leg kind (learning.last_leg) and still compromises between the
thresholds the world sets want (docs/research/building.md). This probe asks what the leg kind
alone buys a hand rule: `dual2:TC,TL` drives fast while h <= TC on a leg to a corner and while
h <= TL on the destination's leg, else at the localizing speed. The pair is chosen on the
selection worlds of `make building-variants` (seeds 3001.., 40 episodes per set): the pair of
least mean log-ratio to each set's best pair, as `blurnav check` chooses its one rule; the one
threshold (TC = TL) is chosen the same way. Both are then run on `make building`'s episodes
(results/building/check.json: seeds 5001.., 100 per set), which neither choice saw, and
compared per set with that check's rules: the threshold best per set on those episodes (paired),
the one tuned apart, and the one rule for every set.

Beside it, the same rule with a pair per side of the building (`side_of`): one pair chosen over the
walled sets, one over the open ones (where leaving the mapped band fails), as a mission frame
could say which side a leg lies on. This asks whether the leg kind and the side together make a
rule for a whole building.

And a rule with three speeds, `tri:TF,TS,MID`: fast while h <= TF, the localizing speed while
h > TS, MID between (the best constants of the open sets lie between the dual rule's two speeds),
one for every set, chosen over the same selection worlds as the pair.

Writes results/leg_rule/leg_rule.md (its rows as JSON in build/cache/leg_rule/leg_rule.json).
"""

import argparse
import math

import numpy as np

from blurnav.runtime_py.policies import PolicyError
from blurnav.trainer.report import write_tables
from blurnav.trainer.stats import paired
from research.building_check import (
    add_arguments,
    check_rows,
    interrupted,
    kept_run,
    kept_runs,
    load,
    write_rows,
)

__all__ = [
    "KINDS",
    "MIDS",
    "LegRulePolicy",
    "THRESHOLDS",
    "ThreeSpeedPolicy",
    "choose",
    "main",
    "side_of",
]

THRESHOLDS = tuple(round(-8.0 + 0.4 * i, 1) for i in range(10))
"""nats: the grid of each threshold, -8 to -4.4 (the sets' best dual thresholds lie in it)."""
MIDS = (0.3, 0.5)
"""m/s: the middle speeds of the three-speed rule."""


class LegRulePolicy:
    """The dual-mode rule with threshold `corner` on a leg to a corner and `last` on the
    destination's leg."""

    def __init__(self, corner: float, last: float, low: float, high: float):
        self.corner, self.last, self.low, self.high = corner, last, low, high
        self.spec = f"dual2:{corner:g},{last:g}"

    def __call__(self, f) -> float:
        return self.low if f.h > (self.last if f.last else self.corner) else self.high


def _dual2(arg: str, p) -> LegRulePolicy:
    try:
        corner, last = (float(x) for x in arg.split(","))
    except ValueError:
        corner = last = math.nan
    if not (math.isfinite(corner) and math.isfinite(last)):
        raise PolicyError(f"policy 'dual2:{arg}': expected TC,TL, two finite thresholds in nats")
    return LegRulePolicy(corner, last, p.dual_low, p.dual_high)


class ThreeSpeedPolicy:
    """Fast while h <= `fast`, the localizing speed while h > `slow`, `mid` between."""

    def __init__(self, fast: float, slow: float, mid: float, low: float, high: float):
        self.fast, self.slow, self.mid, self.low, self.high = fast, slow, mid, low, high
        self.spec = f"tri:{fast:g},{slow:g},{mid:g}"

    def __call__(self, f) -> float:
        if f.h <= self.fast:
            return self.high
        return self.low if f.h > self.slow else self.mid


def _tri(arg: str, p) -> ThreeSpeedPolicy:
    try:
        fast, slow, mid = (float(x) for x in arg.split(","))
    except ValueError:
        fast = slow = mid = math.nan
    if not all(math.isfinite(x) for x in (fast, slow, mid)) or fast > slow or mid <= 0:
        raise PolicyError(
            f"policy 'tri:{arg}': expected TF,TS,MID: thresholds TF <= TS in nats, MID > 0 m/s"
        )
    return ThreeSpeedPolicy(fast, slow, mid, p.dual_low, p.dual_high)


KINDS = {"dual2": _dual2, "tri": _tri}
"""This probe's policy kinds, passed to parse_policy (never registered globally)."""


def choose(times: dict[str, dict[str, float]], specs: list[str]) -> str:
    """The spec of least mean log-ratio to each set's best of `specs`; `times[set][spec]` the
    mean time."""
    best = {s: min(t[x] for x in specs) for s, t in times.items()}
    return min(
        specs, key=lambda x: float(np.mean([math.log(t[x] / best[s]) for s, t in times.items()]))
    )


def side_of(worlds) -> str:
    """The side "open" for a set whose worlds fail when the robot leaves the mapped area (an
    open-kind family, a scenario with leaving_map_fails), else "walled"."""
    if isinstance(worlds, tuple):
        return "open" if all(f.kind == "open" for f in worlds) else "walled"
    return "open" if worlds.leaving_map_fails else "walled"


def _mean_times(cfg, sets, specs_of, seeds, workers, kept=None) -> tuple[dict, dict]:
    """Mean time per set and spec, and (times, success) per (set, spec), of the specs
    `specs_of(set name)`; runs read from and kept in `kept` (building_check.kept_run)."""
    times, per_episode = {}, {}
    for name, worlds in sets:
        times[name] = {}
        for spec in dict.fromkeys(specs_of(name)):
            t, success = kept_run(kept, cfg, worlds, spec, seeds, workers, KINDS)
            times[name][spec] = float(t.mean())
            per_episode[(name, spec)] = (t, success)
    return times, per_episode


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.leg_rule")
    add_arguments(ap, "results/leg_rule")
    ap.add_argument("--select-seed", type=int, default=3001)
    ap.add_argument("--select-episodes", type=int, default=40)
    ap.add_argument("--thresholds", type=float, nargs="+", default=list(THRESHOLDS))
    ap.add_argument("--mids", type=float, nargs="*", default=list(MIDS), help="none: no tri")
    args = ap.parse_args(argv)
    if not all(math.isfinite(m) and m > 0 for m in args.mids):
        ap.exit(2, f"leg-rule: --mids must be speeds > 0 m/s, got {args.mids}\n")
    cfg, check, sets = load(args)
    try:
        rows, kept = check_rows(check, sets, "leg-rule")
        runs = kept_runs(args, cfg)
    except ValueError as e:
        ap.exit(2, f"{e}\n")
    report = range(check["seed"], check["seed"] + check["episodes"])
    select = range(args.select_seed, args.select_seed + args.select_episodes)
    if select.start < report.stop and report.start < select.stop:
        ap.exit(2, f"leg-rule: the selection seeds overlap the check's {report.start}..\n")

    grid = [f"dual2:{a:g},{b:g}" for a in args.thresholds for b in args.thresholds]
    diagonal = [f"dual2:{a:g},{a:g}" for a in args.thresholds]
    grid3 = [
        f"tri:{a:g},{b:g},{m:g}"
        for m in args.mids
        for a in args.thresholds
        for b in args.thresholds
        if a < b
    ]
    try:
        sel, _ = _mean_times(cfg, sets, lambda _: grid + grid3, list(select), args.workers, runs)
    except KeyboardInterrupt:
        interrupted(ap, "leg-rule", runs)
    pair, single = choose(sel, grid), choose(sel, diagonal)
    tri = choose(sel, grid3) if grid3 else None
    select_ratio = math.exp(np.mean([math.log(t[pair] / t[single]) for t in sel.values()]))
    side = {name: side_of(worlds) for name, worlds in sets}
    by_side = {
        k: choose({n: t for n, t in sel.items() if side[n] == k}, grid)
        for k in sorted(set(side.values()))
    }
    side_select_ratio = math.exp(
        np.mean([math.log(t[by_side[side[n]]] / t[single]) for n, t in sel.items()])
    )
    tri_select_ratio = (
        math.exp(np.mean([math.log(t[tri] / t[single]) for t in sel.values()])) if tri else None
    )
    try:
        _, rep = _mean_times(
            cfg,
            sets,
            lambda n: [pair, single, by_side[side[n]], *([tri] if tri else [])],
            list(report),
            args.workers,
            runs,
        )
    except KeyboardInterrupt:
        interrupted(ap, "leg-rule", runs)

    out = []
    for name, _ in sets:
        row, times = rows[name], kept[name]["times"]
        t, success = rep[(name, pair)]
        t1, _ = rep[(name, single)]
        vs_dual = paired(t, times[row["dual"]["spec"]])
        vs_one = paired(t, times[row["one_rule"]["spec"]])
        ts, side_success = rep[(name, by_side[side[name]])]
        side_dual = paired(ts, times[row["dual"]["spec"]])
        side_one = paired(ts, times[row["one_rule"]["spec"]])
        three = {}
        if tri:
            t3, tri_success = rep[(name, tri)]
            tri_dual, tri_one = (
                paired(t3, times[row["dual"]["spec"]]),
                paired(t3, times[row["one_rule"]["spec"]]),
            )
            three = {
                "tri_time_s": float(t3.mean()),
                "tri_success": tri_success,
                "tri_ratio_dual": tri_dual.ratio,
                "tri_p_dual": tri_dual.p,
                "tri_ratio_one_rule": tri_one.ratio,
                "tri_p_one_rule": tri_one.p,
            }
        out.append(
            {
                "set": name,
                "time_s": float(t.mean()),
                "success": success,
                "single_time_s": float(t1.mean()),
                "dual": row["dual"]["spec"],
                "ratio_dual": vs_dual.ratio,
                "p_dual": vs_dual.p,
                "ratio_apart": float(t.mean()) / row["dual_apart"]["time_s"],
                "one_rule": row["one_rule"]["spec"],
                "ratio_one_rule": vs_one.ratio,
                "p_one_rule": vs_one.p,
                "single_ratio_one_rule": float(t1.mean()) / row["one_rule"]["time_s"],
                "policy_ratio_one_rule": row["one_rule"]["ratio"],
                "side": side[name],
                "side_pair": by_side[side[name]],
                "side_time_s": float(ts.mean()),
                "side_success": side_success,
                "side_ratio_dual": side_dual.ratio,
                "side_p_dual": side_dual.p,
                "side_ratio_apart": float(ts.mean()) / row["dual_apart"]["time_s"],
                "side_ratio_one_rule": side_one.ratio,
                "side_p_one_rule": side_one.p,
                **three,
            }
        )

    def gmean(key):
        return float(math.exp(np.mean([math.log(r[key]) for r in out])))

    doc = {
        "check": args.check,
        "select_seed": args.select_seed,
        "select_episodes": args.select_episodes,
        "seed": check["seed"],
        "episodes": check["episodes"],
        "grid": len(grid),
        "pair": pair,
        "single": single,
        "select_ratio": select_ratio,
        "rows": out,
        **{k: gmean(k) for k in ("ratio_one_rule", "ratio_dual", "ratio_apart")},
        "single_ratio_one_rule": gmean("single_ratio_one_rule"),
        "policy_ratio_one_rule": gmean("policy_ratio_one_rule"),
        "slower_than_dual_on": [
            r["set"] for r in out if r["ratio_dual"] > 1 and r["p_dual"] < 0.05
        ],
        "side_pairs": by_side,
        "side_select_ratio": side_select_ratio,
        **{k: gmean(k) for k in ("side_ratio_one_rule", "side_ratio_dual", "side_ratio_apart")},
        "side_slower_than_dual_on": [
            r["set"] for r in out if r["side_ratio_dual"] > 1 and r["side_p_dual"] < 0.05
        ],
    }
    lines = [
        f"`python -m research.leg_rule`: `dual2:TC,TL` (threshold TC on legs to a corner, TL on "
        f"the destination's leg), chosen of {len(grid)} pairs on seeds {select.start}.."
        f"{select.stop - 1} ({args.select_episodes} per set): `{pair}`; the one threshold chosen "
        f"the same way: `{single}` (there the pair took {select_ratio:.3f} x its time, "
        f"geometric mean over the sets). Run on `make building`'s {check['episodes']} episodes "
        "from "
        f"seed {check['seed']} (C runtime), against results/building/check.json's rules.",
        "",
        "| set | time [s] | success | best dual-mode there | ratio (paired p) | ratio to the rule "
        "tuned apart | ratio to the one rule (paired p) | the chosen one threshold's | the "
        "cluster policy's |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in out:
        lines.append(
            f"| {r['set']} | {r['time_s']:.2f} | {r['success']:.0%} | `{r['dual']}` | "
            f"{r['ratio_dual']:.3f} ({r['p_dual']:.2g}) | {r['ratio_apart']:.3f} | "
            f"{r['ratio_one_rule']:.3f} ({r['p_one_rule']:.2g}) | "
            f"{r['single_ratio_one_rule']:.3f} | {r['policy_ratio_one_rule']:.3f} |"
        )
    lines += [
        "",
        f"Geometric mean over the sets, against the one rule `{out[0]['one_rule']}`: the leg rule "
        f"{doc['ratio_one_rule']:.3f}, the chosen one threshold "
        f"{doc['single_ratio_one_rule']:.3f}, "
        f"the cluster policy {doc['policy_ratio_one_rule']:.3f}; the leg rule is "
        f"{doc['ratio_dual']:.3f} x the rule tuned per set and {doc['ratio_apart']:.3f} x the one "
        f"tuned apart, significantly slower than the per-set rule on "
        f"{len(doc['slower_than_dual_on'])} set(s) ({', '.join(doc['slower_than_dual_on'])}).",
        "",
        "A pair per side, chosen the same way over the selection worlds of that side's sets: "
        + ", ".join(f"{k} `{v}`" for k, v in by_side.items())
        + f" (there {side_select_ratio:.3f} x the one threshold's time). On the same episodes:",
        "",
        "| set | side | pair | time [s] | success | ratio to the best dual-mode there (paired p) "
        "| ratio to the rule tuned apart | ratio to the one rule (paired p) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in out:
        lines.append(
            f"| {r['set']} | {r['side']} | `{r['side_pair']}` | {r['side_time_s']:.2f} | "
            f"{r['side_success']:.0%} | {r['side_ratio_dual']:.3f} ({r['side_p_dual']:.2g}) | "
            f"{r['side_ratio_apart']:.3f} | "
            f"{r['side_ratio_one_rule']:.3f} ({r['side_p_one_rule']:.2g}) |"
        )
    slower = doc["side_slower_than_dual_on"]
    lines += [
        "",
        f"Geometric mean over the sets: the pair per side {doc['side_ratio_one_rule']:.3f} x the "
        f"one rule, {doc['side_ratio_dual']:.3f} x the rule tuned per set and "
        f"{doc['side_ratio_apart']:.3f} x the one tuned apart, significantly slower than the "
        f"per-set rule on {len(slower)} set(s)" + (f" ({', '.join(slower)})." if slower else "."),
    ]
    if tri:
        doc.update(
            tri=tri,
            tri_grid=len(grid3),
            tri_select_ratio=tri_select_ratio,
            **{k: gmean(k) for k in ("tri_ratio_one_rule", "tri_ratio_dual")},
            tri_slower_than_dual_on=[
                r["set"] for r in out if r["tri_ratio_dual"] > 1 and r["tri_p_dual"] < 0.05
            ],
        )
        lines += [
            "",
            f"Three speeds, `tri:TF,TS,MID`, one rule for every set chosen the same way of "
            f"{len(grid3)} (the thresholds above, TF < TS; MID "
            + ", ".join(f"{m:g}" for m in args.mids)
            + f" m/s): `{tri}` (there {tri_select_ratio:.3f} x the one threshold's time). "
            "On the same episodes:",
            "",
            "| set | time [s] | success | ratio to the best dual-mode there (paired p) | ratio to "
            "the one rule (paired p) |",
            "|---|---|---|---|---|",
        ]
        for r in out:
            lines.append(
                f"| {r['set']} | {r['tri_time_s']:.2f} | {r['tri_success']:.0%} | "
                f"{r['tri_ratio_dual']:.3f} ({r['tri_p_dual']:.2g}) | "
                f"{r['tri_ratio_one_rule']:.3f} ({r['tri_p_one_rule']:.2g}) |"
            )
        slower = doc["tri_slower_than_dual_on"]
        lines += [
            "",
            f"Geometric mean over the sets: the three speeds {doc['tri_ratio_one_rule']:.3f} x "
            f"the one rule and {doc['tri_ratio_dual']:.3f} x the rule tuned per set, "
            f"significantly slower than the per-set rule on {len(slower)} set(s)"
            + (f" ({', '.join(slower)})." if slower else "."),
        ]
    write_tables(args.out, "leg_rule", lines)
    write_rows(args, "leg_rule", doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
