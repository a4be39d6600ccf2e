"""`make iterates`: which weights of a Sarsa(lambda) run to ship, and what a faster policy costs.

With the paper's constant alpha = 0.2 the weights never settle: after every episode they move by
about alpha times the TD errors, so the greedy policy of the last episode is one noisy draw around
what the run learned. This probe trains policies on `hallway` (500 episodes, the C core, one run
per RBF width and seed) and freezes two policies from each run:

- `last`: the weights after the last episode (what `blurnav train` writes, as in the paper);
- `mean N`: the mean of the weights after each of the last N episodes (Polyak and Juditsky 1992:
  the learning itself is unchanged, only the iterate that is shipped).

Each is evaluated greedily on the nominal worlds (seeds 1..E, as in `make ablation`) and on the
same worlds with 10 % of the detections matched to a wrong landmark (the robustness case,
`world.mismatch_rate=0.1`, the gate on). The robustness target is >= 95 % success
there. The probe changes nothing in `blurnav train`: a change of the learner is a config change,
and it reruns every learned result.

`--config FILE` and `--set SECTION.KEY=VALUE` set the config for training and evaluation alike;
`make iterates` runs the probe on the paper's learner (`configs/paper.toml`), once as it is and
once with `filter.recover_frames=10` (the filter's re-localization): the evidence for the values
of `configs/blurnav.toml`. Results are cached under the hash of their inputs
(`blurnav.trainer.jobs.inputs_digest`). Writes OUT/iterates.md (and .json); the policies stay in OUT
but are not kept in the repository.
"""

import argparse
import json
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
from tqdm import tqdm

from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.runtime_py.policies.artifact import write_artifact
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import positive_int, seed_int, workers_int
from blurnav.trainer.config import load_config
from blurnav.trainer.evaluate import evaluate
from blurnav.trainer.jobs import inputs_digest
from blurnav.trainer.report import add_cache_argument, default_cache, write_tables
from blurnav.trainer.train import train

__all__ = ["MISMATCH", "iterate_policies", "main"]

MISMATCH = "world.mismatch_rate=0.1"


def iterate_policies(cfg, scenario, episodes: int, seed: int, windows, out: Path) -> dict:
    """Train one run; write its `last` policy (the artifact of `train`, exactly what `blurnav
    train` writes) and one `mean N` policy per window N. Returns {name: path}."""
    keep = max(windows, default=0)
    snaps: list[np.ndarray] = []

    def snapshot(k: int, W: np.ndarray) -> None:
        if k > episodes - keep:
            snaps.append(W)

    last = out.with_name(out.name + "_last.json")
    doc = train(cfg, scenario, episodes, seed, last, runtime="c", on_weights=snapshot)
    paths = {"last": last}
    for n in windows:
        mean = {k: v for k, v in doc.items() if k != "sha256"}
        mean["weights"] = np.mean(snaps[-n:], axis=0).tolist()
        mean["averaged_episodes"] = n
        paths[f"mean {n}"] = out.with_name(f"{out.name}_mean{n}.json")
        write_artifact(mean, paths[f"mean {n}"])
    return paths


def _job(
    width, seed, episodes, windows, eval_episodes, out: Path, sets=(), eval_seed=1, config=None
):
    # the run's own last weights (the means are taken here), whatever the config's average_last
    overrides = [f"learning.rbf_width={width}", "learning.average_last=0", *sets]
    cfg = load_config(config, overrides)
    doc = {"config": cfg.cache_raw, "seed": seed, "episodes": episodes, "windows": list(windows)}
    doc["eval"] = eval_episodes
    if eval_seed != 1:  # (keeps the names of the results cached before the option)
        doc["eval_seed"] = eval_seed
    base = out / f"{inputs_digest(doc)}_{seed}"
    result = base.with_suffix(".result.json")
    if result.is_file():
        return json.loads(result.read_text())
    hallway = load_scenario("hallway")
    rows = []
    for name, path in iterate_policies(cfg, hallway, episodes, seed, windows, base).items():
        row = {"width": width, "seed": seed, "policy": name}
        for cond, over in (("nominal", []), ("mismatch", [MISMATCH])):
            c = load_config(config, [*overrides, *over])
            s = evaluate(c, hallway, f"learned:{path}", eval_episodes, eval_seed, runtime="c")
            row[cond] = {"time_mean_s": s.time_mean_s, "success": s.success_rate}
        rows.append(row)
    write_text_atomic(result, json.dumps(rows))
    return rows


