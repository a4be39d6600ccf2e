"""The CiA 402 motor profile: the simulated drives (sim.cia402, on the canopen stack) checked
against canopen's own CiA 402 master, the C master (nav_cia402 through cffi), and closed-loop HIL
runs with the fault cases: a drive fault, the controller's heartbeat lost, a drive's heartbeat
lost, an NMT stop, PDOs of the wrong length."""

import dataclasses
import shutil
import time
import uuid
import weakref
from pathlib import Path

import can
import canopen
import numpy as np
import pytest
from canopen.profiles.p402 import State402
from cia402_frames import frame, tick

from blurnav.protocol.codec import cia402_collisions
from blurnav.runtime_py.can_node import cia402_params
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.sim.cia402 import EDS_PATH, STATUSWORD, Cia402Drive, drive_state
from blurnav.trainer.config import ConfigError, load_drives
from blurnav.trainer.hil import run_hil_episode

DRIVES = load_drives()
# the C master's tests of the state machine: their synthetic drives report no velocity, so the
# following check is left wide (its own tests use DRIVES)
STATE_DRIVES = dataclasses.replace(DRIVES, following_tolerance=10.0)


pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
FIXTURE = Path(__file__).resolve().parent / "data" / "clusters_fixture.json"


@pytest.fixture(scope="module")
def lib():
    from blurnav.runtime_py.c_core import c_module

    return c_module(True)


# -- the drive model against the library's master ------------------------------------------
def _commission(bus, node_id, writes):
    """The drive file's commissioning written to drive `node_id` from `bus` as raw expedited
    SDO downloads, each answered by a download response before the next (a drive on a
    notifier-driven canopen Network answers by itself)."""
    for w in writes:
        cs = 0x23 | (4 - w.size) << 2
        data = bytes([cs, w.index & 0xFF, w.index >> 8, w.subindex])
        data += w.value_for(node_id).to_bytes(w.size, "little").ljust(4, b"\0")
        bus.send(can.Message(arbitration_id=0x600 + node_id, data=data, is_extended_id=False))
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            m = bus.recv(timeout=0.05)
            if m is not None and m.arbitration_id == 0x580 + node_id:
                assert bytes(m.data[:4]) == bytes([0x60, *data[1:4]]), (w, bytes(m.data))
                break
        else:
            raise AssertionError(f"no answer to {w}")


def test_canopens_cia402_master_brings_the_simulated_drive_to_operation_enabled():
    """canopen's BaseNode402, as one would drive a real drive, once the drive file's
    commissioning has been written: read the PDO configuration over
    SDO, NMT start, profile velocity, the state machine to OPERATION ENABLED, a target velocity
    in the RPDO, the velocity actual back in the TPDO on SYNC; after a drive fault, its EMCY and
    reset_from_fault back to OPERATION ENABLED."""
    channel = f"cia402-{uuid.uuid4().hex}"
    drive_net, master = canopen.Network(), canopen.Network()
    drive_net.connect(interface="virtual", channel=channel, receive_own_messages=False)
    master.connect(interface="virtual", channel=channel, receive_own_messages=False)
    try:
        drive = Cia402Drive(drive_net, "L", DRIVES)
        node = canopen.BaseNode402(DRIVES.left_node, str(EDS_PATH))
        master.add_node(node)
        for w in DRIVES.commissioning():  # with canopen's SDO client
            value = w.value_for(DRIVES.left_node).to_bytes(w.size, "little")
            node.sdo.download(w.index, w.subindex, value)
        node.nmt.wait_for_heartbeat(2.0)
        assert node.nmt.state == "PRE-OPERATIONAL"
        node.setup_402_state_machine(read_pdos=True)
        assert [v.index for v in node.rpdo[1]] == [0x6040, 0x60FF, 0x6060]
        assert [v.index for v in node.tpdo[1]] == [0x6041, 0x606C]
        node.nmt.state = "OPERATIONAL"
        assert node.sdo[0x1019].raw == DRIVES.sync_overflow  # the drive file's, as set
        node.sdo[0x1019].raw = 0  # canopen's SYNC producer sends no counter: say so to the drive
        master.sync.start(0.02)
        node.op_mode = "PROFILED VELOCITY"
        assert node.op_mode == "PROFILED VELOCITY"
        node.state = "OPERATION ENABLED"
        assert node.state == "OPERATION ENABLED" and drive.state == "OPERATION ENABLED"
        node.rpdo[1]["Target velocity"].raw = 50_000
        node.rpdo[1].transmit()
        deadline = time.monotonic() + 2.0
        while node.tpdo_values.get(0x606C) != 50_000 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert node.tpdo_values[0x606C] == 50_000
        assert drive.wheel_speed() == pytest.approx(50_000 / DRIVES.counts_per_m)

        drive.inject_fault(0x2310)
        deadline = time.monotonic() + 2.0
        while node.state != "FAULT" and time.monotonic() < deadline:
            time.sleep(0.01)
        assert node.state == "FAULT" and drive.wheel_speed() == 0.0
        assert node.emcy.log and node.emcy.log[-1].code == 0x2310
        node.reset_from_fault()
        assert node.state == "OPERATION ENABLED" and drive.state == "OPERATION ENABLED"
    finally:
        master.sync.stop()
        master.disconnect()
        drive_net.disconnect()


