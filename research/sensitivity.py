"""`make sensitivity`: for which camera does a learned speed policy pay over the threshold rule?

On the shipped hallway the learned policy is as fast as the best dual-mode controller of the
0.2-nat sweep (the paper's is 19 % faster); `make oracle` shows re-localizing is nearly free in
the shipped sensor model (about five landmarks in view, 1 cm range and 0.02 rad bearing noise).
This probe maps the comparison over the sensor's open choices: the measurement noise (range and
bearing, in the simulator and in the filter together, with the re-localization's stds, which are
margins over that noise) times `NOISE_SCALES`, and the camera's floor footprint (depth and width
times the square root of `AREA_SCALES`: today's 0.12 m² and a quarter of it).

In each cell, on the hallway's worlds (seeds 1..episodes, C core, every episode recorded):
1. the constant policies of `make sweep`;
2. the dual-mode thresholds re-swept for the cell: every 0.2 nats (the sweep's step) from the
   1st to the 99th percentile of the entropy seen at the fastest constant, in whole nats (a
   threshold beyond that span is never or always crossed while cruising), the rule that gave
   `make sweep` its span;
3. K policies learned in the cell (training seeds 1..K, the config's episodes), their RBF grid's
   entropy range shifted by the cell's best threshold minus the reference cell's (noise x1, full
   footprint: the shipped config), so a grid midpoint keeps its place next to the best threshold
   as in the shipped config (docs/choices.md); nothing else of the learner changes.

Per cell: learned / best dual-mode and learned / best constant, the paired t-test over the worlds
(the mean over the K policies on world i against the baseline's time on world i), the policies
one by one (paired, 95 %), success rates, the entropy range seen, and the mechanism: the time per
episode below the fastest action and the frames an excursion of h above the cell's best threshold
takes to come back under it. The best baselines are picked on the same worlds they are compared
on, which favours them.

Jobs are cached under `<cache>/runs`, named by their inputs. Writes `<out>/sensitivity.md` (and
.json) and the heat map `<out>/sensitivity.png`.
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
from blurnav.trainer.stats import mean_ci95, paired
from blurnav.trainer.sweep import DEFAULT_CONSTANTS, THRESHOLD_STEP, threshold_grid
from blurnav.trainer.train import train

__all__ = [
    "AREA_SCALES",
    "NOISE_SCALES",
    "PAPER_RATIO",
    "Cell",
    "excursions",
    "main",
    "threshold_span",
]

NOISE_SCALES = (1.0, 3.0, 10.0)
"""Range and bearing noise, times the config's."""
AREA_SCALES = (1.0, 0.25)
"""Camera footprint area, times the config's (both sides times the square root)."""
PAPER_RATIO = 10.04 / 12.39
"""The paper's learned / best dual-mode on the hallway (Fig. 7c): 0.810, 17 % faster."""
SCENARIO = "hallway"


class Cell:
    """One sensor of the map: noise and footprint scales, and the config overrides they make
    from the base config's values."""

    def __init__(self, base, noise: float, area: float):
        self.noise, self.area = noise, area
        w, f, r = base.world, base.filter, base.robot
        side = math.sqrt(area)
        self.footprint_m2 = r.camera_depth * side * r.camera_width * side
        self.in_view = base.world.landmark_density * self.footprint_m2
        self.range_std, self.bearing_std = w.range_std * noise, w.bearing_std * noise
        self.overrides = [
            f"world.range_std={w.range_std * noise!r}",
            f"world.bearing_std={w.bearing_std * noise!r}",
            f"filter.range_std={f.range_std * noise!r}",
            f"filter.bearing_std={f.bearing_std * noise!r}",
            f"filter.recover_std_xy={f.recover_std_xy * noise!r}",
            f"filter.recover_std_theta={f.recover_std_theta * noise!r}",
            f"robot.camera_depth={r.camera_depth * side!r}",
            f"robot.camera_width={r.camera_width * side!r}",
        ]
        self.name = f"noise x{noise:g}, footprint x{area:g}"
        self.key = f"noise{noise:g}_area{area:g}"


