"""The room beside each leg (blurnav.sim.scenario.leg_rooms) and the entropy counted by it
(learning.room): what it measures on the shipped and generated worlds, what the navigator makes
of it, and where a policy that reads it may run."""

import json
import math

import numpy as np
import pytest

from blurnav.runtime_py.c_core import c_module, runtime_params
from blurnav.runtime_py.features import pose_entropy
from blurnav.runtime_py.navigator import Navigator
from blurnav.runtime_py.policies import PolicyError, parse_policy
from blurnav.runtime_py.policies.artifact import write_artifact
from blurnav.runtime_py.policies.learned import LearnedPolicy
from blurnav.sim.generator import generate, load_family
from blurnav.sim.scenario import ROOM_MAX, ROOM_RESOLUTION, Scenario, leg_rooms, load_scenario
from blurnav.trainer.compress import compress
from blurnav.trainer.config import load_config
from blurnav.trainer.loop import make_navigator, run_episode
from blurnav.trainer.train import train


def _open(walls=(), fails=True, waypoints=((6.0, 0.0),)):
    return Scenario(
        name="t",
        timeout_s=10.0,
        start=(0.0, 0.0, 0.0),
        waypoints=waypoints,
        walls=walls,
        mapped=((-1.0, -1.5, 7.0, 1.5),),
        leaving_map_fails=fails,
    )


def test_the_shipped_corridors_have_their_half_width_and_outdoors_the_band_plus_the_margin():
    assert leg_rooms(load_scenario("hallway"), 1.0) == (1.0,)
    assert leg_rooms(load_scenario("hallway_2m"), 1.0) == (1.0,)
    assert leg_rooms(load_scenario("multi"), 1.0) == (1.0, 1.0, 1.0)
    # bands 4 m wide, leaving them by more than the margin fails
    assert leg_rooms(load_scenario("outdoor"), 1.0) == pytest.approx((3.0, 3.0, 3.0))
    assert leg_rooms(load_scenario("outdoor"), 0.5) == pytest.approx((2.5, 2.5, 2.5))


@pytest.mark.parametrize("name", ["office", "narrow", "turns", "yard"])
def test_a_generated_world_gives_each_leg_half_its_width(name):
    fam = load_family(name)
    for seed in (1, 2, 3):
        s = generate(fam, seed)
        x0, y0, x1, y1 = s.mapped[0]
        half = min(x1 - x0, y1 - y0) / 2.0  # the first band's width across its leg
        want = half + (1.0 if fam.kind == "open" else 0.0)
        # rounded to the mission frame's resolution
        rooms = leg_rooms(s, 1.0)
        assert rooms == pytest.approx((want,) * len(s.waypoints), abs=ROOM_RESOLUTION / 2)
        assert all(r / ROOM_RESOLUTION == round(r / ROOM_RESOLUTION) for r in rooms)


def test_the_narrowest_point_of_a_leg_sets_its_room():
    pinch = (((3.0, 0.4), (3.5, 0.4)),)  # a 0.5 m wall 0.4 m beside the middle of the leg
    assert leg_rooms(_open(pinch), 1.0) == pytest.approx((0.4,), abs=ROOM_RESOLUTION / 2)
    beyond = (((8.0, 0.4), (9.0, 0.4)),)  # beside the line, but past the leg's end
    assert leg_rooms(_open(beyond), 1.0) == pytest.approx((2.5,))


def test_a_leg_with_nothing_beside_it_gets_the_cap():
    assert leg_rooms(_open(fails=False), 1.0) == (ROOM_MAX,)


def _nav(cfg, rooms, policy=None):
    P0 = np.diag([0.05**2, 0.05**2, 0.035**2])
    waypoints = [(3.0, 0.0), (3.0, 4.0)]
    return Navigator(
        cfg.filter, cfg.controller, cfg.geometry, waypoints, [0, 0, 0], P0, policy, rooms=rooms
    )


def _still(nav):
    return nav.observe(0.0, 0.0, np.zeros((0, 4)))


def test_the_entropy_counts_the_lateral_error_in_units_of_the_current_legs_room(cfg):
    nav = _nav(cfg, [2.0, 0.5])
    f = _still(nav)
    assert f.h == pytest.approx(pose_entropy(nav.ukf.P) - math.log(2.0), abs=1e-12)
    nav.goal_index = 1  # the second leg, half a metre of room
    f = _still(nav)
    assert f.h == pytest.approx(pose_entropy(nav.ukf.P) + math.log(2.0), abs=1e-12)
    # a 1 m room (the hallway's) leaves eq. 9's h as it is
    a, b = _still(_nav(cfg, [1.0, 1.0])), _still(_nav(cfg, None))
    assert a == b


