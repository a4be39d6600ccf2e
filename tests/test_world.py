import math

import numpy as np
import pytest

from blurnav.sim.blur import detection_probability
from blurnav.sim.landmarks import LandmarkMap, draw_landmarks
from blurnav.trainer.config import load_config
from blurnav.trainer.loop import make_world


def _drive_straight(world, speed, ticks):
    for _ in range(ticks):
        world.step(speed, speed)


@pytest.mark.parametrize("seed", range(6))
def test_systematic_yaw_error_is_5_deg_per_metre(hallway, seed):
    cfg = load_config(overrides=["world.wheel_slip_rel=0", "world.wheel_slip_abs=0"])
    w = make_world(cfg, hallway, seed)
    th0, start = w.pose[2], w.pose[:2].copy()
    reported = 0.0
    for _ in range(30):  # 3 s at 0.5 m/s after the ramp: about 1.4 m
        w.step(0.5, 0.5)
        reported += 0.5 * sum(w.sense().odometry)
    travelled = math.dist(start, w.pose[:2])
    yaw = w.pose[2] - th0
    # the odometry reports straight travel, the true motion turns by 5 deg per metre
    assert w.sense().odometry[0] == pytest.approx(w.sense().odometry[1])
    assert math.degrees(abs(yaw)) / reported == pytest.approx(5.0, rel=0.01)
    assert math.copysign(1, yaw) == w.yaw_sign
    assert travelled == pytest.approx(reported, rel=0.01)


@pytest.mark.parametrize("seed", [0, 7])
def test_wheel_slip_is_two_normal_draws_per_tick_of_the_motion_stream(cfg, hallway, seed):
    """The slip drawn a block ahead equals, tick by tick and to the bit, drawing it each tick
    as normal(0, std, size=2) twice from the motion stream (past two blocks)."""
    w = make_world(cfg, hallway, seed)
    motion = np.random.default_rng(np.random.SeedSequence(seed).spawn(3)[1])
    p = cfg.world
    for _ in range(300):
        rel = motion.normal(0.0, p.wheel_slip_rel, size=2)
        add = motion.normal(0.0, p.wheel_slip_abs, size=2)
        expected = np.array([*rel, *add])
        assert np.array(w._slip()).tobytes() == expected.tobytes()


def test_yaw_error_sign_is_random_per_episode(cfg, hallway):
    signs = {make_world(cfg, hallway, s).yaw_sign for s in range(20)}
    assert signs == {-1.0, 1.0}


def test_same_seed_same_world_other_seed_other_world(cfg, hallway):
    a, b, c = (make_world(cfg, hallway, s) for s in (7, 7, 8))
    assert np.array_equal(a.landmarks.positions, b.landmarks.positions)
    assert np.array_equal(a.pose, b.pose) and a.yaw_sign == b.yaw_sign
    assert len(a.landmarks) != len(c.landmarks) or not np.allclose(
        a.landmarks.positions, c.landmarks.positions
    )


def test_landmark_density(hallway):
    rng = np.random.default_rng(0)
    area = 10.0 * 2.0
    counts = [len(draw_landmarks(hallway.mapped, 40.0, rng)) for _ in range(50)]
    # Poisson: mean 800, std of the mean over 50 draws 4
    assert np.mean(counts) == pytest.approx(800, abs=16)
    pts = draw_landmarks(((0, 0, 2, 2), (1, 0, 3, 2)), 50.0, rng)  # overlap counted once
    assert len(pts) == pytest.approx(50 * 6, abs=4 * math.sqrt(300))
    assert area  # the hallway's mapped area


def test_grid_index_matches_brute_force():
    rng = np.random.default_rng(1)
    pts = rng.uniform(-3, 7, size=(2000, 2))
    grid = LandmarkMap(pts, cell=0.5)
    for _ in range(50):
        x0, y0 = rng.uniform(-4, 7, 2)
        x1, y1 = x0 + rng.uniform(0, 2), y0 + rng.uniform(0, 2)
        got = set(grid.in_box(x0, y0, x1, y1).tolist())
        inside = np.flatnonzero(
            (pts[:, 0] >= x0) & (pts[:, 0] <= x1) & (pts[:, 1] >= y0) & (pts[:, 1] <= y1)
        )
        assert set(inside.tolist()) <= got


def _in_footprint(world):
    r = world.robot
    x, y, th = world.pose
    d = world.landmarks.positions - [x, y]
    fx = math.cos(th) * d[:, 0] + math.sin(th) * d[:, 1]
    fy = -math.sin(th) * d[:, 0] + math.cos(th) * d[:, 1]
    return int(
        np.sum(
            (np.abs(fx - r.camera_offset) <= r.camera_depth / 2)
            & (np.abs(fy) <= r.camera_width / 2)
        )
    )


