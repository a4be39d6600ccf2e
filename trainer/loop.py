"""The one tick loop: the simulated world, the onboard brain behind a transport, tick by tick.

One tick (STYLE: data flows one way):

    world.sense() -> readings -> transport.deliver -> onboard brain (predict, update, features)
                  -> transport.command -> wheel speeds -> world.step -> ended?

`Episode` owns the world, the tick count, the end of the episode and the trace; a `Transport`
carries the readings to the brain and its wheel command back. `InProcess` calls the Navigator
directly (evaluation, training, the Gymnasium env); `trainer.hil.CanTransport` puts the brain on
a CAN bus as a controller node. Evaluation runs `Episode.run()`; the Gymnasium env drives the
same two halves of a tick itself, since its agent chooses the velocity between them.
"""

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from blurnav.runtime_py.features import Features
from blurnav.runtime_py.navigator import Navigator, NavOutput
from blurnav.runtime_py.policies import Policy
from blurnav.sim.scenario import Scenario, leg_rooms
from blurnav.sim.world import Readings, World
from blurnav.trainer.config import Config, draw_robot

__all__ = [
    "Episode",
    "EpisodeResult",
    "InProcess",
    "Transport",
    "make_navigator",
    "make_world",
    "run_episode",
]

TRACE_KEYS = ("t", "true", "est", "P", "d", "phi", "h", "last", "v", "fused", "goal", "seen")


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
    """With record=True: per-tick arrays of TRACE_KEYS ('seen': a list of one (n, 4) array of
    the camera's rows per tick), and the landmarks."""
    link: Any = None
    """What the transport carried and counted (a CAN run: trainer.hil.LinkStats); None in
    process."""
    decisions: int = 0
    """Policy decisions the brain made (in process; 0 over a link)."""
    outside: int = 0
    """Of them, in a state outside the ranges the policy learned from (its file's "seen")."""


class Transport(Protocol):
    """Carries one tick's readings to the onboard brain and its wheel command back."""

    def deliver(self, r: Readings, tick: int) -> Features | None:
        """Hand this tick's sensor readings to the brain, which fuses them; returns its features
        where the brain is in reach (in process), else None."""
        ...

    def command(self, v_target: float | None) -> tuple[float, float]:
        """The wheel speeds (m/s at the rim) the world applies for this tick. `v_target`, where
        given, is the velocity an outside agent chose instead of the brain's policy."""
        ...

    def finish(self) -> Any:
        """End of the episode: release what the transport holds; returns its link statistics."""
        ...


def make_world(cfg: Config, scenario: Scenario, seed: int) -> World:
    """The world of `seed`; with a robot file's [ranges], its robot drawn for the seed
    (trainer.config.draw_robot): the onboard brain keeps the config's point values."""
    true = draw_robot(cfg, seed)
    return World(true.world, true.blur, true.robot, scenario, seed)


def make_navigator(
    cfg: Config, scenario: Scenario, policy: Policy | None, runtime: str = "py"
) -> Navigator:
    """The onboard runtime for a scenario: its belief starts at the nominal start pose with the
    covariance of the true initial-pose spread."""
    w = cfg.world
    P0 = np.diag([w.init_xy_std**2, w.init_xy_std**2, w.init_theta_std**2])
    reads_room = getattr(policy, "room", cfg.learning.room)  # a policy says what it reads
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
        cfg.learning.goal_distance,
        leg_rooms(scenario, cfg.world.lost_margin) if reads_room else None,
    )


class InProcess:
    """The Navigator called directly: no link between the sensors and the brain."""

    def __init__(self, nav: Navigator):
        self.nav = nav
        self.features: Features | None = None
        self.out: NavOutput | None = None
        """This tick's output (features, target velocity, command, landmarks fused)."""

    def deliver(self, r: Readings, tick: int) -> Features:
        self.features = self.nav.observe(r.odometry[0], r.odometry[1], r.observation.rows)
        return self.features

    def command(self, v_target: float | None) -> tuple[float, float]:
        v = self.nav.decide(self.features) if v_target is None else v_target
        self.out = NavOutput(
            self.features, v, self.nav.command(self.features, v), self.nav.ukf.last_fused
        )
        return self.out.command.v_left, self.out.command.v_right

    def finish(self) -> None:
        return None


