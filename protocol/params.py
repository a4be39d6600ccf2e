"""Parameters of the CAN link (section [can] of the config). Each field's metadata gives its
valid range; `blurnav.trainer.config` checks it."""

import math
from dataclasses import dataclass, field

__all__ = ["CanParams", "Cia402Params", "SdoWrite"]


@dataclass(frozen=True)
class CanParams:
    """The CAN link (section [can]): protocol/blurnav.dbc's timing and E2E tolerances."""

    bitrate: int = field(metadata={"min": 10_000, "max": 1_000_000})
    """bit/s of the classic CAN bus, for the bus-load figure."""
    watchdog_s: float = field(metadata={"min": 1e-3, "max": 60.0})
    """A motor driver brakes to zero when its last valid command is this old, s."""
    max_delta_counter: int = field(metadata={"min": 1, "max": 14})
    """E2E: largest accepted alive-counter step (frames lost in a row + 1)."""
    feedback_timeout_ticks: int = field(metadata={"min": 1, "max": 1000})
    """The controller commands zero and raises a fault after this many ticks without fresh
    feedback from both wheels."""
    feedback_recover_ticks: int = field(metadata={"min": 1, "max": 1000})
    """Ticks of fresh feedback from both wheels before it drives again."""


NODE_ID = {"min": 1, "max": 127}
MIN_COUNTS_PER_M = 100.0
MAX_COUNTS_PER_M = 2.0**31 / 10.0


