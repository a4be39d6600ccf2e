"""The bxCAN driver (runtime_c/board/stm32f405/nav_bxcan.c) on the host, behind a register-level
model of the peripheral (runtime_c/tests/bxcan_model.c), through cffi.

`bxcan_module()` builds one module of the whole runtime (double), the driver and the model;
`BxcanController` is the HIL controller node whose every frame passes through the real driver
code and the modelled registers: a frame from the bus is delivered to the model (acceptance
filters, receive FIFO 0), the driver takes it out of the FIFO for nav_node_rx, as the receive
interrupt would; the node's frames go out through the driver's transmit mailboxes, and the
model's transmission puts them on the bus.
"""

import hashlib
from pathlib import Path

import can
import cffi

from blurnav.runtime_py.can_node import CanControllerNode
from blurnav.runtime_py.cbuild import (
    C_DIR,
    NODE_CDEF,
    POLICY_CDEF,
    ROOT,
    RUNTIME_CDEF,
    UKF_CDEF,
    _cached,
    can_codec,
    compile_objects,
    core_source_hash,
    real_defines,
)

__all__ = ["NODE_RX_IDS", "TIMING_500K_AT_42MHZ", "BxcanController", "bxcan_module"]

BOARD = C_DIR / "board" / "stm32f405"
MODEL = C_DIR / "tests" / "bxcan_model.c"
NODE_RX_IDS = (0x080, 0x181, 0x182, 0x201, 0x202, 0x301, 0x302)
"""The frames the controller node takes (protocol/blurnav.dbc): SYNC, WHEEL_FB_L/R, CAM_OBS,
CAM_FRAME_END, MISSION_START, WAYPOINT."""
TIMING_500K_AT_42MHZ = {"brp": 6, "ts1": 11, "ts2": 2, "sjw": 1}
"""42 MHz APB1 (a 168 MHz STM32F405) / (6 (1 + 11 + 2)) = 500 kbit/s, sampled at 85.7 %."""

BXCAN_CDEF = """
typedef struct nav_bxcan_regs {
    uint32_t MCR, MSR, TSR, RF0R, RF1R, IER, ESR, BTR, FMR, FM1R, FS1R, FFA1R, FA1R; ...;
} nav_bxcan_regs_t;
typedef struct nav_bxcan_timing { uint32_t brp, ts1, ts2, sjw; } nav_bxcan_timing_t;
typedef struct nav_bxcan {
    nav_bxcan_regs_t *regs; uint32_t ready, tx_frames, tx_busy, tx_failed, rx_frames,
    rx_overruns, error_passive, bus_off, last_esr;
} nav_bxcan_t;
nav_status_t nav_bxcan_init(nav_bxcan_t *self, nav_bxcan_regs_t *regs,
                            const nav_bxcan_timing_t *timing, const uint16_t *ids, uint32_t n);
nav_status_t nav_bxcan_send(nav_bxcan_t *self, const nav_can_frame_t *frame);
uint32_t nav_bxcan_receive(nav_bxcan_t *self, nav_can_frame_t *frame);
uint32_t nav_bxcan_errors(nav_bxcan_t *self);
typedef struct bxcan_model_frame {
    uint32_t id, ide, rtr, len; uint8_t data[8];
} bxcan_model_frame_t;
extern nav_bxcan_regs_t bxcan_model_regs;
void bxcan_model_reset(void);
void bxcan_model_set_handshake(uint32_t reads, uint32_t bus_idle);
void bxcan_model_set_hold_tx(uint32_t hold);
uint32_t bxcan_model_deliver(const bxcan_model_frame_t *f);
uint32_t bxcan_model_transmit(bxcan_model_frame_t *out, uint32_t ok);
uint32_t bxcan_model_fifo_level(void);
void bxcan_model_set_error_counters(uint32_t tec, uint32_t rec);
"""


