import math

import numpy as np
import pytest

from blurnav.runtime_py.features import wrap_angle
from blurnav.runtime_py.ukf import PoseUKF, SensorError, motion_jacobian, odometry_motion
from blurnav.trainer.config import load_config
from tools.consistency import entropy_rise, nees_band, nees_runs


def test_motion_jacobian_matches_finite_differences():
    rng = np.random.default_rng(0)
    b = 0.33
    for _ in range(20):
        x = rng.normal(size=3)
        dl, dr = rng.normal(0, 0.05, 2)
        J = motion_jacobian(x[2], dl, dr, b)
        eps = 1e-7
        num = np.column_stack(
            [
                (odometry_motion(x, dl + eps, dr, b) - odometry_motion(x, dl - eps, dr, b))
                / (2 * eps),
                (odometry_motion(x, dl, dr + eps, b) - odometry_motion(x, dl, dr - eps, b))
                / (2 * eps),
            ]
        )
        assert np.allclose(J, num, atol=1e-6)


def _ukf(cfg, x0=(0.0, 0.0, 0.0), P0=None):
    P0 = np.diag([0.05**2, 0.05**2, 0.03**2]) if P0 is None else P0
    return PoseUKF(cfg.filter, cfg.robot.wheel_base, x0, P0)


def test_heading_mean_is_circular_across_pi(cfg):
    f = _ukf(cfg, x0=(0.0, 0.0, math.pi - 0.01), P0=np.diag([1e-4, 1e-4, 0.05**2]))
    for _ in range(5):
        f.predict(0.01, 0.01)
    assert abs(wrap_angle(f.x[2] - (math.pi - 0.01))) < 0.01
    assert f.P[2, 2] < 0.01, "a linear mean across +-pi would blow up the heading variance"


def test_update_pulls_toward_landmark_fix_and_shrinks_covariance(cfg):
    f = _ukf(cfg)
    f.predict(0.0, 0.0)
    true = np.array([0.03, -0.02, 0.01])
    lms = np.array([[0.4, 0.1], [0.3, -0.1], [0.45, 0.0], [0.35, 0.15]])
    d = lms - true[:2]
    rows = np.column_stack(
        [lms, np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0]) - true[2]]
    )
    P_before = np.linalg.det(f.P)
    for _ in range(10):
        f.predict(0.0, 0.0)
        assert f.update(rows) == 4
    assert np.allclose(f.x, true, atol=5e-3)
    assert np.linalg.det(f.P) < P_before
    assert np.allclose(f.P, f.P.T)


def test_observation_cap_keeps_nearest(cfg):
    f = _ukf(cfg)
    f.predict(0.0, 0.0)
    rng = np.random.default_rng(2)
    lms = rng.uniform(0.2, 0.5, size=(20, 2))
    rows = np.column_stack([lms, np.hypot(lms[:, 0], lms[:, 1]), np.arctan2(lms[:, 1], lms[:, 0])])
    assert f.update(rows) == cfg.filter.max_observations


@pytest.mark.parametrize(
    "call",
    [
        lambda f: f.predict(math.nan, 0.0),
        lambda f: f.predict(0.0, math.inf),
        lambda f: f.update(np.array([[1.0, 0.0, math.nan, 0.0]])),
        lambda f: f.update(np.zeros((2, 3))),
    ],
)
def test_bad_sensor_values_raise_a_clear_error(cfg, call):
    f = _ukf(cfg)
    f.predict(0.0, 0.0)
    with pytest.raises(SensorError):
        call(f)
    assert np.all(np.isfinite(f.x)) and np.all(np.isfinite(f.P))


def test_ukf_is_consistent_on_straight_slow_runs(hallway):
    """Average NEES over M Monte-Carlo runs inside the 95 % chi-square band (3 dof) when the
    simulator has only the noise the filter models (no systematic yaw error)."""
    cfg = load_config(overrides=["world.yaw_error_deg_per_m=0", "filter.yaw_noise_per_m=0"])
    M = 25
    anees = nees_runs(cfg, hallway, 0.2, M, 150, 100).mean(axis=0)
    lo, hi = nees_band(M)
    assert lo < anees.mean() < hi, (anees.mean(), lo, hi)
    assert np.mean((anees > lo) & (anees < hi)) > 0.85


