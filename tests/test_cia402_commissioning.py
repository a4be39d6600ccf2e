"""The CiA 402 master commissions its drives over SDO and watches that they follow: the C master
(nav_cia402 through cffi) writes the drive file's entries (Cia402Params.commissioning) to the
simulated drives, which power up in their factory state, and canopen's own SDO client reads
every entry back; a write a drive refuses, a drive that does not answer, a drive that reboots,
and a wheel that does not turn as commanded."""

import shutil
import threading
import time
import uuid
import weakref

import can
import canopen
import pytest
from cia402_frames import frame, tick

from blurnav.runtime_py.can_node import cia402_params
from blurnav.sim import cia402 as sim_cia402
from blurnav.sim.cia402 import EDS_PATH, STATUSWORD, Cia402Drive
from blurnav.trainer.config import load_drives
from blurnav.trainer.hil import CanTransport, HilError, run_hil_episode

DRIVES = load_drives()
WRITES = DRIVES.commissioning()

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")


@pytest.fixture(scope="module")
def lib():
    from blurnav.runtime_py.c_core import c_module

    return c_module(True)


def _read_back(transport, channel):
    """Every commissioning entry of both drives, uploaded by canopen's SDO client (a
    RemoteNode of the EDS on its own Network) while the simulated drives are polled."""
    net = canopen.Network()
    net.connect(interface="virtual", channel=channel, receive_own_messages=False)
    got, errors = {}, []

    def read():
        try:
            for drive in transport.motors:
                node = canopen.RemoteNode(drive.node.id, str(EDS_PATH))
                net.add_node(node)
                for w in WRITES:
                    raw = node.sdo.upload(w.index, w.subindex)
                    got[(drive.node.id, w.index, w.subindex)] = int.from_bytes(raw, "little")
        except Exception as e:  # noqa: BLE001 -- reported by the test
            errors.append(e)

    reader = threading.Thread(target=read)
    reader.start()
    deadline = time.monotonic() + 30.0
    while reader.is_alive() and time.monotonic() < deadline:
        for drive in transport.motors:
            drive.poll()
        time.sleep(0.001)
    reader.join(timeout=1.0)
    net.disconnect()
    assert not errors, errors
    return got


def test_the_c_master_commissions_factory_drives_and_canopens_master_reads_every_entry_back(
    cfg, hallway, fixture_policy
):
    """Two drives in their factory state (every entry of the commissioning table but the ones
    that already match differs: no heartbeat, another mapping, rpm) are brought up by the C
    master: 31 writes each, every one confirmed, then NMT start and operation enabled. canopen's
    SDO client then reads each entry of each drive back: all equal the drive file's values."""
    channel = f"sdo-{uuid.uuid4().hex}"
    factory = Cia402Drive(
        sim_cia402.SimClockNetwork(can.Bus(interface="virtual", channel=f"f-{channel}")),
        "L",
        DRIVES,
    )
    before = {
        (w.index, w.subindex): int.from_bytes(factory.node.get_data(w.index, w.subindex), "little")
        for w in WRITES
    }
    factory.network.bus.shutdown()
    differ = [w for w in WRITES if before[(w.index, w.subindex)] != w.value_for(DRIVES.left_node)]
    assert len(differ) >= 12, differ  # heartbeats, 0x6007, 0x1019, units, mappings

    t = CanTransport(cfg, hallway, fixture_policy, 1, channel=channel, drives=DRIVES)
    try:
        assert all(m.state == "OPERATION ENABLED" for m in t.motors)
        up = t.bring_up_counters
        assert up["sdo_writes"] == 2 * len(WRITES) and up["nmt_starts"] == 2
        assert up["sdo_aborts"] == up["sdo_timeouts"] == 0
        got = _read_back(t, channel)
    finally:
        t.finish()
    for drive in t.motors:
        n = drive.node.id
        want = {(n, w.index, w.subindex): w.value_for(n) for w in WRITES}
        assert {k: got[k] for k in want} == want
        assert len(drive.node.tpdo[1].data) == 6 and len(drive.node.tpdo[2].data) == 5
        assert len(drive.node.rpdo[1].data) == 7


