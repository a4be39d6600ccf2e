"""The numeric kernels are pinned before numpy loads (trainer/kernels.py): numpy's dispatch
targets above x86-64-v3 are off and OpenBLAS runs its Haswell kernels, in the `blurnav`
command, its workers and this test process, on every x86-64 CPU with AVX2 and FMA."""

import json
import os
import subprocess
import sys

import pytest

from blurnav.trainer.kernels import KERNEL_PINS, _has_avx2_fma

AVX2 = _has_avx2_fma()
needs_avx2 = pytest.mark.skipif(not AVX2, reason="the pin applies to CPUs with AVX2 and FMA")

PROBE = """
import json, os, sys
{before}
import numpy
from numpy._core._multiarray_umath import __cpu_features__ as F
from threadpoolctl import threadpool_info
numpy.ones((3, 3)) @ numpy.ones(3)  # loads OpenBLAS
arch = [i.get("architecture") for i in threadpool_info() if i["internal_api"] == "openblas"]
print(json.dumps({{"env": {{k: os.environ.get(k) for k in {keys!r}}}, "v4": F["X86_V4"],
                  "arch": arch}}))
"""


def _probe(before: str, env=None) -> dict:
    code = PROBE.format(before=before, keys=list(KERNEL_PINS))
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env
    )
    return json.loads(out.stdout)


def _env_without_pins() -> dict:
    return {k: v for k, v in os.environ.items() if k not in KERNEL_PINS}


@needs_avx2
def test_the_command_line_pins_numpy_and_openblas_before_they_load():
    got = _probe("import blurnav.trainer.cli", env=_env_without_pins())
    assert got["env"] == KERNEL_PINS
    assert got["v4"] is False
    assert got["arch"] and all(a == "Haswell" for a in got["arch"])


@needs_avx2
@pytest.mark.parametrize("package", ["research", "tools"])
def test_the_research_probes_and_the_tools_pin_the_kernels_too(package):
    got = _probe(f"import {package}", env=_env_without_pins())
    assert got["env"] == KERNEL_PINS and got["v4"] is False


@needs_avx2
def test_this_test_process_runs_the_pinned_kernels():
    # conftest.py pins before numpy loads; OpenBLAS read the variable when it loaded
    import numpy as np
    from threadpoolctl import threadpool_info

    np.ones((3, 3)) @ np.ones(3)  # OpenBLAS is loaded
    assert {k: os.environ.get(k) for k in KERNEL_PINS} == KERNEL_PINS
    arch = [i.get("architecture") for i in threadpool_info() if i["internal_api"] == "openblas"]
    assert arch and all(a == "Haswell" for a in arch)


def _env_without(*names) -> dict:
    return {k: v for k, v in _env_without_pins().items() if k not in names}


@needs_avx2
def test_an_openblas_kernel_the_user_chose_is_kept_and_numpy_still_pinned():
    # a machine may set OPENBLAS_CORETYPE for its own reasons: numpy's AVX-512 kernels would
    # still change the bytes, so numpy's pin does not depend on it
    env = {**_env_without("NPY_ENABLE_CPU_FEATURES"), "OPENBLAS_CORETYPE": "Sandybridge"}
    got = _probe("import blurnav.trainer.cli", env=env)
    assert got["env"]["OPENBLAS_CORETYPE"] == "Sandybridge"
    assert got["arch"] and all(a == "Sandybridge" for a in got["arch"])
    assert got["env"]["NPY_DISABLE_CPU_FEATURES"] == KERNEL_PINS["NPY_DISABLE_CPU_FEATURES"]
    assert got["v4"] is False


@needs_avx2
@pytest.mark.parametrize("name", ["NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES"])
def test_numpy_kernels_the_user_chose_are_kept_and_openblas_still_pinned(name):
    env = {**_env_without("NPY_ENABLE_CPU_FEATURES"), name: ""}
    got = _probe("import blurnav.trainer.cli", env=env)
    assert got["env"]["OPENBLAS_CORETYPE"] == "Haswell"
    if name == "NPY_DISABLE_CPU_FEATURES":
        assert got["env"][name] == ""  # the user's (empty: every kernel the CPU has)
        assert got["v4"] is _has_x86_v4()
    assert got["arch"] and all(a == "Haswell" for a in got["arch"])


def _has_x86_v4() -> bool:
    # numpy's X86_V4 target: AVX-512 F, CD, BW, DQ and VL
    v4 = {"avx512f", "avx512cd", "avx512bw", "avx512dq", "avx512vl"}
    with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
        for line in f:
            if line.startswith("flags"):
                return v4 <= set(line.split(":", 1)[1].split())
    return False


def test_nothing_is_pinned_once_numpy_is_loaded_or_on_another_cpu(tmp_path):
    # after numpy loaded, the variables would reach the workers only: parent and workers
    # would run different kernels, so the pin refuses
    code = (
        "import numpy, os, sys\n"
        "from blurnav.trainer.kernels import pin_kernels\n"
        "env = {}\n"
        "print(pin_kernels(env), env)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "{} {}"
    cpuinfo = tmp_path / "cpuinfo"
    cpuinfo.write_text("processor\t: 0\nflags\t\t: fpu sse sse2 avx\n")
    code = (
        "from blurnav.trainer.kernels import pin_kernels\n"
        f"env = {{}}\nprint(pin_kernels(env, {str(cpuinfo)!r}), env)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "{} {}"
    cpuinfo.write_text("processor\t: 0\nflags\t\t: fpu sse sse2 avx avx2 fma\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == f"{KERNEL_PINS} {KERNEL_PINS}"
