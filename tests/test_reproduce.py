import json

import pytest

from blurnav.trainer.reproduce import report, reproduce


def test_tables_are_the_same_on_one_and_two_workers_and_resume_recomputes_nothing(
    tmp_path, tiny_c_reproduction
):
    r = tiny_c_reproduction
    a_dir, a, bars, kw = r.out, r.tables, r.bars, r.kw
    # one progress bar for the whole run: 2 policies x 6 learning cells, then per policy
    # 13 evaluations, 3 constants and 1 threshold
    assert len(bars) == 1
    assert bars[0].n == bars[0].total == 2 * 6 + 2 * 13 + 3 + 1
    b = reproduce(None, 2, tmp_path / "b", workers=2, progress=False, **kw)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    # a finished run reruns from its files: same tables, no file rewritten
    stamp = {p: p.stat().st_mtime_ns for p in a_dir.rglob("*.json")}
    again = reproduce(None, 2, a_dir, workers=1, progress=False, **kw)
    assert json.dumps(again, sort_keys=True) == json.dumps(a, sort_keys=True)
    assert {p: p.stat().st_mtime_ns for p in a_dir.rglob("*.json")} == stamp
    md = report(a, "blurnav reproduce (test)")
    assert "Table 1" in md and "Table 2" in md and "Fig. 7b" in md


def test_a_cache_learned_on_the_other_runtime_is_refused(tiny_c_reproduction):
    r = tiny_c_reproduction  # learned on the C runtime
    kw = {**r.kw, "runtime": "py"}
    with pytest.raises(ValueError, match="learned on the 'c' runtime.*use --runtime c"):
        reproduce(None, 2, r.out, workers=1, progress=False, **kw)


def test_an_interrupted_reproduction_resumes_to_the_same_tables(tmp_path, tiny_c_reproduction):
    """Ctrl-C inside a world tick (a KeyboardInterrupt from World.step, where SIGINT lands in
    the middle of the arithmetic) twice, in the learning and in the evaluation phase; each rerun
    on the same folder continues from the files the interrupted one finished, and the last gives
    the tables of the uninterrupted run."""
    from blurnav.sim import world

    r = tiny_c_reproduction
    out = tmp_path / "r"
    step = world.World.step
    for at in (1500, 6000):
        calls = {"n": 0}

        def interrupted(self, *a, at=at, calls=calls, **k):
            calls["n"] += 1
            if calls["n"] == at:
                raise KeyboardInterrupt
            return step(self, *a, **k)

        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(world.World, "step", interrupted)
            with pytest.raises(KeyboardInterrupt):
                reproduce(None, 2, out, workers=1, progress=False, **r.kw)
        assert calls["n"] == at  # it was interrupted, not finished
    done = sorted(p.name for p in out.rglob("*.json"))
    assert done  # the interrupted runs kept what they finished
    again = reproduce(None, 2, out, workers=1, progress=False, **r.kw)
    assert json.dumps(again, sort_keys=True) == json.dumps(r.tables, sort_keys=True)


def test_a_job_is_named_by_the_code_and_kernels_that_run_it_as_well_as_its_inputs(monkeypatch):
    # a changed simulator (another build of sim/csrc) must not reuse a policy or an evaluation
    # cached under the same config: the kept reproduction would be served for the new world
    from blurnav.trainer import episode_cache, jobs, kernels
    from blurnav.trainer.reproduce import policy_file

    doc = {"config": {"world": {"dt": 0.1}}, "seed": 1}
    here, name = jobs.inputs_digest(doc), policy_file("out", None, "hallway", 0, 500)
    assert jobs.inputs_digest(doc) == here  # the same inputs, the same name
    monkeypatch.setattr(episode_cache, "code_digest", lambda: "another build")
    assert jobs.inputs_digest(doc) != here
    assert policy_file("out", None, "hallway", 0, 500) != name
    monkeypatch.undo()
    assert jobs.inputs_digest(doc) == here
    monkeypatch.setattr(kernels, "kernel_environment", lambda: {"OPENBLAS_CORETYPE": "SkylakeX"})
    assert jobs.inputs_digest(doc) != here
