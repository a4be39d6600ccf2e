"""Worlds drawn from a family (sim/generator.py): reproducible, loadable, reachable."""

import math

import pytest

from blurnav.runtime_py.policies import parse_policy
from blurnav.sim.generator import (
    END_MARGIN,
    FAMILY_DIR,
    MIN_GAP,
    generate,
    load_family,
    scenario_toml,
)
from blurnav.sim.scenario import ScenarioError, load_scenario
from blurnav.trainer.loop import run_episode

FAMILIES = sorted(p.stem for p in FAMILY_DIR.glob("*.toml") if 'kind = "map"' not in p.read_text())
"""The generated families (a map family's worlds: tests/test_occupancy.py)."""


def _seg_dist(p, a, b) -> float:
    (px, py), (ax, ay), (bx, by) = p, a, b
    dx, dy = bx - ax, by - ay
    t = max(0.0, min(1.0, ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)))
    return math.hypot(px - ax - t * dx, py - ay - t * dy)


def test_the_same_seed_gives_the_same_world_and_others_differ():
    f = load_family("office")
    assert scenario_toml(generate(f, 5)) == scenario_toml(generate(f, 5))
    assert len({scenario_toml(generate(f, s)) for s in range(1, 21)}) == 20


@pytest.mark.parametrize("family", FAMILIES)
def test_every_world_loads_back_and_keeps_its_room(family, tmp_path):
    f = load_family(family)
    for s in range(1, 41):
        w = generate(f, s)
        path = tmp_path / f"{w.name}.toml"
        path.write_text(scenario_toml(w))
        assert load_scenario(path) == w
        assert f.legs[0] <= len(w.waypoints) <= f.legs[1]
        assert f.landmark_density[0] <= w.landmark_density <= f.landmark_density[1]
        pts = [w.start[:2], *w.waypoints]
        width = min(min(r[2] - r[0], r[3] - r[1]) for r in w.mapped)
        assert f.width[0] - 1e-9 <= width <= f.width[1] + 1e-9  # the bands' corners in float
        # every point of the path is in a band; no wall nearer than half the width (the wall
        # behind the start and beyond the goal: END_MARGIN)
        room = min(width / 2, END_MARGIN)
        for a, b in zip(pts, pts[1:], strict=False):
            for t in (0.0, 0.25, 0.5, 0.75, 1.0):
                p = (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]))
                assert w.distance_outside_map(*p) == 0.0
                for wa, wb in w.walls:
                    assert _seg_dist(p, wa, wb) >= room - 1e-6
        # bands that are not neighbours along the path keep their gap: corridors never merge
        for i, r in enumerate(w.mapped):
            for q in w.mapped[i + 2 :]:
                dx = max(q[0] - r[2], r[0] - q[2], 0.0)
                dy = max(q[1] - r[3], r[1] - q[3], 0.0)
                assert math.hypot(dx, dy) >= MIN_GAP - 1e-9
        assert bool(w.walls) == (f.kind == "corridor")
        assert w.leaving_map_fails == (f.kind == "open")
        assert w.timeout_s >= 1.5 * w.path_length / 0.1


@pytest.mark.parametrize("family", FAMILIES)
def test_every_world_is_reachable(family, cfg):
    # a cautious dual-mode rule (-10 nats) reaches the goal of the first 8 worlds of each family
    f = load_family(family)
    for s in range(1, 9):
        w = generate(f, s)
        r = run_episode(cfg, w, parse_policy("dual:-10", cfg.policy), 1, runtime="c")
        assert r.success, (w.name, r.outcome)


def test_a_world_of_its_own_density_draws_that_many_landmarks(cfg):
    from blurnav.trainer.loop import make_world

    w = generate(load_family("office"), 2)
    area = sum((r[2] - r[0]) * (r[3] - r[1]) for r in w.mapped)  # overlaps counted twice
    n = len(make_world(cfg, w, 1).landmarks)
    assert n < w.landmark_density * area * 1.1
    assert n > 0.6 * w.landmark_density * area


@pytest.mark.parametrize(
    "edit, msg",
    [
        ("legs = [3, 1]", "legs must be [min, max]"),
        ("legs = [1.5, 2]", "integers"),
        ('kind = "maze"', "kind must be one of"),
        ("width = [0.5, 1.0]", "width must be"),
        ("landmark_density = [10, nan]", "landmark_density must be"),
        ("", "missing key(s) ['width']"),
    ],
)
def test_a_malformed_family_is_one_clear_error(tmp_path, edit, msg):
    text = (FAMILY_DIR / "office.toml").read_text()
    key = edit.split(" = ")[0] if edit else "width"
    lines = [ln for ln in text.splitlines() if not ln.startswith(f"{key} =")]
    path = tmp_path / "bad.toml"
    path.write_text("\n".join(lines + ([edit] if edit else [])) + "\n")
    with pytest.raises(ScenarioError, match=None) as e:
        load_family(path)
    assert msg in str(e.value) and "\n" not in str(e.value)


def test_a_scenario_density_out_of_range_is_refused(tmp_path):
    src = (FAMILY_DIR.parent / "scenarios" / "hallway.toml").read_text()
    for bad in ("0", "-3", "1e9", "true"):
        path = tmp_path / "h.toml"
        path.write_text(src + f"landmark_density = {bad}\n")
        with pytest.raises(ScenarioError, match="landmark_density must be"):
            load_scenario(path)


def test_training_over_a_family_meets_a_world_per_episode_and_is_reproducible(
    tmp_path, monkeypatch
):
    from blurnav.trainer import env as env_mod
    from blurnav.trainer.config import load_config
    from blurnav.trainer.train import episode_seed, train

    cfg = load_config(overrides=["learning.average_last=0"])
    family = load_family("office")
    seen = []
    reset = env_mod.BlurNavEnv.reset

    def spy(self, *, seed=None, options=None):
        seen.append(options["scenario"])
        return reset(self, seed=seed, options=options)

    monkeypatch.setattr(env_mod.BlurNavEnv, "reset", spy)
    a = train(cfg, family, 3, 4, tmp_path / "a.json", runtime="c")
    assert seen == [generate(family, episode_seed(4, k)) for k in range(3)]
    assert len({s.name for s in seen}) == 3
    assert a["scenario"].startswith("family:office:")
    monkeypatch.setattr(env_mod.BlurNavEnv, "reset", reset)
    train(cfg, family, 3, 4, tmp_path / "b.json", runtime="c")
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()


def test_blurnav_train_takes_a_family_and_refuses_an_unknown_one(tmp_path, capsys):
    from blurnav.trainer.cli import main

    out = tmp_path / "p.json"
    assert main(["train", "--family", "yard", "--episodes", "2", "--out", str(out)]) == 0
    assert out.is_file()
    assert main(["train", "--family", "nosuch", "--episodes", "2", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "family file not found" in err and "office" in err
