"""`blurnav reproduce`: the experiments of section 5 with K independently learned policies per cell.

Jobs are independent and idempotent, and cached by the hash of their inputs: a trained policy is a
file named by its cell, index and the hash of (config after the cell's overrides, scenario,
episodes, seed); an evaluation is a JSON file named by its policy (whose name carries that hash),
test cell and the hash of its own inputs. A job whose file exists (and loads) is not run again,
so an interrupted reproduction resumes where it stopped, and a changed config recomputes
exactly the jobs it touches. Jobs run over local
processes with joblib; every result depends only on its seeds, never on the number of workers.

Cells (world overrides, scenario): the learning environment `hallway` (40 /m^2, 8 m); the
densities 10 and 70 /m^2 (Table 1) and the lengths 6, 4, 2 m (Table 2), each also a learning
environment for its "matching" column. Test cells add `multi` (Fig. 7b) and `outdoor`.
"""

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.runtime_py.policies import PolicyError
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.config import load_config
from blurnav.trainer.evaluate import evaluate
from blurnav.trainer.jobs import Backend, inputs_digest, progress_bar, run_jobs
from blurnav.trainer.stats import mean_ci95, paired, welch
from blurnav.trainer.sweep import DEFAULT_THRESHOLDS

__all__ = [
    "CELLS",
    "CONSTANTS",
    "PAPER",
    "THRESHOLDS",
    "eval_file",
    "plan",
    "policy_file",
    "pooled_over_policies",
    "report",
    "reproduce",
    "write_report",
]


@dataclass(frozen=True)
class Cell:
    scenario: str
    overrides: tuple[str, ...] = ()


CELLS: dict[str, Cell] = {
    "hallway": Cell("hallway"),
    "density10": Cell("hallway", ("world.landmark_density=10",)),
    "density70": Cell("hallway", ("world.landmark_density=70",)),
    "length6": Cell("hallway_6m"),
    "length4": Cell("hallway_4m"),
    "length2": Cell("hallway_2m"),
    "multi": Cell("multi"),
    "outdoor": Cell("outdoor"),
}
LEARN_CELLS = ("hallway", "density10", "density70", "length6", "length4", "length2")

# The paper's figures (Hornung et al. 2010, sec. 5), seconds: mean (95 % CI half-width).
PAPER = {
    "best_constant": (13.56, 0.61),
    "learned": (10.04, 0.18),
    "best_dual": (12.39, 0.31),
    "table1": {
        "density10": ((11.19, 0.44), (10.78, 0.16)),
        "hallway": ((10.42, 0.24), (10.42, 0.24)),
        "density70": ((10.32, 0.25), (10.56, 0.18)),
    },
    "table2": {
        "hallway": ((10.62, 0.31), (10.62, 0.31)),
        "length6": ((8.31, 0.21), (8.28, 0.25)),
        "length4": ((6.87, 0.32), (6.16, 0.27)),
        "length2": ((4.20, 0.25), (3.27, 0.19)),
    },
}

CONSTANTS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
"""The constant velocities evaluated on hallway, multi and outdoor, m/s."""
THRESHOLDS = DEFAULT_THRESHOLDS
"""The dual-mode entropy thresholds evaluated on hallway, nats: those of `blurnav sweep`."""

EVAL_SEED = 1  # evaluation episodes use seeds 1..episodes, the same worlds for every policy


def _inputs_hash(config_path, cell: str, *extra) -> str:
    """12 hex digits of SHA-256 over everything a job's result depends on."""
    c = CELLS[cell]
    cfg = load_config(config_path, c.overrides)
    doc = {"config": cfg.cache_raw, "scenario": repr(load_scenario(c.scenario)), "extra": extra}
    return inputs_digest(doc)


def policy_file(out_dir, config_path, cell: str, k: int, episodes: int) -> Path:
    """Where `reproduce` keeps the k-th policy learned in `cell` with `episodes` episodes."""
    digest = _inputs_hash(config_path, cell, "train", episodes)
    return Path(out_dir) / "policies" / f"{cell}_{k:03d}-{digest}.json"


