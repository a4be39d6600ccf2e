"""The constant-velocity sweep (Fig. 7a) and the dual-mode threshold sweep (Fig. 7c)."""

import csv
import io
import json
from pathlib import Path

from blurnav.protocol.inputs import load_json
from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.runtime_py.policies import parse_policy
from blurnav.sim.scenario import Scenario
from blurnav.trainer.config import Config
from blurnav.trainer.evaluate import EvalSummary, evaluate
from blurnav.trainer.jobs import Backend, run_jobs
from blurnav.trainer.plots import plot_bars
from blurnav.trainer.stats import paired

__all__ = [
    "DEFAULT_CONSTANTS",
    "DEFAULT_THRESHOLDS",
    "THRESHOLD_STEP",
    "read_sweep",
    "threshold_grid",
    "run_sweep",
    "write_sweep",
]

DEFAULT_CONSTANTS = tuple(round(0.1 * k, 1) for k in range(1, 11))
THRESHOLD_STEP = 0.2
"""nats between the swept dual-mode thresholds. The time is not smooth in the threshold: on the
hallway at the shipped 0.2 s decisions, dual:-6 takes 11.68 s, dual:-5.4 10.61 s and dual:-5
12.27 s, so a sweep over whole nats misses the best rule by 10 %; a sweep every 0.1 nats finds
the same best threshold as this one (`make sweep-fine`, docs/choices.md)."""
# Our entropy scale (nats) sits lower than the paper's, since our range noise is 1 cm: the
# thresholds span the h seen in our runs (about -16 at rest to -2.5 after blind driving at
# 1 m/s, `python -m tools.consistency`); from -5 up the robot starts to get lost and stop.


def threshold_grid(low: float, high: float, step: float = THRESHOLD_STEP) -> tuple[float, ...]:
    """Dual-mode thresholds from `low` to `high` (both included) every `step` nats, each rounded
    to one decimal so that its spec names it exactly (`dual:-5.4`, not `dual:-5.3999…`)."""
    n = round((high - low) / step)
    return tuple(round(low + step * i, 1) for i in range(n + 1))


DEFAULT_THRESHOLDS = threshold_grid(-14.0, -4.0)


def run_sweep(
    cfg: Config,
    scenario: Scenario,
    episodes: int,
    seed: int,
    constants=DEFAULT_CONSTANTS,
    thresholds=DEFAULT_THRESHOLDS,
    workers: int = 1,
    progress: bool = False,
    backend: Backend | None = None,
    runtime: str = "py",
) -> dict:
    """Evaluate every constant and every dual-mode threshold on the same seeds. Locally the
    episodes of each policy spread over `workers` processes; with a dask `backend` each policy
    is one job on the cluster. The numbers are the same either way, and on either onboard
    `runtime`."""
    specs = [f"constant:{v:g}" for v in constants] + [f"dual:{h:g}" for h in thresholds]
    for spec in specs:  # refuse a bad one before running any
        parse_policy(spec, cfg.policy)
    if backend is not None and backend.kind == "dask":
        jobs = [(evaluate, (cfg, scenario, s, episodes, seed, 1, False, runtime)) for s in specs]
        rows: list[EvalSummary] = run_jobs(jobs, backend, "sweep", progress)
    else:
        rows = [
            evaluate(cfg, scenario, s, episodes, seed, workers, progress, runtime) for s in specs
        ]
    const = [r for r in rows if r.policy.startswith("constant:")]
    dual = [r for r in rows if r.policy.startswith("dual:")]
    out: dict = {"scenario": scenario.name, "episodes": episodes, "seed": seed, "rows": rows}
    if const:
        out["best_constant"] = min(const, key=lambda r: r.time_mean_s)
    if dual:
        out["best_dual"] = min(dual, key=lambda r: r.time_mean_s)
    if const and dual:
        # every policy meets the same worlds (episode i, seed S + i): a paired test
        out["dual_vs_constant"] = paired(out["best_dual"].times_s, out["best_constant"].times_s)
    return out


def read_sweep(ap, path) -> dict:
    """The sweep.json at `path` for a probe whose argparse parser is `ap`: a missing file is
    the parser's error (exit 2) naming the command that writes it."""
    path = Path(path)
    if not path.is_file():
        ap.error(f"{path}: no sweep; run `make sweep` first")
    return load_json(path, "sweep")


def write_sweep(result: dict, out_dir: str | Path) -> list[Path]:
    """Write sweep.csv, sweep.md, sweep.json and the two bar charts into out_dir."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[EvalSummary] = result["rows"]
    cols = ["policy", "episodes", "success_rate", "time_mean_s", "time_ci95_s", "stops_mean"]
    cols += ["timeouts", "lost"]
    buf = io.StringIO(newline="")
    w = csv.writer(buf)
    w.writerow(cols)
    for r in rows:
        w.writerow([getattr(r, c) for c in cols])
    write_text_atomic(out / "sweep.csv", buf.getvalue())
    lines = [
        f"# Sweep on `{result['scenario']}`: {result['episodes']} episodes per policy, seeds "
        f"{result['seed']}..{result['seed'] + result['episodes'] - 1}",
        "",
        "| policy | success | time to goal [s] | 95 % CI [s] | stops / episode |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.policy} | {r.success_rate:.0%} | {r.time_mean_s:.2f} | ± {r.time_ci95_s:.2f} "
            f"| {r.stops_mean:.2f} |"
        )
    if "dual_vs_constant" in result:
        bc, bd, wr = result["best_constant"], result["best_dual"], result["dual_vs_constant"]
        lines += [
            "",
            f"Best constant: {bc.policy}, {bc.time_mean_s:.2f} ± {bc.time_ci95_s:.2f} s. "
            f"Best dual-mode: {bd.policy}, {bd.time_mean_s:.2f} ± {bd.time_ci95_s:.2f} s. "
            f"Ratio {wr.ratio:.3f}; over the same worlds, mean difference "
            f"{wr.mean_diff:+.3f} ± {wr.ci95_diff:.3f} s, paired t = {wr.t:.2f}, p = {wr.p:.2g} "
            f"({'significant' if wr.significant else 'not significant'} at 95 %), "
            f"Wilcoxon signed-rank p = {wr.p_wilcoxon:.2g}.",
        ]
    write_text_atomic(out / "sweep.md", "\n".join(lines) + "\n")
    doc = {k: (v.to_json() if isinstance(v, EvalSummary) else v) for k, v in result.items()}
    doc["rows"] = [r.to_json() for r in rows]
    if "dual_vs_constant" in result:
        doc["dual_vs_constant"] = vars(result["dual_vs_constant"])
    write_text_atomic(out / "sweep.json", json.dumps(doc, indent=1) + "\n")
    written = [out / "sweep.csv", out / "sweep.md", out / "sweep.json"]
    for kind, fname, xlabel in (
        ("constant:", "constant.png", "constant target velocity [m/s] (Fig. 7a)"),
        ("dual:", "dual.png", "dual-mode entropy threshold h_thres (Fig. 7c)"),
    ):
        sel = [r for r in rows if r.policy.startswith(kind)]
        if sel:
            plot_bars(
                [r.policy.split(":")[1] for r in sel],
                [r.time_mean_s for r in sel],
                [r.time_ci95_s for r in sel],
                out / fname,
                f"{result['scenario']}: {result['episodes']} episodes each",
                xlabel,
            )
            written.append(out / fname)
    return written
