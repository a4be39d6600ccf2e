"""Is the learned policy worth it on these worlds? The cluster policy (what the board runs, on the
C runtime) against the constants and the dual-mode rule swept on the same worlds, per world set,
with paired tests; and against the one threshold that serves every set best together.

Per set, every policy runs the same episodes: seeds first..first+n-1, each in its own world for
families (sim.generator.world_for), the scenario's seeds otherwise. The dual-mode thresholds are
swept every THRESHOLD_STEP nats (0.2) over SWEEP, widened by whole nats while the best lies at an
edge. The baselines race: each constant and threshold runs the first RACE episodes, and those
within RACE_MARGIN of the best of them there run the rest (a rule 25 % slower over 20 worlds is
not the best over 100), so the best baselines are the best of the full runs. They are picked on
the worlds they are compared on, which favours them. The one threshold for every set
(`one_rule`) is the swept threshold of least mean log-ratio to each set's best over the race's
episodes (where every threshold ran), then run on all episodes of every set: the threshold a
user would pick knowing only that the building holds all these sets. Beside the best rule, the
rule tuned apart (SetResult.tuned_apart): each half of a set's episodes scored by the threshold
best on the other half, among those run on every episode, which is what a threshold tuned on
other worlds of the set gives, without the in-sample pick's luck. The rules read h as the
config says (with learning.room, against the leg's room, as a room policy does).
"""

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from blurnav.trainer.config import Config
from blurnav.trainer.evaluate import run_many, scored_times
from blurnav.trainer.stats import paired
from blurnav.trainer.sweep import threshold_grid

__all__ = ["CONSTANTS", "SWEEP", "SetResult", "check_sets", "one_rule", "run_check", "verdict"]

SWEEP = (-10.0, -2.0)
"""nats: the first range of dual-mode thresholds swept."""
SWEEP_LIMITS = (-20.0, 4.0)
"""nats: the sweep widens no further than this."""
CONSTANTS = (0.2, 0.3, 0.4, 1.0)
"""m/s, the constant velocities tried (the action set but its slowest)."""
ALPHA = 0.05
"""The paired t-test's level: slower at p < ALPHA is significantly slower."""
RACE = 20
"""Episodes every baseline runs before the race drops it."""
RACE_MARGIN = 1.25
"""A baseline whose mean over the race's episodes is within this factor of the best one's runs
all episodes."""


@dataclass(frozen=True)
class SetResult:
    name: str
    episodes: int
    times: dict
    """policy spec -> scored times per episode (failures at their world's timeout)."""
    success: dict
    """policy spec -> success rate."""
    outside: dict
    """policy spec -> share of its decisions outside the ranges it learned from, where known."""
    screen: dict
    """baseline spec -> its mean time over the race's first episodes (every baseline)."""

    def mean(self, spec: str) -> float:
        return float(np.mean(self.times[spec]))

    def _full(self, kind: str) -> list[str]:
        return [
            s
            for s in self.times
            if s.startswith(kind + ":") and len(self.times[s]) == self.episodes
        ]

    def best(self, kind: str) -> str:
        """The spec of least mean time among the `kind` ("dual" or "constant") policies run on
        every episode; ties to the first in the sweep's order."""
        return min(self._full(kind), key=self.mean)

    def tuned_apart(self, kind: str = "dual") -> tuple[list[float], tuple[str, str]]:
        """The `kind` rule (the dual-mode rule by default) tuned on other episodes than those it
        is scored on: the spec of least mean time over the first half of the episodes scores
        the second half, the second half's best scores the first (two-fold cross-fitting among
        the specs of that kind run on every episode). Returns the per-episode times, in episode
        order, and the two specs (the first half's, the second half's)."""
        half = self.episodes // 2
        specs = self._full(kind)

        def best_on(part: slice) -> str:
            return min(specs, key=lambda s: float(np.mean(self.times[s][part])))

        first, second = best_on(slice(0, half)), best_on(slice(half, self.episodes))
        return self.times[second][:half] + self.times[first][half:], (first, second)


def _run(cfg, worlds, spec, seeds, workers, runtime) -> tuple[list, float, float | None]:
    rs = run_many(cfg, worlds, spec, seeds, workers, runtime=runtime)
    decisions = sum(r.decisions for r in rs)
    seen = getattr(spec, "seen", None) is not None
    share = sum(r.outside for r in rs) / decisions if seen and decisions else None
    return (
        scored_times(rs, worlds).tolist(),
        float(np.mean([r.success for r in rs])),
        share,
    )


