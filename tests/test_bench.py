"""`make bench`'s step timing, and the count arguments of the `python -m research.*` probes."""

import shutil

import pytest

from blurnav.trainer.config import load_config
from tools.bench import bench_step


def test_bench_step_times_every_implementation_in_every_round():
    out = bench_step(load_config(None), steps=20, rounds=3, c_steps=2000)
    names = ["filterpy"]
    if shutil.which("gcc") is not None:
        names += [f"C via cffi ({k})" for k in ("double", "float")]
        names += [f"C alone ({k})" for k in ("double", "float")]
    assert list(out) == names
    for name, ns in out.items():
        assert len(ns) == 3 and all(0 < t < 1e8 for t in ns), (name, ns)


@pytest.mark.parametrize(
    "module, flag",
    [
        ("tools.bench", "--rounds"),
        ("research.transfer", "--policies"),
        ("research.transfer", "--episodes"),
        ("research.oracle", "--workers"),
        ("research.frontier", "--band-episodes"),
        ("research.ablation", "--seeds"),
        ("research.iterates", "--windows"),
        ("tools.consistency", "--runs"),
        ("tools.record", "--ticks"),
    ],
)
def test_the_probes_refuse_a_count_below_one(module, flag, capsys):
    """A zero count is refused by argparse, before any work (it used to divide by zero at the
    end of a run, or fail inside joblib)."""
    import importlib

    main = importlib.import_module(module).main
    for bad in ("0", "-2", "two"):
        with pytest.raises(SystemExit) as e:
            main([flag, bad])
        assert e.value.code == 2
        assert flag in capsys.readouterr().err
