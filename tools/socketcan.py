"""The C SocketCAN program (runtime_c/linux/nav_socketcan.c) in the HIL loop.

`build_program()` builds it (runtime_c/Makefile's `socketcan`) against the kept fixture policy
and the config's parameters (`blurnav.trainer.cgen.params_header`). `ProgramController` runs it
as the controller node of a HIL episode on a SocketCAN interface: the program reads the bus
itself, closes its sync window when the node has the tick's frames or at the latest WINDOW_MS
after each SYNC's kernel stamp, as a robot would, and writes its commands; the controller object
only watches the bus for them, and records how long after each SYNC they came (`latencies_ms`,
from the kernel's receive timestamps). The program's own log (`log_path`, candump format) says
which frames each of its ticks took: `windows()` reads it.

    python -m tools.socketcan prepare    # on the host, before `make socketcan` boots the guest

`prepare` builds what the guest would otherwise compile under emulation (the program, into
build/ where the guest's read-only view of the host finds it by the same hash) and checks that
the pip-built runtime extensions the guest's HIL tests load are current.
"""

import hashlib
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import can

from blurnav.protocol.codec import Codec
from blurnav.runtime_py.c_core import c_module
from blurnav.runtime_py.can_node import MODES
from blurnav.runtime_py.cbuild import C_DIR, ROOT
from blurnav.trainer.cgen import params_header
from blurnav.trainer.config import load_config
from tools.firmware import FIXTURE_H, FIXTURE_JSON

__all__ = [
    "CHANNEL", "FIXTURE", "NAV_IDS", "ProgramController", "Window", "build_program", "program_path",
]  # fmt: skip

CHANNEL = f"vcan{int(os.environ.get('PYTEST_XDIST_WORKER', 'gw0').removeprefix('gw'))}"
"""The kernel CAN interface of this test process: vcan0, or vcanN for pytest-xdist's worker gwN,
so that two workers' episodes never share a bus (the guest of `make socketcan` makes one per
worker; a CAN-capable host needs them too: ip link add vcan1 type vcan; ip link set up vcan1)."""
FIXTURE = FIXTURE_JSON
"""The cluster policy the program is built with (its header FIXTURE_H), as the firmware's."""
NAV_IDS = (0x101, 0x102, 0x401, 0x402)
"""The frames the controller sends each tick: MOTOR_CMD_L, MOTOR_CMD_R, NAV_POSE, NAV_STATUS."""


def _sources() -> list[Path]:
    return [C_DIR / "linux" / "nav_socketcan.c", *sorted((C_DIR / "src").glob("*.c"))]


def program_path() -> Path:
    """Where build_program() puts the program, named by the hash of everything it is built from
    (so a stale build is never found)."""
    h = hashlib.sha256(params_header(load_config()).encode() + FIXTURE_H.read_bytes())
    for p in [*_sources(), *sorted((C_DIR / "include").glob("*.h")), C_DIR / "strict.flags",
              C_DIR / "Makefile"]:  # fmt: skip
        h.update(p.read_bytes())
    return ROOT / "build" / "socketcan" / h.hexdigest()[:12] / "nav_socketcan"


def build_program(out: Path | None = None) -> Path:
    """Build the SocketCAN program with runtime_c/Makefile's `socketcan` target (strict flags,
    warnings as errors) into the folder of `out` (named nav_socketcan); returns its path."""
    exe = Path(out) if out is not None else program_path()
    if out is None and exe.exists():
        return exe
    if exe.name != "nav_socketcan":
        raise ValueError(f"{exe}: the program is called nav_socketcan")
    exe.parent.mkdir(parents=True, exist_ok=True)
    (exe.parent / "nav_params.h").write_text(params_header(load_config()))
    cmd = ["make", "-s", "-C", str(C_DIR), "socketcan", f"BUILD={exe.parent}",
           f"PARAMS={exe.parent / 'nav_params.h'}", f"POLICY={FIXTURE_H}"]  # fmt: skip
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError(f"building {exe.name} failed:\n{p.stderr}{p.stdout}")
    return exe


@dataclass
class Window:
    """One tick of the program as its log tells it: the frames it took after its last tick and
    before the SYNC that opened this window (`between`: late answers to the SYNC before, or
    frames of no tick), that SYNC, the frames the window took, and the frames it sent then."""

    between: list[can.Message] = field(default_factory=list)
    sync: can.Message | None = None
    taken: list[can.Message] = field(default_factory=list)
    sent: list[can.Message] = field(default_factory=list)


