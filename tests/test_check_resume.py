"""`blurnav check` interrupted resumes from the runs it kept to the numbers of an uninterrupted
check, reading what it kept instead of running it again; a kept run that is not sound, or made
by other inputs, is not read."""

import pytest

import blurnav.trainer.check as check
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.cli import main
from blurnav.trainer.config import load_config
from blurnav.trainer.episode_cache import EpisodeCache

CLUSTERS = "results/policy.clusters.json"
CFG = "configs/building.toml"


def _check(cache, monkeypatch, stop_at=None):
    """run_check on 3 episodes of the 2 m hallway; returns (doc without its wall time, the runs
    of episodes it ran). With `stop_at`, Ctrl-C lands inside that run (1-based)."""
    real, calls = check._run, []

    def counted(*a, **kw):
        calls.append(a[2] if isinstance(a[2], str) else "clusters")
        if len(calls) == stop_at:
            raise KeyboardInterrupt
        return real(*a, **kw)

    monkeypatch.setattr(check, "_run", counted)
    cfg = load_config(CFG)
    try:
        out, lines = check.run_check(cfg, CLUSTERS, ["hallway_2m"], [], [], 3, 5001, 1, None, cache)
    finally:
        monkeypatch.setattr(check, "_run", real)
    out.pop("wall_s")
    return out, lines, calls


def test_an_interrupted_check_resumes_to_the_uninterrupted_numbers(tmp_path, monkeypatch):
    ref, _, ran = _check(None, monkeypatch)
    cache = tmp_path / "kept"
    with pytest.raises(KeyboardInterrupt):
        _check(cache, monkeypatch, stop_at=10)
    assert len(list(cache.iterdir())) == 9  # the runs finished before the interrupt
    got, lines, resumed = _check(cache, monkeypatch)
    assert got == ref
    assert len(resumed) == len(ran) - 9  # the kept runs are read, not run again
    assert f"9 of {len(ran)} runs of episodes kept in {cache}" in lines[1]
    again, _, none = _check(cache, monkeypatch)
    assert again == ref and none == []


def test_a_kept_run_that_is_cut_or_of_other_inputs_is_not_read(tmp_path, monkeypatch):
    cache = tmp_path / "kept"
    ref, _, ran = _check(cache, monkeypatch)
    files = sorted(cache.iterdir())
    files[0].write_text(files[0].read_text()[:20])  # cut mid-write by something else
    got, _, rerun = _check(cache, monkeypatch)
    assert got == ref and len(rerun) == 1
    # the same run under the same inputs is read; under another config it is not
    hallway_2m, seeds = load_scenario("hallway_2m"), [5001, 5002, 5003]
    assert EpisodeCache(cache, load_config(CFG), "c").get(hallway_2m, "dual:-6", seeds)
    other = EpisodeCache(cache, load_config(CFG, ["world.landmark_density=20"]), "c")
    assert other.get(hallway_2m, "dual:-6", seeds) is None
    assert EpisodeCache(cache, load_config(CFG), "py").get(hallway_2m, "dual:-6", seeds) is None
    monkeypatch.setenv("OPENBLAS_CORETYPE", "SkylakeX")  # other kernels: other last bits
    assert EpisodeCache(cache, load_config(CFG), "c").get(hallway_2m, "dual:-6", seeds) is None


def test_blurnav_check_says_how_to_resume_and_refuses_a_cache_that_is_a_file(
    tmp_path, monkeypatch, capsys
):
    argv = ["check", "--config", CFG, "--scenario", "hallway_2m", "--episodes", "2"]

    def interrupt(*a, **kw):
        raise KeyboardInterrupt

    monkeypatch.setattr(check, "_run", interrupt)
    assert main([*argv, "--cache", str(tmp_path / "kept")]) == 130
    assert f"resumes from the runs kept in {tmp_path / 'kept'}" in capsys.readouterr().err
    (tmp_path / "file").write_text("")
    assert main([*argv, "--cache", str(tmp_path / "file")]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err
    assert main([*argv, "--cache", str(tmp_path / "file" / "below")]) == 2
    assert "cannot be made" in capsys.readouterr().err


def test_where_the_policy_is_not_worth_it_blurnav_check_says_how_to_ship_the_rule(tmp_path, capsys):
    from blurnav.trainer.commands.check import ship_rule_hint

    argv = ["check", "--config", CFG, "--scenario", "hallway_4m", "--episodes", "6"]
    argv += ["--cache", str(tmp_path / "kept"), "--set", "world.lost_margin=0.5"]
    assert main([*argv, "--out", str(tmp_path / "report")]) == 0
    out = capsys.readouterr().out
    assert "verdict: not" in out  # the shipped policy is about 1.16 x dual:-5 there
    hint = out.strip().splitlines()[-1]
    assert hint.startswith("to run dual:") and "blurnav header --rule dual:" in hint
    assert "--set world.lost_margin=0.5" in hint and "POLICY=rule.h" in hint
    # the kept report says it too
    assert (tmp_path / "report" / "check.md").read_text().strip().splitlines()[-1] == hint
    worth = {"groups": [{"verdicts": {"clusters:c": {"rows": [], "slower_than_dual_on": []}}}]}
    worth["clusters"] = "c"
    assert ship_rule_hint(worth, None) is None  # no set, nothing behind: worth it


def test_the_code_digest_names_the_libraries_an_episode_runs_on(monkeypatch):
    import importlib.metadata

    from blurnav.trainer import episode_cache

    episode_cache.code_digest.cache_clear()
    here = episode_cache.code_digest()
    real = importlib.metadata.version
    monkeypatch.setattr(
        importlib.metadata, "version", lambda n: "0.0" if n == "pymunk" else real(n)
    )
    episode_cache.code_digest.cache_clear()
    try:
        assert episode_cache.code_digest() != here  # another pymunk: other episodes, maybe
    finally:
        monkeypatch.undo()
        episode_cache.code_digest.cache_clear()
    assert episode_cache.code_digest() == here
