"""The CAN protocol, its E2E protection, the C controller node and the HIL runs."""

import dataclasses
import math
import shutil
import subprocess
from pathlib import Path

import can
import numpy as np
import pytest
from crccheck.crc import Crc8Autosar

from blurnav.protocol.codec import (
    Codec,
    E2EReceiver,
    E2ESender,
    FrameError,
    crc8_h2f,
    e2e_crc,
)
from blurnav.runtime_py.c_core import c_module
from blurnav.runtime_py.can_node import CanControllerNode
from blurnav.runtime_py.cbuild import C_DIR, STRICT, can_codec, compile_objects
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.hil import run_hil_episode
from blurnav.trainer.loop import run_episode

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
ROOT = Path(__file__).resolve().parent.parent
FIXTURE = ROOT / "tests" / "data" / "clusters_fixture.json"


@pytest.fixture(scope="module")
def mod(fixture_policy):
    return c_module(True)


@pytest.fixture(scope="module")
def hallway():
    return load_scenario("hallway")


def test_crc8_is_autosars_h2f_and_c_matches_python(mod):
    assert crc8_h2f(b"123456789") ^ 0xFF == Crc8Autosar.calc(b"123456789") == 0xDF
    rng = np.random.default_rng(5)
    for _ in range(200):
        frame = bytes(rng.integers(0, 256, 8, dtype=np.uint8))
        data_id = int(rng.integers(0, 0x800))
        out = mod.ffi.new("uint8_t *")
        assert mod.lib.nav_e2e_crc(data_id, frame, out) == 0
        assert out[0] == e2e_crc(data_id, frame)


def test_codec_refuses_nan_out_of_range_unknown_and_short_frames():
    c = Codec()
    with pytest.raises(FrameError) as e:
        c.encode("CAM_OBS", dict(MapX=math.nan, MapY=0, Range=0.3, Bearing=0, Seq=0, Index=0))
    assert e.value.reason == "nonfinite"
    with pytest.raises(FrameError) as e:
        c.encode("CAM_OBS", dict(MapX=40.0, MapY=0, Range=0.3, Bearing=0, Seq=0, Index=0))
    assert e.value.reason == "out_of_range"
    with pytest.raises(FrameError) as e:
        c.decode(can.Message(arbitration_id=0x7FF, data=bytes(8), is_extended_id=False))
    assert e.value.reason == "unknown_id"
    with pytest.raises(FrameError) as e:
        c.decode(can.Message(arbitration_id=0x201, data=bytes(7), is_extended_id=False))
    assert e.value.reason == "wrong_length"
    with pytest.raises(FrameError) as e:  # raw range 4095 mm beyond the DBC's 4 m
        c.decode(
            can.Message(arbitration_id=0x201, data=bytes(4) + b"\xff\x0f\0\0", is_extended_id=False)
        )
    assert e.value.reason == "out_of_range"


