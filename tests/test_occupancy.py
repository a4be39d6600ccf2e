"""Worlds from occupancy maps (sim.occupancy, `blurnav world`): maps the tests draw with Pillow,
read as map_server reads them, and the shipped scenarios drawn as maps and read back."""

import math

import numpy as np
import pytest
import yaml
from PIL import Image

from blurnav.runtime_py.policies import parse_policy
from blurnav.sim.occupancy import load_map, rasterize, read_path, scenario_from_map
from blurnav.sim.scenario import SCENARIO_DIR, load_scenario
from blurnav.trainer.cli import main
from blurnav.trainer.loop import run_episode

RES = 0.05
FREE, OCCUPIED, UNKNOWN = 254, 0, 205


def write_map(folder, pixels: np.ndarray, name="floor", **fields) -> str:
    """pixels: rows top to bottom, as an image is stored; the YAML beside it."""
    Image.fromarray(pixels.astype(np.uint8)).save(folder / f"{name}.pgm")
    doc = {
        "image": f"{name}.pgm",
        "resolution": RES,
        "origin": [-1.0, -2.0, 0.0],
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        "negate": 0,
    } | fields
    (folder / f"{name}.yaml").write_text(yaml.safe_dump(doc))
    return str(folder / f"{name}.yaml")


def l_corridor() -> np.ndarray:
    """A 2 m wide corridor 8 m along x, then 6 m up: walls of occupied cells, unknown outside."""
    img = np.full((200, 260), UNKNOWN)  # 10 m x 13 m, rows top to bottom
    rows = lambda y0, y1: slice(200 - round(y1 / RES), 200 - round(y0 / RES))  # noqa: E731
    cols = lambda x0, x1: slice(round(x0 / RES), round(x1 / RES))  # noqa: E731
    img[rows(0.5, 3.1), cols(0.5, 10.1)] = OCCUPIED
    img[rows(0.5, 9.6), cols(7.5, 10.1)] = OCCUPIED
    img[rows(0.6, 3.0), cols(0.6, 10.0)] = FREE  # along x: y 0.6..3.0 (map frame y -1.4..1.0)
    img[rows(0.6, 9.5), cols(7.6, 10.0)] = FREE  # up: x 7.6..10.0
    return img


def test_a_drawn_l_corridor_becomes_a_world_the_robot_drives(tmp_path, cfg):
    """Origin (-1, -2): the corridor's floor is x -0.4..9.0, y -1.4..1.0 and x 6.6..9.0 up to
    y 7.5. A path planned from (0, -0.2) to (7.8, 6.5) keeps the clearance on every leg, turns
    once or twice, and a robot at 0.3 m/s reaches its end."""
    m = load_map(write_map(tmp_path, l_corridor()))
    assert m.free.shape == (200, 260) and m.origin == (-1.0, -2.0)
    assert m.free[m.cell(0.0, -0.2)] and not m.free[m.cell(0.0, 1.2)]
    assert not m.free[m.cell(0.0, 3.0)], "unknown is not free"
    s = scenario_from_map(m, start=(0.0, -0.2), goal=(7.8, 6.5), clearance=0.4, density=40.0)
    assert s.start[:2] == (0.0, -0.2) and s.waypoints[-1] == (7.8, 6.5)
    assert 2 <= len(s.waypoints) <= 3
    pts = [s.start[:2], *s.waypoints]
    for a, b in zip(pts, pts[1:], strict=False):
        for t in np.linspace(0, 1, 50):
            x, y = a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t
            near = min(_to_segment((x, y), w) for w in s.walls)
            assert near >= 0.4 - 1e-3, f"({x:.2f}, {y:.2f}) is {near:.2f} m from a wall"
    assert sum(r[2] - r[0] for r in s.mapped) > 0 and s.landmark_density == 40.0
    area = sum((r[2] - r[0]) * (r[3] - r[1]) for r in s.mapped)
    assert area == pytest.approx(m.free.sum() * RES * RES)
    r = run_episode(cfg, s, parse_policy("constant:0.3", cfg.policy), 1)
    assert r.success, r.outcome


def test_negate_and_the_thresholds_are_read_as_map_server_reads_them(tmp_path):
    """p = (255 - x) / 255, or x / 255 with negate; free below free_thresh: with 0.196, x = 206
    (p 0.1922) is free and x = 205 (p 0.19608) is not; the colour channels are averaged."""
    img = np.full((40, 40), 205)
    img[10:30, 10:30] = 206
    m = load_map(write_map(tmp_path, img))
    assert m.free.sum() == 400 and not m.free[0, 0]
    neg = load_map(write_map(tmp_path, 255 - img, "neg", negate=1))
    np.testing.assert_array_equal(neg.free, m.free)
    rgb = np.zeros((40, 40, 3), dtype=np.uint8)
    rgb[10:30, 10:30] = (255, 255, 108)  # mean 206: free; luma would say 240
    rgb[0:5, 0:5] = (255, 255, 105)  # mean 205: not free
    Image.fromarray(rgb).save(tmp_path / "c.png")
    doc = yaml.safe_load((tmp_path / "floor.yaml").read_text()) | {"image": "c.png"}
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(doc))
    c = load_map(tmp_path / "c.yaml")
    assert c.free.sum() == 400 and not c.free[-1, 0]
    assert c.free[::-1][10, 10] and not c.free[::-1][9, 10], "row 0 of the image is the top"