@pytest.mark.parametrize("speed", [0.0, 0.2, 0.25, 0.3, 1.0])
def test_camera_detects_with_eq13_at_true_speed(cfg, hallway, speed):
    w = make_world(cfg, hallway, 3)
    w.body.velocity = (speed * math.cos(w.pose[2]), speed * math.sin(w.pose[2]))
    n_view = _in_footprint(w)
    assert n_view > 0
    frames = 400
    seen = sum(len(w.sense().observation) for _ in range(frames))
    p = detection_probability(speed, cfg.blur)
    n = n_view * frames
    assert seen / n == pytest.approx(p, abs=4 * math.sqrt(p * (1 - p) / n) + 1e-3)


def test_observation_geometry_is_robot_frame(hallway):
    cfg = load_config(overrides=["world.range_std=0", "world.bearing_std=0"])
    w = make_world(cfg, hallway, 5)
    x, y, th = w.pose
    rows = w.sense().observation.rows
    assert len(rows) > 0
    for lx, ly, r, b in rows:
        assert r == pytest.approx(math.hypot(lx - x, ly - y))
        assert b == pytest.approx(math.atan2(ly - y, lx - x) - th)
    assert np.all(np.diff(rows[:, 2]) >= 0), "nearest first"


def test_obstacle_stop_blocks_forward_motion_and_counts(cfg, hallway):
    w = make_world(cfg, hallway, 2)
    w.body.angle = math.pi / 2  # face the wall at y = +1
    for _ in range(40):
        w.step(0.5, 0.5)
    assert w.stops == 1
    x, y, th = w.pose
    front = y + cfg.robot.length / 2
    assert front < 1.0, "never touches the wall"
    # rotation stays allowed
    th0 = w.pose[2]
    for _ in range(10):
        w.step(-0.2, 0.2)
    assert abs(w.pose[2] - th0) > 0.1


