import json
import math

import pytest
from building_check_fixture import check_of

from blurnav.runtime_py.features import Features
from blurnav.runtime_py.policies import PolicyError, parse_policy
from blurnav.sim.generator import load_family
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.config import load_config
from blurnav.trainer.evaluate import run_many, scored_times
from research.leg_rule import KINDS, choose, main, side_of


def test_the_leg_rule_reads_the_threshold_of_the_leg_it_is_on():
    p = load_config("configs/building.toml").policy
    rule = parse_policy("dual2:-7,-5", p, KINDS)
    slow, fast = p.dual_low, p.dual_high
    assert rule(Features(3.0, 0.0, -6.0, last=False)) == slow  # -6 > -7: to a corner, slow
    assert rule(Features(3.0, 0.0, -6.0, last=True)) == fast  # -6 <= -5: to the goal, fast
    assert rule(Features(3.0, 0.0, -7.5, last=False)) == fast
    assert rule(Features(3.0, 0.0, -4.0, last=True)) == slow
    for bad in ("dual2:-7", "dual2:-7,x", "dual2:nan,-5"):
        with pytest.raises(PolicyError, match="two finite thresholds"):
            parse_policy(bad, p, KINDS)


def test_the_three_speed_rule_drives_the_middle_speed_between_its_thresholds():
    p = load_config("configs/building.toml").policy
    rule = parse_policy("tri:-7,-5,0.3", p, KINDS)
    assert rule(Features(3.0, 0.0, -7.0)) == p.dual_high  # h <= TF: fast, as dual's <=
    assert rule(Features(3.0, 0.0, -6.0)) == 0.3
    assert rule(Features(3.0, 0.0, -5.0)) == 0.3  # h <= TS: not yet the localizing speed
    assert rule(Features(3.0, 0.0, -4.9)) == p.dual_low
    for bad in ("tri:-7,-5", "tri:-5,-7,0.3", "tri:-7,-5,0", "tri:-7,x,0.3", "tri:nan,-5,0.3"):
        with pytest.raises(PolicyError, match="TF <= TS"):
            parse_policy(bad, p, KINDS)


def test_the_pair_of_least_mean_log_ratio_to_each_sets_best_is_chosen():
    # a wants a, b wants b; the compromise c is 10 % off each, a and b 30 % off the other set
    times = {"A": {"a": 10.0, "b": 13.0, "c": 11.0}, "B": {"a": 13.0, "b": 10.0, "c": 11.0}}
    assert choose(times, ["a", "b", "c"]) == "c"
    assert choose(times, ["a", "b"]) in ("a", "b")
    assert choose({"A": {"a": 2.0, "b": 1.0}}, ["a", "b"]) == "b"


def test_a_set_is_open_where_leaving_the_mapped_area_fails():
    assert side_of(load_scenario("outdoor")) == "open"
    assert side_of(load_scenario("hallway")) == side_of(load_scenario("multi")) == "walled"
    assert side_of((load_family("grounds"),)) == "open"
    assert side_of((load_family("building"),)) == "walled"
    assert side_of((load_family("building"), load_family("grounds"))) == "walled"


def test_the_rule_is_chosen_on_selection_seeds_and_reported_on_the_checks(tmp_path):
    cfg = load_config("configs/building.toml")
    s = load_scenario("hallway_2m")
    p = tmp_path / "check.json"
    p.write_text(json.dumps(check_of(cfg, s, 5001, 3, "dual:-7")))
    argv = ["--check", str(p), "--scenario", "hallway_2m", "--family", "--select-episodes", "2"]
    argv += ["--thresholds", "-7", "-5", "--workers", "1", "--out", str(tmp_path / "out")]
    argv += ["--cache", str(tmp_path / "cache")]
    assert main(argv) == 0
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["leg_rule.md"]
    doc = json.loads((tmp_path / "cache" / "leg_rule.json").read_text())
    assert doc["grid"] == 4 and doc["seed"] == 5001 and doc["select_seed"] == 3001
    assert doc["select_ratio"] <= 1.0  # the pair is chosen over a grid that holds the single
    (row,) = doc["rows"]
    pair = doc["pair"]
    report = scored_times(run_many(cfg, s, pair, [5001, 5002, 5003], runtime="c", kinds=KINDS), s)
    assert row["time_s"] == pytest.approx(report.mean())
    assert row["ratio_apart"] == pytest.approx(report.mean() / (1.1 * row_dual(p)))
    assert math.isfinite(doc["ratio_one_rule"]) and doc["policy_ratio_one_rule"] == pytest.approx(
        1.05
    )
    # one side: its pair is chosen over the same sets and grid as the one pair
    assert doc["side_pairs"] == {"walled": pair} and row["side"] == "walled"
    assert row["side_time_s"] == pytest.approx(report.mean())
    assert doc["side_ratio_one_rule"] == pytest.approx(doc["ratio_one_rule"])
    md = (tmp_path / "out" / "leg_rule.md").read_text()
    assert md.count("| hallway_2m | walled |") == 1
    assert "{" not in md
    # three speeds: one of the 2 rules (TF -7 < TS -5, MID 0.3 or 0.5) chosen the same way
    assert doc["tri_grid"] == 2 and doc["tri"] in ("tri:-7,-5,0.3", "tri:-7,-5,0.5")
    t3 = scored_times(run_many(cfg, s, doc["tri"], [5001, 5002, 5003], runtime="c", kinds=KINDS), s)
    assert row["tri_time_s"] == pytest.approx(t3.mean())
    assert md.count("| hallway_2m |") == 3