def test_a_write_the_drive_refuses_keeps_it_stopped_and_hil_names_the_entry_and_the_code(
    cfg, hallway, fixture_policy, tmp_path, monkeypatch
):
    """Drives without the velocity encoder factor (0x6094 removed from their EDS): the SDO
    server aborts that write with 0x06020000 (object does not exist). The master stops
    commissioning there and never starts the drives; the bring-up ends in one error naming the
    entry and the abort code."""
    text = EDS_PATH.read_text()
    start, end = text.index("[6094]"), text.index("[6502]")
    eds = tmp_path / "no6094.eds"
    eds.write_text(text[:start] + text[end:])
    monkeypatch.setattr(sim_cia402, "EDS_PATH", eds)
    k = 1 + next(i for i, w in enumerate(WRITES) if w.index == 0x6094)
    with pytest.raises(HilError, match=rf"commissioning write {k} aborted 0x06020000") as e:
        CanTransport(cfg, hallway, fixture_policy, 1, drives=DRIVES)
    assert "PRE-OPERATIONAL" in str(e.value)


def _master(lib, drives=DRIVES):
    m = lib.ffi.new("nav_cia402_t *")
    p = cia402_params(lib, drives)
    assert lib.lib.nav_cia402_init(m, p) == lib.lib.NAV_OK
    weakref.finalize(m, lambda *_: None, p)  # the table lives while the master does
    return m


def _rx(lib, m, can_id, data):
    return lib.lib.nav_cia402_rx(m, frame(lib, can_id, data))


def _request(w, node_id):
    """The expedited download of entry w to drive node_id, as CiA 301 frames it."""
    head = bytes([0x23 | (4 - w.size) << 2, w.index & 0xFF, w.index >> 8, w.subindex])
    return head + w.value_for(node_id).to_bytes(w.size, "little").ljust(4, b"\0")


def _answer(request, cs=0x60, code=0):
    return bytes([cs, *request[1:4]]) + code.to_bytes(4, "little")


def test_the_c_master_asks_again_after_its_timeout_and_restarts_at_a_boot_up(lib):
    """Silent drives: the left one's first write goes out, then again every sdo_timeout_ticks
    (counted), never an NMT start; after enable_timeout_ticks without progress it is stuck.
    Answers move it on one entry per tick; a wrong index or a stray answer changes nothing; a
    boot-up message starts again at the first entry; an abort stops it for good (until the
    next boot-up)."""
    L, n, T = lib.lib, DRIVES.left_node, DRIVES.sdo_timeout_ticks
    m = _master(lib)
    sent = []
    for _ in range(3 * T):
        frames = tick(lib, m)
        sent.append([d for i, d in frames if i == 0x600 + n])
        assert all(i != 0 for i, _ in frames)  # no NMT start
    first = bytes([0x2F, 0x19, 0x10, 0x00, DRIVES.sync_overflow, 0, 0, 0])  # 1 byte at 0x1019
    assert _request(WRITES[0], n) == first
    assert [k for k, s in enumerate(sent) if s] == [0, T, 2 * T]
    assert all(s == [first] for s in sent if s) and m.counters.sdo_timeouts == 2 * 2  # both
    for _ in range(DRIVES.enable_timeout_ticks):
        tick(lib, m, (0.3, 0.3))
    assert L.nav_cia402_stuck(m, 0) == 1 and L.nav_cia402_enabled(m, 0) == 0

    # answers: one entry per tick; an answer to another entry or to nothing asked is ignored
    assert _rx(lib, m, 0x580 + n, _answer(_request(WRITES[1], n))) == L.NAV_OK
    assert m.drive[0].sdo_next == 0
    for k in range(1, 4):
        answer = _answer(_request(WRITES[k - 1], n))
        assert _rx(lib, m, 0x580 + n, answer) == L.NAV_OK and m.drive[0].sdo_next == k
        assert _rx(lib, m, 0x580 + n, answer) == L.NAV_OK and m.drive[0].sdo_next == k
        assert [d for i, d in tick(lib, m) if i == 0x600 + n] == [_request(WRITES[k], n)]
    assert m.counters.sdo_writes == 3
    short = _answer(_request(WRITES[3], n))[:7]
    assert _rx(lib, m, 0x580 + n, short) == L.NAV_E_RANGE  # 7 bytes
    assert m.counters.wrong_length == 1 and m.drive[0].sdo_next == 3

    assert _rx(lib, m, 0x700 + n, [0x00]) == L.NAV_OK  # boot-up: from the first entry again
    assert m.drive[0].sdo_next == 0
    (req,) = [d for i, d in tick(lib, m) if i == 0x600 + n]
    assert req == first
    assert _rx(lib, m, 0x580 + n, _answer(req, 0x80, 0x06090030)) == L.NAV_OK
    assert m.drive[0].sdo_abort == 0x06090030 and m.counters.sdo_aborts == 1
    for _ in range(3 * T):
        assert all(i != 0x600 + n for i, _ in tick(lib, m))  # never asked again
    assert _rx(lib, m, 0x700 + n, [0x00]) == L.NAV_OK
    assert m.drive[0].sdo_abort == 0 and any(i == 0x600 + n for i, _ in tick(lib, m))


