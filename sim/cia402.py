"""The simulated robot's wheel drives as CANopen CiA 402 slaves (profile velocity mode), built on
the `canopen` stack: a LocalNode from protocol/cia402_drive.eds gives the object dictionary, the
SDO server, the NMT slave with its heartbeat producer (0x1017), the PDOs and the EMCY producer.
This module adds what a drive does: the CiA 402 state machine on the controlword, the target
velocity applied in operation enabled, the TPDOs on each SYNC, the heartbeat consumer (0x1016)
of the controller with the abort-connection reaction (0x6007), and EMCY on faults.

Frames reach the drive through `poll()` (the HIL scheduler calls it in its fixed order), and its
periodic transmissions run on the simulation clock (`SimClockNetwork`), so a run is lock-step and
deterministic. With a canopen Network that has its own notifier thread instead, the same drive
answers a real-time master (tests drive it with canopen's BaseNode402).
"""

from pathlib import Path

import can
import canopen

from blurnav.protocol.params import Cia402Params

__all__ = [
    "EDS_PATH",
    "STATUSWORD",
    "Cia402Drive",
    "SimClockNetwork",
    "drive_state",
]

EDS_PATH = Path(__file__).resolve().parent.parent / "protocol" / "cia402_drive.eds"

# The statusword of each CiA 402 state (bit 9 "remote" set: the drive obeys the network).
STATUSWORD = {
    "NOT READY TO SWITCH ON": 0x0200,
    "SWITCH ON DISABLED": 0x0240,
    "READY TO SWITCH ON": 0x0231,
    "SWITCHED ON": 0x0233,
    "OPERATION ENABLED": 0x0237,
    "QUICK STOP ACTIVE": 0x0217,
    "FAULT": 0x0208,
}
POWERED = ("READY TO SWITCH ON", "SWITCHED ON", "OPERATION ENABLED", "QUICK STOP ACTIVE")

# EMCY error codes (CiA 301 / CiA 402) the drive sends.
EMCY_HEARTBEAT = 0x8130  # life guard or heartbeat error: the controller fell silent
EMCY_PDO_LENGTH = 0x8210  # PDO not processed due to a length error
EMCY_NMT = 0x8100  # communication: the connection was aborted by an NMT state change
EMCY_RPDO_TIMEOUT = 0x8250  # RPDO timeout: no RPDO1 within its event timer (0x1400:05)
EMCY_SYNC_LENGTH = 0x8240  # unexpected SYNC data length (0x1019 says how long a SYNC is)


def drive_state(statusword: int) -> str:
    """The CiA 402 state a statusword shows (the masks of CiA 402, table 30)."""
    for name, mask, value in (
        ("NOT READY TO SWITCH ON", 0x4F, 0x00),
        ("SWITCH ON DISABLED", 0x4F, 0x40),
        ("READY TO SWITCH ON", 0x6F, 0x21),
        ("SWITCHED ON", 0x6F, 0x23),
        ("OPERATION ENABLED", 0x6F, 0x27),
        ("QUICK STOP ACTIVE", 0x6F, 0x07),
        ("FAULT REACTION ACTIVE", 0x4F, 0x0F),
        ("FAULT", 0x4F, 0x08),
    ):
        if statusword & mask == value:
            return name
    return "UNKNOWN"


class _SimTask:
    """A periodic transmission on the simulation clock (what canopen starts for a heartbeat)."""

    def __init__(self, network: "SimClockNetwork", can_id: int, data, period: float):
        self.network, self.can_id, self.data = network, can_id, bytes(data)
        self.period, self.due = period, network.now + period

    def fire(self, now: float) -> None:
        while now >= self.due - 1e-9:
            self.network.send_message(self.can_id, self.data)
            self.due += self.period

    def update(self, data) -> None:
        self.data = bytes(data)

    def stop(self) -> None:
        if self in self.network.tasks:
            self.network.tasks.remove(self)


