"""The C UKF against the filterpy one (blurnav.runtime_py.ukf) on recorded simulator traces."""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from blurnav.runtime_py.cbuild import build_ukf_module
from blurnav.runtime_py.ukf import PoseUKF
from blurnav.trainer.config import load_config
from tools.parity import TRACES, c_filter, worst_differences

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")

DATA = Path(__file__).resolve().parent / "data"


@pytest.fixture(scope="module")
def c_double(tmp_path_factory):
    return build_ukf_module(tmp_path_factory.mktemp("ukf_d"), double=True)


@pytest.fixture(scope="module")
def c_float(tmp_path_factory):
    return build_ukf_module(tmp_path_factory.mktemp("ukf_f"), double=False)


def _c_filter(mod, cfg, x0, P0):
    return c_filter(mod, cfg, x0, P0)


def _rel(a, b):
    return np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1e-300)


@pytest.mark.parametrize("name", TRACES)
def test_double_build_matches_filterpy_to_1e9(c_double, cfg, name):
    w = worst_differences(c_double, cfg, json.loads((DATA / name).read_text()))
    assert w["fused_equal"] and max(w["x"], w["P"], w["h"]) < 1e-9, w


@pytest.mark.parametrize("name", TRACES)
def test_float_build_matches_filterpy_to_1e4(c_float, cfg, name):
    w = worst_differences(c_float, cfg, json.loads((DATA / name).read_text()))
    assert w["fused_equal"] and max(w["x"], w["P"], w["h"]) < 1e-4, w


def test_non_finite_inputs_are_rejected_counted_and_change_nothing(c_double, cfg):
    trace = json.loads((DATA / TRACES[0]).read_text())
    c = _c_filter(c_double, cfg, trace["x0"], trace["P0"])
    x, P = list(c.x), list(c.P)
    lib = c_double.lib
    assert lib.nav_ukf_predict(c, math.nan, 0.0) == lib.NAV_E_NONFINITE
    obs = c_double.ffi.new("nav_obs_t[]", [(1.0, 0.0, math.inf, 0.0)])
    assert lib.nav_ukf_update(c, obs, 1) == lib.NAV_E_NONFINITE
    assert c.rejected_nonfinite == 2 and list(c.x) == x and list(c.P) == P
    assert lib.nav_ukf_predict(c_double.ffi.NULL, 0.0, 0.0) == lib.NAV_E_ARG


GATED = load_config(overrides=["filter.gate_chi2=13.82"])


@pytest.mark.parametrize("name", TRACES)
def test_gated_double_build_matches_gated_python(c_double, name):
    """With the gate on, both runtimes refuse the same landmarks and stay equal to 1e-9."""
    trace = json.loads((DATA / name).read_text())
    py = PoseUKF(GATED.filter, GATED.robot.wheel_base, trace["x0"], trace["P0"])
    c = _c_filter(c_double, GATED, trace["x0"], trace["P0"])
    for tick in trace["ticks"]:
        rows = np.array(tick["rows"]).reshape(-1, 4)
        py.predict(*tick["odometry"])
        py.update(rows)
        c_double.lib.nav_ukf_predict(c, *tick["odometry"])
        c_double.lib.nav_ukf_update(
            c, c_double.ffi.new("nav_obs_t[]", [tuple(r) for r in rows] or 1), len(rows)
        )
        assert c.last_fused == py.last_fused and c.rejected_gate == py.rejected_gate
        assert _rel(list(c.P), py.P.ravel()) < 1e-9
        assert np.allclose(list(c.x), py.x, rtol=1e-9, atol=1e-12)


def test_an_observation_10_sigma_off_is_rejected_and_changes_nothing(c_double):
    cfg = GATED
    c = _c_filter(c_double, cfg, [1.0, 0.0, 0.0], np.diag([1e-4, 1e-4, 1e-4]))
    lib = c_double.lib
    lib.nav_ukf_predict(c, 0.0, 0.0)
    x, P = list(c.x), list(c.P)
    # a landmark 0.3 m ahead whose measured range is 10 sigma of the innovation too long
    s = math.sqrt(2e-4 + cfg.filter.range_std**2)
    obs = c_double.ffi.new("nav_obs_t[]", [(1.3, 0.0, 0.3 + 10 * s, 0.0)])
    assert lib.nav_ukf_update(c, obs, 1) == lib.NAV_OK
    assert c.rejected_gate == 1 and c.last_fused == 0
    assert list(c.x) == x and list(c.P) == P
    py = PoseUKF(cfg.filter, cfg.robot.wheel_base, [1.0, 0.0, 0.0], np.diag([1e-4, 1e-4, 1e-4]))
    py.predict(0.0, 0.0)
    x_py = py.x.copy()
    assert py.update(np.array([[1.3, 0.0, 0.3 + 10 * s, 0.0]])) == 0 and py.rejected_gate == 1
    assert np.array_equal(py.x, x_py)


def _frame(pose, marks):
    """Exact (map x, map y, range, bearing) rows of landmarks seen from the true pose."""
    x, y, th = pose
    rows = []
    for lx, ly in marks:
        b = math.atan2(ly - y, lx - x) - th
        rows.append((lx, ly, math.hypot(lx - x, ly - y), math.atan2(math.sin(b), math.cos(b))))
    return np.array(rows)


