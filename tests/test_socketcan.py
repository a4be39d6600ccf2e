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

from blurnav.runtime_py.can_node import CanControllerNode
from blurnav.sim.can_nodes import SyncMaster
from blurnav.trainer.hil import run_hil_episode
from tools.socketcan import CHANNEL, NAV_IDS, ProgramController, program_path

VCAN = Path(f"/sys/class/net/{CHANNEL}").exists()
pytestmark = [
    pytest.mark.socketcan,
    pytest.mark.skipif(not VCAN, reason=f"no {CHANNEL}: no SocketCAN here (make socketcan)"),
]
SEEDS = (1, 2, 3)
WINDOW_MS = 500
"""The program's longest sync window. It ends a window as soon as the node has the tick's frames
(both wheels' feedback and the camera's frame end), so a tick lasts as long as the devices take
to answer; the deadline is for frames that never come. Under emulation, with the machine's cores
busy with other work, the simulated devices take up to a few hundred ms of the guest's clock to
answer a SYNC: the deadline leaves them that."""


def _frames(path: Path) -> list[tuple[int, bytes]]:
    return [(m.arbitration_id, bytes(m.data)) for m in can.LogReader(str(path))]


@pytest.mark.parametrize("seed", SEEDS)
def test_hil_over_socketcan_is_the_virtual_bus_episode_frame_for_frame(cfg, hallway, fixture_policy,
                                                                       seed, tmp_path):  # fmt: skip
    runs = {}
    for interface, channel in (("virtual", None), ("socketcan", CHANNEL)):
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


STALL_EVERY, STALL_S = 10, 0.6
"""Every STALL_EVERY-th tick of a stalled run the program is stopped (SIGSTOP) 20 ms after the
SYNC, before the devices' answers reach it, and continued (SIGCONT) STALL_S later, past the end
of its window: a program the scheduler runs late, with the window's frames waiting unread."""


def _program_episode(cfg, hallway, fixture_policy, exe, stall: bool, log_path: Path):
    seen: dict[str, ProgramController] = {}
    frames: list[list[bytes]] = []
    sync = SyncMaster.sync

    def controller(bus):
        seen["c"] = ProgramController(bus, exe, CHANNEL, WINDOW_MS, log_path=log_path)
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
            cfg, hallway, fixture_policy, 1, interface="socketcan", channel=CHANNEL,
            controller=controller, sync_seed=1,
            on_tick=lambda k, n: frames.append([bytes(m.data) for m in n["nav"].sent]),
        )  # fmt: skip
    return r, seen["c"], frames


@pytest.mark.parametrize("stall", [False, True], ids=["on_time", "scheduled_late"])
def test_the_c_socketcan_program_drives_the_robot_to_the_goal(cfg, hallway, fixture_policy, stall,
                                                              tmp_path, idle_bus):  # fmt: skip
    """The program (runtime_c/linux/nav_socketcan.c, float build) as the controller on the
    kernel bus, against the simulated devices. It reaches the goal with no refused frame and no
    feedback fault. By the kernel's receive stamps (the guest's clock), each of its ticks took
    only frames stamped within WINDOW_MS of the tick's SYNC, and a window it ended before that
    deadline held both wheels' feedback and the camera's frame end. The same C runtime in process
    (float build), given the frames in the order the program took them (its log), sends what
    the program sent, tick for tick: however late the devices answered. Stalled
    (`scheduled_late`: stopped past its window's end every STALL_EVERY-th tick), those ticks are
    answered after the stop, on the frames stamped within their windows."""
    exe = program_path()
    if not exe.exists():
        pytest.fail(f"{exe} is not built: run python -m tools.socketcan prepare first")
    r, c, program_frames = _program_episode(
        cfg, hallway, fixture_policy, exe, stall, tmp_path / "program.log"
    )
    assert r.success, r
    faults = ("RxCrcErrors", "RxSeqErrors", "ObsFramesDropped", "FeedbackFaults")
    assert {k: r.link.controller[k] for k in faults} == dict.fromkeys(faults, 0)
    ticks = c.windows()
    sent = [[bytes(m.data) for m in w.sent] for w in ticks]
    assert sent == program_frames  # what it logged is what this socket saw, tick for tick
    early = 0
    for k, w in enumerate(ticks):
        deadline = w.sync.timestamp + WINDOW_MS / 1e3
        late = [m for m in w.taken if m.timestamp > deadline + 1e-6]  # the log's stamps are us
        assert not late, f"tick {k} took frames stamped after its window: {late}"
        if w.sent[0].timestamp < deadline:
            early += 1
            assert {0x181, 0x182, 0x202} <= {m.arbitration_id for m in w.taken}, k
    assert early > len(ticks) // 2  # most windows end when the frames are in, not at a timer
    if stall:  # the stalled ticks were answered after the stop, not in time
        late = sorted(c.latencies_ms)[-len(NAV_IDS) * (r.ticks // STALL_EVERY) :]
        assert min(late) >= 1e3 * (STALL_S + 0.02) - 1.0, "the program was not stopped"
    node = CanControllerNode(idle_bus, cfg, fixture_policy, double=False)
    replayed = []
    for w in ticks:
        for m in [*w.between, w.sync, *w.taken]:
            node.receive(m)
        replayed.append([bytes(m.data) for m in node.tick()])
    same = sum(a == b for a, b in zip(replayed, sent, strict=True))
    between = sum(len(w.between) for w in ticks)
    assert same == len(sent), (
        f"{same} of {len(sent)} ticks with the program's frames ({between} frames came after "
        "the window they answered)"
    )
