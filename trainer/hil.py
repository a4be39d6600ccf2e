"""Hardware-in-the-loop: the simulated robot's CAN devices (sim.can_nodes) and the controller
node (the C runtime, blurnav.runtime_py.can_node) on one CAN bus, lock-step on SYNC.

One tick: the world is sensed; SYNC; the encoders and the camera answer it; the controller's
sync window ends and it sends its commands; the motor drivers apply them (or brake, when their
watchdog has expired) for one world step. The controller sees nothing but frames.

`blurnav hil --policy clusters:PATH` runs it; the default bus is python-can's `virtual`
(in-process). Faults are injected on the sending side of chosen nodes (`FaultyBus`).
"""

import random
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can
import numpy as np

from blurnav.protocol.codec import Codec
from blurnav.protocol.params import Cia402Params
from blurnav.runtime_py.can_node import CanControllerNode
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.sim.can_nodes import CameraNode, MissionNode, MotorDriverNode, SyncMaster
from blurnav.sim.cia402 import Cia402Drive, SimClockNetwork
from blurnav.sim.scenario import Scenario, leg_rooms
from blurnav.sim.world import Readings
from blurnav.trainer.config import Config
from blurnav.trainer.errors import HilError
from blurnav.trainer.loop import Episode, EpisodeResult

__all__ = ["CanTransport", "FaultyBus", "LinkStats", "frame_bits", "run_hil_episode"]

ROOT = Path(__file__).resolve().parent.parent


def check_fits_protocol(scenario: Scenario) -> None:
    """Refuse, with one line, a scenario the CAN protocol cannot carry (its limits are the DBC's
    signal ranges): more waypoints than WAYPOINT.Index counts, a start or waypoint outside
    MISSION_START/WAYPOINT's range, a mapped area (where the landmarks lie) outside CAM_OBS's
    map range. Such a run would otherwise never start its mission, or lose every observation."""
    codec = Codec()

    def rng(msg: str, sig: str) -> tuple[float, float]:
        s = codec.message(msg).get_signal_by_name(sig)
        return float(s.minimum), float(s.maximum)

    n_max = int(rng("WAYPOINT", "Index")[1]) + 1
    if len(scenario.waypoints) > n_max:
        raise ValueError(
            f"scenario {scenario.name!r} has {len(scenario.waypoints)} waypoints; the CAN mission "
            f"carries at most {n_max} (WAYPOINT.Index)"
        )
    for what, msg, pts in (
        ("start", "MISSION_START", [scenario.start[:2]]),
        ("waypoint", "WAYPOINT", scenario.waypoints),
    ):
        lo, hi = rng(msg, "X")
        for x, y in pts:
            if not (lo <= x <= hi and lo <= y <= hi):
                raise ValueError(
                    f"scenario {scenario.name!r}: {what} ({x:g}, {y:g}) is outside {msg}'s "
                    f"range [{lo:g}, {hi:g}] m"
                )
    lo, hi = rng("CAM_OBS", "MapX")
    for x0, y0, x1, y1 in scenario.mapped:
        if min(x0, y0) < lo or max(x1, y1) > hi:
            raise ValueError(
                f"scenario {scenario.name!r}: the mapped area ({x0:g}, {y0:g})..({x1:g}, {y1:g}) "
                f"reaches beyond CAM_OBS's map range [{lo:g}, {hi:g}] m: its landmarks could not "
                "be sent"
            )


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


@dataclass
class LinkStats:
    """What one episode's CAN link carried and counted (EpisodeResult.link of a HIL run)."""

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
    injected: dict = field(default_factory=dict)
    """The faults injected on each faulty node's sends: {node: {"dropped": n, "delayed": n}}."""
    refused_by_node: dict = field(default_factory=dict)
    """`refused` per simulated device: {node: {reason: n}}."""
    wall_s: float = 0.0
    """Wall-clock time of the episode, s."""
    drives: dict = field(default_factory=dict)
    """With CiA 402 drives: the controller's CiA 402 counters ("master") and, per drive ("L",
    "R"), its refused frames, the EMCY codes it sent and its final state."""


class _Recorder(can.Listener):
    """Counts every frame on the bus and optionally logs it with the simulated time."""

    def __init__(self, log: can.Listener | None):
        self.log, self.now = log, 0.0
        self.frames = self.bits = self.bits_stuffed = 0
        self.captured: list[tuple[float, int, bytes]] | None = None
        """With capture on: every frame as (simulated time, CAN ID, data)."""

    def on_message_received(self, msg: can.Message) -> None:
        self.frames += 1
        if self.captured is not None:
            self.captured.append((self.now, msg.arbitration_id, bytes(msg.data)))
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


