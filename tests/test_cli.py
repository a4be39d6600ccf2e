import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from blurnav.trainer.cli import main

FIXTURE = str(Path(__file__).parent / "data" / "clusters_fixture.json")


def _eval_json(capsys, *extra):
    assert main(["eval", "--policy", "constant:0.7", "--episodes", "4", "--json", *extra]) == 0
    return json.loads(capsys.readouterr().out)


def test_eval_json_fields_and_determinism(capsys):
    a = _eval_json(capsys, "--seed", "5")
    for key in ("success_rate", "time_mean_s", "time_ci95_s", "stops_mean", "episodes"):
        assert key in a
    assert a["episodes"] == 4
    assert _eval_json(capsys, "--seed", "5") == a, "same seed, same JSON"
    assert _eval_json(capsys, "--seed", "5", "--workers", "2") == a, "whatever the workers"
    assert _eval_json(capsys, "--seed", "6") != a, "different seed, different worlds"


def test_policies_share_worlds(cfg, hallway):
    from blurnav.runtime_py.policies import parse_policy
    from blurnav.trainer.loop import run_episode

    a = run_episode(cfg, hallway, parse_policy("constant:0.3", cfg.policy), 11, record=True)
    b = run_episode(cfg, hallway, parse_policy("dual:-9", cfg.policy), 11, record=True)
    assert (a.trace["landmarks"] == b.trace["landmarks"]).all()
    assert (a.trace["true"][0] == b.trace["true"][0]).all()


