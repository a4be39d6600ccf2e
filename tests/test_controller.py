import math

import pytest

from blurnav.runtime_py.controller import steer, steer_target


def _steer(cfg, phi, d=5.0, v=0.4, final=False):
    return steer(phi, d, v, final, cfg.controller, cfg.geometry)


@pytest.mark.parametrize("phi", [math.pi / 2, -math.pi / 2, 2.5, -3.0])
def test_turns_in_place_when_goal_is_behind(cfg, phi):
    c = _steer(cfg, phi, v=0.2)
    assert c.v == 0.0
    assert math.copysign(1, c.omega) == math.copysign(1, phi)
    # the camera, a ahead of the axis, moves at v_target
    assert cfg.robot.camera_offset * abs(c.omega) == pytest.approx(0.2)


@pytest.mark.parametrize("v", [0.1, 0.2, 0.3, 0.4, 1.0])
@pytest.mark.parametrize("phi", [0.0, 0.1, -0.4, 1.2])
def test_camera_moves_at_target_velocity(cfg, phi, v):
    c = _steer(cfg, phi, d=5.0, v=v)
    assert math.hypot(c.v, cfg.robot.camera_offset * c.omega) == pytest.approx(v, rel=1e-9)
    assert c.v > 0
    assert math.copysign(1, c.omega) == math.copysign(1, phi) or phi == 0.0


def test_wheel_speeds_are_the_differential_drive_of_v_omega(cfg):
    c = _steer(cfg, 0.3, v=0.4)
    b = cfg.robot.wheel_base
    assert c.v_left == pytest.approx(c.v - c.omega * b / 2)
    assert c.v_right == pytest.approx(c.v + c.omega * b / 2)


def test_holds_on_the_final_goal_only(cfg):
    c = _steer(cfg, 0.5, d=0.01, final=True)
    assert (c.v, c.omega) == (0.0, 0.0)
    assert _steer(cfg, 0.0, d=0.01, final=False).v > 0


def test_goal_inside_turning_circle_turns_in_place(cfg):
    # rho = 0.4 / 1.5 = 0.27 m: a goal 0.25 m away at 80 deg cannot be reached by an arc
    c = _steer(cfg, math.radians(80), d=0.25, v=0.4)
    assert c.v == 0.0 and c.omega > 0
    assert _steer(cfg, math.radians(80), d=2.0, v=0.4).v > 0


@pytest.mark.parametrize("bad", [dict(phi=math.nan), dict(d=math.inf), dict(v=math.nan)])
def test_rejects_non_finite(cfg, bad):
    args = dict(phi=0.1, d=1.0, v=0.2) | bad
    with pytest.raises(ValueError, match="finite"):
        _steer(cfg, args["phi"], d=args["d"], v=args["v"])


def test_the_steering_target_lies_on_the_leg_lookahead_ahead_of_the_projection():
    # leg from (0, 0) to (10, 0); the robot 0.4 m beside it at x = 3, heading along it
    phi, d = steer_target((3.0, 0.4, 0.0), (0.0, 0.0), (10.0, 0.0), 1.0)
    assert (d, phi) == pytest.approx((math.hypot(1.0, 0.4), math.atan2(-0.4, 1.0)))
    # within lookahead of the goal, and past it: the goal itself
    phi, d = steer_target((9.5, 0.2, 0.0), (0.0, 0.0), (10.0, 0.0), 1.0)
    assert (d, phi) == pytest.approx((math.hypot(0.5, 0.2), math.atan2(-0.2, 0.5)))
    # a leg of no length: the goal
    assert steer_target((1.0, 1.0, 0.0), (5.0, 5.0), (5.0, 5.0), 1.0) == pytest.approx(
        (math.pi / 4, math.hypot(4.0, 4.0))
    )


@pytest.mark.parametrize("bad", [-0.1, math.nan, math.inf])
def test_the_steering_target_refuses_a_bad_lookahead(bad):
    with pytest.raises(ValueError, match="lookahead"):
        steer_target((0.0, 0.0, 0.0), (0.0, 0.0), (1.0, 0.0), bad)
