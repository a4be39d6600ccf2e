"""Two evaluation results compared: `blurnav eval --json` outputs (or a sweep.json's best
baseline) read and checked as one run each, then paired tests where both ran the same worlds
(t and Wilcoxon), else Welch's t-test."""

import math

from blurnav.protocol.inputs import load_json
from blurnav.trainer.stats import paired, pm, welch

__all__ = ["compare", "read_result"]


def read_result(path, pick: str | None = None) -> dict:
    """The JSON of `blurnav eval --json` at `path` (with `pick`, that entry of a sweep.json),
    refused in one line unless it is one run: per-episode times whose count and mean are its
    own."""
    doc = load_json(path, "evaluation result")
    if pick is not None:
        if pick not in doc:
            raise ValueError(f"{path}: no {pick!r} (is it a sweep.json?)")
        doc = doc[pick]
    if not isinstance(doc, dict) or "times_s" not in doc:
        raise ValueError(f"{path}: no per-episode times (use `blurnav eval --json`)")
    for key in ("policy", "scenario", "episodes", "seed", "time_mean_s", "time_ci95_s"):
        if key not in doc:
            raise ValueError(f"{path}: no {key!r} (not the JSON of `blurnav eval --json`)")
    times = doc["times_s"]
    if not isinstance(times, list) or not all(
        isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t) for t in times
    ):
        raise ValueError(f"{path}: times_s must be a list of finite numbers")
    n = doc["episodes"]
    if not isinstance(n, int) or isinstance(n, bool) or n != len(times) or n < 1:
        raise ValueError(
            f"{path}: episodes = {n!r} but times_s holds {len(times)} times: not one run"
        )
    mean = doc["time_mean_s"]
    if not isinstance(mean, int | float) or not abs(mean - math.fsum(times) / n) <= 1e-5:
        raise ValueError(
            f"{path}: time_mean_s = {mean!r} is not the mean of its times_s "
            f"({math.fsum(times) / n:.6f}): not one run"
        )
    return doc


def compare(a: dict, b: dict, names=("A", "B"), require_paired: bool = False) -> str:
    """The comparison of results `a` and `b` (read_result), as the lines `blurnav compare`
    prints; `names` say where each came from in an error."""
    if a.get("scenario") != b.get("scenario"):
        raise ValueError(
            f"{names[0]} is on {a.get('scenario')!r} and {names[1]} on {b.get('scenario')!r}: "
            "times on different scenarios do not compare"
        )
    # episode i of a run has the world of seed S + i: the same (seed, episodes) = the same worlds
    same_worlds = (a.get("seed"), a.get("episodes")) == (b.get("seed"), b.get("episodes"))
    same_worlds = same_worlds and len(a["times_s"]) == len(b["times_s"]) >= 2
    if require_paired and not same_worlds:
        raise ValueError(
            f"--paired needs the same episodes: {names[0]} has seeds {a.get('seed')}.. x "
            f"{a.get('episodes')}, {names[1]} {b.get('seed')}.. x {b.get('episodes')}"
        )
    if same_worlds:
        r = paired(a["times_s"], b["times_s"])
        return (
            f"{a['policy']}: {a['time_mean_s']:.2f} s; {b['policy']}: {b['time_mean_s']:.2f} s "
            f"({a['episodes']} paired episodes, seeds {a['seed']}.., {r.identical} identical)\n"
            f"ratio {r.ratio:.3f}, mean difference {r.mean_diff:+.3f} {pm(r.ci95_diff)} s\n"
            f"paired tests (the same worlds): paired t = {r.t:.2f}, p = {r.p:.2g}; "
            f"Wilcoxon signed-rank p = {r.p_wilcoxon:.2g}: "
            f"{'significant' if r.significant else 'not significant'} at 95 % (paired t)"
        )
    w = welch(a["times_s"], b["times_s"])
    return (
        f"{a['policy']}: {a['time_mean_s']:.2f} {pm(a['time_ci95_s'])} s; "
        f"{b['policy']}: {b['time_mean_s']:.2f} {pm(b['time_ci95_s'])} s\n"
        f"ratio {w.ratio:.3f}; Welch's t-test (the runs met different worlds: seeds "
        f"{a.get('seed')}.. and {b.get('seed')}..): t = {w.t:.2f}, p = {w.p:.2g}: "
        f"{'significant' if w.significant else 'not significant'} at 95 %"
    )
