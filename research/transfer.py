"""`make transfer`: what a policy learned on the hallway does where Tables 1 and 2 test it.

Tables 1 and 2 of `make reproduce-shipped` compare the policies learned on the 40 /m², 8 m
hallway with policies learned at the test condition. Where the two differ, the times alone do
not say why. This probe replays the same evaluation episodes (seeds 1..episodes, the same worlds
as the tables) of the first K policies of each kind, recorded, and reports what they do:

- where a policy first slows down: d and h at the first tick below the fastest action (median
  over the episodes that slow down at all);
- how much of the time it drives at the fastest action, and how often it starts below it;
- obstacle stops (it drove into a wall) and episodes over 60 s (a policy crawling);
- episodes that miss the goal: the estimate reached the goal circle well before the robot did
  (it passed beside the circle, sure it was there, and turned back);
- the share of ticks with h above the top of the RBF grid's entropy range, where the grid's
  top centres decide for states the learner may never have visited.

A second table splits each loss against the matching policies, paired by policy index and
world, into the episodes where the hallway policy starts slow and the rest, and gives the part
from the episodes where it misses the goal. Then the
interventions (INTERVENTIONS) run the same hallway policies on the same worlds, changed in one
respect: at 10 /m², the fastest action until d < FAST_START_D, then left to themselves
(`FastStart`: is the slow start the loss?); on the 6 m path, reading d + D_SHIFT, the d of the
same point on their own 8 m path (`ShiftedD`: is it how d and h pair up on a shorter path?),
throughout or only until the first slow-down has ended (the start as on their own path, the end
as it is); on the 4 m and 2 m paths, braking near the goal (`Braking`: do the policies learned
there win by slowing down for the goal circle?).

Each row's mean time is checked against the table's own evaluation file of the same policy and
cell (equal, or the row says so). Reads `<out>/policies` and `<out>/evals`; writes
`<out>/transfer.md` (and .json).
"""

import argparse
import json
import math
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed

from blurnav.runtime_py.features import Features
from blurnav.runtime_py.policies import parse_policy
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import positive_int, workers_int
from blurnav.trainer.config import load_config
from blurnav.trainer.loop import EpisodeResult, run_episode
from blurnav.trainer.report import write_tables
from blurnav.trainer.reproduce import CELLS, EVAL_SEED, eval_file, policy_file
from blurnav.trainer.stats import mean_ci95

__all__ = [
    "BRAKE",
    "Braking",
    "D_SHIFT",
    "FAST_START_D",
    "INTERVENTIONS",
    "FastStart",
    "LONG_S",
    "MISS_S",
    "NEAR_GOAL_D",
    "ShiftedD",
    "episode_profile",
    "gap_split",
    "main",
    "profile_policy",
    "summarize_profiles",
]

LONG_S = 60.0
"""An episode longer than this counts as crawling (the 8 m hallway takes 8 s at 1 m/s)."""
MISS_S = 1.0
"""An episode counts as missing the goal when its estimate came within the goal threshold of the
final waypoint more than this long before the episode ended: the robot, sure to be there, was
not (it passed beside the goal circle and had to turn back)."""

NEAR_GOAL_D = 0.6
"""An episode slows near the goal when it drives below the fastest action this close to the final
waypoint (by the estimate): the distance of the braking rule BRAKE."""

FAST_START_D = 7.5
"""The intervention's policies drive the fastest action while d > this (the hallway starts at
d = 8 m: the first half metre), where at 10 /m² the robot often has no landmark in view."""
D_SHIFT = 2.0
"""The 6 m path's start is 2 m nearer the goal than the 8 m hallway's."""
BRAKE = (NEAR_GOAL_D, 0.3)
"""On the 4 m and 2 m paths: at most 0.3 m/s within 0.6 m of the goal (a braking rule of `make
frontier`'s family)."""


