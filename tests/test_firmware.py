"""The firmware on the emulated Cortex-M4F (QEMU mps2-an386): the runtime's on-target tests and the
recorded traces give the host float build's results; the memory budget is measured."""

import pytest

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
