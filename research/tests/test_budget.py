import json

import pytest

import research.budget as budget


def _run(tmp_path, *extra):
    out = tmp_path / "budget"
    argv = ["--seeds", "2", "--budgets", "2", "4", "--eval-episodes", "2", "--workers", "1"]
    return budget.main([*argv, "--out", str(out), *extra]), out


def test_budget_trains_each_budget_and_reports_it_against_the_first(tmp_path, capsys):
    rc, out = _run(tmp_path)
    assert rc == 0
    doc = json.loads((out / "budget.json").read_text())
    for cell in budget.CELLS_PROBED:
        rows = doc["cells"][cell]
        assert set(rows) == {"2", "4"} and all(len(r["per_policy_s"]) == 2 for r in rows.values())
        assert rows["2"]["ratio_to_first"] == 1.0
    md = (out / "budget.md").read_text()
    # a row per budget in the first table, and for the short paths one in Table 2's
    assert md.count("| hallway | ") == 2
    assert md.count("| length2 | ") == md.count("| length4 | ") == 4
    for t in budget.TRANSFER_TESTS:
        for n in ("2", "4"):
            r = doc["table2"][t][n]
            a, b = r["hallway"], doc["cells"][t][n]
            assert a["policies"] == 2 and len(a["per_policy_s"]) == 2
            assert r["ratio"] == pytest.approx(a["time_mean_s"] / b["time_mean_s"])
    # cached by their inputs: a rerun reads the evaluations and trains nothing
    evals = sorted(p.name for p in (out / "cache" / "runs").glob("*.eval2.json"))
    assert len(evals) == 3 * 2 * 2 + 2 * 2 * 2
    assert sum(".on-length2." in e for e in evals) == 4

    def refuse(*a, **k):
        raise AssertionError("trained or evaluated again")

    orig = budget.train, budget.profile_policy
    budget.train = budget.profile_policy = refuse
    try:
        assert _run(tmp_path)[0] == 0
    finally:
        budget.train, budget.profile_policy = orig
    assert json.loads((out / "budget.json").read_text()) == doc


def test_budget_refuses_one_seed_and_a_missing_sweep(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        budget.main(["--seeds", "1", "--out", str(tmp_path)])
    assert e.value.code == 2 and "at least 2" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        budget.main(["--dual", str(tmp_path / "none.json"), "--out", str(tmp_path)])
    assert e.value.code == 2 and "make sweep" in capsys.readouterr().err
