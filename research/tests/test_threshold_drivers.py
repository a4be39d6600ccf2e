import json

import numpy as np
import pytest

from blurnav.sim.generator import generate, load_family
from blurnav.trainer.config import load_config
from research.threshold_drivers import features_of, groups_of, main, split_gain


def test_a_threshold_per_group_tuned_apart_gains_only_where_groups_want_other_thresholds():
    # worlds alternate between two kinds; kind A is fastest with a, kind B with b
    kind = np.array([0, 0, 1, 1] * 5)
    t = {
        "a": np.where(kind == 0, 10.0, 14.0),
        "b": np.where(kind == 0, 14.0, 10.0),
        "c": np.full(20, 11.0),
    }
    by_kind = [kind == 0, kind == 1]
    assert split_gain(t, by_kind) == pytest.approx(10.0 / 11.0)  # each kind gets its own
    assert split_gain(t, [np.ones(20, bool)]) == pytest.approx(1.0)  # one group: one threshold
    # groups that do not tell the kinds apart buy nothing
    assert split_gain(t, [np.arange(20) < 10, np.arange(20) >= 10]) == pytest.approx(1.0)


def test_groups_cover_every_world_once():
    v = np.array([0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 0.7])
    masks = [m for _, m in groups_of(v, integer=False)]
    assert (np.sum(masks, axis=0) == 1).all()
    labels = [g for g, _ in groups_of(np.array([1.0, 3.0, 1.0]), integer=True)]
    assert labels == ["1", "3"]


def test_the_features_are_what_the_mission_knows(tmp_path):
    cfg = load_config("configs/building.toml")
    w = generate(load_family("building"), 3001)
    f = features_of(w, cfg.world.lost_margin)
    assert f["legs"] == len(w.waypoints) and f["landmarks per m²"] == w.landmark_density
    assert 0 < f["narrowest room [m]"] <= 1.5 and f["path [m]"] >= 2.0 * len(w.waypoints)


def test_the_probe_writes_its_table_and_rows(tmp_path):
    argv = ["--family", "grounds", "--episodes", "4", "--thresholds", "-7", "-5"]
    argv += ["--workers", "1", "--out", str(tmp_path / "out"), "--cache", str(tmp_path / "c")]
    assert main(argv) == 0
    doc = json.loads((tmp_path / "c" / "threshold_drivers.json").read_text())
    (fam,) = doc["families"]
    assert fam["family"] == "grounds" and fam["best"] in ("dual:-7", "dual:-5")
    for feature in ("legs", "narrowest room [m]", "path [m]", "landmarks per m²"):
        rows = [r for r in fam["rows"] if r["feature"] == feature]
        assert sum(r["worlds"] for r in rows) == 4
        assert all(r["time_s"] <= r["family_best_time_s"] + 1e-9 for r in rows)
    md = (tmp_path / "out" / "threshold_drivers.md").read_text()
    assert "| grounds | (all) |" in md and "{" not in md
    with pytest.raises(SystemExit):
        main(["--episodes", "3", "--out", str(tmp_path / "x")])


def test_a_family_it_cannot_read_is_refused_before_any_episode(tmp_path, capsys):
    argv = ["--family", "grounds", "nowhere", "--episodes", "4", "--out", str(tmp_path / "out")]
    with pytest.raises(SystemExit) as e:
        main([*argv, "--cache", str(tmp_path / "c")])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("threshold-drivers: ") and "nowhere" in err[0]
    assert not (tmp_path / "c").exists() and not (tmp_path / "out").exists()