class CanTransport:
    """The loop's transport over CAN (trainer.loop.Transport): each tick the simulated devices
    publish the readings, SYNC opens the controller's sync window, and the controller's
    commands reach the motor drivers, whose wheel speeds the world applies. `controller(bus)`
    makes the controller node (default: the C runtime in process, CanControllerNode).

    With `drives` (a Cia402Params) the wheels are CiA 402 drives on the canopen stack
    (sim.cia402) and the controller uses its CiA 402 profile; before the first tick the drives
    are brought up (NMT start, the state machine to operation enabled) in SYNC cycles of their
    own, as a robot powers its drives before it takes a mission.

    `sync_seed` seeds the SYNC master's epoch and Tick offset (sim.can_nodes.SyncMaster);
    None, the default, draws them from the operating system as a master's power-up does, so no
    frame of one run is valid in another. The episode's outcome does not depend on them; an
    integer makes two runs' frames equal byte for byte."""

    BRING_UP_CYCLES = 60  # commissioning (31 SDO writes, one per tick) and enabling

    def __init__(
        self,
        cfg: Config,
        scenario: Scenario,
        policy: ClusterPolicy,
        seed: int,
        interface: str = "virtual",
        channel: str | None = None,
        faults: dict | None = None,
        log_path: str | Path | None = None,
        double: bool = True,
        controller: Callable[[can.BusABC], Any] | None = None,
        drives: Cia402Params | None = None,
        sync_seed: int | None = None,
    ):
        self.wall0 = time.perf_counter()
        self.dt = cfg.world.dt
        check_fits_protocol(scenario)
        if channel is None:
            channel = f"blurnav-hil-{uuid.uuid4().hex}" if interface == "virtual" else "vcan0"
        self.interface = interface
        fault_rng = np.random.default_rng([seed, 0xCA])
        names = ("sync", "motor_l", "motor_r", "camera", "mission", "nav", "monitor")
        for n in faults or {}:
            if n not in names[:-1]:
                raise ValueError(f"unknown node {n!r} for faults; one of {names[:-1]}")
        self.log = None  # opened once the setup has succeeded: a failed setup keeps an old log
        self.buses: dict = {}
        self.faulty: dict = {}
        try:  # a setup that fails (a bus that cannot open, a bad fault) closes what it opened
            for n in names:
                self.buses[n] = _open(interface, channel)
            for n, kw in (faults or {}).items():
                self.faulty[n] = self.buses[n] = FaultyBus(self.buses[n], fault_rng, **kw)
            rng = None if sync_seed is None else random.Random(sync_seed)
            overflow = None if drives is None else drives.sync_overflow  # CiA 301's SYNC
            self.sync = SyncMaster(self.buses["sync"], rng, overflow)
            if drives is None:
                self.motors = [
                    MotorDriverNode(self.buses["motor_l"], "L", cfg.can, cfg.world.dt),
                    MotorDriverNode(self.buses["motor_r"], "R", cfg.can, cfg.world.dt),
                ]
            else:
                self.motors = [
                    Cia402Drive(SimClockNetwork(self.buses["motor_l"]), "L", drives),
                    Cia402Drive(SimClockNetwork(self.buses["motor_r"]), "R", drives),
                ]
            self.camera = CameraNode(self.buses["camera"])
            rooms = leg_rooms(scenario, cfg.world.lost_margin)
            self.mission = MissionNode(
                self.buses["mission"], scenario.start, scenario.waypoints, rooms
            )
            if controller is not None:
                self.nav = controller(self.buses["nav"])
            else:
                self.nav = CanControllerNode(self.buses["nav"], cfg, policy, double, drives=drives)
        except BaseException:
            _close(self.buses, self.log)
            raise
        self.rec = _Recorder(None)
        # every node reads its bus each settle, the SYNC master too (it only discards what it
        # reads): a bus nobody reads queues every frame of the run
        self.devices = [*self.motors, self.camera, self.mission, self.sync]
        self.nodes = {
            "sync": self.sync,
            "motor_l": self.motors[0],
            "motor_r": self.motors[1],
            "camera": self.camera,
            "mission": self.mission,
            "nav": self.nav,
        }
        self.braking = 0
        self.clock0 = 0.0  # the drives' clock runs ahead of the episode's by the bring-up
        self.bring_up_counters: dict = {}  # the CiA 402 master's counters at the episode's start
        if drives is not None:
            try:
                self._bring_up()
            except BaseException:
                _close(self.buses, self.log)
                raise
        self.rec.frames = self.rec.bits = self.rec.bits_stuffed = 0  # the episode's own
        if log_path is not None:
            try:
                self.log = self.rec.log = can.Logger(str(log_path))
            except BaseException:
                _close(self.buses, None)
                raise

    def _bring_up(self) -> None:
        """SYNC cycles before the episode until both drives are operation enabled (the mission
        node stays silent: it answers only the episode's SYNCs)."""
        devices, self.devices = self.devices, [*self.motors, self.camera, self.sync]
        for i in range(self.BRING_UP_CYCLES):
            now = i * self.dt
            for m in self.motors:
                m.advance(0.0, now)
            self.sync.sync((i - self.BRING_UP_CYCLES) & 0xFFFF)
            self._settle()
            self.nav.tick()
            self._settle()
            if all(
                m.state == "OPERATION ENABLED" and m.nmt_state == "OPERATIONAL" for m in self.motors
            ):
                self.clock0 = (i + 1) * self.dt
                break
        else:
            states = ", ".join(
                f"{m.side}: {m.nmt_state} {m.state}{self._commissioning(i)}"
                for i, m in enumerate(self.motors)
            )
            raise HilError(
                f"the CiA 402 drives did not reach operation enabled in "
                f"{self.BRING_UP_CYCLES} SYNC cycles ({states})"
            )
        while self.buses["mission"].recv(timeout=0) is not None:
            pass  # the bring-up's SYNCs are not the mission's
        for m in self.motors:  # what a factory-state drive refused before it was commissioned
            m.refused.clear()
            m.emcy_sent.clear()
        master = getattr(self.nav, "cia402_counters", None)
        self.bring_up_counters = vars(master) if master is not None else {}
        self.devices = devices

    def _commissioning(self, wheel: int) -> str:
        """How far the controller got commissioning drive `wheel`, if it did not finish."""
        status = getattr(self.nav, "drive_status", None)
        if status is None:
            return ""
        s = status(wheel)
        if s["commissioned"]:
            return ""
        if s["sdo_abort"]:
            return f", commissioning write {s['sdo_next'] + 1} aborted 0x{s['sdo_abort']:08X}"
        return f", commissioning at write {s['sdo_next'] + 1} (no answer)"

    def _settle(self) -> None:
        """Deliver until the bus is quiet: every node, in a fixed order. On the virtual bus a
        frame is in the receivers' queues when send returns; on a kernel bus, quiet means no
        frame for 20 ms."""
        quiet_since = None
        monitor = self.buses["monitor"]
        while True:
            moved = self.nav.poll()
            for d in self.devices:
                moved += d.poll()
            while (m := monitor.recv(timeout=0)) is not None:
                self.rec.on_message_received(m)
                moved += 1
            if moved:
                quiet_since = None
            elif self.interface == "virtual":
                return
            elif quiet_since is None:
                quiet_since = time.monotonic()
            elif time.monotonic() - quiet_since > 0.02:
                return
            else:
                time.sleep(0.001)

    def deliver(self, r: Readings, tick: int) -> None:
        self.rec.now = r.t
        for f in self.faulty.values():
            f.release()
        for m, travel in zip(self.motors, r.odometry, strict=True):
            m.advance(travel, self.clock0 + r.t)
        self.camera.set_frame(r.observation.rows)
        self.sync.sync(tick)
        self._settle()
        return None

    def command(self, v_target: float | None) -> tuple[float, float]:
        if v_target is not None:
            raise ValueError("the CAN controller runs its own policy; it takes no v_target")
        self.nav.tick()
        self._settle()
        self.braking += any(m.braking for m in self.motors)
        return self.motors[0].wheel_speed(), self.motors[1].wheel_speed()

    def finish(self) -> LinkStats:
        try:
            if (close := getattr(self.nav, "close", None)) is not None:
                code = close()
                if code != 0:
                    raise HilError(f"the controller exited with {code}")
        finally:
            _close(self.buses, self.log)
        refused: dict[str, int] = {}
        by_node: dict[str, dict] = {}
        for name, d in self.nodes.items():
            if name in ("nav", "sync"):
                continue
            counts = d.refused if isinstance(d.refused, dict) else d.refused.counts
            by_node[name] = dict(counts)
            for k, v in counts.items():
                refused[k] = refused.get(k, 0) + v
        counters = self.nav.counters
        drives = {}
        if isinstance(self.motors[0], Cia402Drive):
            master = getattr(self.nav, "cia402_counters", None)
            total = vars(master) if master is not None else {}
            before = self.bring_up_counters
            drives = {  # the episode's own events, and the bring-up's apart
                "master": {k: v - before.get(k, 0) for k, v in total.items()},
                "bring_up": dict(before),
            }
            for m in self.motors:
                drives[m.side] = {
                    "refused": dict(m.refused),
                    "emcy": list(m.emcy_sent),
                    "state": m.state,
                    "nmt": m.nmt_state,
                }
        return LinkStats(
            frames=self.rec.frames,
            bits=self.rec.bits,
            bits_stuffed=self.rec.bits_stuffed,
            controller=counters if isinstance(counters, dict) else vars(counters),
            refused=refused,
            braking_ticks=self.braking,
            injected={
                n: {"dropped": f.dropped, "delayed": f.delayed} for n, f in self.faulty.items()
            },
            wall_s=time.perf_counter() - self.wall0,
            drives=drives,
            refused_by_node=by_node,
        )


