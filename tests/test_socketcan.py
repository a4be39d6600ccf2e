"""HIL on a kernel CAN bus (SocketCAN, vcan0): the same episodes as on python-can's virtual bus,
and the C SocketCAN program as the controller node. They need vcan0, which this build machine's
kernel lacks: `make socketcan` runs them in a Linux guest (tools/guest.py)."""

import os
import signal
import threading
import time
from pathlib import Path

import can
import pytest

from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.sim.can_nodes import SyncMaster
from blurnav.trainer.hil import run_hil_episode
from tools.socketcan import FIXTURE, NAV_IDS, ProgramController, program_path

VCAN = Path("/sys/class/net/vcan0").exists()
pytestmark = [
    pytest.mark.socketcan,
    pytest.mark.skipif(not VCAN, reason="no vcan0: this kernel has no SocketCAN (make socketcan)"),
]
SEEDS = (1, 2, 3)
WINDOW_MS = 100
"""The program's sync window: it commands this long after each SYNC. A robot at 10 Hz has
100 ms per tick; under emulation the simulated devices need most of it to answer a SYNC."""


@pytest.fixture(scope="module")
def fixture_policy():
    return ClusterPolicy.load(FIXTURE)


def _frames(path: Path) -> list[tuple[int, bytes]]:
    return [(m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(path))]


@pytest.mark.parametrize("seed", SEEDS)
def test_hil_over_socketcan_is_the_virtual_bus_episode_frame_for_frame(cfg, hallway, fixture_policy,
                                                                       seed, tmp_path):  # fmt: skip
    runs = {}
    for interface, channel in (("virtual", None), ("socketcan", "vcan0")):
        log = tmp_path / f"{interface}.asc"
        r = run_hil_episode(
            cfg, hallway, fixture_policy, seed, interface=interface, channel=channel, log_path=log,
            sync_seed=seed,  # the same epoch and Tick offset on both buses: the same frames
        )  # fmt: skip
        runs[interface] = (r, _frames(log))
    (v, v_frames), (s, s_frames) = runs["virtual"], runs["socketcan"]
    assert s.success and (s.outcome, s.time_s, s.ticks, s.stops) == (
        v.outcome, v.time_s, v.ticks, v.stops,
    )  # fmt: skip
    assert s_frames == v_frames  # the same frames, in the same order
    assert s.link.frames == v.link.frames == len(v_frames)
    assert s.link.controller == v.link.controller


ATTEMPTS = 3
"""Runs of the program's episode allowed for one without a timing miss. Under emulation the
simulated devices sometimes answer a SYNC after the program's window has closed; the program
then ticks without that frame, as a robot would, and its frames differ from then on for a
reason that is not the code. Each run's misses are counted (ProgramController.late_frames)."""


STALL_EVERY, STALL_S = 10, 0.25
"""Every STALL_EVERY-th tick of a stalled run the program is stopped (SIGSTOP) 20 ms after the
SYNC, before the devices' answers reach it, and continued (SIGCONT) STALL_S later, past the end
of its window: a program the scheduler runs late, with the window's frames waiting unread."""


def _program_episode(cfg, hallway, fixture_policy, exe, stall: bool):
    seen: dict[str, ProgramController] = {}
    frames: list[list[bytes]] = []
    sync = SyncMaster.sync

    def controller(bus):
        seen["c"] = ProgramController(bus, exe, "vcan0", WINDOW_MS)
        return seen["c"]

    def stalling_sync(self, tick):
        sync(self, tick)  # then the devices answer, while the program is stopped
        if tick % STALL_EVERY == 3:
            time.sleep(0.02)
            pid = seen["c"].proc.pid
            os.kill(pid, signal.SIGSTOP)
            threading.Timer(STALL_S, os.kill, (pid, signal.SIGCONT)).start()

    with pytest.MonkeyPatch.context() as mp:
        if stall:
            mp.setattr(SyncMaster, "sync", stalling_sync)
        r = run_hil_episode(
            cfg, hallway, fixture_policy, 1, interface="socketcan", channel="vcan0",
            controller=controller, sync_seed=1,
            on_tick=lambda k, n: frames.append([bytes(m.data) for m in n["nav"].sent]),
        )  # fmt: skip
    return r, seen["c"], frames


@pytest.mark.parametrize("stall", [False, True], ids=["on_time", "scheduled_late"])
def test_the_c_socketcan_program_drives_the_robot_to_the_goal(cfg, hallway, fixture_policy, stall):
    """The program (runtime_c/linux/nav_socketcan.c, float build) as the controller on vcan0,
    against the simulated devices: it reaches the goal, commands only after its timer (WINDOW_MS
    after each SYNC), and, in a run where no device frame came after its window (up to ATTEMPTS
    runs), sends the frames the same C runtime in process (float) sends on the virtual bus, tick
    for tick. Stalled (`scheduled_late`: stopped past its window's end on every STALL_EVERY-th
    tick), it still ticks on every frame that came within the window."""
    exe = program_path()
    if not exe.exists():
        pytest.fail(f"{exe} is not built: run python -m tools.socketcan prepare first")
    host: list[list[bytes]] = []
    h = run_hil_episode(
        cfg, hallway, fixture_policy, 1, double=False, sync_seed=1,
        on_tick=lambda k, n: host.append([bytes(m.data) for m in n["nav"].sent]),
    )  # fmt: skip
    misses = []
    for _ in range(ATTEMPTS):
        r, c, program_frames = _program_episode(cfg, hallway, fixture_policy, exe, stall)
        assert r.success, r
        lat = c.latencies_ms
        assert len(lat) == len(NAV_IDS) * r.ticks
        assert min(lat) >= WINDOW_MS, f"a command came {min(lat):.1f} ms after its SYNC"
        if stall:  # the stalled ticks were answered after the stop, not in time
            late = sorted(lat)[-len(NAV_IDS) * (r.ticks // STALL_EVERY) :]
            assert min(late) >= 1e3 * (STALL_S + 0.02) - 1.0, "the program was not stopped"
        faults = ("RxCrcErrors", "RxSeqErrors", "ObsFramesDropped", "FeedbackFaults")
        assert {k: r.link.controller[k] for k in faults} == dict.fromkeys(faults, 0)
        if c.late_frames == 0:
            break
        misses.append(c.late_frames)
    else:
        pytest.fail(f"every run had device frames after the program's window: {misses}")
    assert (h.outcome, h.ticks) == (r.outcome, r.ticks)
    same = sum(a == b for a, b in zip(program_frames, host, strict=True))
    assert same == len(host), (
        f"{same} of {len(host)} ticks with the same controller frames, in a run with no frame "
        f"after the window (earlier runs' late frames: {misses})"
    )