def test_the_drive_statuswords_read_as_their_states_by_the_librarys_masks():
    for name, sw in STATUSWORD.items():
        mask, value = State402.SW_MASK[name]
        assert sw & mask == value, name
        assert drive_state(sw) == name


def test_the_commissioning_maps_what_the_c_master_assumes_and_the_factory_state_does_not():
    """The drive file's commissioning, applied to the EDS's factory values: RPDO1 = controlword
    + target velocity + mode (7 bytes), TPDO1 = statusword + velocity actual (6), TPDO2 =
    position actual + mode display (5), the predefined connection set's COB-IDs, TPDOs on
    every SYNC, the heartbeats, 0x6007 and velocities in increments; the factory values differ
    in each of mapping, heartbeat, consumer, reaction and units. Every entry written is in the
    EDS, writable and of the size of its data type."""
    od = canopen.import_od(str(EDS_PATH), node_id=DRIVES.left_node)
    n = DRIVES.left_node
    factory = {}
    for index in od:
        obj = od[index]
        for var in obj.values() if hasattr(obj, "values") else [obj]:
            factory[(var.index, var.subindex)] = var.default
    state = dict(factory)
    for w in DRIVES.commissioning():
        var = od[w.index] if w.subindex == 0 and not hasattr(od[w.index], "values") else (
            od[w.index][w.subindex]
        )  # fmt: skip
        assert var.writable and len(var.encode_raw(w.value_for(n))) == w.size, w
        state[(w.index, w.subindex)] = w.value_for(n)

    def mapping(values, index):
        return [values[(index, i)] for i in range(1, values[(index, 0)] + 1)]

    assert mapping(state, 0x1600) == [0x60400010, 0x60FF0020, 0x60600008]
    assert mapping(state, 0x1A00) == [0x60410010, 0x606C0020]
    assert mapping(state, 0x1A01) == [0x60640020, 0x60610008]
    assert state[(0x1400, 1)] == 0x200 + n and state[(0x1800, 1)] == 0x180 + n
    assert state[(0x1801, 1)] == 0x280 + n and state[(0x1014, 0)] == 0x80 + n
    assert state[(0x1400, 2)] == 255 and state[(0x1400, 5)] == DRIVES.rpdo_timeout_ms
    assert state[(0x1800, 2)] == 1 and state[(0x1801, 2)] == 1  # on every SYNC
    assert state[(0x1017, 0)] == DRIVES.drive_heartbeat_ms and state[(0x6007, 0)] == 1
    assert state[(0x1016, 1)] == DRIVES.controller_node << 16 | DRIVES.drive_consumer_ms
    assert state[(0x1019, 0)] == DRIVES.sync_overflow
    assert [state[(0x6094, i)] for i in (1, 2)] == [1, 1] == [state[(0x6093, i)] for i in (1, 2)]
    for key in ((0x1017, 0), (0x1016, 1), (0x6007, 0), (0x6094, 1), (0x1A00, 0), (0x1801, 1)):
        assert factory[key] != state[key], key
    assert od[0x1000].default & 0xFFFF == 402 and od[0x6502].default == 0x4  # pv mode
    for index in (0x1000, 0x1001, 0x1018):  # CiA 301 mandatory
        assert index in od


def test_drive_files_are_checked(tmp_path):
    bad = tmp_path / "d.toml"
    text = (EDS_PATH.parent.parent / "configs" / "drives" / "cia402.toml").read_text()
    bad.write_text(text.replace("left_node = 3", "left_node = 2"))
    clash = r"0x182 is both TPDO1 of the left drive \(node 2\) and WHEEL_FB_R"
    with pytest.raises(ConfigError, match=clash):
        load_drives(bad)
    bad.write_text(text.replace("gear_ratio = 14.0", "gear_ratio = -1.0"))
    with pytest.raises(ConfigError, match=r"\[cia402\]\.gear_ratio: must be >= 0.01"):
        load_drives(bad)
    bad.write_text(text + "\n[extra]\n")
    with pytest.raises(ConfigError, match=r"unknown section \[extra\]"):
        load_drives(bad)
    for value, said in (("1", "0 \\(no counter\\) or 2..240"), ("241", "must be <= 240")):
        bad.write_text(text.replace("sync_overflow = 240", f"sync_overflow = {value}"))
        with pytest.raises(ConfigError, match=said):
            load_drives(bad)
    assert cia402_collisions(DRIVES) == []


# -- the C master through cffi --------------------------------------------------------------
def _keep(*_):
    pass


def _master(lib, drives=STATE_DRIVES, commissioned=True):
    """A C master of `drives`; `commissioned`: as after its commissioning writes (the tests of
    the state machine start there)."""
    m = lib.ffi.new("nav_cia402_t *")
    p = cia402_params(lib, drives)
    assert lib.lib.nav_cia402_init(m, p) == lib.lib.NAV_OK
    weakref.finalize(m, _keep, p)  # the params and their table live while the master does
    if commissioned:
        for d in m.drive:
            d.sdo_next = m.p.n_sdo
    return m


