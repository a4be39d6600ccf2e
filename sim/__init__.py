"""The simulated world: physics, sensors and scenarios. Knows nothing of estimation or learning."""

from blurnav.sim.blur import detection_probability
from blurnav.sim.params import BlurParams, RobotParams, WorldParams
from blurnav.sim.scenario import Scenario, ScenarioError, load_scenario
from blurnav.sim.world import Observation, Readings, World

__all__ = [
    "BlurParams",
    "Observation",
    "Readings",
    "RobotParams",
    "Scenario",
    "ScenarioError",
    "World",
    "WorldParams",
    "detection_probability",
    "load_scenario",
]