def run_hil_episode(
    cfg: Config, scenario: Scenario, policy: ClusterPolicy, seed: int, on_tick=None, **transport
) -> EpisodeResult:
    """One episode with the C controller node, bound to the cluster `policy`, on a CAN bus:
    trainer.loop's Episode with the
    CanTransport, whose keyword arguments `transport` passes on (interface, channel, faults,
    log_path, double, controller, drives); `mcap_path` writes the episode as MCAP
    (trainer.mcap_log.write_hil_mcap). `faults` maps a node name ('nav', 'motor_l', 'motor_r',
    'camera', 'mission', 'sync') to FaultyBus keyword arguments; the fault draws come from
    their own stream of `seed`. `on_tick(k, nodes)` is called after each tick with the nodes
    and the world (tests use it to cut a link or inspect the nodes). The result's `link` is
    its LinkStats."""
    mcap = transport.pop("mcap_path", None)
    link = CanTransport(cfg, scenario, policy, seed, **transport)
    ticks: list[dict] = []
    if mcap is not None:
        link.rec.captured = []
    nav_state = getattr(link.nav, "state", None)  # the in-process C node's runtime

    def record(k, ep):
        if mcap is not None:  # the readings of tick k, the pose its command reached, the node
            r = ep.readings
            ticks.append({
                "t": r.t, "seen": r.observation.rows, "t_true": ep.world.t, "true": ep.world.pose,
                "node": nav_state() if nav_state is not None else None,
            })  # fmt: skip
        if on_tick is not None:
            on_tick(k, link.nodes | {"world": ep.world})

    hook = record if (mcap is not None or on_tick is not None) else None
    episode = Episode(cfg, scenario, seed, link, on_tick=hook)
    res = episode.run()
    if mcap is not None:
        from blurnav.trainer.mcap_log import write_hil_mcap

        write_hil_mcap(ticks, link.rec.captured, episode.world.landmarks.positions, mcap)
    return res