class Episode:
    """One episode of `scenario` on the world drawn from `seed`, until the goal, the timeout or
    getting lost. `on_tick(k, episode)` is called after each tick (tests cut links there)."""

    def __init__(
        self,
        cfg: Config,
        scenario: Scenario,
        seed: int,
        transport: Transport,
        record: bool = False,
        on_tick: Callable[[int, "Episode"], None] | None = None,
        world: World | None = None,
    ):
        self.cfg, self.scenario, self.seed = cfg, scenario, seed
        self.world = world if world is not None else make_world(cfg, scenario, seed)
        self.transport = transport
        self.on_tick = on_tick
        self.max_ticks = math.ceil(scenario.timeout_s / cfg.world.dt)
        self.ticks = 0
        self.outcome: str | None = None
        """None while running; then 'goal', 'lost' or 'timeout'."""
        self.readings: Readings | None = None
        """The sensor readings of the current tick (after observe())."""
        self._trace: dict[str, list] | None = {k: [] for k in TRACE_KEYS} if record else None
        if record and not isinstance(transport, InProcess):
            raise ValueError("record=True traces the brain's state: it needs the InProcess one")

    def observe(self) -> Features | None:
        """First half of a tick: the world is sensed and the readings reach the brain."""
        if self.outcome is not None:
            raise RuntimeError(f"the episode has ended ({self.outcome})")
        r = self.readings = self.world.sense()
        self._t, self._rows = r.t, r.observation.rows
        return self.transport.deliver(r, self.ticks)

    def act(self, v_target: float | None = None) -> str | None:
        """Second half: the brain's wheel command moves the world one tick. Returns the outcome
        once the episode has ended, else None."""
        v_left, v_right = self.transport.command(v_target)
        if self._trace is not None:
            self._record()
        self.world.step(v_left, v_right)
        if self.on_tick is not None:
            self.on_tick(self.ticks, self)
        self.ticks += 1
        end = self.world.ended()
        if end is None and self.ticks >= self.max_ticks:
            end = "timeout"
        self.outcome = end
        return end

    def _record(self) -> None:
        tr, nav, out = self._trace, self.transport.nav, self.transport.out
        tr["t"].append(self._t)
        tr["true"].append(self.world.pose)
        tr["est"].append(nav.ukf.x.copy())
        tr["P"].append(nav.ukf.P.copy())
        tr["d"].append(out.features.d)
        tr["phi"].append(out.features.phi)
        tr["h"].append(out.features.h)
        tr["last"].append(out.features.last)
        tr["v"].append(out.v_target)
        tr["fused"].append(out.fused)
        tr["goal"].append(nav.goal_index)
        tr["seen"].append(np.array(self._rows, dtype=float).reshape(-1, 4))

    def run(self) -> EpisodeResult:
        """Tick until the episode ends; the transport is finished whatever happens."""
        try:
            while self.outcome is None:
                self.observe()
                self.act()
        finally:
            link = self.transport.finish()
        return self.result(link)

    def result(self, link: Any = None) -> EpisodeResult:
        trace = None
        if self._trace is not None:
            trace = {k: np.asarray(v) for k, v in self._trace.items() if k != "seen"}
            trace["seen"] = self._trace["seen"]  # per tick, as many rows as landmarks seen
            trace["landmarks"] = self.world.landmarks.positions
        nav = getattr(self.transport, "nav", None)  # the brain, where it runs in process
        return EpisodeResult(
            seed=self.seed,
            success=self.outcome == "goal",
            outcome=self.outcome or "running",
            time_s=self.world.t,
            stops=self.world.stops,
            ticks=self.ticks,
            trace=trace,
            link=link,
            decisions=getattr(nav, "decisions", 0),
            outside=getattr(nav, "outside", 0),
        )


def run_episode(
    cfg: Config,
    scenario: Scenario,
    policy: Policy,
    seed: int,
    record: bool = False,
    runtime: str = "py",
) -> EpisodeResult:
    """Run `policy` in process on the world drawn from `seed` until the goal, the timeout or
    getting lost.

    A policy with an `attach(world, nav)` method gets both before the first tick: the probes
    that read the true pose (research/oracle.py) or reset per-episode state (research/transfer.py).
    """
    world = make_world(cfg, scenario, seed)
    nav = make_navigator(cfg, scenario, policy, runtime)
    if (attach := getattr(policy, "attach", None)) is not None:
        attach(world, nav)
    return Episode(cfg, scenario, seed, InProcess(nav), record, world=world).run()
