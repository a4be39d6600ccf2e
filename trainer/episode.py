"""One episode: the simulated world and the onboard runtime, wired tick by tick."""

import math
from dataclasses import dataclass, field

import numpy as np

from runtime_py.navigator import Navigator
from runtime_py.policies import Policy
from sim.scenario import Scenario
from sim.world import World
from trainer.config import Config

__all__ = ["EpisodeResult", "make_navigator", "make_world", "run_episode"]


@dataclass
class EpisodeResult:
    seed: int
    success: bool
    outcome: str
    """'goal', 'timeout' or 'lost' (left the mapped area)."""
    time_s: float
    """Simulated time at the end of the episode, s."""
    stops: int
    """Obstacle stops."""
    ticks: int
    trace: dict | None = field(default=None, repr=False)


def make_world(cfg: Config, scenario: Scenario, seed: int) -> World:
    return World(cfg.world, cfg.blur, cfg.robot, scenario, seed)


def make_navigator(
    cfg: Config, scenario: Scenario, policy: Policy | None, runtime: str = "py"
) -> Navigator:
    """The onboard runtime for a scenario: its belief starts at the nominal start pose with the
    covariance of the true initial-pose spread."""
    w = cfg.world
    P0 = np.diag([w.init_xy_std**2, w.init_xy_std**2, w.init_theta_std**2])
    return Navigator(
        cfg.filter,
        cfg.controller,
        cfg.geometry,
        scenario.waypoints,
        scenario.start,
        P0,
        policy,
        cfg.decision_ticks,
        runtime,
    )


def run_episode(
    cfg: Config,
    scenario: Scenario,
    policy: Policy,
    seed: int,
    record: bool = False,
    runtime: str = "py",
) -> EpisodeResult:
    """Run `policy` on the world drawn from `seed` until the goal, the timeout or getting lost.

    A policy with an `attach(world, nav)` method gets both before the first tick: the probes
    that read the true pose (trainer/oracle.py) or reset per-episode state (trainer/transfer.py).
    """
    world = make_world(cfg, scenario, seed)
    nav = make_navigator(cfg, scenario, policy, runtime)
    if (attach := getattr(policy, "attach", None)) is not None:
        attach(world, nav)
    trace: dict[str, list] | None = None
    if record:
        trace = {k: [] for k in ("t", "true", "est", "P", "d", "phi", "h", "v", "fused", "goal")}
    max_ticks = math.ceil(scenario.timeout_s / cfg.world.dt)
    outcome, ticks = "timeout", 0
    while ticks < max_ticks:
        r = world.sense()
        out = nav.step(r.odometry[0], r.odometry[1], r.observation.rows)
        if trace is not None:
            trace["t"].append(r.t)
            trace["true"].append(world.pose)
            trace["est"].append(nav.ukf.x.copy())
            trace["P"].append(nav.ukf.P.copy())
            trace["d"].append(out.features.d)
            trace["phi"].append(out.features.phi)
            trace["h"].append(out.features.h)
            trace["v"].append(out.v_target)
            trace["fused"].append(out.fused)
            trace["goal"].append(nav.goal_index)
        world.step(out.command.v_left, out.command.v_right)
        ticks += 1
        if (end := world.ended()) is not None:
            outcome = end
            break
    if trace is not None:
        trace = {k: np.asarray(v) for k, v in trace.items()}
        trace["landmarks"] = world.landmarks.positions
    return EpisodeResult(
        seed=seed,
        success=outcome == "goal",
        outcome=outcome,
        time_s=world.t,
        stops=world.stops,
        ticks=ticks,
        trace=trace,
    )
