"""The world's tick in C (sim/csrc, sim/tick.py) against the Python reference (sim/reference.py):
the same seed and the same commands give bit-identical readings, poses and counters."""

import math

import numpy as np
import pytest

from blurnav.sim import tick as tick_mod
from blurnav.sim.landmarks import LandmarkMap
from blurnav.sim.reference import ReferenceWorld
from blurnav.sim.scenario import load_scenario
from blurnav.sim.world import World
from blurnav.trainer.config import load_config


def _pair(cfg, scenario, seed):
    args = (cfg.world, cfg.blur, cfg.robot, scenario, seed)
    return World(*args), ReferenceWorld(*args)


def _assert_same_run(cfg, scenario, seed, ticks, command):
    """Drive both worlds with command(k, pose) and compare everything they report, bit for bit;
    returns the C world and how many frames saw a landmark."""
    fast, ref = _pair(cfg, scenario, seed)
    seen = 0
    for k in range(ticks):
        a, b = fast.sense(), ref.sense()
        assert a.odometry == b.odometry, k
        assert a.stopped == b.stopped, k
        assert a.observation.rows.shape == b.observation.rows.shape, k
        assert np.array_equal(a.observation.rows, b.observation.rows), k
        seen += len(a.observation) > 0
        v_left, v_right = command(k, fast.pose)
        fast.step(v_left, v_right)
        ref.step(v_left, v_right)
        assert fast._pose() == ref._pose(), k
        assert fast.body_velocity() == ref.body_velocity(), k
        assert fast.distance_travelled == ref.distance_travelled, k
        assert fast.wheel_speed == ref.wheel_speed, k
        assert (fast.stops, fast.forward_blocked()) == (ref.stops, ref.forward_blocked()), k
        state = ("t", "_hold_left", "_pushed_s", "_blocked_prev")  # the obstacle stop's too
        assert [getattr(fast, a) for a in state] == [getattr(ref, a) for a in state], k
    return fast, seen


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_commands_into_the_walls_are_bit_identical(cfg, hallway, seed):
    rng = np.random.default_rng(seed)
    cmds = rng.uniform(-0.3, 1.2, size=(300, 2))
    fast, seen = _assert_same_run(cfg, hallway, seed, 300, lambda k, pose: cmds[k])
    assert fast.stops > 0  # the obstacle stop fired, its back-off and refire ran in both
    assert seen > 100


def test_outdoor_turns_and_a_lost_robot_are_bit_identical(cfg):
    outdoor = load_scenario("outdoor")
    fast, seen = _assert_same_run(cfg, outdoor, 7, 400, lambda k, pose: (0.9, 1.1 + 0.2 * (k % 7)))
    assert seen > 0
    assert fast.distance_travelled > 5.0


def test_wrong_associations_and_dense_landmarks_are_bit_identical(hallway):
    # the mismatch draws follow the detections, before the sort; 400 landmarks per m^2 fill the
    # camera buffers far beyond the shipped 40
    cfg = load_config(overrides=["world.mismatch_rate=0.3", "world.landmark_density=400"])
    rng = np.random.default_rng(5)
    cmds = rng.uniform(0.0, 1.0, size=(80, 2))
    fast, seen = _assert_same_run(cfg, hallway, 5, 80, lambda k, pose: cmds[k])
    assert seen > 20
    assert fast._tick.capacity > 100


def test_capacity_holds_every_box_query():
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.uniform(0, 10, (3000, 2)), rng.normal(4.0, 0.1, (500, 2))])
    lm = LandmarkMap(pts)
    half = 0.37
    cap = lm.max_in_box(half)
    worst = 0
    for x, y in rng.uniform(-1, 11, (3000, 2)):
        worst = max(worst, len(lm.in_box(x - half, y - half, x + half, y + half)))
    assert worst <= cap
    assert cap < len(pts)  # a window of cells, not the whole map


def test_more_landmarks_in_view_than_the_buffers_hold_is_an_error(cfg, hallway):
    w = World(cfg.world, cfg.blur, cfg.robot, hallway, 1)
    w._tick.c.capacity = 1  # as if the capacity bound were wrong
    with pytest.raises(RuntimeError, match="landmarks in the camera's view"):
        for _ in range(20):
            w.sense()
            w.step(0.3, 0.3)


def test_a_stale_build_is_refused(monkeypatch):
    monkeypatch.setattr(tick_mod, "source_hash", lambda: "0" * 16)
    with pytest.raises(tick_mod.WorldTickError, match="built from other sources"):
        tick_mod.tick_module.__wrapped__()


def test_a_chipmunk_of_another_layout_is_refused(monkeypatch):
    monkeypatch.setattr(tick_mod, "_STRUCTS", {"sim_vect_t": ("cpPointQueryInfo", ("shape",))})
    with pytest.raises(tick_mod.WorldTickError, match="not laid out as"):
        tick_mod.tick_module.__wrapped__()


def test_a_non_finite_pose_is_one_clear_error(cfg, hallway):
    w = World(cfg.world, cfg.blur, cfg.robot, hallway, 1)
    w.body.position = (math.nan, 0.0)
    with pytest.raises(ValueError, match="not finite"):
        w.sense()


def test_a_noisy_range_below_zero_is_not_reported(hallway):
    # 0.3 m range noise at 0.2..0.55 m ranges: about a tenth of the draws fall below zero. The
    # draws are the same whatever the noise, so the noiseless run sees every one of those rows.
    rows = {}
    for std in (0.0, 0.3):
        fast, _ = _pair(load_config(overrides=[f"world.range_std={std}"]), hallway, 4)
        frames = []
        for _ in range(200):
            frames.append(fast.sense().observation.rows)
            fast.step(0.3, 0.3)
        rows[std] = np.concatenate(frames)
    assert rows[0.3].shape[0] > 0 and np.all(rows[0.3][:, 2] >= 0.0)
    assert rows[0.3].shape[0] < rows[0.0].shape[0]  # the negative ones were dropped
    # and the reference drops the same rows, bit for bit
    cfg = load_config(overrides=["world.range_std=0.3"])
    _assert_same_run(cfg, hallway, 4, 200, lambda k, pose: (0.3, 0.3))
