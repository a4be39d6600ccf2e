"""nav_runtime_step against runtime_py.Navigator with the same cluster policy, tick by tick, on
the recorded sensor logs (open loop: both see the same inputs)."""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from blurnav.runtime_py.c_core import CPolicyData, c_module, runtime_params
from blurnav.runtime_py.navigator import Navigator
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.sim.generator import generate, load_family
from blurnav.sim.scenario import leg_rooms, load_scenario
from blurnav.trainer.config import load_config
from blurnav.trainer.loop import make_navigator, make_world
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
    rooms = ffi.new("double[]", list(leg_rooms(scenario, cfg.world.lost_margin)))
    status = lib.nav_runtime_init(
        rt, p, wps, rooms, len(scenario.waypoints), trace["x0"], list(np.ravel(trace["P0"]))
    )
    assert status == lib.NAV_OK
    _KEEP.extend([p, wps, rooms])
    return rt


_KEEP = []  # what the runtimes point at outlives them


@pytest.mark.parametrize("lookahead", [0.0, 1.0])
@pytest.mark.parametrize("name", TRACES)
def test_c_runtime_step_equals_the_python_navigator(mod, cfg, name, policy_data, lookahead):
    """With controller.lookahead the C runtime steers at the leg's point ahead as
    runtime_py.controller.steer_target does (the replay's estimate leaves the leg's line)."""
    if lookahead:
        cfg = load_config(overrides=[f"controller.lookahead={lookahead}"])
    trace = json.loads((DATA / name).read_text())
    scenario = load_scenario("hallway")
    policy = ClusterPolicy.load(DATA / "clusters_fixture.json")
    nav = make_navigator(cfg, scenario, policy)
    at_goal = make_navigator(load_config(), scenario, policy)  # lookahead 0
    rt = _c_runtime(mod, cfg, scenario, trace, policy_data)
    cmd = mod.ffi.new("nav_wheel_cmd_t *")
    speeds, steered_apart = set(), 0
    for tick in trace["ticks"]:
        rows = np.array(tick["rows"]).reshape(-1, 4)
        out = nav.step(*tick["odometry"], rows)
        steered_apart += at_goal.step(*tick["odometry"], rows).command != out.command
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
    assert (steered_apart > 0) == (lookahead > 0)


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
        lib.nav_runtime_init(
            bad, p, wps, ffi.NULL, 1, [0.0] * 3, [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4]
        )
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


def _room_policy() -> ClusterPolicy:
    """The fixture's scales and ranges with two cluster sets (learning.last_leg) and h read
    against the leg's room (learning.room), velocities spread so that most cells differ."""
    fx = ClusterPolicy.load(DATA / "clusters_fixture.json")
    rng = np.random.default_rng(5)
    means = np.column_stack(
        [rng.uniform(0, 1, 8), rng.uniform(0.4, 0.6, 8), rng.uniform(0.2, 0.9, 8)]
    )
    vel = [0.1, 1.0, 0.3, 0.2, 1.0, 0.4, 0.1, 1.0]
    return ClusterPolicy(
        fx.offset, fx.scale, means, vel, lo=fx.lo, hi=fx.hi, last_count=3, room=True
    )


def test_room_and_last_leg_features_are_computed_in_c_as_in_python(mod, cfg):
    """A generated world of three legs (building family, world 4), driven closed-loop by the
    Python navigator with a room and last-leg cluster policy and rooms that differ per leg (the
    mission's; the feature's arithmetic does not depend on where they come from); the C runtime
    sees the same sensor data and rooms. Each tick: the same goal, the same last-leg flag, ln(room)
    of each leg bit for bit (glibc's log of the same double, as the navigator takes it), h
    against the room as Python's within the filter's parity (1e-9), the same target velocity."""
    scenario = generate(load_family("building"), 4)
    rooms = (0.5, 1.75, 3.125)  # whole multiples of the mission frame's 1/64 m
    assert len(scenario.waypoints) == 3
    policy = _room_policy()
    w = cfg.world
    P0 = np.diag([w.init_xy_std**2, w.init_xy_std**2, w.init_theta_std**2])
    nav = Navigator(
        cfg.filter, cfg.controller, cfg.geometry, scenario.waypoints, scenario.start, P0, policy,
        cfg.decision_ticks, "py", "waypoint", rooms,
    )  # fmt: skip
    world = make_world(cfg, scenario, 4)
    data = CPolicyData(mod, policy)
    ffi, lib = mod.ffi, mod.lib
    p = runtime_params(mod, cfg, data)
    rt = ffi.new("nav_runtime_t *")
    wps = ffi.new("double[][2]", [list(x) for x in scenario.waypoints])
    c_rooms = ffi.new("double[]", list(rooms))
    assert (
        lib.nav_runtime_init(rt, p, wps, c_rooms, 3, list(scenario.start), P0.ravel().tolist()) == 0
    )
    assert [rt.h_shift[i] for i in range(3)] == [math.log(r) for r in rooms] == nav._h_shift
    assert (
        lib.nav_runtime_init(rt, p, wps, ffi.NULL, 3, list(scenario.start), P0.ravel().tolist())
        == lib.NAV_E_ARG
    )
    cmd = ffi.new("nav_wheel_cmd_t *")
    lasts, goals, speeds = set(), set(), set()
    for _ in range(3000):
        r = world.sense()
        rows = r.observation.rows
        out = nav.step(r.odometry[0], r.odometry[1], rows)
        obs = ffi.new("nav_obs_t[]", [tuple(x) for x in rows] or 1)
        assert lib.nav_runtime_step(rt, *r.odometry, obs, len(rows), cmd) == 0
        assert rt.goal_index == nav.goal_index
        assert bool(rt.last) == out.features.last
        assert rt.h_feature == pytest.approx(out.features.h, rel=1e-9, abs=1e-12)
        assert rt.v_target == pytest.approx(out.v_target, abs=1e-7)
        lasts.add(out.features.last)
        goals.add(nav.goal_index)
        speeds.add(round(out.v_target, 3))
        world.step(out.command.v_left, out.command.v_right)
        if world.ended() is not None:
            break
    assert world.ended() == "goal"
    assert goals == {0, 1, 2} and lasts == {False, True} and len(speeds) >= 3
