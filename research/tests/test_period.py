import json

import pytest

import research.period as period

ARGV = ["--periods", "0.5", "0.1", "--seeds", "2", "--episodes", "3", "--train-episodes", "3"]
ARGV += ["--json"]
ARGV += ["--thresholds", "-7", "-6", "--workers", "1"]


def test_period_learns_each_row_against_the_dual_mode_at_its_period(tmp_path):
    out = tmp_path / "period"
    assert period.main([*ARGV, "--out", str(out)]) == 0
    doc = json.loads((out / "period.json").read_text())
    rows = {(r["decision_period_s"], r["discount_period_s"]): r for r in doc["rows"]}
    assert set(rows) == {(0.5, 0.5), (0.1, 0.5), (0.1, 0.0)}
    # per second: the shipped gamma at 0.5 s, its fifth root at 0.1 s; per decision: unchanged
    assert rows[0.5, 0.5]["gamma_per_decision"] == 0.95
    assert rows[0.1, 0.5]["gamma_per_decision"] == pytest.approx(0.95**0.2)
    assert rows[0.1, 0.0]["gamma_per_decision"] == 0.95
    for r in rows.values():
        assert len(r["per_policy_s"]) == 2 and r["best_dual"]["policy"] in ("dual:-7", "dual:-6")
        assert r["vs_dual"]["ratio"] == pytest.approx(
            r["time_mean_s"] / r["best_dual"]["time_mean_s"]
        )
    assert rows[0.5, 0.5]["vs_first"]["ratio"] == 1.0
    # the dual-mode rule at 0.1 s decides every tick: other times than at 0.5 s
    assert rows[0.1, 0.5]["best_dual"]["time_mean_s"] != rows[0.5, 0.5]["best_dual"]["time_mean_s"]

    def refuse(*a, **k):
        raise AssertionError("trained or ran an episode again")

    orig = period.train, period.run_episode
    period.train = period.run_episode = refuse
    try:
        assert period.main([*ARGV, "--out", str(out)]) == 0
    finally:
        period.train, period.run_episode = orig
    assert json.loads((out / "period.json").read_text())["rows"] == doc["rows"]


def test_period_refuses_bad_arguments_before_running(tmp_path, capsys):
    for extra, msg in (
        (["--seeds", "1"], "at least 2"),
        (["--discount-period", "0"], "must be > 0"),
        (["--periods", "0.5", "--per-decision", "0.1"], "not one of --periods"),
        (["--periods", "0.15", "--per-decision"], "whole"),
    ):
        with pytest.raises(SystemExit) as e:
            period.main([*extra, "--out", str(tmp_path)])
        err = capsys.readouterr().err
        assert e.value.code == 2 and msg in err, err


def test_period_passes_its_overrides_to_every_row(tmp_path):
    out = tmp_path / "h"
    argv = ["--periods", "0.5", "--per-decision", "--seeds", "2", "--episodes", "2"]
    argv += ["--train-episodes", "2", "--thresholds", "-6", "--workers", "1"]
    argv += ["--set", "learning.rbf_counts=[10,3,10]", "--out", str(out)]
    assert period.main(argv) == 0
    policies = [p for p in (out / "cache" / "runs").glob("policy-*.json") if ".eval" not in p.name]
    assert len(policies) == 2
    for p in policies:
        assert json.loads(p.read_text())["rbf"]["counts"] == [10, 3, 10]
    assert "--set learning.rbf_counts=[10,3,10]" in (out / "period.md").read_text()


def test_period_learns_from_the_first_seed_and_evaluates_from_the_first_world(tmp_path):
    """A confirmation on fresh seeds and worlds: seeds 2..3 on worlds 3..4 are the same policies
    and the same episodes as those seeds and worlds inside a run from seed 1 on worlds 1..4."""
    common = ["--periods", "0.5", "--per-decision", "--train-episodes", "2", "--thresholds", "-6"]
    common += ["--workers", "1"]
    a, b = tmp_path / "a", tmp_path / "b"
    assert period.main([*common, "--seeds", "3", "--episodes", "4", "--out", str(a)]) == 0
    argv = ["--seeds", "2", "--first-seed", "2", "--episodes", "2", "--first-world", "3"]
    assert period.main([*common, *argv, "--out", str(b)]) == 0

    def evals(out):
        runs = out / "cache" / "runs"
        learned = {p.name.split("-")[1]: p for p in runs.glob("policy-*.eval*.json")}
        (dual,) = runs.glob("dual-*.json")
        return learned, json.loads(dual.read_text())["times_s"]

    (la, da), (lb, db) = evals(a), evals(b)
    assert sorted(lb) == ["2", "3"] and sorted(la) == ["1", "2", "3"]
    assert db == da[2:4]
    for seed in lb:
        assert (
            json.loads(lb[seed].read_text())["times_s"]
            == json.loads(la[seed].read_text())["times_s"][2:4]
        )
    md = (b / "period.md").read_text()
    assert "--first-seed 2 --first-world 3" in md and "training seeds 2..3" in md
    assert "on worlds 3..4" in md


def test_period_repeats_its_rows_for_each_grid_along_d(tmp_path):
    out = tmp_path / "d"
    argv = ["--periods", "0.5", "--per-decision", "--seeds", "2", "--episodes", "2"]
    argv += ["--train-episodes", "2", "--thresholds", "-6", "--workers", "1"]
    argv += ["--set", "learning.rbf_counts=[10,3,5]", "--d-centres", "4", "6", "--json"]
    argv += ["--out", str(out)]
    assert period.main(argv) == 0
    rows = json.loads((out / "period.json").read_text())["rows"]
    assert [r["rbf_counts"] for r in rows] == [[4, 3, 5], [6, 3, 5]]
    assert rows[0]["best_dual"] == rows[1]["best_dual"]  # one baseline per period
    policies = [p for p in (out / "cache" / "runs").glob("policy-*.json") if ".eval" not in p.name]
    counts = sorted(json.loads(p.read_text())["rbf"]["counts"] for p in policies)
    assert counts == [[4, 3, 5], [4, 3, 5], [6, 3, 5], [6, 3, 5]]
    md = (out / "period.md").read_text()
    assert "--d-centres 4 6" in md and "| 4 × 3 × 5 |" in md and "| 6 × 3 × 5 |" in md


def test_period_refuses_a_grid_of_one_centre(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        period.main(["--d-centres", "1", "--out", str(tmp_path)])
    assert e.value.code == 2 and "rbf_counts" in capsys.readouterr().err
