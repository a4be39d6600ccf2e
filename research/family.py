"""`make family`: one policy for a family of worlds, against the hallway-only policy and the
baselines swept per family.

The shipped policy is learned in one 2 m hallway; its state (d, phi, h) carries nothing of how
much room there is. This probe learns K policies over the generated families (`--families`,
configs/families/; learning episode k in a world of family k mod their number, drawn from the
episode's seed) and K on the hallway alone (the shipped main job's setting, training seeds 1..K),
both with the shipped config, or the family policies with `--family-set` changes to [learning]
(e.g. learning.goal_distance="path"; the hallway-only policies and the baselines keep the
config). With `--ensemble M` each policy of either kind is the mean of M learned policies'
weights (trainer.train.average_policies), so one run's noise weighs 1/M. It evaluates them
greedily, with the constants and the dual-mode thresholds swept per
family (THRESHOLDS: `make sweep`'s, and on up to -2 nats, since on open worlds the best threshold
lies at the sweep's top, -4):
- on `--worlds` held-out worlds per family (world seeds 1..N, one episode each with that seed;
  no learning episode's world seed is among them, checked), and as many of each
  `--eval-families` family, one the policies never learned over;
- on every shipped scenario (seeds 1..`--episodes`);
- from `--first-world` on instead of 1, to check a choice made on the first worlds on others.

Per family and scenario: family policies / best constant and / best dual-mode, and family /
hallway-only policies, each by the paired t-test over the worlds (the K policies' mean per
world) with the Wilcoxon test beside it; success rates. The best baselines are picked on the
worlds they are compared on, which favours them. Beside them, one rule for every world set (the
dual-mode threshold least slower than each set's best where it is slowest, `one_rule`): how much
one threshold loses against one tuned per set, and both kinds of policy against it. Jobs are
cached under `<cache>/runs`, named by their inputs. Writes `<out>/family.md` (and with `--json`
its numbers, family.json).
"""

import argparse
import json
import time
from pathlib import Path

import numpy as np

from blurnav.runtime_py.features import Features
from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.runtime_py.policies import parse_policy
from blurnav.runtime_py.policies.learned import LearnedPolicy
from blurnav.sim.generator import generate, load_family
from blurnav.sim.scenario import SCENARIO_DIR, ScenarioError, load_scenario
from blurnav.trainer.argtypes import positive_int, workers_int
from blurnav.trainer.config import ConfigError, load_config
from blurnav.trainer.jobs import Backend, inputs_digest, run_jobs
from blurnav.trainer.loop import run_episode
from blurnav.trainer.report import add_cache_argument, default_cache, write_tables
from blurnav.trainer.stats import mean_ci95, paired
from blurnav.trainer.sweep import DEFAULT_CONSTANTS, DEFAULT_THRESHOLDS, threshold_grid
from blurnav.trainer.train import average_policies, episode_seed, train

__all__ = ["HALLWAY_LOSS", "main", "one_rule", "shipped_scenarios"]

HALLWAY_LOSS = 0.02
"""The family policies may lose at most this much against the hallway-only ones on the hallway."""
SLOW_D = (1.0, 2.0, 4.0, 7.0)
"""Goal distances (m) at which the table of slow-down entropies reads the policies."""
SLOW_H_STEP = 0.1
"""The entropy grid (nats) the slow-down entropy is read on, over the learner's h range."""

THRESHOLDS = threshold_grid(DEFAULT_THRESHOLDS[0], -2.0)
"""The dual-mode thresholds swept per family and scenario: `make sweep`'s, up to -2 nats."""


def shipped_scenarios() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def _episodes(where: tuple[str, str], n: int, first: int = 1):
    """(scenario, seed) of each evaluation episode: a family's held-out worlds first..first+n-1,
    one episode each, or a shipped scenario's seeds first..first+n-1."""
    kind, name = where
    seeds = range(first, first + n)
    if kind == "family":
        f = load_family(name)
        return [(generate(f, w), w) for w in seeds]
    s = load_scenario(name)
    return [(s, k) for k in seeds]


def _evaluate(config, spec: str, where, n: int, path: Path, first: int = 1) -> dict:
    if path.is_file():
        return json.loads(path.read_text())
    cfg = load_config(*config)
    policy = parse_policy(spec, cfg.policy)
    times, success = [], []
    for scenario, seed in _episodes(where, n, first):
        r = run_episode(cfg, scenario, policy, seed, runtime="c")
        times.append(r.time_s if r.success else scenario.timeout_s)
        success.append(bool(r.success))
    out = {"policy": spec, "where": list(where), "times_s": times, "success": success}
    write_text_atomic(path, json.dumps(out))
    return out