class FastStart:
    """`inner`, except the fastest action while d > `d_from`."""

    def __init__(self, inner, d_from: float, fastest: float):
        self.inner, self.d_from, self.fastest = inner, d_from, fastest

    def __call__(self, f: Features) -> float:
        return self.fastest if f.d > self.d_from else self.inner(f)


class ShiftedD:
    """`inner`, deciding on d + `shift` (the steering still uses the true d). With `first_leg`,
    only until its first slow-down below `fastest` has ended, then on d itself."""

    def __init__(self, inner, shift: float, first_leg: bool = False, fastest: float = math.inf):
        self.inner, self.shift, self.first_leg, self.fastest = inner, shift, first_leg, fastest
        self.attach(None, None)

    def attach(self, world, nav) -> None:
        # run_episode calls this before each episode: every episode starts shifted
        self._shifting, self._slowed = True, False

    def __call__(self, f: Features) -> float:
        if not self._shifting:
            return self.inner(f)
        v = self.inner(Features(f.d + self.shift, f.phi, f.h))
        if self.first_leg:
            if v < self.fastest:
                self._slowed = True
            elif self._slowed:
                self._shifting = False
        return v


class Braking:
    """`inner`, but at most `v_near` within `d_near` of the goal."""

    def __init__(self, inner, d_near: float, v_near: float):
        self.inner, self.d_near, self.v_near = inner, d_near, v_near

    def __call__(self, f: Features) -> float:
        v = self.inner(f)
        return min(v, self.v_near) if f.d < self.d_near else v


def _fast_start(p, fastest: float) -> FastStart:
    return FastStart(p, FAST_START_D, fastest)


def _d_shift(p, fastest: float) -> ShiftedD:
    return ShiftedD(p, D_SHIFT)


def _d_shift_first(p, fastest: float) -> ShiftedD:
    return ShiftedD(p, D_SHIFT, first_leg=True, fastest=fastest)


def _brake(p, fastest: float) -> Braking:
    return Braking(p, *BRAKE)


# name: (test cell, what the changed policies do, how a policy is changed)
INTERVENTIONS = {
    "fast_start": (
        "density10",
        f"driving the fastest action while d > {FAST_START_D:g} m",
        _fast_start,
    ),
    "d_shift": ("length6", f"deciding on d + {D_SHIFT:g} m", _d_shift),
    "d_shift_first": (
        "length6",
        f"deciding on d + {D_SHIFT:g} m until the first slow-down has ended, then on d",
        _d_shift_first,
    ),
    "brake_4m": ("length4", f"at most {BRAKE[1]:g} m/s within {BRAKE[0]:g} m of the goal", _brake),
    "brake": ("length2", f"at most {BRAKE[1]:g} m/s within {BRAKE[0]:g} m of the goal", _brake),
}


# (learned on, tested on): the reference cell, then each test cell with its matching policies
PAIRS = (
    ("hallway", "hallway"),
    ("hallway", "density10"),
    ("density10", "density10"),
    ("hallway", "density70"),
    ("density70", "density70"),
    ("hallway", "length6"),
    ("length6", "length6"),
    ("hallway", "length4"),
    ("length4", "length4"),
    ("hallway", "length2"),
    ("length2", "length2"),
)


def episode_profile(
    res: EpisodeResult,
    fastest: float,
    h_top: float,
    timeout_s: float,
    goal_threshold: float | None = None,
) -> dict:
    """What one recorded episode did (see the module docstring). A failed episode's time counts
    at the timeout, as in every table. With `goal_threshold` (the world's), also whether it
    missed the goal (MISS_S); without it, `missed_goal` is None."""
    tr = res.trace
    if tr is None:
        raise ValueError("episode_profile needs a recorded episode (run_episode(record=True))")
    v, d, h = tr["v"], tr["d"], tr["h"]
    slow = np.flatnonzero(v < fastest)
    first = int(slow[0]) if len(slow) else None
    final = tr["goal"] == tr["goal"][-1]
    missed = None
    if goal_threshold is not None:
        there = final & (d <= goal_threshold) & (tr["t"][-1] - tr["t"] > MISS_S)
        missed = bool(there.any())
    return {
        "time_s": res.time_s if res.success else timeout_s,
        "success": res.success,
        "stops": res.stops,
        "fast_share": float(np.mean(v >= fastest)),
        "slow_at_start": first == 0,
        "first_slow_d": None if first is None else float(d[first]),
        "first_slow_h": None if first is None else float(h[first]),
        "high_h_share": float(np.mean(h > h_top)),
        "missed_goal": missed,
        "slow_near_goal": bool((final & (d < NEAR_GOAL_D) & (v < fastest)).any()),
    }