def _to_segment(p, w) -> float:
    (ax, ay), (bx, by) = w
    dx, dy = bx - ax, by - ay
    t = max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / max(dx * dx + dy * dy, 1e-12)))
    return math.hypot(p[0] - ax - t * dx, p[1] - ay - t * dy)


@pytest.mark.parametrize("name", sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")))
def test_a_shipped_scenario_drawn_as_a_map_reads_back_as_the_same_world_within_a_cell(
    tmp_path, name
):
    """Drawn at 5 cm and read back: every floor point more than a cell from the original's
    walls and edges is floor again, every floor point of the copy is within a cell of the
    original's floor, every wall of the copy lies within a cell of a wall or edge of the
    original, and the original's path drives on the copy (check_geometry)."""
    s = load_scenario(name)
    img, doc = rasterize(s, RES)
    Image.fromarray(img).save(tmp_path / "m.pgm")
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(doc | {"image": "m.pgm"}))
    m = load_map(tmp_path / "m.yaml")
    copy = scenario_from_map(m, path=[s.start[:2], *s.waypoints])
    cell = RES * math.sqrt(2.0)
    rng = np.random.default_rng(0)
    lo = np.min([r[:2] for r in s.mapped], axis=0) - 0.3
    hi = np.max([r[2:] for r in s.mapped], axis=0) + 0.3
    for x, y in rng.uniform(lo, hi, size=(1500, 2)):
        on = s.distance_outside_map(x, y) == 0.0
        edge = _near_edge(s, x, y, cell)
        if on and not edge:
            assert copy.distance_outside_map(x, y) == 0.0, (x, y)
        if copy.distance_outside_map(x, y) == 0.0:
            assert s.distance_outside_map(x, y) <= cell, (x, y)
    for w in copy.walls:
        for t in np.linspace(0, 1, 7):
            q = (w[0][0] + (w[1][0] - w[0][0]) * t, w[0][1] + (w[1][1] - w[0][1]) * t)
            assert _near_edge(s, *q, 1.5 * cell), f"{name}: the copy's wall {w} at {q}"


def _near_edge(s, x, y, r) -> bool:
    """(x, y) within r of one of s's walls or of the edge of its floor."""
    if s.walls and min(_to_segment((x, y), w) for w in s.walls) <= r:
        return True
    inside = s.distance_outside_map(x, y) == 0.0
    for a in np.linspace(0, 2 * math.pi, 16, endpoint=False):
        px, py = x + r * math.cos(a), y + r * math.sin(a)
        if (s.distance_outside_map(px, py) == 0.0) != inside:
            return True
    return False


def test_blurnav_world_writes_a_scenario_every_command_reads(tmp_path, capsys):
    yml = write_map(tmp_path, l_corridor())
    out = tmp_path / "l.toml"
    argv = ["world", "--map", yml, "--start", "0", "-0.2", "--goal", "7.8", "6.5", "--out"]
    assert main([*argv, str(out), "--density", "25", "--name", "my_floor"]) == 0
    s = load_scenario(out)
    assert s.name == "my_floor" and s.landmark_density == 25.0
    assert "blurnav check --scenario" in capsys.readouterr().out
    nav_path = {
        "poses": [
            {"pose": {"position": {"x": x, "y": y, "z": 0.0}}}
            for x, y in [(0.0, -0.2), (7.8, -0.2), (7.8, 6.5)]
        ]
    }
    (tmp_path / "path.yaml").write_text(yaml.safe_dump(nav_path))
    (tmp_path / "path.csv").write_text("x,y\n0,-0.2\n7.8,-0.2\n7.8,6.5\n")
    assert read_path(tmp_path / "path.yaml") == read_path(tmp_path / "path.csv")
    assert (
        main(
            [
                "world",
                "--map",
                yml,
                "--path",
                str(tmp_path / "path.csv"),
                "--out",
                str(tmp_path / "p.toml"),
            ]
        )
        == 0
    )
    again = load_scenario(tmp_path / "p.toml")
    assert again.waypoints == ((7.8, -0.2), (7.8, 6.5))
    assert again.name == "p"  # no --name: the file's, so two worlds of one map differ in reports


