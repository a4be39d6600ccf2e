"""The simulated world: physics, sensors and scenarios. Knows nothing of estimation or learning.
Names are imported on first use (PEP 562): loading a scenario does not load the physics."""

import importlib

_EXPORTS = {
    "detection_probability": "blur",
    "BlurParams": "params",
    "RobotParams": "params",
    "WorldParams": "params",
    "Scenario": "scenario",
    "ScenarioError": "scenario",
    "load_scenario": "scenario",
    "Observation": "world",
    "Readings": "world",
    "World": "world",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