@pytest.mark.parametrize("refire_s", [0.0, 1.0])
def test_a_robot_still_pushing_at_the_wall_gets_the_stop_again_only_with_refire(hallway, refire_s):
    # no back-off: the reaction ends with the robot still at the wall, still driving forward
    # (the dead end of a robot whose estimate heads it into the wall)
    cfg = load_config(overrides=["world.stop_backoff_speed=0.0", f"world.stop_refire_s={refire_s}"])
    w = make_world(cfg, hallway, 2)
    w.body.angle = math.pi / 2  # face the wall at y = +1
    while w.stops == 0:
        w.step(0.5, 0.5)
    hold, wait = 20, 10  # ticks: stop_hold_s and stop_refire_s at dt = 0.1 s
    assert cfg.world.stop_hold_s == hold * cfg.world.dt
    for k in range(1, 3 * (hold + wait) + 1):
        w.step(0.5, 0.5)
        assert w.forward_blocked()
        # stopped at tick 0; again after each hold and a wait of pushing
        assert w.stops == (1 + k // (hold + wait) if refire_s else 1), k


def _blocked_by_five_probes(w):
    # the stop check without its one-query shortcut: the five front probes, always
    hl, hw = w.robot.length / 2, w.robot.width / 2
    x, y, th = w.pose
    c, s = math.cos(th), math.sin(th)
    for oy in (-hw, -hw / 2, 0.0, hw / 2, hw):
        front = (x + c * hl - s * oy, y + s * hl + c * oy)
        hit = w.space.point_query_nearest(front, w.p.stop_distance, w._wall_filter)
        if hit is not None and -(c * hit.gradient[0] + s * hit.gradient[1]) > 0.0:
            return True
    return False


def test_stop_check_shortcut_gives_the_five_probe_answer(cfg, hallway):
    # poses all over the hallway's width, most of them near a wall: blocked and not
    w = make_world(cfg, hallway, 4)
    rng = np.random.default_rng(0)
    answers = []
    for _ in range(3000):
        w.body.position = (rng.uniform(0.0, 8.0), rng.uniform(-1.0, 1.0))
        w.body.angle = rng.uniform(-math.pi, math.pi)
        w.space.reindex_shapes_for_body(w.body)
        answers.append(w.forward_blocked())
        assert answers[-1] == _blocked_by_five_probes(w), (w.pose, answers[-1])
    assert 0.05 < np.mean(answers) < 0.95


def test_step_rejects_non_finite_command(cfg, hallway):
    w = make_world(cfg, hallway, 2)
    with pytest.raises(ValueError, match="finite"):
        w.step(math.nan, 0.0)


def test_mismatch_rate_attaches_wrong_map_positions(hallway):
    cfg = load_config(overrides=["world.mismatch_rate=0.5"])
    w = make_world(cfg, hallway, 4)
    x, y, th = w.pose
    wrong = total = 0
    for _ in range(200):
        for lx, ly, r, _b in w.sense().observation.rows:
            total += 1
            wrong += abs(math.hypot(lx - x, ly - y) - r) > 0.1
    assert total > 100 and wrong / total == pytest.approx(0.5, abs=0.1)


@pytest.mark.parametrize("name", ["dual", "fast"])
def test_the_simulator_still_produces_the_kept_sensor_logs(name):
    """Change indication for the simulator: re-recording a kept trace (same scenario, policy and
    seed) gives its wheel travel and detections again. The kept logs were recorded before the
    gate and the heading margin became the filter's defaults, and with a decision every 0.5 s;
    the filter and the policy steer the robot, so they are re-recorded as then. Regenerate with
    `python -m tools.record` when a change to the world is intended."""
    import json
    from pathlib import Path

    from blurnav.sim.scenario import load_scenario
    from tools.record import record

    kept = json.loads((Path(__file__).parent / "data" / f"trace_hallway_{name}.json").read_text())
    overrides = ["filter.gate_chi2=0", "filter.yaw_noise_per_m=0", "policy.decision_period=0.5"]
    cfg = load_config(overrides=overrides)
    scenario = load_scenario(kept["scenario"])
    new = record(cfg, scenario, kept["policy"], kept["seed"], len(kept["ticks"]))
    assert len(new["ticks"]) == len(kept["ticks"])
    for k, (a, b) in enumerate(zip(kept["ticks"], new["ticks"], strict=True)):
        np.testing.assert_allclose(b["odometry"], a["odometry"], rtol=0, atol=1e-9, err_msg=k)
        assert len(b["rows"]) == len(a["rows"]), k
        if a["rows"]:
            np.testing.assert_allclose(b["rows"], a["rows"], rtol=0, atol=1e-9, err_msg=k)


def test_the_stop_fires_for_a_side_wall_once_the_corner_is_within_stop_distance(cfg, hallway):
    # docs/choices.md: with the heading toward a side wall by any angle, the stop fires once the
    # robot is W/2 - 0.35 m off the centre line (walls at y = -1 and +1, 1 cm half thick here)
    w = make_world(cfg, hallway, 2)
    edge = 1.0 - 0.01 - cfg.world.stop_distance - cfg.robot.width / 2
    assert edge == pytest.approx(0.65)

    def blocked(y, heading_deg):
        w.body.position, w.body.angle = (4.0, y), math.radians(heading_deg)
        w.space.reindex_shapes_for_body(w.body)
        return w.forward_blocked()

    assert blocked(-edge - 0.005, -0.5)  # just past it, turned half a degree toward the wall
    assert not blocked(-edge + 0.01, -0.5)  # short of it
    assert not blocked(-edge - 0.005, 0.5)  # past it, turned away: drives on
    assert blocked(edge + 0.005, 0.5)  # the same at the other wall


def test_the_stop_keeps_a_dual_mode_rule_off_the_walls_of_the_building_family():
    # docs/choices.md: "in danger of running into an obstacle, it is immediately stopped"; the
    # stop reaches 0.15 m around the front edge, so a robot that drifts toward a wall at a
    # shallow angle stops before it touches. A stop that looks only straight ahead (a box of
    # the robot's width) lets it grind along the wall: this test fails for it (about 10 % of
    # the ticks in contact on these five worlds). Steering at the goal (lookahead 0) lets the
    # robot drift to the walls, so the stop is what keeps it off them.
    from blurnav.runtime_py.policies import parse_policy
    from blurnav.sim.generator import generate, load_family
    from blurnav.trainer.loop import Episode, InProcess, make_navigator

    cfg = load_config("configs/building.toml", ["controller.lookahead=0"])
    family = load_family("building")
    policy = parse_policy("dual:-7.6", cfg.policy)
    touching, ticks, stops = 0, 0, 0
    for seed in range(3001, 3006):
        scenario = generate(family, seed)
        world = make_world(cfg, scenario, seed)
        robot = next(iter(world.body.shapes))

        def count(_tick, _episode, world=world, robot=robot):
            nonlocal touching, ticks
            ticks += 1
            touching += bool(world.space.shape_query(robot))

        nav = make_navigator(cfg, scenario, policy, "py")
        result = Episode(cfg, scenario, seed, InProcess(nav), world=world, on_tick=count).run()
        assert result.success
        stops += result.stops
    assert stops > 0  # the worlds bring the robot near their walls
    assert ticks > 1000 and touching == 0


def test_steering_along_the_leg_takes_a_localized_robot_through_a_1_m_corridor():
    # docs/choices.md: steering at the goal, the 5 deg/m yaw error carries a localized robot
    # sideways over a long leg until the stop jams it against a side wall; steering at the
    # leg's point a metre ahead (controller.lookahead, the main job's config) keeps it on the
    # line. The long family's world 5042 is a 1.0 m corridor of 30.8 m.
    from blurnav.runtime_py.policies import parse_policy
    from blurnav.sim.generator import generate, load_family
    from blurnav.trainer.loop import run_episode

    scenario = generate(load_family("long"), 5042)
    runs = {}
    for lookahead in (0.0, 1.0):
        cfg = load_config("configs/building.toml", [f"controller.lookahead={lookahead}"])
        policy = parse_policy("dual:-11", cfg.policy)
        runs[lookahead] = run_episode(cfg, scenario, policy, 5042, runtime="c")
    assert runs[0.0].stops >= 100 and not runs[0.0].success
    assert runs[1.0].stops == 0 and runs[1.0].success
