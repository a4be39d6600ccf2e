"""Evaluate a policy on a scenario over N episodes; episode i uses seed S + i whatever the policy,
so two policies are compared on the same worlds. Where a scenario is expected, families of
generated worlds (a tuple of sim.generator.Family) serve too: the episode of seed s runs in
world s of family s mod their number (sim.generator.world_for)."""

import math
from dataclasses import asdict, dataclass

import numpy as np

from blurnav.runtime_py.policies import PolicyFactory, parse_policy
from blurnav.sim.generator import FAMILIES, world_for
from blurnav.sim.scenario import Scenario
from blurnav.trainer.config import Config
from blurnav.trainer.loop import EpisodeResult, run_episode
from blurnav.trainer.stats import mean_ci95
from blurnav.trainer.train import scenario_name

__all__ = ["EvalSummary", "evaluate", "run_many", "scored_times", "summarize"]


@dataclass(frozen=True)
class EvalSummary:
    policy: str
    scenario: str
    seed: int
    episodes: int
    success_rate: float
    time_mean_s: float
    """Mean time to goal; a failed episode counts at the scenario's timeout."""
    time_ci95_s: float
    """Half-width of the 95 % confidence interval of time_mean_s."""
    stops_mean: float
    """Obstacle stops per episode."""
    timeouts: int
    lost: int
    times_s: tuple[float, ...]
    """Per-episode scored times, in seed order (for t-tests)."""
    outside: float | None = None
    """Share of the policy's decisions in a state outside the ranges it learned from (its
    file's "seen"); None where the policy keeps none or the decisions were not counted."""

    def to_json(self) -> dict:
        """Strict JSON: one episode has no interval (its half-width is inf), written as null."""
        d = asdict(self)
        d["times_s"] = list(self.times_s)
        if not math.isfinite(d["time_ci95_s"]):
            d["time_ci95_s"] = None
        return d


def scored_times(results: list[EpisodeResult], scenario) -> np.ndarray:
    """Time to goal per episode; failures count at the timeout of their world, so a policy cannot
    look fast by getting lost early."""
    return np.array(
        [r.time_s if r.success else world_for(scenario, r.seed).timeout_s for r in results]
    )


def worlds_name(scenario) -> str:
    """A scenario's name, or families' `family:A+B:DIGEST` (trainer.train.scenario_name)."""
    if isinstance(scenario, Scenario):
        return scenario.name
    return scenario_name(tuple(scenario) if not isinstance(scenario, FAMILIES) else scenario)


def _run(
    cfg: Config, scenario: Scenario, spec, seed: int, runtime: str, kinds: dict | None
) -> EpisodeResult:
    policy = parse_policy(spec, cfg.policy, kinds) if isinstance(spec, str) else spec
    return run_episode(cfg, world_for(scenario, seed), policy, seed, runtime=runtime)


def run_many(
    cfg: Config,
    scenario: Scenario,
    spec,
    seeds: list[int],
    workers: int = 1,
    progress: bool = False,
    desc: str = "",
    runtime: str = "py",
    kinds: dict[str, PolicyFactory] | None = None,
) -> list[EpisodeResult]:
    """Episodes for each seed, in seed order, on `workers` processes (same results for any
    number of workers). `spec`: a policy spec (see parse_policy; `kinds`, the caller's own
    policy kinds) or a policy object (a callable Features -> m/s that pickles)."""
    if isinstance(spec, str):
        parse_policy(spec, cfg.policy, kinds)  # refuse a bad spec before starting workers
    if workers <= 1:
        it = (_run(cfg, scenario, spec, s, runtime, kinds) for s in seeds)
    else:
        from joblib import Parallel, delayed  # only with workers: its import costs a start

        it = Parallel(n_jobs=workers, return_as="generator")(
            delayed(_run)(cfg, scenario, spec, s, runtime, kinds) for s in seeds
        )
    from tqdm import tqdm  # on first use: its import (importlib.metadata) costs a start

    desc = desc or (spec if isinstance(spec, str) else getattr(spec, "spec", "policy"))
    return list(tqdm(it, total=len(seeds), desc=desc, disable=not progress, leave=False))


def summarize(
    spec: str,
    scenario: Scenario,
    seed: int,
    results: list[EpisodeResult],
    seen: bool = False,
) -> EvalSummary:
    """The summary of `results`; `seen`: the policy keeps the ranges it learned from, so the
    share of decisions outside them is reported."""
    times = scored_times(results, scenario)
    mean, ci = mean_ci95(times)
    decisions = sum(r.decisions for r in results)
    share = sum(r.outside for r in results) / decisions if seen and decisions else None
    return EvalSummary(
        policy=spec,
        scenario=worlds_name(scenario),
        seed=seed,
        episodes=len(results),
        success_rate=float(np.mean([r.success for r in results])),
        time_mean_s=round(mean, 6),
        time_ci95_s=round(ci, 6),
        stops_mean=float(np.mean([r.stops for r in results])),
        timeouts=sum(r.outcome == "timeout" for r in results),
        lost=sum(r.outcome == "lost" for r in results),
        times_s=tuple(round(float(t), 6) for t in times),
        outside=None if share is None else round(share, 6),
    )


def evaluate(
    cfg: Config,
    scenario: Scenario,
    spec: str,
    episodes: int,
    seed: int,
    workers: int = 1,
    progress: bool = False,
    runtime: str = "py",
    kinds: dict[str, PolicyFactory] | None = None,
) -> EvalSummary:
    """Evaluate the policy `spec` over episodes with seeds seed, seed+1, ..., seed+episodes-1."""
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    seeds = list(range(seed, seed + episodes))
    seen = getattr(parse_policy(spec, cfg.policy, kinds), "seen", None) is not None
    results = run_many(cfg, scenario, spec, seeds, workers, progress, runtime=runtime, kinds=kinds)
    return summarize(spec, scenario, seed, results, seen)