def test_the_c_master_refuses_a_commissioning_table_it_cannot_send(lib):
    """Sizes other than 1, 2, 4, a value that does not fit its size (with the node id added),
    a missing table, a zero timeout or following count, a negative tolerance: NAV_E_ARG."""
    L = lib.lib
    m = lib.ffi.new("nav_cia402_t *")
    for field, value in (
        ("size", 3),
        ("size", 0),
        ("size", 1 | L.NAV_CIA402_SDO_PLUS_NODE_ID),  # 0x1019's 240 + 127 > 255
    ):
        p = cia402_params(lib, DRIVES)
        setattr(p.sdo[0], field, value)
        assert L.nav_cia402_init(m, p) == L.NAV_E_ARG, (field, value)
    p = cia402_params(lib, DRIVES)
    p.sdo[1].value = 0x10000  # 0x1017 is 2 bytes
    assert L.nav_cia402_init(m, p) == L.NAV_E_ARG
    for field, value in (
        ("sdo", lib.ffi.NULL),
        ("n_sdo", 256),
        ("sdo_timeout_ticks", 0),
        ("following_ticks", 0),
        ("following_tolerance", -1),
    ):
        p = cia402_params(lib, DRIVES)
        setattr(p, field, value)
        assert L.nav_cia402_init(m, p) == L.NAV_E_ARG, field
    p = cia402_params(lib, DRIVES)
    p.sdo, p.n_sdo = lib.ffi.NULL, 0  # nothing to write: commissioned from the start
    assert L.nav_cia402_init(m, p) == L.NAV_OK and L.nav_cia402_stuck(m, 0) == 0


def test_a_wheel_that_does_not_follow_its_command_stops_both_and_is_driven_again(
    cfg, hallway, fixture_policy
):
    """The left wheel is blocked (it turns at 0 x its command, and its drive says so in
    0x606C) from tick 40 for 1 s. Within following_ticks + 1 ticks the master has a following
    error: both wheels get zero, NAV_STATUS says drive_fault, the drive is stepped down to
    switch on disabled and up again; once the wheel turns, the robot drives on to the goal.
    Without the block nothing is counted (the HIL test of the profile)."""
    seen = {}

    def hook(k, nodes):
        left = nodes["motor_l"]
        if k == 40:
            left.inject_following_error(0.0, hold_s=1.0)
        seen[k] = (nodes["nav"].mode, left.state, nodes["motor_r"].wheel_speed())

    r = run_hil_episode(cfg, hallway, fixture_policy, 1, on_tick=hook, drives=DRIVES)
    assert r.outcome == "goal"
    m = r.link.drives["master"]
    assert m["following_errors"] >= 1 and m["faults"] == 0
    faulted = [k for k in seen if seen[k][0] == "drive_fault"]
    assert faulted and 41 <= faulted[0] <= 41 + DRIVES.following_ticks, faulted
    assert all(seen[k][2] == 0.0 for k in faulted)  # the healthy wheel stands too
    assert any(seen[k][1] == "SWITCH ON DISABLED" for k in range(faulted[0], faulted[0] + 3))
    assert max(k for k in seen if seen[k][0] == "drive_fault") < 40 + 10 + 2 * 4 + 10
    assert seen[max(seen)][0] == "run"