def _train(config, families: tuple[str, ...], seed: int, episodes: int, path: Path) -> str:
    if not path.is_file():
        cfg = load_config(*config)
        world = tuple(load_family(f) for f in families) if families else load_scenario("hallway")
        train(cfg, world, episodes, seed, path, runtime="c")
    return str(path)


def _ensembles(runs: Path, label: str, members: list[str], m: int) -> list[str]:
    """The policies of one kind: each learned run (m = 1), or the mean of each m runs in seed
    order (runs k*m..k*m+m-1), cached under `runs`."""
    if m == 1:
        return members
    out = []
    for k in range(len(members) // m):
        group = members[k * m : (k + 1) * m]
        digest = inputs_digest({"averaged": [Path(p).name for p in group]})
        path = runs / f"policy-{label}-mean{m}-{k + 1}-{digest}.json"
        if not path.is_file():
            average_policies(group, path)
        out.append(str(path))
    return out


def _test(a, b) -> dict:
    p = paired(a, b)
    return {"ratio": p.ratio, "p": p.p, "p_wilcoxon": p.p_wilcoxon, "significant": p.significant}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m research.family")
    ap.add_argument("--config", default=None, help="the config (default configs/blurnav.toml)")
    ap.add_argument(
        "--family-set",
        action="append",
        default=[],
        metavar="learning.KEY=VALUE",
        help="override a [learning] value for the family policies only (repeatable); the "
        "hallway-only policies and the baselines keep the config",
    )
    ap.add_argument("--families", nargs="+", default=["office", "narrow", "yard"])
    ap.add_argument(
        "--eval-families",
        nargs="*",
        default=[],
        help="families evaluated on (held-out worlds) but not learned over",
    )
    ap.add_argument("--policies", type=positive_int, default=8, help="K per kind of policy")
    ap.add_argument("--worlds", type=positive_int, default=40, help="held-out worlds per family")
    ap.add_argument("--episodes", type=positive_int, default=50, help="per shipped scenario")
    ap.add_argument(
        "--first-world",
        type=positive_int,
        default=1,
        metavar="N",
        help="the first held-out world and scenario seed (default 1): N > 1 evaluates the same "
        "policies on worlds and seeds none of the tables' choices were made on",
    )
    ap.add_argument("--scenarios", nargs="*", default=None, help="default: every shipped one")
    ap.add_argument("--train-episodes", type=positive_int, default=None, help="the config's")
    ap.add_argument(
        "--ensemble",
        type=positive_int,
        default=1,
        metavar="M",
        help="each policy of either kind the mean of M learned policies' weights, training "
        "seeds (k-1)*M+1..k*M (trainer.train.average_policies); 1: one learned policy each",
    )
    ap.add_argument("--constants", type=float, nargs="+", default=list(DEFAULT_CONSTANTS))
    ap.add_argument("--thresholds", type=float, nargs="+", default=list(THRESHOLDS))
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument("--out", default="results/family")
    ap.add_argument("--json", action="store_true", help="also write the numbers, family.json")
    add_cache_argument(ap)
    args = ap.parse_args(argv)
    if args.policies < 2 or args.worlds < 2 or args.episodes < 2:
        ap.error("--policies, --worlds and --episodes must be at least 2 (the tests)")
    scenarios = shipped_scenarios() if args.scenarios is None else args.scenarios
    if "hallway" not in scenarios:
        ap.error("--scenarios must include hallway (the hallway-only policies' own world)")
    try:  # every family and scenario loads, and its first world draws, before any run
        both = [f for f in args.eval_families if f in args.families]
        if both:
            ap.error(f"--eval-families: {both[0]!r} is learned over (--families) already")
        fams = {f: load_family(f) for f in args.families + args.eval_families}
        for f in fams.values():
            generate(f, 1)
        for s in scenarios:
            load_scenario(s)
    except ScenarioError as e:
        ap.error(str(e))
    for o in args.family_set:
        if not o.strip().startswith("learning."):
            ap.error(f"--family-set changes the learner only (learning.KEY=VALUE), got {o!r}")
        if o.strip().startswith("learning.episodes"):
            ap.error("--family-set: the learning episodes are --train-episodes (both kinds)")
    try:
        cfg = load_config(args.config)
        fam_cfg = load_config(args.config, args.family_set)
    except ConfigError as e:
        ap.error(str(e))
    configs = {"family": (args.config, tuple(args.family_set)), "hallway-only": (args.config, ())}
    cfgs = {"family": fam_cfg, "hallway-only": cfg}
    train_episodes = args.train_episodes or cfg.learning.episodes
    seeds = range(1, args.policies * args.ensemble + 1)  # every learning run's seed
    held_out = set(range(args.first_world, args.first_world + args.worlds))
    clash = [(s, k) for s in seeds for k in range(train_episodes) if episode_seed(s, k) in held_out]
    if clash:  # never true for 32-bit hashed seeds in practice; refuse rather than leak
        ap.error(f"a learning episode's world seed is a held-out world: {clash[0]}")
    runs = Path(args.cache or default_cache(args.out)) / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()

    def policy_path(kind: str, families: tuple[str, ...], seed: int) -> Path:
        world = [json.loads(json.dumps(vars(fams[f]))) for f in families] or "hallway"
        doc = {
            "config": cfgs[kind].cache_raw,
            "world": world,
            "seed": seed,
            "episodes": train_episodes,
        }
        label = "+".join(families) or "hallway"
        return runs / f"policy-{label}-{seed}-{inputs_digest(doc)}.json"

    kinds = {"family": tuple(args.families), "hallway-only": ()}
    calls = [
        (_train, (configs[k], fs, s, train_episodes, policy_path(k, fs, s)))
        for k, fs in kinds.items()
        for s in seeds
    ]
    places = [("family", f) for f in args.families + args.eval_families]
    places += [("scenario", s) for s in scenarios]

    def n_of(where) -> int:
        return args.worlds if where[0] == "family" else args.episodes

    def eval_call(spec: str, where, key: str, kind: str = "hallway-only"):
        """A policy evaluated under its kind's config (the baselines: the config's)."""
        c = cfgs[kind]
        doc = {"config": c.cache_raw, "spec": key, "where": list(where), "n": n_of(where)}
        if args.first_world != 1:  # absent from the first worlds' keys, as before the option
            doc["first"] = args.first_world
        if where[0] == "family":
            doc["family"] = vars(fams[where[1]])
        path = runs / f"eval-{inputs_digest(json.loads(json.dumps(doc)))}.json"
        return _evaluate, (configs[kind], spec, where, n_of(where), path, args.first_world)

    specs = [f"constant:{v:g}" for v in args.constants] + [f"dual:{t:g}" for t in args.thresholds]
    base_calls = [eval_call(s, w, s) for w in places for s in specs]
    flat = run_jobs(
        calls + base_calls, Backend("joblib", args.workers), "family, learning and baselines"
    )
    n = len(seeds)
    runs_of = {name: flat[i * n : (i + 1) * n] for i, name in enumerate(kinds)}
    paths = {
        name: _ensembles(runs, "+".join(fs) or "hallway", runs_of[name], args.ensemble)
        for name, fs in kinds.items()
    }
    baselines = flat[len(calls) :]
    calls = [
        eval_call(f"learned:{p}", w, Path(p).name, name)
        for name in kinds
        for p in paths[name]
        for w in places
    ]
    flat = run_jobs(calls, Backend("joblib", args.workers), "family, evaluations")
    learned, i = {}, 0
    for name in kinds:
        for _ in paths[name]:
            for w in places:
                learned.setdefault((name, w), []).append(flat[i])
                i += 1
    wall = time.monotonic() - t0
    one = one_rule(baselines, places)
    rows = []
    for w in places:
        base = [r for r in baselines if tuple(r["where"]) == w]
        const = min(
            (r for r in base if r["policy"].startswith("constant:")),
            key=lambda r: np.mean(r["times_s"]),
        )
        dual = min(
            (r for r in base if r["policy"].startswith("dual:")),
            key=lambda r: np.mean(r["times_s"]),
        )
        fam = learned["family", w]
        hall = learned["hallway-only", w]
        per_world = {
            k: np.mean([r["times_s"] for r in v], axis=0).tolist()
            for k, v in (("family", fam), ("hallway-only", hall))
        }
        rule = next(r for r in base if r["policy"] == one)
        summary = {}
        for k, v in (("family", fam), ("hallway-only", hall)):
            per_policy = [float(np.mean(r["times_s"])) for r in v]
            m, ci = mean_ci95(per_policy)
            summary[k] = {
                "time_mean_s": m,
                "time_ci95_s": ci,
                "per_policy_s": per_policy,
                "success_rate": float(np.mean([r["success"] for r in v])),
                "vs_dual": _test(per_world[k], dual["times_s"]),
                "vs_constant": _test(per_world[k], const["times_s"]),
                "vs_one_rule": _test(per_world[k], rule["times_s"]),
            }
        rows.append(
            {
                "where": list(w),
                "episodes": n_of(w),
                "best_constant": _base(const),
                "best_dual": _base(dual),
                "one_rule": {
                    **_base(rule),
                    "vs_best_dual": _test(rule["times_s"], dual["times_s"]),
                },
                **summary,
                "family_vs_hallway_only": _test(per_world["family"], per_world["hallway-only"]),
            }
        )
    slow = _slowdowns(paths, {k: c.learning.h_range for k, c in cfgs.items()})
    doc = {
        "families": args.families,
        "eval_families": args.eval_families,
        "hallway_loss": HALLWAY_LOSS,
        "rows": rows,
        "slowdown": slow,
    }
    lines = _lines(args, rows, train_episodes, wall, slow)
    write_tables(args.out, "family", lines, doc if args.json else None)
    return 0


def slowdown_entropy(policy, d: float, h_range: tuple[float, float]) -> float | None:
    """The entropy from which on `policy`, heading straight for a goal d m away, drives below
    its fastest action up to the top of h_range (the start of its last slow run on a
    SLOW_H_STEP grid); None if it drives at the fastest action at the top."""
    n = int(round((h_range[1] - h_range[0]) / SLOW_H_STEP))
    hs = h_range[0] + SLOW_H_STEP * np.arange(n + 1)
    fastest = max(policy.actions)
    slow = [policy(Features(d, 0.0, float(h))) < fastest for h in hs]
    if not slow[-1]:
        return None
    i = len(slow) - 1
    while i > 0 and slow[i - 1]:
        i -= 1
    return round(float(hs[i]), 6)


def _slowdowns(paths: dict, h_ranges: dict) -> dict:
    """Per kind of policy, per d in SLOW_D: each policy's slow-down entropy, over its kind's
    entropy range."""
    return {
        kind: {
            f"{d:g}": [slowdown_entropy(LearnedPolicy.load(p), d, h_ranges[kind]) for p in ps]
            for d in SLOW_D
        }
        for kind, ps in paths.items()
    }


def one_rule(baselines: list[dict], places: list) -> str:
    """The dual-mode threshold for every world set at once: the one whose worst ratio of mean
    time to each world set's best threshold is least (the first such in `baselines`' order).
    Picked on the evaluation worlds, as the per-set best are."""
    mean = {}
    for r in baselines:
        if r["policy"].startswith("dual:"):
            mean[r["policy"], tuple(r["where"])] = float(np.mean(r["times_s"]))
    rules = list(dict.fromkeys(spec for spec, _ in mean))
    best = {w: min(mean[s, w] for s in rules) for w in places}
    return min(rules, key=lambda s: max(mean[s, w] / best[w] for w in places))


def _base(r: dict) -> dict:
    return {
        "policy": r["policy"],
        "time_mean_s": float(np.mean(r["times_s"])),
        "success_rate": float(np.mean(r["success"])),
    }


def _sets(names: list[str]) -> str:
    return f"{len(names)} world sets ({', '.join(names)})." if names else "none."


def _slower(t: dict) -> bool:
    return t["significant"] and t["ratio"] > 1.0


def _cmp(t: dict) -> str:
    return f"{t['ratio']:.3f} ({t['p']:.2g}; {t['p_wilcoxon']:.2g})"


def _lines(args, rows: list[dict], train_episodes: int, wall: float, slow: dict) -> list[str]:
    config = f" --config {args.config}" if args.config else ""
    config += "".join(f" --family-set {o}" for o in args.family_set)
    fams = " ".join(args.families)
    if args.eval_families:
        fams += " --eval-families " + " ".join(args.eval_families)
    k, m = args.policies, args.ensemble
    ens = f" --ensemble {m}" if m > 1 else ""
    seeds = f"training seeds 1..{k}"
    if m > 1:
        seeds = (
            f"policy i the mean of {m} learned policies' weights, training seeds "
            f"(i-1)*{m}+1..i*{m}, {k * m} runs of each kind"
        )
    a = args.first_world
    first = f" --first-world {a}" if a != 1 else ""
    lines = [
        f"`python -m research.family{config} --families {fams} --policies {k}{ens} "
        f"--worlds {args.worlds} --episodes {args.episodes}{first}`: {k} policies learned "
        f"over the families ({train_episodes} episodes, a world per episode, family k mod "
        f"{len(args.families)}) and {k} on the hallway alone ({seeds}); evaluated greedily, "
        f"C core, on held-out worlds {a}..{a + args.worlds - 1} per family and seeds "
        f"{a}..{a + args.episodes - 1} per shipped scenario, beside the constants and dual-mode "
        "thresholds swept there. Ratios: the paired t-test over the worlds of the K policies' "
        "mean per world (p; Wilcoxon p). The best baselines are picked on these same worlds.",
        "",
        f"Wall time of this run: {wall / 60:.1f} min on {args.workers} workers (cached jobs are "
        "read, not rerun).",
        "",
        "| worlds | best constant [s] | best dual-mode [s] | family policies [s] | / dual | "
        "/ constant | hallway-only policies [s] | / dual | family / hallway-only | success: "
        "family, hallway-only, dual |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        kind, name = r["where"]
        label = name
        if kind == "family":
            new = ", not learned over" if name in args.eval_families else ""
            label = f"family {name}{new} ({r['episodes']} worlds)"
        f, h, c, d = r["family"], r["hallway-only"], r["best_constant"], r["best_dual"]
        lines.append(
            f"| {label} | {c['policy']}: {c['time_mean_s']:.2f} | {d['policy']}: "
            f"{d['time_mean_s']:.2f} | {f['time_mean_s']:.2f} ± {f['time_ci95_s']:.2f} "
            f"| {_cmp(f['vs_dual'])} | {_cmp(f['vs_constant'])} | {h['time_mean_s']:.2f} ± "
            f"{h['time_ci95_s']:.2f} | {_cmp(h['vs_dual'])} | **{_cmp(r['family_vs_hallway_only'])}"
            f"** | {100 * f['success_rate']:.0f} %, {100 * h['success_rate']:.0f} %, "
            f"{100 * d['success_rate']:.0f} % |"
        )
    slower = [r["where"][1] for r in rows if _slower(r["family"]["vs_dual"])]
    one = rows[0]["one_rule"]["policy"]
    rule_slower = [r["where"][1] for r in rows if _slower(r["one_rule"]["vs_best_dual"])]
    hall = next(r for r in rows if r["where"] == ["scenario", "hallway"])
    loss = hall["family_vs_hallway_only"]["ratio"] - 1.0
    lines += [
        "",
        "Targets: no worlds where the family policies are significantly slower than the best "
        "dual-mode: " + ("met." if not slower else f"not met ({', '.join(slower)}).") + " On "
        f"the hallway, family / hallway-only {1 + loss:.3f}, a loss of at most "
        f"{100 * HALLWAY_LOSS:.0f} %: {'met' if loss <= HALLWAY_LOSS else 'not met'}.",
        "",
        f"One rule for every world set: {one}, the dual-mode threshold whose worst ratio to a "
        "world set's best threshold is least (picked on these worlds too). It is significantly "
        "slower than the best dual-mode on " + _sets(rule_slower),
        "",
        f"| worlds | {one} [s] | / best dual | family / {one} | hallway-only / {one} |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        o = r["one_rule"]
        lines.append(
            f"| {r['where'][1]} | {o['time_mean_s']:.2f} | {_cmp(o['vs_best_dual'])} | "
            f"{_cmp(r['family']['vs_one_rule'])} | {_cmp(r['hallway-only']['vs_one_rule'])} |"
        )
    lines += [
        "",
        "Where the policies slow down: heading straight for a goal d m away (phi = 0), the "
        "entropy h [nats] from which on each policy drives below its fastest action (read every "
        f"{SLOW_H_STEP:g} nats up to the top of the learner's h range); median and range over the "
        "policies, and how many never slow there. The best dual-mode thresholds per world set "
        "are in the table above.",
        "",
        "| policies | " + " | ".join(f"d = {d:g} m" for d in SLOW_D) + " |",
        "|---|" + "---|" * len(SLOW_D),
    ]
    for kind, per_d in slow.items():
        cells = []
        for d in SLOW_D:
            hs = [h for h in per_d[f"{d:g}"] if h is not None]
            never = len(per_d[f"{d:g}"]) - len(hs)
            text = f"{np.median(hs):.1f} ({min(hs):.1f}..{max(hs):.1f})" if hs else "—"
            cells.append(text + (f", {never} never" if never else ""))
        lines.append(f"| {kind} | " + " | ".join(cells) + " |")
    return lines


if __name__ == "__main__":
    raise SystemExit(main())
