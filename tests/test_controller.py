import math

import pytest

from blurnav.runtime_py.controller import steer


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
