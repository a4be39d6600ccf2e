"""`make robot-ranges`: learn for the robot as it is known, or at its point estimate?

A robot file's [ranges] say where the true robot may lie (configs/robots/pioneer-uncertain.toml:
the camera's blur speed x0.7..1.4, range and bearing noise, the odometry's yaw error). With them
every episode's simulated robot is drawn from the ranges (trainer.config.draw_robot); the onboard
filter and controller keep the point values, as a flashed robot would.

Two arms, K policies each (training seeds 1..K, the main job's config and families, 500
episodes): learned at the point estimate (the robot file without ranges) and learned over the
ranges. Each policy, and the one rule `dual:H` (--rule) for reference, is evaluated on worlds
first-world.. of the same families (seeds no learning episode used), twice: on robots drawn from
the ranges (seed by seed, the same robot for every policy), and on the point robot. Nothing is
chosen on these worlds: the two arms are the only variants. Per condition: each arm's mean over
its K policies with the 95 % CI over them, success, and the paired t-test over the worlds of the
arms' per-world means. Jobs are cached under `<cache>`, named by their inputs. Writes
`<out>/robot_ranges.md` (and .json).
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.runtime_py.policies import parse_policy
from blurnav.sim.generator import load_family, world_for
from blurnav.trainer.argtypes import positive_int, workers_int
from blurnav.trainer.config import ConfigError, load_config
from blurnav.trainer.evaluate import scored_times
from blurnav.trainer.jobs import Backend, inputs_digest, run_jobs
from blurnav.trainer.loop import run_episode
from blurnav.trainer.report import add_cache_argument, default_cache, write_tables
from blurnav.trainer.stats import mean_ci95, paired
from blurnav.trainer.train import train

__all__ = ["main"]

ARMS = ("point", "ranges")
CONDITIONS = ("drawn", "point")


def _cfg(config, robot, ranges: bool):
    cfg = load_config(config, robot=robot)
    if not ranges:
        import dataclasses

        raw = {k: v for k, v in cfg.raw.items() if k != "ranges"}
        cfg = dataclasses.replace(cfg, ranges={}, raw=raw)
    return cfg


def _learn(config, robot, families, arm: str, seed: int, episodes: int, cache: Path) -> str:
    cfg = _cfg(config, robot, arm == "ranges")
    doc = {"config": cfg.cache_raw, "families": families, "seed": seed, "episodes": episodes}
    path = cache / f"policy-{arm}-{seed}-{inputs_digest(doc)}.json"
    if not path.is_file():
        worlds = tuple(load_family(f) for f in families)
        train(cfg, worlds, episodes, seed, path, runtime="c")
    return str(path)


def _evaluate(config, robot, families, spec: str, condition: str, worlds: range, cache: Path):
    cfg = _cfg(config, robot, condition == "drawn")
    doc = {"config": cfg.cache_raw, "families": families, "spec": spec, "worlds": list(worlds)}
    if spec.startswith("learned:"):
        doc["policy"] = Path(spec.split(":", 1)[1]).name  # its name holds its inputs' digest
        del doc["spec"]
    path = cache / f"eval-{condition}-{inputs_digest(doc)}.json"
    if path.is_file():
        return json.loads(path.read_text())
    fams = tuple(load_family(f) for f in families)
    policy = parse_policy(spec, cfg.policy)
    results, times = [], []
    for s in worlds:
        scenario = world_for(fams, s)
        r = run_episode(cfg, scenario, policy, s, runtime="c")
        results.append(r)
        times.append(float(scored_times([r], scenario)[0]))
    out = {"spec": spec, "times_s": times, "success": [bool(r.success) for r in results]}
    write_text_atomic(path, json.dumps(out))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.robot_ranges")
    ap.add_argument("--config", default="configs/building.toml", help="the main job's")
    ap.add_argument("--robot", default="pioneer-uncertain", help="a robot file with [ranges]")
    ap.add_argument("--family", nargs="+", default=["building", "grounds"], help="the main job's")
    ap.add_argument("--policies", type=positive_int, default=4, help="K, per arm")
    ap.add_argument("--episodes", type=positive_int, default=500, help="learning episodes")
    ap.add_argument("--worlds", type=positive_int, default=100, help="evaluation worlds")
    ap.add_argument("--first-world", type=positive_int, default=5001, help="their first seed")
    ap.add_argument("--rule", default="dual:-5.2", help="the one-rule reference")
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument("--out", default="results/robot_ranges")
    add_cache_argument(ap)
    args = ap.parse_args(argv)
    try:
        cfg = load_config(args.config, robot=args.robot)
        for f in args.family:
            load_family(f)
    except (ConfigError, ValueError, OSError) as e:
        ap.error(str(e))
    if not cfg.ranges:
        ap.error(f"--robot {args.robot}: has no [ranges]")
    cache = Path(args.cache) if args.cache else default_cache(args.out)
    cache.mkdir(parents=True, exist_ok=True)
    backend = Backend("joblib", args.workers)
    t0 = time.perf_counter()
    fams = list(args.family)
    seeds = range(1, args.policies + 1)
    learn = [(a, s) for a in ARMS for s in seeds]
    paths = run_jobs(
        [(_learn, (args.config, args.robot, fams, a, s, args.episodes, cache)) for a, s in learn],
        backend,
        "learn",
    )
    policies = {a: [p for (arm, _), p in zip(learn, paths, strict=True) if arm == a] for a in ARMS}
    worlds = range(args.first_world, args.first_world + args.worlds)
    specs = [f"learned:{p}" for a in ARMS for p in policies[a]] + [args.rule]
    evals = [(spec, c) for c in CONDITIONS for spec in specs]
    got = run_jobs(
        [(_evaluate, (args.config, args.robot, fams, s, c, worlds, cache)) for s, c in evals],
        backend,
        "evaluate",
    )
    res = dict(zip(evals, got, strict=True))
    wall = time.perf_counter() - t0

    ranges = ", ".join(f"{k} {lo:g}..{hi:g}" for k, (lo, hi) in cfg.ranges.items())
    lines = [
        f"`python -m research.robot_ranges --policies {args.policies} --worlds {args.worlds}`: "
        f"{args.policies} policies per arm (training seeds 1..{args.policies}, {args.episodes} "
        f"episodes, `{args.config}`, families {' + '.join(fams)}), learned at the point estimate "
        f"or with each episode's robot drawn from `{args.robot}`'s ranges ({ranges}); evaluated "
        f"on worlds {worlds.start}..{worlds.stop - 1} of the same families, on robots drawn "
        "from the ranges and on the point robot (C core). Mean over the K policies' mean times "
        "and its 95 % CI; ranges / point: the paired t-test over the worlds of the arms' "
        "per-world means (p). Two variants, nothing chosen on these worlds.",
        "",
        f"Wall time of this run: {wall / 60:.1f} min on {args.workers} workers (cached jobs are "
        "read, not rerun).",
        "",
        "| robot | learned at the point [s] | learned over the ranges [s] | ranges / point (p) "
        f"| {args.rule} [s] | success: point, ranges, rule |",
        "|---|---|---|---|---|---|",
    ]
    doc = {"ranges": {k: list(v) for k, v in cfg.ranges.items()}, "rows": {}}
    for c in CONDITIONS:
        arm_times, arm_means, arm_ok = {}, {}, {}
        for a in ARMS:
            t = np.array([res[(f"learned:{p}", c)]["times_s"] for p in policies[a]])
            ok = np.array([res[(f"learned:{p}", c)]["success"] for p in policies[a]])
            arm_times[a], arm_means[a], arm_ok[a] = t.mean(axis=0), t.mean(axis=1), ok.mean()
        rule = res[(args.rule, c)]
        test = paired(arm_times["ranges"], arm_times["point"])
        m = {
            a: mean_ci95(arm_means[a]) if len(arm_means[a]) > 1 else (arm_means[a][0], 0.0)
            for a in ARMS
        }
        star = "**" if test.significant else ""
        lines.append(
            f"| {'drawn from the ranges' if c == 'drawn' else 'the point estimate'} "
            f"| {m['point'][0]:.2f} ± {m['point'][1]:.2f} | {m['ranges'][0]:.2f} ± "
            f"{m['ranges'][1]:.2f} | {star}{test.ratio:.3f}{star} ({test.p:.2g}) "
            f"| {np.mean(rule['times_s']):.2f} | {arm_ok['point']:.0%}, {arm_ok['ranges']:.0%}, "
            f"{np.mean(rule['success']):.0%} |"
        )
        doc["rows"][c] = {
            "point_s": m["point"],
            "ranges_s": m["ranges"],
            "ratio": test.ratio,
            "p": test.p,
            "rule_s": float(np.mean(rule["times_s"])),
            "success": {"point": arm_ok["point"], "ranges": arm_ok["ranges"]},
            "per_policy_s": {a: arm_means[a].tolist() for a in ARMS},
        }
    lines += ["", "Bold: significant at 95 %."]
    write_tables(args.out, "robot_ranges", lines, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