def _state(lib, m, wheel, nmt, statusword):
    """Tell master m that drive `wheel` is in NMT state `nmt` with `statusword`."""
    n = DRIVES.left_node if wheel == 0 else DRIVES.right_node
    assert lib.lib.nav_cia402_rx(m, frame(lib, 0x700 + n, [nmt])) == lib.lib.NAV_OK
    sw = statusword.to_bytes(2, "little") + (0).to_bytes(4, "little")
    assert lib.lib.nav_cia402_rx(m, frame(lib, 0x180 + n, sw)) == lib.lib.NAV_OK


def _rpdo(frames, node):
    (data,) = [d for i, d in frames if i == 0x200 + node]
    assert len(data) == 7 and data[6] == 3  # profile velocity, every time
    return int.from_bytes(data[:2], "little"), int.from_bytes(data[2:6], "little", signed=True)


def test_c_master_steps_each_state_towards_operation_enabled_and_resets_faults(lib):
    m = _master(lib)
    L = DRIVES.left_node
    frames = tick(lib, m)
    assert (0x700 + DRIVES.controller_node, b"\x05") in frames  # its heartbeat, operational
    assert _rpdo(frames, L) == (0x0000, 0)  # nothing heard yet: disable voltage
    assert lib.lib.nav_cia402_rx(m, frame(lib, 0x700 + L, [0x7F])) == lib.lib.NAV_OK
    assert (0x000, bytes([0x01, L])) in tick(lib, m)  # pre-operational -> NMT start
    steps = {
        "SWITCH ON DISABLED": 0x0006,
        "READY TO SWITCH ON": 0x0007,
        "SWITCHED ON": 0x000F,
        "OPERATION ENABLED": 0x000F,
        "QUICK STOP ACTIVE": 0x0000,
        "NOT READY TO SWITCH ON": 0x0000,
    }
    for state, cw in steps.items():
        _state(lib, m, 0, 0x05, STATUSWORD[state])
        assert _rpdo(tick(lib, m, (0.5, 0.5)), L)[0] == cw, state
    # a fault: bit 7 rises (reset), falls, rises again while the fault stays
    _state(lib, m, 0, 0x05, STATUSWORD["FAULT"])
    assert [_rpdo(tick(lib, m), L)[0] for _ in range(3)] == [0x0080, 0x0000, 0x0080]
    assert m.counters.faults == 1 and m.counters.fault_resets == 2
    # not run (refused policy): every powered state goes to switch on disabled
    for state in ("READY TO SWITCH ON", "SWITCHED ON", "OPERATION ENABLED"):
        _state(lib, m, 0, 0x05, STATUSWORD[state])
        assert _rpdo(tick(lib, m, run=0), L)[0] == 0x0000


def test_c_master_sends_velocity_only_to_an_enabled_drive_in_its_units(lib):
    m = _master(lib)
    L, R = DRIVES.left_node, DRIVES.right_node
    for w in (0, 1):
        _state(lib, m, w, 0x05, STATUSWORD["OPERATION ENABLED"])
    frames = tick(lib, m, (0.5, 0.5))
    k = DRIVES.counts_per_m
    assert _rpdo(frames, L) == (0x000F, round(0.5 * k))
    assert _rpdo(frames, R) == (0x000F, -round(0.5 * k))  # mounted mirrored
    for bad in (float("nan"), float("inf"), 1e9):
        for w in (0, 1):
            _state(lib, m, w, 0x05, STATUSWORD["OPERATION ENABLED"])
        assert _rpdo(tick(lib, m, (bad, 0.5)), L)[1] == 0
    # an EMCY zeroes that tick's command; the next tick drives again
    for w in (0, 1):
        _state(lib, m, w, 0x05, STATUSWORD["OPERATION ENABLED"])
    emcy = frame(lib, 0x80 + L, [0x10, 0x82, 0x11, 0, 0, 0, 0, 0])
    assert lib.lib.nav_cia402_rx(m, emcy) == lib.lib.NAV_OK
    assert _rpdo(tick(lib, m, (0.5, 0.5)), L)[1] == 0 and m.counters.emcy == 1
    for w in (0, 1):
        _state(lib, m, w, 0x05, STATUSWORD["OPERATION ENABLED"])
    assert _rpdo(tick(lib, m, (0.5, 0.5)), L)[1] == round(0.5 * k)


