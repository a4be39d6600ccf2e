"""Hardware-in-the-loop: the simulated robot's CAN devices (sim.can_nodes) and the controller
node (the C runtime, runtime_py.can_node) on one CAN bus, lock-step on SYNC.

One tick: the world is sensed; SYNC; the encoders and the camera answer it; the controller's
sync window ends and it sends its commands; the motor drivers apply them (or brake, when their
watchdog has expired) for one world step. The controller sees nothing but frames.

`blurnav hil --policy clusters:PATH` runs it; the default bus is python-can's `virtual`
(in-process). Faults are injected on the sending side of chosen nodes (`FaultyBus`).
"""

import math
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import can
import numpy as np

from runtime_py.artifact import load_artifact
from runtime_py.can_node import CanControllerNode
from runtime_py.clusters import CLUSTER_FORMAT, CLUSTER_VERSION
from sim.can_nodes import CameraNode, MissionNode, MotorDriverNode, SyncMaster
from sim.scenario import Scenario
from trainer.cgen import policy_header, write_header
from trainer.config import Config
from trainer.episode import make_world

__all__ = ["FaultyBus", "HilResult", "frame_bits", "header_for", "run_hil_episode"]

ROOT = Path(__file__).resolve().parent.parent


def header_for(clusters_path: str | Path) -> Path:
    """The generated policy header of a cluster artifact, cached under build/hil/ by its hash."""
    doc = load_artifact(clusters_path, CLUSTER_FORMAT, CLUSTER_VERSION)
    out = ROOT / "build" / "hil" / doc["sha256"][:16] / "nav_policy_data.h"
    if not out.exists():
        text = policy_header(doc, f"blurnav hil --policy clusters:{clusters_path}")
        write_header(text, out)
    return out


def frame_bits(dlc: int, stuffing: bool = False) -> int:
    """Bits on the wire of a classic CAN frame with an 11-bit ID: 44 + 8 DLC + 3 interframe;
    with stuffing, the worst case adds one bit per 4 of the 34 + 8 DLC stuffed bits."""
    bits = 47 + 8 * dlc
    if stuffing:
        bits += (34 + 8 * dlc - 1) // 4
    return bits


class FaultyBus:
    """A node's bus with faults on what it sends: `loss` (probability a frame is dropped),
    `delay` (probability it is held back one tick), `mutate` (a function msg -> msg or None
    applied to each frame), `silent` (send nothing). Receiving is untouched."""

    def __init__(self, bus: can.BusABC, rng: np.random.Generator, loss=0.0, delay=0.0, mutate=None):
        self.bus, self.rng = bus, rng
        self.loss, self.delay, self.mutate = loss, delay, mutate
        self.silent = False
        self.held: list[can.Message] = []
        self.dropped = self.delayed = 0

    def send(self, msg: can.Message, timeout=None) -> None:
        if self.silent:
            return
        if self.mutate is not None:
            msg = self.mutate(msg)
            if msg is None:
                return
        u = self.rng.random(2)
        if u[0] < self.loss:
            self.dropped += 1
            return
        if u[1] < self.delay:
            self.delayed += 1
            self.held.append(msg)
            return
        self.bus.send(msg, timeout)

    def release(self) -> None:
        """Send what was held back (called once per tick)."""
        held, self.held = self.held, []
        for m in held:
            self.bus.send(m)

    def recv(self, timeout=None):
        return self.bus.recv(timeout)

    def shutdown(self) -> None:
        self.bus.shutdown()


