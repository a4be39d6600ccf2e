"""cffi (API mode) build of the world's per-tick C (sim/csrc/world_tick.c): pip builds it with
blurnav (`setup.py` -> `world_ffi`) into `blurnav.sim._world_tick`, our C compiled with the strict
flags of runtime_c/strict.flags, cffi's wrapper with the compiler's defaults. The module carries
the hash of its sources, so sim/world.py refuses a stale build.

This file is also executed on its own by cffi's setuptools hook, so it imports nothing of
blurnav.
"""

import hashlib
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # world_ffi imports cffi when it runs: loading the built tick needs none of it
    import cffi

ROOT = Path(__file__).resolve().parent.parent
CSRC = ROOT / "sim" / "csrc"
MODULE = "blurnav.sim._world_tick"
SOURCES = [CSRC / "world_tick.c"]
HEADER = CSRC / "world_tick.h"
__all__ = ["CSRC", "HEADER", "MODULE", "SOURCES", "source_hash", "world_ffi"]


def _cdef() -> str:
    """cffi's declarations: the header itself without its preprocessor lines (one source)."""
    lines = HEADER.read_text().splitlines()
    body = "\n".join(line for line in lines if not line.lstrip().startswith("#"))
    return body + "\nconst char *sim_world_tick_source_hash(void);\n"


def source_hash() -> str:
    """Hash of what the module is built from: the C, its header, this file and the flags."""
    h = hashlib.sha256()
    for p in [*SOURCES, HEADER, Path(__file__).resolve()]:
        h.update(p.read_bytes())
    h.update((ROOT / "runtime_c" / "strict.flags").read_bytes())
    return h.hexdigest()[:16]


def world_ffi() -> "cffi.FFI":
    """The pip-built module; setup.py's build_ext adds the objects of SOURCES."""
    import cffi

    ffi = cffi.FFI()
    ffi.cdef(_cdef())
    ffi.set_source(
        MODULE,
        '#include "world_tick.h"\n'
        f'static const char *sim_world_tick_source_hash(void) {{ return "{source_hash()}"; }}\n',
        include_dirs=[str(CSRC)],
    )
    return ffi