def excursions(h: np.ndarray, threshold: float) -> list[int]:
    """Lengths, in frames (ticks), of the runs of h above `threshold` that end below it in the
    episode: how long h takes to come back under the threshold once it crossed. A run still open
    at the end of the episode is left out."""
    above = np.r_[False, np.asarray(h) > threshold, False]
    edges = np.flatnonzero(np.diff(above.astype(np.int8)))
    starts, ends = edges[::2], edges[1::2]
    closed = ends < len(h)  # the run ends inside the episode: h came back under
    return [int(b - a) for a, b in zip(starts[closed], ends[closed], strict=True)]


def threshold_span(h_p01: float, h_p99: float) -> list[float]:
    """The dual-mode thresholds swept in a cell: every THRESHOLD_STEP nats (the sweep's) from
    the 1st to the 99th percentile of the entropy at the fastest constant, rounded outwards to
    whole nats."""
    return list(threshold_grid(math.floor(h_p01), math.ceil(h_p99)))


def _evaluate(config, overrides, spec: str, episodes: int, threshold, path: Path) -> dict:
    """`spec` on the hallway's worlds 1..episodes, recorded; the numbers the tables need."""
    if path.is_file():
        return json.loads(path.read_text())
    cfg = load_config(config, overrides)
    scenario = load_scenario(SCENARIO)
    policy = parse_policy(spec, cfg.policy)
    fastest = max(cfg.policy.actions)
    results, hs, slow, exc = [], [], [], []
    for s in range(1, episodes + 1):
        r = run_episode(cfg, scenario, policy, s, record=True, runtime="c")
        results.append(r)
        hs.append(r.trace["h"])
        slow.append(float(np.count_nonzero(r.trace["v"] < fastest) * cfg.world.dt))
        if threshold is not None:
            exc += excursions(r.trace["h"], threshold)
    h = np.concatenate(hs)
    out = {
        "policy": spec,
        "times_s": scored_times(results, scenario).tolist(),
        "success": [bool(r.success) for r in results],
        "stops": [int(r.stops) for r in results],
        "slow_s": slow,
        "h_p01": float(np.percentile(h, 1)),
        "h_p99": float(np.percentile(h, 99)),
        "threshold": threshold,
        "excursions": len(exc),
        "excursion_frames": float(np.mean(exc)) if exc else None,
    }
    write_text_atomic(path, json.dumps(out))
    return out


def _learn(config, overrides, seed: int, episodes: int, eval_episodes: int, threshold, runs):
    cfg = load_config(config, overrides)
    doc = {"config": cfg.cache_raw, "scenario": SCENARIO, "seed": seed, "episodes": episodes}
    policy = runs / f"policy-{seed}-{inputs_digest(doc)}.json"
    result = policy.with_suffix(f".eval{eval_episodes}.json")
    if not result.is_file():
        train(cfg, load_scenario(SCENARIO), episodes, seed, policy, runtime="c")
    r = _evaluate(config, overrides, f"learned:{policy}", eval_episodes, threshold, result)
    return {**r, "seed": seed}


def _job_path(runs: Path, kind: str, config, overrides, spec, episodes, threshold) -> Path:
    cfg = load_config(config, overrides)
    doc = {"config": cfg.cache_raw, "spec": spec, "episodes": episodes, "threshold": threshold}
    return runs / f"{kind}-{inputs_digest(doc)}.json"


def _summary(r: dict) -> dict:
    t = np.asarray(r["times_s"])
    mean, ci = mean_ci95(t)
    return {
        "policy": r["policy"],
        "time_mean_s": mean,
        "time_ci95_s": ci,
        "success_rate": float(np.mean(r["success"])),
        "slow_s": float(np.mean(r["slow_s"])),
        "h_p01": r["h_p01"],
        "h_p99": r["h_p99"],
        "excursion_frames": r["excursion_frames"],
        "excursions_per_episode": r["excursions"] / len(t),
    }


