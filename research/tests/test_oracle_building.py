import json

import pytest
from building_check_fixture import check_of

from blurnav.sim.scenario import load_scenario
from blurnav.trainer.config import load_config
from blurnav.trainer.evaluate import run_many, scored_times
from research.oracle import KINDS
from research.oracle_building import main, oracle_sets


def test_the_fastest_oracle_of_the_grid_is_kept_and_paired_with_the_checks_rule():
    cfg = load_config("configs/building.toml")
    s = load_scenario("hallway_2m")
    check = check_of(cfg, s, 5001, 3)
    specs = ["oracle:0.1,0.2", "oracle:0,0.1"]  # the second never drives fast: slower
    doc = oracle_sets(cfg, check, [(s.name, s)], specs, 1)
    (row,) = doc["rows"]
    assert row["oracle"] == "oracle:0.1,0.2"
    fast = scored_times(run_many(cfg, s, specs[0], [5001, 5002, 5003], runtime="c", kinds=KINDS), s)
    assert row["time_s"] == pytest.approx(fast.mean())
    dual = check["groups"][0]["verdicts"]["clusters:p.clusters.json"]["rows"][0]["dual"]
    assert row["ratio_dual"] == pytest.approx(fast.mean() / dual["time_s"])
    assert row["ratio_one_rule"] == pytest.approx(fast.mean() / (1.2 * dual["time_s"]))
    assert doc["policy_ratio_one_rule"] == pytest.approx(1.05)


def test_a_set_the_check_did_not_run_is_refused_in_one_line(tmp_path, capsys):
    cfg = load_config("configs/building.toml")
    s = load_scenario("hallway_2m")
    p = tmp_path / "check.json"
    p.write_text(json.dumps(check_of(cfg, s, 5001, 2)))
    with pytest.raises(SystemExit) as e:
        main(["--check", str(p), "--scenario", "hallway_4m", "--family", "--out", str(tmp_path)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["oracle-building: set 'hallway_4m' is not in the check's sets ['hallway_2m']"]
    assert not (tmp_path / "building.md").exists()
