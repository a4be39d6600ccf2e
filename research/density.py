"""`make density`: does the learned policies' standing against the dual-mode controller depend
on the landmark density?

The learner does not beat the best dual-mode controller on the 40 /m² hallway (the paper: 0.81 x;
README, "What is met"). Table 1 tests the learned policies at 10 and 70 /m² too, but only against
each other. This probe sweeps the constant and dual-mode baselines at each of
Table 1's densities (`make sweep`'s sweep on the same worlds, seeds 1..episodes, with the cell's
`world.landmark_density`, on the C core) and sets beside them the K policies of `make reproduce-
shipped`: the hallway policies (learned at 40 /m²) and, at 10 and 70 /m², those learned at the test
density, each from the reproduction's own evaluation file (the same worlds). Per policy, Welch's
t-test of its episodes against the best dual-mode's, as in the reproduction's Fig. 7c row.

Reads `<reproduction>/policies` and `<reproduction>/evals` (run `make reproduce-shipped` first);
writes `<out>/density.md` (and .json) and each density's sweep table as `<out>/sweep_<cell>.md`;
the sweeps' JSON, CSV and plots go to `--cache` (build/cache/density).
"""

import argparse
import json
from pathlib import Path

from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import positive_int, workers_int
from blurnav.trainer.config import load_config
from blurnav.trainer.report import add_cache_argument, default_cache, write_tables
from blurnav.trainer.reproduce import CELLS, EVAL_SEED, eval_file, policy_file, pooled_over_policies
from blurnav.trainer.stats import welch
from blurnav.trainer.sweep import DEFAULT_CONSTANTS, DEFAULT_THRESHOLDS, run_sweep, write_sweep

__all__ = ["DENSITY_CELLS", "main"]

DENSITY_CELLS = ("density10", "hallway", "density70")
"""Table 1's cells: 10, 40 and 70 landmarks per m² on the 8 m hallway."""


def _evaluations(args, learned_in: str, tested: str, train_episodes: int) -> list[dict]:
    """The reproduction's evaluation of each of its first K policies of `learned_in` on
    `tested`."""
    out = []
    for k in range(args.policies):
        stem = policy_file(args.reproduction, args.config, learned_in, k, train_episodes).stem
        ev = eval_file(args.reproduction, args.config, stem, tested, args.episodes)
        if not ev.is_file():
            raise SystemExit(
                f"{ev}: no such evaluation; run `make reproduce-shipped` (K >= {args.policies})"
            )
        out.append(json.loads(ev.read_text()))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.density")
    ap.add_argument("--config", default=None, help="the reproduction's config (shipped)")
    ap.add_argument("--reproduction", default="build/cache/reproduce_shipped")
    ap.add_argument("--policies", type=positive_int, default=50, help="its first K per cell")
    ap.add_argument("--episodes", type=positive_int, default=100, help="its evaluation episodes")
    ap.add_argument("--train-episodes", type=positive_int, default=None, help="the config's")
    ap.add_argument("--constants", type=float, nargs="+", default=list(DEFAULT_CONSTANTS))
    ap.add_argument("--thresholds", type=float, nargs="+", default=list(DEFAULT_THRESHOLDS))
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument("--out", default="results/density")
    add_cache_argument(ap, "the full sweeps")
    args = ap.parse_args(argv)
    if args.policies < 2:
        ap.error("--policies must be at least 2 (the CI over policies)")
    train_episodes = args.train_episodes or load_config(args.config).learning.episodes
    kinds = {}
    for cell in DENSITY_CELLS:  # every file first: a missing one fails before the sweeps
        kinds[cell] = {"learned at 40 /m²": _evaluations(args, "hallway", cell, train_episodes)}
        if cell != "hallway":
            kinds[cell]["learned at the test density"] = _evaluations(
                args, cell, cell, train_episodes
            )
    lines = [
        f"`python -m research.density{f' --config {args.config}' if args.config else ''} "
        f"--policies {args.policies} --episodes {args.episodes}`: at each landmark density of "
        f"Table 1, the sweep's best constant and best dual-mode (seeds {EVAL_SEED}.."
        f"{EVAL_SEED + args.episodes - 1}, C core; sweeps in `sweep_<cell>.md`) and the first "
        f"{args.policies} policies per cell of `{args.reproduction}` on the same worlds (their "
        "evaluation files). Learned: mean and 95 % CI over the policies' mean times. Per policy: "
        "Welch's t-test of its episodes against the best dual-mode's, at 95 %.",
        "",
        "| density | best constant [s] | best dual-mode [s] | policies | learned [s] | "
        "/ best constant | / best dual-mode | per policy against the best dual-mode: "
        "faster, slower |",
        "|---|---|---|---|---|---|---|---|",
    ]
    doc = {}
    for cell in DENSITY_CELLS:
        c = CELLS[cell]
        cfg = load_config(args.config, c.overrides)
        scenario = load_scenario(c.scenario)
        sweep = run_sweep(
            cfg,
            scenario,
            args.episodes,
            EVAL_SEED,
            tuple(args.constants),
            tuple(args.thresholds),
            workers=args.workers,
            progress=True,
            runtime="c",
        )
        full = Path(args.cache or default_cache(args.out)) / f"sweep_{cell}"
        write_sweep(sweep, full)
        write_text_atomic(Path(args.out) / f"sweep_{cell}.md", (full / "sweep.md").read_text())
        bc, bd = sweep["best_constant"], sweep["best_dual"]
        doc[cell] = {"density": cfg.world.landmark_density, "best_constant": bc.to_json()}
        doc[cell]["best_dual"] = bd.to_json()
        for kind, evals in kinds[cell].items():
            pooled = pooled_over_policies(evals)
            ws = [welch(e["times_s"], bd.times_s) for e in evals]
            faster = sum(w.significant and w.ratio < 1 for w in ws)
            slower = sum(w.significant and w.ratio > 1 for w in ws)
            to_c = pooled["time_mean_s"] / bc.time_mean_s
            to_d = pooled["time_mean_s"] / bd.time_mean_s
            doc[cell][kind] = {
                **pooled,
                "to_best_constant": to_c,
                "to_best_dual": to_d,
                "faster_than_dual": faster,
                "slower_than_dual": slower,
            }
            lines.append(
                f"| {cfg.world.landmark_density:g} /m², {kind} | {bc.policy}: "
                f"{bc.time_mean_s:.2f} ± {bc.time_ci95_s:.2f} | {bd.policy}: "
                f"{bd.time_mean_s:.2f} ± {bd.time_ci95_s:.2f} | {len(evals)} | "
                f"{pooled['time_mean_s']:.2f} ± {pooled['time_ci95_s']:.2f} | {to_c:.3f} | "
                f"{to_d:.3f} | {faster}/{len(evals)}, {slower}/{len(evals)} |"
            )
    write_tables(args.out, "density", lines, doc)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