def test_c_master_times_out_a_silent_drive_and_reads_positions_with_wrap(lib):
    m = _master(lib)
    for w in (0, 1):
        _state(lib, m, w, 0x05, STATUSWORD["OPERATION ENABLED"])
    for _ in range(DRIVES.drive_timeout_ticks):
        tick(lib, m)
    assert m.counters.heartbeat_lost == 0 and lib.lib.nav_cia402_enabled(m, 0)
    tick(lib, m)
    assert m.counters.heartbeat_lost == 2 and not lib.lib.nav_cia402_enabled(m, 0)
    pos = lib.ffi.new("int32_t *")
    assert lib.lib.nav_cia402_take_position(m, 1, pos) == 0
    R = DRIVES.right_node
    raw = (-(2**31)).to_bytes(4, "little", signed=True) + b"\x03"
    assert lib.lib.nav_cia402_rx(m, frame(lib, 0x280 + R, raw)) == lib.lib.NAV_OK
    assert lib.lib.nav_cia402_take_position(m, 1, pos) == 1 and pos[0] == -(2**31)  # -(-2^31) wraps
    assert lib.lib.nav_cia402_take_position(m, 1, pos) == 0


def test_c_master_refuses_bad_params_and_bad_frames_changing_only_their_counter(lib):
    ffi, L = lib.ffi, lib.lib
    m = _master(lib)
    before = bytes(ffi.buffer(m))
    for can_id, data in (
        (0x180 + DRIVES.left_node, b"\x37\x02\x00\x00\x00"),  # TPDO1 of 5 bytes
        (0x280 + DRIVES.left_node, b"\x00" * 6),
        (0x80 + DRIVES.left_node, b"\x10\x82"),
        (0x700 + DRIVES.left_node, b""),
    ):
        assert L.nav_cia402_rx(m, frame(lib, can_id, data)) == L.NAV_E_RANGE
    after = bytes(ffi.buffer(m))
    m.counters.wrong_length -= 4
    assert bytes(ffi.buffer(m)) == before and after != before
    assert L.nav_cia402_rx(m, frame(lib, 0x185, b"\x00" * 6)) == L.NAV_E_RANGE  # not ours
    assert bytes(ffi.buffer(m)) == before and not L.nav_cia402_owns(m, 0x185)
    for field, value in (("controller_id", DRIVES.left_node), ("drive_timeout_ticks", 0)):
        p = cia402_params(lib, DRIVES)
        setattr(p, field, value)
        assert L.nav_cia402_init(m, p) == L.NAV_E_ARG and bytes(ffi.buffer(m)) == before
    for value in (0.0, float("nan"), -1.0):
        p = cia402_params(lib, DRIVES)
        p.counts_per_m = value
        assert L.nav_cia402_init(m, p) == L.NAV_E_ARG and bytes(ffi.buffer(m)) == before
    p = cia402_params(lib, DRIVES)
    p.polarity = [1, 0]
    assert L.nav_cia402_init(m, p) == L.NAV_E_ARG and bytes(ffi.buffer(m)) == before


# -- closed loop ----------------------------------------------------------------------------
class _Stop(Exception):
    """Ends an episode from its tick hook once the test has seen what it needs."""


def _episode(cfg, hallway, fixture_policy, seed=1, on_tick=None, **kw):
    return run_hil_episode(cfg, hallway, fixture_policy, seed, on_tick=on_tick, drives=DRIVES, **kw)


def test_hil_with_cia402_drives_reaches_the_goal_as_with_blurnavs_drives(
    cfg, hallway, fixture_policy, bus
):
    """Same episode, same seed: the encoder counts differ from blurnav's 10 um position units,
    so a decision at a threshold may flip; the time stays within two decision periods (the
    100-episode paired comparison is `make hil-cia402`). On vcan0 too, where the kernel has it."""
    for seed in (1, 2) if bus["interface"] == "virtual" else (1,):
        a = _episode(cfg, hallway, fixture_policy, seed, **bus)
        b = run_hil_episode(cfg, hallway, fixture_policy, seed, **bus)
        assert a.outcome == b.outcome == "goal"
        assert abs(a.time_s - b.time_s) <= 2 * cfg.policy.decision_period + 1e-9
        master, up = a.link.drives["master"], a.link.drives["bring_up"]
        assert up["nmt_starts"] == 2 and up["sdo_writes"] == 2 * len(DRIVES.commissioning())
        assert up["sdo_aborts"] == up["sdo_timeouts"] == up["enable_timeouts"] == 0
        assert set(master.values()) == {0}  # the episode: no start, no EMCY, no fault
        assert a.link.controller["wrong_length"] == 0 and sum(a.link.refused.values()) == 0


