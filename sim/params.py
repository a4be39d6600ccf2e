"""Parameters of the simulated world and robot (section [world], [blur], [robot] of the config).

Each field's metadata gives its valid range; `blurnav.trainer.config` checks it on load.
Units: m, s, rad, kg unless the name says otherwise.
"""

from dataclasses import dataclass, field

__all__ = ["BlurParams", "RobotParams", "WorldParams"]

NONNEG = {"min": 0.0}


@dataclass(frozen=True)
class WorldParams:
    dt: float = field(metadata={"min": 1e-3, "max": 1.0})
    """Control and camera period, s."""
    substeps: int = field(metadata={"min": 1, "max": 1000})
    """Physics substeps per control period."""
    landmark_density: float = field(metadata={"min": 1e-3, "max": 1000.0})
    """Floor landmarks per m^2, drawn uniformly over the mapped area every episode."""
    yaw_error_deg_per_m: float = field(metadata={"min": 0.0, "max": 90.0})
    """Systematic yaw error, degrees per metre of translation; its sign is random per episode."""
    wheel_slip_rel: float = field(metadata={**NONNEG, "max": 1.0})
    """Std of each wheel's travel error per tick, relative to the travel."""
    wheel_slip_abs: float = field(metadata={**NONNEG, "max": 0.1})
    """Additive std of each wheel's travel error per tick, m."""
    range_std: float = field(metadata={**NONNEG, "max": 1.0})
    """Std of the measured landmark range, m."""
    bearing_std: float = field(metadata={**NONNEG, "max": 3.1416})
    """Std of the measured landmark bearing, rad."""
    init_xy_std: float = field(metadata={**NONNEG, "max": 10.0})
    """Std of the true initial position around the nominal start, m."""
    init_theta_std: float = field(metadata={**NONNEG, "max": 3.1416})
    """Std of the true initial heading around the nominal start, rad."""
    stop_distance: float = field(metadata={"min": 1e-3, "max": 10.0})
    """The obstacle stop triggers when a wall is this close ahead of the robot's front, m."""
    stop_hold_s: float = field(metadata={**NONNEG, "max": 60.0})
    """How long the reaction to an obstacle stop owns the motors, s."""
    stop_backoff_speed: float = field(metadata={**NONNEG, "max": 5.0})
    """During that time the robot backs off straight at this speed, m/s."""
    stop_refire_s: float = field(metadata={**NONNEG, "max": 60.0})
    """A robot blocked this long after the reaction has ended, and still driving forward, gets
    the stop again (another hold and back-off), s. 0: the stop fires once per blocked spell, so
    a robot whose estimate keeps it heading into the wall never moves again."""
    goal_threshold: float = field(metadata={"min": 1e-2, "max": 10.0})
    """The episode succeeds when the true position is this close to the final waypoint, m."""
    lost_margin: float = field(metadata={**NONNEG, "max": 100.0})
    """Outdoors: leaving the mapped area by more than this ends the episode, m."""
    mismatch_rate: float = field(metadata={"min": 0.0, "max": 1.0})
    """Fraction of detections reported with a wrong map position (a wrong descriptor match)."""


@dataclass(frozen=True)
class BlurParams:
    """Eq. 13: p(z|v) = s1 * (1 - 1 / (1 + exp(-s2 v + s3))) + s4."""

    s1: float = field(metadata={**NONNEG, "max": 10.0})
    s2: float = field(metadata={**NONNEG, "max": 1000.0})
    s3: float = field(metadata={"min": -1000.0, "max": 1000.0})
    s4: float = field(metadata={**NONNEG, "max": 1.0})


@dataclass(frozen=True)
class RobotParams:
    mass: float = field(metadata={"min": 0.1, "max": 10000.0})
    """kg"""
    length: float = field(metadata={"min": 0.05, "max": 10.0})
    """Body extent along x (forward), m; the wheel axis is at the body centre."""
    width: float = field(metadata={"min": 0.05, "max": 10.0})
    """Body extent along y, m."""
    wheel_base: float = field(metadata={"min": 0.05, "max": 10.0})
    """Distance between the two wheel contact points, m."""
    max_wheel_speed: float = field(metadata={"min": 0.01, "max": 10.0})
    """Wheel rim speed limit, m/s."""
    max_accel: float = field(metadata={"min": 0.01, "max": 100.0})
    """Translational acceleration limit, m/s^2."""
    max_rot_accel: float = field(metadata={"min": 0.01, "max": 1000.0})
    """Rotational acceleration limit, rad/s^2."""
    camera_offset: float = field(metadata={**NONNEG, "max": 10.0})
    """Centre of the camera footprint ahead of the wheel axis, m."""
    camera_depth: float = field(metadata={"min": 0.01, "max": 10.0})
    """Footprint extent along the robot's x axis, m."""
    camera_width: float = field(metadata={"min": 0.01, "max": 10.0})
    """Footprint extent along the robot's y axis, m."""
