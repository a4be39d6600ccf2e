"""The bxCAN driver of the STM32F405 board layer against a register-level model of the
peripheral (runtime_c/tests/bxcan_model.c): the initialization handshake, bit timing, acceptance
filters, transmit mailboxes, receive FIFO 0 with overrun, the error states, and one closed-loop
HIL episode whose every frame passes through the driver."""

import shutil

import pytest

from blurnav.trainer.hil import run_hil_episode
from tools.bxcan import NODE_RX_IDS, TIMING_500K_AT_42MHZ, BxcanController, bxcan_module

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")


@pytest.fixture()
def m(fixture_policy):
    mod = bxcan_module()
    mod.lib.bxcan_model_reset()
    return mod


def _init(m, ids=NODE_RX_IDS, **timing):
    ffi, lib = m.ffi, m.lib
    drv = ffi.new("nav_bxcan_t *")
    t = ffi.new("nav_bxcan_timing_t *", {**TIMING_500K_AT_42MHZ, **timing})
    st = lib.nav_bxcan_init(
        drv, ffi.addressof(lib.bxcan_model_regs), t, ffi.new("uint16_t[]", list(ids)), len(ids)
    )
    return drv, st


def _frame(m, id_, ide=0, rtr=0, data=b"\x01\x02"):
    return m.ffi.new(
        "bxcan_model_frame_t *",
        {"id": id_, "ide": ide, "rtr": rtr, "len": len(data), "data": data.ljust(8, b"\0")},
    )


def test_init_handshake_timing_and_modes(m):
    drv, st = _init(m)
    lib, regs = m.lib, m.lib.bxcan_model_regs
    assert st == lib.NAV_OK and drv.ready == 1
    # BTR is writable only in initialization mode: the driver programmed it there
    assert regs.BTR == (1 << 20) | (10 << 16) | 5  # SJW 1, TS2 2, TS1 11, BRP 6
    assert regs.MCR & 0b11 == 0 and regs.MCR & (1 << 6) and regs.MCR & (1 << 2)  # ABOM, TXFP
    assert regs.MSR & 0b11 == 0  # normal mode: neither INAK nor SLAK
    assert regs.FMR & 1 == 0 and regs.FA1R == 0b11  # 7 ids: two banks active
    assert regs.FM1R & 0b11 == 0b11 and regs.FS1R & 0b11 == 0 and regs.FFA1R & 0b11 == 0


def test_a_handshake_that_never_completes_times_out(m):
    lib = m.lib
    lib.bxcan_model_set_handshake(5000, 1)  # INAK would take more reads than the bound
    assert _init(m)[1] == lib.NAV_E_TIMEOUT
    lib.bxcan_model_reset()
    lib.bxcan_model_set_handshake(2, 0)  # a bus held dominant: initialization is never left
    drv, st = _init(m)
    assert st == lib.NAV_E_TIMEOUT and drv.ready == 0


@pytest.mark.parametrize(
    "bad",
    [{"brp": 0}, {"brp": 1025}, {"ts1": 17}, {"ts2": 9}, {"sjw": 5}, {"ids": [0x800]}, {"ids": []}],
)
def test_init_refuses_bad_arguments(m, bad):
    ids = bad.pop("ids", NODE_RX_IDS)
    assert _init(m, ids, **bad)[1] == m.lib.NAV_E_ARG


def test_the_filters_take_exactly_the_nodes_standard_data_frames(m):
    _init(m)
    lib = m.lib
    for i in NODE_RX_IDS:
        assert lib.bxcan_model_deliver(_frame(m, i)) == 1, hex(i)
    assert lib.bxcan_model_fifo_level() == 3  # full after three: the rest overwrote the last
    for other in (0x000, 0x081, 0x101, 0x102, 0x401, 0x7FF):  # the controller's own frames too
        assert lib.bxcan_model_deliver(_frame(m, other)) == 0, hex(other)
    assert lib.bxcan_model_deliver(_frame(m, 0x080, rtr=1)) == 0  # a remote SYNC
    assert lib.bxcan_model_deliver(_frame(m, 0x080, ide=1)) == 0  # extended id 0x80
    assert lib.bxcan_model_deliver(_frame(m, 0x080 << 18, ide=1)) == 0  # same 11 top bits


