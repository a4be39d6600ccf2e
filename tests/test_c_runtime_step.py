"""nav_runtime_step against runtime_py.Navigator with the same cluster policy, tick by tick, on
the recorded sensor logs (open loop: both see the same inputs)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from blurnav.runtime_py.c_core import CPolicyData, c_module, runtime_params
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.loop import make_navigator
from tools.parity import TRACES

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"


@pytest.fixture(scope="module")
def mod():
    return c_module(True)


@pytest.fixture(scope="module")
def policy_data(mod):
    return CPolicyData(mod, ClusterPolicy.load(DATA / "clusters_fixture.json"))


def _c_runtime(mod, cfg, scenario, trace, policy_data):
    ffi, lib = mod.ffi, mod.lib
    p = runtime_params(mod, cfg, policy_data)
    rt = ffi.new("nav_runtime_t *")
    wps = ffi.new("double[][2]", [list(w) for w in scenario.waypoints])
    status = lib.nav_runtime_init(
        rt, p, wps, len(scenario.waypoints), trace["x0"], list(np.ravel(trace["P0"]))
    )
    assert status == lib.NAV_OK
    return rt


@pytest.mark.parametrize("name", TRACES)
def test_c_runtime_step_equals_the_python_navigator(mod, cfg, name, policy_data):
    trace = json.loads((DATA / name).read_text())
    scenario = load_scenario("hallway")
    policy = ClusterPolicy.load(DATA / "clusters_fixture.json")
    nav = make_navigator(cfg, scenario, policy)
    rt = _c_runtime(mod, cfg, scenario, trace, policy_data)
    cmd = mod.ffi.new("nav_wheel_cmd_t *")
    speeds = set()
    for tick in trace["ticks"]:
        rows = np.array(tick["rows"]).reshape(-1, 4)
        out = nav.step(*tick["odometry"], rows)
        obs = mod.ffi.new("nav_obs_t[]", [tuple(r) for r in rows] or 1)
        assert mod.lib.nav_runtime_step(rt, *tick["odometry"], obs, len(rows), cmd) == 0
        assert rt.goal_index == nav.goal_index
        assert rt.v_target == pytest.approx(out.v_target, abs=1e-7)
        got = (cmd.v, cmd.omega, cmd.v_left, cmd.v_right)
        c = out.command
        assert np.allclose(got, (c.v, c.omega, c.v_left, c.v_right), rtol=1e-9, atol=1e-12)
        assert np.allclose((rt.d, rt.phi, rt.h), out.features.as_array(), rtol=1e-9, atol=1e-12)
        speeds.add(round(out.v_target, 3))
    assert len(speeds) >= 2, "the replay exercises more than one cluster"


def test_c_runtime_refuses_bad_setup_and_input(mod, cfg, policy_data):
    trace = json.loads((DATA / TRACES[0]).read_text())
    scenario = load_scenario("hallway")
    rt = _c_runtime(mod, cfg, scenario, trace, policy_data)
    lib, ffi = mod.lib, mod.ffi
    cmd = ffi.new("nav_wheel_cmd_t *", (7.0, 7.0, 7.0, 7.0))
    assert lib.nav_runtime_step(rt, float("nan"), 0.0, ffi.NULL, 0, cmd) == lib.NAV_E_NONFINITE
    assert cmd.v == 7.0, "no command on a refused input"
    p = ffi.new("nav_runtime_params_t *")  # zeroed: decision_ticks 0
    bad = ffi.new("nav_runtime_t *")
    wps = ffi.new("double[][2]", [[9.0, 0.0]])
    assert (
        lib.nav_runtime_init(bad, p, wps, 1, [0.0] * 3, [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4])
        == lib.NAV_E_ARG
    )


def _bytes_but_counters(mod, rt) -> tuple[bytes, int, int]:
    """The runtime struct's bytes with the two refusal counters zeroed, and the counters."""
    ffi = mod.ffi
    copy = ffi.new("nav_runtime_t *")
    ffi.memmove(copy, rt, ffi.sizeof("nav_runtime_t"))
    counts = (int(copy.ukf.rejected_nonfinite), int(copy.ukf.rejected_range))
    copy.ukf.rejected_nonfinite = copy.ukf.rejected_range = 0
    return bytes(ffi.buffer(copy)), *counts


def test_a_refused_input_leaves_the_whole_runtime_state_unchanged(mod, cfg, policy_data):
    """nav_runtime.h: a refused sensor input is returned as its status with nothing changed
    (but the one counter that counts it) and *cmd untouched. Each field of each argument, bad
    in each way, after a few valid ticks (so x, P, the goal and the held velocity are live)."""
    trace = json.loads((DATA / TRACES[0]).read_text())
    rt = _c_runtime(mod, cfg, load_scenario("hallway"), trace, policy_data)
    lib, ffi = mod.lib, mod.ffi
    cmd = ffi.new("nav_wheel_cmd_t *")
    for tick in trace["ticks"][:12]:
        rows = [tuple(r) for r in np.array(tick["rows"]).reshape(-1, 4)] or [(0.0,) * 4]
        n = len(tick["rows"]) // 4
        assert (
            lib.nav_runtime_step(rt, *tick["odometry"], ffi.new("nav_obs_t[]", rows), n, cmd) == 0
        )
    good_obs = (0.5, 0.1, 0.3, 0.2)
    nan, inf, big = float("nan"), float("inf"), 1e6
    cases = [  # (d_left, d_right, observations, status, counter index)
        (nan, 0.01, [good_obs], lib.NAV_E_NONFINITE, 0),
        (0.01, inf, [good_obs], lib.NAV_E_NONFINITE, 0),
        (big, 0.01, [good_obs], lib.NAV_E_RANGE, 1),
        (0.01, -big, [good_obs], lib.NAV_E_RANGE, 1),
    ]
    for field in range(4):  # each field of an observation, the second of two
        for bad, status, counter in ((nan, lib.NAV_E_NONFINITE, 0), (-inf, lib.NAV_E_NONFINITE, 0)):
            o = list(good_obs)
            o[field] = bad
            cases.append((0.01, 0.01, [good_obs, tuple(o)], status, counter))
    for field, bad in ((0, 1e9), (1, -1e9), (2, -0.1), (2, 1e9)):  # map coordinates and range
        o = list(good_obs)
        o[field] = bad
        cases.append((0.01, 0.01, [good_obs, tuple(o)], lib.NAV_E_RANGE, 1))
    for d_left, d_right, obs, status, counter in cases:
        before, *counts = _bytes_but_counters(mod, rt)
        cmd_before = bytes(ffi.buffer(cmd))
        got = lib.nav_runtime_step(rt, d_left, d_right, ffi.new("nav_obs_t[]", obs), len(obs), cmd)
        after, *counts_after = _bytes_but_counters(mod, rt)
        assert got == status, (d_left, d_right, obs)
        assert after == before, f"state changed on a refused input {(d_left, d_right, obs)}"
        assert bytes(ffi.buffer(cmd)) == cmd_before
        want = list(counts)
        want[counter] += 1
        assert counts_after == want
    # a NULL observation array with n > 0 is an argument error, with nothing counted
    before = bytes(ffi.buffer(rt))
    assert lib.nav_runtime_step(rt, 0.01, 0.01, ffi.NULL, 2, cmd) == lib.NAV_E_ARG
    assert bytes(ffi.buffer(rt)) == before
