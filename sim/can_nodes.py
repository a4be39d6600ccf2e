"""The simulated robot's CAN devices for hardware-in-the-loop runs, on python-can: two motor
drivers with wheel encoders, the camera front-end, the mission (waypoint) source and the SYNC
master. They speak protocol/blurnav.dbc through blurnav.protocol.codec.

Each node reads its bus in `poll()`; the HIL scheduler (trainer.hil) calls the nodes in a fixed
order each tick, so a run is lock-step and deterministic on the virtual bus.
"""

import math
import random

import can
import numpy as np

from blurnav.protocol.codec import (
    Codec,
    E2EReceiver,
    E2ESender,
    FrameError,
    RxCounters,
    epoch_class,
)
from blurnav.protocol.params import CanParams

__all__ = ["CameraNode", "MissionNode", "MotorDriverNode", "SyncMaster"]

MAX_OBS_PER_FRAME = 8
"""CAM_OBS.Index is 0..7: the camera front-end sends the 8 nearest landmarks of a frame (the
filter fuses at most filter.max_observations of them, nearest first)."""


class _Node:
    def __init__(self, bus: can.BusABC):
        self.bus, self.codec, self.refused = bus, Codec(), RxCounters()

    def poll(self) -> int:
        n = 0
        while (msg := self.bus.recv(timeout=0)) is not None:
            n += 1
            self.on_message(msg)
        return n

    def on_message(self, msg: can.Message) -> None:
        pass

    def send(
        self, name: str, signals: dict, sender: E2ESender | None = None, epoch: int = 0
    ) -> bool:
        """Send one frame; a value that does not fit its signal is not sent (counted)."""
        try:
            self.bus.send(self.codec.encode(name, signals, sender, epoch))
            return True
        except FrameError as e:
            self.refused.add(e.reason)
            return False


class SyncMaster(_Node):
    """Sends SYNC with the tick counter and the epoch. When the master starts it draws both
    the epoch (16 bits) and where its Tick starts (so Tick is the tick number plus a random
    offset, mod 65,536); each time the Tick wraps to 0 it draws an epoch of another class.
    Every protected frame carries the Tick and its CRC covers the epoch of the SYNC it
    answers, so a frame of another run passes only if both the epoch's class (1 in 256) and
    the Tick offset (1 in 65,536) match, and a frame of 65,536 ticks before never does.
    `rng` (a random.Random) for a test; by default the operating system's randomness, as a real
    master's power-up."""

    def __init__(
        self, bus: can.BusABC, rng: random.Random | None = None, overflow: int | None = None
    ):
        super().__init__(bus)
        self.rng = rng if rng is not None else random.SystemRandom()
        self.epoch = self.rng.getrandbits(16)
        self.offset = self.rng.getrandbits(16)
        self.last_tick: int | None = None
        self.overflow = overflow
        """None: blurnav's SYNC (Tick, Epoch). Else CiA 301's, for CiA 402 drives: no data
        (0) or a 1-byte counter 1..overflow (0x1019)."""

    def sync(self, tick: int) -> None:
        """SYNC of tick number `tick` (0, 1, 2, ... from the start of the run)."""
        if self.overflow is not None:  # CiA 301: the counter runs 1..overflow from the start
            data = bytes([tick % self.overflow + 1]) if self.overflow else b""
            self.bus.send(can.Message(arbitration_id=0x80, data=data, is_extended_id=False))
            return
        tick = (tick + self.offset) & 0xFFFF
        if self.last_tick is not None and tick < self.last_tick:  # wrapped: a new epoch
            was = epoch_class(self.epoch)
            while epoch_class(self.epoch) == was:
                self.epoch = self.rng.getrandbits(16)
        self.last_tick = tick
        self.send("SYNC", {"Tick": tick, "Epoch": self.epoch})


