"""The simulated robot in its world: pymunk physics, wheel encoders, downward camera, obstacle stop.

Frames: world frame (x, y, theta), robot frame with x forward from the wheel-axis centre, y left.
One `World` is one episode. Per control tick the caller reads `sense()`, then calls `step()`.
"""

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from blurnav.sim.blur import detection_probability
from blurnav.sim.landmarks import LandmarkMap, draw_landmarks
from blurnav.sim.params import BlurParams, RobotParams, WorldParams
from blurnav.sim.scenario import Scenario

__all__ = ["Observation", "Readings", "World"]

_WALL = 0b01
_ROBOT = 0b10


_SET_VELOCITY = pymunk.Body.velocity.fset
_SET_ANGULAR_VELOCITY = pymunk.Body.angular_velocity.fset


@dataclass(frozen=True)
class Observation:
    """Detections of one camera frame: N rows of (map x, map y, range m, bearing rad).

    Range and bearing are in the robot frame; rows are sorted nearest first.
    """

    rows: np.ndarray

    def __len__(self) -> int:
        return len(self.rows)


@dataclass(frozen=True)
class Readings:
    """What the robot's sensors report at one control tick."""

    t: float
    """Simulated time, s."""
    odometry: tuple[float, float]
    """Left and right wheel travel since the previous tick, m (rim travel at the nominal size;
    the encoders' count-to-metre scale is folded in)."""
    observation: Observation
    stopped: bool
    """The obstacle stop is blocking forward motion."""


