import json

import numpy as np
import pytest

import research.family as family

ARGV = ["--families", "office", "yard", "--policies", "2", "--worlds", "3", "--episodes", "3"]
ARGV += ["--train-episodes", "3", "--constants", "0.5", "1", "--thresholds", "-7", "-6"]
ARGV += ["--scenarios", "hallway", "hallway_2m", "--workers", "1"]


def test_family_compares_both_kinds_of_policy_on_every_world_and_reads_its_cache(tmp_path):
    out = tmp_path / "family"
    assert family.main([*ARGV, "--out", str(out), "--json"]) == 0
    doc = json.loads((out / "family.json").read_text())
    where = [tuple(r["where"]) for r in doc["rows"]]
    assert where == [
        ("family", "office"),
        ("family", "yard"),
        ("scenario", "hallway"),
        ("scenario", "hallway_2m"),
    ]
    for r in doc["rows"]:
        for kind in ("family", "hallway-only"):
            assert len(r[kind]["per_policy_s"]) == 2
        t = r["family_vs_hallway_only"]
        assert t["ratio"] == pytest.approx(
            r["family"]["time_mean_s"] / r["hallway-only"]["time_mean_s"]
        )
        assert r["best_dual"]["policy"] in ("dual:-7", "dual:-6")
        assert r["one_rule"]["policy"] == doc["rows"][0]["one_rule"]["policy"], "one for all"
        if r["one_rule"]["policy"] == r["best_dual"]["policy"]:
            assert r["one_rule"]["vs_best_dual"]["ratio"] == 1.0
    md = (out / "family.md").read_text()
    assert "| family office (3 worlds) |" in md and "Targets:" in md
    # the two kinds were learned apart: a family policy and a hallway one per seed
    runs = out / "cache" / "runs"
    assert len(list(runs.glob("policy-office+yard-*.json"))) == 2
    assert len(list(runs.glob("policy-hallway-*.json"))) == 2

    def refuse(*a, **k):
        raise AssertionError("trained or ran an episode again")

    orig = family.train, family.run_episode
    family.train = family.run_episode = refuse
    try:
        assert family.main([*ARGV, "--out", str(out), "--json"]) == 0
    finally:
        family.train, family.run_episode = orig
    assert json.loads((out / "family.json").read_text()) == doc


def test_first_world_evaluates_the_same_policies_on_later_worlds_and_seeds(tmp_path):
    out = tmp_path / "family"
    assert family.main([*ARGV, "--out", str(out)]) == 0
    seen = []
    orig = family.train, family.run_episode

    def refuse(*a, **k):
        raise AssertionError("learned again")

    def spy(cfg, scenario, policy, seed, **k):
        seen.append(seed)
        return orig[1](cfg, scenario, policy, seed, **k)

    family.train, family.run_episode = refuse, spy
    try:
        assert family.main([*ARGV, "--out", str(out), "--first-world", "5"]) == 0
    finally:
        family.train, family.run_episode = orig
    assert set(seen) == {5, 6, 7}, "worlds and scenario seeds 5..7 only, none of 1..3"
    md = (out / "family.md").read_text()
    assert "--first-world 5`" in md and "held-out worlds 5..7" in md and "seeds 5..7" in md


def test_family_set_changes_the_family_policies_only(tmp_path):
    out = tmp_path / "family"
    way = ['--family-set=learning.goal_distance="path"']
    assert family.main([*ARGV, "--out", str(out), *way]) == 0
    assert not (out / "family.json").exists(), "numbers only with --json"
    assert '--family-set learning.goal_distance="path"' in (out / "family.md").read_text()
    runs = out / "cache" / "runs"
    fam = [json.loads(p.read_text()) for p in runs.glob("policy-office+yard-*.json")]
    hall = [json.loads(p.read_text()) for p in runs.glob("policy-hallway-*.json")]
    assert len(fam) == len(hall) == 2
    assert all(d["rbf"]["goal_distance"] == "path" for d in fam)
    assert all("goal_distance" not in d["rbf"] for d in hall), "hallway-only: the config's"


def test_eval_families_are_evaluated_not_learned_over(tmp_path):
    out = tmp_path / "family"
    argv = [a if a != "yard" else "--eval-families=yard" for a in ARGV]
    assert family.main([*argv, "--out", str(out), "--json"]) == 0
    doc = json.loads((out / "family.json").read_text())
    assert [r["where"] for r in doc["rows"]][:2] == [["family", "office"], ["family", "yard"]]
    runs = out / "cache" / "runs"
    assert len(list(runs.glob("policy-office-*.json"))) == 2, "learned over office alone"
    assert not list(runs.glob("policy-*yard*.json"))
    assert "| family yard, not learned over (3 worlds) |" in (out / "family.md").read_text()


