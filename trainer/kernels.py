"""One set of numeric kernels on every x86-64 CPU with AVX2 and FMA, so that one seed gives the
same bytes on any of them.

numpy and OpenBLAS pick their kernels when they load, by the CPU: on a CPU with AVX-512, numpy's
exp and arctan2 of float64 run SIMD kernels whose last bits differ from libm's, and OpenBLAS runs
its SkylakeX dot products and matrix-vector products, which sum in another order than its
Haswell ones. Learning amplifies such last bits: a Q value that ties or nearly ties goes the
other way, and from there the episode differs. Measured (`make reproduce`, K = 50): the tables
made on an Intel CPU with AVX-512 and those made on an AMD EPYC with AVX2 agree on every
baseline, while about a third of the learned policies differ (106 of 300).

`pin_kernels()` caps both libraries at the AVX2 and FMA kernels (numpy's x86-64-v3 targets,
OpenBLAS's Haswell core) through their own environment variables, which they read when they
load. So it acts only before numpy is imported in the process: the `blurnav` command, the
research probes, the developer tools (`python -m tools.NAME`: the bench, scaling, compression)
and the tests call it first. Its child processes (joblib and dask workers)
inherit the variables. Each library's pin stands alone: a variable the user set (numpy's
NPY_DISABLE_CPU_FEATURES or NPY_ENABLE_CPU_FEATURES, OpenBLAS's OPENBLAS_CORETYPE) keeps that
library's kernels as chosen, and the other library is still pinned; a machine that sets
OPENBLAS_CORETYPE=Haswell for its own reasons thus still gets numpy's AVX2 kernels and the same
bytes. On another CPU (without AVX2 and FMA, or not x86-64) it changes nothing.

A learning run records `kernel_environment()` in its checkpoints (trainer.train), so that an
interrupted run resumes only under the kernels it began with: a run half learned with one set
and finished with another would match neither.
"""

import os
import sys

__all__ = ["KERNEL_PINS", "KERNEL_VARIABLES", "kernel_environment", "pin_kernels"]

KERNEL_PINS = {
    # numpy 2.4's dispatch targets above x86-64-v3 (numpy.show_config() lists them)
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
    "OPENBLAS_CORETYPE": "Haswell",
}
# the variables by which a user chooses each pinned variable's library's kernels
_CHOSEN_BY = {
    "NPY_DISABLE_CPU_FEATURES": ("NPY_DISABLE_CPU_FEATURES", "NPY_ENABLE_CPU_FEATURES"),
    "OPENBLAS_CORETYPE": ("OPENBLAS_CORETYPE",),
}
# every variable by which a user chooses the kernels
KERNEL_VARIABLES = tuple(sorted({v for names in _CHOSEN_BY.values() for v in names}))


def _has_avx2_fma(cpuinfo: str = "/proc/cpuinfo") -> bool:
    try:
        with open(cpuinfo, encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    return {"avx2", "fma"} <= flags
    except OSError:
        pass
    return False


def pin_kernels(environ=os.environ, cpuinfo: str = "/proc/cpuinfo") -> dict[str, str]:
    """Set KERNEL_PINS in `environ` where they apply; returns what it set (empty when numpy is
    already loaded or the CPU is another; without the pin of a library whose kernels the user
    chose)."""
    uname = getattr(os, "uname", None)  # (absent on Windows)
    if "numpy" in sys.modules or uname is None or uname().machine != "x86_64":
        return {}
    if not _has_avx2_fma(cpuinfo):
        return {}
    pins = {k: v for k, v in KERNEL_PINS.items() if not any(c in environ for c in _CHOSEN_BY[k])}
    environ.update(pins)
    return pins


def kernel_environment(environ=os.environ) -> dict[str, str]:
    """The kernel variables set in `environ`, pins and the user's choices alike (KERNEL_VARIABLES):
    what names the kernels a process started after pin_kernels() runs."""
    return {k: environ[k] for k in KERNEL_VARIABLES if k in environ}