class FirmwareController:
    """The controller node as firmware on QEMU's MPS2-AN386: the image's UART0 speaks SLCAN on a
    loopback TCP port, and python-can's `slcan` interface bridges it to the HIL bus. Same
    interface as CanControllerNode (poll, tick, sent, mode); the fault counters come from the
    node's NAV_STATUS frames. The firmware closes its sync window at the camera's CAM_FRAME_END,
    so the bridge passes each tick's frames with that marker last."""

    def __init__(self, bus: can.BusABC, elf: Path, timeout_s: float = 30.0):
        import socket
        import subprocess

        from runtime_py.can_protocol import Codec

        self.bus, self.codec, self.timeout_s = bus, Codec(), timeout_s
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        cmd = [
            "qemu-system-arm",
            "-M",
            "mps2-an386",
            "-display",
            "none",
            "-monitor",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
            "-serial",
            f"tcp:127.0.0.1:{port},server=on,wait=on",
            "-kernel",
            str(elf),
        ]
        self.qemu = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.link = can.Bus(
                    interface="slcan",
                    channel=f"socket://127.0.0.1:{port}",
                    bitrate=500000,
                    sleep_after_open=0,
                )
                break
            except can.CanError:
                if time.monotonic() > deadline or self.qemu.poll() is not None:
                    self.qemu.kill()
                    raise RuntimeError(f"QEMU's UART on port {port} never answered") from None
                time.sleep(0.05)
        self.pending: list[can.Message] = []
        self.sent: list[can.Message] = []
        self.status: dict = {"Mode": 0}

    def poll(self) -> int:
        n = 0
        while (msg := self.bus.recv(timeout=0)) is not None:
            self.pending.append(msg)
            n += 1
        return n

    def tick(self) -> list[can.Message]:
        frames = [m for m in self.pending if m.arbitration_id != 0x202]
        ends = [m for m in self.pending if m.arbitration_id == 0x202]
        self.pending = []
        if not ends:
            raise RuntimeError("the firmware closes its sync window at CAM_FRAME_END; none came")
        for m in frames + ends:
            self.link.send(m)
        out: list[can.Message] = []
        deadline = time.monotonic() + self.timeout_s
        while len(out) < 4:
            m = self.link.recv(timeout=0.5)
            if m is not None:
                out.append(m)
            elif time.monotonic() > deadline or self.qemu.poll() is not None:
                raise RuntimeError("the firmware did not answer the sync window")
        for m in out:
            self.bus.send(m)
        self.sent = out
        _, self.status = self.codec.decode(out[3])
        return out

    @property
    def mode(self) -> str:
        from runtime_py.can_node import MODES

        return MODES.get(int(self.status["Mode"]), str(self.status["Mode"]))

    @property
    def counters(self):
        return {k: int(v) for k, v in self.status.items() if k.startswith(("Rx", "Obs", "Feed"))}

    def close(self) -> int:
        """Close the link (the firmware then exits); returns QEMU's exit code."""
        self.link.shutdown()
        try:
            return self.qemu.wait(timeout=self.timeout_s)
        except Exception:
            self.qemu.kill()
            raise


@dataclass
class HilResult:
    seed: int
    success: bool
    outcome: str
    time_s: float
    ticks: int
    stops: int
    frames: int
    """Frames sent on the bus during the run."""
    bits: int
    """Their bits on the wire without stuffing (see frame_bits)."""
    bits_stuffed: int
    """Worst case with bit stuffing."""
    controller: dict = field(default_factory=dict)
    """The controller's fault counters at the end."""
    refused: dict = field(default_factory=dict)
    """Frames refused by the simulated devices, by reason."""
    braking_ticks: int = 0
    """Ticks in which at least one motor driver's watchdog braked."""
    wall_s: float = 0.0


class _Recorder(can.Listener):
    """Counts every frame on the bus and optionally logs it with the simulated time."""

    def __init__(self, log: can.Listener | None):
        self.log, self.now = log, 0.0
        self.frames = self.bits = self.bits_stuffed = 0

    def on_message_received(self, msg: can.Message) -> None:
        self.frames += 1
        self.bits += frame_bits(len(msg.data))
        self.bits_stuffed += frame_bits(len(msg.data), True)
        if self.log is not None:
            m = can.Message(
                timestamp=self.now,
                arbitration_id=msg.arbitration_id,
                data=msg.data,
                is_extended_id=msg.is_extended_id,
                channel=0,
            )
            self.log.on_message_received(m)


def _open(interface: str, channel: str) -> can.BusABC:
    """A python-can bus, or one clear line (ValueError) on why it cannot be opened."""
    kw = {"receive_own_messages": False} if interface == "virtual" else {}
    try:
        return can.Bus(interface=interface, channel=channel, **kw)
    except (can.CanError, OSError) as e:
        hint = ""
        if interface == "socketcan" and getattr(e, "errno", None) == 97:  # EAFNOSUPPORT
            hint = " (this kernel has no SocketCAN)"
        raise ValueError(f"cannot open CAN bus {interface}:{channel}{hint}: {e}") from None


def _close(buses: dict, log) -> None:
    for b in buses.values():
        b.shutdown()
    if log is not None:
        log.stop()


