"""The E2E check's guarantee, exhaustively: every error of up to 3 bits in the 64 transmitted
bits of a protected frame is refused, by the Python codec and by the C receiver; bursts of up to
8 bits pass only where they straddle the CRC byte and byte 1."""

from itertools import combinations

import pytest

from blurnav.protocol.codec import Codec, E2EReceiver, E2ESender, FrameError, e2e_crc


def _flip(frame: bytes, bits) -> bytes:
    """Flip bits numbered in wire order: bit w is bit 7 - w % 8 of byte w // 8 (CAN sends each
    byte most significant bit first)."""
    out = bytearray(frame)
    for w in bits:
        out[w // 8] ^= 1 << (7 - w % 8)
    return bytes(out)


def _frame():
    codec = Codec()
    msg = codec.encode("MOTOR_CMD_L", {"Enable": 1, "WheelSpeed": 0.731, "Tick": 1234}, E2ESender())
    return msg.arbitration_id, bytes(msg.data)


def _undetected(crc, data_id: int, frame: bytes, n: int) -> int:
    """Errors of exactly n bits whose frame still carries a matching CRC."""
    return sum(
        crc(data_id, e) == e[0] for e in (_flip(frame, b) for b in combinations(range(64), n))
    )


def test_every_error_of_up_to_three_bits_is_detected():
    data_id, frame = _frame()
    assert e2e_crc(data_id, frame) == frame[0]
    for n in (1, 2, 3):
        assert _undetected(e2e_crc, data_id, frame, n) == 0, n

    # the check is sensitive: SAE J1850's polynomial (the one used before) fails it
    def j1850(did, f):
        crc = 0xFF
        for b in bytes([did & 0xFF, did >> 8]) + f[1:8]:
            crc ^= b
            for _ in range(8):
                crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        return crc ^ 0xFF

    jframe = bytes([j1850(data_id, frame)]) + frame[1:]  # the frame as J1850 would protect it
    assert _undetected(j1850, data_id, jframe, 3) == 198


def test_the_receivers_refuse_every_three_bit_error(mod):
    """End to end: the codec's receiver refuses all 41,664 three-bit errors of a valid command
    as a bad CRC (the counter would have been accepted), and the C CRC (nav_e2e_crc, what
    nav_e2e_check compares) differs from the received one for each."""
    import can

    data_id, frame = _frame()
    codec = Codec()
    ffi, lib = mod.ffi, mod.lib
    crc = ffi.new("uint8_t *")

    refused_py = refused_c = 0
    for bits in combinations(range(64), 3):
        bad = _flip(frame, bits)
        try:
            codec.decode(
                can.Message(arbitration_id=data_id, data=bad, is_extended_id=False),
                {"MOTOR_CMD_L": E2EReceiver(3)},
            )
        except FrameError as e:
            refused_py += e.reason == "bad_crc"
        assert lib.nav_e2e_crc(data_id, bad, crc) == 0
        refused_c += crc[0] != bad[0]
    assert refused_py == refused_c == 41_664


def test_bursts_of_up_to_eight_bits_pass_only_across_the_crc_byte():
    data_id, frame = _frame()
    passed = []
    for length in range(1, 9):
        for start in range(64 - length + 1):
            inner = range(start + 1, start + length - 1)
            for mask in range(1 << max(length - 2, 0)):
                flipped = {b for i, b in enumerate(inner) if mask >> i & 1}
                bits = {start, start + length - 1} | flipped
                bad = _flip(frame, bits)
                if e2e_crc(data_id, bad) == bad[0]:
                    passed.append((start, length))
    assert len(passed) == 4
    assert all(s < 8 <= s + n - 1 for s, n in passed)  # each straddles bytes 0 and 1


@pytest.fixture(scope="module")
def mod():
    from blurnav.runtime_py.c_core import c_module

    return c_module(True)
