"""No stale frame moves a wheel. Every protected frame carries the Tick of the SYNC it answers
and its CRC covers that SYNC's epoch (sim.can_nodes.SyncMaster: epoch and Tick offset drawn
at the master's start, an epoch of another class at each Tick wrap). So commands recorded in
another run, replayed tick for tick after the controller died, are refused by the drivers, and
wheel feedback replayed for a silent driver is refused by the controller, which faults as on
silence. Before: both were used (the drivers braked 150 ticks late; the controller stayed in
`run` for 480 ticks)."""

import random

import can
import pytest

from blurnav.protocol.codec import Codec, E2ESender, epoch_class
from blurnav.sim.can_nodes import MotorDriverNode, SyncMaster
from blurnav.trainer.hil import run_hil_episode

DEATH = 60  # the tick after which the controller (or a driver) is gone


def _draws(seed: int) -> tuple[int, int]:
    """(epoch class, Tick offset) the SYNC master draws with sync_seed=seed."""
    rng = random.Random(seed)
    epoch = rng.getrandbits(16)
    return epoch_class(epoch), rng.getrandbits(16)


def _pair(same_class: bool) -> tuple[int, int]:
    """Two sync seeds: the same Tick offset and epochs of different classes, or epochs of
    the same class (whose frames the CRC alone cannot tell apart) and different offsets."""
    seen: dict = {}
    for s in range(1, 200_000):
        c, off = _draws(s)
        key = c if same_class else off
        for t in seen.get(key, ()):
            tc, toff = _draws(t)
            if (tc == c) == same_class and (toff == off) != same_class:
                return t, s
        seen.setdefault(key, []).append(s)
    raise AssertionError("no such pair of seeds")


def _record_commands(cfg, scenario, policy, sync_seed) -> dict[int, list[can.Message]]:
    frames: dict[int, list[can.Message]] = {}

    def keep(k, nodes):
        frames[k] = [m for m in nodes["nav"].sent if m.arbitration_id in (0x101, 0x102)]

    run_hil_episode(cfg, scenario, policy, 2, on_tick=keep, sync_seed=sync_seed)
    return frames


def _replayer(recorded: dict[int, list[can.Message]], state: dict):
    """The controller's bus from tick DEATH + 1 on: the controller is gone and a recorder sends
    the commands of the recorded run's same tick number in their place (state["k"]: the last
    tick done)."""

    def replay(msg):
        k = state["k"] + 1
        if k <= DEATH:
            return msg
        if msg.arbitration_id not in (0x101, 0x102) or k not in recorded:
            return None
        return next(m for m in recorded[k] if m.arbitration_id == msg.arbitration_id)

    return replay


@pytest.mark.parametrize("same_class", [False, True], ids=["epoch", "tick_offset"])
def test_commands_of_another_run_replayed_after_the_controller_died_do_not_drive(
    cfg, hallway, fixture_policy, same_class
):
    """Run A's command frames, replayed in run B at the same tick number once B's controller
    has died: the drivers refuse every one (a bad CRC: another epoch; or stale: the Tick of
    another offset) and brake one watchdog period after B's last command, as on silence."""
    a, b = _pair(same_class)
    recorded = _record_commands(cfg, hallway, fixture_policy, a)
    state = {"k": -1}
    seen = {}

    replay = _replayer(recorded, state)

    def watch(k, nodes):
        state["k"] = k
        world = nodes["world"]
        if k == DEATH:
            seen["last"] = world.t
            seen["v"] = abs(world.body_velocity()[0])
        if k > DEATH and "brake" not in seen and nodes["motor_l"].braking:
            seen["brake"] = world.t
        seen["left"] = nodes["motor_l"].refused.counts

    r = run_hil_episode(
        cfg, hallway, fixture_policy, 2, faults={"nav": {"mutate": replay}}, on_tick=watch,
        sync_seed=b,
    )  # fmt: skip
    assert not r.success and seen["v"] > 0.1  # it was driving, and then it was not
    assert seen["brake"] - seen["last"] == pytest.approx(cfg.can.watchdog_s)
    why = "stale" if same_class else "bad_crc"
    assert seen["left"][why] >= 10, seen["left"]  # each replayed frame, for that reason


