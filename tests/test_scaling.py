"""`make scaling` (tools/scaling.py): the reproduction's work counted from its cache, the
projection from the measured rates, and a missing reproduction refused before any measuring."""

import json

import pytest

from tools import scaling


def test_the_work_of_a_reproduction_is_every_file_of_its_cache(tiny_c_reproduction):
    t = tiny_c_reproduction
    kw = t.kw
    work = scaling.reproduction_ticks(
        t.out, None, 2, kw["train_episodes"], kw["eval_episodes"], kw["constants"],
        kw["thresholds"],
    )  # fmt: skip
    dt = 0.1
    curves = [json.loads(p.read_text())["curve"]["time_s"] for p in t.out.glob("policies/*.json")]
    assert len(curves) == 12  # 6 learning cells x 2 policies
    assert work["learn_per_policy"] == sum(round(sum(c) / dt) for c in curves) / 2
    baselines = [p for p in t.out.glob("evals/*.json") if p.name.startswith(("constant", "dual"))]
    assert len(baselines) == 4  # constant 1.0 on hallway, multi, outdoor; dual -10 on hallway
    ticks = [round(sum(json.loads(p.read_text())["times_s"]) / dt) for p in baselines]
    assert work["baseline_eval"] == sum(ticks)
    assert work["longest_learn"] == max(round(sum(c) / dt) for c in curves)


def test_projection_divides_the_work_over_the_machines_down_to_one_job_after_another():
    work = {"learn_per_policy": 1000.0, "learned_eval_per_policy": 500.0, "baseline_eval": 5000.0,
            "longest_learn": 400, "longest_eval": 200}  # fmt: skip
    rates = {"learn": 10.0, "learned": 25.0, "baseline": 50.0}
    p = scaling.projection(work, rates, efficiency=0.5, target=10, cores=2, machines=(1, 2, 1000))
    worker_s = 10 * 1000 / 10.0 + 10 * 500 / 25.0 + 5000 / 50.0  # 1000 s + 200 s + 100 s
    assert p["worker_s"] == pytest.approx(worker_s)
    assert p["wall_s"][1] == pytest.approx(worker_s / (1 * 2 * 0.5))
    assert p["wall_s"][2] == pytest.approx(worker_s / (2 * 2 * 0.5))
    assert p["wall_s"][1000] == pytest.approx(400 / 10.0 + 200 / 25.0)  # the floor


def test_a_missing_reproduction_is_refused_before_any_measuring(tmp_path, monkeypatch, capsys):
    def measured(*a):
        raise AssertionError("measured before the inputs were checked")

    monkeypatch.setattr(scaling, "measure", measured)
    with pytest.raises(SystemExit) as e:
        scaling.main(["--cache", str(tmp_path), "--policies", "5", "--out", str(tmp_path / "s")])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "no finished reproduction" in err and "--policies 5" in err
    assert not list(tmp_path.iterdir())  # nothing written
