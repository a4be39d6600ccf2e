"""What the state says of the mission: the feature d, the distance to the current waypoint or to
the destination along the path (learning.goal_distance), and what the controller steers by; the
last-leg flag (learning.last_leg) and the RBF blocks it selects; where each may run."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from blurnav.runtime_py.c_core import c_module, runtime_params
from blurnav.runtime_py.features import Features
from blurnav.runtime_py.navigator import Navigator
from blurnav.runtime_py.policies import PolicyError
from blurnav.runtime_py.policies.artifact import write_artifact
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.runtime_py.policies.learned import LearnedPolicy
from blurnav.runtime_py.rbf import RBFGrid
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.cgen import params_header
from blurnav.trainer.compress import compress
from blurnav.trainer.config import load_config
from blurnav.trainer.env import BlurNavEnv
from blurnav.trainer.loop import make_navigator, run_episode
from blurnav.trainer.train import train

WAYPOINTS = [(3.0, 0.0), (3.0, 4.0), (0.0, 4.0)]  # legs of 4 m and 3 m after the first
X0 = [0.0, 0.0, 0.0]


def _nav(cfg, goal_distance, waypoints=WAYPOINTS, runtime="py"):
    P0 = np.diag([0.05**2, 0.05**2, 0.035**2])
    return Navigator(
        cfg.filter,
        cfg.controller,
        cfg.geometry,
        waypoints,
        X0,
        P0,
        runtime=runtime,
        goal_distance=goal_distance,
    )


def _still(nav):
    """One tick standing still with no landmark in view: the estimate stays where it is."""
    return nav.observe(0.0, 0.0, np.zeros((0, 4)))


@pytest.mark.parametrize("runtime", ["py", "c"])
def test_path_distance_adds_the_legs_still_ahead(cfg, runtime):
    way = _still(_nav(cfg, "waypoint", runtime=runtime))
    nav = _nav(cfg, "path", runtime=runtime)
    path = _still(nav)
    x = nav.ukf.x
    to_first = math.hypot(3.0 - x[0], 0.0 - x[1])
    assert way.d == pytest.approx(to_first, abs=1e-12)
    assert path.d == pytest.approx(to_first + 4.0 + 3.0, abs=1e-12)
    assert (path.phi, path.h) == (way.phi, way.h)
    assert nav.d_goal == pytest.approx(to_first, abs=1e-12)


def test_path_distance_counts_only_the_legs_after_the_current_waypoint(cfg):
    nav = _nav(cfg, "path")
    nav.goal_index = 1  # as if the first waypoint had been reached
    f = _still(nav)
    x = nav.ukf.x
    assert f.d == pytest.approx(math.hypot(3.0 - x[0], 4.0 - x[1]) + 3.0, abs=1e-12)
    nav.goal_index = 2
    f = _still(nav)
    assert f.d == pytest.approx(math.hypot(0.0 - x[0], 4.0 - x[1]), abs=1e-12)


def test_one_waypoint_gives_the_same_features_either_way(cfg):
    a = _still(_nav(cfg, "waypoint", [(5.0, 1.0)]))
    b = _still(_nav(cfg, "path", [(5.0, 1.0)]))
    assert a == b


def test_the_controller_steers_by_the_waypoint_distance(cfg):
    """The same tick in both modes: the wheel command is the same, though d differs; near the
    first waypoint the turn-in-place rule (which reads the distance) decides it."""
    near = [(0.3, 0.25), (0.3, 5.0)]  # the first waypoint is close and off to the left
    way, path = _nav(cfg, "waypoint", near), _nav(cfg, "path", near)
    fw, fp = _still(way), _still(path)
    assert fp.d > fw.d + 4.0
    cw, cp = way.command(fw, 1.0), path.command(fp, 1.0)
    assert cw == cp
    assert cw.v == 0.0, "the waypoint is inside the turning circle: the robot turns in place"


def test_an_unknown_goal_distance_is_refused(cfg):
    with pytest.raises(ValueError, match="goal_distance"):
        _nav(cfg, "euclid")


@pytest.fixture(scope="module")
def path_cfg():
    return load_config(None, ['learning.goal_distance="path"'])


def _trained(tmp_path_factory, cfg, scenario):
    """A policy of two learning episodes under `cfg` (what the file says, not how good it is)."""
    p = tmp_path_factory.mktemp("policy") / "p.json"
    train(cfg, scenario, 2, 1, p, runtime="c")
    return p


@pytest.fixture(scope="module")
def path_policy(tmp_path_factory, path_cfg, hallway):
    return _trained(tmp_path_factory, path_cfg, hallway)


def test_a_policy_learned_on_the_path_distance_says_so_and_runs_only_where_d_is_that(
    path_cfg, cfg, hallway, path_policy
):
    doc = json.loads(path_policy.read_text())
    assert doc["rbf"]["goal_distance"] == "path"
    pol = LearnedPolicy.load(path_policy)
    assert pol.goal_distance == "path"
    assert run_episode(path_cfg, hallway, pol, 1, runtime="c").ticks > 0
    with pytest.raises(PolicyError, match="reads d as the path distance"):
        make_navigator(cfg, hallway, pol)


def test_the_shipped_config_writes_no_goal_distance_and_reads_eq_7(cfg, learned_shipped):
    doc = json.loads(learned_shipped.read_text())
    assert "goal_distance" not in doc["rbf"] and "last_leg" not in doc["rbf"]

    assert LearnedPolicy.load(learned_shipped).goal_distance == "waypoint"


@pytest.fixture(scope="module")
def learned_shipped(tmp_path_factory, cfg, hallway):
    return _trained(tmp_path_factory, cfg, hallway)


def _compress(cfg, scenario, policy, out, header):
    """`blurnav compress` on 3 sampled and 2 validation worlds, K <= 2, on the C core."""
    return compress(
        cfg,
        scenario,
        policy,
        out,
        header,
        "x",
        3,
        validation_episodes=2,
        runtime="c",
        max_clusters=2,
    )


def test_a_path_distance_policy_compresses_but_gets_no_c_header(
    tmp_path, path_cfg, hallway, path_policy
):
    header = tmp_path / "nav_policy_data.h"
    with pytest.raises(ValueError, match="no header"):
        _compress(path_cfg, hallway, path_policy, tmp_path / "c.json", header)
    assert list(tmp_path.iterdir()) == [], "refused before any work: nothing written"
    doc, _ = _compress(path_cfg, hallway, path_policy, tmp_path / "c.json", None)
    assert doc["goal_distance"] == "path"
    assert ClusterPolicy.load(tmp_path / "c.json").goal_distance == "path"


def test_the_c_runtime_refuses_a_path_distance_config(path_cfg, cfg):
    m = c_module(True)
    with pytest.raises(ValueError, match="goal_distance = 'path'"):
        runtime_params(m, path_cfg)
    with pytest.raises(ValueError, match="goal_distance = 'path'"):
        params_header(path_cfg)
    assert runtime_params(m, cfg).decision_ticks == cfg.decision_ticks


def test_a_cluster_file_with_an_unknown_goal_distance_is_refused(tmp_path):
    doc = json.loads((Path(__file__).parent / "data" / "clusters_fixture.json").read_text())
    doc.pop("sha256", None)
    doc["goal_distance"] = "crow"
    write_artifact(doc, tmp_path / "c.json")
    with pytest.raises(PolicyError, match="'goal_distance' must be one of waypoint, path"):
        ClusterPolicy.load(tmp_path / "c.json")


def test_the_last_leg_flag_follows_the_current_waypoint(cfg):
    nav = _nav(cfg, "waypoint")
    assert _still(nav).last is False
    nav.goal_index = 2
    assert _still(nav).last is True
    assert _still(_nav(cfg, "waypoint", [(5.0, 1.0)])).last is True


def test_a_last_leg_grid_has_a_block_per_kind_of_goal():
    plain = RBFGrid((4, 3, 3), (0.0, 9.0), (-16.0, -6.0), 1.0)
    split = RBFGrid((4, 3, 3), (0.0, 9.0), (-16.0, -6.0), 1.0, last_leg=True)
    n = plain.n_features
    assert split.n_features == 2 * n
    a, b = split.features(2.0, 0.3, -9.0, True), split.features(2.0, 0.3, -9.0, False)
    assert np.array_equal(a[:n], plain.features(2.0, 0.3, -9.0)) and not a[n:].any()
    assert np.array_equal(b[n:], plain.features(2.0, 0.3, -9.0)) and not b[:n].any()
    assert np.array_equal(plain.features(2.0, 0.3, -9.0, False), plain.features(2.0, 0.3, -9.0))
    with pytest.raises(ValueError, match="last_leg"):
        RBFGrid((4, 3, 3), (0.0, 9.0), (-16.0, -6.0), 1.0, last_leg=1)


def test_a_last_leg_policy_chooses_by_the_kind_of_goal():
    grid = RBFGrid((4, 3, 3), (0.0, 9.0), (-16.0, -6.0), 1.0, last_leg=True)
    n = grid.n_features // 2
    W = np.zeros((2, 2 * n))
    W[1, :n] = 1.0  # heading for the destination: the fast action is worth more
    W[0, n:] = 1.0  # heading for a corner: the slow one
    pol = LearnedPolicy(grid, W, (0.2, 1.0))
    assert pol(Features(2.0, 0.0, -9.0, True)) == 1.0
    assert pol(Features(2.0, 0.0, -9.0, False)) == 0.2


@pytest.fixture(scope="module")
def last_cfg():
    return load_config(None, ["learning.last_leg=true"])


def test_the_environment_shows_the_last_leg_flag_only_when_the_learner_reads_it(cfg, last_cfg):
    multi = load_scenario("multi")
    assert len(multi.waypoints) > 1
    env = BlurNavEnv(multi, last_cfg, runtime="c")
    obs, _ = env.reset(seed=3)
    assert obs.shape == (4,) and env.observation_space.contains(obs) and obs[3] == 0.0
    plain, _ = BlurNavEnv(multi, cfg, runtime="c").reset(seed=3)
    assert plain.shape == (3,) and np.array_equal(plain, obs[:3])


def test_a_last_leg_policy_is_learned_saved_and_refused_by_the_compression(
    tmp_path, last_cfg, hallway
):
    p = tmp_path / "p.json"
    train(last_cfg, load_scenario("multi"), 2, 1, p, runtime="c")
    doc = json.loads(p.read_text())
    assert doc["rbf"]["last_leg"] is True
    pol = LearnedPolicy.load(p)
    n = pol.grid.n_features // 2
    assert pol.grid.last_leg and pol.weights.shape[1] == 2 * n
    W = np.asarray(doc["weights"])
    assert not np.allclose(W[:, n:], last_cfg.learning.initial_q), "the corner block learned"
    with pytest.raises(ValueError, match="last_leg"):
        _compress(last_cfg, hallway, p, tmp_path / "c.json", None)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["p.json"], "refused before any work"
