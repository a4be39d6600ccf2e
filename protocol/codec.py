"""The CAN protocol of protocol/blurnav.dbc in Python (cantools), with the end-to-end protection
of its safety-relevant frames.

E2E in the layout of AUTOSAR profile 11: byte 0 holds a CRC-8H2F (AUTOSAR profile 2's CRC:
polynomial 0x2F, start 0xFF, final
XOR 0xFF) over the 16-bit data ID (little-endian, not transmitted; blurnav uses the CAN ID) and
bytes 1..7; the low nibble of byte 1 holds a 4-bit alive counter. runtime_c/src/nav_e2e.c is the
same algorithm; tests check the two against each other and against crccheck's Crc8Autosar.

The polynomial is chosen for its Hamming distance at this length: over the 64 transmitted bits
of a protected frame (the data ID is not sent), 0x2F detects every error of up to 3 bits (HD 4;
tests/test_e2e.py checks all 41,664 three-bit errors), where SAE J1850's 0x1D lets 198 of them
through. A burst of up to 8 bits is detected unless it straddles the CRC byte and byte 1 (4 of
the 7,423 such bursts pass). The CAN frame's own CRC-15 guards the wire; this one guards the
path from sender to receiver (gateways, buffers, software).

Every refused frame raises `FrameError` with a `reason` (one of REASONS), so a node can count it.
"""

import math
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import can
import cantools

__all__ = [
    "DBC_PATH",
    "cia402_collisions",
    "cia402_ids",
    "E2E_MESSAGES",
    "REASONS",
    "Codec",
    "E2EReceiver",
    "E2ESender",
    "FrameError",
    "RxCounters",
    "crc8_h2f",
    "e2e_crc",
    "epoch_class",
]

DBC_PATH = Path(__file__).resolve().parent / "blurnav.dbc"
E2E_MESSAGES = frozenset({"MOTOR_CMD_L", "MOTOR_CMD_R", "WHEEL_FB_L", "WHEEL_FB_R"})
REASONS = (
    "unknown_id",
    "wrong_length",
    "bad_crc",
    "repeated",
    "wrong_seq",
    "stale",
    "out_of_range",
    "nonfinite",
)


def cia402_ids(params) -> dict[int, str]:
    """The CAN IDs the CiA 402 profile uses (a Cia402Params): each drive's EMCY, TPDO1, RPDO1,
    TPDO2, SDO and heartbeat (CANopen's predefined connection set), NMT, and the controller's
    heartbeat, with what each is."""
    ids = {0x000: "NMT", 0x700 + params.controller_node: "controller heartbeat"}
    for side, n in (("left", params.left_node), ("right", params.right_node)):
        for base, what in (
            (0x080, "EMCY"),
            (0x180, "TPDO1"),
            (0x200, "RPDO1"),
            (0x280, "TPDO2"),
            (0x580, "SDO tx"),
            (0x600, "SDO rx"),
            (0x700, "heartbeat"),
        ):
            ids[base + n] = f"{what} of the {side} drive (node {n})"
    return ids


def cia402_collisions(params) -> list[str]:
    """The CiA 402 profile's IDs that protocol/blurnav.dbc also uses (each as one sentence):
    a drive would take such a frame for its own."""
    dbc = {m.frame_id: m.name for m in _database().messages}
    return [
        f"0x{i:03X} is both {what} and {dbc[i]}"
        for i, what in sorted(cia402_ids(params).items())
        if i in dbc
    ]


class FrameError(ValueError):
    """A frame that may not be used (received) or may not be built (sent)."""

    def __init__(self, reason: str, detail: str):
        assert reason in REASONS, reason
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


def crc8_h2f(data: bytes, crc: int = 0xFF) -> int:
    """CRC-8H2F register update (polynomial 0x2F, start value given, no final XOR)."""
    for b in data:
        crc ^= b
        for _ in range(8):
            crc = ((crc << 1) ^ 0x2F) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def e2e_crc(data_id: int, frame: bytes) -> int:
    """The protection CRC of an 8-byte frame: over the data ID and bytes 1..7."""
    return crc8_h2f(bytes([data_id & 0xFF, data_id >> 8]) + bytes(frame[1:8])) ^ 0xFF


def epoch_class(epoch: int) -> int:
    """What a SYNC epoch changes in every protected frame's CRC (the CRC is affine in the data
    ID, the CAN ID XOR the epoch): two epochs of the same class protect frames alike. An 8-bit
    CRC tells at most 256 classes apart."""
    return e2e_crc(epoch, bytes(8))