@pytest.mark.parametrize("overflow", [240, 5, 0])
def test_the_cia402_profile_speaks_cia_301s_sync_and_the_drives_refuse_any_other(
    cfg, hallway, fixture_policy, overflow, tmp_path
):
    """With CiA 402 drives the SYNC is CiA 301's: one byte counting 1..sync_overflow (0x1019),
    or no data for 0, never blurnav's 4-byte Tick and Epoch (a drive that checks answers EMCY
    0x8240, unexpected SYNC data length). A HIL episode: every SYNC on the bus is of that form,
    the drives set 0x1019 from the drive file and refused none, the controller none, the goal
    is reached. A drive of that file given blurnav's SYNC answers EMCY 0x8240 and no PDO."""
    import dataclasses

    drives = dataclasses.replace(DRIVES, sync_overflow=overflow)
    seen = {}

    def hook(k, nodes):
        seen["drives"] = (nodes["motor_l"], nodes["motor_r"])

    log = tmp_path / "bus.asc"
    r = run_hil_episode(cfg, hallway, fixture_policy, 1, drives=drives, on_tick=hook, log_path=log)
    assert r.success
    syncs = [bytes(m.data) for m in can.LogReader(str(log)) if m.arbitration_id == 0x80]
    if overflow:
        counts = [d[0] for d in syncs]
        assert all(len(d) == 1 for d in syncs) and set(counts) <= set(range(1, overflow + 1))
        assert all(b == a % overflow + 1 for a, b in zip(counts, counts[1:], strict=False))
        assert len(syncs) < overflow or max(counts) == overflow  # it wrapped where it should
    else:
        assert syncs and all(d == b"" for d in syncs)
    for m in seen["drives"]:
        assert m.node.sdo[0x1019].raw == overflow and "sync_length" not in m.refused
        assert 0x8240 not in m.emcy_sent
    assert r.link.controller["wrong_length"] == 0
    # one drive of this file, alone on a bus, given blurnav's 4-byte SYNC and then its own
    channel = f"sync-{uuid.uuid4().hex}"
    net, tester = canopen.Network(), can.Bus(interface="virtual", channel=channel)
    net.connect(interface="virtual", channel=channel, receive_own_messages=False)
    try:
        drive = Cia402Drive(net, "L", drives)
        _commission(tester, drives.left_node, drives.commissioning())
        tester.send(can.Message(arbitration_id=0, data=[1, drives.left_node], is_extended_id=False))
        deadline = time.monotonic() + 2.0
        while drive.nmt_state != "OPERATIONAL" and time.monotonic() < deadline:
            time.sleep(0.01)
        while tester.recv(timeout=0) is not None:
            pass  # boot-up and heartbeats so far
        good = bytes([1]) if overflow else b""
        for data, want in ((bytes(4), "EMCY"), (good, "TPDO")):
            tester.send(can.Message(arbitration_id=0x80, data=data, is_extended_id=False))
            got, until = [], time.monotonic() + 0.3  # the drive answers within; heartbeats go on
            while time.monotonic() < until:
                if (m := tester.recv(timeout=0.05)) is not None:
                    got.append(m.arbitration_id)
            emcy, tpdo = 0x80 + drives.left_node, 0x180 + drives.left_node
            if want == "EMCY":
                assert emcy in got and tpdo not in got and drive.emcy_sent[-1] == 0x8240
            else:
                assert tpdo in got and drive.refused.get("sync_length") == 1
    finally:
        net.disconnect()
        tester.shutdown()


def test_the_c_node_of_the_cia402_profile_takes_cia_301s_sync_and_refuses_blurnavs(cfg, idle_bus):
    """The C node with CiA 402 drives: a 1-byte SYNC is its counter, an empty one counts on,
    blurnav's 4-byte SYNC (or any longer) is the wrong length, counted, and changes nothing."""
    from blurnav.runtime_py.can_node import CanControllerNode

    node = CanControllerNode(idle_bus, cfg, ClusterPolicy.load(FIXTURE), drives=DRIVES)
    lib, n = node.m.lib, node._node

    def sync(data):
        return node.receive(can.Message(arbitration_id=0x80, data=data, is_extended_id=False))

    assert sync(bytes([7])) == lib.NAV_OK and (n.sync_tick, n.synced, n.epoch) == (7, 1, 0)
    assert sync(b"") == lib.NAV_OK and n.sync_tick == 8
    for data in (bytes(4), bytes(2)):
        assert sync(data) == lib.NAV_E_RANGE and n.sync_tick == 8
    assert n.counters.wrong_length == 2


def test_a_drive_fault_mid_run_stops_both_wheels_until_the_fault_is_reset(
    cfg, hallway, fixture_policy
):
    """Over-current on the left drive at tick 40 for 0.3 s: the drive faults and sends EMCY; the
    controller zeroes both wheels, resets the fault once the cause is gone, steps the drive back
    to operation enabled and drives on to the goal."""
    speeds = {}

    def hook(k, nodes):
        left, right = nodes["motor_l"], nodes["motor_r"]
        if k == 40:
            left.inject_fault(0x2310, hold_s=0.3)
        speeds[k] = (left.wheel_speed(), right.wheel_speed(), left.state)

    r = _episode(cfg, hallway, fixture_policy, on_tick=hook)
    assert r.outcome == "goal"
    m = r.link.drives["master"]
    assert m["emcy"] >= 1 and m["faults"] == 1 and m["fault_resets"] >= 1
    assert r.link.drives["L"]["emcy"][0] == 0x2310
    stopped = [k for k in range(41, 60) if speeds[k][1] == 0.0]  # the healthy wheel too
    assert len(stopped) >= 4 and stopped[0] == 41
    assert speeds[stopped[-1] + 1][2] == "OPERATION ENABLED"
    assert all(speeds[k][0] == 0.0 for k in stopped)