def eval_file(out_dir, config_path, name: str, cell: str, episodes: int) -> Path:
    """Where `reproduce` keeps the evaluation of `name` (a policy file's stem, or a baseline's
    key such as `constant1`) on the test cell `cell` over `episodes` episodes."""
    digest = _inputs_hash(config_path, cell, "eval", episodes, EVAL_SEED)
    return Path(out_dir) / "evals" / f"{name}@{cell}-{digest}.json"


def _train_seed(cell: str, k: int) -> int:
    return 1000 * (LEARN_CELLS.index(cell) + 1) + k


def _train_job(config_path, cell: str, k: int, episodes: int, out: Path, runtime="py") -> str:
    from blurnav.trainer.train import train

    if out.is_file():
        try:
            from blurnav.runtime_py.policies.learned import LearnedPolicy

            LearnedPolicy.load(out)
            return str(out)
        except PolicyError:
            out.unlink()  # a damaged file from an interrupted write: train again
    c = CELLS[cell]
    cfg = load_config(config_path, c.overrides)
    train(cfg, load_scenario(c.scenario), episodes, _train_seed(cell, k), out, runtime=runtime)
    return str(out)


def _eval_job(config_path, spec: str, cell: str, episodes: int, out: Path, runtime="py") -> dict:
    if out.is_file():
        try:
            return json.loads(out.read_text())
        except json.JSONDecodeError:
            out.unlink()
    c = CELLS[cell]
    cfg = load_config(config_path, c.overrides)
    s = evaluate(cfg, load_scenario(c.scenario), spec, episodes, EVAL_SEED, runtime=runtime)
    s = s.to_json()
    write_text_atomic(out, json.dumps(s))
    return s


def _run(jobs, workers, desc: str, bar=None):
    backend = workers if isinstance(workers, Backend) else Backend("joblib", workers)
    return run_jobs(jobs, backend, desc, bar=bar)


def pooled_over_policies(summaries: list[dict]) -> dict:
    """Cell statistics over K policies: mean of the per-policy mean times, CI over policies."""
    per_policy = [s["time_mean_s"] for s in summaries]
    m, ci = mean_ci95(per_policy)
    return {
        "time_mean_s": m,
        "time_ci95_s": ci,
        "per_policy_s": per_policy,
        "success_rate": float(np.mean([s["success_rate"] for s in summaries])),
        "stops_mean": float(np.mean([s["stops_mean"] for s in summaries])),
        "policies": len(summaries),
    }


def plan(
    config_path,
    policies: int,
    cache_dir: str | Path,
    episodes: int,
    eval_episodes: int,
    constants,
    thresholds,
    runtime: str = "py",
) -> tuple[list, list[tuple[str, str, str]], list]:
    """The jobs of a reproduction: (learning jobs, evaluations as (key, spec, test cell), their
    jobs); every job's last argument but the runtime is the file it writes in `cache_dir`."""
    out = Path(cache_dir)

    paths = {
        (c, k): policy_file(out, config_path, c, k, episodes)
        for c in LEARN_CELLS
        for k in range(policies)
    }
    train_jobs = [
        (_train_job, (config_path, c, k, episodes, p, runtime)) for (c, k), p in paths.items()
    ]

    evals: list[tuple[str, str, str]] = []  # (key, spec, test cell)
    for k in range(policies):
        base = f"learned:{paths[('hallway', k)]}"
        for cell in ("hallway", "density10", "density70", "length6", "length4", "length2"):
            evals.append((f"base_{k:03d}@{cell}", base, cell))
        evals.append((f"base_{k:03d}@multi", base, "multi"))
        evals.append((f"base_{k:03d}@outdoor", base, "outdoor"))
        for cell in LEARN_CELLS[1:]:
            evals.append((f"{cell}_{k:03d}@{cell}", f"learned:{paths[(cell, k)]}", cell))
    for cell in ("hallway", "multi", "outdoor"):
        for v in constants:
            evals.append((f"constant{v:g}@{cell}", f"constant:{v:g}", cell))
    for h in thresholds:
        evals.append((f"dual{h:g}@hallway", f"dual:{h:g}", "hallway"))

    def eval_path(key: str, spec: str, cell: str) -> Path:
        name = (
            Path(spec.split(":", 1)[1]).stem if spec.startswith("learned:") else key.split("@")[0]
        )
        return eval_file(out, config_path, name, cell, eval_episodes)

    eval_jobs = [
        (_eval_job, (config_path, spec, cell, eval_episodes, eval_path(key, spec, cell), runtime))
        for key, spec, cell in evals
    ]
    return train_jobs, evals, eval_jobs


