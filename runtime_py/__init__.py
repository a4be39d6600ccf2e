"""The robot's onboard brain: pose UKF, features, controller, frozen policies."""

from blurnav.runtime_py.controller import WheelCommand, steer
from blurnav.runtime_py.features import Features, compute_features, pose_entropy, wrap_angle
from blurnav.runtime_py.navigator import Navigator, NavOutput
from blurnav.runtime_py.params import ControllerParams, FilterParams, PolicyParams, RobotGeometry
from blurnav.runtime_py.policies import (
    ConstantPolicy,
    DualModePolicy,
    Policy,
    PolicyError,
    parse_policy,
)
from blurnav.runtime_py.ukf import PoseUKF, SensorError

__all__ = [
    "ConstantPolicy",
    "ControllerParams",
    "DualModePolicy",
    "Features",
    "FilterParams",
    "NavOutput",
    "Navigator",
    "Policy",
    "PolicyError",
    "PolicyParams",
    "PoseUKF",
    "RobotGeometry",
    "SensorError",
    "WheelCommand",
    "compute_features",
    "parse_policy",
    "pose_entropy",
    "steer",
    "wrap_angle",
]
