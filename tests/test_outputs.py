"""Outputs and arguments checked before the work starts: files that are devices, FIFOs, folders or
links, the umask, two runs on one output, arguments a run would only fail on at its end, and the
scenarios the CAN protocol cannot carry."""

import os
import stat
import time

import pytest

from blurnav.runtime_py.fileio import OutputError, check_output, write_text_atomic
from blurnav.trainer import cli


def _run(capsys, *argv):
    code = cli.main(list(argv))
    return code, capsys.readouterr().err


def test_a_fifo_output_is_refused_before_training_and_stays_a_fifo(tmp_path, capsys):
    fifo = tmp_path / "out.json"
    os.mkfifo(fifo)
    t0 = time.perf_counter()
    code, err = _run(capsys, "train", "--episodes", "50", "--out", str(fifo))
    assert code == 2 and "is a FIFO" in err and err.count("\n") == 1
    assert time.perf_counter() - t0 < 5  # refused up front, not after 50 episodes
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    with pytest.raises(OutputError, match="is a device"):
        check_output("/dev/null")  # what `--out /dev/null` would have replaced, as root


def test_a_symlinked_output_is_written_through_and_the_link_kept(tmp_path):
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    write_text_atomic(link, "new\n")
    assert link.is_symlink() and target.read_text() == "new\n"
    dev = tmp_path / "dev.json"
    dev.symlink_to("/dev/null")
    with pytest.raises(OutputError, match=r"/dev/null \(through the link .*dev.json\) is a device"):
        write_text_atomic(dev, "x")


@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o077, 0o600), (0o002, 0o664)])
def test_outputs_get_the_permissions_of_the_umask(tmp_path, mask, mode):
    old = os.umask(mask)
    try:
        p = write_text_atomic(tmp_path / "a.json", "{}\n")
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(p).st_mode) == mode


def test_a_file_output_that_names_a_folder_is_refused_before_training(tmp_path, capsys):
    code, err = _run(capsys, "train", "--episodes", "50", "--out", f"{tmp_path}/new/")
    assert code == 2 and "names a folder" in err
    assert not (tmp_path / "new").exists()


def test_a_sweep_of_one_episode_is_refused_before_it_runs(tmp_path, capsys):
    code, err = _run(capsys, "sweep", "--episodes", "1", "--out", str(tmp_path / "s"))
    assert code == 2 and "--episodes >= 2" in err and not (tmp_path / "s").exists()


def test_an_empty_list_of_constants_is_refused():
    with pytest.raises(SystemExit):
        cli.main(["sweep", "--constants", ",", "--out", "x"])


def test_workers_are_bounded():
    with pytest.raises(SystemExit):
        cli.main(["eval", "--policy", "constant:1", "--workers", "100000"])


def test_a_second_run_on_the_same_output_is_refused(tmp_path, capsys):
    out = tmp_path / "p.json"
    held: list = []
    cli._lock(out, "--out", str(out), held)  # a first run holds it
    try:
        code, err = _run(capsys, "train", "--episodes", "2", "--out", str(out))
        assert code == 2 and "another blurnav run is writing it" in err
        assert not out.exists()
    finally:
        cli._release(held)
    code, _ = _run(capsys, "train", "--episodes", "2", "--out", str(out))
    assert code == 0 and out.exists() and not (tmp_path / ".p.json.lock").exists()


def test_a_lock_released_between_open_and_lock_does_not_let_two_runs_in(tmp_path, monkeypatch):
    """Run A holds the lock; run B opens the lock file; A ends (removes the file, lets go); B
    locks what it opened. B must lock the file that is there now, so that run C, which creates
    a new one, is refused. Before, B held a lock on a removed file and C got in as well."""
    import fcntl

    out = tmp_path / "p.json"
    a, b, c = [], [], []
    cli._lock(out, "--out", str(out), a)
    real = fcntl.flock
    first = {"call": True}

    def flock(fd, op):  # A ends just after B's open, before B's flock
        if first["call"]:
            first["call"] = False
            cli._release(a)
        return real(fd, op)

    monkeypatch.setattr(fcntl, "flock", flock)
    cli._lock(out, "--out", str(out), b)
    monkeypatch.setattr(fcntl, "flock", real)
    try:
        with pytest.raises(ValueError, match="another blurnav run is writing it"):
            cli._lock(out, "--out", str(out), c)
        assert c == []
    finally:
        cli._release(b)


def test_a_lock_file_that_is_a_symlink_is_refused(tmp_path):
    out = tmp_path / "p.json"
    (tmp_path / ".p.json.lock").symlink_to(tmp_path / "elsewhere")
    with pytest.raises(ValueError, match="cannot lock .*: it is a symbolic link"):
        cli._lock(out, "--out", str(out), [])
    assert not (tmp_path / "elsewhere").exists()


SCENARIO = """name = "{name}"
timeout_s = 60.0
start = [1.0, 0.0, 0.0]
waypoints = {waypoints}
walls = [[[0.0, -1.0], [10.0, -1.0]]]
mapped = {mapped}
leaving_map_fails = false
"""


@pytest.mark.parametrize(
    "name, waypoints, mapped, message",
    [
        ("nine", [[i, 0.0] for i in range(2, 11)], [[0.0, -1.0, 10.0, 1.0]], "at most 8"),
        ("far", [[9.0, 0.0]], [[0.0, -1.0, 40.0, 1.0]], "beyond CAM_OBS's map range"),
    ],
)
def test_hil_refuses_a_scenario_the_protocol_cannot_carry(
    tmp_path, capsys, name, waypoints, mapped, message
):
    """Both ran to 0 % success with exit 0 before: the mission never started (9 waypoints), or
    the camera node dropped every observation (a map beyond +-32 m). `eval` still runs them."""
    sc = tmp_path / f"{name}.toml"
    sc.write_text(SCENARIO.format(name=name, waypoints=waypoints, mapped=mapped))
    fixture = os.path.join(os.path.dirname(__file__), "data", "clusters_fixture.json")
    code, err = _run(capsys, "hil", "--policy", f"clusters:{fixture}", "--scenario", str(sc))
    assert code == 2 and message in err and err.count("\n") == 1
    code, _ = _run(
        capsys, "eval", "--policy", "constant:1", "--scenario", str(sc), "--episodes", "2"
    )
    assert code == 0


def test_hil_reports_every_nodes_refused_frames(capsys):
    import json

    fixture = os.path.join(os.path.dirname(__file__), "data", "clusters_fixture.json")
    argv = ["hil", "--policy", f"clusters:{fixture}", "--episodes", "2", "--loss", "0.05"]
    assert cli.main([*argv, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc["refused_by_node"]) == {"motor_l", "motor_r", "camera", "mission"}
    assert all("stale" in v for v in doc["refused_by_node"].values())
    # the frames the controller took apart from its faults: a count of frames is not a fault
    assert "rx_frames" not in doc["controller_faults"] and doc["controller_rx_frames"] > 0


def test_a_hil_log_is_opened_only_once_the_setup_has_succeeded(tmp_path, capsys):
    log = tmp_path / "run.asc"
    log.write_text("the old log\n")
    fixture = os.path.join(os.path.dirname(__file__), "data", "clusters_fixture.json")
    code, err = _run(
        capsys,
        "hil",
        "--policy",
        f"clusters:{fixture}",
        "--episodes",
        "1",
        "--log",
        str(log),
        "--interface",
        "socketcan",
        "--channel",
        "nosuchcan0",
    )
    assert code == 2 and "cannot open CAN bus" in err
    assert log.read_text() == "the old log\n"
