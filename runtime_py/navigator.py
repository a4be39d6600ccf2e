"""The onboard brain's per-tick loop: odometry predict -> camera update -> features -> policy ->
controller -> wheel command. Training, evaluation and the Gym env run it."""

import math
from functools import partial
from typing import NamedTuple

import numpy as np

from blurnav.runtime_py.controller import WheelCommand, steer, steer_target
from blurnav.runtime_py.features import Features, check_goal_distance, compute_features
from blurnav.runtime_py.params import ControllerParams, FilterParams, RobotGeometry
from blurnav.runtime_py.policies import Policy
from blurnav.runtime_py.policies.base import PolicyError, outside
from blurnav.runtime_py.ukf import PoseUKF

__all__ = ["NavOutput", "Navigator"]


class NavOutput(NamedTuple):
    """What the brain made of one tick (immutable; every tick makes one)."""

    features: Features
    v_target: float
    command: WheelCommand
    fused: int
    """Landmarks fused this tick."""


class Navigator:
    """Pose estimate, waypoint tracking and velocity choice of one robot for one run.

    `waypoints` are the goals after the start (world frame, m); `x0`, `P0` the initial belief.
    `runtime="c"` runs the UKF, the controller and a cluster policy's lookup on the C core
    (blurnav.runtime_py.c_core); other policies stay Python. `goal_distance` is what the feature
    d measures: "waypoint", the distance to the current waypoint (eq. 7), or "path", that plus
    the legs after it (the distance to the destination along the path); the controller always
    steers by the waypoint's distance. `rooms`, one per waypoint, is the room beside the leg
    that ends at it (m, what the mission's map gives: blurnav.sim.scenario.leg_rooms); given, the
    feature h is the pose entropy with the lateral axis in units of that room, h - ln(room / 1 m),
    so a pose error counts by the room it has (learning.room). None: eq. 9's h.
    """

    def __init__(
        self,
        filt: FilterParams,
        ctl: ControllerParams,
        geo: RobotGeometry,
        waypoints,
        x0,
        P0,
        policy: Policy | None = None,
        decision_ticks: int = 1,
        runtime: str = "py",
        goal_distance: str = "waypoint",
        rooms=None,
    ):
        if decision_ticks < 1:
            raise ValueError(f"decision_ticks must be >= 1, got {decision_ticks}")
        if runtime not in ("py", "c"):
            raise ValueError(f"runtime must be 'py' or 'c', got {runtime!r}")
        self.ctl, self.geo, self.policy = ctl, geo, policy
        self.decision_ticks = decision_ticks
        self.ticks = 0
        self._seen = getattr(policy, "seen", None)
        self.decisions = 0
        """Policy decisions made."""
        self.outside = 0
        """Decisions in a state outside the ranges the policy learned from (its `seen`)."""
        self.v_target = 0.0
        if runtime == "c":
            from blurnav.runtime_py.c_core import CClusterPolicy, CPoseUKF, CSteer
            from blurnav.runtime_py.policies.clusters import ClusterPolicy

            if isinstance(policy, ClusterPolicy):
                self.policy = CClusterPolicy(policy)
            self.ukf = CPoseUKF(filt, geo.wheel_base, x0, P0)
            self._steer = CSteer(ctl, geo)
        else:
            self.ukf = PoseUKF(filt, geo.wheel_base, x0, P0)
            self._steer = partial(steer, ctl=ctl, geo=geo)
        self._start = (float(x0[0]), float(x0[1]))  # where the first leg begins
        self.waypoints = [tuple(map(float, w)) for w in waypoints]
        if not self.waypoints:
            raise ValueError("a navigator needs at least one waypoint")
        self.goal_index = 0
        check_goal_distance(goal_distance)
        learned_with = getattr(policy, "goal_distance", goal_distance)
        if learned_with != goal_distance:
            raise PolicyError(
                f"{getattr(policy, 'spec', 'the policy')} reads d as the {learned_with} distance, "
                f"this navigator computes the {goal_distance} distance (learning.goal_distance)"
            )
        self.goal_distance = goal_distance
        learned_room = getattr(policy, "room", rooms is not None)
        if learned_room != (rooms is not None):
            raise PolicyError(
                f"{getattr(policy, 'spec', 'the policy')} reads h "
                + (
                    "relative to the room, this navigator has no rooms"
                    if learned_room
                    else "as eq. 9's entropy, this navigator measures it relative to the room"
                )
                + " (learning.room)"
            )
        self._h_shift = None
        if rooms is not None:
            rooms = [float(r) for r in rooms]
            if len(rooms) != len(self.waypoints) or not all(
                math.isfinite(r) and r > 0.0 for r in rooms
            ):
                raise ValueError(
                    f"rooms must be one positive room (m) per waypoint ({len(self.waypoints)}), "
                    f"got {rooms}"
                )
            self._h_shift = [math.log(r) for r in rooms]
        ahead = [0.0] * len(self.waypoints)  # ahead[i]: path length from waypoint i to the last
        if goal_distance == "path":
            for i in range(len(self.waypoints) - 2, -1, -1):
                (ax, ay), (bx, by) = self.waypoints[i], self.waypoints[i + 1]
                ahead[i] = ahead[i + 1] + math.hypot(bx - ax, by - ay)
        self._ahead = ahead
        self.d_goal = 0.0
        """Distance to the current waypoint by the last estimate, m (what the controller reads)."""

    @property
    def goal(self) -> tuple[float, float]:
        return self.waypoints[self.goal_index]

    @property
    def final_goal(self) -> bool:
        return self.goal_index == len(self.waypoints) - 1

    def observe(self, d_left: float, d_right: float, rows: np.ndarray) -> Features:
        """Fuse one tick of sensor data and return the features for the current goal."""
        self.ukf.predict(d_left, d_right)
        self.ukf.update(rows)
        x = self.ukf.x
        while not self.final_goal:
            gx, gy = self.goal
            if math.hypot(gx - x[0], gy - x[1]) > self.ctl.waypoint_reach:
                break
            self.goal_index += 1
        f = compute_features(x, self.ukf.P, self.goal, self.final_goal)
        self.d_goal = f.d
        ahead = self._ahead[self.goal_index]
        if ahead:
            f = f._replace(d=f.d + ahead)
        if self._h_shift is not None:
            f = f._replace(h=f.h - self._h_shift[self.goal_index])
        return f

    def command(self, f: Features, v_target: float) -> WheelCommand:
        """Wheel command that drives toward the goal with the camera at v_target (m/s); the
        distance it steers by is the current waypoint's (observe's), whatever d measures. With
        controller.lookahead > 0 it steers at the leg's point that far ahead instead
        (runtime_py.controller.steer_target)."""
        d = f.d if self.goal_distance == "waypoint" else self.d_goal
        phi = f.phi
        if self.ctl.lookahead > 0.0:  # at the leg's point ahead (controller.lookahead)
            i = self.goal_index
            start = self.waypoints[i - 1] if i > 0 else self._start
            phi, d = steer_target(self.ukf.x, start, self.goal, self.ctl.lookahead)
        return self._steer(phi, d, v_target, self.final_goal)

    def decide(self, f: Features) -> float:
        """This tick's target velocity, m/s: the navigator's policy, queried every
        `decision_ticks` ticks (the target velocity is held in between)."""
        if self.policy is None:
            raise RuntimeError("Navigator.decide needs a policy; use observe() and command()")
        if self.ticks % self.decision_ticks == 0:
            self.v_target = self.policy(f)
            self.decisions += 1
            if self._seen is not None and outside(self._seen, f):
                self.outside += 1
        self.ticks += 1
        return self.v_target

    def step(self, d_left: float, d_right: float, rows: np.ndarray) -> NavOutput:
        """One full tick with the navigator's own policy: observe, decide, command."""
        f = self.observe(d_left, d_right, rows)
        v = self.decide(f)
        return NavOutput(f, v, self.command(f, v), self.ukf.last_fused)
