import json

import pytest
from building_check_fixture import check_of

import research.building_check
from blurnav.sim.scenario import load_scenario
from blurnav.trainer import train
from blurnav.trainer.config import load_config
from blurnav.trainer.episode_cache import EpisodeCache
from blurnav.trainer.evaluate import run_many, scored_times
from research.oracle import KINDS
from research.oracle_building import main, one_for_every_set, oracle_sets, specialists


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
    # tuned apart: each half's best is the fast one too (the other never drives fast)
    assert row["apart_ratio_one_rule"] == pytest.approx(row["ratio_one_rule"])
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
    assert not (tmp_path / "building.md").exists() and not (tmp_path / "cache").exists()


def test_the_one_oracle_for_every_set_is_the_least_mean_log_ratio_not_the_least_total_time():
    # b is best on the long set by 1 s but 50 % slower on the short one; a loses 1 s of 100
    times = {"long": {"a": 101.0, "b": 100.0}, "short": {"a": 2.0, "b": 3.0}}
    assert one_for_every_set(times) == "a"
    assert one_for_every_set({"long": times["long"]}) == "b"


def test_one_oracle_per_side_is_chosen_over_that_sides_sets_only():
    cfg = load_config("configs/building.toml")
    walled, open_ = load_scenario("hallway"), load_scenario("outdoor")
    check = check_of(cfg, walled, 5001, 2)
    rows = check["groups"][0]["verdicts"]["clusters:p.clusters.json"]["rows"]
    other = check_of(cfg, open_, 5001, 2)
    rows += other["groups"][0]["verdicts"]["clusters:p.clusters.json"]["rows"]
    check["groups"][0]["sets"] += other["groups"][0]["sets"]
    specs = ["oracle:0.06,0.1", "oracle:0.25,0.2"]  # on these episodes the first wins walled
    doc = oracle_sets(cfg, check, [(walled.name, walled), (open_.name, open_)], specs, 1)
    by_set = {r["set"]: r for r in doc["rows"]}
    assert set(doc["side_oracles"]) == {"walled", "open"}
    assert by_set[walled.name]["oracle"] != by_set[open_.name]["oracle"]  # the sides disagree
    assert doc["one_oracle"] in specs
    for side, name in (("walled", walled.name), ("open", open_.name)):
        assert doc["side_oracles"][side] == by_set[name]["oracle"]  # its one set's best
        assert by_set[name]["side_oracle_ratio_one_rule"] == pytest.approx(
            by_set[name]["ratio_one_rule"]
        )


def test_a_specialist_learns_on_its_set_alone_and_is_scored_on_the_checks_episodes(
    tmp_path, monkeypatch
):
    cfg = load_config("configs/building.toml")
    s = load_scenario("hallway_2m")
    check = check_of(cfg, s, 5001, 3)
    store = EpisodeCache(tmp_path / "runs", cfg, "c")
    doc = specialists(cfg, check, [(s.name, s)], 3, 1, store)
    policy = tmp_path / "runs" / "specialists" / "hallway_2m.json"
    learned = json.loads(policy.read_text())
    assert (learned["scenario"], learned["seeds"], learned["episodes"]) == ("hallway_2m", [1, 2], 3)
    (row,) = doc["rows"]
    t = scored_times(run_many(cfg, s, f"learned:{policy}", [5001, 5002, 5003], runtime="c"), s)
    best = check["groups"][0]["verdicts"]["clusters:p.clusters.json"]["rows"][0]["dual"]["time_s"]
    assert row["time_s"] == pytest.approx(t.mean())
    assert row["ratio_dual"] == pytest.approx(t.mean() / best)
    assert row["ratio_one_rule"] == pytest.approx(t.mean() / (1.2 * best))
    # the check ran one threshold, so the rule tuned apart is it: the better of the two
    assert row["best_of_ratio_one_rule"] == pytest.approx(min(t.mean(), best) / (1.2 * best))
    assert doc["ratio_one_rule"] == pytest.approx(row["ratio_one_rule"])

    # run again: the learning runs and the run of episodes are read, not redone
    def refuse(*a, **k):
        raise AssertionError("ran again")

    monkeypatch.setattr(train, "train", refuse)
    monkeypatch.setattr(research.building_check, "run_many", refuse)
    assert specialists(cfg, check, [(s.name, s)], 3, 1, store) == doc
    assert json.loads(policy.read_text()) == learned
