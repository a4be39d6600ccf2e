import json

import numpy as np

from blurnav.runtime_py.policies import parse_policy
from blurnav.trainer.config import load_config
from blurnav.trainer.train import train
from research.iterates import iterate_policies, main


def test_mean_policy_averages_the_weights_after_the_last_episodes(tmp_path, hallway):
    cfg = load_config(overrides=["learning.average_last=0"])
    # episode k depends only on the weights at its start and on (seed, k): a 2-episode run ends
    # with the weights the 3-episode run has after its second episode
    w2 = np.array(train(cfg, hallway, 2, 5, tmp_path / "w2.json", runtime="c")["weights"])
    ref = tmp_path / "w3.json"
    w3 = np.array(train(cfg, hallway, 3, 5, ref, runtime="c")["weights"])
    assert not np.array_equal(w2, w3)
    paths = iterate_policies(cfg, hallway, 3, 5, (2, 1), tmp_path / "run")
    assert paths["last"].read_bytes() == ref.read_bytes(), "last = what blurnav train writes"
    mean2 = json.loads(paths["mean 2"].read_text())
    np.testing.assert_array_equal(mean2["weights"], (w2 + w3) / 2)
    np.testing.assert_array_equal(json.loads(paths["mean 1"].read_text())["weights"], w3)
    parse_policy(f"learned:{paths['mean 2']}", cfg.policy)  # a valid, hash-checked artifact
    # the same mean as blurnav train with learning.average_last = 2
    avg = load_config(overrides=["learning.average_last=2"])
    doc = train(avg, hallway, 3, 5, tmp_path / "avg.json", runtime="c")
    np.testing.assert_array_equal(doc["weights"], mean2["weights"])


def test_probe_writes_its_table(tmp_path):
    out = tmp_path / "it"
    args = ["--seeds", "1", "--episodes", "2", "--eval-episodes", "2", "--widths", "0.5"]
    args += ["--set", "filter.recover_frames=7"]
    assert main([*args, "--windows", "2", "--workers", "1", "--out", str(out)]) == 0
    md = (out / "iterates.md").read_text()
    assert "| 0.5 | last |" in md and "| 0.5 | mean 2 |" in md
    assert "--set filter.recover_frames=7" in md
    (policy,) = (out / "cache").glob("*_last.json")  # trained with the override, cached
    assert json.loads(policy.read_text())["config"]["filter"]["recover_frames"] == 7
    rows = json.loads((out / "iterates.json").read_text())
    assert {r["policy"] for r in rows} == {"last", "mean 2"}
    assert all(0.0 <= r["mismatch"]["success"] <= 1.0 for r in rows)
