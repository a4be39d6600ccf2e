"""nav_runtime_step against runtime_py.Navigator with the same cluster policy, tick by tick, on
the recorded sensor logs (open loop: both see the same inputs)."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from blurnav.runtime_py.c_core import runtime_params
from blurnav.runtime_py.cbuild import build_runtime_module
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.loop import make_navigator
from tools.parity import TRACES

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data"


@pytest.fixture(scope="module")
def mod(tmp_path_factory):
    return build_runtime_module(
        ROOT / "runtime_c" / "fixtures" / "nav_policy_data.h", tmp_path_factory.mktemp("rt")
    )


def _c_runtime(mod, cfg, scenario, trace):
    ffi, lib = mod.ffi, mod.lib
    p = runtime_params(mod, cfg)
    rt = ffi.new("nav_runtime_t *")
    wps = ffi.new("double[][2]", [list(w) for w in scenario.waypoints])
    status = lib.nav_runtime_init(
        rt, p, wps, len(scenario.waypoints), trace["x0"], list(np.ravel(trace["P0"]))
    )
    assert status == lib.NAV_OK
    return rt


@pytest.mark.parametrize("name", TRACES)
def test_c_runtime_step_equals_the_python_navigator(mod, cfg, name):
    trace = json.loads((DATA / name).read_text())
    scenario = load_scenario("hallway")
    policy = ClusterPolicy.load(DATA / "clusters_fixture.json")
    nav = make_navigator(cfg, scenario, policy)
    rt = _c_runtime(mod, cfg, scenario, trace)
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


def test_c_runtime_refuses_bad_setup_and_input(mod, cfg):
    trace = json.loads((DATA / TRACES[0]).read_text())
    scenario = load_scenario("hallway")
    rt = _c_runtime(mod, cfg, scenario, trace)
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
