"""blurnav calibrate: eq. 13 and the camera's noise recovered from logs the simulator writes
(the true values inside the fitted 95 % intervals, for two different cameras), logs that cannot
identify the model refused with one line, and the robot file it writes read back as a robot."""

import math

import numpy as np
import pytest

from blurnav.sim.scenario import load_scenario
from blurnav.trainer import calibrate as cal
from blurnav.trainer.cli import main
from blurnav.trainer.config import load_config

SHARP = ["blur.s2=12.0", "blur.s3=5.0", "world.range_std=0.03", "world.bearing_std=0.01"]


def _v50(b) -> float:
    y = (0.5 - b.s4) / b.s1
    return (b.s3 - math.log(y / (1 - y))) / b.s2


FRAMES = 120  # per speed: 12 speeds, about 1,400 frames with some 7,000 landmarks in view


def _log(overrides=()):
    cfg = load_config(None, list(overrides))
    return cfg, cal.simulate_log(cfg, load_scenario("hallway"), 7, frames_per_speed=FRAMES)


@pytest.fixture(scope="module")
def paper():
    return _log()


@pytest.fixture(scope="module")
def sharp():
    return _log(SHARP)


@pytest.mark.parametrize("which", ["paper", "sharp"])
def test_the_fit_recovers_the_simulators_camera_within_its_intervals(which, request):
    cfg, log = request.getfixturevalue(which)
    c = cal.calibrate(log)
    for k in cal.BLUR_KEYS:
        assert c.blur[k].covers(getattr(cfg.blur, k)), (k, c.blur[k], getattr(cfg.blur, k))
    assert c.v50.covers(_v50(cfg.blur)) and c.v50.high - c.v50.low < 0.02, c.v50
    assert c.range_std.covers(cfg.world.range_std), c.range_std
    assert c.bearing_std.covers(cfg.world.bearing_std), c.bearing_std


def test_the_two_cameras_are_told_apart(paper, sharp):
    """The fit reads the log, not the config: each camera's intervals exclude the other's."""
    (cfg_a, log_a), (cfg_b, log_b) = paper, sharp
    a, b = cal.calibrate(log_a), cal.calibrate(log_b)
    assert not a.v50.covers(_v50(cfg_b.blur)) and not b.v50.covers(_v50(cfg_a.blur))
    assert not a.blur["s2"].covers(cfg_b.blur.s2) and not b.blur["s2"].covers(cfg_a.blur.s2)
    assert not b.range_std.covers(cfg_a.world.range_std)


def _write(tmp_path, log, detections=True):
    f, d = tmp_path / "frames.csv", tmp_path / "det.csv"
    cal.write_log(log, f, d if detections else None)
    return f, d


def test_a_written_log_reads_back_to_the_same_fit(paper, tmp_path):
    _, log = paper
    f, d = _write(tmp_path, log)
    again = cal.read_log(f, d)
    assert np.array_equal(again.in_view, log.in_view)
    assert np.array_equal(again.detected, log.detected)
    a, b = cal.calibrate(log), cal.calibrate(again)
    for k in cal.BLUR_KEYS:  # the CSV keeps 6 decimals of the speed
        assert b.blur[k].value == pytest.approx(a.blur[k].value, rel=1e-3, abs=1e-4)


def _part(log, keep):
    """The frames `keep` selects, and the detections of those frames."""
    kept_t = set(log.t[keep].tolist())
    dets = log.detections[[t in kept_t for t in log.detections[:, 0]]]
    return cal.Log(log.t[keep], log.speed[keep], log.in_view[keep], log.detected[keep], dets)


