"""The world's tick in Python alone: the reference the C tick of sim/world.py reproduces.

`ReferenceWorld` is a `World` whose pose, obstacle probe, camera frame and step (the obstacle
stop, the substeps) are the Python (pymunk's wrappers, numpy per frame) that the C in sim/csrc
repeats operation for operation. `make bench` times the two side by side;
tests/test_world_tick.py holds them to bit-identical steps. Nothing else uses it.
"""

import math

import numpy as np
import pymunk

from blurnav.sim.blur import detection_probability
from blurnav.sim.world import Observation, World

__all__ = ["ReferenceWorld"]

# the property setters themselves, without the attribute hook of pymunk's typing mixin
_SET_VELOCITY = pymunk.Body.velocity.fset
_SET_ANGULAR_VELOCITY = pymunk.Body.angular_velocity.fset


class ReferenceWorld(World):
    """A World ticked by Python alone (same draws, same arithmetic, no C)."""

    def _pose(self) -> tuple[float, float, float]:
        x, y = self.body.position
        th = (self.body.angle + math.pi) % (2.0 * math.pi) - math.pi
        return x, y, th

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
        rows = rows[detected & (rows[:, 2] >= 0.0)]  # a negative distance is not reported
        if self.p.mismatch_rate > 0.0 and len(rows):
            # a wrong data association: the map position of another, random landmark
            wrong = self._camera_rng.random(len(rows)) < self.p.mismatch_rate
            other = self._camera_rng.integers(0, len(self.landmarks), size=len(rows))
            rows[wrong, :2] = self.landmarks.positions[other[wrong]]
        if len(rows) < 2:
            return Observation(rows)  # already sorted
        return Observation(rows[np.argsort(rows[:, 2], kind="stable")])

    def forward_blocked(self) -> bool:
        r = self.robot
        x, y, th = self._pose()
        filt = self._wall_filter
        hl, hw = r.length / 2, r.width / 2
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

    def step(self, v_left: float, v_right: float) -> None:
        """World.step in Python: the same clamping, obstacle stop and slip, then the substeps."""
        if not (math.isfinite(v_left) and math.isfinite(v_right)):
            raise ValueError(f"wheel command must be finite, got ({v_left!r}, {v_right!r})")
        p, r = self.p, self.robot
        vmax = r.max_wheel_speed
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

        rel_l, rel_r, add_l, add_r = self._slip()
        self._drive(cmd_l, cmd_r, (rel_l, rel_r), (add_l, add_r))
        self.t += p.dt

    def _drive(self, cmd_l: float, cmd_r: float, rel, add) -> None:
        p, r = self.p, self.robot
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
        set_velocity, set_rate = _SET_VELOCITY, _SET_ANGULAR_VELOCITY
        bx, by = body.position
        for _ in range(p.substeps):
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
