import json

import pytest

import research.robot_ranges as rr

ARGV = ["--policies", "2", "--episodes", "3", "--worlds", "3", "--family", "building"]
ARGV += ["--workers", "1"]


def test_the_arms_learn_apart_and_meet_the_same_robots(tmp_path):
    out = tmp_path / "rr"
    assert rr.main([*ARGV, "--out", str(out)]) == 0
    doc = json.loads((out / "robot_ranges.json").read_text())
    assert set(doc["rows"]) == {"drawn", "point"}
    for row in doc["rows"].values():
        assert len(row["per_policy_s"]["point"]) == 2 and len(row["per_policy_s"]["ranges"]) == 2
    # the two arms are two runs: the ranges reach the learning episodes' worlds
    cache = sorted(p.name for p in (out / "cache").glob("policy-*.json"))
    assert len(cache) == 4 and sum(n.startswith("policy-ranges-") for n in cache) == 2
    point = json.loads(next((out / "cache").glob("policy-point-1-*.json")).read_text())
    ranged = json.loads(next((out / "cache").glob("policy-ranges-1-*.json")).read_text())
    assert "ranges" not in point["config"] and "blur_speed_scale" in ranged["config"]["ranges"]
    assert point["curve"]["time_s"] != ranged["curve"]["time_s"]
    # the rule meets other robots when they are drawn: the two conditions are two runs
    assert doc["rows"]["drawn"]["rule_s"] != doc["rows"]["point"]["rule_s"]

    def refuse(*a, **k):
        raise AssertionError("trained or ran an episode again")

    orig = rr.train, rr.run_episode
    rr.train = rr.run_episode = refuse
    try:
        assert rr.main([*ARGV, "--out", str(out)]) == 0
    finally:
        rr.train, rr.run_episode = orig


def test_a_robot_file_without_ranges_is_refused(tmp_path, capsys):
    with pytest.raises(SystemExit):
        rr.main([*ARGV, "--robot", "pioneer", "--out", str(tmp_path / "x")])
    assert "has no [ranges]" in capsys.readouterr().err
