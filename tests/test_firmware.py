"""The firmware on the emulated Cortex-M4F (QEMU mps2-an386): the runtime's on-target tests and the
recorded traces give the host float build's results; the memory budget is measured. The
STM32F405 node (`blurnav firmware`, trainer.firmware) boots on QEMU's netduinoplus2."""

import pytest

from blurnav.trainer import firmware as product
from blurnav.trainer.cli import main as blurnav
from tools import firmware

pytestmark = pytest.mark.skipif(firmware.toolchain() is not None, reason=str(firmware.toolchain()))


@pytest.fixture(scope="module")
def built():
    return firmware.build_firmware()


def test_firmware_tests_pass_on_the_emulated_mcu_and_match_the_host(built):
    r = firmware.run_firmware_tests(built["elf"])
    assert r["returncode"] == 0, r["stdout"] + r["stderr"]
    assert len(r["tests"]) == 4 and all(t.split(": ")[1].startswith("ok") for t in r["tests"])
    cmp = firmware.compare(r["rows"], firmware.host_reference())
    assert cmp["ticks"] == 267 and cmp["discrete_mismatches"] == 0
    assert cmp["worst_rel"] < 1e-4, cmp
    steps, counts = r["bench"]
    assert steps > 0 and counts > 0


def test_memory_report_counts_the_runtime_objects(built):
    rep = firmware.memory_report(built["objects"])
    assert set(rep["flash"]) >= {"nav_ukf", "nav_node", "nav_policy", "nav_can"}
    assert rep["stack"] > 0 and rep["stack_chain"][0] in ("nav_node_tick", "nav_node_rx")
    assert 0 < rep["policy_rodata"] <= 256


def test_closed_loop_episode_with_the_firmware_as_the_controller(built):
    """SLCAN over the emulated UART: the firmware drives the simulated robot to the goal, with
    the outcome and time of the in-process C runtime (float) on the same seed."""
    loop = firmware.closed_loop(built["node_elf"])
    assert loop["firmware"]["outcome"] == loop["host"]["outcome"] == "goal", loop
    assert loop["firmware"]["time_s"] == pytest.approx(loop["host"]["time_s"], abs=0.5), loop


@pytest.fixture(scope="module")
def stm32():
    return product.build_stm32()


def test_the_stm32f405_image_fits_its_part_and_starts_where_the_part_boots(stm32):
    import struct

    size = product.image_size(stm32["elf"])
    assert 0 < size["flash"] <= 1024 * 1024 and 0 < size["ram"] <= 128 * 1024
    sp, reset = struct.unpack("<II", stm32["bin"].read_bytes()[:8])  # the vector table's head
    assert 0x20000000 < sp <= 0x20000000 + 128 * 1024 and sp % 8 == 0
    assert 0x08000000 <= reset < 0x08000000 + size["flash"] and reset & 1  # Thumb
    rep = product.memory_report(stm32["objects"])
    assert rep["stack"] <= 1024 and sum(rep["ram"].values()) == 0


def test_the_stm32f405_image_boots_on_qemus_netduinoplus2():
    """QEMU's STM32F405 models no RCC and no bxCAN: the image falls back to HSI, reports on
    USART1, and its CAN initialization times out within its bound instead of hanging."""
    q = product.build_stm32(qemu=True)
    r = firmware.run_stm32_qemu(q["elf"])
    assert r["returncode"] == 0, r
    assert r["lines"][:4] == [
        "blurnav node, stm32f405",
        "clock core Hz: 16000000",
        "nav_node_init: 0",
        "bxcan init: NAV_E_TIMEOUT",
    ]
    assert int(r["lines"][4].removeprefix("systick ms: ")) > 0  # SysTick runs


@pytest.mark.parametrize("what", ["build", "flash"])
def test_an_image_for_a_robot_refuses_a_policy_nobody_chose(capsys, tmp_path, what):
    """Before `make compress` there is no main policy header: build and flash refuse, before
    building, instead of building in the test fixture's clusters."""
    missing = tmp_path / "nav_policy_data.h"
    code = blurnav(["firmware", what, "--policy-header", str(missing)])
    out, err = capsys.readouterr()
    assert code == 2 and f"no policy header at {missing}" in err and "make compress" in err
    assert "firmware build/" not in out  # nothing built


def test_flash_without_a_probe_says_the_command_and_fails(capsys):
    code = blurnav(["firmware", "flash", "--policy-header", "fixture"])
    out, err = capsys.readouterr()
    assert "flash: openocd -f interface/stlink.cfg -f target/stm32f4x.cfg -c 'program " in out
    assert code in (1, 2)  # 1: OpenOCD found no probe; 2: OpenOCD is not installed
    assert ("is an ST-LINK probe connected?" in err) if code == 1 else ("apt-get install" in err)


def test_the_stm32f405_image_for_cia402_drives_boots_with_its_drive_parameters_accepted():
    """Built from configs/drives/cia402.toml: nav_node_init accepts the CiA 402 parameters the
    drive file gave it (0 = NAV_OK), and the CiA 402 master is in the image."""
    from blurnav.trainer.config import load_drives

    q = product.build_stm32(qemu=True, drives=load_drives())
    r = firmware.run_stm32_qemu(q["elf"])
    assert r["returncode"] == 0, r
    assert r["lines"][2:4] == ["nav_node_init: 0", "bxcan init: NAV_E_TIMEOUT"]
    rep = product.memory_report(q["objects"])
    assert rep["flash"]["nav_cia402"] > 0 and sum(rep["ram"].values()) == 0
    assert rep["stack"] <= 1024
