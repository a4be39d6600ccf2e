"""`make threshold-drivers`: which world features move the best dual-mode threshold?

A policy for a whole building pays against one threshold only where worlds want other
thresholds and the robot can tell them apart. This probe runs the dual-mode thresholds of a grid
on the worlds of each family (seeds 3001.., the selection worlds of `make building-variants`;
C runtime; the rules read h against the leg's room, as `blurnav check`'s do) and groups the
worlds by what a mission could know of them: the number of legs, the narrowest room beside a leg
(sim.scenario.leg_rooms, what the WAYPOINT frame carries), the path's length, the landmark
density. Per group: the threshold best on its worlds, and how much a threshold per group buys out
of sample: each half of the worlds is scored by the thresholds chosen on the other half (one per
group, against one for the family), so the luck of an in-sample pick is not counted.

Writes results/threshold_drivers/threshold_drivers.md (its rows as JSON in
build/cache/threshold_drivers/threshold_drivers.json).
"""

import argparse
import math

import numpy as np

from blurnav.sim.generator import generate, load_family
from blurnav.sim.scenario import leg_rooms
from blurnav.trainer.argtypes import positive_int, workers_int
from blurnav.trainer.config import load_config
from blurnav.trainer.report import add_cache_argument, write_tables
from research.building_check import interrupted, kept_run, kept_runs, write_rows

__all__ = ["THRESHOLDS", "features_of", "groups_of", "main", "split_gain"]

THRESHOLDS = tuple(round(-10.0 + 0.4 * i, 1) for i in range(17))
"""nats: -10 to -3.6, every 0.4."""


def features_of(world, lost_margin: float) -> dict[str, float]:
    """What a mission knows of a world before it drives it."""
    points = [world.start[:2], *world.waypoints]
    return {
        "legs": float(len(world.waypoints)),
        "narrowest room [m]": min(leg_rooms(world, lost_margin)),
        "path [m]": sum(math.dist(a, b) for a, b in zip(points, points[1:], strict=False)),
        "landmarks per m²": float(world.landmark_density),
    }


def groups_of(values: np.ndarray, integer: bool) -> list[tuple[str, np.ndarray]]:
    """(label, mask) per group: each value for an integer feature, else the terciles."""
    if integer:
        return [(f"{v:g}", values == v) for v in np.unique(values)]
    lo, hi = np.quantile(values, [1 / 3, 2 / 3])
    return [
        (f"< {lo:.3g}", values < lo),
        (f"{lo:.3g} to {hi:.3g}", (values >= lo) & (values < hi)),
        (f">= {hi:.3g}", values >= hi),
    ]


def split_gain(times: dict, masks: list[np.ndarray]) -> float:
    """Mean time with a threshold per group over the mean time with one threshold, each chosen
    on one half of the worlds (even, odd episodes) and scored on the other; `times[spec]` the
    per-world times."""
    n = len(next(iter(times.values())))
    halves = [np.arange(n) % 2 == 0, np.arange(n) % 2 == 1]
    per_group = one = 0.0
    for pick, score in (halves, halves[::-1]):

        def best(mask):
            return min(times, key=lambda s: float(times[s][mask].mean()))

        one += float(times[best(pick)][score].sum())
        for m in masks:
            if (m & score).any():
                spec = best(m & pick) if (m & pick).any() else best(pick)
                per_group += float(times[spec][m & score].sum())
    return per_group / one


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.threshold_drivers")
    ap.add_argument("--family", nargs="+", default=["building", "grounds"])
    ap.add_argument("--config", default="configs/building.toml")
    ap.add_argument("--seed", type=int, default=3001)
    ap.add_argument("--episodes", type=positive_int, default=200)
    ap.add_argument("--thresholds", type=float, nargs="+", default=list(THRESHOLDS))
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument("--out", default="results/threshold_drivers")
    add_cache_argument(ap, "the table's rows as JSON")
    args = ap.parse_args(argv)
    if args.episodes < 4:
        ap.exit(2, "threshold-drivers: --episodes must be at least 4 (two halves to split)\n")
    cfg = load_config(args.config)
    try:
        families = [load_family(name) for name in args.family]  # every one before any episode
        runs = kept_runs(args, cfg)
    except ValueError as e:
        ap.exit(2, f"threshold-drivers: {e}\n")
    seeds = list(range(args.seed, args.seed + args.episodes))
    specs = [f"dual:{t:g}" for t in args.thresholds]
    doc = {"seed": args.seed, "episodes": args.episodes, "grid": len(specs), "families": []}
    lines = [
        f"`python -m research.threshold_drivers`: {len(specs)} dual-mode thresholds "
        f"({specs[0]} to {specs[-1]}) on worlds {seeds[0]}..{seeds[-1]} of each family (C "
        "runtime, h against the leg's room), the worlds grouped by what a mission knows of them. "
        "Best: the threshold of least mean time on the group's worlds (in-sample). Per group "
        "tuned apart: the mean time with a threshold per group over the mean time with one "
        "threshold, each chosen on half of the worlds and scored on the other half.",
        "",
        "| family | feature | group | worlds | best threshold | its time [s] | the family's "
        "best there [s] | per group tuned apart |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for fam in families:
        name = fam.name
        worlds = [generate(fam, s) for s in seeds]
        feats = [features_of(w, cfg.world.lost_margin) for w in worlds]
        try:
            times = {s: kept_run(runs, cfg, fam, s, seeds, args.workers)[0] for s in specs}
        except KeyboardInterrupt:
            interrupted(ap, "threshold-drivers", runs)
        overall = min(specs, key=lambda s: float(times[s].mean()))
        rows = []
        for feature in feats[0]:
            values = np.array([f[feature] for f in feats])
            groups = groups_of(values, feature == "legs")
            gain = split_gain(times, [m for _, m in groups])
            for label, m in groups:
                if not m.any():
                    continue
                best = min(specs, key=lambda s: float(times[s][m].mean()))
                row = {
                    "feature": feature,
                    "group": label,
                    "worlds": int(m.sum()),
                    "best": best,
                    "time_s": float(times[best][m].mean()),
                    "family_best_time_s": float(times[overall][m].mean()),
                    "per_group_apart": gain,
                }
                rows.append(row)
                lines.append(
                    f"| {name} | {feature} | {label} | {row['worlds']} | `{best}` | "
                    f"{row['time_s']:.2f} | {row['family_best_time_s']:.2f} | {gain:.3f} |"
                )
        doc["families"].append({"family": name, "best": overall, "rows": rows})
        lines.append(
            f"| {name} | (all) | | {len(seeds)} | `{overall}` | "
            f"{float(times[overall].mean()):.2f} | | |"
        )
    write_tables(args.out, "threshold_drivers", lines)
    write_rows(args, "threshold_drivers", doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