def bxcan_module(out_dir: Path | None = None):
    """The runtime (double), the driver and the model in one cffi module, cached by hash."""
    codec = can_codec()
    srcs = [*sorted((C_DIR / "src").glob("*.c")), codec / "nav_can.c", MODEL]
    h = hashlib.sha256(core_source_hash().encode())
    for p in [
        *srcs,
        BOARD / "nav_bxcan.c",
        BOARD / "nav_bxcan.h",
        C_DIR / "tests" / "bxcan_model.h",
    ]:
        h.update(p.read_bytes())
    name = f"_nav_bxcan_{h.hexdigest()[:12]}"
    includes = [codec, BOARD, C_DIR / "tests"]

    def build(tmp: Path) -> cffi.FFI:
        defines = real_defines(True)
        objs = compile_objects(srcs, tmp, defines, includes=includes)
        ffi = cffi.FFI()
        cdef = UKF_CDEF + POLICY_CDEF + RUNTIME_CDEF + NODE_CDEF
        ffi.cdef(cdef.replace("REAL", "double") + BXCAN_CDEF)
        ffi.set_source(
            name,
            '#include "nav_runtime.h"\n#include "nav_node.h"\n#include "bxcan_model.h"\n',
            include_dirs=[str(C_DIR / "include"), *map(str, includes)],
            define_macros=[("NAV_REAL_DOUBLE", "1")],
            extra_objects=[str(o) for o in objs],
        )
        return ffi

    return _cached(name, Path(out_dir) if out_dir else ROOT / "build" / "cffi" / "bxcan", build)


class BxcanController(CanControllerNode):
    """The C controller node reaching the bus only through the bxCAN driver and the modelled
    peripheral (one model per process: the module's registers)."""

    def __init__(self, bus: can.BusABC, cfg, policy):
        module = bxcan_module()
        super().__init__(bus, cfg, policy, module=module)
        ffi, lib = module.ffi, module.lib
        lib.bxcan_model_reset()
        self.drv = ffi.new("nav_bxcan_t *")
        ids = ffi.new("uint16_t[]", NODE_RX_IDS)
        timing = ffi.new("nav_bxcan_timing_t *", TIMING_500K_AT_42MHZ)
        st = lib.nav_bxcan_init(self.drv, ffi.addressof(lib.bxcan_model_regs), timing, ids,
                                len(NODE_RX_IDS))  # fmt: skip
        if st != lib.NAV_OK:
            raise RuntimeError(f"nav_bxcan_init: {ffi.string(lib.nav_status_name(st)).decode()}")
        self._mf = ffi.new("bxcan_model_frame_t *")
        self._rx = ffi.new("nav_can_frame_t *")
        self.filtered = 0
        """Frames on the bus the acceptance filters kept out (the devices' own, the commands)."""

    def receive(self, msg: can.Message) -> int:
        """Deliver one frame to the peripheral; the driver drains FIFO 0 into the node."""
        lib, f = self.m.lib, self._mf
        f.id, f.ide = msg.arbitration_id, int(msg.is_extended_id)
        f.rtr, f.len = int(msg.is_remote_frame), min(len(msg.data), 8)
        f.data = bytes(msg.data[:8]).ljust(8, b"\0")
        if not lib.bxcan_model_deliver(f):
            self.filtered += 1
            return 0
        status = 0
        while lib.nav_bxcan_receive(self.drv, self._rx):
            status = int(lib.nav_node_rx(self._node, self._rx))
        return status

    def tick(self) -> list[can.Message]:
        """End of the sync window: nav_node_tick, each frame through a transmit mailbox, the
        model's transmission onto the bus."""
        lib, ffi = self.m.lib, self.m.ffi
        status = lib.nav_node_tick(self._node, self._out, self._n)
        if status != lib.NAV_OK:
            raise RuntimeError(f"nav_node_tick: {status}")
        out = []
        for i in range(self._n[0]):
            if lib.nav_bxcan_send(self.drv, ffi.addressof(self._out, i)) != lib.NAV_OK:
                raise RuntimeError("nav_bxcan_send: no free mailbox")
            while lib.bxcan_model_transmit(self._mf, 1):
                f = self._mf
                msg = can.Message(arbitration_id=f.id, data=bytes(f.data)[: f.len],
                                  is_extended_id=False)  # fmt: skip
                self.bus.send(msg)
                out.append(msg)
        lib.nav_bxcan_errors(self.drv)
        self.sent = out
        return out

    @property
    def driver(self) -> dict:
        """The driver's counters."""
        d = self.drv
        keys = ("tx_frames", "tx_busy", "tx_failed", "rx_frames", "rx_overruns", "error_passive",
                "bus_off")  # fmt: skip
        return {k: int(getattr(d, k)) for k in keys}
