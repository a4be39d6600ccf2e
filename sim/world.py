"""The simulated robot in its world: pymunk physics, wheel encoders, downward camera, obstacle stop.

Frames: world frame (x, y, theta), robot frame with x forward from the wheel-axis centre, y left.
One `World` is one episode. Per control tick the caller reads `sense()`, then calls `step()`.
The work of a tick around the physics (the substeps, the obstacle probe, the camera footprint)
runs in C (sim/tick.py, sim/csrc); sim/reference.py is the same tick in Python alone.
"""

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import pymunk

from blurnav.sim.blur import detection_probability
from blurnav.sim.landmarks import LandmarkMap, draw_landmarks
from blurnav.sim.params import BlurParams, RobotParams, WorldParams
from blurnav.sim.scenario import Scenario
from blurnav.sim.tick import WorldTick

__all__ = ["Observation", "Readings", "World"]

_WALL = 0b01
_ROBOT = 0b10
_SLIP_BLOCK = 128  # ticks of wheel slip drawn at once (World._slip)


@dataclass(frozen=True)
class Observation:
    """Detections of one camera frame: N rows of (map x, map y, range m, bearing rad).

    Range and bearing are in the robot frame; rows are sorted nearest first.
    """

    rows: np.ndarray

    def __len__(self) -> int:
        return len(self.rows)


class Readings(NamedTuple):
    """What the robot's sensors report at one control tick (immutable; every tick makes one)."""

    t: float
    """Simulated time, s."""
    odometry: tuple[float, float]
    """Left and right wheel travel since the previous tick, m (rim travel at the nominal size;
    the encoders' count-to-metre scale is folded in)."""
    observation: Observation
    stopped: bool
    """The obstacle stop is blocking forward motion."""


