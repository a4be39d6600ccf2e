"""The same jobs on a dask.distributed LocalCluster (two workers on loopback) give the
serial tables, and a worker killed mid-run loses only its job."""

import json
import os
import signal
import threading
import time

import pytest

from blurnav.trainer.jobs import Backend
from blurnav.trainer.reproduce import reproduce

distributed = pytest.importorskip("distributed")


@pytest.fixture(scope="module")
def cluster():
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        dashboard_address=None,
        host="127.0.0.1",
    ) as c:
        yield c


@pytest.fixture(scope="module")
def serial(tiny_c_reproduction):
    """The run on one local worker, and its arguments."""
    return tiny_c_reproduction.tables, tiny_c_reproduction.kw


def test_tables_on_a_local_cluster_equal_the_serial_ones(cluster, serial, tmp_path):
    tables, kw = serial
    res = reproduce(None, 2, tmp_path, Backend("dask", scheduler=cluster.scheduler_address), **kw)
    assert json.dumps(res, sort_keys=True) == json.dumps(tables, sort_keys=True)


def test_a_worker_killed_mid_run_loses_only_its_job(cluster, serial, tmp_path):
    from distributed import Client

    with Client(cluster.scheduler_address) as c:
        pids = list(c.run(os.getpid).values())
    assert len(pids) == 2
    killed = []

    def kill_when_busy():
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:  # after some jobs are done, while others run
            if len(list((tmp_path / "evals").glob("*.json"))) >= 3:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
                return
            time.sleep(0.01)

    t = threading.Thread(target=kill_when_busy)
    t.start()
    tables, kw = serial
    res = reproduce(None, 2, tmp_path, Backend("dask", scheduler=cluster.scheduler_address), **kw)
    t.join()
    assert killed, "the run ended before a worker could be killed"
    assert json.dumps(res, sort_keys=True) == json.dumps(tables, sort_keys=True)


def test_the_dask_backend_without_its_extra_says_what_to_install(monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda n, *a: None if n == "distributed" else real(n, *a)
    )
    with pytest.raises(ValueError, match=r"pip install 'blurnav\[dask\]'"):
        Backend("dask", 2)
    Backend("joblib", 2)  # the default backend needs no extra