def _cell_table(cell: Cell, consts: list, duals: list, learned: list, h_shift: float) -> dict:
    best_c = min(consts, key=lambda r: np.mean(r["times_s"]))
    best_d = min(duals, key=lambda r: np.mean(r["times_s"]))
    per_world = np.mean([r["times_s"] for r in learned], axis=0)
    per_policy = [float(np.mean(r["times_s"])) for r in learned]
    mean, ci = mean_ci95(per_policy)
    vs = {}
    for name, base in (("dual", best_d), ("constant", best_c)):
        p = paired(per_world, base["times_s"])
        one = [paired(r["times_s"], base["times_s"]) for r in learned]
        vs[name] = {
            "ratio": p.ratio,
            "p": p.p,
            "p_wilcoxon": p.p_wilcoxon,
            "faster": sum(o.significant and o.mean_diff < 0 for o in one),
            "slower": sum(o.significant and o.mean_diff > 0 for o in one),
        }
    pooled = {
        "success_rate": float(np.mean([r["success"] for r in learned])),
        "slow_s": float(np.mean([r["slow_s"] for r in learned])),
        "h_p01": float(np.min([r["h_p01"] for r in learned])),
        "h_p99": float(np.max([r["h_p99"] for r in learned])),
        "excursion_frames": _pooled_frames(learned),
        "excursions_per_episode": float(
            np.sum([r["excursions"] for r in learned]) / per_world.size / len(learned)
        ),
    }
    return {
        "cell": cell.name,
        "noise": cell.noise,
        "area": cell.area,
        "range_std_m": cell.range_std,
        "bearing_std_rad": cell.bearing_std,
        "footprint_m2": cell.footprint_m2,
        "landmarks_in_view": cell.in_view,
        "thresholds": [r["threshold"] for r in duals],
        "h_shift": h_shift,
        "best_constant": _summary(best_c),
        "best_dual": _summary(best_d),
        "learned": {
            "policies": len(learned),
            "time_mean_s": mean,
            "time_ci95_s": ci,
            "per_policy_s": per_policy,
            **pooled,
        },
        "learned_vs": vs,
    }


def _pooled_frames(rows: list[dict]) -> float | None:
    n = sum(r["excursions"] for r in rows)
    if n == 0:
        return None
    return float(sum(r["excursions"] * r["excursion_frames"] for r in rows if r["excursions"]) / n)


def _frames(x) -> str:
    return "—" if x is None else f"{x:.1f}"