def check_sets(
    cfg: Config,
    policies: dict,
    sets: list[tuple[str, object]],
    n: int,
    first: int,
    workers: int = 1,
    runtime: str = "c",
    progress=None,
    cache=None,
    identities: dict | None = None,
) -> list[SetResult]:
    """Every policy of `policies` (label -> policy object or spec) on all n episodes from seed
    `first` of each (name, worlds) of `sets`; the CONSTANTS and the swept dual-mode thresholds
    raced there (see the module docstring); the one rule run on every episode of every set.
    `cache` (trainer.episode_cache.EpisodeCache) keeps each finished run and reuses the kept
    ones, so an interrupted check resumes to the same numbers; a policy object is kept under
    its `identities[label]` (not kept without one), a spec under its policy_identity."""
    from blurnav.trainer.episode_cache import policy_identity

    seeds = list(range(first, first + n))
    race = min(RACE, n)
    out = []
    identities = dict(identities or {})  # label -> identity, each spec's read once

    def run(r, worlds, label, spec, part):
        """Run `spec` on the episodes seeds[part] it has not run yet."""
        have = len(r.times.get(label, []))
        todo = seeds[have : part.stop]
        if not todo:
            return
        if label not in identities and isinstance(spec, str):
            identities[label] = policy_identity(spec)  # a policy file's bytes hashed once
        ident = identities.get(label)

        def compute():
            if progress is not None:
                progress(f"{r.name}: {label} ({len(todo)} episodes)")
            return _run(cfg, worlds, spec, todo, workers, runtime)

        kept = cache.run(worlds, ident, todo, compute) if cache is not None and ident else None
        t, ok, share = kept if kept is not None else compute()
        r.times[label] = r.times.get(label, []) + t
        w = len(todo) / len(r.times[label])  # the success rate over every episode run
        r.success[label] = (1 - w) * r.success.get(label, 0.0) + w * ok
        r.outside[label] = share
        if have == 0 and len(r.times[label]) >= race:
            r.screen[label] = float(np.mean(r.times[label][:race]))

    for name, worlds in sets:
        r = SetResult(name, n, {}, {}, {}, {})
        for label, spec in policies.items():
            run(r, worlds, label, spec, slice(0, n))
        specs = [f"constant:{v:g}" for v in CONSTANTS]
        lo, hi = SWEEP
        while True:
            grid = [f"dual:{h:g}" for h in threshold_grid(lo, hi)]
            for spec in specs + grid:
                run(r, worlds, spec, spec, slice(0, race))
            best = min((s for s in r.screen if s.startswith("dual:")), key=r.screen.get)
            h = float(best.split(":")[1])
            if h <= lo + 1e-9 and lo > SWEEP_LIMITS[0]:
                lo -= 1.0
            elif h >= hi - 1e-9 and hi < SWEEP_LIMITS[1]:
                hi += 1.0
            else:
                break
        for kind in ("constant", "dual"):
            mine = {s: m for s, m in r.screen.items() if s.startswith(kind + ":")}
            top = min(mine.values())
            for spec, m in mine.items():
                if m <= RACE_MARGIN * top:
                    run(r, worlds, spec, spec, slice(0, n))
        out.append(r)
    if len(out) > 1:
        rule = one_rule(out)
        for r, (_, worlds) in zip(out, sets, strict=True):
            run(r, worlds, rule, rule, slice(0, n))
    return out


def one_rule(results: list[SetResult]) -> str:
    """The dual-mode threshold raced on every set of least mean log-ratio, over the race's
    episodes, to each set's best there."""
    common = set.intersection(*({s for s in r.screen if s.startswith("dual:")} for r in results))
    order = sorted(common, key=lambda s: float(s.split(":")[1]))

    def cost(spec):
        return np.mean(
            [
                math.log(r.screen[spec] / min(v for k, v in r.screen.items() if k in common))
                for r in results
            ]
        )

    return min(order, key=cost)


