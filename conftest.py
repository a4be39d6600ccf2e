"""Fixtures shared by both test lanes (tests/ and research/tests/). Each is made once per test
process: the fixtures are module-scoped over builders cached for the whole run."""

import json
import os

from blurnav.trainer.kernels import KERNEL_VARIABLES, pin_kernels

# The kernel variables as the user's shell had them, before the pins below: a test that runs
# a command as the user would (tests/test_main_job_bytes.py) gives it these. Set once, by the
# first process (pytest-xdist's workers inherit the pinned environment and this record).
USER_KERNEL_ENV = "BLURNAV_TEST_USER_KERNEL_ENV"
if USER_KERNEL_ENV not in os.environ:
    os.environ[USER_KERNEL_ENV] = json.dumps(
        {k: os.environ[k] for k in KERNEL_VARIABLES if k in os.environ}
    )
pin_kernels()  # before numpy loads, as the `blurnav` command does (trainer/kernels.py)

import functools
import io
from pathlib import Path
from types import SimpleNamespace

import pytest

from blurnav.sim.scenario import load_scenario
from blurnav.trainer.config import load_config
from tools.socketcan import CHANNEL


@pytest.fixture(scope="module")
def cfg():
    """The shipped config, configs/blurnav.toml."""
    return _shipped_config()


@pytest.fixture(scope="module")
def hallway():
    """The paper's 8 m hallway scenario."""
    return _hallway()


@pytest.fixture
def idle_bus(request):
    """A python-can virtual bus on a channel of its own: what a node sends there reaches nobody
    and nothing arrives (for tests that feed a node's receive() and tick() by hand)."""
    import can

    bus = can.Bus(interface="virtual", channel=f"idle:{request.node.nodeid}")
    yield bus
    bus.shutdown()


@pytest.fixture(scope="module")
def fixture_policy():
    """The tests' cluster policy, tests/data/clusters_fixture.json (what the C fixture header
    runtime_c/fixtures/nav_policy_data.h is generated from)."""
    from blurnav.runtime_py.policies.clusters import ClusterPolicy
    from tools.socketcan import FIXTURE

    return ClusterPolicy.load(FIXTURE)


@pytest.fixture(scope="module")
def tiny_reproduction(tmp_path_factory):
    """One small `reproduce` run on one worker (2 policies per cell, 1 learning episode, 2
    evaluation episodes) on the Python runtime, shared by the tests that read its files: its
    directory `out`, its `tables`, the progress `bars` it opened and its keyword arguments `kw`.
    Tests that change its files work on a copy."""
    return _tiny("py", tmp_path_factory)


@pytest.fixture(scope="module")
def tiny_c_reproduction(tmp_path_factory):
    """The same small run on the C runtime, the one `make reproduce` uses (`kw` has it)."""
    return _tiny("c", tmp_path_factory)


def _tiny(runtime: str, tmp_path_factory):
    if runtime not in _RUN:
        _RUN[runtime] = _tiny_reproduction(tmp_path_factory, runtime)
    return _RUN[runtime]


_RUN: dict = {}
"""What the fixtures made in this test process (pytest's factory object is not hashable)."""


@functools.cache
def _shipped_config():
    return load_config()


@functools.cache
def _hallway():
    return load_scenario("hallway")


def _tiny_reproduction(tmp_path_factory, runtime: str):
    import blurnav.trainer.jobs
    from blurnav.trainer.reproduce import reproduce

    bars = []

    class Recording(blurnav.trainer.jobs.tqdm):
        def __init__(self, *a, **kw):
            super().__init__(*a, **{**kw, "disable": False, "file": io.StringIO()})
            bars.append(self)

    kw = dict(train_episodes=1, eval_episodes=2, constants=(1.0,), thresholds=(-10.0,))
    kw["runtime"] = runtime
    out = tmp_path_factory.mktemp(f"reproduction_{runtime}")
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(blurnav.trainer.jobs, "tqdm", Recording)
        tables = reproduce(None, 2, out, workers=1, **kw)
    return SimpleNamespace(out=out, tables=tables, bars=bars, kw=kw)


VCAN = Path(f"/sys/class/net/{CHANNEL}").exists()
NO_VCAN = (
    f"no {CHANNEL}: this kernel has no SocketCAN (make socketcan runs these in a Linux guest; on "
    f"a CAN-capable host: modprobe vcan; ip link add {CHANNEL} type vcan; ip link set up {CHANNEL})"
)


@pytest.fixture(
    params=[
        pytest.param({"interface": "virtual"}, id="virtual"),
        pytest.param(
            {"interface": "socketcan", "channel": CHANNEL},
            id="socketcan",
            marks=[pytest.mark.socketcan, pytest.mark.skipif(not VCAN, reason=NO_VCAN)],
        ),
    ]
)
def bus(request):
    """Where a HIL test runs: python-can's virtual bus, and SocketCAN's vcan0 where the kernel
    has it (python-can's back-to-back tests do the same): one test, both buses."""
    return request.param