@pytest.mark.parametrize("recover_frames", [0, 3])
def test_a_confident_wrong_filter_recovers_after_refused_frames(c_double, recover_frames):
    """The filter believes, confidently, that it stands 0.8 m from where it is: the gate refuses
    every landmark. With recover_frames = 3 the third refused frame re-localizes it from that
    frame alone; with 0 it stays wrong for good. Python and C agree frame by frame."""
    cfg = load_config(
        overrides=["filter.gate_chi2=13.82", f"filter.recover_frames={recover_frames}"]
    )
    truth = (2.0, 0.3, 0.1)
    x0, P0 = [2.8, 0.3, 0.1], np.diag([1e-4, 1e-4, 1e-4])
    marks = [(2.3, 0.35), (2.4, 0.25), (2.35, 0.45), (2.45, 0.4)]
    rows = _frame(truth, marks)
    py = PoseUKF(cfg.filter, cfg.robot.wheel_base, x0, P0)
    c = _c_filter(c_double, cfg, x0, P0)
    obs = c_double.ffi.new("nav_obs_t[]", [tuple(r) for r in rows])
    for k in range(1, 16):
        py.predict(0.0, 0.0)
        py.update(rows)
        c_double.lib.nav_ukf_predict(c, 0.0, 0.0)
        c_double.lib.nav_ukf_update(c, obs, len(rows))
        assert (c.last_fused, c.refused_frames, c.recoveries) == (
            py.last_fused,
            py.refused_frames,
            py.recoveries,
        ), k
        assert np.allclose(list(c.x), py.x, rtol=1e-9, atol=1e-12)
        if k < 3 or recover_frames == 0:
            assert py.last_fused == 0 and py.recoveries == 0
    err = math.hypot(py.x[0] - truth[0], py.x[1] - truth[1])
    if recover_frames:
        assert py.recoveries == 1 and err < 0.02, err
    else:
        assert py.rejected_gate == 15 * len(marks) and err > 0.79


def _kf_step(cfg, x, P, dl, dr, rows, b):
    """A plain (extended) Kalman filter step with the Jacobians at the mean: exact for a linear
    model, so it is the reference where the models are linear over the sigma-point spread."""
    f = cfg.filter
    ds, dth = 0.5 * (dl + dr), (dr - dl) / b
    m = x[2] + 0.5 * dth
    F = np.array([[1, 0, -ds * math.sin(m)], [0, 1, ds * math.cos(m)], [0, 0, 1]])
    k = ds / (2 * b)
    J = np.array(
        [
            [0.5 * math.cos(m) + k * math.sin(m), 0.5 * math.cos(m) - k * math.sin(m)],
            [0.5 * math.sin(m) - k * math.cos(m), 0.5 * math.sin(m) + k * math.cos(m)],
            [-1 / b, 1 / b],
        ]
    )
    var = [(f.wheel_noise_rel * abs(d)) ** 2 + f.wheel_noise_abs**2 for d in (dl, dr)]
    Q = J @ np.diag(var) @ J.T
    Q[2, 2] += f.yaw_noise_per_m**2 * abs(ds)
    x = np.array([x[0] + ds * math.cos(m), x[1] + ds * math.sin(m), x[2] + dth])
    P = F @ P @ F.T + Q
    H, y, R = [], [], []
    for lx, ly, r, brg in rows:
        dx, dy = lx - x[0], ly - x[1]
        q = dx * dx + dy * dy
        H += [[-dx / math.sqrt(q), -dy / math.sqrt(q), 0], [dy / q, -dx / q, -1]]
        pred_b = math.atan2(dy, dx) - x[2]
        y += [r - math.sqrt(q), (brg - pred_b + math.pi) % (2 * math.pi) - math.pi]
        R += [f.range_std**2, f.bearing_std**2]
    H, y = np.array(H), np.array(y)
    S = H @ P @ H.T + np.diag(R)
    K = P @ H.T @ np.linalg.inv(S)
    return x + K @ y, (np.eye(3) - K @ H) @ P


def test_ukf_equals_a_kalman_filter_where_the_models_are_linear():
    """A near-linear case: a belief of 1e-4 m and 1e-6 rad, wheel noise scaled down so that it
    stays that tight, landmarks 0.3 m away: the models' curvature over the sigma-point spread
    is ~1e-7 of the quantities, and there the C UKF (double) equals the Kalman filter."""
    from blurnav.runtime_py.c_core import CPoseUKF

    tight = ["filter.wheel_noise_rel=1e-4", "filter.wheel_noise_abs=1e-6"]
    cfg = load_config(overrides=["filter.gate_chi2=0", "filter.yaw_noise_per_m=1e-5", *tight])
    b = cfg.robot.wheel_base
    x = np.array([1.0, 0.5, 0.3])
    P = np.diag([1e-8, 1e-8, 1e-12])
    ukf = CPoseUKF(cfg.filter, b, x, P)
    worst = 0.0
    for k in range(20):
        dl, dr = 0.01 + 1e-4 * k, 0.012
        xp = x + 0.3 * np.array([math.cos(x[2]), math.sin(x[2]), 0.0])
        rows = np.array(
            [
                [xp[0] + 0.3 * math.cos(x[2] + a), xp[1] + 0.3 * math.sin(x[2] + a), 0.0, 0.0]
                for a in (-0.4, 0.1, 0.5)
            ]
        )
        for row in rows:  # the true range and bearing from the KF's predicted pose, noiseless
            dx, dy = row[0] - x[0], row[1] - x[1]
            row[2], row[3] = math.hypot(dx, dy) + 1e-4, math.atan2(dy, dx) - x[2] - 1e-4
        x, P = _kf_step(cfg, x, P, dl, dr, rows, b)
        ukf.predict(dl, dr)
        ukf.update(rows)
        worst = max(worst, _rel(ukf.x, x), _rel(ukf.P, P))
    print(f"UKF vs Kalman filter, worst relative difference in x and P: {worst:.1e}")
    assert worst < 1e-7, worst