def test_a_silent_controller_makes_the_drives_stop_by_their_heartbeat_consumer(
    cfg, hallway, fixture_policy
):
    """The controller falls silent after tick 40: each drive's heartbeat consumer (0x1016, 250
    ms) expires and its abort-connection option (0x6007 = 1) puts it in FAULT with EMCY 0x8130,
    wheels at zero, as a real drive would without its master."""
    seen = {}

    def hook(k, nodes):
        if k == 40:
            nodes["nav"].bus.silent = True
        seen[k] = [(m.state, m.wheel_speed()) for m in (nodes["motor_l"], nodes["motor_r"])]
        if k == 50:
            raise _Stop

    with pytest.raises(_Stop):
        _episode(cfg, hallway, fixture_policy, on_tick=hook, faults={"nav": {}})
    assert seen[40][0] == ("OPERATION ENABLED", seen[40][0][1]) and seen[40][0][1] > 0
    first = min(k for k in seen if seen[k][0][0] == "FAULT")
    assert 42 <= first <= 44  # 0.25 s of silence, checked at each tick
    assert all(s == ("FAULT", 0.0) for k in range(first, 51) for s in seen[k])


def test_a_heartbeat_alone_never_keeps_a_wheel_turning(cfg, hallway, fixture_policy):
    """The controller dies after tick 40 and a stuck gateway repeats its heartbeat (0x701 [05])
    every tick: the drives' heartbeat consumers stay content, but no RPDO1 comes, and each
    drive's RPDO1 event timer (0x1400:05, 250 ms, deadline monitoring) expires: EMCY 0x8250,
    FAULT, wheels at zero. Before, both drives ran on at about 1 m/s for 1,436 ticks."""
    seen, gateway = {}, {}

    def hook(k, nodes):
        if k == 40:
            nodes["nav"].bus.silent = True
            gateway["bus"] = can.Bus(interface="virtual", channel=gateway["channel"])
        if k >= 40:
            hb = can.Message(arbitration_id=0x700 + DRIVES.controller_node, data=[0x05],
                             is_extended_id=False)  # fmt: skip
            gateway["bus"].send(hb)
        seen[k] = [(m.state, m.wheel_speed()) for m in (nodes["motor_l"], nodes["motor_r"])]
        seen["emcy"] = [m.emcy_sent for m in (nodes["motor_l"], nodes["motor_r"])]
        seen["hb_lost"] = [m.refused.get("heartbeat_lost", 0) for m in (nodes["motor_l"],)]
        if k == 60:
            raise _Stop

    gateway["channel"] = f"gateway-{uuid.uuid4().hex}"
    try:
        with pytest.raises(_Stop):
            _episode(
                cfg, hallway, fixture_policy, on_tick=hook, faults={"nav": {}},
                channel=gateway["channel"],
            )  # fmt: skip
    finally:
        if "bus" in gateway:
            gateway["bus"].shutdown()
    assert seen[40][0][0] == "OPERATION ENABLED" and seen[40][0][1] > 0
    assert seen["hb_lost"] == [0]  # the repeated heartbeat kept the consumer content
    first = min(k for k in range(41, 61) if seen[k][0][0] == "FAULT")
    assert 42 <= first <= 44  # 0.25 s without a command, checked at each tick
    assert all(s == ("FAULT", 0.0) for k in range(first, 61) for s in seen[k])
    assert all(0x8250 in e for e in seen["emcy"])


def test_a_drive_whose_heartbeat_stops_is_taken_for_lost_and_driven_again_when_it_returns(
    cfg, hallway, fixture_policy
):
    seen = {}

    def hook(k, nodes):
        left = nodes["motor_l"]
        if k == 40:
            left.node.nmt.stop_heartbeat()
        if k == 60:
            left.node.nmt.start_heartbeat(DRIVES.drive_heartbeat_ms)
        seen[k] = (nodes["nav"].drive_status(0)["enabled"], nodes["motor_r"].wheel_speed())

    r = _episode(cfg, hallway, fixture_policy, on_tick=hook)
    assert r.outcome == "goal" and r.link.drives["master"]["heartbeat_lost"] == 1
    lost = [k for k in range(40, 70) if not seen[k][0]]
    assert lost[0] == 40 + DRIVES.drive_timeout_ticks and max(lost) >= 60
    # from the tick after it is taken for lost, both wheels stop until it drives again
    assert all(seen[k][1] == 0.0 for k in lost[1:])


@pytest.mark.parametrize("boot_up_lost", [False, True])
def test_a_drive_that_reboots_mid_run_is_commissioned_again_even_if_its_boot_up_is_lost(
    cfg, hallway, fixture_policy, boot_up_lost
):
    """The left drive power-cycles at tick 40: it comes up in its factory state (no heartbeat,
    another mapping, rpm). With its boot-up heard, the master commissions it again; with the
    boot-up lost, its heartbeat times out, the master sends it an NMT reset communication and
    then commissions it. Both wheels stand until it is enabled again; the goal is reached."""
    seen = {}

    def hook(k, nodes):
        if k == 40:
            nodes["motor_l"].reboot(boot_up_lost=boot_up_lost)
        seen[k] = (nodes["nav"].drive_status(0)["enabled"], nodes["motor_r"].wheel_speed())

    r = _episode(cfg, hallway, fixture_policy, on_tick=hook)
    assert r.outcome == "goal"
    m = r.link.drives["master"]
    assert m["drive_resets"] == (1 if boot_up_lost else 0)
    assert m["sdo_writes"] == len(DRIVES.commissioning()) and m["sdo_aborts"] == 0
    down = [k for k in range(40, max(seen) + 1) if not seen[k][0]]
    assert down and down[0] <= 40 + DRIVES.drive_timeout_ticks + 1
    assert down == list(range(down[0], down[-1] + 1))  # one outage, then it drives on
    assert all(seen[k][1] == 0.0 for k in down[1:])  # the right wheel stands with it


