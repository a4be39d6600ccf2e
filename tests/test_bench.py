"""`make bench`'s step timing: every implementation timed in every round."""

import shutil

import pytest

from trainer.bench import bench_step, main
from trainer.config import load_config


def test_bench_step_times_every_implementation_in_every_round():
    out = bench_step(load_config(None), steps=20, rounds=3)
    names = ["filterpy"]
    if shutil.which("gcc") is not None:
        names += [f"C via cffi ({k})" for k in ("double", "float")]
        names += [f"C alone ({k})" for k in ("double", "float")]
    assert list(out) == names
    for name, ns in out.items():
        assert len(ns) == 3 and all(0 < t < 1e8 for t in ns), (name, ns)


def test_bench_refuses_no_rounds(capsys):
    with pytest.raises(SystemExit):
        main(["--rounds", "0"])
    assert "--rounds must be at least 1" in capsys.readouterr().err
