"""Parameters of the onboard runtime (sections [filter], [controller], [policy], and the robot's
geometry from [robot]). Each field's metadata gives its valid range; `trainer.config` checks it."""

from dataclasses import dataclass, field

__all__ = ["ControllerParams", "FilterParams", "PolicyParams", "RobotGeometry"]

NONNEG = {"min": 0.0}


@dataclass(frozen=True)
class FilterParams:
    alpha: float = field(metadata={"min": 1e-3, "max": 1.0})
    """Spread of the Merwe scaled sigma points."""
    beta: float = field(metadata={**NONNEG, "max": 10.0})
    """Prior-distribution term of the sigma-point weights (2 is optimal for Gaussians)."""
    kappa: float = field(metadata={**NONNEG, "max": 10.0})
    """Secondary scaling of the sigma points."""
    wheel_noise_rel: float = field(metadata={**NONNEG, "max": 1.0})
    """Std of each wheel's travel per tick, relative to the travel."""
    wheel_noise_abs: float = field(metadata={**NONNEG, "max": 0.1})
    """Additive std of each wheel's travel per tick, m."""
    yaw_noise_per_m: float = field(metadata={**NONNEG, "max": 10.0})
    """Extra heading random walk, rad / sqrt(m of translation)."""
    range_std: float = field(metadata={"min": 1e-4, "max": 1.0})
    """Std of the range measurement, m."""
    bearing_std: float = field(metadata={"min": 1e-5, "max": 3.1416})
    """Std of the bearing measurement, rad."""
    max_observations: int = field(metadata={"min": 1, "max": 16})
    """Landmarks fused per camera frame, nearest (by measured range) first."""
    gate_chi2: float = field(metadata={**NONNEG, "max": 1000.0})
    """Mahalanobis gate per landmark (chi-square, 2 dof); 0 disables it."""
    recover_frames: int = field(metadata={"min": 0, "max": 1000})
    """Camera frames in a row in which the gate refused every detected landmark, after which the
    filter re-localizes from the frame alone (a recovery); 0 disables it."""
    recover_std_xy: float = field(metadata={"min": 1e-3, "max": 10.0})
    """Std of each position coordinate after a recovery, m."""
    recover_std_theta: float = field(metadata={"min": 1e-4, "max": 3.1416})
    """Std of the heading after a recovery, rad."""


@dataclass(frozen=True)
class ControllerParams:
    k_heading: float = field(metadata={"min": 1e-3, "max": 100.0})
    """Turn-rate gain before the camera-speed scaling, 1/s: omega = k * phi."""
    max_turn_rate: float = field(metadata={"min": 1e-2, "max": 100.0})
    """rad/s"""
    waypoint_reach: float = field(metadata={"min": 1e-2, "max": 10.0})
    """The next waypoint becomes the goal when the estimate is this close, m."""
    hold_radius: float = field(metadata={**NONNEG, "max": 10.0})
    """On the final waypoint the robot holds still when the estimate is this close, m."""
    lookahead: float = field(metadata={**NONNEG, "max": 100.0})
    """The robot steers at the point of its leg (the line from the last waypoint, or the start,
    to the goal) this far ahead of its estimate's projection onto it, the goal once that point
    passes it, m; 0 steers at the goal itself (sec. 3.1)."""


@dataclass(frozen=True)
class PolicyParams:
    actions: tuple[float, ...] = field(metadata={"min": 1e-3, "max": 10.0})
    """The action set A: target velocities of the camera, m/s."""
    decision_period: float = field(metadata={"min": 1e-3, "max": 60.0})
    """The policy re-chooses the target velocity this often, s (a multiple of world.dt)."""
    dual_low: float = field(metadata={"min": 1e-3, "max": 10.0})
    """Dual-mode controller: velocity while the entropy is above its threshold, m/s."""
    dual_high: float = field(metadata={"min": 1e-3, "max": 10.0})
    """Dual-mode controller: velocity otherwise, m/s."""


@dataclass(frozen=True)
class RobotGeometry:
    """What the onboard runtime knows of the robot (nominal values)."""

    wheel_base: float = field(metadata={"min": 0.05, "max": 10.0})
    """m"""
    camera_offset: float = field(metadata=NONNEG)
    """Camera footprint centre ahead of the wheel axis, m."""
    max_wheel_speed: float = field(metadata={"min": 0.01, "max": 10.0})
    """m/s at the rim"""
