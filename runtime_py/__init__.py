"""The robot's onboard brain: pose UKF, features, controller, frozen policies.

The names below are imported on first use (PEP 562), so a command that needs only the
parameters or the C runtime does not pay for the Python filter's imports (filterpy)."""

import importlib

_EXPORTS = {
    "WheelCommand": "controller",
    "steer": "controller",
    "Features": "features",
    "compute_features": "features",
    "pose_entropy": "features",
    "wrap_angle": "features",
    "Navigator": "navigator",
    "NavOutput": "navigator",
    "ControllerParams": "params",
    "FilterParams": "params",
    "PolicyParams": "params",
    "RobotGeometry": "params",
    "ConstantPolicy": "policies",
    "DualModePolicy": "policies",
    "Policy": "policies",
    "PolicyError": "policies",
    "parse_policy": "policies",
    "PoseUKF": "ukf",
    "SensorError": "ukf",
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
