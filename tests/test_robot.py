"""Robots from a file (configs/robots/*.toml, --robot): applied over the config before --set,
checked like a config, and what the simulator, the runtime and the C parameter header read."""

import re

import numpy as np
import pytest

from blurnav.trainer.cli import _parser, main
from blurnav.trainer.config import ConfigError, load_config


def test_the_shipped_robot_file_is_the_configs_robot():
    base, pioneer = load_config(), load_config(robot="pioneer")
    for section in ("robot", "blur", "world"):
        assert getattr(pioneer, section) == getattr(base, section), section


def test_a_robot_file_sets_the_robot_and_set_still_wins(tmp_path):
    f = tmp_path / "small.toml"
    f.write_text(
        'name = "small"\n[robot]\nwheel_base = 0.2\nmax_wheel_speed = 1.0\n'
        "[world]\nrange_std = 0.02\n[blur]\ns3 = 4.0\n"
    )
    cfg = load_config(None, ["robot.wheel_base=0.25"], f)
    assert cfg.robot.wheel_base == 0.25 and cfg.robot.max_wheel_speed == 1.0
    assert cfg.world.range_std == 0.02 and cfg.blur.s3 == 4.0
    assert cfg.world.landmark_density == load_config().world.landmark_density
    assert "small.toml" in cfg.source


@pytest.mark.parametrize(
    "text, message",
    [
        ("[world]\nlandmark_density = 10.0\n", "'landmark_density' is not a key a robot file sets"),
        ("[filter]\nalpha = 0.5\n", "got 'filter'"),
        ("[robot]\nwheels = 3\n", "'wheels' is not a key"),
        ("[robot]\nwheel_base = 0.01\n", "wheel_base"),
        ("[robot]\nmax_wheel_speed = 0.5\n", "exceeds robot.max_wheel_speed"),
        ("name = 3\n", "name must be"),
        ("[robot\n", "robot file"),
        ("[ranges]\nwheel_base = [0.3, 0.4]\n", "'wheel_base' is not a key a robot may vary"),
        ("[ranges]\nrange_std = [0.03, 0.01]\n", "range_std must be [low, high], low <= high"),
        ("[ranges]\nrange_std = 0.01\n", "range_std must be [low, high]"),
        ("[ranges]\nrange_std = [-0.01, 0.01]\n", "range_std: must be >= 0.0"),
        ("[ranges]\nblur_speed_scale = [0.1, 1.0]\n", "blur_speed_scale must lie in"),
        ("ranges = 3\n", "[ranges] must be a table"),
    ],
)
def test_a_robot_file_it_cannot_use_is_one_line(tmp_path, capsys, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=re.escape(message)):
        load_config(robot=f)
    out = tmp_path / "p.h"
    assert main(["header", "--params", str(out), "--robot", str(f)]) == 2
    assert capsys.readouterr().err.count("\n") == 1 and not out.exists()


def test_every_command_that_reads_a_config_takes_robot():
    sub = next(a for a in _parser()._actions if a.dest == "cmd").choices
    reads = {n for n, p in sub.items() if any(a.dest == "config" for a in p._actions)}
    assert reads >= {"train", "compress", "eval", "check", "hil", "sweep", "header"}
    for name in reads - {"reproduce"}:
        assert any(a.dest == "robot" for a in sub[name]._actions), name


def test_the_c_parameter_header_is_the_robot_files(tmp_path):
    f = tmp_path / "r.toml"
    f.write_text("[robot]\nwheel_base = 0.42\n")
    out = tmp_path / "nav_params.h"
    assert main(["header", "--params", str(out), "--robot", str(f)]) == 0
    text = out.read_text()
    assert text.count(".wheel_base = 0.42f,") == 2 and f"--robot {f}" in text


RANGES = (
    "[ranges]\nblur_speed_scale = [0.5, 2.0]\nrange_std = [0.01, 0.05]\n"
    "yaw_error_deg_per_m = [1.0, 9.0]\nmax_accel = [0.5, 1.0]\n"
)


@pytest.fixture
def ranged(tmp_path):
    f = tmp_path / "ranged.toml"
    f.write_text(RANGES)
    return load_config(robot=f)


def test_each_episodes_robot_is_drawn_in_the_ranges_by_its_seed(ranged):
    from blurnav.trainer.config import draw_robot

    base = load_config()
    draws = [draw_robot(ranged, s) for s in range(1, 41)]
    assert draw_robot(ranged, 7) == draws[6]  # the seed fixes the robot
    scale = np.array([base.blur.s2 / d.blur.s2 for d in draws])
    assert (scale >= 0.5).all() and (scale <= 2.0).all() and np.ptp(scale) > 1.0
    for d in draws:
        assert 0.01 <= d.world.range_std <= 0.05 and 1.0 <= d.world.yaw_error_deg_per_m <= 9.0
        assert 0.5 <= d.robot.max_accel <= 1.0
        # what is not ranged stays, and the onboard side is never drawn
        assert d.blur.s3 == base.blur.s3 and d.world.bearing_std == base.world.bearing_std
        assert d.filter == base.filter and d.controller == base.controller
    assert draw_robot(base, 7) is base


def test_the_world_simulates_the_drawn_robot_and_the_brain_keeps_the_point(ranged):
    from blurnav.sim.scenario import load_scenario
    from blurnav.trainer.config import draw_robot
    from blurnav.trainer.loop import make_navigator, make_world

    scenario = load_scenario("hallway")
    base = load_config()
    for seed in (3, 4):
        w, w0 = make_world(ranged, scenario, seed), make_world(base, scenario, seed)
        true = draw_robot(ranged, seed)
        assert w.blur == true.blur and w.p == true.world and w.robot == true.robot
        # the seed's world is the same world: the draws come from a stream of their own
        assert np.array_equal(w.landmarks.positions, w0.landmarks.positions)
        assert w.yaw_sign == w0.yaw_sign
    nav = make_navigator(ranged, scenario, None)
    assert nav.ukf.params.range_std == base.filter.range_std


def test_a_policy_learned_over_ranges_records_them_and_is_another_run(ranged, tmp_path):
    import json

    from blurnav.sim.scenario import load_scenario
    from blurnav.trainer.train import train

    scenario = load_scenario("hallway_2m")
    a = train(load_config(), scenario, 3, 1, tmp_path / "a.json")
    b = train(ranged, scenario, 3, 1, tmp_path / "b.json")
    assert "ranges" not in a["config"]
    assert b["config"]["ranges"]["blur_speed_scale"] == [0.5, 2.0]
    written = json.loads((tmp_path / "b.json").read_text())
    assert written["config"]["ranges"] == b["config"]["ranges"]
    assert a["curve"]["time_s"] != b["curve"]["time_s"]  # the robots differ