NODES = ("sync", "motor_l", "motor_r", "camera", "mission", "nav")
"""The bus's nodes, as `faults` names them."""


def run_hil(
    cfg: Config,
    scenario: Scenario,
    policy: ClusterPolicy,
    spec: str,
    seed: int,
    episodes: int,
    workers: int = 1,
    progress: bool = False,
    loss: float = 0.0,
    **transport,
):
    """`blurnav hil`: `episodes` HIL episodes (seeds seed..) on `workers` processes, each node's
    frames lost with probability `loss`; `transport` as run_hil_episode takes it (interface,
    channel, log_path, drives, mcap_path). Returns the evaluation summary and the document
    `--json` prints (the summary, the link's frames per tick, the controller's fault counters,
    the frames each device refused, the CiA 402 master's counters)."""
    from joblib import Parallel, delayed
    from tqdm import tqdm

    from blurnav.trainer.evaluate import summarize

    check_fits_protocol(scenario)
    interface = transport.get("interface", "virtual")
    if interface != "virtual":  # a bus that does not open is one error before any episode
        _open(interface, transport.get("channel") or "vcan0").shutdown()
    if loss:
        transport["faults"] = {n: {"loss": loss} for n in NODES}
    seeds = [seed + i for i in range(episodes)]
    run = delayed(run_hil_episode)
    jobs = (run(cfg, scenario, policy, s, **transport) for s in seeds)
    results = list(
        tqdm(
            Parallel(n_jobs=workers, return_as="generator")(jobs),
            total=len(seeds),
            desc="hil",
            disable=not progress,
        )
    )
    s = summarize(spec, scenario, seed, results)
    frames = sum(r.link.frames for r in results) / sum(r.ticks for r in results)
    drives = transport.get("drives")
    doc = s.to_json() | {
        "runtime": "hil-c",
        "motor_profile": "blurnav" if drives is None else "cia402",
        "interface": interface,
        "loss": loss,
        "frames_per_tick": round(frames, 3),
        # the node's counters: every frame it took, and the refusals and faults among them
        "controller_rx_frames": sum(r.link.controller["rx_frames"] for r in results),
        "controller_faults": {
            k: sum(r.link.controller[k] for r in results)
            for k in results[0].link.controller
            if k != "rx_frames"
        },
    }
    doc["refused_by_node"] = {
        node: {k: sum(r.link.refused_by_node[node][k] for r in results) for k in counts}
        for node, counts in results[0].link.refused_by_node.items()
    }
    if drives is not None:
        for key, part in (("drive_master", "master"), ("drive_bring_up", "bring_up")):
            counts = [r.link.drives[part] for r in results]  # the episodes', the bring-ups'
            doc[key] = {k: sum(c[k] for c in counts) for k in counts[0]}
    return s, doc