@pytest.mark.parametrize(
    "part, message",
    [
        (lambda log: np.arange(len(log.t)) < 150, "too short: 1"),
        (lambda log: log.speed < 0.17, "drive faster too"),
        (lambda log: log.speed > 0.4, "drive slower too"),
    ],
    ids=["150 frames", "slow only", "fast only"],
)
def test_a_log_that_cannot_identify_the_model_is_refused_with_what_it_lacks(
    part, message, paper, tmp_path, capsys
):
    _, log = paper
    f, d = _write(tmp_path, _part(log, part(log)))
    out = tmp_path / "robot.toml"
    rc = main(["calibrate", str(f), "--detections", str(d), "--out", str(out)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and message in err and len(err.splitlines()) == 1, err
    assert not out.exists()


@pytest.mark.parametrize(
    "frames, message",
    [
        ("t,speed,detected\n0,0.1,1\n", "no column 'in_view'"),
        ("t,speed,in_view,detected\n0,nan,3,1\n", "line 2: speed is nan"),
        ("t,speed,in_view,detected\n0,0.1,3,1\n0.1,0.1,2,3\n", "line 3: detected 3 > in_view 2"),
        ("t,speed,in_view,detected\n0,0.1,3,1\n0,0.1,2,1\n", "line 3: t 0 does not increase"),
        ("t,speed,in_view,detected\n0,-0.1,3,1\n", "speed -0.1 m/s is negative"),
        ("t,speed,in_view,detected\n0,0.1,2.5,1\n", "in_view 2.5 is not a count"),
        ("t,speed,in_view,detected\n0,0.1,3\n", "line 2: 3 fields, the header has 4"),
        ("", "empty"),
    ],
)
def test_a_malformed_log_gets_one_line(frames, message, tmp_path, capsys):
    f = tmp_path / "frames.csv"
    f.write_text(frames)
    out = tmp_path / "robot.toml"
    assert main(["calibrate", str(f), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists()


def test_the_cli_writes_a_robot_file_every_command_reads(tmp_path, capsys):
    """camlog -> calibrate --base pioneer -> --robot: the fitted camera, every other line of
    the base kept."""
    f, d = tmp_path / "f.csv", tmp_path / "d.csv"
    common = ["--set", SHARP[0], "--set", SHARP[1], "--seed", "3", "--frames", str(FRAMES)]
    assert main(["camlog", "--out", str(f), "--detections-out", str(d), *common]) == 0
    out, report = tmp_path / "mine.toml", tmp_path / "cal.json"
    args = ["calibrate", str(f), "--detections", str(d), "--base", "pioneer"]
    assert main([*args, "--out", str(out), "--report", str(report)]) == 0
    import json

    rep = json.loads(report.read_text())
    robot = load_config(robot=out)
    for k in cal.BLUR_KEYS:
        assert getattr(robot.blur, k) == pytest.approx(rep["blur"][k]["value"], rel=1e-5)
        lo, hi = rep["blur"][k]["ci95"]
        assert lo <= getattr(load_config(None, SHARP).blur, k) <= hi, k
    assert robot.world.range_std == pytest.approx(rep["range_std"]["value"], rel=1e-3)
    assert robot.robot == load_config().robot  # the base's body, kept
    from blurnav.trainer.config import ROBOT_DIR

    fitted = ("s1", "s2", "s3", "s4", "range_std", "bearing_std")
    keep = [
        line
        for line in (ROBOT_DIR / "pioneer.toml").read_text().splitlines()
        if line.split("=", 1)[0].strip() not in fitted
    ]
    written = iter(out.read_text().splitlines())
    assert all(line in written for line in keep)  # every kept line, in its order


def test_without_ground_truth_the_noise_is_not_fitted_and_not_written(paper, tmp_path, capsys):
    _, log = paper
    f, _ = _write(tmp_path, log, detections=False)
    out = tmp_path / "cam.toml"
    assert main(["calibrate", str(f), "--out", str(out), "--name", "cam"]) == 0
    assert "not fitted" in capsys.readouterr().out
    text = out.read_text()
    assert "[blur]" in text and "range_std" not in text and "[world]" not in text
    assert load_config(robot=out).world.range_std == load_config().world.range_std


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_a_ros2_bag_of_camera_frames_gives_the_csv_logs_fit(storage, paper, tmp_path, capsys):
    """camlog --bag writes CameraFrame messages with rosbags; calibrate reads the bag back (no
    ROS install) to the same estimates as the log itself."""
    _, log = paper
    bag = tmp_path / "cam_bag"
    cal.write_bag(log, bag, storage=storage)
    again = cal.read_log(bag)
    assert np.array_equal(again.in_view, log.in_view) and np.array_equal(again.speed, log.speed)
    assert np.allclose(again.detections, log.detections, rtol=0, atol=1e-9)
    a, b = cal.calibrate(log), cal.calibrate(again)
    assert a.blur == b.blur and a.range_std == b.range_std
    report = tmp_path / "r.json"
    assert main(["calibrate", str(bag), "--report", str(report)]) == 0
    assert "bearing_std" in capsys.readouterr().out and report.exists()


def test_a_bag_without_camera_frames_or_not_a_bag_gets_one_line(paper, tmp_path, capsys):
    _, log = paper
    bag = tmp_path / "b"
    cal.write_bag(log, bag)
    assert main(["calibrate", str(bag), "--topic", "/other"]) == 2
    err = capsys.readouterr().err.strip()
    assert "no blurnav_msgs/msg/CameraFrame messages on /other" in err and "/blurnav/camera" in err
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "metadata.yaml").write_text("rosbag2_bagfile_information: [\n")
    assert main(["calibrate", str(tmp_path / "junk")]) == 2
    err = capsys.readouterr().err.strip()
    assert "not a readable ROS 2 bag" in err and len(err.splitlines()) == 1, err
    with pytest.raises(ValueError, match="exists"):
        cal.write_bag(log, bag)


def test_the_fitted_model_is_the_simulators_eq_13_and_its_gradient_is_its_derivative():
    """The fit's vectorized eq. 13 (with its gradient, for the likelihood) is the simulator's
    detection_probability at every speed where that is not clamped, and the gradient matches
    central differences in each of s1..s4."""
    from blurnav.sim.blur import detection_probability

    b = load_config().blur
    theta = np.array([b.s1, b.s2, b.s3, b.s4])
    v = np.linspace(0.0, 0.8, 33)
    p, grad = cal._p_and_grad(theta, v)
    sim = np.array([detection_probability(float(x), b) for x in v])
    inside = (p > 0.0) & (p < 1.0)
    assert inside.sum() > 20
    assert np.allclose(p[inside], sim[inside], rtol=1e-12, atol=1e-12)
    for k in range(4):
        h = np.zeros(4)
        h[k] = 1e-6 * max(1.0, abs(theta[k]))
        fd = (cal._p_and_grad(theta + h, v)[0] - cal._p_and_grad(theta - h, v)[0]) / (2 * h[k])
        assert np.allclose(grad[:, k], fd, rtol=1e-5, atol=1e-8), k