def test_entropy_grows_faster_when_driving_fast(cfg, hallway):
    """With the systematic error and blur: at 1.0 m/s no landmark is seen and h rises; at
    0.2 m/s the camera keeps the robot localized."""
    fast, slow = entropy_rise(cfg, hallway, 1.0, 8, 300), entropy_rise(cfg, hallway, 0.2, 8, 300)
    assert fast > 1.0, fast
    assert slow < 0.0, slow


def test_the_rbf_h_grid_can_switch_speed_at_the_best_dual_mode_threshold(cfg):
    """h is clamped to learning.h_range, and the grid's centres along h are spread evenly over
    it. At rbf_width 0.5 (grid spacings) each centre dominates its neighbourhood (a normalized
    activation of 0.79 at the centre), so a greedy policy keeps one speed around a centre and
    switches near the midpoints between centres: the best dual-mode threshold of `make sweep`
    must lie within a quarter spacing of one (a centre on it, as [-12, -3] puts one, and the
    learned policies slow down late; docs/choices.md). The range must also reach down to every
    threshold at which a dual-mode rule beats the best constant (-10 to -4)."""
    import json
    from pathlib import Path

    lo, hi = cfg.learning.h_range
    n = cfg.learning.rbf_counts[2]
    centres = np.linspace(lo, hi, n)
    mids = (centres[:-1] + centres[1:]) / 2
    sweep = Path(__file__).parent / "data" / "sweep_hallway.json"  # make sweep's, kept
    doc = json.loads(sweep.read_text())
    best = float(doc["best_dual"]["policy"].split(":")[1])
    assert np.min(np.abs(mids - best)) <= 0.25 * (centres[1] - centres[0]), (best, mids)
    best_const = doc["best_constant"]["time_mean_s"]
    paying = [
        float(r["policy"].split(":")[1])
        for r in doc["rows"]
        if r["policy"].startswith("dual:") and r["time_mean_s"] < best_const
    ]
    assert len(paying) >= 3 and lo <= min(paying), (paying, lo)


@pytest.mark.parametrize("name", ["dual", "fast"])
def test_replayed_trace_matches_the_kept_state_log(cfg, name):
    """Change indication (PX4-style): the kept CSV is the filter's output on the kept sensor log;
    regenerate it with `python -m tools.record --replay tests/data/trace_hallway_NAME.json
    --states tests/data/replay_hallway_NAME.csv` when a change is intended."""
    import json
    from pathlib import Path

    from tools.record import replay

    data = Path(__file__).parent / "data"
    got = np.array(
        replay(cfg, json.loads((data / f"trace_hallway_{name}.json").read_text()))["states"]
    )
    kept = np.loadtxt(data / f"replay_hallway_{name}.csv", delimiter=",", skiprows=1)
    assert got.shape == kept.shape
    # tick and landmarks fused per frame: exact
    assert np.array_equal(got[:, [0, -1]], kept[:, [0, -1]])
    # the states up to rounding: OpenBLAS picks its kernels per CPU at run time, which moves them
    # by up to about 3e-11 of each column's largest value over a run (measured on two machines);
    # a change of the filter moves them by far more
    scale = np.abs(kept).max(axis=0)
    worst = (np.abs(got - kept) / np.where(scale > 0, scale, 1.0)).max()
    assert worst <= 1e-8, f"states differ by {worst:.2g} of their column's scale"


def test_align_recovers_the_pose_from_one_frame_of_landmarks():
    from blurnav.runtime_py.ukf import align

    rng = np.random.default_rng(4)
    for _ in range(50):
        x, y, th = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi)
        n = int(rng.integers(2, 9))
        local = rng.uniform([0.2, -0.2], [0.5, 0.2], size=(n, 2))  # in the camera footprint
        c, s = math.cos(th), math.sin(th)
        marks = np.column_stack(
            [x + c * local[:, 0] - s * local[:, 1], y + s * local[:, 0] + c * local[:, 1]]
        )
        rows = np.column_stack([marks, np.hypot(*local.T), np.arctan2(local[:, 1], local[:, 0])])
        ex, ey, eth = align(rows)
        assert abs(ex - x) < 1e-9 and abs(ey - y) < 1e-9
        assert abs(math.remainder(eth - th, 2 * math.pi)) < 1e-9
    assert align(rows[:1]) is None, "one landmark fixes no heading"
    assert align(np.repeat(rows[:1], 3, axis=0)) is None, "three times the same point"
