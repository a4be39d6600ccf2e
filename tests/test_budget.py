import json

import pytest

import trainer.budget as budget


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
    assert md.count("| hallway | ") == 2 and md.count("| length2 | ") == 2
    # cached by their inputs: a rerun reads the evaluations and trains nothing
    evals = sorted(p.name for p in (out / "runs").glob("*.eval2.json"))
    assert len(evals) == 8

    def refuse(*a, **k):
        raise AssertionError("trained again")

    orig, budget.train = budget.train, refuse
    try:
        assert _run(tmp_path)[0] == 0
    finally:
        budget.train = orig
    assert json.loads((out / "budget.json").read_text()) == doc


def test_budget_refuses_one_seed_and_a_missing_sweep(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        budget.main(["--seeds", "1", "--out", str(tmp_path)])
    assert e.value.code == 2 and "at least 2" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        budget.main(["--dual", str(tmp_path / "none.json"), "--out", str(tmp_path)])
    assert e.value.code == 2 and "make sweep" in capsys.readouterr().err
