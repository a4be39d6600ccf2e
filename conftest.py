"""Fixtures shared by both test lanes (tests/ and research/tests/). Each is made once per test
process: the fixtures are module-scoped over builders cached for the whole run."""

import functools
import io
from types import SimpleNamespace

import pytest

from blurnav.sim.scenario import load_scenario
from blurnav.trainer.config import load_config


@pytest.fixture(scope="module")
def cfg():
    """The shipped config, configs/blurnav.toml."""
    return _shipped_config()


@pytest.fixture(scope="module")
def hallway():
    """The paper's 8 m hallway scenario."""
    return _hallway()


@pytest.fixture(scope="module")
def tiny_reproduction(tmp_path_factory):
    """One small `reproduce` run on one worker (2 policies per cell, 1 learning episode, 2
    evaluation episodes), shared by the tests that read its files: its directory `out`, its
    `tables`, the progress `bars` it opened and its keyword arguments `kw`. Tests that change
    its files work on a copy."""
    if "tiny" not in _RUN:
        _RUN["tiny"] = _tiny_reproduction(tmp_path_factory)
    return _RUN["tiny"]


_RUN: dict = {}
"""What the fixtures made in this test process (pytest's factory object is not hashable)."""


@functools.cache
def _shipped_config():
    return load_config()


@functools.cache
def _hallway():
    return load_scenario("hallway")


def _tiny_reproduction(tmp_path_factory):
    import blurnav.trainer.jobs
    from blurnav.trainer.reproduce import reproduce

    bars = []

    class Recording(blurnav.trainer.jobs.tqdm):
        def __init__(self, *a, **kw):
            super().__init__(*a, **{**kw, "disable": False, "file": io.StringIO()})
            bars.append(self)

    kw = dict(train_episodes=1, eval_episodes=2, constants=(1.0,), thresholds=(-10.0,))
    out = tmp_path_factory.mktemp("reproduction")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(blurnav.trainer.jobs, "tqdm", Recording)
        tables = reproduce(None, 2, out, workers=1, **kw)
    return SimpleNamespace(out=out, tables=tables, bars=bars, kw=kw)