@dataclass(frozen=True)
class Cia402Params:
    """The CiA 402 wheel drives (a drive file such as configs/drives/cia402.toml): their node
    ids, the conversion from metres at the wheel rim to the drives' encoder increments, and the
    heartbeat times of the controller and the drives."""

    left_node: int = field(metadata=NODE_ID)
    """CANopen node id of the left wheel's drive."""
    right_node: int = field(metadata=NODE_ID)
    """CANopen node id of the right wheel's drive."""
    controller_node: int = field(metadata=NODE_ID)
    """Node id of the controller: its heartbeat is 0x700 + this id."""
    wheel_radius: float = field(metadata={"min": 0.005, "max": 2.0})
    """Rim radius of a wheel, m."""
    gear_ratio: float = field(metadata={"min": 0.01, "max": 1000.0})
    """Motor revolutions per wheel revolution."""
    counts_per_rev: int = field(metadata={"min": 1, "max": 1_000_000})
    """Encoder increments per motor revolution (the unit of 0x6064, and per second of 0x60FF
    and 0x606C)."""
    invert_right: bool
    """The right motor is mounted mirrored: forward at the rim is negative at the drive."""
    heartbeat_ms: int = field(metadata={"min": 1, "max": 65535})
    """The controller's heartbeat period, ms (it sends one per control tick, so this is the tick
    period rounded)."""
    drive_consumer_ms: int = field(metadata={"min": 1, "max": 65535})
    """Heartbeat consumer time of the drives for the controller (0x1016:01), ms: a drive whose
    controller is silent this long stops by its own abort-connection reaction (0x6007)."""
    drive_heartbeat_ms: int = field(metadata={"min": 1, "max": 65535})
    """Producer heartbeat time of the drives (0x1017), ms."""
    rpdo_timeout_ms: int = field(metadata={"min": 1, "max": 65535})
    """RPDO1's event timer in the drives (0x1400:05), ms: a drive that receives no command
    this long stops by its abort-connection reaction (EMCY 0x8250), even while the
    controller's heartbeat goes on (a stuck gateway repeating it)."""
    drive_timeout_ticks: int = field(metadata={"min": 1, "max": 1000})
    """The controller takes a drive for lost after this many ticks without its heartbeat."""
    enable_timeout_ticks: int = field(metadata={"min": 1, "max": 1000})
    """Ticks a drive may take, asked to drive, to reach operation enabled: beyond, the
    controller reports a drive fault (NAV_STATUS Mode 4) until it is enabled."""
    sync_overflow: int = field(metadata={"min": 0, "max": 240})
    """The SYNC's counter overflow value (0x1019, CiA 301): 0, a SYNC without data; 2..240, a
    SYNC of one byte counting 1..this value. The drives are set to it and answer a SYNC of
    another length with EMCY 0x8240."""
    sdo_timeout_ticks: int = field(metadata={"min": 1, "max": 1000})
    """Ticks the controller waits for a drive's answer to a commissioning write (SDO) before
    it asks again."""
    following_tolerance: float = field(metadata={"min": 0.0, "max": 10.0})
    """m/s at the rim: a drive whose velocity actual (0x606C) is further than this from its
    command for `following_ticks` ticks in a row has a following error."""
    following_ticks: int = field(metadata={"min": 1, "max": 1000})
    """Ticks in a row beyond `following_tolerance` that make a following error."""

    def commissioning(self) -> tuple["SdoWrite", ...]:
        """The object dictionary entries the controller writes to each drive over SDO before it
        starts it (CiA 301 expedited downloads, in this order): the SYNC counter first (a drive
        answers each SYNC of another length with EMCY), the heartbeats and the reaction to a
        lost connection, the factor group set to encoder increments, then each PDO the profile
        uses, disabled while it is mapped: the layout runtime_c/include/nav_cia402.h reads."""
        consumer = (self.controller_node << 16) | self.drive_consumer_ms
        w = [
            SdoWrite(0x1019, 0, 1, self.sync_overflow),
            SdoWrite(0x1017, 0, 2, self.drive_heartbeat_ms),
            SdoWrite(0x1016, 1, 4, consumer),
            SdoWrite(0x6007, 0, 2, ABORT_CONNECTION_FAULT),
            SdoWrite(0x6093, 1, 4, 1),  # position factor 1/1: positions in increments
            SdoWrite(0x6093, 2, 4, 1),
            SdoWrite(0x6094, 1, 4, 1),  # velocity encoder factor 1/1: increments per second
            SdoWrite(0x6094, 2, 4, 1),
        ]
        pdos = (  # (communication, mapping, COB-ID base, transmission type, mapped objects)
            (0x1400, 0x1600, 0x200, 255, (0x60400010, 0x60FF0020, 0x60600008)),
            (0x1800, 0x1A00, 0x180, 1, (0x60410010, 0x606C0020)),
            (0x1801, 0x1A01, 0x280, 1, (0x60640020, 0x60610008)),
        )
        for com, mapping, base, transmission, objects in pdos:
            w.append(SdoWrite(com, 1, 4, PDO_NOT_VALID | base, plus_node_id=True))
            w.append(SdoWrite(com, 2, 1, transmission))
            if com == 0x1400:
                w.append(SdoWrite(com, 5, 2, self.rpdo_timeout_ms))  # RPDO deadline
            w.append(SdoWrite(mapping, 0, 1, 0))
            w += [SdoWrite(mapping, k, 4, obj) for k, obj in enumerate(objects, 1)]
            w.append(SdoWrite(mapping, 0, 1, len(objects)))
            w.append(SdoWrite(com, 1, 4, base, plus_node_id=True))
        return tuple(w)

    @property
    def counts_per_m(self) -> float:
        """Encoder increments per metre of rim travel."""
        return self.gear_ratio * self.counts_per_rev / (2.0 * math.pi * self.wheel_radius)

    def __post_init__(self):
        if self.sync_overflow == 1:
            raise ValueError("sync_overflow must be 0 (no counter) or 2..240 (CiA 301 0x1019)")
        if len({self.left_node, self.right_node, self.controller_node}) != 3:
            raise ValueError("left_node, right_node and controller_node must differ")
        if not MIN_COUNTS_PER_M <= self.counts_per_m <= MAX_COUNTS_PER_M:
            raise ValueError(
                f"gear_ratio, counts_per_rev and wheel_radius give {self.counts_per_m:.3g} "
                f"increments per metre; a drive needs {MIN_COUNTS_PER_M:g}..{MAX_COUNTS_PER_M:g} "
                "(at least 1 increment per cm, and 10 m/s within INTEGER32 increments/s)"
            )


PDO_NOT_VALID = 0x8000_0000
"""Bit 31 of a PDO's COB-ID entry: the PDO is disabled (CiA 301)."""
ABORT_CONNECTION_FAULT = 1
"""0x6007's option: a lost connection (heartbeat, RPDO deadline, NMT) faults the drive."""


@dataclass(frozen=True)
class SdoWrite:
    """One object dictionary entry written to a drive: `size` bytes (1, 2 or 4) of `value` at
    index:subindex; with `plus_node_id` the drive's node id is added (a COB-ID)."""

    index: int
    subindex: int
    size: int
    value: int
    plus_node_id: bool = False

    def value_for(self, node_id: int) -> int:
        """The value written to the drive of `node_id`."""
        return self.value + (node_id if self.plus_node_id else 0)