def test_the_same_run_replayed_is_what_the_epoch_cannot_refuse(cfg, hallway, fixture_policy):
    """The control: a replay of a run with the same epoch and offset (a rerun with the same
    sync_seed) does drive the wheels past the watchdog, so the test above fails for the reason
    it names and not because replaying breaks the episode."""
    recorded = _record_commands(cfg, hallway, fixture_policy, 5)
    state, seen = {"k": -1}, {}

    replay = _replayer(recorded, state)

    def watch(k, nodes):
        state["k"] = k
        if k > DEATH and nodes["motor_l"].braking:
            seen.setdefault("brake", k)

    run_hil_episode(
        cfg, hallway, fixture_policy, 2, faults={"nav": {"mutate": replay}}, on_tick=watch,
        sync_seed=5,
    )  # fmt: skip
    watchdog_ticks = round(cfg.can.watchdog_s / cfg.world.dt)
    assert seen.get("brake", 10**9) > DEATH + 3 * watchdog_ticks


class _Bus:
    def __init__(self):
        self.sent: list[can.Message] = []

    def send(self, msg, timeout=None):
        self.sent.append(msg)

    def recv(self, timeout=None):
        return None


def test_after_the_tick_wraps_a_frame_of_the_same_tick_is_refused(cfg):
    """65,536 ticks later the Tick is the same, the epoch is not: the master draws one of
    another class at the wrap, and a command of the earlier epoch fails its CRC."""
    bus = _Bus()
    master = SyncMaster(bus, random.Random(3))
    start = 0x10000 - master.offset  # the tick number at which the Tick wraps to 0
    driver = MotorDriverNode(_Bus(), "L", cfg.can, cfg.world.dt)
    codec, tx = Codec(), E2ESender()

    def sync(k):
        master.sync(k)
        driver.on_message(bus.sent[-1])
        return codec.decode(bus.sent[-1])[1]

    before = sync(start - 1)
    old = codec.encode(
        "MOTOR_CMD_L", {"Enable": 1, "WheelSpeed": 0.5, "Tick": before["Tick"]}, tx,
        int(before["Epoch"]),
    )  # fmt: skip
    driver.on_message(old)
    assert driver.refused.total == 0 and driver.enabled  # fresh in its own tick
    for k in range(start, start + 0x10000 - 1):
        master.sync(k)
    after = sync(start + 0x10000 - 1)
    assert after["Tick"] == before["Tick"]
    assert epoch_class(int(after["Epoch"])) != epoch_class(int(before["Epoch"]))
    driver.enabled = False
    driver.rx["MOTOR_CMD_L"].synced = False  # its alive counter would be accepted
    driver.on_message(old)
    assert driver.refused.counts["bad_crc"] == 1 and not driver.enabled


def _fault_tick(cfg, hallway, fixture_policy, replayed: bool) -> int:
    """The tick at which the controller reports lost feedback when the left driver is gone
    after DEATH: silent, or with its own frames of ticks 0, 1, 2, ... replayed in its place
    (a valid CRC and alive counter: the epoch is the same; only the Tick is old)."""
    state, old, modes = {"k": -1}, [], {}

    def left(msg):
        k = state["k"] + 1
        if k <= DEATH:
            old.append(msg)
            return msg
        return old[(k - DEATH - 1) % len(old)] if replayed else None

    def watch(k, nodes):
        state["k"] = k
        modes[k] = nodes["nav"].mode

    r = run_hil_episode(
        cfg, hallway, fixture_policy, 4, faults={"motor_l": {"mutate": left}}, on_tick=watch
    )
    if replayed:
        assert r.link.controller["late_frames"] >= 10
    return min(k for k, m in modes.items() if k > DEATH and m == "feedback_lost")


def test_replayed_wheel_feedback_faults_the_controller_as_silence_does(
    cfg, hallway, fixture_policy
):
    silent = _fault_tick(cfg, hallway, fixture_policy, replayed=False)
    assert silent == DEATH + cfg.can.feedback_timeout_ticks
    assert _fault_tick(cfg, hallway, fixture_policy, replayed=True) == silent