def verdict(results: list[SetResult], label: str) -> dict:
    """Per set: `label` against the best constant, the best dual-mode rule and the one rule
    (paired t-tests over the episodes), and over all sets the geometric mean of its ratio to
    the one rule; whether it is significantly slower anywhere."""
    rule = one_rule(results) if len(results) > 1 else None
    rows = []
    for r in results:
        row = {
            "set": r.name,
            "episodes": r.episodes,
            "time_s": r.mean(label),
            "success": r.success[label],
            "outside": r.outside[label],
        }
        for key, spec in (
            ("constant", r.best("constant")),
            ("dual", r.best("dual")),
            ("one_rule", rule),
        ):
            if spec is None:
                continue
            t = paired(r.times[label], r.times[spec], ALPHA)
            row[key] = {
                "spec": spec,
                "time_s": r.mean(spec),
                "success": r.success[spec],
                "ratio": t.ratio,
                "p": t.p,
                "p_wilcoxon": t.p_wilcoxon,
                "slower": bool(t.significant and t.ratio > 1.0),
            }
        if r.episodes >= 4:
            times, specs = r.tuned_apart()
            t = paired(r.times[label], times, ALPHA)
            row["dual_apart"] = {
                "specs": list(specs),
                "time_s": float(np.mean(times)),
                "ratio": t.ratio,
                "p": t.p,
                "p_wilcoxon": t.p_wilcoxon,
                "slower": bool(t.significant and t.ratio > 1.0),
            }
        rows.append(row)
    summary = {
        "policy": label,
        "one_rule": rule,
        "slower_than_dual_on": [row["set"] for row in rows if row["dual"]["slower"]],
        "slower_than_dual_apart_on": [
            row["set"] for row in rows if row.get("dual_apart", {}).get("slower")
        ],
        "rows": rows,
    }
    if rule is not None:
        summary["ratio_to_one_rule"] = float(
            math.exp(np.mean([math.log(row["one_rule"]["ratio"]) for row in rows]))
        )
    return summary


def as_json(results: list[SetResult]) -> list[dict]:
    return [asdict(r) for r in results]


MISSED_GOALS = 0.02
"""A policy that reaches this many fewer of a set's goals than the set's best rule is not worth
it there, however fast."""


def plain_verdict(summary: dict) -> str:
    """Whether the policy is worth it on these sets, in one sentence: not when the rule tuned
    per set is significantly faster on any set, or reaches MISSED_GOALS more of its goals;
    not shown when the policy is slower on a set but not significantly (more episodes would
    tell); not when one threshold for every set is as fast; else worth it."""
    rows, rule = summary["rows"], summary.get("one_rule")
    if summary["slower_than_dual_on"]:
        best = ", ".join(f"{r['set']}: {r['dual']['spec']}" for r in rows if r["dual"]["slower"])
        return f"not worth it here: the tuned dual-mode rule is faster ({best})"
    missed = [r for r in rows if r["dual"]["success"] - r["success"] >= MISSED_GOALS - 1e-9]
    if missed:
        which = ", ".join(
            f"{r['set']}: {100 * r['success']:.0f} % against {r['dual']['spec']}'s "
            f"{100 * r['dual']['success']:.0f} %"
            for r in missed
        )
        return f"not worth it here: it reaches fewer goals than the tuned rule ({which})"
    behind = [r for r in rows if r["dual"]["ratio"] > 1.0]
    if behind:
        which = ", ".join(
            f"{r['set']}: {r['dual']['ratio']:.3f} x {r['dual']['spec']}, p = {r['dual']['p']:.2g}"
            for r in behind
        )
        return (
            f"not shown worth it here: slower than the rule tuned per set, not significantly "
            f"({which}); more episodes (--episodes) would tell"
        )
    if rule is not None and summary["ratio_to_one_rule"] >= 1.0:
        return f"not worth it here: one threshold for every set ({rule}) is as fast"
    return "worth it: never slower than the rule tuned per set" + (
        "" if rule is None else ", and faster than one threshold for all of them"
    )