def _table(rows: list[dict], widths, names) -> list[str]:
    lines = [
        "| RBF width | policy | nominal: time per seed [s] | mean [s] | range [s] | success "
        "| 10 % mismatches: success per seed | mean | seeds >= 95 % |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for w in widths:
        for name in names:
            r = sorted(
                (x for x in rows if x["width"] == w and x["policy"] == name),
                key=lambda x: x["seed"],
            )
            t = [x["nominal"]["time_mean_s"] for x in r]
            ok = [x["nominal"]["success"] for x in r]
            mm = [x["mismatch"]["success"] for x in r]
            lines.append(
                f"| {w:g} | {name} | {', '.join(f'{x:.2f}' for x in t)} | {np.mean(t):.2f} "
                f"| {min(t):.2f}–{max(t):.2f} | {100 * np.mean(ok):.1f} % "
                f"| {', '.join(f'{100 * x:.0f}' for x in mm)} | {100 * np.mean(mm):.1f} % "
                f"| {sum(x >= 0.95 for x in mm)}/{len(mm)} |"
            )
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.iterates")
    ap.add_argument("--seeds", type=positive_int, default=12)
    ap.add_argument("--episodes", type=positive_int, default=500)
    ap.add_argument("--eval-episodes", type=positive_int, default=60)
    ap.add_argument(
        "--eval-seed",
        type=seed_int,
        default=1,
        help="first evaluation world (other worlds than the default 1..60 check a choice made "
        "on those)",
    )
    ap.add_argument("--config", default=None, help="config TOML (default configs/blurnav.toml)")
    ap.add_argument("--widths", type=float, nargs="+", default=[1.0, 0.5])
    ap.add_argument("--windows", type=positive_int, nargs="+", default=[100, 300])
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument("--out", default="results/iterates")
    add_cache_argument(ap)
    ap.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="config override for training and evaluation (repeatable)",
    )
    args = ap.parse_args(argv)
    if any(n < 1 or n > args.episodes for n in args.windows):
        ap.error(f"--windows must lie in 1..{args.episodes}, got {args.windows}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cache = Path(args.cache or default_cache(out))
    cache.mkdir(parents=True, exist_ok=True)
    jobs = [(w, s) for w in args.widths for s in range(1, args.seeds + 1)]
    it = Parallel(n_jobs=args.workers, return_as="generator")(
        delayed(_job)(
            w,
            s,
            args.episodes,
            tuple(args.windows),
            args.eval_episodes,
            cache,
            args.set,
            args.eval_seed,
            args.config,
        )
        for w, s in jobs
    )
    rows = [r for rs in tqdm(it, total=len(jobs), desc="iterates") for r in rs]
    names = ["last", *(f"mean {n}" for n in args.windows)]
    sets = f" --config {args.config}" if args.config else ""
    sets += "".join(f" --set {x}" for x in args.set)
    if args.eval_seed != 1:
        sets += f" --eval-seed {args.eval_seed}"
    head = (
        f"`python -m research.iterates --seeds {args.seeds}{sets}`: hallway, {args.episodes} "
        "learning episodes per run (C core), each policy evaluated on seeds "
        f"{args.eval_seed}..{args.eval_seed + args.eval_episodes - 1}, "
        f"nominal and with `{MISMATCH}`. `last`: the weights after the last episode (`blurnav "
        "train`); `mean N`: the mean of the weights after each of the last N episodes."
    )
    write_tables(out, "iterates", [head, "", *_table(rows, args.widths, names)], rows)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
