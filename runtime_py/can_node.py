"""The controller node on python-can: the C runtime (runtime_c/src/nav_node.c through cffi) that
sees nothing but frames. `poll()` hands every received frame to nav_node_rx; `tick()` (the end of
the sync window, the node's timer) runs nav_node_tick and sends what it returns."""

import weakref
from dataclasses import dataclass

import can
import numpy as np

from blurnav.protocol.params import Cia402Params
from blurnav.runtime_py.c_core import CPolicyData, c_module, runtime_params
from blurnav.runtime_py.policies.clusters import ClusterPolicy

__all__ = ["MODES", "CanControllerNode", "Cia402Counters", "cia402_params"]

MODES = {0: "wait_mission", 1: "run", 2: "feedback_lost", 3: "refused", 4: "drive_fault"}


@dataclass(frozen=True)
class NodeCounters:
    rx_frames: int
    unknown_id: int
    wrong_length: int
    bad_crc: int
    repeated: int
    wrong_seq: int
    out_of_range: int
    obs_frames_dropped: int
    feedback_faults: int
    runtime_refused: int
    late_frames: int
    drive_faults: int


def cia402_params(m, drives: Cia402Params):
    """nav_cia402_params_t of a drive file; the commissioning table it points to lives as long
    as the returned cdata (keep it alive as long as a node copied from it runs)."""
    writes = drives.commissioning()
    table = m.ffi.new("nav_cia402_sdo_t[]", len(writes))
    for e, w in zip(table, writes, strict=True):
        e.index, e.subindex, e.value = w.index, w.subindex, w.value
        e.size = w.size | (m.lib.NAV_CIA402_SDO_PLUS_NODE_ID if w.plus_node_id else 0)
    p = m.ffi.new("nav_cia402_params_t *")
    p.node_id = [drives.left_node, drives.right_node]
    p.controller_id = drives.controller_node
    p.counts_per_m = drives.counts_per_m
    p.polarity = [1, -1 if drives.invert_right else 1]
    p.drive_timeout_ticks = drives.drive_timeout_ticks
    p.enable_timeout_ticks = drives.enable_timeout_ticks
    p.sdo, p.n_sdo = table, len(writes)
    p.sdo_timeout_ticks = drives.sdo_timeout_ticks
    p.following_tolerance = round(drives.following_tolerance * drives.counts_per_m)
    p.following_ticks = drives.following_ticks
    weakref.finalize(p, _keep, table)  # the table lives while p does
    return p


def _keep(*_) -> None:
    """Nothing: weakref.finalize holds its arguments until the object it watches dies."""


@dataclass(frozen=True)
class Cia402Counters:
    emcy: int
    faults: int
    fault_resets: int
    nmt_starts: int
    heartbeat_lost: int
    wrong_length: int
    enable_timeouts: int
    sdo_writes: int
    sdo_aborts: int
    sdo_timeouts: int
    following_errors: int
    drive_resets: int