def report_lines(summary: dict, what: str) -> list[str]:
    """The check's table and its plain verdict, as `blurnav check` prints them."""
    lines = [
        f"{what} against the baselines swept on the same worlds (paired t-test over episodes; "
        "ratio = its mean time / theirs)",
        "  set              episodes  time [s]  success  best dual      ratio  p        "
        "apart  p        best constant  ratio",
    ]
    for row in summary["rows"]:
        d, c = row["dual"], row["constant"]
        a = row.get("dual_apart")
        apart = f"{a['ratio']:5.3f}  {a['p']:<7.2g}" if a else f"{'-':>5}  {'':<7}"
        lines.append(
            f"  {row['set']:<16} {row['episodes']:8d}  {row['time_s']:8.2f}  "
            f"{100 * row['success']:6.1f} %  {d['spec']:<13} {d['ratio']:5.3f}  {d['p']:<7.2g}  "
            f"{apart}  {c['spec']:<14} {c['ratio']:5.3f}" + ("  slower" if d["slower"] else "")
        )
    if any("dual_apart" in row for row in summary["rows"]):
        slower = summary.get("slower_than_dual_apart_on", [])
        which = f" ({', '.join(slower)})" if slower else ""
        lines.append(
            "  apart: the threshold tuned on the other half of the episodes (each half scored by "
            "the other's best), as a rule tuned before these worlds would be; significantly "
            f"slower than it on {len(slower)} set(s){which}"
        )
    outside = [r["outside"] for r in summary["rows"] if r["outside"] is not None]
    if outside:
        lines.append(
            f"  decisions in a state beyond the ranges it learned from: "
            f"{100 * max(outside):.2f} % at most (per set)"
        )
    rule = summary.get("one_rule")
    if rule is not None:
        r = summary["ratio_to_one_rule"]
        lines.append(
            f"  one dual-mode threshold for every set: {rule}; the policy takes {r:.3f} x its "
            "time (geometric mean over the sets)"
        )
    lines.append("verdict: " + plain_verdict(summary))
    return lines


def used_seeds(clusters_doc: dict, learned_doc: dict | None) -> dict[str, set[int]]:
    """The world seeds a shipped policy has seen: the learning episodes' worlds of each run it
    averages (trainer.train.episode_seed), and its compression's sampled, validation and tuning
    worlds."""
    from blurnav.trainer.train import episode_seed

    used = {}
    if learned_doc is not None:
        seeds = learned_doc.get("seeds") or [learned_doc.get("seed")]
        n = learned_doc.get("episodes", 0)
        used["learning"] = {
            episode_seed(s, k) for s in seeds if isinstance(s, int) for k in range(n)
        }
    s0, n = clusters_doc.get("seed", 1), clusters_doc.get("episodes", 0)
    used["compression samples"] = set(range(s0, s0 + n))
    sel = clusters_doc.get("selection", {})
    v0, vn = sel.get("validation_seed", 0), sel.get("validation_episodes", 0)
    used["compression validation"] = set(range(v0, v0 + vn))
    tuning = clusters_doc.get("tuning", {})
    t0, tn = tuning.get("seed", 0), tuning.get("episodes", 0)
    used["compression tuning"] = set(range(t0, t0 + tn))
    return used


def check_unseen(clusters_doc: dict, learned_doc: dict | None, first: int, n: int) -> str:
    """One line saying that the evaluation seeds first..first+n-1 are none of used_seeds', or a
    ValueError naming which they meet."""
    wanted = set(range(first, first + n))
    for what, seeds in used_seeds(clusters_doc, learned_doc).items():
        both = sorted(wanted & seeds)
        if both:
            raise ValueError(
                f"check: seeds {both[0]}.. of {first}..{first + n - 1} are worlds of the policy's "
                f"{what}; choose --seed elsewhere"
            )
    if learned_doc is None:
        return (
            f"seeds {first}..{first + n - 1}: no world the policy was compressed on (its learned "
            "policy is not beside it: its learning worlds are not checked)"
        )
    return f"seeds {first}..{first + n - 1}: no world the policy learned on or was compressed on"


def against(results: list[SetResult], a: str, b: str) -> list[dict]:
    """Per set: policy a's mean time over policy b's on the same episodes, with the paired p."""
    rows = []
    for r in results:
        t = paired(r.times[a], r.times[b], ALPHA)
        rows.append({"set": r.name, "ratio": t.ratio, "p": t.p, "p_wilcoxon": t.p_wilcoxon})
    return rows


def _kept_note(kept, folder) -> str:
    """What the wall time leaves out: the runs read from the cache instead of run."""
    if kept is None or not kept.hits:
        return ""
    return f"; {kept.hits} of {kept.hits + kept.misses} runs of episodes kept in {folder}"