class SimClockNetwork(canopen.Network):
    """A canopen Network fed by `poll()` rather than a notifier thread, whose periodic
    transmissions (`send_periodic`, used by the NMT slave's heartbeat) are sent by
    `advance(now)` on the simulation clock. canopen documents send_message/send_periodic/notify
    as the points to override for a custom backend."""

    def __init__(self, bus: can.BusABC):
        super().__init__(bus)
        self.tasks: list[_SimTask] = []
        self.now = 0.0

    def send_periodic(self, can_id, data, period, remote=False):
        task = _SimTask(self, can_id, data, period)
        self.tasks.append(task)
        return task

    def advance(self, now: float) -> None:
        self.now = now
        for task in list(self.tasks):
            task.fire(now)

    def poll(self) -> int:
        n = 0
        while (msg := self.bus.recv(timeout=0)) is not None:
            n += 1
            if not (msg.is_error_frame or msg.is_remote_frame or msg.is_extended_id):
                self.notify(msg.arbitration_id, bytes(msg.data), self.now)
        return n


class Cia402Drive:
    """One wheel's CiA 402 drive on `network` (a SimClockNetwork for HIL runs, any connected
    canopen Network otherwise). `side` 'L' or 'R' picks the node id and the mounting polarity
    from `params`. It powers up in its factory state (protocol/cia402_drive.eds's defaults: no
    heartbeat, no consumer, another PDO mapping, velocities in rpm); what blurnav needs is
    written by the controller over SDO (Cia402Params.commissioning), and the drive takes its
    PDO mapping from its object dictionary each time it enters operational."""

    def __init__(self, network: canopen.Network, side: str, params: Cia402Params):
        if side not in ("L", "R"):
            raise ValueError(f"side must be 'L' or 'R', got {side!r}")
        self.side, self.params, self.network = side, params, network
        node_id = params.left_node if side == "L" else params.right_node
        self.polarity = -1 if (side == "R" and params.invert_right) else 1
        self.counts_per_m = params.counts_per_m  # the encoder's, a fact of the hardware
        self.node = canopen.LocalNode(node_id, str(EDS_PATH))
        network.add_node(self.node)
        network.subscribe(0x80, self._on_sync)
        network.subscribe(0x700 + params.controller_node, self._on_heartbeat)
        network.subscribe(0, self._on_nmt)
        self.node.add_write_callback(self._on_write)
        self._rpdo_cob_id: int | None = None
        self._read_pdos()
        self.state = "NOT READY TO SWITCH ON"
        self.position = 0.0  # encoder increments, as counted (the world's odometry)
        self.target = 0  # 0x60FF, in the drive's velocity unit (0x6094)
        self.controlword = 0
        self.last_heartbeat: float | None = None  # consumer starts at the first heartbeat
        self.last_rpdo: float | None = None  # deadline monitoring starts at the first RPDO1
        self.fault_until: float | None = None  # an injected fault's cause persists until then
        self.slip_until: float | None = None  # an injected following error, until then
        self.slip_factor = 1.0
        self.now = 0.0
        self.refused: dict[str, int] = {}
        self.emcy_sent: list[int] = []
        self._set_statusword()
        self._initialise()
        self.state = "SWITCH ON DISABLED"  # the power stage comes up
        self._set_statusword()

    def _initialise(self, boot_up: bool = True) -> None:
        """NMT initialisation, as at power-on and after a reset: the boot-up message, then
        pre-operational (canopen's NMT slave, with the heartbeat of 0x1017). Without `boot_up`,
        the boot-up message is lost on the bus."""
        if boot_up:
            self.node.nmt.send_command(0x82)  # state initialising: the stack sends the boot-up
        else:
            canopen.nmt.NmtBase.send_command(self.node.nmt, 0x82)  # the state, no message
        self.node.nmt.send_command(0x80)

    def _restore(self, application: bool) -> None:
        """The stored values again (nothing is stored: the factory's): of the communication
        area 0x1000..0x1FFF (a reset communication), or of every entry (a reset node, a power
        cycle), with the PDOs they map and the monitoring they set."""
        for index in [i for i in self.node.data_store if application or 0x1000 <= i < 0x2000]:
            del self.node.data_store[index]
        self.last_heartbeat = None  # the consumer (0x1016) is the factory's again
        self.last_rpdo = None
        if application:
            self.state = "SWITCH ON DISABLED"
            self.target = 0
            self.controlword = 0
            self.fault_until = self.slip_until = None
            self.slip_factor = 1.0
        self._set_statusword()
        self._read_pdos()

    def reboot(self, boot_up_lost: bool = False) -> None:
        """A power cycle: the drive comes up as at power-on, in its stored (factory) state;
        with `boot_up_lost`, its boot-up message does not reach the bus."""
        self._restore(application=True)
        self._initialise(boot_up=not boot_up_lost)

    def _read_pdos(self) -> None:
        """The PDOs as the object dictionary maps them now (the SDO server writes there). The
        RPDO is checked here before the stack sees it (length), so only this drive's handler
        is subscribed to it."""
        if self._rpdo_cob_id is not None:
            self.network.unsubscribe(self._rpdo_cob_id)
        self.node.tpdo.read(from_od=False)
        for tpdo in self.node.tpdo.values():  # read() listens to them; a drive only sends them
            if tpdo.on_message in self.network.subscribers.get(tpdo.cob_id, ()):
                self.network.unsubscribe(tpdo.cob_id, tpdo.on_message)
        self.node.rpdo.read(from_od=False)
        rpdo = self.node.rpdo[1]
        self._rpdo_cob_id = rpdo.cob_id
        if rpdo.cob_id in self.network.subscribers:
            self.network.unsubscribe(rpdo.cob_id)
        self.network.subscribe(rpdo.cob_id, self._on_rpdo)

    # -- the object dictionary ------------------------------------------------------------
    def _set(self, index: int, value: int) -> None:
        od = self.node.object_dictionary[index]
        self.node.data_store.setdefault(index, {})[0] = od.encode_raw(value)

    def _get(self, index: int) -> int:
        od = self.node.object_dictionary[index]
        return od.decode_raw(self.node.get_data(index, 0))

    def _set_statusword(self) -> None:
        self._set(0x6041, STATUSWORD[self.state])

    @property
    def statusword(self) -> int:
        return self._get(0x6041)

    @property
    def nmt_state(self) -> str:
        return self.node.nmt.state

    def _count(self, reason: str) -> None:
        self.refused[reason] = self.refused.get(reason, 0) + 1

    def _emcy(self, code: int, register: int) -> None:
        self.emcy_sent.append(code)
        self._set(0x1001, register)
        if self.node.nmt.state != "STOPPED":  # a stopped node sends only its heartbeat
            self.node.emcy.send(code, register)

    # -- the CiA 402 state machine --------------------------------------------------------
    def _on_write(self, index, subindex, od, data) -> None:
        if index == 0x6040:
            self._controlword(od.decode_raw(data))
        elif index == 0x60FF:
            self.target = od.decode_raw(data)
        elif index == 0x6060:
            mode = od.decode_raw(data)
            if mode != 3:  # only profile velocity is supported (0x6502)
                raise canopen.SdoAbortedError(0x06090030)  # value range exceeded
            self._set(0x6061, mode)

    def _controlword(self, cw: int) -> None:
        rising_reset = cw & 0x80 and not self.controlword & 0x80
        self.controlword = cw
        s = self.state
        shutdown = cw & 0x87 == 0x06
        switch_on = cw & 0x8F == 0x07
        enable = cw & 0x8F == 0x0F
        disable_voltage = cw & 0x82 == 0x00
        quick_stop = cw & 0x86 == 0x02
        if s == "FAULT":
            cause = self.fault_until is not None and self.now < self.fault_until - 1e-9
            if rising_reset and not cause:
                self.state = "SWITCH ON DISABLED"  # transition 15
                self._set(0x603F, 0)
                self._set(0x1001, 0)
                self.node.emcy.reset()
        elif cw & 0x80:
            pass  # fault reset outside FAULT: no transition
        elif s == "SWITCH ON DISABLED":
            if shutdown:
                self.state = "READY TO SWITCH ON"  # 2
        elif s == "READY TO SWITCH ON":
            if switch_on:
                self.state = "SWITCHED ON"  # 3
            elif enable:
                self.state = "OPERATION ENABLED"  # 3 + 4
            elif disable_voltage or quick_stop:
                self.state = "SWITCH ON DISABLED"  # 7
        elif s == "SWITCHED ON":
            if enable:
                self.state = "OPERATION ENABLED"  # 4
            elif shutdown:
                self.state = "READY TO SWITCH ON"  # 6
            elif disable_voltage or quick_stop:
                self.state = "SWITCH ON DISABLED"  # 10
        elif s == "OPERATION ENABLED":
            if switch_on:
                self.state = "SWITCHED ON"  # 5
            elif shutdown:
                self.state = "READY TO SWITCH ON"  # 8
            elif disable_voltage:
                self.state = "SWITCH ON DISABLED"  # 9
            elif quick_stop:
                self.state = "QUICK STOP ACTIVE"  # 11
        elif s == "QUICK STOP ACTIVE":
            if disable_voltage:
                self.state = "SWITCH ON DISABLED"  # 12
            elif enable:
                self.state = "OPERATION ENABLED"  # 16
        self._set_statusword()

    def _abort_connection(self, code: int) -> None:
        """The reaction of 0x6007 to a lost connection: 1 fault, 2 disable voltage, 3 quick
        stop, 0 none."""
        option = self._get(0x6007)
        if self.state not in POWERED or option == 0:
            return
        if option == 1:
            self._fault(code)
        elif option == 2:
            self.state = "SWITCH ON DISABLED"
            self._set_statusword()
        elif self.state == "OPERATION ENABLED":
            self.state = "QUICK STOP ACTIVE"
            self._set_statusword()

    def _fault(self, code: int, register: int = 0x01) -> None:
        self.state = "FAULT"
        self.target = 0
        self._set(0x603F, code)
        self._set_statusword()
        self._emcy(code, register)

    def inject_fault(self, code: int = 0x2310, hold_s: float = 0.0) -> None:
        """A drive fault (default 0x2310, continuous over-current): FAULT and EMCY now; a
        fault reset is refused until the cause has lasted `hold_s`."""
        self.fault_until = self.now + hold_s
        self._fault(code, 0x03 if code >> 12 == 2 else 0x01)

    # -- communication --------------------------------------------------------------------
    def _on_nmt(self, can_id, data, timestamp) -> None:
        if len(data) != 2:
            self._count("wrong_length")
            return
        # the stack's NMT slave has already taken the command (it is subscribed first)
        if self.node.nmt.state != "OPERATIONAL":
            self._abort_connection(EMCY_NMT)
        elif data[1] in (0, self.node.id) and data[0] == 0x01:
            self._read_pdos()  # the mapping commissioning wrote
        if data[1] in (0, self.node.id) and data[0] in (0x81, 0x82):
            # reset node / reset communication: the stack only enters initialising; the drive
            # loads its stored values and initialises (boot-up, pre-operational)
            self._restore(application=data[0] == 0x81)
            self._initialise()

    def _on_heartbeat(self, can_id, data, timestamp) -> None:
        if len(data) != 1:
            self._count("wrong_length")
            return
        self.last_heartbeat = self.now

    def _on_rpdo(self, can_id, data, timestamp) -> None:
        if self.node.nmt.state != "OPERATIONAL":
            return  # PDOs are processed in operational only
        rpdo = self.node.rpdo[1]
        if not rpdo.enabled:
            return
        if len(data) != len(rpdo.data):
            self._count("wrong_length")
            self._emcy(EMCY_PDO_LENGTH, 0x11)
            return
        rpdo.data = bytearray(data)
        self.last_rpdo = self.now
        for var in rpdo:  # mode and target before the controlword acts on them
            if var.index != 0x6040:
                try:
                    self.node.set_data(var.index, var.subindex, var.get_data())
                except canopen.SdoAbortedError:
                    self._count("out_of_range")  # e.g. a mode this drive does not have
        self.node.set_data(0x6040, 0, rpdo[0x6040].get_data())

    def _on_sync(self, can_id, data, timestamp) -> None:
        overflow = self.node.sdo[0x1019].raw
        if len(data) != (1 if overflow else 0) or (overflow and not 1 <= data[0] <= overflow):
            # CiA 301: a SYNC whose length is not 0x1019's is an error (EMCY 0x8240, unexpected
            # SYNC data length), and so, here, is a counter outside 1..0x1019; no PDO answers it
            self._count("sync_length")
            self._emcy(EMCY_SYNC_LENGTH, 0x11)  # error register: generic + communication
            return
        if self.node.nmt.state != "OPERATIONAL":
            return
        vnum, vden = self._factor(0x6094)
        pnum, pden = self._factor(0x6093)
        self._set(0x606C, _int32(round(self.applied_counts() * vden / vnum)))
        self._set(0x6064, _int32(round(self.position * pden / pnum)))
        for tpdo in self.node.tpdo.values():
            if tpdo.enabled and 1 <= tpdo.trans_type <= 240:  # synchronous (every SYNC)
                for var in tpdo:
                    var.set_data(self.node.get_data(var.index, var.subindex))
                tpdo.transmit()

    # -- the simulated wheel --------------------------------------------------------------
    def _factor(self, index: int) -> tuple[int, int]:
        """Numerator and divisor of a factor group object (0x6093, 0x6094); a 0 reads as 1."""
        return self._get_sub(index, 1) or 1, self._get_sub(index, 2) or 1

    def applied_counts(self) -> float:
        """The velocity the drive applies, encoder increments/s: the target in the drive's
        velocity unit times its velocity encoder factor (0x6094), in operation enabled,
        operational and in profile velocity mode (0x6061 = 3), else none; an injected following
        error scales it."""
        if self.braking:
            return 0.0
        num, den = self._factor(0x6094)
        slip = self.slip_until is not None and self.now < self.slip_until - 1e-9
        return self.target * num / den * (self.slip_factor if slip else 1.0)

    def inject_following_error(self, factor: float = 0.0, hold_s: float = 1.0) -> None:
        """The wheel turns at `factor` times its command (0: blocked) for `hold_s` from now,
        while the drive reports what it does (0x606C)."""
        self.slip_factor, self.slip_until = factor, self.now + hold_s

    def wheel_speed(self) -> float:
        """The rim speed for the next world step, m/s (forward positive)."""
        return self.polarity * self.applied_counts() / self.counts_per_m

    @property
    def braking(self) -> bool:
        """Not driving the wheel (not operation enabled, not operational, or not in profile
        velocity mode)."""
        return not (
            self.state == "OPERATION ENABLED"
            and self.node.nmt.state == "OPERATIONAL"
            and self._get(0x6061) == 3
        )

    def advance(self, travel: float, now: float) -> None:
        """The encoder counts `travel` m of rim travel; the clock is `now`: the heartbeat is
        produced and the controller's heartbeat checked against 0x1016."""
        self.position += self.polarity * travel * self.counts_per_m
        self.now = now
        if isinstance(self.network, SimClockNetwork):
            self.network.advance(now)
        consumer_s = (self._get_1016() & 0xFFFF) / 1000.0
        if (
            consumer_s > 0
            and self.last_heartbeat is not None
            and now - self.last_heartbeat > consumer_s + 1e-9
        ):
            self.last_heartbeat = None  # one event; monitoring restarts with the next heartbeat
            self._count("heartbeat_lost")
            self._abort_connection(EMCY_HEARTBEAT)
        deadline_s = self._get_sub(0x1400, 5) / 1000.0
        if (
            deadline_s > 0
            and self.last_rpdo is not None
            and now - self.last_rpdo > deadline_s + 1e-9
        ):  # CiA 301 RPDO deadline monitoring: no fresh command, however alive the master seems
            self.last_rpdo = None  # one event; monitoring restarts with the next RPDO1
            self._count("rpdo_timeout")
            if self.node.nmt.state == "OPERATIONAL":
                was = self.state
                self._abort_connection(EMCY_RPDO_TIMEOUT)  # a fault sends its EMCY
                if self.state != "FAULT" or was == "FAULT":
                    self._emcy(EMCY_RPDO_TIMEOUT, 0x11)

    def _get_1016(self) -> int:
        return self._get_sub(0x1016, 1)

    def _get_sub(self, index: int, subindex: int) -> int:
        od = self.node.object_dictionary[index][subindex]
        return od.decode_raw(self.node.get_data(index, subindex))

    def poll(self) -> int:
        return self.network.poll()


def _int32(n: int) -> int:
    """n wrapped to INTEGER32, as a drive's position counter wraps."""
    return (n + 2**31) % 2**32 - 2**31