def test_fifo_order_release_and_overrun(m):
    drv, _ = _init(m)
    lib, ffi = m.lib, m.ffi
    out = ffi.new("nav_can_frame_t *")
    assert lib.nav_bxcan_receive(drv, out) == 0  # empty
    for k, i in enumerate((0x181, 0x182, 0x201, 0x202)):  # the 4th overruns the 3-deep FIFO
        lib.bxcan_model_deliver(_frame(m, i, data=bytes([k, 0xAA])))
    got = []
    while lib.nav_bxcan_receive(drv, out):
        got.append((out.id, out.len, bytes(out.data)[: out.len]))
    # RFLM = 0: the newest frame overwrote the last one in the FIFO
    assert got == [(0x181, 2, b"\x00\xaa"), (0x182, 2, b"\x01\xaa"), (0x202, 2, b"\x03\xaa")]
    assert drv.rx_frames == 3 and drv.rx_overruns == 1
    assert lib.bxcan_model_fifo_level() == 0


def test_three_mailboxes_then_busy_in_request_order(m):
    drv, _ = _init(m)
    lib, ffi = m.lib, m.ffi
    lib.bxcan_model_set_hold_tx(1)
    frames = [
        ffi.new("nav_can_frame_t *", {"id": 0x101 + k, "len": 8, "data": bytes(range(k, k + 8))})
        for k in range(4)
    ]
    assert [lib.nav_bxcan_send(drv, f) for f in frames] == [lib.NAV_OK] * 3 + [lib.NAV_E_BUSY]
    assert drv.tx_frames == 3 and drv.tx_busy == 1
    sent = ffi.new("bxcan_model_frame_t *")
    assert lib.bxcan_model_transmit(sent, 1) == 1
    assert (sent.id, sent.len, bytes(sent.data)) == (0x101, 8, bytes(range(8)))
    assert lib.nav_bxcan_send(drv, frames[3]) == lib.NAV_OK  # a mailbox is free again
    ids = []
    while lib.bxcan_model_transmit(sent, 1):
        ids.append(sent.id)
    assert ids == [0x102, 0x103, 0x104]  # transmit FIFO priority: in request order
    bad = ffi.new("nav_can_frame_t *", {"id": 0x800, "len": 1})
    assert lib.nav_bxcan_send(drv, bad) == lib.NAV_E_ARG


def test_transmit_errors_error_passive_and_bus_off_are_counted(m):
    drv, _ = _init(m)
    lib, ffi = m.lib, m.ffi
    lib.bxcan_model_set_hold_tx(1)
    lib.nav_bxcan_send(drv, ffi.new("nav_can_frame_t *", {"id": 0x101, "len": 1}))
    lib.bxcan_model_transmit(ffi.new("bxcan_model_frame_t *"), 0)  # ended in an error
    for tec, rec in ((100, 0), (130, 0), (130, 0), (300, 0), (0, 0), (0, 140)):
        lib.bxcan_model_set_error_counters(tec, rec)
        esr = lib.nav_bxcan_errors(drv)
    assert drv.tx_failed == 1
    assert drv.error_passive == 2  # entries: at TEC 130, at REC 140 (not again at 130, 300)
    assert drv.bus_off == 1
    assert (esr >> 24) & 0xFF == 140


def test_one_closed_loop_episode_through_the_driver(cfg, hallway, fixture_policy):
    """The controller node on the HIL bus only through nav_bxcan and the modelled registers:
    it reaches the goal with the frames the node sends in process, tick for tick."""
    seen, via, direct = {}, [], []

    def controller(bus):
        seen["c"] = BxcanController(bus, cfg, fixture_policy)
        return seen["c"]

    r = run_hil_episode(
        cfg,
        hallway,
        fixture_policy,
        1,
        controller=controller,
        on_tick=lambda k, n: via.append([bytes(x.data) for x in n["nav"].sent]),
        sync_seed=7,  # the same epoch and Tick offset in both runs: the same bytes
    )
    h = run_hil_episode(
        cfg,
        hallway,
        fixture_policy,
        1,
        on_tick=lambda k, n: direct.append([bytes(x.data) for x in n["nav"].sent]),
        sync_seed=7,
    )
    assert r.success and (r.outcome, r.ticks, r.time_s) == (h.outcome, h.ticks, h.time_s)
    assert via == direct
    d = seen["c"].driver
    assert d["tx_frames"] == 4 * r.ticks and d["tx_busy"] == 0 and d["rx_overruns"] == 0
    # every frame of the devices passed the filters and FIFO 0 (the node's own never come back)
    assert d["rx_frames"] == r.link.frames - 4 * r.ticks and seen["c"].filtered == 0