def run_check(
    cfg: Config,
    clusters: str,
    scenarios: list[str],
    families: list[str],
    also: list[str],
    episodes: int,
    seed: int,
    workers: int,
    progress=None,
    cache: str | None = None,
) -> tuple[dict, list[str]]:
    """`blurnav check`: the cluster policy of `clusters` on the C runtime, and the policies of
    `also`, against the rules swept on each scenario and family, the families the policy learned
    over apart from the held-out ones. Returns the document (check.json) and the report's lines
    (check.md). `progress(message)` is told what runs. `cache`: the folder of kept runs
    (trainer.episode_cache), or None for none."""
    import time
    from pathlib import Path

    from blurnav.protocol.inputs import load_json
    from blurnav.runtime_py.policies import parse_policy
    from blurnav.runtime_py.policies.clusters import ClusterPolicy
    from blurnav.sim.generator import family_from_dict, load_family
    from blurnav.sim.scenario import load_scenario
    from blurnav.trainer.episode_cache import EpisodeCache, policy_identity

    policy = ClusterPolicy.load(clusters)
    doc = load_json(clusters, "cluster policy")
    learned = None
    for spec in also:
        parse_policy(spec, cfg.policy)  # refuse a bad spec before any episode
    learned_path = Path(clusters).with_name(Path(clusters).name.replace(".clusters.json", ".json"))
    if learned_path.is_file() and learned_path != Path(clusters):
        learned = load_json(learned_path, "learned policy")
    unseen = check_unseen(doc, learned, seed, episodes)
    # by what the worlds are, not by name: a renamed copy of a family learned over is one too
    learned_over = [
        replace(family_from_dict(f, clusters), name="") for f in doc.get("families", [])
    ]
    sets, held_out, given = [], [], {}
    for name in scenarios:
        s = load_scenario(name)
        sets.append((s.name, s))
        given.setdefault(s.name, []).append(name)
    for name in families:
        f = load_family(name)
        (sets if replace(f, name="") in learned_over else held_out).append((f.name, (f,)))
        given.setdefault(f.name, []).append(name)
    if not sets and not held_out:
        raise ValueError("check: name your worlds: --scenario FILE ... and/or --family FILE ...")
    for name, args in given.items():
        if len(set(args)) < len(args):
            twice = next(a for a in args if args.count(a) > 1)
            raise ValueError(f"check: {twice} is given twice; each set once")
        if len(args) > 1:
            raise ValueError(
                f"check: {' and '.join(args)} are both named {name!r}; each set is reported by "
                "its name: give one another name (its `name = ...`)"
            )
    label = f"clusters:{clusters}"
    policies = {label: policy, **{spec: spec for spec in also}}
    kept = None if cache is None else EpisodeCache(cache, cfg, "c")
    identities = {label: policy_identity(label)}
    t0 = time.monotonic()
    groups = []
    for title, group in (
        ("worlds like those it learned over, and scenarios", sets),
        ("held-out families (generalization: none learned over)", held_out),
    ):
        if group:
            res = check_sets(
                cfg, policies, group, episodes, seed, workers, "c", progress, kept, identities
            )
            groups.append((title, res))
    wall = time.monotonic() - t0
    out = {
        "clusters": clusters,
        "unseen": unseen,
        "episodes": episodes,
        "seed": seed,
        "wall_s": round(wall, 1),
        "groups": [
            {
                "title": title,
                "verdicts": {p: verdict(res, p) for p in policies},
                "sets": as_json(res),
            }
            for title, res in groups
        ],
    }
    lines = [
        f"blurnav check --clusters {clusters}: {episodes} episodes per set, {unseen}",
        f"(wall time {wall / 60:.1f} min, {workers} worker(s)" + _kept_note(kept, cache) + ")",
    ]
    for g, (_, res) in zip(out["groups"], groups, strict=True):
        lines += ["", f"## {g['title']}", ""]
        for p in policies:
            lines += report_lines(g["verdicts"][p], f"{p}" + (" (C runtime)" if p == label else ""))
            lines.append("")
        g["against"] = {spec: against(res, label, spec) for spec in also}
        for spec, rows in g["against"].items():
            lines.append(f"{label} against {spec}, paired over the same episodes:")
            lines += [f"  {r['set']:<16} ratio {r['ratio']:.3f}  p {r['p']:.2g}" for r in rows]
            lines.append("")
    return out, lines