def test_a_following_error_needs_following_ticks_in_a_row(lib):
    """An enabled drive whose velocity actual misses the command by more than the tolerance for
    following_ticks - 1 ticks, then meets it, has no following error; following_ticks in a row
    make one (counted once; the drive no longer enabled, its controlword disable voltage);
    switch on disabled clears it."""
    L, n = lib.lib, DRIVES.left_node
    m = _master(lib)
    for d in m.drive:
        d.sdo_next = m.p.n_sdo  # commissioned
    tol = m.p.following_tolerance

    def status(wheel, sw, velocity):
        node = n if wheel == 0 else DRIVES.right_node
        assert _rx(lib, m, 0x700 + node, [0x05]) == L.NAV_OK
        data = sw.to_bytes(2, "little") + velocity.to_bytes(4, "little", signed=True)
        assert _rx(lib, m, 0x180 + node, data) == L.NAV_OK

    enabled = STATUSWORD["OPERATION ENABLED"]
    status(0, enabled, 0)
    status(1, enabled, 0)
    tick(lib, m, (0.5, 0.5))
    cmd = m.drive[0].commanded
    assert cmd == round(0.5 * DRIVES.counts_per_m)
    for miss in [True] * (DRIVES.following_ticks - 1) + [False]:
        status(0, enabled, cmd - (tol + 1 if miss else tol))
        status(1, enabled, m.drive[1].commanded)
        tick(lib, m, (0.5, 0.5))
    assert m.counters.following_errors == 0 and L.nav_cia402_enabled(m, 0) == 1
    for _ in range(DRIVES.following_ticks):
        status(0, enabled, 0)
        status(1, enabled, m.drive[1].commanded)
        frames = tick(lib, m, (0.5, 0.5))
    assert m.counters.following_errors == 1 and L.nav_cia402_stuck(m, 0) == 1
    assert L.nav_cia402_enabled(m, 0) == 0
    (rpdo,) = [d for i, d in frames if i == 0x200 + n]
    assert rpdo[:2] == b"\x00\x00" and rpdo[2:6] == bytes(4)  # disable voltage, no velocity
    status(0, STATUSWORD["SWITCH ON DISABLED"], 0)
    tick(lib, m, (0.5, 0.5))
    assert L.nav_cia402_stuck(m, 0) == 0 and m.counters.following_errors == 1


def test_a_commissioned_drive_gone_silent_is_reset_and_commissioned_again(lib):
    """A drive that rebooted with its boot-up lost runs its stored settings: no heartbeat. Once
    the commissioned left drive's heartbeat times out, the master sends it one NMT reset
    communication (82 n, counted) in the next tick, then writes its entries again from the
    first, and starts it only when they are confirmed; it is never enabled in between. The
    right drive, never heard and still being commissioned, is not reset."""
    L, n, T = lib.lib, DRIVES.left_node, DRIVES.drive_timeout_ticks
    m = _master(lib)
    for _ in range(2 * len(WRITES)):  # the left drive answers every write
        for i, d in tick(lib, m):
            if i == 0x600 + n:
                assert _rx(lib, m, 0x580 + n, _answer(d)) == L.NAV_OK
    assert m.drive[0].sdo_next == len(WRITES) and m.drive[1].sdo_next == 0
    assert _rx(lib, m, 0x700 + n, [0x05]) == L.NAV_OK  # heartbeat: operational
    assert [i for i, _ in tick(lib, m)].count(0) == 0  # operational: no NMT
    sent = [tick(lib, m) for _ in range(T)]  # silent: lost at the end of tick T + 1
    assert m.counters.heartbeat_lost == 1 and m.drive[0].reset_due == 1
    assert all(i != 0 for f in sent for i, _ in f)
    resets = [d for i, d in tick(lib, m) if i == 0]
    assert resets == [bytes([0x82, n])] and m.counters.drive_resets == 1
    assert m.drive[0].sdo_next == 0 and L.nav_cia402_enabled(m, 0) == 0
    first = bytes([0x2F, 0x19, 0x10, 0x00, DRIVES.sync_overflow, 0, 0, 0])
    asked = [d for i, d in tick(lib, m) if i == 0x600 + n]
    assert asked == [first]  # commissioning from the first entry, boot-up or not
    # a heartbeat without a boot-up (the drive kept its settings after all) starts nothing
    # before the writes are confirmed again
    assert _rx(lib, m, 0x700 + n, [0x7F]) == L.NAV_OK
    assert _rx(lib, m, 0x580 + n, _answer(first)) == L.NAV_OK
    starts = 0
    for _ in range(len(WRITES) + 2):
        assert L.nav_cia402_enabled(m, 0) == 0
        for i, d in tick(lib, m):
            starts += i == 0
            if i == 0x600 + n:
                assert _rx(lib, m, 0x580 + n, _answer(d)) == L.NAV_OK
        assert _rx(lib, m, 0x700 + n, [0x7F]) == L.NAV_OK
    assert m.drive[0].sdo_next == len(WRITES) and starts >= 1
    assert m.counters.drive_resets == 1 and m.drive[1].reset_due == 0