def test_eval_plot_writes_png(tmp_path, capsys):
    png = tmp_path / "ep.png"
    assert main(["eval", "--policy", "dual:-10", "--episodes", "1", "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_eval_animate_writes_the_episode_frame_by_frame(tmp_path, capsys):
    """The GIF read back with Pillow: one frame per tick of the episode (hallway_2m at 1 m/s is
    short enough for every tick), and the robot moves between the first and the last."""
    import numpy as np
    from PIL import Image

    gif = tmp_path / "ep.gif"
    argv = ["eval", "--policy", "constant:1", "--scenario", "hallway_2m", "--episodes", "1"]
    assert main([*argv, "--seed", "3", "--animate", str(gif)]) == 0
    said = capsys.readouterr().out
    ticks = int(said.split("wrote ")[1].split(": ")[1].split(" frames")[0])
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames == ticks > 10
        im.seek(0)
        first = np.asarray(im.convert("RGB"), dtype=int)
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"), dtype=int)
    half = first.shape[1] // 2  # the map: the robot and its trail have moved
    assert np.abs(first[:, :half] - last[:, :half]).sum(axis=2).astype(bool).mean() > 0.002


@pytest.mark.parametrize(
    "argv,msg",
    [
        (["eval", "--policy", "warp:9"], "unknown policy kind"),
        (["eval", "--policy", "constant:1", "--scenario", "nowhere"], "scenario file not found"),
        (["eval", "--policy", "constant:-1"], "positive number"),
        (["eval", "--policy", "constant:1", "--set", "policy.actions=[-0.5]"], "must be >= 0.001"),
        (["eval", "--policy", "constant:1", "--set", "world.warp=1"], "unknown key"),
        (["eval", "--policy", "constant:1", "--config", "/nonexistent.toml"], "not found"),
        (["header", "--clusters", FIXTURE, "--out", FIXTURE], "is the cluster policy itself"),
    ],
)
def test_bad_input_is_one_line_and_nonzero(argv, msg):
    p = subprocess.run(
        [sys.executable, "-m", "blurnav.trainer.cli", *argv],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("blurnav: error:") and msg in lines[0], p.stderr
    assert "Traceback" not in p.stderr


def test_unknown_config_key_in_file_via_cli(tmp_path):
    from blurnav.trainer.config import DEFAULT_CONFIG

    bad = tmp_path / "c.toml"
    bad.write_text(DEFAULT_CONFIG.read_text().replace("[robot]", "[robot]\nwarp = 9"))
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "blurnav.trainer.cli",
            "eval",
            "--policy",
            "constant:1",
            "--config",
            str(bad),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and "unknown key 'warp'" in p.stderr and "Traceback" not in p.stderr


def test_sweep_writes_tables_and_charts(tmp_path, capsys):
    out = tmp_path / "sw"
    argv = ["sweep", "--episodes", "2", "--constants", "0.7,1.0", "--thresholds", "-10"]
    assert main([*argv, "--out", str(out)]) == 0
    for f in ("sweep.csv", "sweep.md", "sweep.json", "constant.png", "dual.png"):
        assert (out / f).stat().st_size > 0
    doc = json.loads((out / "sweep.json").read_text())
    assert [r["policy"] for r in doc["rows"]] == ["constant:0.7", "constant:1", "dual:-10"]
    assert "Best constant" in (out / "sweep.md").read_text()


def test_compare_pairs_runs_over_the_same_worlds_and_falls_back_to_welch(tmp_path, capsys):
    for seed, name in ((1, "a"), (1, "b"), (4, "d")):
        assert (
            main(
                [
                    "eval",
                    "--policy",
                    "constant:0.7",
                    "--episodes",
                    "3",
                    "--seed",
                    str(seed),
                    "--json",
                ]
            )
            == 0
        )
        (tmp_path / f"{name}.json").write_text(capsys.readouterr().out)
    assert main(["compare", str(tmp_path / "a.json"), str(tmp_path / "b.json")]) == 0
    out = capsys.readouterr().out
    assert "ratio 1.000" in out and "not significant" in out
    assert "paired t = 0.00, p = 1" in out and "Wilcoxon signed-rank p = 1" in out
    assert main(["compare", str(tmp_path / "a.json"), str(tmp_path / "d.json")]) == 0
    out = capsys.readouterr().out
    assert "Welch's t-test (the runs met different worlds: seeds 1.. and 4..)" in out
    assert "paired" not in out
    assert main(["compare", "--paired", str(tmp_path / "a.json"), str(tmp_path / "d.json")]) == 2
    (tmp_path / "bad.json").write_text("{")
    assert main(["compare", str(tmp_path / "bad.json"), str(tmp_path / "b.json")]) == 2
    other = json.loads((tmp_path / "b.json").read_text()) | {"scenario": "hallway_2m"}
    (tmp_path / "c.json").write_text(json.dumps(other))
    capsys.readouterr()
    assert main(["compare", str(tmp_path / "a.json"), str(tmp_path / "c.json")]) == 2
    assert "do not compare" in capsys.readouterr().err


def test_one_episode_is_strict_json_without_an_interval(capsys):
    assert main(["eval", "--policy", "constant:0.7", "--episodes", "1", "--json"]) == 0
    out = capsys.readouterr().out

    def refuse(name):
        raise AssertionError(f"not strict JSON: {name}")

    doc = json.loads(out, parse_constant=refuse)
    assert doc["episodes"] == 1 and doc["time_ci95_s"] is None
    assert main(["eval", "--policy", "constant:0.7", "--episodes", "1"]) == 0
    assert "n/a (one episode)" in capsys.readouterr().out


@pytest.mark.parametrize("cmd", [["eval", "--policy", "constant:1"], ["train", "--out", "x.json"]])
def test_negative_seed_is_refused_before_running(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        main([*cmd, "--seed", "-1"])
    assert e.value.code == 2
    assert "expected a seed >= 0, got -1" in capsys.readouterr().err


def test_train_without_resume_keeps_an_interrupted_runs_checkpoint(tmp_path, hallway, capsys):
    from blurnav.trainer.config import load_config
    from blurnav.trainer.train import checkpoint_path, train

    out = tmp_path / "p.json"

    def interrupt(k):
        raise KeyboardInterrupt

    cfg = load_config(overrides=["learning.checkpoint_every=1"])
    with pytest.raises(KeyboardInterrupt):
        train(cfg, hallway, 3, 2, out, on_episode=interrupt)
    before = checkpoint_path(out).read_bytes()
    argv = ["train", "--episodes", "3", "--seed", "2", "--out", str(out)]
    argv += ["--set", "learning.checkpoint_every=1"]
    assert main(argv) == 2
    assert "--resume continues it" in capsys.readouterr().err
    assert checkpoint_path(out).read_bytes() == before, "the checkpoint is untouched"
    assert main([*argv, "--resume"]) == 0
    assert not checkpoint_path(out).exists() and out.is_file()


def test_sweep_refuses_a_bad_threshold_before_running_anything(tmp_path, capsys, monkeypatch):
    import blurnav.trainer.sweep

    def refuse(*a, **k):
        raise AssertionError("evaluated before every spec was checked")

    monkeypatch.setattr(blurnav.trainer.sweep, "evaluate", refuse)
    argv = ["sweep", "--episodes", "2", "--constants", "0.7", "--thresholds=-10,inf"]
    with pytest.raises(SystemExit) as e:  # the argument parser refuses it
        main([*argv, "--out", str(tmp_path / "s")])
    assert e.value.code == 2
    assert "expected one or more finite numbers, got '-10,inf'" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


@pytest.mark.parametrize("probe", ["research.frontier", "research.oracle", "research.budget"])
def test_probes_without_a_sweep_name_the_command_that_writes_it(probe, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        importlib.import_module(probe).main(["--dual", str(tmp_path / "none.json")])
    assert e.value.code == 2 and "run `make sweep` first" in capsys.readouterr().err


@pytest.mark.skipif(
    importlib.util.find_spec("stable_baselines3") is not None,
    reason="the deep extra is installed",
)
def test_deep_without_its_extra_says_what_to_install():
    import research.deep

    with pytest.raises(SystemExit, match="pip install -r requirements-deep.txt"):
        research.deep.main([])


def test_version_comes_from_the_package_metadata(capsys):
    import importlib.metadata

    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    assert capsys.readouterr().out.strip() == f"blurnav {importlib.metadata.version('blurnav')}"
    import tomllib

    pyproject = tomllib.loads((Path(__file__).parent.parent / "pyproject.toml").read_text())
    assert importlib.metadata.version("blurnav") == pyproject["project"]["version"]


def test_every_option_of_every_command_says_what_it_does_and_debug_is_everywhere():
    import argparse

    from blurnav.trainer import cli

    sub = next(a for a in cli._parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert len(sub.choices) >= 10
    for name, command in sub.choices.items():
        options = [a for a in command._actions if a.dest != "help"]
        assert [a.option_strings for a in options if not a.help] == [], name
        assert "--debug" in command._option_string_actions, name
