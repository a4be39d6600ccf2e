"""One policy from several runs (trainer.train.average_policies): the mean of their weights, a
learned policy of the same form; runs that differ in more than their seed are refused, with
nothing written."""

import json

import numpy as np
import pytest

from blurnav.runtime_py.features import Features
from blurnav.runtime_py.policies import PolicyError
from blurnav.runtime_py.policies.artifact import write_artifact
from blurnav.runtime_py.policies.learned import LearnedPolicy
from blurnav.trainer.config import load_config
from blurnav.trainer.train import average_policies, train


@pytest.fixture(scope="module")
def runs(tmp_path_factory, cfg, hallway):
    """Three runs of two episodes, seeds 1, 2, 3, and one of another config (seed 4)."""
    d = tmp_path_factory.mktemp("runs")
    paths = [d / f"s{s}.json" for s in (1, 2, 3)]
    for s, p in zip((1, 2, 3), paths, strict=True):
        train(cfg, hallway, 2, s, p, runtime="c")
    other = d / "other.json"
    train(load_config(None, ["learning.alpha=0.1"]), hallway, 2, 4, other, runtime="c")
    return paths, other


def test_the_average_is_the_mean_of_the_weights_and_so_of_the_q_values(tmp_path, runs):
    paths, _ = runs
    doc = average_policies(paths, tmp_path / "mean.json")
    pols = [LearnedPolicy.load(p) for p in paths]
    mean = LearnedPolicy.load(tmp_path / "mean.json")
    np.testing.assert_allclose(mean.weights, np.mean([p.weights for p in pols], axis=0))
    assert not np.array_equal(pols[0].weights, pols[1].weights), "the runs differ"
    f = Features(4.0, 0.2, -8.0)
    np.testing.assert_allclose(mean.q(f), np.mean([p.q(f) for p in pols], axis=0))
    assert doc["seeds"] == [1, 2, 3] and "seed" not in doc and "curve" not in doc
    sources = [json.loads(p.read_text()) for p in paths]
    assert doc["averaged_runs"] == [s["sha256"] for s in sources]
    assert doc["curves"] == [s["curve"] for s in sources]
    assert doc["config"] == sources[0]["config"] and doc["rbf"] == sources[0]["rbf"]


def test_the_average_is_reproducible(tmp_path, runs):
    paths, _ = runs
    average_policies(paths, tmp_path / "a.json")
    average_policies(paths, tmp_path / "b.json")
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()


def _bad_copy(src, tmp_path, **change):
    doc = json.loads(src.read_text())
    doc.pop("sha256")
    doc.update(change)
    write_artifact(doc, tmp_path / "bad.json")
    return tmp_path / "bad.json"


@pytest.mark.parametrize(
    "case, msg",
    [
        ("one", "at least two"),
        ("same seed", r"seed\(s\) \[1\] twice"),
        ("other config", "differs from .* in 'config'"),
        ("other episodes", "differs from .* in 'episodes'"),
        ("out is an input", "is one of the policies averaged"),
        ("no seed", "names no training seed"),
        ("a mean", r"is already the mean of the runs of seeds \[1, 2\]"),
        ("corrupt", "policy file"),
    ],
)
def test_runs_that_cannot_be_averaged_are_refused_with_nothing_written(tmp_path, runs, case, msg):
    paths, other = runs
    out = tmp_path / "out" / "mean.json"
    out.parent.mkdir()
    ins = {
        "one": [paths[0]],
        "same seed": [paths[0], paths[0]],
        "other config": [paths[0], other],
        "out is an input": [paths[0], paths[1]],
    }.get(case)
    if case == "out is an input":
        out = paths[1]
    elif case == "other episodes":
        ins = [paths[0], _bad_copy(paths[1], tmp_path, episodes=3)]
    elif case == "no seed":
        ins = [paths[0], _bad_copy(paths[1], tmp_path, seed=None)]
    elif case == "a mean":
        ins = [paths[0], tmp_path / "mean.json"]
        average_policies(paths[:2], ins[1])
    elif case == "corrupt":
        bad = tmp_path / "bad.json"
        bad.write_text(paths[1].read_text()[:-40])
        ins = [paths[0], bad]
    before = paths[1].read_bytes()
    with pytest.raises(PolicyError, match=msg):
        average_policies(ins, out)
    assert list((tmp_path / "out").iterdir()) == [], "nothing written"
    assert paths[1].read_bytes() == before, "the inputs stay as they were"


def test_blurnav_average_writes_the_mean_and_refuses_in_one_line(tmp_path, runs, capsys):
    from blurnav.trainer.cli import main

    paths, other = runs
    out = tmp_path / "mean.json"
    assert main(["average", *map(str, paths), "--out", str(out)]) == 0
    assert "the mean of seeds [1, 2, 3]" in capsys.readouterr().out
    assert LearnedPolicy.load(out).weights.shape == LearnedPolicy.load(paths[0]).weights.shape
    assert main(["average", str(paths[0]), str(other), "--out", str(tmp_path / "x.json")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "differs from" in err[0] and not (tmp_path / "x.json").exists()
    assert main(["average", *map(str, paths), "--out", str(tmp_path)]) == 2  # a folder
    assert "names a folder" in capsys.readouterr().err