class World:
    """A differential-drive robot in a pymunk space, for one episode drawn from `seed`.

    The seed fixes, in this order from one stream: the landmarks, the sign of the systematic yaw
    error and the true initial pose; so every policy evaluated with the same seed meets the same
    world. Wheel slip and camera noise use two further streams spawned from the same seed.
    """

    def __init__(
        self,
        world: WorldParams,
        blur: BlurParams,
        robot: RobotParams,
        scenario: Scenario,
        seed: int,
    ):
        self.p, self.blur, self.robot, self.scenario = world, blur, robot, scenario
        world_ss, motion_ss, camera_ss = np.random.SeedSequence(seed).spawn(3)
        world_rng = np.random.default_rng(world_ss)
        self._motion_rng = np.random.default_rng(motion_ss)
        self._camera_rng = np.random.default_rng(camera_ss)

        self.landmarks = LandmarkMap(
            draw_landmarks(scenario.mapped, world.landmark_density, world_rng)
        )
        self.yaw_sign = 1.0 if world_rng.random() < 0.5 else -1.0
        # A tyre effectively smaller on one side: reported straight travel turns the robot by
        # yaw_sign * yaw_error per metre, and the translation itself is unbiased.
        e = robot.wheel_base * math.radians(world.yaw_error_deg_per_m)
        self.wheel_scale = (1.0 - self.yaw_sign * e / 2.0, 1.0 + self.yaw_sign * e / 2.0)
        x0, y0, th0 = scenario.start
        dx, dy, dth = world_rng.normal(
            0.0, [world.init_xy_std, world.init_xy_std, world.init_theta_std]
        )

        self.space = pymunk.Space()
        for a, b in scenario.walls:
            seg = pymunk.Segment(self.space.static_body, a, b, 0.01)
            seg.filter = pymunk.ShapeFilter(categories=_WALL)
            self.space.add(seg)
        moment = pymunk.moment_for_box(robot.mass, (robot.length, robot.width))
        self.body = pymunk.Body(robot.mass, moment)
        self.body.position = (x0 + dx, y0 + dy)
        self.body.angle = th0 + dth
        shape = pymunk.Poly.create_box(self.body, (robot.length, robot.width))
        shape.filter = pymunk.ShapeFilter(categories=_ROBOT, mask=_WALL)
        self.space.add(self.body, shape)
        self._wall_filter = pymunk.ShapeFilter(mask=_WALL)
        # half the side of a square around the centre that holds the camera footprint
        self._view_half = math.hypot(
            robot.camera_offset + robot.camera_depth / 2, robot.camera_width / 2
        )

        self.t = 0.0
        self.wheel_speed = (0.0, 0.0)  # rim speed at the nominal radius, m/s (left, right)
        self._odometry = (0.0, 0.0)
        self._hold_left = 0.0
        self._blocked_prev = False
        self._pushed_s = 0.0  # s, pushing at a wall since the last stop reaction ended
        self.stops = 0
        self.distance_travelled = 0.0

    # --- state -------------------------------------------------------------------------------
    @property
    def pose(self) -> np.ndarray:
        """True pose (x, y, theta), world frame; theta wrapped to [-pi, pi)."""
        return np.array(self._pose())

    def _pose(self) -> tuple[float, float, float]:
        # the pose as Python floats, for the per-tick sensors (no array built three times a tick)
        x, y = self.body.position
        th = (self.body.angle + math.pi) % (2.0 * math.pi) - math.pi
        return x, y, th

    def body_velocity(self) -> tuple[float, float]:
        """True forward speed v (m/s, robot frame) and yaw rate omega (rad/s)."""
        vx, vy = self.body.velocity
        th = self.body.angle
        return vx * math.cos(th) + vy * math.sin(th), self.body.angular_velocity

    def camera_speed(self) -> float:
        """True speed of the camera footprint centre: |(v, a*omega)| in the robot frame, m/s."""
        v, w = self.body_velocity()
        return math.hypot(v, self.robot.camera_offset * w)

    def at_goal(self) -> bool:
        gx, gy = self.scenario.waypoints[-1]
        x, y, _ = self._pose()
        return math.hypot(gx - x, gy - y) <= self.p.goal_threshold

    def lost(self) -> bool:
        """Outdoors only: the robot has left the mapped area by more than world.lost_margin."""
        if not self.scenario.leaving_map_fails:
            return False
        x, y, _ = self._pose()
        return self.scenario.distance_outside_map(x, y) > self.p.lost_margin

    def ended(self) -> str | None:
        """'goal' or 'lost' when the episode is over by the world's state, else None (the
        timeout is the caller's)."""
        if self.at_goal():
            return "goal"
        return "lost" if self.lost() else None

    # --- sensors -----------------------------------------------------------------------------
    def sense(self) -> Readings:
        """Encoder travel since the last tick and one camera frame taken now."""
        return Readings(
            t=self.t,
            odometry=self._odometry,
            observation=self._camera_frame(),
            stopped=self._hold_left > 0.0,
        )

    def _camera_frame(self) -> Observation:
        r = self.robot
        x, y, th = self._pose()
        c, s = math.cos(th), math.sin(th)
        half = self._view_half
        idx = self.landmarks.in_box(x - half, y - half, x + half, y + half)
        if len(idx) == 0:
            return Observation(np.empty((0, 4)))
        lm = self.landmarks.positions[idx]
        dx, dy = lm[:, 0] - x, lm[:, 1] - y
        fx, fy = c * dx + s * dy, -s * dx + c * dy  # robot frame
        in_view = (np.abs(fx - r.camera_offset) <= r.camera_depth / 2) & (
            np.abs(fy) <= r.camera_width / 2
        )
        lm, fx, fy = lm[in_view], fx[in_view], fy[in_view]
        n = len(lm)
        # fixed draws per landmark in view: one uniform, two normals, whatever the outcome
        u = self._camera_rng.random(n)
        noise = self._camera_rng.normal(0.0, 1.0, size=(n, 2))
        detected = u < detection_probability(self.camera_speed(), self.blur)
        rows = np.empty((n, 4))
        rows[:, :2] = lm
        rows[:, 2] = np.hypot(fx, fy) + self.p.range_std * noise[:, 0]
        rows[:, 3] = np.arctan2(fy, fx) + self.p.bearing_std * noise[:, 1]
        rows = rows[detected]
        if self.p.mismatch_rate > 0.0 and len(rows):
            # a wrong data association: the map position of another, random landmark
            wrong = self._camera_rng.random(len(rows)) < self.p.mismatch_rate
            other = self._camera_rng.integers(0, len(self.landmarks), size=len(rows))
            rows[wrong, :2] = self.landmarks.positions[other[wrong]]
        if len(rows) < 2:
            return Observation(rows)  # already sorted
        return Observation(rows[np.argsort(rows[:, 2], kind="stable")])

    def forward_blocked(self) -> bool:
        """Laser-like check: a wall within stop_distance of the front edge, and the heading has a
        component toward it. Only motion toward a wall is blocked, so a robot that has turned
        away from the wall it touched drives on.
        """
        r = self.robot
        x, y, th = self._pose()
        filt = self._wall_filter
        hl, hw = r.length / 2, r.width / 2
        # Every probe point lies within hypot(hl, hw) of the centre: with no wall that near the
        # centre plus stop_distance, no probe can find one (one query a tick instead of five).
        reach = math.hypot(hl, hw) + self.p.stop_distance + 1e-6
        if self.space.point_query_nearest((x, y), reach, filt) is None:
            return False
        c, s = math.cos(th), math.sin(th)
        for oy in (-hw, -hw / 2, 0.0, hw / 2, hw):
            front = (x + c * hl - s * oy, y + s * hl + c * oy)
            hit = self.space.point_query_nearest(front, self.p.stop_distance, filt)
            if hit is None:
                continue
            gx, gy = hit.gradient  # points away from the wall
            if -(c * gx + s * gy) > 0.0:
                return True
        return False

    # --- actuation ---------------------------------------------------------------------------
    def step(self, v_left: float, v_right: float) -> None:
        """Advance one control period with the commanded wheel rim speeds (m/s, nominal radius)."""
        if not (math.isfinite(v_left) and math.isfinite(v_right)):
            raise ValueError(f"wheel command must be finite, got ({v_left!r}, {v_right!r})")
        p, r = self.p, self.robot
        vmax = r.max_wheel_speed
        # Python floats, not arrays of two: the same IEEE operations without numpy's call cost
        cmd_l, cmd_r = min(max(v_left, -vmax), vmax), min(max(v_right, -vmax), vmax)

        v_cmd = 0.5 * (cmd_l + cmd_r)
        blocked = self.forward_blocked()
        pushing = blocked and v_cmd > 0.0
        if pushing and self._hold_left <= 0.0:
            if not self._blocked_prev:
                self.stops += 1
                self._hold_left = p.stop_hold_s
            elif p.stop_refire_s > 0.0:
                # pushed at the wall for stop_refire_s since the reaction ended: it fires again
                if self._pushed_s >= p.stop_refire_s - 1e-9:
                    self.stops += 1
                    self._hold_left = p.stop_hold_s
                else:
                    self._pushed_s += p.dt
        if not pushing or self._hold_left > 0.0:
            self._pushed_s = 0.0
        self._blocked_prev = pushing
        if self._hold_left > 0.0:
            # the stop reaction owns the motors: back off straight, slowly
            cmd_l = cmd_r = -p.stop_backoff_speed
        elif blocked and v_cmd > 0.0:
            # toward a wall: forward motion removed, rotation kept
            half_diff = 0.5 * (cmd_r - cmd_l)
            cmd_l, cmd_r = -half_diff, half_diff
        self._hold_left = max(0.0, self._hold_left - p.dt)

        # wheel slip for this tick: relative and additive, per wheel
        rel = self._motion_rng.normal(0.0, p.wheel_slip_rel, size=2)
        add = self._motion_rng.normal(0.0, p.wheel_slip_abs, size=2)

        h = p.dt / p.substeps
        dv_max, dw_max = r.max_accel * h, r.max_rot_accel * h
        b = r.wheel_base
        v_cmd, w_cmd = 0.5 * (cmd_l + cmd_r), (cmd_r - cmd_l) / b
        wl, wr = self.wheel_speed
        scale_l, scale_r = self.wheel_scale
        slip_l, slip_r = 1.0 + float(rel[0]), 1.0 + float(rel[1])
        add_l, add_r = float(add[0]) / p.dt, float(add[1]) / p.dt
        travel_l = travel_r = 0.0
        body, space = self.body, self.space
        # the property setters themselves (pymunk's public Body properties), without the
        # attribute hook of its typing mixin on every assignment, twenty times a tick
        set_velocity, set_rate = _SET_VELOCITY, _SET_ANGULAR_VELOCITY
        bx, by = body.position
        for _ in range(p.substeps):
            # the drive limits translational and rotational acceleration separately (as a
            # Pioneer's firmware does); limiting each wheel alone would distort the curvature
            v_now = 0.5 * (wl + wr)
            w_now = (wr - wl) / b
            v_now += min(dv_max, max(-dv_max, v_cmd - v_now))
            w_now += min(dw_max, max(-dw_max, w_cmd - w_now))
            wl, wr = v_now - 0.5 * w_now * b, v_now + 0.5 * w_now * b
            travel_l += wl * h
            travel_r += wr * h
            contact_l = wl * scale_l * slip_l + add_l
            contact_r = wr * scale_r * slip_r + add_r
            v = 0.5 * (contact_l + contact_r)
            w = (contact_r - contact_l) / b
            th = body.angle
            set_velocity(body, (v * math.cos(th), v * math.sin(th)))
            set_rate(body, w)
            space.step(h)
            ax, ay = body.position
            self.distance_travelled += math.sqrt((ax - bx) ** 2 + (ay - by) ** 2)
            bx, by = ax, ay
        self.wheel_speed = (wl, wr)
        self._odometry = (travel_l, travel_r)
        self.t += p.dt