def run_hil_episode(
    cfg: Config,
    scenario: Scenario,
    header: Path,
    seed: int,
    interface: str = "virtual",
    channel: str | None = None,
    faults: dict | None = None,
    log_path: str | Path | None = None,
    on_tick=None,
    double: bool = True,
    firmware: Path | None = None,
) -> HilResult:
    """One episode with the C controller node on a CAN bus. `faults` maps a node name
    ('nav', 'motor_l', 'motor_r', 'camera', 'mission', 'sync') to FaultyBus keyword arguments;
    the fault draws come from their own stream of `seed`. `on_tick(k, nodes)` is called after
    each tick (tests use it to cut a link or inspect the nodes). With `firmware` (an ELF of
    trainer.firmware), the controller is that image on the emulated MCU instead of the C
    runtime in process."""
    wall0 = time.perf_counter()
    if channel is None:
        channel = f"blurnav-hil-{uuid.uuid4().hex}" if interface == "virtual" else "vcan0"
    world = make_world(cfg, scenario, seed)
    fault_rng = np.random.default_rng([seed, 0xCA])
    names = ("sync", "motor_l", "motor_r", "camera", "mission", "nav", "monitor")
    for n in faults or {}:
        if n not in names[:-1]:
            raise ValueError(f"unknown node {n!r} for faults; one of {names[:-1]}")
    log = can.Logger(str(log_path)) if log_path is not None else None
    buses, faulty = {}, {}
    try:  # a setup that fails (a bus that cannot open, a bad fault) closes what it opened
        for n in names:
            buses[n] = _open(interface, channel)
        for n, kw in (faults or {}).items():
            faulty[n] = buses[n] = FaultyBus(buses[n], fault_rng, **kw)
        sync = SyncMaster(buses["sync"])
        motors = [
            MotorDriverNode(buses["motor_l"], "L", cfg.can, cfg.world.dt),
            MotorDriverNode(buses["motor_r"], "R", cfg.can, cfg.world.dt),
        ]
        camera = CameraNode(buses["camera"])
        mission = MissionNode(buses["mission"], scenario.start, scenario.waypoints)
        if firmware is not None:
            nav = FirmwareController(buses["nav"], Path(firmware))
        else:
            nav = CanControllerNode(buses["nav"], cfg, header, double)
    except BaseException:
        _close(buses, log)
        raise
    rec = _Recorder(log)
    devices = [*motors, camera, mission]
    nodes = {
        "sync": sync,
        "motor_l": motors[0],
        "motor_r": motors[1],
        "camera": camera,
        "mission": mission,
        "nav": nav,
        "world": world,
    }
    monitor = buses["monitor"]

    def settle():
        """Deliver until the bus is quiet: every node, in a fixed order. On the virtual bus a
        frame is in the receivers' queues when send returns; on a kernel bus, quiet means no
        frame for 20 ms."""
        quiet_since = None
        while True:
            moved = nav.poll()
            for d in devices:
                moved += d.poll()
            while (m := monitor.recv(timeout=0)) is not None:
                rec.on_message_received(m)
                moved += 1
            if moved:
                quiet_since = None
            elif interface == "virtual":
                return
            elif quiet_since is None:
                quiet_since = time.monotonic()
            elif time.monotonic() - quiet_since > 0.02:
                return
            else:
                time.sleep(0.001)

    max_ticks = math.ceil(scenario.timeout_s / cfg.world.dt)
    outcome, ticks, braking = "timeout", 0, 0
    try:
        while ticks < max_ticks:
            r = world.sense()
            rec.now = r.t
            for f in faulty.values():
                f.release()
            for m, travel in zip(motors, r.odometry, strict=True):
                m.advance(travel, r.t)
            camera.set_frame(r.observation.rows)
            sync.sync(ticks)
            settle()
            nav.tick()
            settle()
            braking += any(m.braking for m in motors)
            world.step(motors[0].wheel_speed(), motors[1].wheel_speed())
            if on_tick is not None:
                on_tick(ticks, nodes)
            ticks += 1
            if (end := world.ended()) is not None:
                outcome = end
                break
    finally:
        if firmware is not None:
            code = nav.close()
            if code != 0:
                raise RuntimeError(f"the firmware exited with {code}")
        _close(buses, log)
    refused: dict[str, int] = {}
    for d in devices:
        for k, v in d.refused.counts.items():
            refused[k] = refused.get(k, 0) + v
    return HilResult(
        seed=seed,
        success=outcome == "goal",
        outcome=outcome,
        time_s=world.t,
        ticks=ticks,
        stops=world.stops,
        frames=rec.frames,
        bits=rec.bits,
        bits_stuffed=rec.bits_stuffed,
        controller=nav.counters if firmware is not None else vars(nav.counters),
        refused=refused,
        braking_ticks=braking,
        wall_s=time.perf_counter() - wall0,
    )