def reproduce(
    config_path,
    policies: int,
    cache_dir: str | Path,
    workers: "int | Backend" = 1,
    train_episodes: int | None = None,
    eval_episodes: int = 100,
    constants=CONSTANTS,
    thresholds=THRESHOLDS,
    runtime: str = "py",
    progress: bool = True,
) -> dict:
    """Train K policies per learning cell, evaluate them and the baselines, return the tables.
    Policies and evaluations are cached in `cache_dir`, named by their inputs (a rerun reuses
    them). `workers`: a number of local processes, or a Backend (joblib or dask)."""
    if policies < 2:
        raise ValueError(
            f"reproduce needs at least 2 policies per cell for its t-tests, got {policies}"
        )
    for sub in ("policies", "evals"):
        (Path(cache_dir) / sub).mkdir(parents=True, exist_ok=True)
    cfg = load_config(config_path)
    episodes = train_episodes or cfg.learning.episodes
    train_jobs, evals, eval_jobs = plan(
        config_path, policies, cache_dir, episodes, eval_episodes, constants, thresholds, runtime
    )
    _refuse_other_runtime([args[4] for _, args in train_jobs], runtime)
    # one bar over both phases: the evaluations need every policy trained first
    with progress_bar(len(train_jobs) + len(eval_jobs), "reproduce", progress) as bar:
        _run(train_jobs, workers, "train", bar)
        results = _run(eval_jobs, workers, "evaluate", bar)
    by = {key: r for (key, _, _), r in zip(evals, results, strict=True)}
    res = _tables(by, policies, constants, thresholds)
    res["train_episodes"], res["eval_episodes"] = episodes, eval_episodes
    return res


def _refuse_other_runtime(paths, runtime: str) -> None:
    """The cache of policies is keyed by the config, the cell and the episodes, not by the
    onboard runtime: learning on the C core matches the Python runtime to about 1e-9 per weight
    (tests/test_c_runtime.py), and over 500 episodes such differences can change an episode.
    A run on one runtime must not pick up policies learned on the other, which would give tables
    that neither runtime reproduces from nothing. (Evaluations are shared: their episode times
    are equal on both.)"""
    for p in paths:
        if not p.is_file():
            continue
        try:
            was = json.loads(p.read_text()).get("runtime")
        except (json.JSONDecodeError, AttributeError):
            continue  # damaged: _train_job learns it again
        if was is not None and was != runtime:
            raise ValueError(
                f"{p}: learned on the {was!r} runtime, and this run asks for {runtime!r}; "
                f"use --runtime {was}, or another --out"
            )


def _vs(a, b) -> dict:
    """One policy against a baseline on the same worlds (episode i, seed 1 + i, for both):
    the paired t-test, with the Wilcoxon signed-rank p beside it."""
    return {"test": "paired", **vars(paired(a, b))}


def _best(by: dict, keys: list[str]) -> dict:
    k = min(keys, key=lambda k: by[k]["time_mean_s"])
    return {"policy": by[k]["policy"], **{f: by[k][f] for f in ("time_mean_s", "time_ci95_s")}}