def test_family_refuses_bad_arguments_before_running(tmp_path, capsys):
    for extra, msg in (
        (["--policies", "1"], "at least 2"),
        (["--families", "nosuch"], "family file not found"),
        (["--scenarios", "multi"], "must include hallway"),
        (["--scenarios", "hallway", "nosuch"], "scenario file not found"),
        (["--family-set", "world.dt=0.2"], "changes the learner only"),
        (["--eval-families", "office"], "is learned over"),
        (["--eval-families", "nosuch"], "family file not found"),
        (["--family-set", "learning.episodes=9"], "--train-episodes"),
        (["--family-set", 'learning.goal_distance="crow"'], "goal_distance must be one of"),
    ):
        with pytest.raises(SystemExit) as e:
            family.main([*extra, "--out", str(tmp_path)])
        err = capsys.readouterr().err
        assert e.value.code == 2 and msg in err, err


def test_slowdown_entropy_is_where_the_last_slow_run_starts():
    from research.family import slowdown_entropy

    class Rule:
        actions = (0.1, 1.0)

        def __init__(self, slow):
            self.slow = slow

        def __call__(self, f):
            return 0.1 if self.slow(f.h) else 1.0

    h_range = (-13.5, -4.5)
    assert slowdown_entropy(Rule(lambda h: h > -5.95), 2.0, h_range) == -5.9
    assert slowdown_entropy(Rule(lambda h: h > -5.95 or h < -12), 2.0, h_range) == -5.9
    assert slowdown_entropy(Rule(lambda h: True), 2.0, h_range) == -13.5
    assert slowdown_entropy(Rule(lambda h: False), 2.0, h_range) is None
    assert slowdown_entropy(Rule(lambda h: -9 < h < -7), 2.0, h_range) is None, "fast at the top"


def test_one_rule_is_the_threshold_least_slower_than_each_sets_best_where_it_is_slowest():
    a, b = ("family", "office"), ("scenario", "hallway")

    def base(spec, where, t):
        return {"policy": spec, "where": list(where), "times_s": [t, t], "success": [True] * 2}

    times = {  # per set's best: office -6 (10 s), hallway -5 (20 s)
        "dual:-7": (10.5, 21.0),  # worst 1.05 on both
        "dual:-6": (10.0, 22.0),  # worst 1.10 (hallway), though the least total
        "dual:-5": (12.0, 20.0),  # worst 1.20 (office)
    }
    bases = [base(s, w, t) for s, ts in times.items() for w, t in zip((a, b), ts, strict=True)]
    bases.append(base("constant:1", a, 1.0))  # constants are not rules of the dual kind
    assert family.one_rule(bases, [a, b]) == "dual:-7"
    assert family.one_rule(bases, [a]) == "dual:-6", "one world set: its best"


def test_ensemble_makes_each_policy_the_mean_of_its_runs(tmp_path):
    """--ensemble 2 with 2 policies: runs of seeds 1..4 per kind, policy i the mean of runs
    2i-1 and 2i; what is evaluated (and tabled) is the mean, not a run."""
    out = tmp_path / "family"
    assert family.main([*ARGV, "--ensemble", "2", "--out", str(out), "--json"]) == 0
    runs = out / "cache" / "runs"
    for label in ("office+yard", "hallway"):
        single = {
            json.loads(p.read_text())["seed"]: p
            for p in runs.glob(f"policy-{label}-*.json")
            if "-mean2-" not in p.name
        }
        assert sorted(single) == [1, 2, 3, 4]
        means = sorted(runs.glob(f"policy-{label}-mean2-*.json"))
        assert [json.loads(p.read_text())["seeds"] for p in means] == [[1, 2], [3, 4]]
        w = [np.asarray(json.loads(single[s].read_text())["weights"]) for s in (3, 4)]
        np.testing.assert_allclose(json.loads(means[1].read_text())["weights"], (w[0] + w[1]) / 2)
    evaluated = {json.loads(p.read_text())["policy"] for p in runs.glob("eval-*.json")}
    learned = {s for s in evaluated if s.startswith("learned:")}
    assert len(learned) == 4 and all("-mean2-" in s for s in learned)
    md = (out / "family.md").read_text()
    assert "--ensemble 2" in md and "the mean of 2 learned policies' weights" in md
    doc = json.loads((out / "family.json").read_text())
    assert all(len(r["family"]["per_policy_s"]) == 2 for r in doc["rows"])
