"""The C CiA 402 master's frames in the tests: one frame built for nav_cia402_rx, one tick's
frames read back (shared by test_cia402.py and test_cia402_commissioning.py)."""


def frame(lib, can_id, data):
    """A nav_can_frame_t of `data` (at most 8 bytes, zero-padded) with identifier `can_id`."""
    f = lib.ffi.new("nav_can_frame_t *")
    f.id, f.len = can_id, len(data)
    f.data = bytes(data).ljust(8, b"\0")
    return f


def tick(lib, m, speed=(0.0, 0.0), run=1):
    """One nav_cia402_tick of master `m`: the frames it sends, as (id, data) pairs."""
    out = lib.ffi.new("nav_can_frame_t[]", lib.lib.NAV_CIA402_MAX_TX)
    n = lib.ffi.new("uint32_t *")
    assert lib.lib.nav_cia402_tick(m, list(speed), run, out, n) == lib.lib.NAV_OK
    return [(out[i].id, bytes(out[i].data)[: out[i].len]) for i in range(n[0])]