def summarize_profiles(profiles: list[dict]) -> dict:
    """Means over episodes (pooled over policies); medians of the first slow-down's d and h over
    the episodes that slow down."""
    slowed = [p for p in profiles if p["first_slow_d"] is not None]

    def median(key: str) -> float:
        return float(np.median([p[key] for p in slowed])) if slowed else math.nan

    return {
        "episodes": len(profiles),
        "time_mean_s": float(np.mean([p["time_s"] for p in profiles])),
        "success_rate": float(np.mean([p["success"] for p in profiles])),
        "stops_mean": float(np.mean([p["stops"] for p in profiles])),
        "with_stop": float(np.mean([p["stops"] > 0 for p in profiles])),
        "long": float(np.mean([p["time_s"] > LONG_S for p in profiles])),
        "fast_share": float(np.mean([p["fast_share"] for p in profiles])),
        "slowed": len(slowed) / len(profiles),
        "slow_at_start": float(np.mean([p["slow_at_start"] for p in profiles])),
        "first_slow_d": median("first_slow_d"),
        "first_slow_h": median("first_slow_h"),
        "high_h_share": float(np.mean([p["high_h_share"] for p in profiles])),
        "missed_goal": float(np.mean([bool(p.get("missed_goal")) for p in profiles])),
        "slow_near_goal": float(np.mean([p["slow_near_goal"] for p in profiles])),
    }


def gap_split(base: list[list[dict]], matching: list[list[dict]]) -> dict:
    """The mean time gap of `base` over `matching`, paired episode by episode (the k-th policy of
    each on the same worlds), with the 95 % CI of that mean over the pairs, and the parts of it
    from the episodes where `base` starts slow and where it misses the goal (MISS_S)."""
    pairs = [
        (a, b) for pa, pb in zip(base, matching, strict=True) for a, b in zip(pa, pb, strict=True)
    ]
    n = len(pairs)
    start = [(a, b) for a, b in pairs if a["slow_at_start"]]
    missed = [(a, b) for a, b in pairs if a.get("missed_goal")]
    gap, ci = mean_ci95([a["time_s"] - b["time_s"] for a, b in pairs])
    return {
        "gap_s": gap,
        "gap_ci95_s": ci,
        "slow_at_start": len(start) / n,
        "gap_from_slow_start_s": sum(a["time_s"] - b["time_s"] for a, b in start) / n,
        "missed_goal": len(missed) / n,
        "matching_missed_goal": sum(bool(b.get("missed_goal")) for _, b in pairs) / n,
        "gap_from_missed_goal_s": sum(a["time_s"] - b["time_s"] for a, b in missed) / n,
        "stops_gap": sum(a["stops"] - b["stops"] for a, b in pairs) / n,
    }


