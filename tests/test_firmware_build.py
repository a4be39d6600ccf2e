"""The product's builds of the C runtime: runtime_c/Makefile's firmware, flash and socketcan
targets with make and the compilers alone, and the STM32F405 node's memory within a 32 KiB
part's budget."""

import subprocess
from pathlib import Path

import pytest

from blurnav.trainer import firmware
from tools.firmware import toolchain

pytestmark = pytest.mark.skipif(toolchain() is not None, reason=str(toolchain()))


@pytest.fixture(autouse=True, scope="module")
def own_build_folder(tmp_path_factory):
    """This file's images in a folder of their own: tests/test_firmware.py builds the same
    STM32F405 image into build/firmware/ on another pytest-xdist worker, and one build there
    would rewrite the files (the map, the objects) another test is reading."""
    mp = pytest.MonkeyPatch()
    mp.setattr(firmware, "OUT", tmp_path_factory.mktemp("firmware"))
    yield
    mp.undo()


@pytest.mark.parametrize("target", ["firmware", "socketcan", "flash"])
def test_runtime_c_builds_a_program_only_with_the_headers_it_is_told(tmp_path, target):
    """runtime_c/Makefile with make and the compilers alone (no Python on PATH): a board image,
    the SocketCAN program and flash refuse, before compiling, without PARAMS and POLICY, naming
    the one missing and the command that writes it; with a wrong file name for PARAMS as well.
    Given them, `socketcan` builds a program (the firmware's build is every test above)."""
    from blurnav.runtime_py.cbuild import C_DIR
    from blurnav.trainer.cgen import params_header
    from blurnav.trainer.config import load_config

    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}
    params = tmp_path / "nav_params.h"
    params.write_text(params_header(load_config()))
    fixture = C_DIR / "fixtures" / "nav_policy_data.h"
    cases = [
        ([], "PARAMS=: the node's parameter header (blurnav header --params"),
        ([f"PARAMS={params}"], "POLICY=: the policy header (make compress"),
        ([f"PARAMS={tmp_path / 'p.h'}", f"POLICY={fixture}"], "must be called nav_params.h"),
    ]
    for args, said in cases:
        r = subprocess.run(
            ["make", "-C", str(C_DIR), target, f"BUILD={tmp_path / 'b'}", *args],
            env=env, capture_output=True, text=True,
        )  # fmt: skip
        assert r.returncode != 0 and said in r.stderr, r.stderr
        assert not (tmp_path / "b").exists()  # nothing was built
    if target == "socketcan":
        r = subprocess.run(
            ["make", "-s", "-C", str(C_DIR), "socketcan", f"BUILD={tmp_path / 'b'}",
             f"PARAMS={params}", f"POLICY={fixture}"],
            env=env, capture_output=True, text=True,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr
        assert (tmp_path / "b" / "nav_socketcan").stat().st_size > 0


def test_the_stm32f405_node_with_the_cia402_master_fits_a_32_kib_part():
    """The whole image with the CiA 402 master: <= 24 KiB of flash with room left for a policy at
    its 256 B budget (the fixture's is smaller), <= 8 KiB of static RAM; the runtime objects
    without the master <= 16 KiB. The report's parts account for every byte of the image but
    the linker's own (the stack reservation and alignment fill)."""
    from blurnav.trainer.config import load_drives

    b = firmware.build_stm32(drives=load_drives(), policy_h=firmware.FIXTURE_H)
    size = firmware.image_size(b["elf"])
    policy = firmware.policy_rodata(firmware.FIXTURE_H)
    assert size["flash"] + (256 - policy) <= 24 * 1024 and size["ram"] <= 8 * 1024, size
    parts = firmware.image_breakdown(b["elf"].with_suffix(".map"))
    assert 0 <= size["flash"] - sum(parts["flash"].values()) < 64  # alignment fill only
    assert parts["flash"]["nav_cia402"] > 0 and parts["flash"]["libm"] > 0
    assert 4096 <= size["ram"] - sum(parts["ram"].values()) < 4096 + 64  # the main stack
    plain = firmware.build_stm32(policy_h=firmware.FIXTURE_H)
    assert sum(firmware.memory_report(plain["objects"])["flash"].values()) <= 16 * 1024


def test_a_node_built_without_the_cia402_master_holds_none_of_its_state():
    """NAV_CIA402=0 (blurnav's own drives) leaves the master's state out of nav_node_t: the
    board's static RAM (where fw_main keeps the node) is smaller than with the master."""
    from blurnav.trainer.config import load_drives

    ram = {}
    for name, drives in (("own", None), ("cia402", load_drives())):
        b = firmware.build_stm32(drives=drives, policy_h=firmware.FIXTURE_H)
        ram[name] = firmware.image_breakdown(b["elf"].with_suffix(".map"))["ram"]["fw_main"]
    assert ram["own"] < ram["cia402"], ram


@pytest.mark.parametrize("board", ["mps2-an386", "stm32f4"])
def test_make_flash_of_a_board_that_is_not_flashed_says_which_is(board):
    """`make flash` programs the STM32F405 node only: another BOARD gets one line naming the one
    to say, before anything is built or OpenOCD is called (STAMP= keeps make off the venv)."""
    root = Path(__file__).resolve().parent.parent
    r = subprocess.run(
        ["make", "-s", "-C", str(root), "flash", f"BOARD={board}", "STAMP="],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode != 0, r.stdout
    assert f"flash: BOARD={board} cannot be flashed; only BOARD=stm32f405 can" in r.stderr
    assert "openocd" not in r.stdout + r.stderr