class ProgramController:
    """The controller node as the C SocketCAN program on `channel` (same interface as
    CanControllerNode: poll, tick, sent, mode, counters). `bus` is the HIL's socket for this
    node: the controller object only listens on it."""

    def __init__(
        self, bus: can.BusABC, exe: Path, channel: str = "vcan0", window_ms: int = 20,
        timeout_s: float = 10.0, log_path: Path | None = None,
    ):  # fmt: skip
        self.bus, self.codec, self.timeout_s = bus, Codec(), timeout_s
        self.window_ms, self.log_path = window_ms, log_path
        argv = [str(exe), channel, str(window_ms), *([str(log_path)] if log_path else [])]
        self.proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        time.sleep(0.2)  # the program binds its socket
        if self.proc.poll() is not None:
            err = self.proc.stderr.read().decode(errors="replace").strip()
            raise RuntimeError(f"{exe.name} exited at start ({self.proc.returncode}): {err}")
        self.sync_at: float | None = None
        self.pending: dict[int, can.Message] = {}
        self.sent: list[can.Message] = []
        self.latencies_ms: list[float] = []
        self.status: dict = {"Mode": 0}

    def poll(self) -> int:
        n = 0
        while (msg := self.bus.recv(timeout=0)) is not None:
            n += 1
            self.bus_frame(msg)
        return n

    def tick(self) -> list[can.Message]:
        """Wait for the program's frames of this tick (they follow its timer, not us)."""
        deadline = time.monotonic() + self.timeout_s
        while len(self.pending) < len(NAV_IDS):
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError(
                    f"the SocketCAN program sent {sorted(self.pending)} of {NAV_IDS} this tick"
                )
            msg = self.bus.recv(timeout=0.01)
            if msg is not None:
                self.bus_frame(msg)
        self.sent = [self.pending[i] for i in NAV_IDS]
        self.pending = {}
        _, self.status = self.codec.decode(self.sent[3])
        return self.sent

    def bus_frame(self, msg: can.Message) -> None:
        """Note a SYNC's time, or one of the program's frames and its delay after the SYNC. The
        times are the kernel's receive timestamps on this one socket (SocketCAN stamps each
        frame as it arrives), so the delay is the frames' own, not when Python polled."""
        if msg.arbitration_id == 0x80:
            self.sync_at = msg.timestamp
        elif msg.arbitration_id in NAV_IDS:
            if msg.arbitration_id not in self.pending and self.sync_at is not None:
                self.latencies_ms.append(1e3 * (msg.timestamp - self.sync_at))
            self.pending[msg.arbitration_id] = msg

    @property
    def mode(self) -> str:
        return MODES.get(int(self.status["Mode"]), str(self.status["Mode"]))

    @property
    def counters(self) -> dict:
        return {k: int(v) for k, v in self.status.items() if k.startswith(("Rx", "Obs", "Feed"))}

    def windows(self) -> list[Window]:
        """The program's ticks from its log (read after close), in order; each ends with the
        frames it sent (the program ticks only in a window a SYNC opened)."""
        if self.log_path is None:
            raise ValueError("the program was started without a log")
        ticks, w = [], Window()
        for m in can.LogReader(str(self.log_path)):
            if m.arbitration_id in NAV_IDS:
                w.sent.append(m)
                continue
            if w.sent:  # the first frame after a tick's commands starts the next tick
                ticks.append(w)
                w = Window()
            if m.arbitration_id == 0x80:
                w.between += ([w.sync] if w.sync is not None else []) + w.taken
                w.sync, w.taken = m, []
            elif w.sync is None:
                w.between.append(m)
            else:
                w.taken.append(m)
        if w.sent:
            ticks.append(w)
        return ticks

    def close(self) -> int:
        """Stop the program (it runs until killed, as on a robot); 0 if it was still running."""
        if self.proc.poll() is not None:
            return self.proc.returncode or 1
        self.proc.terminate()
        self.proc.wait(timeout=self.timeout_s)
        return 0


def prepare() -> list[Path]:
    """Build, on the host, what the guest's tests would otherwise compile under emulation."""
    modules = [Path(c_module(double=d).__file__) for d in (True, False)]  # pip-built: checked
    return [build_program(), *modules]


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args != ["prepare"]:
        print("usage: python -m tools.socketcan prepare", file=sys.stderr)
        return 2
    for p in prepare():
        print(f"ready: {p.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