def _tables(by: dict, K: int, constants, thresholds) -> dict:
    def learned(prefix: str, cell: str) -> list[dict]:
        return [by[f"{prefix}_{k:03d}@{cell}"] for k in range(K)]

    res: dict = {"policies": K}
    base = pooled_over_policies(learned("base", "hallway"))
    bc = _best(by, [f"constant{v:g}@hallway" for v in constants])
    bd = _best(by, [f"dual{h:g}@hallway" for h in thresholds])
    bc_times = by[f"{bc['policy'].replace(':', '')}@hallway"]["times_s"]
    bd_times = by[f"{bd['policy'].replace(':', '')}@hallway"]["times_s"]
    res["fig7"] = {
        "learned": base,
        "best_constant": bc,
        "best_dual": bd,
        # each learned policy's episodes against the baseline's on the same worlds: paired
        "vs_constant": [_vs(s["times_s"], bc_times) for s in learned("base", "hallway")],
        "vs_dual": [_vs(s["times_s"], bd_times) for s in learned("base", "hallway")],
    }
    for cell in ("multi", "outdoor"):
        b = _best(by, [f"constant{v:g}@{cell}" for v in constants])
        times = by[f"{b['policy'].replace(':', '')}@{cell}"]["times_s"]
        res[cell] = {
            "learned": pooled_over_policies(learned("base", cell)),
            "best_constant": b,
            "vs_constant": [_vs(s["times_s"], times) for s in learned("base", cell)],
        }
    for table, cells in (
        ("table1", ("density10", "hallway", "density70")),
        ("table2", ("hallway", "length6", "length4", "length2")),
    ):
        rows = {}
        for cell in cells:
            a = learned("base", cell)
            b = a if cell == "hallway" else learned(cell, cell)
            pa, pb = pooled_over_policies(a), pooled_over_policies(b)
            # two sets of independently learned policies: not paired, Welch over their means
            sig = None if cell == "hallway" else vars(welch(pa["per_policy_s"], pb["per_policy_s"]))
            rows[cell] = {"learned_at_8m_40": pa, "learned_at_test": pb, "welch": sig}
        res[table] = rows
    return res


def _fmt(m: float, ci: float) -> str:
    return f"{m:.2f} ± {ci:.2f}"


def _test(ws: list[dict]) -> str:
    """Which test the per-policy comparisons used (a table without a 'test' field: Welch's)."""
    return "paired t-test" if ws and ws[0].get("test") == "paired" else "Welch"


def _sig(ws: list[dict]) -> str:
    n = sum(w["significant"] and w["ratio"] < 1 for w in ws)
    worse = sum(w["significant"] and w["ratio"] > 1 for w in ws)
    return f"{n}/{len(ws)} significantly faster, {worse}/{len(ws)} significantly slower"


