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
