"""`make building`'s world sets and its check (results/building/check.json), as the probes that
measure against it read them: research/oracle_building.py and research/leg_rule.py; and the runs
of episodes those probes and research/threshold_drivers.py keep, so that one interrupted
resumes where it stood (`kept_run`)."""

import functools
import hashlib
import json
from pathlib import Path

import numpy as np

from blurnav.protocol.inputs import load_json
from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.sim.generator import load_family
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import workers_int
from blurnav.trainer.config import load_config
from blurnav.trainer.episode_cache import EpisodeCache, policy_identity
from blurnav.trainer.evaluate import run_many, scored_times
from blurnav.trainer.report import add_cache_argument, default_cache

__all__ = [
    "FAMILIES",
    "SCENARIOS",
    "add_arguments",
    "check_rows",
    "interrupted",
    "kept_run",
    "kept_runs",
    "load",
    "research_digest",
    "write_rows",
]

SCENARIOS = ("hallway", "hallway_2m", "hallway_4m", "hallway_6m", "multi", "outdoor")
"""`make building`'s scenario sets."""
FAMILIES = ("building", "grounds")
"""... and its family sets (the families learned over)."""


def add_arguments(ap, out: str) -> None:
    """The check, its sets, the config, the workers, the output folder (default `out`) and the
    cache of its rows."""
    ap.add_argument("--check", default="results/building/check.json", help="make building's JSON")
    ap.add_argument("--scenario", nargs="*", default=list(SCENARIOS))
    ap.add_argument("--family", nargs="*", default=list(FAMILIES))
    ap.add_argument("--config", default="configs/building.toml")
    ap.add_argument("--workers", type=workers_int, default=2)
    ap.add_argument("--out", default=out)
    add_cache_argument(ap, "the table's rows as JSON")


def load(args):
    """(config, check, [(set name, worlds)]) of parsed `add_arguments`."""
    check = load_json(args.check, "check")
    sets = [(n, load_scenario(n)) for n in args.scenario]
    sets += [(n, (load_family(n),)) for n in args.family]
    return load_config(args.config), check, sets


def check_rows(check: dict, sets, who: str) -> tuple[dict, dict]:
    """The check's rows of its cluster policy per set (the sets learned over: its first group)
    and each set's kept episode times; ValueError naming `who` for a set the check did not run."""
    group = check["groups"][0]
    rows = {r["set"]: r for r in group["verdicts"][f"clusters:{check['clusters']}"]["rows"]}
    for name, _ in sets:
        if name not in rows:
            raise ValueError(f"{who}: set {name!r} is not in the check's sets {list(rows)}")
    return rows, {s["name"]: s for s in group["sets"]}


def write_rows(args, stem: str, doc: dict) -> Path:
    """The table's rows (`doc`) as <cache>/<stem>.json: the numbers behind results/, kept with
    the job caches (build/cache/ by default)."""
    cache = Path(args.cache or default_cache(args.out))
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"{stem}.json"
    write_text_atomic(path, json.dumps(doc, indent=1) + "\n")
    return path


@functools.cache
def research_digest() -> str:
    """16 hex digits of SHA-256 over research/'s sources (not its tests): the code of the probes'
    own policy kinds, which trainer.episode_cache's code digest does not cover."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for p in sorted(root.glob("*.py")):
        h.update(p.name.encode() + b"\0" + hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()[:16]


def kept_runs(args, cfg) -> EpisodeCache:
    """The kept runs of a probe: <its --cache>/runs (build/cache/<out>/runs by default)."""
    return EpisodeCache(Path(args.cache or default_cache(args.out)) / "runs", cfg, "c")


def kept_run(kept, cfg, worlds, spec: str, seeds, workers: int, kinds=None):
    """(scored times per episode, success rate) of `spec` on `seeds`, C runtime: read from
    `kept` (an EpisodeCache, or None for none) when it holds the run of these inputs, else run
    and kept there. A spec of the probe's own `kinds` is named with research_digest."""
    if kinds and spec.partition(":")[0] in kinds:
        name = f"{spec}@research:{research_digest()}"
    else:
        name = policy_identity(spec)
    seeds = list(seeds)

    def compute():
        rs = run_many(cfg, worlds, spec, seeds, workers, runtime="c", kinds=kinds)
        return scored_times(rs, worlds).tolist(), float(np.mean([r.success for r in rs])), None

    times, success, _ = kept.run(worlds, name, seeds, compute) if kept is not None else compute()
    return np.array(times), success


def interrupted(ap, who: str, kept) -> None:
    """Exit 130 after Ctrl-C, saying where the same command resumes from."""
    where = f"the runs kept in {kept.folder}"
    ap.exit(130, f"{who}: interrupted; the same command resumes from {where}\n")
