import pytest

from blurnav.sim.scenario import SCENARIO_DIR, ScenarioError, load_scenario


@pytest.mark.parametrize(
    "name,length",
    [("hallway", 8), ("hallway_6m", 6), ("hallway_2m", 2), ("multi", 17), ("outdoor", 30)],
)
def test_scenarios_load_with_their_path_lengths(name, length):
    s = load_scenario(name)
    assert s.path_length == pytest.approx(length)


def test_outdoor_has_no_walls_and_fails_when_leaving_the_map():
    s = load_scenario("outdoor")
    assert s.walls == () and s.leaving_map_fails
    assert s.distance_outside_map(0, 0) == 0.0
    assert s.distance_outside_map(0, 5) == pytest.approx(3.0)


def test_missing_scenario_names_the_known_ones():
    with pytest.raises(ScenarioError, match="not found.*hallway"):
        load_scenario("atlantis")


@pytest.mark.parametrize(
    "edit,msg",
    [
        (lambda t: t.replace("timeout_s = 150.0", "timeout_s = -1"), "timeout_s"),
        (lambda t: t.replace("waypoints = [[9.0, 0.0]]", "waypoints = []"), "waypoints"),
        (lambda t: t + "\nextra = 1\n", "unknown key"),
        (lambda t: t.replace("start = [1.0, 0.0, 0.0]", "start = [1.0, 0.0]"), "start"),
        (
            lambda t: t.replace("[[0.0, -1.0, 10.0, 1.0]]", "[[10.0, -1.0, 0.0, 1.0]]"),
            "xmax > xmin",
        ),
    ],
)
def test_malformed_scenario(tmp_path, edit, msg):
    p = tmp_path / "s.toml"
    p.write_text(edit((SCENARIO_DIR / "hallway.toml").read_text()))
    with pytest.raises(ScenarioError, match=msg):
        load_scenario(p)


def test_a_family_file_given_as_a_scenario_and_back_names_what_it_is():
    from blurnav.sim.generator import FAMILY_DIR, load_family

    with pytest.raises(ScenarioError, match="a family of worlds .*--family") as e:
        load_scenario(FAMILY_DIR / "building.toml")
    assert "\n" not in str(e.value)
    with pytest.raises(ScenarioError, match="a scenario .*--scenario"):
        load_family(SCENARIO_DIR / "hallway.toml")


HALLWAY = (SCENARIO_DIR / "hallway.toml").read_text()


def _edited(tmp_path, old: str, new: str):
    assert old in HALLWAY, old
    p = tmp_path / "bad.toml"
    p.write_text(HALLWAY.replace(old, new, 1))
    return p


@pytest.mark.parametrize(
    "old, new, msg",
    [  # each ran to its 150 s timeout with exit 0 before
        ("start = [1.0, 0.0, 0.0]", "start = [1.0, 3.0, 0.0]", "the start (1, 3) is outside"),
        ("waypoints = [[9.0, 0.0]]", "waypoints = [[9.0, -4.0]]", "waypoint 1 (9, -4) is outside"),
        ("walls = [", "walls = [\n  [[4.0, -1.0], [4.0, 1.0]],", "meets the wall [[4.0, -1.0]"),
        ("mapped = [[0.0, -1.0, 10.0, 1.0]]", "mapped = [[20.0, -1.0, 28.0, 1.0]]", "the start"),
        ("mapped = [[0.0, -1.0, 10.0, 1.0]]",
         "mapped = [[0.0, -1.0, 3.0, 1.0], [5.0, -1.0, 10.0, 1.0]]",
         "leaves the mapped area at (3.0"),
    ],
)  # fmt: skip
def test_a_world_the_robot_cannot_drive_is_refused_before_any_episode(tmp_path, old, new, msg):
    from blurnav.trainer import cli

    p = _edited(tmp_path, old, new)
    with pytest.raises(ScenarioError, match="bad.toml: ") as e:
        load_scenario(p)
    assert msg in str(e.value), str(e.value)
    assert cli.main(["eval", "--policy", "constant:0.5", "--scenario", str(p)]) == 2


def test_a_waypoint_on_a_wall_end_and_a_leg_along_a_wall_count_as_meeting_it(tmp_path):
    p = _edited(tmp_path, "waypoints = [[9.0, 0.0]]", "waypoints = [[9.0, 0.0], [9.0, 1.0]]")
    with pytest.raises(ScenarioError, match="meets the wall"):
        load_scenario(p)  # a wall along y = 1 is touched at (9, 1)


def test_every_shipped_and_generated_world_passes_the_geometric_check():
    from blurnav.sim.generator import load_family, world_for
    from blurnav.sim.scenario import check_geometry

    for f in sorted((SCENARIO_DIR.parent / "families").glob("*.toml")):
        family = load_family(f)
        for seed in range(1, 41):
            check_geometry(world_for((family,), seed), f"{f.name} seed {seed}")