def row_dual(path) -> float:
    doc = json.loads(path.read_text())
    return doc["groups"][0]["verdicts"]["clusters:p.clusters.json"]["rows"][0]["dual"]["time_s"]


def test_selection_seeds_that_overlap_the_checks_are_refused(tmp_path, capsys):
    cfg = load_config("configs/building.toml")
    s = load_scenario("hallway_2m")
    p = tmp_path / "check.json"
    p.write_text(json.dumps(check_of(cfg, s, 5001, 2, "dual:-7")))
    with pytest.raises(SystemExit) as e:
        main(
            [
                "--check",
                str(p),
                "--scenario",
                "hallway_2m",
                "--family",
                "--select-seed",
                "5000",
                "--select-episodes",
                "3",
                "--out",
                str(tmp_path),
            ]
        )
    assert e.value.code == 2
    assert "overlap" in capsys.readouterr().err and not (tmp_path / "leg_rule.md").exists()


def test_a_middle_speed_that_is_not_a_speed_is_refused_before_any_episode(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(
            ["--check", str(tmp_path / "absent.json"), "--mids", "0.3", "0", "--out", str(tmp_path)]
        )
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["leg-rule: --mids must be speeds > 0 m/s, got [0.3, 0.0]"]
    assert not (tmp_path / "leg_rule.md").exists()


def test_an_interrupted_probe_resumes_from_its_kept_runs_to_the_same_tables(
    tmp_path, monkeypatch, capsys
):
    import research.building_check as bc

    cfg = load_config("configs/building.toml")
    s = load_scenario("hallway_2m")
    p = tmp_path / "check.json"
    p.write_text(json.dumps(check_of(cfg, s, 5001, 3, "dual:-7")))
    real, calls = bc.run_many, []

    def counted(*a, **kw):
        calls.append(a[2])
        if len(calls) == stop_at:
            raise KeyboardInterrupt  # Ctrl-C inside the run of episodes
        return real(*a, **kw)

    monkeypatch.setattr(bc, "run_many", counted)

    def probe(name):
        argv = ["--check", str(p), "--scenario", "hallway_2m", "--family", "--select-episodes"]
        argv += ["2", "--thresholds", "-7", "-5", "--mids", "0.3", "--workers", "1"]
        argv += ["--out", str(tmp_path / name), "--cache", str(tmp_path / "cache" / name)]
        calls.clear()
        return main(argv)

    stop_at = None
    assert probe("ref") == 0
    ran, ref = len(calls), (tmp_path / "ref" / "leg_rule.md").read_text()
    stop_at = 5
    with pytest.raises(SystemExit) as e:
        probe("cut")
    assert e.value.code == 130
    kept = tmp_path / "cache" / "cut" / "runs"
    assert f"resumes from the runs kept in {kept}" in capsys.readouterr().err
    assert len(list(kept.iterdir())) == 4  # the runs finished before the interrupt
    stop_at = None
    assert probe("cut") == 0
    assert len(calls) == ran - 4  # the kept runs are read, not run again
    assert (tmp_path / "cut" / "leg_rule.md").read_text() == ref
    # the probe's own rules are named by research/'s code: other code runs them again
    monkeypatch.setattr(bc, "research_digest", lambda: "another")
    assert probe("cut") == 0
    assert calls and all(spec.startswith(("dual2:", "tri:")) for spec in calls)
    assert (tmp_path / "cut" / "leg_rule.md").read_text() == ref