@pytest.mark.parametrize(
    "fields, args, message",
    [
        ({"origin": [0.0, 0.0, 0.5]}, [], "only unrotated maps"),
        ({"mode": "raw"}, [], "mode 'raw'"),
        ({"free_thresh": 0.7}, [], "must be below occupied_thresh"),
        ({"resolution": 0}, [], "resolution must be a number"),
        ({"image": "missing.pgm"}, [], "missing.pgm"),
        ({"image": "floor.yaml"}, [], "not an image"),
        ({}, ["--start", "0", "0.9", "--goal", "7.8", "6.5"], "from the nearest wall"),
        ({}, ["--start", "0", "3", "--goal", "7.8", "6.5"], "is not on a free cell"),
        ({}, ["--start", "0", "-0.2", "--goal", "7.8", "6.5", "--clearance", "1.3"], "needs 1.3"),
        ({}, ["--path", "{bad}"], "meets the wall"),
    ],
)
def test_a_map_or_path_it_cannot_use_is_one_line(tmp_path, capsys, fields, args, message):
    yml = write_map(tmp_path, l_corridor(), **fields)
    (tmp_path / "bad.csv").write_text("0,-0.2\n7.8,6.5\n")  # cuts the corner through the wall
    args = [a.replace("{bad}", str(tmp_path / "bad.csv")) for a in args]
    args = args or ["--start", "0", "-0.2", "--goal", "7.8", "6.5"]
    assert main(["world", "--map", yml, *args, "--out", str(tmp_path / "o.toml")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "o.toml").exists()


FAMILY = """name = "l_floor"
kind = "map"
map = "floor.yaml"
clearance = 0.4
distance = [3.0, 12.0]
landmark_density = [20.0, 50.0]
"""


def test_a_map_family_draws_a_start_and_goal_per_world_the_same_for_the_same_seed(tmp_path):
    from blurnav.sim.generator import MapFamily, load_family, world_for

    write_map(tmp_path, l_corridor())
    (tmp_path / "fam.toml").write_text(FAMILY)
    f = load_family(tmp_path / "fam.toml")
    assert isinstance(f, MapFamily) and f.map == str((tmp_path / "floor.yaml").resolve())
    worlds = [world_for(f, s) for s in range(1, 9)]
    assert len({w.start[:2] for w in worlds}) == 8, "a start per world"
    for w in worlds:
        assert 3.0 <= math.dist(w.start[:2], w.waypoints[-1]) <= 12.0
        assert 20.0 <= w.landmark_density <= 50.0
    assert world_for(f, 5) == worlds[4]
    assert any(len(w.waypoints) > 1 for w in worlds), "some worlds turn the corner"


def test_blurnav_train_learns_on_a_map_family_and_refuses_the_map_once_edited(tmp_path, capsys):
    write_map(tmp_path, l_corridor())
    (tmp_path / "fam.toml").write_text(FAMILY)
    p = tmp_path / "p.json"
    argv = ["train", "--family", str(tmp_path / "fam.toml"), "--episodes", "3", "--runtime", "c"]
    assert main([*argv, "--out", str(p)]) == 0
    doc = __import__("json").loads(p.read_text())
    assert doc["families"][0]["kind"] == "map" and len(doc["families"][0]["map_sha256"]) == 64
    fam = ["--family", str(tmp_path / "fam.toml")]
    ev = ["eval", "--policy", f"learned:{p}", *fam, "--episodes", "2", "--runtime", "c"]
    assert main(ev) == 0
    assert "family:l_floor" in capsys.readouterr().out
    img = l_corridor()
    img[100, 100] = OCCUPIED  # one cell
    Image.fromarray(img.astype(np.uint8)).save(tmp_path / "floor.pgm")
    # compress samples the worlds the policy file names: the map it learned on, now another
    cp = ["compress", "--policy", str(p), "--episodes", "2", "--out", str(tmp_path / "c.json")]
    assert main(cp) == 2
    err = capsys.readouterr().err
    assert "changed since" in err and err.count("\n") == 1, err


@pytest.mark.parametrize(
    "edit, message",
    [
        (("clearance = 0.4", "clearance = 9.0"), "clearance must be"),
        (("distance = [3.0, 12.0]\n", ""), "missing key(s) ['distance']"),
        (('map = "floor.yaml"', 'map = "none.yaml"'), "none.yaml"),
        (("distance = [3.0, 12.0]", "distance = [40.0, 50.0]"), "no start and goal"),
    ],
)
def test_a_map_family_it_cannot_draw_from_is_one_line(tmp_path, capsys, edit, message):
    write_map(tmp_path, l_corridor())
    (tmp_path / "fam.toml").write_text(FAMILY.replace(*edit))
    argv = ["eval", "--family", str(tmp_path / "fam.toml"), "--policy", "constant:0.3"]
    assert main([*argv, "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
