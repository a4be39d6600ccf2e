"""`make scaling`: control ticks per second per worker and the parallel efficiency, on 1 and 2
local workers (joblib) and on a 2-worker dask LocalCluster, for the reproduction's own jobs;
and from those figures, the wall time `make reproduce` would take on N machines.

The workload is a sample of `make reproduce`'s jobs (`reproduce.plan`, configs/paper.toml, C
runtime): one learning job per learning cell (500 episodes each), then every `--eval-every`-th
evaluation of those policies and of the baselines (constant and dual-mode; 100 episodes). Every
backend runs the same jobs into a fresh folder; a job returns its control ticks (from the file
it wrote: the learning curve's or the evaluation's episode times over world.dt) and its busy
time. Efficiency at n workers = ticks/s at n / (n x ticks/s at 1).

The projection counts the control ticks of every job of a finished reproduction from its cache
the same way, the learned part scaled from the cache's K to `--target-policies`. Its worker time
is those ticks at the measured 1-worker rates of each kind (learning, evaluating learned
policies, evaluating baselines); on N machines of `--cores` workers it
is that over N x cores x the dask cluster's efficiency, and never less than one learning job and
one evaluation job in a row (the evaluations wait for every policy).

    python -m tools.scaling --cache build/cache/reproduce --policies 50   (`make scaling`)
"""

import argparse
import json
import tempfile
import time
from pathlib import Path

from blurnav.trainer import reproduce
from blurnav.trainer.argtypes import positive_int
from blurnav.trainer.config import load_config
from blurnav.trainer.jobs import Backend, run_jobs

__all__ = ["main", "measure", "projection", "reproduction_ticks", "sample_jobs", "timed_job"]

ROOT = Path(__file__).resolve().parent.parent
KINDS = ("learn", "learned", "baseline")
BACKENDS = (("joblib, 1 worker", Backend("joblib", 1)), ("joblib, 2 workers", Backend("joblib", 2)),
            ("dask LocalCluster, 2 workers", Backend("dask", 2)))  # fmt: skip


def _ticks(kind: str, doc: dict, dt: float) -> int:
    """Control ticks of a job's file: a policy's learning curve or an evaluation's episodes."""
    times = doc["curve"]["time_s"] if kind == "learn" else doc["times_s"]
    return round(sum(times) / dt)


def timed_job(kind: str, fn, args: tuple, dt: float) -> tuple[str, int, float]:
    """Run one reproduction job; (kind, control ticks, busy s). Its file is args[4]."""
    t0 = time.perf_counter()
    fn(*args)
    busy = time.perf_counter() - t0
    return kind, _ticks(kind, json.loads(Path(args[4]).read_text()), dt), busy