def _heat_map(table: list[dict], noises, areas, path: Path) -> None:
    from blurnav.trainer.plots import plot_ratio_maps  # matplotlib only here

    at = {(c["noise"], c["area"]): c for c in table}
    maps = []
    for key, panel in (
        ("dual", "learned / best dual-mode"),
        ("constant", "learned / best constant"),
    ):
        vs = [[at[n, a]["learned_vs"][key] for a in areas] for n in noises]
        maps.append(
            (
                panel,
                [[v["ratio"] for v in row] for row in vs],
                [[f"{v['ratio']:.3f}\np={v['p']:.1g}" for v in row] for row in vs],
            )
        )
    cols = [f"{at[noises[0], a]['footprint_m2']:.3g} m²" for a in areas]
    rows = [f"x{n:g}" for n in noises]
    title = "hallway: learned policies against the baselines re-swept per sensor"
    plot_ratio_maps(maps, rows, cols, path, "camera footprint", "range and bearing noise", title)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.sensitivity")
    ap.add_argument("--config", default=None, help="the base config (default configs/blurnav.toml)")
    ap.add_argument("--noise", type=float, nargs="+", default=list(NOISE_SCALES))
    ap.add_argument("--areas", type=float, nargs="+", default=list(AREA_SCALES))
    ap.add_argument("--policies", type=positive_int, default=8, help="K learned per cell")
    ap.add_argument("--episodes", type=positive_int, default=100, help="worlds per evaluation")
    ap.add_argument("--train-episodes", type=positive_int, default=None, help="the config's")
    ap.add_argument("--constants", type=float, nargs="+", default=list(DEFAULT_CONSTANTS))
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument("--out", default="results/sensitivity")
    add_cache_argument(ap)
    args = ap.parse_args(argv)
    if args.policies < 2:
        ap.error("--policies must be at least 2 (the CI over policies)")
    if args.episodes < 2:
        ap.error("--episodes must be at least 2 (the paired tests)")
    bad = [x for x in (*args.noise, *args.areas) if not (math.isfinite(x) and 0.0 < x <= 100.0)]
    if bad:
        ap.error(f"--noise and --areas are scales in (0, 100], got {bad[0]!r}")
    if 1.0 not in args.noise or 1.0 not in args.areas:
        ap.error("--noise and --areas must include 1 (the reference cell: the config itself)")
    base = load_config(args.config)
    fastest = max(base.policy.actions)
    if fastest not in args.constants:
        ap.error(f"--constants must include the fastest action, {fastest:g} m/s")
    train_episodes = args.train_episodes or base.learning.episodes
    noises, areas = sorted(set(args.noise)), sorted(set(args.areas), reverse=True)
    cells = [Cell(base, n, a) for n in noises for a in areas]
    for c in cells:  # every cell's config is valid before anything runs
        try:
            load_config(args.config, c.overrides)
        except ConfigError as e:
            ap.error(f"{c.name}: {e}")
    runs = Path(args.cache or default_cache(args.out)) / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()

    def evaluation(c: Cell, kind: str, spec: str, threshold):
        p = _job_path(runs, kind, args.config, c.overrides, spec, args.episodes, threshold)
        return _evaluate, (args.config, c.overrides, spec, args.episodes, threshold, p)

    specs = [f"constant:{v:g}" for v in args.constants]
    consts = run_jobs(
        [evaluation(c, "constant", s, None) for c in cells for s in specs],
        Backend("joblib", args.workers),
        "sensitivity, constants",
    )
    consts = {c.key: consts[i * len(specs) : (i + 1) * len(specs)] for i, c in enumerate(cells)}
    spans = {}
    for c in cells:
        cruise = next(r for r in consts[c.key] if r["policy"] == f"constant:{fastest:g}")
        spans[c.key] = threshold_span(cruise["h_p01"], cruise["h_p99"])
    calls = [evaluation(c, "dual", f"dual:{t:g}", t) for c in cells for t in spans[c.key]]
    flat = run_jobs(calls, Backend("joblib", args.workers), "sensitivity, dual-mode")
    duals, i = {}, 0
    for c in cells:
        duals[c.key], i = flat[i : i + len(spans[c.key])], i + len(spans[c.key])
    best = {
        c.key: min(duals[c.key], key=lambda r: np.mean(r["times_s"]))["threshold"] for c in cells
    }
    ref = next(c for c in cells if c.noise == 1.0 and c.area == 1.0)
    lo, hi = base.learning.h_range
    shifts = {c.key: best[c.key] - best[ref.key] for c in cells}
    calls = []
    for c in cells:
        ov = [*c.overrides, f"learning.h_range=[{lo + shifts[c.key]!r}, {hi + shifts[c.key]!r}]"]
        for s in range(1, args.policies + 1):
            calls.append(
                (_learn, (args.config, ov, s, train_episodes, args.episodes, best[c.key], runs))
            )
    flat = run_jobs(calls, Backend("joblib", args.workers), "sensitivity, learning")
    table = []
    for i, c in enumerate(cells):
        learned = flat[i * args.policies : (i + 1) * args.policies]
        table.append(_cell_table(c, consts[c.key], duals[c.key], learned, shifts[c.key]))
    wall = time.monotonic() - t0
    _heat_map(table, noises, areas, Path(args.out) / "sensitivity.png")
    write_tables(args.out, "sensitivity", _lines(args, table, train_episodes, wall), _doc(table))
    return 0


def _doc(table: list[dict]) -> dict:
    return {"paper_ratio": PAPER_RATIO, "cells": table}