class E2ESender:
    def __init__(self):
        self.counter = 0

    def protect(self, data_id: int, frame: bytearray) -> bytearray:
        frame[1] = (frame[1] & 0xF0) | self.counter
        frame[0] = e2e_crc(data_id, frame)
        self.counter = (self.counter + 1) & 0x0F
        return frame


class E2EReceiver:
    """Accepts a counter step of 1..max_delta; a repeat (step 0) or a larger jump is refused,
    and after a jump the receiver resyncs to the new counter (as runtime_c does)."""

    def __init__(self, max_delta: int):
        if not 1 <= max_delta <= 14:
            raise ValueError(f"max_delta must be in 1..14, got {max_delta}")
        self.max_delta, self.last, self.synced = max_delta, 0, False

    def check(self, data_id: int, frame: bytes) -> None:
        if len(frame) != 8:
            raise FrameError("wrong_length", f"{len(frame)} bytes, protected frames have 8")
        if e2e_crc(data_id, frame) != frame[0]:
            raise FrameError("bad_crc", f"CRC 0x{frame[0]:02x} wrong for data ID 0x{data_id:x}")
        counter = frame[1] & 0x0F
        delta = 1 if not self.synced else (counter - self.last) & 0x0F
        self.synced, self.last = True, counter
        if delta == 0:
            raise FrameError("repeated", f"alive counter {counter} repeated")
        if delta > self.max_delta:
            raise FrameError("wrong_seq", f"alive counter jumped by {delta} > {self.max_delta}")


@dataclass
class RxCounters:
    """Refused frames of one node, by reason."""

    counts: dict[str, int] = field(default_factory=lambda: dict.fromkeys(REASONS, 0))

    def add(self, reason: str) -> None:
        self.counts[reason] += 1

    @property
    def total(self) -> int:
        return sum(self.counts.values())


@cache
def _database():
    return cantools.database.load_file(str(DBC_PATH))


class Codec:
    """Encode and decode blurnav frames; protected frames need an E2ESender / E2EReceiver."""

    def __init__(self):
        self.db = _database()

    def message(self, name: str):
        return self.db.get_message_by_name(name)

    def encode(
        self, name: str, signals: dict, sender: E2ESender | None = None, epoch: int = 0
    ) -> can.Message:
        """A frame of message `name`; NaN, infinite or out-of-range values raise FrameError
        (a sender never puts them on the bus). A protected frame's data ID is its CAN ID XOR
        `epoch` (the last SYNC's Epoch)."""
        m = self.message(name)
        sig = dict(signals)
        for k, v in sig.items():
            if not math.isfinite(v):
                raise FrameError("nonfinite", f"{name}.{k} = {v}")
        if name in E2E_MESSAGES:
            if sender is None:
                raise ValueError(f"{name} is E2E-protected: pass its E2ESender")
            sig.setdefault("Crc", 0)
            sig.setdefault("Alive", 0)
        try:
            data = bytearray(m.encode(sig, strict=True))
        except cantools.database.EncodeError as e:
            raise FrameError("out_of_range", f"{name}: {e}") from None
        if name in E2E_MESSAGES:
            sender.protect(m.frame_id ^ epoch, data)
        return can.Message(arbitration_id=m.frame_id, data=bytes(data), is_extended_id=False)

    def decode(
        self, msg: can.Message, receivers: dict[str, E2EReceiver] | None = None, epoch: int = 0
    ):
        """(name, signals) of a received frame, or FrameError: unknown ID, wrong length, E2E
        (for protected messages, with the receiver from `receivers[name]` and the data ID of
        `epoch`), out of range."""
        try:
            m = self.db.get_message_by_frame_id(msg.arbitration_id)
        except KeyError:
            raise FrameError("unknown_id", f"0x{msg.arbitration_id:x}") from None
        data = bytes(msg.data)
        if msg.is_extended_id or len(data) != m.length:
            raise FrameError("wrong_length", f"{m.name}: {len(data)} bytes, expected {m.length}")
        if m.name in E2E_MESSAGES and receivers is not None:
            receivers[m.name].check(m.frame_id ^ epoch, data)
        sig = m.decode(data, decode_choices=False)
        for s in m.signals:
            v = sig[s.name]
            if (s.minimum is not None and v < s.minimum - 1e-9) or (
                s.maximum is not None and v > s.maximum + 1e-9
            ):
                raise FrameError("out_of_range", f"{m.name}.{s.name} = {v}")
        return m.name, sig