def test_an_nmt_stop_of_a_drive_is_undone_by_the_controller(cfg, hallway, fixture_policy):
    """Another master stops the left drive (NMT stop): it leaves operational, its abort-connection
    reaction faults it, its heartbeat reports STOPPED; the controller sends NMT start, resets the
    fault, re-enables and reaches the goal."""
    bus = {}

    def hook(k, nodes):
        if k == 40:
            bus["b"] = can.Bus(interface="virtual", channel=bus["channel"])
            stop = [0x02, DRIVES.left_node]  # NMT stop remote node
            bus["b"].send(can.Message(arbitration_id=0, data=stop, is_extended_id=False))
        if k == 41:
            assert nodes["motor_l"].nmt_state == "STOPPED" and nodes["motor_l"].state == "FAULT"

    bus["channel"] = f"nmt-{uuid.uuid4().hex}"
    try:
        r = _episode(cfg, hallway, fixture_policy, on_tick=hook, channel=bus["channel"])
    finally:
        if "b" in bus:
            bus["b"].shutdown()
    assert r.outcome == "goal"
    m = r.link.drives["master"]
    assert m["nmt_starts"] >= 1 and m["faults"] == 1 and m["fault_resets"] >= 1


@pytest.mark.parametrize("who", ["nav", "motor_l"])
def test_pdos_of_the_wrong_length_are_refused_and_counted(cfg, hallway, fixture_policy, who):
    """Every 10th RPDO to the left drive (or TPDO1 from it) loses its last byte: the drive (the
    controller) refuses it by its length and counts it; a drive answers with EMCY 0x8210, and the
    controller zeroes that tick's command. The robot still reaches the goal."""
    count = {"n": 0, "cut": 0, "on": False}  # on from the end of the episode's first tick
    target = 0x200 + DRIVES.left_node if who == "nav" else 0x180 + DRIVES.left_node

    def mutate(msg):
        if msg.arbitration_id == target and count["on"]:
            count["n"] += 1
            if count["n"] % 10 == 0:
                count["cut"] += 1
                return can.Message(arbitration_id=target, data=msg.data[:-1], is_extended_id=False)
        return msg

    def hook(k, nodes):
        count["on"] = True

    r = _episode(cfg, hallway, fixture_policy, on_tick=hook, faults={who: {"mutate": mutate}})
    assert r.outcome == "goal"
    shortened = count["cut"]
    if who == "nav":
        assert r.link.drives["L"]["refused"]["wrong_length"] == shortened > 0
        assert r.link.drives["L"]["emcy"].count(0x8210) == shortened
        assert r.link.drives["master"]["emcy"] == shortened
    else:
        assert r.link.drives["master"]["wrong_length"] == shortened > 0
        assert r.link.controller["wrong_length"] == shortened


def test_the_drive_clock_is_the_simulation_clock():
    """The drive's heartbeat runs on advance(now), not on wall time: no frame until the period
    has passed in simulated time, however long the wall clock waits."""
    from blurnav.sim.cia402 import SimClockNetwork

    channel = f"clk-{uuid.uuid4().hex}"
    a = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    b = can.Bus(interface="virtual", channel=channel, receive_own_messages=False)
    try:
        drive = Cia402Drive(SimClockNetwork(a), "L", DRIVES)
        boot = b.recv(timeout=0)
        assert boot.arbitration_id == 0x700 + DRIVES.left_node and bytes(boot.data) == b"\x00"
        drive.advance(0.0, 0.5)
        assert b.recv(timeout=0) is None  # factory state: no heartbeat
        drive.node.sdo[0x1017].raw = DRIVES.drive_heartbeat_ms  # as commissioning writes it
        time.sleep(0.15)
        assert b.recv(timeout=0) is None
        drive.advance(0.0, 0.5 + DRIVES.drive_heartbeat_ms / 1000)
        hb = b.recv(timeout=0)
        assert hb.arbitration_id == 0x700 + DRIVES.left_node and bytes(hb.data) == b"\x7f"
        assert np.isclose(drive.position, 0.0)
    finally:
        a.shutdown()
        b.shutdown()


