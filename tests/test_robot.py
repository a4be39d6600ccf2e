"""Robots from a file (configs/robots/*.toml, --robot): applied over the config before --set,
checked like a config, and what the simulator, the runtime and the C parameter header read."""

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
    ],
)
def test_a_robot_file_it_cannot_use_is_one_line(tmp_path, capsys, text, message):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")):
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
