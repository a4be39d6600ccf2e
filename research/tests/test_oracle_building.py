import json

import pytest

from blurnav.sim.scenario import load_scenario
from blurnav.trainer.config import load_config
from blurnav.trainer.evaluate import run_many, scored_times
from research.oracle import KINDS
from research.oracle_building import main, oracle_sets


def _check(cfg, scenario, seed, n):
    """A check.json of one set, as `blurnav check` writes it: dual:-6 its best rule."""
    seeds = list(range(seed, seed + n))
    times = scored_times(run_many(cfg, scenario, "dual:-6", seeds, runtime="c"), scenario)
    row = {
        "set": scenario.name,
        "dual": {"spec": "dual:-6", "time_s": float(times.mean())},
        "dual_apart": {"time_s": float(times.mean()) * 1.1},
        "one_rule": {"time_s": float(times.mean()) * 1.2, "ratio": 1.05},
    }
    return {
        "clusters": "p.clusters.json",
        "seed": seed,
        "episodes": n,
        "groups": [
            {
                "verdicts": {"clusters:p.clusters.json": {"rows": [row], "one_rule": "dual:-6"}},
                "sets": [{"name": scenario.name, "times": {"dual:-6": times.tolist()}}],
            }
        ],
    }


def test_the_fastest_oracle_of_the_grid_is_kept_and_paired_with_the_checks_rule():
    cfg = load_config("configs/building.toml")
    s = load_scenario("hallway_2m")
    check = _check(cfg, s, 5001, 3)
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
    p.write_text(json.dumps(_check(cfg, s, 5001, 2)))
    with pytest.raises(SystemExit) as e:
        main(["--check", str(p), "--scenario", "hallway_4m", "--family", "--out", str(tmp_path)])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["oracle-building: set 'hallway_4m' is not in the check's sets ['hallway_2m']"]
    assert not (tmp_path / "building.md").exists()