@pytest.mark.parametrize("rooms", [[1.0], [1.0, 0.0], [1.0, -2.0], [1.0, float("nan")]])
def test_rooms_that_are_not_one_positive_room_per_waypoint_are_refused(cfg, rooms):
    with pytest.raises(ValueError, match="one positive room"):
        _nav(cfg, rooms)


@pytest.fixture(scope="module")
def room_cfg():
    return load_config(None, ["learning.room=true"])


@pytest.fixture(scope="module")
def room_policy(tmp_path_factory, room_cfg):
    p = tmp_path_factory.mktemp("policy") / "p.json"
    train(room_cfg, load_scenario("outdoor"), 2, 1, p, runtime="c")
    return p


def test_a_room_policy_says_so_and_runs_only_where_h_is_counted_by_the_room(
    cfg, room_cfg, room_policy
):
    doc = json.loads(room_policy.read_text())
    assert doc["rbf"]["room"] is True
    pol = LearnedPolicy.load(room_policy)
    assert pol.room is True
    outdoor = load_scenario("outdoor")
    nav = make_navigator(room_cfg, outdoor, pol)
    assert nav._h_shift == pytest.approx([math.log(3.0)] * 3)
    assert run_episode(room_cfg, outdoor, pol, 1, runtime="c").ticks > 0
    # the policy says what it reads: a config without the room still gives it the rooms
    assert make_navigator(cfg, outdoor, pol)._h_shift == nav._h_shift
    with pytest.raises(PolicyError, match="relative to the room, this navigator has no rooms"):
        _nav(cfg, None, pol)
    plain = LearnedPolicy(pol.grid, pol.weights, pol.actions)
    with pytest.raises(PolicyError, match="as eq. 9's entropy, this navigator measures it"):
        _nav(cfg, [1.0, 2.0], plain)
    assert make_navigator(room_cfg, outdoor, plain)._h_shift is None
    # the rules read whatever h the navigator gives them
    assert make_navigator(room_cfg, outdoor, parse_policy("dual:-5", room_cfg.policy))


def test_the_shipped_config_writes_no_room_and_its_navigator_none(cfg):
    assert cfg.learning.room is False
    assert make_navigator(cfg, load_scenario("outdoor"), None)._h_shift is None


def test_a_room_value_that_is_not_true_or_false_is_refused(tmp_path, room_policy):
    doc = json.loads(room_policy.read_text())
    doc.pop("sha256")
    doc["rbf"]["room"] = "yes"
    write_artifact(doc, tmp_path / "p.json")
    with pytest.raises(PolicyError, match="rbf.room must be true or false"):
        LearnedPolicy.load(tmp_path / "p.json")


def test_a_room_policy_compresses_to_a_header_that_says_so(tmp_path, room_cfg, room_policy):
    """The cluster policy of a room policy reads h against the room ("room" in its file,
    NAV_POLICY_F_ROOM in its header) and the C runtime binds it only with the rooms."""
    doc, _ = compress(
        room_cfg, load_scenario("outdoor"), room_policy, tmp_path / "c.json", tmp_path / "c.h",
        "x", 3, validation_episodes=2, runtime="c", max_clusters=2,
    )  # fmt: skip
    assert doc["room"] is True and "last_count" not in doc
    assert ".features = NAV_POLICY_F_ROOM," in (tmp_path / "c.h").read_text()
    from blurnav.runtime_py.c_core import CPolicyData
    from blurnav.runtime_py.policies.clusters import ClusterPolicy

    m = c_module(True)
    data = CPolicyData(m, ClusterPolicy.load(tmp_path / "c.json"))
    p = runtime_params(m, room_cfg, data)
    rt = m.ffi.new("nav_runtime_t *")
    wps = m.ffi.new("double[][2]", [[6.0, 0.0]])
    P0 = np.diag([1e-3, 1e-3, 1e-3]).ravel().tolist()
    assert m.lib.nav_runtime_init(rt, p, wps, m.ffi.NULL, 1, [0.0] * 3, P0) == m.lib.NAV_E_ARG
    for bad, status in ((0.0, m.lib.NAV_E_RANGE), (-1.0, m.lib.NAV_E_RANGE),
                        (math.nan, m.lib.NAV_E_NONFINITE)):  # fmt: skip
        rooms = m.ffi.new("double[]", [bad])
        assert m.lib.nav_runtime_init(rt, p, wps, rooms, 1, [0.0] * 3, P0) == status
    rooms = m.ffi.new("double[]", [3.0])
    assert m.lib.nav_runtime_init(rt, p, wps, rooms, 1, [0.0] * 3, P0) == m.lib.NAV_OK
    assert rt.h_shift[0] == math.log(3.0)