def profile_policy(
    config_path, policy: Path, cell: str, episodes: int, runtime: str, intervention=None
) -> list:
    c = CELLS[cell]
    cfg = load_config(config_path, c.overrides)
    scenario = load_scenario(c.scenario)
    fastest, h_top = max(cfg.policy.actions), cfg.learning.h_range[1]
    p = parse_policy(f"learned:{policy}", cfg.policy)
    if intervention is not None:
        p = INTERVENTIONS[intervention][2](p, fastest)
    return [
        episode_profile(
            run_episode(cfg, scenario, p, s, record=True, runtime=runtime),
            fastest,
            h_top,
            scenario.timeout_s,
            cfg.world.goal_threshold,
        )
        for s in range(EVAL_SEED, EVAL_SEED + episodes)
    ]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.transfer")
    ap.add_argument("--config", default=None, help="the config of the reproduction (shipped)")
    ap.add_argument("--out", default="results/reproduce_shipped", help="folder of the tables")
    ap.add_argument(
        "--cache",
        default="build/cache/reproduce_shipped",
        help="the reproduction's cache (its policies and evaluations)",
    )
    ap.add_argument(
        "--policies", type=positive_int, default=10, help="the first K policies of each cell"
    )
    ap.add_argument(
        "--episodes", type=positive_int, default=100, help="the tables' evaluation episodes"
    )
    ap.add_argument(
        "--train-episodes", type=positive_int, default=None, help="learning episodes (the config's)"
    )
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument("--runtime", choices=("py", "c"), default="c", help="as the reproduction")
    args = ap.parse_args(argv)
    cfg = load_config(args.config)
    train_episodes = args.train_episodes or cfg.learning.episodes
    jobs = []
    for learned, tested in PAIRS:
        for k in range(args.policies):
            path = policy_file(args.cache, args.config, learned, k, train_episodes)
            if not path.is_file():
                raise SystemExit(
                    f"{path}: no such policy; run `make reproduce-shipped` (K >= {args.policies})"
                )
            jobs.append((learned, tested, k, path))
    changed = [
        (name, path)
        for name, (cell, _, _) in INTERVENTIONS.items()
        for learned, tested, _, path in jobs
        if (learned, tested) == ("hallway", cell)
    ]
    profiled = Parallel(n_jobs=args.workers)(
        [
            delayed(profile_policy)(args.config, path, tested, args.episodes, args.runtime)
            for _, tested, _, path in jobs
        ]
        + [
            delayed(profile_policy)(
                args.config, path, INTERVENTIONS[name][0], args.episodes, args.runtime, name
            )
            for name, path in changed
        ]
    )
    profiled, changed_runs = profiled[: len(jobs)], profiled[len(jobs) :]
    rows, mismatched, by_pair = [], [], {}
    for learned, tested in PAIRS:
        runs = [(j, p) for j, p in zip(jobs, profiled, strict=True) if j[:2] == (learned, tested)]
        by_pair[(learned, tested)] = [prof for _, prof in runs]
        for (_, _, _, path), prof in runs:
            ev = eval_file(args.cache, args.config, path.stem, tested, args.episodes)
            if ev.is_file():
                want = json.loads(ev.read_text())["time_mean_s"]
                got = float(np.mean([p["time_s"] for p in prof]))
                if not math.isclose(got, want, rel_tol=1e-9):
                    mismatched.append(f"{path.stem}@{tested}: {got:.4f} s here, {want:.4f} s")
            else:
                mismatched.append(f"{path.stem}@{tested}: no evaluation file {ev.name}")
        s = summarize_profiles([p for _, prof in runs for p in prof])
        rows.append({"learned": learned, "tested": tested, **s})
    splits = {
        tested: gap_split(by_pair[("hallway", tested)], by_pair[(tested, tested)])
        for learned, tested in PAIRS
        if learned == tested != "hallway"
    }
    interventions = {}
    for name, (cell, what, _) in INTERVENTIONS.items():
        runs = [prof for (n, _), prof in zip(changed, changed_runs, strict=True) if n == name]
        interventions[name] = {
            "cell": cell,
            "what": what,
            "summary": summarize_profiles([p for prof in runs for p in prof]),
            "vs_unchanged": gap_split(runs, by_pair[("hallway", cell)]),
            "vs_matching": gap_split(runs, by_pair[(cell, cell)]),
        }
    h_top = cfg.learning.h_range[1]
    lines = [
        f"`python -m research.transfer --policies {args.policies}`: the first {args.policies} "
        f"policies of each cell of `{args.out}`, each on the tables' {args.episodes} evaluation "
        f"worlds (seeds {EVAL_SEED}..{EVAL_SEED + args.episodes - 1}), recorded.",
        "",
        "Times equal the tables' evaluation files of the same policies: "
        + (
            "yes, every one."
            if not mismatched
            else f"NO, {len(mismatched)} of {len(jobs)}: " + "; ".join(mismatched[:3])
        ),
        "",
        f"| learned on | tested on | time [s] | success | stops / episode | episodes with a stop "
        f"| episodes > {LONG_S:g} s | ticks at {max(cfg.policy.actions):g} m/s | slow from the "
        f"first tick | first slow-down: d [m] | first slow-down: h | ticks with h > {h_top:g} | "
        "missed the goal |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['learned']} | {r['tested']} | {r['time_mean_s']:.2f} | "
            f"{100 * r['success_rate']:.0f} % | {r['stops_mean']:.2f} | "
            f"{100 * r['with_stop']:.0f} % | {100 * r['long']:.0f} % | "
            f"{100 * r['fast_share']:.0f} % | {100 * r['slow_at_start']:.0f} % | "
            f"{r['first_slow_d']:.2f} "
            f"| {r['first_slow_h']:.2f} | {100 * r['high_h_share']:.1f} % | "
            f"{100 * r['missed_goal']:.1f} % |"
        )
    lines += [
        "",
        "The hallway policies against the matching ones, paired by policy index and world: the "
        "mean gap, and the parts of it from the episodes where the hallway policy starts slow and "
        f"where it misses the goal (its estimate within the goal threshold more than {MISS_S:g} s "
        "before the end).",
        "",
        "| tested on | gap [s] (95 % CI) | hallway policy slow from the first tick | gap from "
        "those episodes [s] | gap from the others [s] | stops / episode, gap | hallway policy "
        "misses the goal (matching) | gap from those episodes [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for tested, g in splits.items():
        lines.append(
            f"| {tested} | {g['gap_s']:+.2f} ± {g['gap_ci95_s']:.2f} | "
            f"{100 * g['slow_at_start']:.0f} % | "
            f"{g['gap_from_slow_start_s']:+.2f} | {g['gap_s'] - g['gap_from_slow_start_s']:+.2f} | "
            f"{g['stops_gap']:+.2f} | {100 * g['missed_goal']:.1f} % "
            f"({100 * g['matching_missed_goal']:.1f} %) | {g['gap_from_missed_goal_s']:+.2f} |"
        )
    lines += [
        "",
        "Interventions: the same hallway policies on the same worlds, changed in one respect; "
        "paired gaps with their 95 % CI over the paired episodes.",
        "",
        "| tested on | the hallway policies | time [s] | success | stops / episode | slow from the "
        "first tick | missed the goal | gap to the unchanged [s] | gap to the matching [s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for iv in interventions.values():
        sm, vu, vm = iv["summary"], iv["vs_unchanged"], iv["vs_matching"]
        lines.append(
            f"| {iv['cell']} | {iv['what']} | {sm['time_mean_s']:.2f} | "
            f"{100 * sm['success_rate']:.0f} % | {sm['stops_mean']:.2f} | "
            f"{100 * sm['slow_at_start']:.0f} % | {100 * sm['missed_goal']:.1f} % | "
            f"{vu['gap_s']:+.2f} ± {vu['gap_ci95_s']:.2f} | "
            f"{vm['gap_s']:+.2f} ± {vm['gap_ci95_s']:.2f} |"
        )
    doc = {"rows": rows, "gap_split": splits, "interventions": interventions}
    write_tables(args.out, "transfer", lines, doc)
    return 0 if not mismatched else 1


if __name__ == "__main__":
    raise SystemExit(main())
