"""A Gymnasium environment over the simulator and the onboard runtime (the augmented MDP, sec. 3).

Observation: (d, phi, h) from the UKF's most-likely pose and covariance, float32; with
learning.last_leg a fourth entry, 1 while the current waypoint is the destination, else 0.
Action: index into the action set A of target velocities (Discrete(5) for the paper's A), held
for one decision period (policy.decision_period: several control ticks of world.dt, during which
the UKF and the steering run every tick).
Reward (eq. 11): +100 on the step that reaches the goal (the TRUE position within the goal
threshold), -dt on every other step, with dt the decision period. `terminated` at the goal or
when lost outdoors, `truncated` at the scenario timeout. Getting lost (the paper leaves open how
it ends an episode) pays on its step the -dt of every decision left until the timeout, so a lost
episode returns what one that runs out the timeout does, as the evaluation counts it: without
that, under discounting, leaving the map early would pay better than a long drive to the goal.
With learning.lost = "discounted" it pays those decisions' -dt discounted by gamma, what running
out the timeout returns the learner: still worse than any drive to the goal, by the discounted
goal reward, but no longer the seconds left undiscounted (up to 600 in a long yard).
`reset(seed=S)` draws the world of episode seed S, the same world `blurnav eval` uses for S.
"""

import math

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from blurnav.sim.scenario import Scenario, load_scenario
from blurnav.trainer.config import Config, load_config
from blurnav.trainer.loop import Episode, InProcess, make_navigator

__all__ = ["ENV_ID", "BlurNavEnv", "register_env"]

ENV_ID = "blurnav/Navigate-v0"
GOAL_REWARD = 100.0


class BlurNavEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: str | Scenario = "hallway",
        config: Config | str | None = None,
        overrides: tuple[str, ...] = (),
        runtime: str = "py",
    ):
        self.cfg = config if isinstance(config, Config) else load_config(config, overrides)
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        self.actions = self.cfg.policy.actions
        self.action_space = spaces.Discrete(len(self.actions))
        # finite bounds far outside anything physical (a km away, e^1000 covariance ratios);
        # observations are clipped into them
        low, high = [0.0, -math.pi, -1000.0], [1000.0, math.pi, 1000.0]
        self._last_leg = self.cfg.learning.last_leg
        if self._last_leg:  # a fourth entry: 1 heading for the destination, 0 for a corner
            low, high = low + [0.0], high + [1.0]
        self.observation_space = spaces.Box(
            low=np.array(low, dtype=np.float32),
            high=np.array(high, dtype=np.float32),
            dtype=np.float32,
        )
        self._set_scenario(self.scenario)
        self._lost_gamma = (
            self.cfg.learning_per_decision.gamma if self.cfg.learning.lost == "discounted" else 1.0
        )
        self.runtime = runtime
        self.world = None
        self.nav = None

    def _obs(self) -> np.ndarray:
        f = self.features
        obs = [f.d, f.phi, f.h, float(f.last)] if self._last_leg else [f.d, f.phi, f.h]
        obs = np.array(obs, dtype=np.float32)
        return np.clip(obs, self.observation_space.low, self.observation_space.high)

    def _set_scenario(self, scenario: Scenario) -> None:
        self.scenario = scenario
        max_ticks = math.ceil(scenario.timeout_s / self.cfg.world.dt)
        self._max_steps = math.ceil(max_ticks / self.cfg.decision_ticks)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A new episode; `options={"scenario": s}` runs it, and those after it, in scenario
        `s` (training over a family of worlds)."""
        super().reset(seed=seed)
        if options and "scenario" in options:
            if not isinstance(options["scenario"], Scenario):
                raise TypeError(
                    f"options['scenario'] must be a Scenario, got {options['scenario']!r}"
                )
            self._set_scenario(options["scenario"])
        episode_seed = seed if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        self.episode_seed = episode_seed
        nav = make_navigator(self.cfg, self.scenario, None, self.runtime)
        self.episode = Episode(self.cfg, self.scenario, episode_seed, InProcess(nav))
        self.world, self.nav = self.episode.world, nav
        self.steps = 0
        self.features = self.episode.observe()
        return self._obs(), {"episode_seed": episode_seed}

    def step(self, action):
        if self.world is None:
            raise RuntimeError("call reset() before step()")
        fast = type(action) is int and 0 <= action < self.action_space.n  # contains() costs
        if not fast and not self.action_space.contains(action):
            raise ValueError(f"action {action!r} is not in {self.action_space}")
        v = self.actions[int(action)]
        ep = self.episode
        for _ in range(self.cfg.decision_ticks):  # the action is held for one decision period
            if ep.act(v) is not None:
                break
            self.features = ep.observe()
        at_goal, lost = ep.outcome == "goal", ep.outcome == "lost"
        dt = self.cfg.policy.decision_period
        reward = GOAL_REWARD if at_goal else -dt * (self._lost_steps() if lost else 1)
        self.steps += 1
        terminated = at_goal or lost
        truncated = ep.outcome == "timeout"
        info = {"t": self.world.t, "stops": self.world.stops, "at_goal": at_goal, "lost": lost}
        return self._obs(), reward, terminated, truncated, info

    def _lost_steps(self) -> float:
        """The decisions left until the timeout, counting from this one; discounted by gamma per
        decision with learning.lost = "discounted"."""
        n, g = self._max_steps - self.steps, self._lost_gamma
        return float(n) if g == 1.0 else (1.0 - g**n) / (1.0 - g)


def register_env() -> None:
    """Register ENV_ID with Gymnasium (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="blurnav.trainer.env:BlurNavEnv")


register_env()