def test_every_single_bit_flip_of_a_command_frame_is_rejected_by_the_crc():
    c, tx = Codec(), E2ESender()
    good = c.encode("MOTOR_CMD_L", dict(Enable=1, WheelSpeed=0.731, Tick=42), tx)
    c.decode(good, {"MOTOR_CMD_L": E2EReceiver(3)})  # the control: the frame itself passes
    for bit in range(64):
        data = bytearray(good.data)
        data[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(FrameError) as e:  # a fresh receiver: only the CRC can refuse it
            c.decode(
                can.Message(arbitration_id=0x101, data=bytes(data), is_extended_id=False),
                {"MOTOR_CMD_L": E2EReceiver(3)},
            )
        assert e.value.reason == "bad_crc", bit


@pytest.mark.parametrize("max_delta", range(1, 15))
def test_the_alive_counter_takes_a_step_of_max_delta_and_refuses_one_more(mod, max_delta):
    """The boundary, in Python (protocol/codec.py) and in C (nav_e2e.c), from every counter
    value: a step of max_delta (max_delta - 1 frames lost) is accepted, max_delta + 1 is refused
    (wrong_seq, then resynced), 0 is a repeat; every step of 1..max_delta is accepted."""
    ffi, lib = mod.ffi, mod.lib
    c = Codec()
    result = ffi.new("nav_e2e_result_t *")

    def frame(counter):
        tx = E2ESender()
        tx.counter = counter
        return c.encode("WHEEL_FB_L", dict(Braking=0, Position=0.0, Tick=7), tx)

    def outcomes(start, step):
        py_rx, c_rx = E2EReceiver(max_delta), ffi.new("nav_e2e_rx_t *")
        assert lib.nav_e2e_rx_init(c_rx, max_delta) == lib.NAV_OK
        first, second = frame(start), frame((start + step) & 0x0F)
        c.decode(first, {"WHEEL_FB_L": py_rx})
        assert lib.nav_e2e_check(c_rx, 0x181, bytes(first.data), 8, result) == lib.NAV_OK
        assert result[0] == lib.NAV_E2E_OK
        try:
            c.decode(second, {"WHEEL_FB_L": py_rx})
            py = "ok"
        except FrameError as e:
            py = e.reason
        lib.nav_e2e_check(c_rx, 0x181, bytes(second.data), 8, result)
        names = {lib.NAV_E2E_OK: "ok", lib.NAV_E2E_REPEATED: "repeated"}
        return py, names.get(result[0], "wrong_seq" if result[0] == lib.NAV_E2E_WRONG_SEQ else "?")

    for start in range(16):
        for step in range(1, max_delta + 1):
            assert outcomes(start, step) == ("ok", "ok"), (start, step)
        assert outcomes(start, 0) == ("repeated", "repeated")
        if max_delta < 15:
            assert outcomes(start, max_delta + 1) == ("wrong_seq", "wrong_seq"), start


def test_alive_counter_rejects_repeats_and_jumps_and_resyncs():
    c, tx, rx = Codec(), E2ESender(), {"WHEEL_FB_L": E2EReceiver(3)}
    frames = [
        c.encode("WHEEL_FB_L", dict(Braking=0, Position=0.01 * i, Tick=i), tx) for i in range(12)
    ]
    c.decode(frames[0], rx)
    with pytest.raises(FrameError, match="repeated"):
        c.decode(frames[0], rx)  # a replay of the same frame
    c.decode(frames[3], rx)  # two lost: within the tolerance
    with pytest.raises(FrameError, match="wrong_seq"):
        c.decode(frames[8], rx)  # four lost
    c.decode(frames[9], rx)  # resynced on the jump


def _node(mod, cfg, bus):
    return CanControllerNode(bus, cfg, ClusterPolicy.load(FIXTURE), double=True)


def test_c_node_counts_refused_frames_by_reason(mod, cfg, idle_bus):
    node = _node(mod, cfg, idle_bus)
    c, tx = Codec(), E2ESender()
    fb = c.encode("WHEEL_FB_L", dict(Braking=0, Position=1.0, Tick=0), tx)
    lib = mod.lib
    assert node.receive(fb) == lib.NAV_E_STALE  # before any SYNC: an answer to none
    assert node.receive(c.encode("SYNC", dict(Tick=0, Epoch=0))) == lib.NAV_OK
    fb = c.encode("WHEEL_FB_L", dict(Braking=0, Position=1.0, Tick=0), tx)
    assert node.receive(fb) == lib.NAV_OK
    assert node.receive(fb) == lib.NAV_E_STALE  # replayed: intact, not fresh
    bad = bytearray(c.encode("WHEEL_FB_L", dict(Braking=0, Position=1.1, Tick=1), tx).data)
    bad[5] ^= 0x10
    corrupt = can.Message(arbitration_id=0x181, data=bytes(bad), is_extended_id=False)
    assert node.receive(corrupt) == lib.NAV_E_CRC  # corrupt: its own code
    unknown = can.Message(arbitration_id=0x7AB, data=bytes(8), is_extended_id=False)
    assert node.receive(unknown) == lib.NAV_E_RANGE
    assert node.receive(can.Message(arbitration_id=0x201, data=bytes(3), is_extended_id=False)) != 0
    # range raw 0xFFF (4.095 m) beyond the DBC's 4 m; bearing raw beyond pi
    assert (
        node.receive(
            can.Message(arbitration_id=0x201, data=bytes(4) + b"\xff\x0f\0\0", is_extended_id=False)
        )
        != 0
    )
    k = node.counters
    assert (k.repeated, k.bad_crc, k.unknown_id, k.wrong_length, k.out_of_range) == (1, 1, 1, 1, 1)
    assert node.mode == "wait_mission"
    out = node.tick()  # no mission yet: zero, disabled commands
    _, sig = Codec().decode(out[0], {"MOTOR_CMD_L": E2EReceiver(3)})
    assert sig["Enable"] == 0 and sig["WheelSpeed"] == 0


def test_hil_episode_reaches_the_goal_like_eval_and_logs_replay(
    cfg, hallway, fixture_policy, tmp_path, idle_bus
):
    log = tmp_path / "run.asc"
    r = run_hil_episode(cfg, hallway, fixture_policy, 1, log_path=log)
    e = run_episode(cfg, hallway, ClusterPolicy.load(FIXTURE), 1)
    assert r.success and e.success
    assert abs(r.time_s - e.time_s) / e.time_s < 0.1, (r.time_s, e.time_s)
    assert sum(r.link.controller[k] for k in ("bad_crc", "repeated", "wrong_seq")) == 0
    # replay: the logged inputs of the controller give the logged commands again
    frames = list(can.LogReader(str(log)))
    assert len(frames) == r.link.frames
    sent, replayed = [], []
    node = _node(None, cfg, idle_bus)
    for m in frames:
        if m.arbitration_id in (0x101, 0x102, 0x401, 0x402):
            if m.arbitration_id == 0x101:  # the controller's sync window ended here
                replayed += [bytes(x.data) for x in node.tick()]
            sent.append(bytes(m.data))
        else:
            node.receive(m)
    assert replayed == sent


@pytest.mark.parametrize("kind", ["loss", "delay"])
def test_hil_reaches_the_goal_with_lost_or_delayed_frames(cfg, hallway, fixture_policy, kind):
    nodes = ("sync", "motor_l", "motor_r", "camera", "mission", "nav")
    faults = {n: {kind: 0.1} for n in nodes}
    r = run_hil_episode(cfg, hallway, fixture_policy, 3, faults=faults)
    assert r.success, r
    hit = sum(v["dropped" if kind == "loss" else "delayed"] for v in r.link.injected.values())
    assert hit > 0.05 * r.link.frames  # about 10 % of the frames sent
    if kind == "loss":  # the camera's frames lost: the controller saw short frames
        assert r.link.controller["obs_frames_dropped"] > 0
    else:  # a command held back a tick is for the SYNC before: the drivers refuse it as stale
        assert r.link.refused["stale"] > 0


SILENT_TIMEOUT_S = 20.0
"""The silenced episodes' time limit: 14 s of standing still after tick 60 (the hallway's own
150 s would cost the emulated guest of `make socketcan` minutes and show nothing more)."""


def test_silent_controller_stops_the_wheels_within_the_watchdog(cfg, hallway, fixture_policy, bus):
    """The controller falls silent after tick 60: the drivers brake one watchdog period after
    its last command, and the wheels stand still (rim speeds < 1 mm/s) at the latest watchdog_s +
    v / max_accel + one tick after it (the speed it had, shed at the acceleration limit), and
    stay still to the end of the episode (SILENT_TIMEOUT_S)."""
    seen, speed = {}, {}

    def cut(k, nodes):
        world = nodes["world"]
        if k == 60:
            nodes["nav"].bus.silent = True
            seen["last"], seen["v"] = world.t, abs(world.body_velocity()[0])
        if (
            "last" in seen
            and "brake" not in seen
            and all(m.braking for m in (nodes["motor_l"], nodes["motor_r"]))
        ):
            seen["brake"] = world.t
        if "last" in seen:
            speed[world.t] = max(abs(w) for w in world.wheel_speed)

    short = dataclasses.replace(hallway, timeout_s=SILENT_TIMEOUT_S)
    r = run_hil_episode(cfg, short, fixture_policy, 2, faults={"nav": {}}, on_tick=cut, **bus)
    assert not r.success and r.outcome == "timeout" and max(speed.keys()) >= SILENT_TIMEOUT_S - 0.2
    # both times are read after a world step: the last valid command came in tick 60, and the
    # drivers brake from the tick its age reaches the watchdog period, not earlier or later
    assert seen["brake"] - seen["last"] == pytest.approx(cfg.can.watchdog_s)
    assert seen["v"] > 0.1  # it was driving
    bound = cfg.can.watchdog_s + seen["v"] / cfg.robot.max_accel + cfg.world.dt
    still = min(t for t, v in speed.items() if v < 1e-3)
    assert still - seen["last"] <= bound + 1e-9, (still - seen["last"], bound)
    assert all(v < 1e-3 for t, v in speed.items() if t >= still)


def test_lost_feedback_zeroes_the_command_and_faults_then_recovers(
    cfg, hallway, fixture_policy, bus
):
    log = {}

    def cut(k, nodes):
        for n in ("motor_l", "motor_r"):
            nodes[n].bus.silent = 39 <= k < 49  # set after tick k: no feedback in 40..49
        nav = nodes["nav"]
        _, sig = Codec().decode(nav.sent[0])
        log[k] = (nav.mode, sig["WheelSpeed"], sig["Enable"])

    faults = {"motor_l": {}, "motor_r": {}}
    r = run_hil_episode(cfg, hallway, fixture_policy, 4, faults=faults, on_tick=cut, **bus)
    T = cfg.can.feedback_timeout_ticks
    # feedback of tick 40 is missing: the fault stands at tick 40 + T - 1, command zero
    assert log[40 + T - 2][0] == "run"
    assert log[40 + T - 1] == ("feedback_lost", 0.0, 0)
    assert all(log[k][0] == "feedback_lost" for k in range(40 + T - 1, 50))
    R = cfg.can.feedback_recover_ticks
    # the first frame of each wheel after the gap jumps the alive counter: refused, resynced;
    # then R ticks of fresh feedback re-enable the drive
    assert log[50 + R - 1][0] == "feedback_lost" and log[50 + R][0] == "run"
    assert r.link.controller["wrong_seq"] == 2
    assert r.link.controller["feedback_faults"] == 1 and r.success


def test_the_window_is_complete_exactly_when_the_ticks_feedback_and_frame_end_are_in(
    cfg, hallway, fixture_policy, idle_bus
):
    """nav_node_window_complete: 0 while the node waits for its mission, whatever came; read
    before each tick of a HIL episode, 1 on every running tick whose feedback and camera frame
    came, 0 on the ticks the left driver is silent (40..49) or the camera is (70..72), and 0 just
    after each tick until the next SYNC's frames are in."""
    waiting, c = _node(None, cfg, idle_bus), Codec()
    frames = [c.encode("SYNC", dict(Tick=0, Epoch=0))]
    frames += [
        c.encode(f"WHEEL_FB_{s}", dict(Braking=0, Position=0, Tick=0), E2ESender()) for s in "LR"
    ]
    frames.append(c.encode("CAM_FRAME_END", dict(Seq=0, Count=0, Tick=0)))
    assert [waiting.receive(f) for f in frames] == [0] * 4  # every frame used
    assert (
        waiting.m.lib.nav_node_window_complete(waiting._node) == 0
        and waiting.mode == "wait_mission"
    )
    seen: dict[int, tuple[str, int, int]] = {}

    class Watching(CanControllerNode):
        def tick(self):
            lib, mode = self.m.lib, self.mode
            before = lib.nav_node_window_complete(self._node)
            out = super().tick()
            seen[len(seen)] = (mode, before, lib.nav_node_window_complete(self._node))
            return out

    def cut(k, nodes):
        nodes["motor_l"].bus.silent = 39 <= k < 49  # set after tick k: silent in 40..49
        nodes["camera"].bus.silent = 69 <= k < 72

    faults = {"motor_l": {}, "camera": {}}
    r = run_hil_episode(
        cfg, hallway, fixture_policy, 4, faults=faults, on_tick=cut,
        controller=lambda bus: Watching(bus, cfg, fixture_policy),
    )  # fmt: skip
    assert r.success and len(seen) == r.ticks
    assert all(after == 0 for _, _, after in seen.values())
    gaps = set(range(40, 50)) | set(range(70, 73))
    running = [k for k in range(r.ticks) if seen[k][0] == "run" and k not in gaps]
    assert len(running) > 100 and all(seen[k][1] == 1 for k in running)
    assert all(seen[k][1] == 0 for k in gaps)
    m = c_module(True)
    assert m.lib.nav_node_window_complete(m.ffi.NULL) == 0


def test_replayed_and_out_of_range_frames_are_rejected_in_the_loop(
    cfg, hallway, fixture_policy, bus
):
    """A faulty transmitter on the controller's side: every 7th left command frame repeats the
    previous one, every 11th carries a wheel speed of 3 m/s (beyond the DBC's [-2, 2] m/s)
    with a valid CRC and alive counter, every 13th has a bit flipped (a bad CRC). The left
    driver refuses both kinds, counts each, and the robot still reaches the goal; the right
    driver, untouched, refuses nothing."""
    from blurnav.protocol.codec import e2e_crc

    state = {"n": 0, "prev": None}

    def faulty(msg):
        if msg.arbitration_id != 0x101:
            return msg
        state["n"] += 1
        if state["n"] % 7 == 0 and state["prev"] is not None:
            return state["prev"]
        state["prev"] = msg
        if state["n"] % 11 == 0:
            data = bytearray(msg.data)
            data[2:4] = (3000).to_bytes(2, "little", signed=True)  # 3.000 m/s, raw
            data[0] = e2e_crc(0x101 ^ state["epoch"], data)  # a faulty node of this epoch
            return can.Message(arbitration_id=0x101, data=bytes(data), is_extended_id=False)
        if state["n"] % 13 == 0:  # one bit of the wheel speed flipped on the wire: a bad CRC
            data = bytearray(msg.data)
            data[3] ^= 0x04
            return can.Message(arbitration_id=0x101, data=bytes(data), is_extended_id=False)
        return msg

    seen = {}

    def count(k, nodes):
        seen["left"], seen["right"] = nodes["motor_l"].refused, nodes["motor_r"].refused
        state["epoch"] = nodes["sync"].epoch

    r = run_hil_episode(
        cfg, hallway, fixture_policy, 5, faults={"nav": {"mutate": faulty}}, on_tick=count, **bus
    )
    assert r.success
    left, right = seen["left"].counts, seen["right"].counts
    assert left["repeated"] > 0 and left["out_of_range"] > 0 and left["bad_crc"] > 0
    assert seen["right"].total == 0, right


def test_generated_codec_and_socketcan_program_compile_strictly(tmp_path):
    from tools.socketcan import build_program

    codec = can_codec()
    compile_objects([codec / "nav_can.c"], tmp_path, flags=STRICT)
    exe = build_program(tmp_path / "nav_socketcan")  # every strict flag, warnings as errors
    p = subprocess.run([str(exe)], capture_output=True, text=True)
    assert p.returncode == 2 and "usage" in p.stderr


@pytest.mark.parametrize("interface,channel", [("bogus", "vcan0"), ("socketcan", "blurnav_none0")])
def test_a_bus_that_cannot_open_is_one_clear_error(
    cfg, hallway, fixture_policy, interface, channel
):
    # an unknown python-can interface; a SocketCAN device that does not exist (on this kernel,
    # one without SocketCAN at all: errno 97)
    with pytest.raises(ValueError, match=f"cannot open CAN bus {interface}:{channel}"):
        run_hil_episode(cfg, hallway, fixture_policy, 1, interface=interface, channel=channel)


def test_hil_refuses_a_bus_that_cannot_open_before_any_episode(
    cfg, hallway, fixture_policy, monkeypatch
):
    import blurnav.trainer.hil as hil

    started = []
    monkeypatch.setattr(hil, "run_hil_episode", lambda *a, **kw: started.append(a))
    with pytest.raises(ValueError, match="cannot open CAN bus socketcan:blurnav_none0"):
        hil.run_hil(
            cfg, hallway, fixture_policy, "clusters:x", 1, 2,
            interface="socketcan", channel="blurnav_none0",
        )  # fmt: skip
    assert started == []


def test_a_failed_hil_setup_closes_the_buses_it_opened(
    cfg, hallway, fixture_policy, tmp_path, caplog
):
    import gc

    with pytest.raises(ValueError, match="unknown log format"):
        run_hil_episode(cfg, hallway, fixture_policy, 1, log_path=tmp_path / "bus.weird")
    with pytest.raises(TypeError):  # a fault the FaultyBus does not know, after the buses opened
        run_hil_episode(cfg, hallway, fixture_policy, 1, faults={"camera": {"warp": 1}})
    gc.collect()
    assert "not properly shut down" not in caplog.text


@pytest.mark.parametrize("loss", ["1.5", "-0.1", "nan"])
def test_hil_refuses_a_loss_rate_that_is_no_probability(loss, capsys):
    from blurnav.trainer.cli import main

    with pytest.raises(SystemExit) as e:
        main(["hil", "--policy", "clusters:x.json", "--loss", loss])
    assert e.value.code == 2 and "expected a probability in [0, 1]" in capsys.readouterr().err


def test_fuzz_c_frame_decoders_with_asan_and_ubsan(tmp_path):
    """10^6 random, E2E-valid-but-random and bit-flipped frames per seed into nav_node_rx, with
    the sync window ending every 16 inputs; any sanitizer finding aborts with exit != 0. Seed 4
    runs the CiA 402 motor profile, with the drives' frames among the inputs."""
    codec = can_codec()
    fixture = C_DIR / "fixtures" / "nav_policy_data.h"
    exe = tmp_path / "fuzz_node"
    cmd = [
        "gcc",
        "-std=c99",
        "-O1",
        "-g",
        "-fsanitize=address,undefined",
        "-fno-sanitize-recover=all",
        f"-I{C_DIR / 'include'}",
        f"-I{codec}",
        f'-DNAV_POLICY_DATA="{fixture}"',
        str(C_DIR / "tests" / "fuzz_node.c"),
        *map(str, sorted((C_DIR / "src").glob("*.c"))),
        str(codec / "nav_can.c"),
        "-lm",
        "-o",
        str(exe),
    ]
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    for args in (["1"], ["2"], ["3"], ["4", "cia402"]):
        p = subprocess.run(
            [str(exe), "1000000", *args], capture_output=True, text=True, timeout=300
        )
        assert p.returncode == 0, p.stderr
        assert p.stdout.startswith("inputs 1000000 "), p.stdout
        assert "runtime error" not in p.stderr and "AddressSanitizer" not in p.stderr


def test_plausible_traffic_with_rare_corruption_keeps_the_state_sound(tmp_path):
    """fuzz_traffic.c: missions driven in a closed loop with plausible feedback and camera frames,
    one frame in 64 with a bit flipped and one in 128 dropped, under ASan and UBSan. Unlike the
    random fuzzer, nearly every tick runs the filter, the policy and the controller, and after
    each the estimate is finite, P symmetric positive definite, the command within 2 m/s."""
    codec = can_codec()
    fixture = C_DIR / "fixtures" / "nav_policy_data.h"
    exe = tmp_path / "fuzz_traffic"
    cmd = [
        "gcc", "-std=c99", "-O1", "-g", "-fsanitize=address,undefined",
        "-fno-sanitize-recover=all", f"-I{C_DIR / 'include'}", f"-I{codec}",
        f'-DNAV_POLICY_DATA="{fixture}"', str(C_DIR / "tests" / "fuzz_traffic.c"),
        *map(str, sorted((C_DIR / "src").glob("*.c"))), str(codec / "nav_can.c"), "-lm",
        "-o", str(exe),
    ]  # fmt: skip
    p = subprocess.run(cmd, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    for seed in ("1", "2"):
        p = subprocess.run([str(exe), "100000", seed], capture_output=True, text=True, timeout=300)
        assert p.returncode == 0, p.stderr
        stats = dict(zip(p.stdout.split()[::2], map(int, p.stdout.split()[1::2]), strict=True))
        assert stats["ticks"] == 100_000 and stats["steps"] >= 0.9 * stats["ticks"], stats
        assert stats["fused"] >= stats["ticks"] and stats["goals"] > 0, stats
        assert stats["corrupted"] > 1000 and stats["dropped"] > 500, stats


def test_replayed_commands_after_the_controller_falls_silent_do_not_feed_the_watchdog(
    cfg, hallway, fixture_policy, bus
):
    """The controller falls silent after tick 60; an attacker (or a stuck gateway) replays its
    last 16 command frames in order, one tick's worth per tick. The 4-bit alive counter follows
    on, so the E2E check alone accepts them; a driver takes only a command for the current SYNC,
    so it refuses them as stale and brakes exactly one watchdog period after the last real
    command, as if the controller were silent."""
    seen, history, replay = {}, [], []

    def attack(k, nodes):
        nav, motors = nodes["nav"], (nodes["motor_l"], nodes["motor_r"])
        if k < 60:
            history.append([m for m in nav.sent if m.arbitration_id in (0x101, 0x102)])
            return
        if k == 60:
            nav.bus.silent = True
            seen["last"] = nodes["world"].t
            replay.extend(history[-16:])
        if replay:
            for m in replay.pop(0):
                nav.bus.bus.send(m)  # under the silenced FaultyBus, straight onto the wire
        if "brake" not in seen and all(m.braking for m in motors):
            seen["brake"] = nodes["world"].t

    short = dataclasses.replace(hallway, timeout_s=SILENT_TIMEOUT_S)
    r = run_hil_episode(cfg, short, fixture_policy, 2, faults={"nav": {}}, on_tick=attack, **bus)
    assert "brake" in seen, "the replayed commands kept the wheels driving"
    assert seen["brake"] - seen["last"] == pytest.approx(cfg.can.watchdog_s)
    assert r.link.refused["stale"] >= 2 * 15


@pytest.mark.parametrize("profile", ["blurnav", "cia402"])
def test_no_bus_queues_frames_from_one_tick_to_the_next(cfg, hallway, fixture_policy, profile):
    """After every tick each node's receive queue is empty: every bus is read, the SYNC master's
    too (it never read its own, which queued every frame of a run: 31,401 at tick 2,999, and a
    day-long scenario's memory grew with it; `python -m tools.hil_memory` measures the curve)."""
    from blurnav.trainer.config import load_drives

    longest: dict[str, int] = {}

    def watch(k, nodes):
        for name, node in nodes.items():
            bus = getattr(node, "bus", None) or getattr(getattr(node, "network", None), "bus", None)
            q = getattr(getattr(bus, "bus", bus), "queue", None)
            if q is not None:
                longest[name] = max(longest.get(name, 0), q.qsize())

    drives = load_drives() if profile == "cia402" else None
    r = run_hil_episode(cfg, hallway, fixture_policy, 1, on_tick=watch, drives=drives)
    assert r.success and r.ticks > 100
    assert set(longest) == {"sync", "motor_l", "motor_r", "camera", "mission", "nav"}
    assert longest == dict.fromkeys(longest, 0), longest
