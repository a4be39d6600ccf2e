"""Bad values get one line naming the file and the key, before any work: config values outside
their finite range, an infinite timeout, a map too dense to simulate, malformed learned policies
(a grid of the wrong rank, weights that are not numbers), eval JSON without its keys, files that
are not UTF-8, and non-finite numbers on their way into an artifact."""

import copy
import json
from pathlib import Path

import numpy as np
import pytest

from blurnav.runtime_py.policies import parse_policy
from blurnav.runtime_py.policies.artifact import write_artifact
from blurnav.runtime_py.policies.base import PolicyError
from blurnav.sim.landmarks import draw_landmarks
from blurnav.sim.scenario import ScenarioError, load_scenario
from blurnav.trainer import cli
from blurnav.trainer.config import ConfigError, load_config

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize(
    "override, key",
    [
        ("world.landmark_density=1e9", "[world].landmark_density: must be <= 1000"),
        ("world.range_std=1e300", "[world].range_std: must be <= 1.0"),
        ("blur.s3=1e308", "[blur].s3: must be <= 1000"),
        ("learning.episodes=10000000000", "[learning].episodes: must be <= 10000000"),
        ("can.watchdog_s=1e9", "[can].watchdog_s: must be <= 60"),
    ],
)
def test_config_values_have_finite_ranges_named_by_file_and_key(override, key):
    with pytest.raises(ConfigError) as e:
        load_config(None, [override])
    assert "blurnav.toml" in str(e.value) and key in str(e.value)


def test_an_infinite_or_huge_timeout_is_refused(tmp_path):
    text = (ROOT / "configs" / "scenarios" / "hallway.toml").read_text()
    for bad in ("inf", "1e12"):
        p = tmp_path / "s.toml"
        p.write_text("\n".join(
            f"timeout_s = {bad}" if line.startswith("timeout_s") else line
            for line in text.splitlines()
        ))  # fmt: skip
        with pytest.raises(
            ScenarioError, match=r"s.toml: timeout_s must be a number in \(0, 86400\]"
        ):
            load_scenario(p)


def test_a_map_too_dense_to_simulate_is_refused_before_drawing():
    with pytest.raises(ValueError, match="more than 5,000,000"):
        draw_landmarks(((0.0, 0.0, 1000.0, 1000.0),), 1000.0, np.random.default_rng(0))


@pytest.fixture(scope="module")
def learned():
    return json.loads((ROOT / "results" / "policy_hallway.json").read_text())


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d["rbf"].update(counts=[3, 3]), "RBF counts must be 3 integers"),
        (lambda d: d["rbf"].update(h_range=[0]), "RBF h_range must be 2 finite numbers"),
        (lambda d: d["weights"][0].__setitem__(0, "NaN"), "weights must be numbers"),
        (lambda d: d["weights"][0].__setitem__(0, True), "weights must be numbers"),
        (lambda d: d.update(weights=[w[:-1] for w in d["weights"]]), "weights have shape"),
        (lambda d: d.pop("rbf"), "missing key 'rbf'"),
    ],
)
def test_malformed_learned_policies_are_refused_with_one_line(tmp_path, learned, edit, message):
    """Each is a consistently stamped artifact (a valid hash), so only the content check stands
    between it and a crash (IndexError for the grid of the wrong rank, before)."""
    d = copy.deepcopy(learned)
    d.pop("sha256")
    edit(d)
    p = tmp_path / "p.json"
    write_artifact(d, p)
    with pytest.raises(PolicyError, match=f"{p}: malformed learned policy") as e:
        parse_policy(f"learned:{p}", load_config().policy)
    assert message in str(e.value)


def test_a_non_finite_value_is_refused_naming_its_key_and_the_old_file_stays(tmp_path):
    p = tmp_path / "a.json"
    p.write_text("old\n")
    with pytest.raises(PolicyError, match=r"a.json: curve.time_s\[1\] is not a finite number"):
        write_artifact({"format": "x", "curve": {"time_s": [1.0, float("inf")]}}, p)
    assert p.read_text() == "old\n"


def test_compare_names_the_missing_key_and_the_file(tmp_path, capsys):
    a = tmp_path / "a.json"
    a.write_text(json.dumps({"times_s": [1.0, 2.0]}))
    b = ROOT / "results" / "eval_clusters.json"
    assert cli.main(["compare", str(a), str(b)]) == 2
    assert f"{a}: no 'policy'" in capsys.readouterr().err
    a.write_bytes(b"\xff\xfe not text")
    assert cli.main(["compare", str(a), str(b)]) == 2
    assert f"{a}: not UTF-8" in capsys.readouterr().err


def test_files_that_are_not_utf8_name_themselves(tmp_path):
    p = tmp_path / "c.toml"
    p.write_bytes(b"[world]\ndt = 0.1 \xff\n")
    with pytest.raises(ConfigError, match="c.toml: not UTF-8"):
        load_config(p)
    s = tmp_path / "s.toml"
    s.write_bytes(b'name = "\xff"\n')
    with pytest.raises(ScenarioError, match="s.toml: not UTF-8"):
        load_scenario(s)


@pytest.mark.parametrize(
    "override, key",
    [  # each passed its range and ended in a traceback or a robot that never moves
        ("filter.alpha=1e-300", "[filter].alpha: must be >= 0.001"),  # n + lambda underflowed
        ("robot.wheel_base=1e-300", "[robot].wheel_base: must be >= 0.05"),  # infs in the filter
        ("robot.max_wheel_speed=1e-300", "[robot].max_wheel_speed: must be >= 0.01"),
        ("world.dt=1e-300", "[world].dt: must be >= 0.001"),
    ],
)
def test_config_values_have_ranges_a_working_robot_can_have(override, key):
    with pytest.raises(ConfigError) as e:
        load_config(None, [override])
    assert "blurnav.toml" in str(e.value) and key in str(e.value)


@pytest.mark.parametrize(
    "line, message",
    [
        ("gear_ratio = 1e300", "[cia402].gear_ratio: must be <= 1000"),
        ("gear_ratio = 1e-300", "[cia402].gear_ratio: must be >= 0.01"),
        ("wheel_radius = 1e300", "[cia402].wheel_radius: must be <= 2"),
        ("wheel_radius = 1e-300", "[cia402].wheel_radius: must be >= 0.005"),
        ("counts_per_rev = 1", "increments per metre; a drive needs 100..2.14748e+08"),
    ],
)
def test_drive_files_need_numbers_a_working_drive_can_have(tmp_path, line, message):
    """Before, a gear ratio or wheel radius of 1e300 or 1e-300 was accepted and the robot never
    moved (every velocity rounded to 0 or overflowed), with no fault."""
    from blurnav.trainer.config import load_drives

    key = line.split(" =")[0]
    text = (ROOT / "configs" / "drives" / "cia402.toml").read_text()
    p = tmp_path / "d.toml"
    p.write_text(
        "\n".join(line if s.startswith(key + " ") else s for s in text.splitlines()) + "\n"
    )
    with pytest.raises(ConfigError) as e:
        load_drives(p)
    assert "d.toml" in str(e.value) and message in str(e.value), str(e.value)