class _CState:
    """A World attribute kept in the C tick's struct (sim_world_t): one field, or a pair of
    fields read and written as a tuple (left, right)."""

    def __init__(self, *fields: str, doc: str):
        self.fields, self.__doc__ = fields, doc

    def __get__(self, world, owner=None):
        if world is None:
            return self
        c = world._tick.c
        if len(self.fields) == 1:
            return getattr(c, self.fields[0])
        return tuple(getattr(c, f) for f in self.fields)

    def __set__(self, world, value) -> None:
        c = world._tick.c
        if len(self.fields) == 1:
            setattr(c, self.fields[0], value)
        else:
            for f, v in zip(self.fields, value, strict=True):
                setattr(c, f, v)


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
        self._slip_z: list[float] = []  # standard normals of the wheel slip, drawn ahead
        self._slip_next = 0
        self._camera_rng = np.random.default_rng(camera_ss)

        density = scenario.landmark_density
        if density is None:  # the scenario does not fix it: the config's
            density = world.landmark_density
        self.landmarks = LandmarkMap(draw_landmarks(scenario.mapped, density, world_rng))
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
        # every front probe of the obstacle stop lies within this of the centre
        self._reach = math.hypot(robot.length / 2, robot.width / 2) + world.stop_distance + 1e-6

        # the episode's state (time, wheel speeds, odometry, the obstacle stop's, the path
        # length) lives in the C tick's struct: the _CState attributes below read and write it
        self._tick = WorldTick(self)
        self.frame_speed = 0.0
        """The camera footprint's speed at the last frame, m/s (what the blur model reads)."""
        self.in_view = 0
        """Landmarks in the camera's footprint at the last frame, detected or not."""

    # --- state -------------------------------------------------------------------------------
    t = _CState("t", doc="Simulated time, s.")
    stops = _CState("stops", doc="Obstacle stops so far.")
    wheel_speed = _CState("wheel_l", "wheel_r", doc="Rim speeds at the nominal radius, m/s.")
    _odometry = _CState("travel_l", "travel_r", doc="Encoder travel of the last period, m.")
    distance_travelled = _CState("distance", doc="Length of the true path so far, m.")
    _hold_left = _CState("hold_left", doc="s left of the obstacle stop's reaction.")
    _pushed_s = _CState("pushed_s", doc="s pushing at a wall since the last reaction ended.")
    _blocked_prev = _CState("blocked_prev", doc="The last period pushed at a wall (0 or 1).")

    @property
    def pose(self) -> np.ndarray:
        """True pose (x, y, theta), world frame; theta wrapped to [-pi, pi)."""
        return np.array(self._pose())

    def _pose(self) -> tuple[float, float, float]:
        # the pose as Python floats, theta wrapped as (theta + pi) % 2 pi - pi (in C)
        c = self._tick.c
        self._tick.lib.sim_pose(c)
        return c.x, c.y, c.th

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
        # C: the footprint's landmarks; here: the draws, the bearings, the blur model
        tick = self._tick
        n = tick.lib.sim_view(tick.c)
        speed = math.hypot(tick.c.v, self.robot.camera_offset * tick.c.w)
        self.frame_speed, self.in_view = speed, max(n, 0)
        if n < 0:
            if n == -1:  # no landmark in the cells around the footprint: nothing drawn
                return Observation(np.empty((0, 4)))
            if n == -2:
                raise ValueError(f"the true pose is not finite: {self._pose()}")
            raise RuntimeError(f"more than {tick.capacity} landmarks in the camera's view")
        # fixed draws per landmark in view: one uniform, two normals, whatever the outcome
        rng = self._camera_rng
        u, noise, fy, fx, bearing = tick.views(n)
        rng.random(out=u)
        rng.standard_normal(out=noise)
        np.arctan2(fy, fx, out=bearing)
        p_detect = detection_probability(speed, self.blur)
        mismatch = self.p.mismatch_rate > 0.0
        m = tick.lib.sim_detect(
            tick.c, n, p_detect, self.p.range_std, self.p.bearing_std, not mismatch
        )
        rows = tick.rows[:m].copy()
        if mismatch and m:
            # a wrong data association: the map position of another, random landmark
            wrong = rng.random(m) < self.p.mismatch_rate
            other = rng.integers(0, len(self.landmarks), size=m)
            rows[wrong, :2] = self.landmarks.positions[other[wrong]]
            if m >= 2:
                rows = rows[np.argsort(rows[:, 2], kind="stable")]
        return Observation(rows)

    def forward_blocked(self) -> bool:
        """Laser-like check: a wall within stop_distance of the front edge, and the heading has a
        component toward it. Only motion toward a wall is blocked, so a robot that has turned
        away from the wall it touched drives on.

        Five probe points along the front edge; every one lies within `_reach` of the centre,
        so with no wall that near the centre one query answers (sim/csrc/world_tick.c).
        """
        return bool(self._tick.lib.sim_forward_blocked(self._tick.c))

    # --- actuation ---------------------------------------------------------------------------
    def step(self, v_left: float, v_right: float) -> None:
        """Advance one control period with the commanded wheel rim speeds (m/s, nominal radius):
        clamped to the drive's limit; the obstacle stop, where a wall is ahead (a stop reaction
        backs off straight for stop_hold_s; pushing on, it fires again after stop_refire_s
        when that is > 0; toward a wall the forward motion is removed, the rotation kept); the
        physics substeps with this tick's wheel slip (sim/csrc/world_tick.c: sim_step; the
        same step in Python: sim/reference.py)."""
        if not (math.isfinite(v_left) and math.isfinite(v_right)):
            raise ValueError(f"wheel command must be finite, got ({v_left!r}, {v_right!r})")
        rel_l, rel_r, add_l, add_r = self._slip()
        tick = self._tick
        tick.lib.sim_step(tick.c, v_left, v_right, rel_l, rel_r, add_l, add_r)

    def _slip(self) -> tuple[float, float, float, float]:
        """This tick's wheel slip: relative (left, right), then additive (left, right).

        The values of two `normal(0, std, size=2)` draws per tick of the motion stream, which
        draws nothing else: numpy computes such a draw as 0 + std * z from one standard normal
        z, and here the z of _SLIP_BLOCK ticks are drawn at once, in the same order
        (tests/test_world.py checks the identity)."""
        i, z = self._slip_next, self._slip_z
        if i == len(z):
            z = self._slip_z = self._motion_rng.standard_normal(4 * _SLIP_BLOCK).tolist()
            i = 0
        self._slip_next = i + 4
        rel, add = self.p.wheel_slip_rel, self.p.wheel_slip_abs
        return 0.0 + rel * z[i], 0.0 + rel * z[i + 1], 0.0 + add * z[i + 2], 0.0 + add * z[i + 3]