def sample_jobs(config: str, out: Path, eval_every: int) -> tuple[list, list]:
    """A reproduction's jobs with one policy per cell, writing into `out`: (its learning jobs,
    every `eval_every`-th of its evaluations, of the learned policies and of the baselines)."""
    cfg = load_config(config)
    for sub in ("policies", "evals"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    learn, evals, eval_jobs = reproduce.plan(
        config, 1, out, cfg.learning.episodes, 100, reproduce.CONSTANTS, reproduce.THRESHOLDS, "c"
    )
    dt = cfg.world.dt
    learned = [job for (_, spec, _), job in zip(evals, eval_jobs, strict=True)
               if spec.startswith("learned:")]  # fmt: skip
    baselines = [job for (_, spec, _), job in zip(evals, eval_jobs, strict=True)
                 if not spec.startswith("learned:")]  # fmt: skip
    later = [(timed_job, ("learned", fn, args, dt)) for fn, args in learned[::eval_every]]
    later += [(timed_job, ("baseline", fn, args, dt)) for fn, args in baselines[::eval_every]]
    return [(timed_job, ("learn", fn, args, dt)) for fn, args in learn], later


def measure(backend: Backend, config: str, eval_every: int) -> dict:
    """Run the sampled jobs on `backend` in a fresh folder, the evaluations after the learning
    (as a reproduction does): wall time, ticks and busy time per kind of job."""
    with tempfile.TemporaryDirectory() as d:
        learn, later = sample_jobs(config, Path(d), eval_every)
        t0 = time.perf_counter()
        results = run_jobs(learn, backend, "scaling", progress=False)
        results += run_jobs(later, backend, "scaling", progress=False)
        wall = time.perf_counter() - t0
    out = {"workers": backend.workers, "wall_s": wall, "ticks": sum(r[1] for r in results)}
    out["job_ticks"] = [r[1] for r in results]
    out["kinds"] = [r[0] for r in results]
    for kind in KINDS:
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
    learn_ticks = [_ticks("learn", json.loads(Path(a[4]).read_text()), dt) for _, a in learn]
    learned_eval, baseline_eval = [], []
    for (_, spec, _), (_, args) in zip(evals, eval_jobs, strict=True):
        ticks = _ticks("baseline", json.loads(Path(args[4]).read_text()), dt)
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
    learned = work["learned_eval_per_policy"] * target
    baseline = work["baseline_eval"]
    worker_s = learn / rates["learn"] + learned / rates["learned"] + baseline / rates["baseline"]
    slowest_eval = min(rates["learned"], rates["baseline"])
    floor = work["longest_learn"] / rates["learn"] + work["longest_eval"] / slowest_eval
    walls = {n: max(worker_s / (n * cores * efficiency), floor) for n in machines}
    ticks = learn + learned + baseline
    return {"ticks": ticks, "worker_s": worker_s, "floor_s": floor, "wall_s": walls}


def _rel(v) -> str:
    """An argument as text, a path inside the checkout relative to it."""
    if isinstance(v, Path) and v.resolve().is_relative_to(ROOT):
        return str(v.resolve().relative_to(ROOT))
    return str(v)


def _fmt_s(s: float) -> str:
    return f"{s / 60:.0f} min" if s >= 600 else f"{s:.0f} s"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.scaling")
    ap.add_argument("--config", default="configs/paper.toml")
    ap.add_argument("--eval-every", type=positive_int, default=4,
                    help="sample every n-th baseline evaluation")  # fmt: skip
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
    t0 = time.perf_counter()
    runs = {name: measure(b, args.config, args.eval_every) for name, b in BACKENDS}
    wall = time.perf_counter() - t0
    one = runs["joblib, 1 worker"]
    count = {k: one["kinds"].count(k) for k in KINDS}
    busy_rate = {n: r["ticks"] / sum(r[f"{k}_busy_s"] for k in KINDS) for n, r in runs.items()}
    for name, r in runs.items():
        r["efficiency"] = r["ticks_per_s"] / (r["workers"] * one["ticks_per_s"])
        # a worker's speed while it runs a job, against one worker alone: what sharing the
        # machine costs, without the idle ends of this small sample's phases
        r["busy_efficiency"] = busy_rate[name] / busy_rate["joblib, 1 worker"]
    rates = {k: one[f"{k}_ticks"] / one[f"{k}_busy_s"] for k in KINDS}
    dask_eff = runs["dask LocalCluster, 2 workers"]["busy_efficiency"]
    proj = projection(work, rates, dask_eff, args.target_policies, args.cores)

    lines = [
        f"# Scaling: {count['learn']} learning jobs (one per learning cell), then "
        f"{count['learned']} evaluations of those policies and {count['baseline']} of the "
        f"baselines, of a reproduction (`{args.config}`, C runtime)",
        "",
        "| backend | wall [s] | control ticks | ticks/s | ticks/s per worker | efficiency "
        "| busy efficiency |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, r in runs.items():
        lines.append(
            f"| {name} | {r['wall_s']:.1f} | {r['ticks']} | {r['ticks_per_s']:.0f} | "
            f"{r['ticks_per_s_per_worker']:.0f} | {r['efficiency']:.2f} | "
            f"{r['busy_efficiency']:.2f} |"
        )
    same = all(r["job_ticks"] == one["job_ticks"] for r in runs.values())
    lines += [
        "",
        "Efficiency: ticks/s at n workers over n times ticks/s at 1, wall to wall; with the idle "
        "ends of this small sample's two phases. Busy efficiency: a worker's ticks/s while it "
        "runs a job, against one worker alone: what sharing the machine costs. "
        f"Every backend's jobs ran the same episodes (the same ticks, job by job): {same}. "
        f"One worker: learning {rates['learn']:.0f} ticks/s, evaluating learned policies "
        f"{rates['learned']:.0f} ticks/s, baselines {rates['baseline']:.0f} ticks/s. "
        f"Measured in {wall:.0f} s.",
        "",
        f"## Projected wall time of a reproduction with K = {args.target_policies}",
        "",
        f"Its work, counted in the cache of a K = {args.policies} reproduction "
        f"(`{args.cache.relative_to(ROOT) if args.cache.is_relative_to(ROOT) else args.cache}`): "
        f"{proj['ticks'] / 1e6:.1f} M control ticks, {proj['worker_s'] / 3600:.2f} worker-hours "
        f"at the 1-worker rates. On N machines of {args.cores} workers at the dask cluster's "
        f"busy efficiency {dask_eff:.2f}; no run is shorter than one learning job and one "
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
           "args": {k: _rel(v) for k, v in vars(args).items()}}  # fmt: skip
    args.out.with_suffix(".json").write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    print(text, end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