class CanControllerNode:
    """nav_node on a python-can bus. `cfg` is a trainer Config (filter, controller, robot, world,
    policy and can sections); `policy` the cluster policy bound to it at run time (the pip-built
    runtime, double or float scalar), or `module` another cffi build of the runtime (one with
    more in it, say). With
    `drives` (a Cia402Params), the wheels are CiA 402 drives (motor profile NAV_MOTOR_CIA402);
    without, blurnav's own MOTOR_CMD/WHEEL_FB frames."""

    def __init__(
        self,
        bus: can.BusABC,
        cfg,
        policy: ClusterPolicy,
        double: bool = True,
        module=None,
        drives: Cia402Params | None = None,
    ):
        self.bus = bus
        self.m = module if module is not None else c_module(double)
        ffi, lib = self.m.ffi, self.m.lib
        self.policy_data = CPolicyData(self.m, policy)  # alive as long as the node
        p = ffi.new("nav_node_params_t *")
        p.runtime = runtime_params(self.m, cfg, self.policy_data)[0]
        w = cfg.world
        P0 = np.diag([w.init_xy_std**2, w.init_xy_std**2, w.init_theta_std**2])
        p.P0 = list(np.ravel(P0))
        p.max_delta_counter = cfg.can.max_delta_counter
        p.feedback_timeout_ticks = cfg.can.feedback_timeout_ticks
        p.feedback_recover_ticks = cfg.can.feedback_recover_ticks
        self.profile = "blurnav" if drives is None else "cia402"
        if drives is not None:
            p.motor_profile = lib.NAV_MOTOR_CIA402
            self._cia402 = cia402_params(self.m, drives)  # its table is read by the node
            p.cia402 = self._cia402[0]
        self._node = ffi.new("nav_node_t *")
        status = lib.nav_node_init(self._node, p)
        if status != lib.NAV_OK:
            raise ValueError(f"nav_node_init: {ffi.string(lib.nav_status_name(status)).decode()}")
        self._frame = ffi.new("nav_can_frame_t *")
        self._out = ffi.new("nav_can_frame_t[]", lib.NAV_NODE_MAX_TX)
        self._n = ffi.new("uint32_t *")
        self.sent: list[can.Message] = []

    def receive(self, msg: can.Message) -> int:
        """Hand one frame to the C node; returns its nav_status_t (0 = used)."""
        f = self._frame
        f.id = msg.arbitration_id if not msg.is_extended_id else 0xFFFFFFFF
        f.len = min(len(msg.data), 255)
        f.data = bytes(msg.data[:8]).ljust(8, b"\0")
        return int(self.m.lib.nav_node_rx(self._node, f))

    def poll(self) -> int:
        """Take every frame waiting on the bus; returns how many."""
        n = 0
        while (msg := self.bus.recv(timeout=0)) is not None:
            self.receive(msg)
            n += 1
        return n

    def tick(self) -> list[can.Message]:
        """End of the sync window: one runtime step, then send the commands and the status."""
        lib = self.m.lib
        status = lib.nav_node_tick(self._node, self._out, self._n)
        if status != lib.NAV_OK:
            raise RuntimeError(f"nav_node_tick: {status}")
        out = []
        for i in range(self._n[0]):
            f = self._out[i]
            msg = can.Message(
                arbitration_id=f.id, data=bytes(f.data)[: f.len], is_extended_id=False
            )
            self.bus.send(msg)
            out.append(msg)
        self.sent = out
        return out

    @property
    def mode(self) -> str:
        return MODES.get(int(self._node.mode), f"mode {int(self._node.mode)}")

    @property
    def estimate(self) -> np.ndarray:
        return np.array(list(self._node.rt.ukf.x))

    def state(self) -> dict:
        """The node's runtime after its last tick: the estimate x and covariance P (3 x 3), the
        features d, phi, h of eqs. 7-9, the target velocity held, the goal's index, and 1 on the
        leg to the destination."""
        rt = self._node.rt
        return {
            "x": np.array(list(rt.ukf.x)),
            "P": np.array(list(rt.ukf.P)).reshape(3, 3),
            "d": float(rt.d),
            "phi": float(rt.phi),
            "h": float(rt.h),
            "v_target": float(rt.v_target),
            "goal": int(rt.goal_index),
            "last": bool(rt.last),
            "fused": int(rt.ukf.last_fused),
        }

    @property
    def counters(self) -> NodeCounters:
        c = self._node.counters
        return NodeCounters(**{k: int(getattr(c, k)) for k in NodeCounters.__dataclass_fields__})

    @property
    def cia402_counters(self) -> Cia402Counters:
        """The CiA 402 master's event counters (all zero with the blurnav profile)."""
        c = self._node.cia.counters
        return Cia402Counters(
            **{k: int(getattr(c, k)) for k in Cia402Counters.__dataclass_fields__}
        )

    def drive_status(self, wheel: int) -> dict:
        """What the master knows of drive `wheel` (0 left, 1 right)."""
        d = self._node.cia.drive[wheel]
        return {
            "nmt": int(d.nmt),
            "statusword": int(d.statusword),
            "enabled": bool(
                self.m.lib.nav_cia402_enabled(self.m.ffi.addressof(self._node.cia), wheel)
            ),
            "emcy_code": int(d.emcy_code),
            "stuck": bool(d.stuck),
            "commissioned": int(d.sdo_next) >= int(self._node.cia.p.n_sdo),
            "sdo_next": int(d.sdo_next),
            "sdo_abort": int(d.sdo_abort),
            "following_error": bool(d.not_following),
        }
