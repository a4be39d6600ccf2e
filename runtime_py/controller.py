"""The steering controller of section 3.1, with the camera-speed rule."""

import math
from typing import NamedTuple

from blurnav.runtime_py.features import bearing_distance
from blurnav.runtime_py.params import ControllerParams, RobotGeometry

__all__ = ["WheelCommand", "steer", "steer_target"]


class WheelCommand(NamedTuple):
    """One tick's wheel command (immutable; every tick makes one)."""

    v: float
    """Forward speed of the wheel-axis centre, m/s."""
    omega: float
    """Yaw rate, rad/s (positive turns left)."""
    v_left: float
    """Left wheel rim speed, m/s."""
    v_right: float
    """Right wheel rim speed, m/s."""


def steer(
    phi: float,
    d: float,
    v_target: float,
    final_goal: bool,
    ctl: ControllerParams,
    geo: RobotGeometry,
) -> WheelCommand:
    """Drive toward the goal so that the camera moves at `v_target` (m/s).

    - On the final goal, within hold_radius of it (by the estimate): hold still.
    - |phi| >= pi/2, or the goal inside the tightest turning circle (radius
      rho = v_target / max_turn_rate: reachable by an arc only if d > 2 rho |sin phi|; without this
      rule the robot orbits a goal closer than rho): v = 0, turn toward the goal. The camera,
      `camera_offset` ahead of the axis, then moves at a*|omega|, so |omega| = v_target / a
      (capped at max_turn_rate).
    - otherwise: omega_des = k*phi (capped), and (v_target, omega_des) are scaled together by
      s = v_target / |(v_target, a*omega_des)|, so the camera speed |(v, a*omega)| is v_target.
    Wheel speeds v -/+ omega*b/2 are scaled down together if one exceeds max_wheel_speed.
    """
    if not (math.isfinite(phi) and math.isfinite(d) and math.isfinite(v_target)):
        raise ValueError(f"controller inputs must be finite: phi={phi!r} d={d!r} v={v_target!r}")
    if v_target < 0.0:
        raise ValueError(f"target velocity must be >= 0, got {v_target!r}")
    a = geo.camera_offset
    if final_goal and d <= ctl.hold_radius:
        v = omega = 0.0
    elif abs(phi) >= math.pi / 2 or d < 2.0 * (v_target / ctl.max_turn_rate) * abs(math.sin(phi)):
        v = 0.0
        rate = v_target / a if a > 0.0 else ctl.max_turn_rate
        omega = math.copysign(min(ctl.max_turn_rate, rate), phi)
    else:
        omega_des = max(-ctl.max_turn_rate, min(ctl.max_turn_rate, ctl.k_heading * phi))
        norm = math.hypot(v_target, a * omega_des)
        s = v_target / norm if norm > 0.0 else 0.0
        v, omega = s * v_target, s * omega_des
    half = 0.5 * omega * geo.wheel_base
    vl, vr = v - half, v + half
    peak = max(abs(vl), abs(vr))
    if peak > geo.max_wheel_speed:
        k = geo.max_wheel_speed / peak
        v, omega, vl, vr = v * k, omega * k, vl * k, vr * k
    return WheelCommand(v=v, omega=omega, v_left=vl, v_right=vr)


def steer_target(
    x, start: tuple[float, float], goal: tuple[float, float], lookahead: float
) -> tuple[float, float]:
    """Bearing (rad, as eq. 8) and distance (m) from the pose estimate x = (x, y, theta) of the
    point the robot steers at: on its leg, the line from `start` to `goal`, `lookahead` metres
    ahead of x's projection onto it; the goal itself once that point passes it, or for a leg of
    no length. Steering at it brings the robot back to the leg's line within about `lookahead`
    of travel, where steering at the goal lets a heading error carry it sideways over the whole
    leg. nav_runtime_step (runtime_c/src/nav_runtime.c) computes the same."""
    if not (lookahead >= 0.0 and math.isfinite(lookahead)):
        raise ValueError(f"lookahead must be finite and >= 0, got {lookahead!r}")
    ux, uy = goal[0] - start[0], goal[1] - start[1]
    l2 = ux * ux + uy * uy
    tx, ty = goal
    if l2 > 0.0:
        t = ((x[0] - start[0]) * ux + (x[1] - start[1]) * uy) / l2 + lookahead / math.sqrt(l2)
        if t < 1.0:
            tx, ty = start[0] + t * ux, start[1] + t * uy
    return bearing_distance(x, (tx, ty))