# -- drives that do not come up -----------------------------------------------------------
def test_c_master_reports_a_drive_stuck_short_of_operation_enabled_at_its_time_limit(lib):
    """Asked to drive, the left drive stays in SWITCHED ON: nav_cia402_stuck is 0 for
    enable_timeout_ticks - 1 ticks and 1 from the tick that reaches the limit (counted once),
    while the enabled right drive is never stuck; enabled again, it is not stuck; not asked
    to drive (run = 0), nothing counts."""
    m, limit = _master(lib), DRIVES.enable_timeout_ticks
    stuck = lambda w: lib.lib.nav_cia402_stuck(m, w)  # noqa: E731
    for k in range(1, limit + 5):
        _state(lib, m, 0, 0x05, STATUSWORD["SWITCHED ON"])
        _state(lib, m, 1, 0x05, STATUSWORD["OPERATION ENABLED"])
        tick(lib, m, (0.5, 0.5))
        assert stuck(0) == (k >= limit), k
        assert stuck(1) == 0
    assert m.counters.enable_timeouts == 1
    _state(lib, m, 0, 0x05, STATUSWORD["OPERATION ENABLED"])
    tick(lib, m, (0.5, 0.5))
    assert stuck(0) == 0 and m.drive[0].waiting_ticks == 0
    for _ in range(limit + 5):
        _state(lib, m, 0, 0x05, STATUSWORD["SWITCHED ON"])
        _state(lib, m, 1, 0x05, STATUSWORD["OPERATION ENABLED"])
        tick(lib, m, run=0)
    assert stuck(0) == 0 and m.counters.enable_timeouts == 1


def _hold_switched_on(drive, held):
    """Make `drive` refuse to enable operation while held["on"]: a drive stuck in SWITCHED ON."""
    real = drive._controlword

    def controlword(cw):
        real(cw)
        if held["on"] and drive.state == "OPERATION ENABLED":
            drive.state = "SWITCHED ON"
            drive._set_statusword()

    drive._controlword = controlword


def test_a_drive_stuck_in_switched_on_is_a_drive_fault_the_controller_reports(
    cfg, hallway, fixture_policy
):
    """From tick 40 to 80 the left drive drops to SWITCHED ON and will not enable. The
    controller commands zero to both wheels, reports NAV_STATUS Mode 4 (drive_fault) from the
    tick its wait reaches enable_timeout_ticks, and drives on to the goal once the drive is
    enabled again. Before, it stalled the robot for 1,450 ticks reporting `run`, every
    counter at 0."""
    held, seen = {"on": False}, {}

    def hook(k, nodes):
        left = nodes["motor_l"]
        if k == 0:
            _hold_switched_on(left, held)
        if k == 40:
            held["on"] = True
            left.state = "SWITCHED ON"
            left._set_statusword()
        if k == 80:
            held["on"] = False
        seen[k] = (nodes["nav"].mode, nodes["motor_r"].wheel_speed())

    r = _episode(cfg, hallway, fixture_policy, on_tick=hook)
    assert r.outcome == "goal"
    faulted = [k for k in seen if seen[k][0] == "drive_fault"]
    assert faulted[0] == 40 + DRIVES.enable_timeout_ticks, faulted[0]
    assert faulted == list(range(faulted[0], faulted[-1] + 1)) and 80 <= faulted[-1] <= 83
    assert all(seen[k][1] == 0.0 for k in range(42, 81))  # the healthy wheel stands too
    assert r.link.controller["drive_faults"] == 1
    assert r.link.drives["master"]["enable_timeouts"] == 1


def test_blurnav_hil_says_in_one_line_when_the_drives_never_come_up(monkeypatch, capsys):
    from blurnav.trainer import cli

    monkeypatch.setattr(Cia402Drive, "_controlword", lambda self, cw: None)  # never leaves
    code = cli.main([
        "hil", "--policy", f"clusters:{FIXTURE}", "--motor-profile", "cia402",
        "--episodes", "1", "--workers", "1", "--json",
    ])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1, err
    assert "did not reach operation enabled" in err and "SWITCH ON DISABLED" in err


def test_c_master_forgets_a_drives_statusword_when_its_heartbeat_says_not_operational(lib):
    """A drive in operation enabled whose heartbeat then says pre-operational (0x7F) is not
    enabled, and stays not enabled when its heartbeat says operational again, until a new
    TPDO1 brings a statusword: the old one is of a state the drive has left."""
    m = _master(lib)
    _state(lib, m, 0, 0x05, STATUSWORD["OPERATION ENABLED"])
    assert lib.lib.nav_cia402_enabled(m, 0) == 1
    n = DRIVES.left_node
    assert lib.lib.nav_cia402_rx(m, frame(lib, 0x700 + n, [0x7F])) == lib.lib.NAV_OK
    assert lib.lib.nav_cia402_enabled(m, 0) == 0 and m.drive[0].have_status == 0
    assert lib.lib.nav_cia402_rx(m, frame(lib, 0x700 + n, [0x05])) == lib.lib.NAV_OK
    assert lib.lib.nav_cia402_enabled(m, 0) == 0  # operational, but no statusword since
    _state(lib, m, 0, 0x05, STATUSWORD["OPERATION ENABLED"])
    assert lib.lib.nav_cia402_enabled(m, 0) == 1