def _lines(args, table: list[dict], train_episodes: int, wall: float) -> list[str]:
    fastest = max(args.constants)
    config = f" --config {args.config}" if args.config else ""
    opts = f" --policies {args.policies} --episodes {args.episodes}"
    lines = [
        f"`python -m research.sensitivity{config}{opts}`: the hallway at each sensor; per cell "
        f"the constants {min(args.constants):g}..{max(args.constants):g} m/s, the dual-mode "
        f"thresholds re-swept (every {THRESHOLD_STEP:g} nats over the entropy seen at the fastest "
        "constant), and "
        f"{args.policies} policies learned in the cell "
        f"({train_episodes} episodes, training seeds 1..{args.policies}); every one evaluated "
        f"greedily on worlds 1..{args.episodes}, C core. Noise: range and bearing std in the "
        "simulator and the filter, with the re-localization's stds. Learned: mean and 95 % CI over "
        "the policies' mean times; / baseline: the paired t-test over the worlds of the policies' "
        "mean time per world (Wilcoxon beside it), and the policies one by one, paired at 95 % "
        "(faster / slower). The best baselines are picked on these same worlds.",
        "",
        f"Wall time of this run: {wall / 60:.1f} min on {args.workers} workers "
        "(cached jobs are read, not rerun).",
        "",
        "| range, bearing std | footprint (landmarks in view) | best constant [s] | best "
        "dual-mode [s] | learned [s] | learned / dual (p; Wilcoxon) | faster, slower of K "
        "| learned / constant (p) | success: learned, dual, constant |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in table:
        bc, bd, le, vd, vc = (
            c["best_constant"],
            c["best_dual"],
            c["learned"],
            c["learned_vs"]["dual"],
            c["learned_vs"]["constant"],
        )
        lines.append(
            f"| {100 * c['range_std_m']:.0f} cm, {c['bearing_std_rad']:.2f} rad "
            f"| {c['footprint_m2']:.3f} m² ({c['landmarks_in_view']:.1f}) "
            f"| {bc['policy']}: {bc['time_mean_s']:.2f} | {bd['policy']}: {bd['time_mean_s']:.2f} "
            f"| {le['time_mean_s']:.2f} ± {le['time_ci95_s']:.2f} "
            f"| **{vd['ratio']:.3f}** ({vd['p']:.2g}; {vd['p_wilcoxon']:.2g}) "
            f"| {vd['faster']}, {vd['slower']} | {vc['ratio']:.3f} ({vc['p']:.2g}) "
            f"| {100 * le['success_rate']:.0f} %, {100 * bd['success_rate']:.0f} %, "
            f"{100 * bc['success_rate']:.0f} % |"
        )
    lines += [
        "",
        "The mechanism: time per episode below the fastest action (re-localizing), and the "
        "frames (0.1 s each) an excursion of h above the cell's best threshold takes to come "
        "back under it (excursions per episode beside it); the entropy seen (1st..99th "
        "percentile, nats) and the learner's grid shift.",
        "",
        f"| range, bearing std | footprint | thresholds swept | below {fastest:g} m/s [s]: "
        "learned, dual "
        "| frames back under the threshold: learned, dual (per episode) | h seen: learned; dual "
        "| grid shift [nats] |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in table:
        le, bd = c["learned"], c["best_dual"]
        th = c["thresholds"]
        lines.append(
            f"| {100 * c['range_std_m']:.0f} cm, {c['bearing_std_rad']:.2f} rad "
            f"| {c['footprint_m2']:.3f} m² | {th[0]:g}..{th[-1]:g} "
            f"| {le['slow_s']:.2f}, {bd['slow_s']:.2f} "
            f"| {_frames(le['excursion_frames'])} ({le['excursions_per_episode']:.1f}), "
            f"{_frames(bd['excursion_frames'])} ({bd['excursions_per_episode']:.1f}) "
            f"| {le['h_p01']:.1f}..{le['h_p99']:.1f}; {bd['h_p01']:.1f}..{bd['h_p99']:.1f} "
            f"| {c['h_shift']:+g} |"
        )
    best = min(table, key=lambda c: c["learned_vs"]["dual"]["ratio"])
    at_paper = [c for c in table if c["learned_vs"]["dual"]["ratio"] <= PAPER_RATIO]
    lines += [
        "",
        f"The paper's learned / best dual-mode, {PAPER_RATIO:.3f}, is reached "
        + (
            "in " + "; ".join(c["cell"] for c in at_paper) + "."
            if at_paper
            else f"in no cell; the lowest ratio is {best['learned_vs']['dual']['ratio']:.3f} "
            f"({best['cell']})."
        ),
    ]
    return lines


if __name__ == "__main__":
    raise SystemExit(main())
