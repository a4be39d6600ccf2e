"""`make scaling`: control ticks per second per worker and the parallel efficiency, on 1 and 2
local workers (joblib) and on a 2-worker dask LocalCluster, for the reproduction's own kinds of
job; and from those figures, the wall time `make reproduce` would take on N machines.

The workload: `--jobs` learning jobs (`--episodes` episodes each, the C runtime, configs/paper.toml
on hallway) and as many evaluation jobs (constant 1.0 m/s and dual-mode -10, `--eval-episodes`
each). Every backend runs the same jobs; a job returns its control ticks and its busy time.
Efficiency at n workers = ticks/s at n / (n x ticks/s at 1).

The projection counts the control ticks of every job of a finished reproduction from its cache
(the learning curves' episode times, the evaluations' episode times over world.dt), learned part
scaled from the cache's K to `--target-policies`. Its worker time is those ticks at the measured
1-worker rates of each kind; on N machines of `--cores` workers it is that over N x cores x the
dask cluster's efficiency, and never less than one learning job and one evaluation job in a row
(the evaluations wait for every policy).

    python -m tools.scaling --cache build/cache/reproduce --policies 5   (see `make scaling`)
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

from blurnav.sim.scenario import load_scenario
from blurnav.trainer import reproduce
from blurnav.trainer.argtypes import positive_int
from blurnav.trainer.config import load_config
from blurnav.trainer.jobs import Backend, run_jobs

__all__ = ["learn_job", "eval_job", "main", "measure", "projection", "reproduction_ticks"]

ROOT = Path(__file__).resolve().parent.parent
BACKENDS = (("joblib, 1 worker", Backend("joblib", 1)), ("joblib, 2 workers", Backend("joblib", 2)),
            ("dask LocalCluster, 2 workers", Backend("dask", 2)))  # fmt: skip


def learn_job(config: str, seed: int, episodes: int) -> tuple[str, int, float]:
    """Learn on hallway for `episodes` episodes (C runtime); ('learn', control ticks, busy s)."""
    from blurnav.trainer.train import train

    cfg = load_config(config)
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        doc = train(cfg, load_scenario("hallway"), episodes, seed, Path(d) / "p.json", runtime="c")
    busy = time.perf_counter() - t0
    return "learn", round(sum(doc["curve"]["time_s"]) / cfg.world.dt), busy


def eval_job(config: str, spec: str, seed: int, episodes: int) -> tuple[str, int, float]:
    """Evaluate `spec` on hallway (C runtime); ('eval', control ticks, busy s)."""
    from blurnav.trainer.evaluate import evaluate

    cfg = load_config(config)
    t0 = time.perf_counter()
    s = evaluate(cfg, load_scenario("hallway"), spec, episodes, seed, runtime="c")
    busy = time.perf_counter() - t0
    return "eval", round(sum(s.times_s) / cfg.world.dt), busy


def measure(backend: Backend, jobs: list) -> dict:
    """Run `jobs` on `backend`: wall time, ticks and busy time per kind of job."""
    t0 = time.perf_counter()
    results = run_jobs(jobs, backend, "scaling", progress=False)
    wall = time.perf_counter() - t0
    out = {"workers": backend.workers, "wall_s": wall, "ticks": sum(r[1] for r in results)}
    out["job_ticks"] = [r[1] for r in results]
    for kind in ("learn", "eval"):
        out[f"{kind}_ticks"] = sum(r[1] for r in results if r[0] == kind)
        out[f"{kind}_busy_s"] = sum(r[2] for r in results if r[0] == kind)
    out["ticks_per_s"] = out["ticks"] / wall
    out["ticks_per_s_per_worker"] = out["ticks_per_s"] / backend.workers
    return out


def reproduction_ticks(cache: Path, config: str | None, policies: int, episodes: int | None,
                       eval_episodes: int = 100, constants=reproduce.CONSTANTS,
                       thresholds=reproduce.THRESHOLDS) -> dict:  # fmt: skip
    """Control ticks of each job of the reproduction cached in `cache` with `policies` per cell:
    per policy (its learning jobs and the evaluations of it) and fixed (the baselines); also the
    longest learning job and evaluation job. Raises FileNotFoundError for a missing result."""
    cfg = load_config(config)
    episodes = episodes or cfg.learning.episodes
    dt = cfg.world.dt
    learn, evals, eval_jobs = reproduce.plan(
        config, policies, cache, episodes, eval_episodes, constants, thresholds
    )
    learn_ticks = []
    for _, args in learn:
        path = Path(args[4])
        learn_ticks.append(round(sum(json.loads(path.read_text())["curve"]["time_s"]) / dt))
    learned_eval, baseline_eval = [], []
    for (_, spec, _), (_, args) in zip(evals, eval_jobs, strict=True):
        ticks = round(sum(json.loads(Path(args[4]).read_text())["times_s"]) / dt)
        (learned_eval if spec.startswith("learned:") else baseline_eval).append(ticks)
    return {
        "policies": policies,
        "learn_per_policy": sum(learn_ticks) / policies,
        "learned_eval_per_policy": sum(learned_eval) / policies,
        "baseline_eval": sum(baseline_eval),
        "longest_learn": max(learn_ticks),
        "longest_eval": max(learned_eval + baseline_eval),
    }


def projection(work: dict, rates: dict, efficiency: float, target: int, cores: int,
               machines=(1, 2, 4, 8, 16)) -> dict:  # fmt: skip
    """Projected wall time (s) of a reproduction with `target` policies per cell on N machines
    of `cores` workers each, from the tick counts `work` and the 1-worker rates `rates`."""
    learn = work["learn_per_policy"] * target
    evals = work["learned_eval_per_policy"] * target + work["baseline_eval"]
    worker_s = learn / rates["learn"] + evals / rates["eval"]
    floor = work["longest_learn"] / rates["learn"] + work["longest_eval"] / rates["eval"]
    walls = {n: max(worker_s / (n * cores * efficiency), floor) for n in machines}
    return {"ticks": learn + evals, "worker_s": worker_s, "floor_s": floor, "wall_s": walls}


def _fmt_s(s: float) -> str:
    return f"{s / 60:.0f} min" if s >= 600 else f"{s:.0f} s"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.scaling")
    ap.add_argument("--config", default="configs/paper.toml")
    ap.add_argument("--jobs", type=positive_int, default=4, help="jobs of each kind")
    ap.add_argument("--episodes", type=positive_int, default=40, help="per learning job")
    ap.add_argument("--eval-episodes", type=positive_int, default=30, help="per evaluation job")
    ap.add_argument("--cache", type=Path, default=ROOT / "build" / "cache" / "reproduce",
                    help="a finished reproduction's cache, for the projection")  # fmt: skip
    ap.add_argument("--policies", type=positive_int, default=50, help="K of that reproduction")
    ap.add_argument("--target-policies", type=positive_int, default=50)
    ap.add_argument("--cores", type=positive_int, default=2, help="workers per machine")
    ap.add_argument("--out", type=Path, default=ROOT / "results" / "scaling")
    args = ap.parse_args(argv)
    if args.policies < 2:
        ap.error("--policies: a reproduction has at least 2 policies per cell")
    # the projection's inputs first: a missing reproduction fails before any measuring
    try:
        work = reproduction_ticks(args.cache, args.config, args.policies, None, 100)
    except FileNotFoundError as e:
        ap.error(
            f"no finished reproduction of {args.config} with K = {args.policies} in {args.cache} "
            f"({e.filename}): run `blurnav reproduce --policies {args.policies} --cache "
            f"{args.cache} ...` first, or pass its --cache and --policies"
        )
    jobs = [(learn_job, (args.config, 100 + k, args.episodes)) for k in range(args.jobs)]
    specs = ("constant:1.0", "dual:-10")
    jobs += [(eval_job, (args.config, specs[k % 2], 1 + 1000 * k, args.eval_episodes))
             for k in range(args.jobs)]  # fmt: skip
    t0 = time.perf_counter()
    runs = {name: measure(b, jobs) for name, b in BACKENDS}
    wall = time.perf_counter() - t0
    one = runs["joblib, 1 worker"]
    for r in runs.values():
        r["efficiency"] = r["ticks_per_s"] / (r["workers"] * one["ticks_per_s"])
    rates = {k: one[f"{k}_ticks"] / one[f"{k}_busy_s"] for k in ("learn", "eval")}
    dask_eff = runs["dask LocalCluster, 2 workers"]["efficiency"]
    proj = projection(work, rates, dask_eff, args.target_policies, args.cores)

    lines = [
        f"# Scaling: {args.jobs} learning jobs ({args.episodes} episodes) and {args.jobs} "
        f"evaluation jobs ({args.eval_episodes} episodes), C runtime, `{args.config}`",
        "",
        "| backend | wall [s] | control ticks | ticks/s | ticks/s per worker | efficiency |",
        "|---|---|---|---|---|---|",
    ]
    for name, r in runs.items():
        lines.append(
            f"| {name} | {r['wall_s']:.1f} | {r['ticks']} | {r['ticks_per_s']:.0f} | "
            f"{r['ticks_per_s_per_worker']:.0f} | {r['efficiency']:.2f} |"
        )
    same = all(r["job_ticks"] == one["job_ticks"] for r in runs.values())
    lines += [
        "",
        f"Every backend's jobs ran the same episodes (the same ticks, job by job): {same}. "
        f"One worker: learning {rates['learn']:.0f} ticks/s, evaluation {rates['eval']:.0f} "
        f"ticks/s. Measured in {wall:.0f} s.",
        "",
        f"## Projected wall time of a reproduction with K = {args.target_policies}",
        "",
        f"Its work, counted in the cache of a K = {args.policies} reproduction "
        f"(`{args.cache.relative_to(ROOT) if args.cache.is_relative_to(ROOT) else args.cache}`): "
        f"{proj['ticks'] / 1e6:.1f} M control ticks, {proj['worker_s'] / 3600:.2f} worker-hours "
        f"at the 1-worker rates. On N machines of {args.cores} workers at the dask cluster's "
        f"efficiency {dask_eff:.2f}; no run is shorter than one learning job and one "
        f"evaluation job ({_fmt_s(proj['floor_s'])}).",
        "",
        "| machines | workers | projected wall |",
        "|---|---|---|",
    ]
    for n, s in proj["wall_s"].items():
        lines.append(f"| {n} | {n * args.cores} | {_fmt_s(s)} |")
    text = "\n".join(lines) + "\n"
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.with_suffix(".md").write_text(text)
    doc = {"runs": runs, "rates": rates, "work": work, "projection": proj, "wall_s": wall,
           "args": {k: str(v) for k, v in vars(args).items()}}  # fmt: skip
    args.out.with_suffix(".json").write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