def report(res: dict, command: str) -> str:
    """Markdown tables of our numbers beside the paper's."""
    K = res["policies"]
    f7 = res["fig7"]
    L, C, D = f7["learned"], f7["best_constant"], f7["best_dual"]
    P = PAPER
    lines = [
        f"Produced by `{command}`: {K} independently learned policies per cell, "
        f"{res['train_episodes']} learning episodes each, every policy evaluated greedily on the "
        f"same {res['eval_episodes']} worlds (seeds 1..{res['eval_episodes']}).",
        "A learned cell's figure is the mean over its K policies of their mean time to goal, with",
        "the 95 % CI over policies. Failed episodes count at the scenario timeout.",
        "",
        "### Fig. 7a/7c: hallway, learned against the baselines",
        "",
        "| policy | ours [s] | paper [s] |",
        "|---|---|---|",
        f"| learned (mean of {K}) | {_fmt(L['time_mean_s'], L['time_ci95_s'])} "
        f"| {_fmt(*P['learned'])} |",
        f"| best constant ({C['policy']}) | {_fmt(C['time_mean_s'], C['time_ci95_s'])} "
        f"| {_fmt(*P['best_constant'])} (1.0 m/s) |",
        f"| best dual-mode ({D['policy']}) | {_fmt(D['time_mean_s'], D['time_ci95_s'])} "
        f"| {_fmt(*P['best_dual'])} (h = -2) |",
        "",
        f"Ratios: learned / best constant = {L['time_mean_s'] / C['time_mean_s']:.3f} "
        f"(paper {P['learned'][0] / P['best_constant'][0]:.2f}); learned / best dual-mode = "
        f"{L['time_mean_s'] / D['time_mean_s']:.3f} "
        f"(paper {P['learned'][0] / P['best_dual'][0]:.2f}). "
        f"Per policy, {_test(f7['vs_constant'])} at 95 % over the same {res['eval_episodes']} "
        "worlds: against the best "
        f"constant {_sig(f7['vs_constant'])}; against the best dual-mode {_sig(f7['vs_dual'])}. "
        f"Per-policy means: {', '.join(f'{t:.2f}' for t in L['per_policy_s'])} s.",
    ]
    for cell, title in (
        ("multi", "Fig. 7b: `multi`, four waypoints, 17 m"),
        ("outdoor", "Outdoor"),
    ):
        r = res[cell]
        lines += [
            "",
            f"### {title} (policies learned on `hallway`)",
            "",
            f"Learned: {_fmt(r['learned']['time_mean_s'], r['learned']['time_ci95_s'])} s, "
            f"success {r['learned']['success_rate']:.0%}; best constant "
            f"{r['best_constant']['policy']}: "
            f"{_fmt(r['best_constant']['time_mean_s'], r['best_constant']['time_ci95_s'])} s. "
            f"Per policy against that constant ({_test(r['vs_constant'])}): "
            f"{_sig(r['vs_constant'])}.",
        ]
    for table, title, cells, label in (
        ("table1", "Table 1: landmark density", ("density10", "hallway", "density70"), "density"),
        ("table2", "Table 2: path length", ("hallway", "length6", "length4", "length2"), "length"),
    ):
        lines += [
            "",
            f"### {title}",
            "",
            f"| test {label} | learned at 40 /m², 8 m: ours | matching: ours | Welch (ours) "
            "| paper: learned at 40, 8 m | paper: matching |",
            "|---|---|---|---|---|---|",
        ]
        for cell in cells:
            row = res[table][cell]
            a, b, w = row["learned_at_8m_40"], row["learned_at_test"], row["welch"]
            pa, pb = P[table][cell]
            name = {"hallway": "40 /m², 8 m", "density10": "10 /m²", "density70": "70 /m²"}.get(
                cell, cell.replace("length", "") + " m"
            )
            sig = "—" if w is None else ("significant" if w["significant"] else "not significant")
            if w is not None:
                sig += f" (p = {w['p']:.2g})"
            ours = f"| {name} | {_fmt(a['time_mean_s'], a['time_ci95_s'])} "
            ours += f"| {_fmt(b['time_mean_s'], b['time_ci95_s'])} | {sig} "
            lines.append(ours + f"| {_fmt(*pa)} | {_fmt(*pb)} |")
    return "\n".join(lines) + "\n"


def write_report(res: dict, out_dir: str | Path, command: str) -> list[Path]:
    from blurnav.trainer.plots import plot_bars

    out = Path(out_dir)
    write_text_atomic(out / "reproduce.json", json.dumps(res, indent=1) + "\n")
    md = report(res, command)
    write_text_atomic(out / "reproduce.md", md)
    f7 = res["fig7"]
    labels = ["learned", f7["best_constant"]["policy"], f7["best_dual"]["policy"]]
    entries = [f7["learned"], f7["best_constant"], f7["best_dual"]]
    plot_bars(
        labels,
        [e["time_mean_s"] for e in entries],
        [e["time_ci95_s"] for e in entries],
        out / "fig7.png",
        f"hallway: learned (mean of {res['policies']} policies) vs best baselines",
        "policy",
    )
    return [out / "reproduce.json", out / "reproduce.md", out / "fig7.png"]