class MotorDriverNode(_Node):
    """One wheel's motor driver: takes MOTOR_CMD_x (E2E-checked) and answers each SYNC with the
    wheel's cumulative rim travel in WHEEL_FB_x. Its watchdog brakes the wheel to zero when the
    last valid command is `watchdog_s` old; only valid commands feed it (a status frame or a
    refused command does not). A valid command is fresh too: its Tick is that of the last SYNC
    (the controller answers each sync window once); any other, such as a replayed old command
    whose alive counter happens to follow on, is refused as stale."""

    def __init__(self, bus: can.BusABC, side: str, params: CanParams, dt: float):
        super().__init__(bus)
        if side not in ("L", "R"):
            raise ValueError(f"side must be 'L' or 'R', got {side!r}")
        self.side, self.params, self.dt = side, params, dt
        self.cmd_name, self.fb_name = f"MOTOR_CMD_{side}", f"WHEEL_FB_{side}"
        self.rx = {self.cmd_name: E2EReceiver(params.max_delta_counter)}
        self.tx = E2ESender()
        self.position = 0.0  # m of rim travel, as the encoder counts it
        self.speed_cmd = 0.0
        self.enabled = False
        self.last_valid: float | None = None  # sim time of the last valid command
        self.now = 0.0
        self.tick: int | None = None  # of the last SYNC; None before the first
        self.epoch = 0  # of the last SYNC

    def on_message(self, msg: can.Message) -> None:
        if msg.arbitration_id == 0x80:
            try:
                _, sig = self.codec.decode(msg)
            except FrameError as e:
                self.refused.add(e.reason)
                return
            self.tick, self.epoch = int(sig["Tick"]), int(sig["Epoch"])
            self.send(
                self.fb_name,
                {"Braking": int(self.braking), "Position": self.position, "Tick": self.tick},
                self.tx,
                self.epoch,
            )
            return
        if msg.arbitration_id != self.codec.message(self.cmd_name).frame_id:
            return  # not for this node
        try:
            _, sig = self.codec.decode(msg, self.rx, self.epoch)
        except FrameError as e:
            self.refused.add(e.reason)
            return
        if self.tick is None or int(sig["Tick"]) != self.tick:
            self.refused.add("stale")
            return
        self.speed_cmd, self.enabled = float(sig["WheelSpeed"]), bool(sig["Enable"])
        self.last_valid = self.now

    @property
    def braking(self) -> bool:
        """The watchdog has expired (or no valid command ever came)."""
        return (
            self.last_valid is None or self.now - self.last_valid >= self.params.watchdog_s - 1e-9
        )

    def wheel_speed(self) -> float:
        """The rim speed the driver applies for the next tick, m/s."""
        return 0.0 if self.braking or not self.enabled else self.speed_cmd

    def advance(self, travel: float, now: float) -> None:
        """The encoder counts `travel` m (the world's odometry of the tick); the clock is `now`."""
        self.position += travel
        self.now = now


class CameraNode(_Node):
    """The camera front-end: on each SYNC, the landmarks of the current frame (CAM_OBS, nearest
    first) and CAM_FRAME_END with their count."""

    def __init__(self, bus: can.BusABC):
        super().__init__(bus)
        self.rows = np.empty((0, 4))
        self.seq = 0
        self.tick = 0  # of the last SYNC

    def set_frame(self, rows: np.ndarray) -> None:
        self.rows = np.asarray(rows, dtype=float)[:MAX_OBS_PER_FRAME]

    def on_message(self, msg: can.Message) -> None:
        if msg.arbitration_id != 0x80:
            return
        if len(msg.data) <= 1:  # CiA 301's SYNC (CiA 402 drives): its counter, or a count
            self.tick = msg.data[0] if msg.data else (self.tick + 1) & 0xFFFF
        else:
            try:
                _, sig = self.codec.decode(msg)
            except FrameError as e:
                self.refused.add(e.reason)
                return
            self.tick = int(sig["Tick"])
        n = 0
        for lx, ly, r, b in self.rows:
            sent = self.send(
                "CAM_OBS",
                {"MapX": lx, "MapY": ly, "Range": r, "Bearing": b, "Seq": self.seq, "Index": n},
            )
            n += sent
        self.send("CAM_FRAME_END", {"Seq": self.seq, "Count": n, "Tick": self.tick})
        self.seq = (self.seq + 1) & 0x0F


class MissionNode(_Node):
    """The waypoint source: sends MISSION_START and the WAYPOINTs (each with the room beside
    the leg that ends at it, m: sim.scenario.leg_rooms) on each SYNC until the controller's
    NAV_STATUS reports that it drives (Mode != 0)."""

    def __init__(self, bus: can.BusABC, start, waypoints, rooms):
        super().__init__(bus)
        self.start, self.waypoints = tuple(map(float, start)), [tuple(w) for w in waypoints]
        self.rooms = [float(r) for r in rooms]
        if len(self.rooms) != len(self.waypoints):
            raise ValueError(
                f"a mission needs one room per waypoint ({len(self.waypoints)}), "
                f"got {len(self.rooms)}"
            )
        self.acknowledged = False

    def on_message(self, msg: can.Message) -> None:
        if msg.arbitration_id == 0x402:
            try:
                _, sig = self.codec.decode(msg)
            except FrameError as e:
                self.refused.add(e.reason)
                return
            self.acknowledged = int(sig["Mode"]) != 0
        elif msg.arbitration_id == 0x80 and not self.acknowledged:
            x, y, th = self.start
            th = math.remainder(th, 2 * math.pi)
            self.send("MISSION_START", {"X": x, "Y": y, "Theta": th})
            for i, ((wx, wy), room) in enumerate(zip(self.waypoints, self.rooms, strict=True)):
                last = int(i == len(self.waypoints) - 1)
                self.send("WAYPOINT", {"X": wx, "Y": wy, "Index": i, "Last": last, "Room": room})
