"""The C runtime built as libcanard is: gcc and clang, -m32 and -m64, C99 and C11, every one with
the strict warnings of runtime_c/strict.flags as errors; each build then links the node fuzzer
and runs it (both motor profiles), so a 32-bit data model is exercised, not only compiled.

The cantools-generated codec (nav_can.c) is held to the same flags, except two clang warnings
for it: -Wdouble-promotion (the generator rounds floats through a double helper) and
-Wunused-function (it emits shift helpers for every width, used or not)."""

import shutil
import subprocess
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from blurnav.runtime_py.cbuild import C_DIR, STRICT, can_codec

FIXTURE = C_DIR / "fixtures" / "nav_policy_data.h"
COMPILERS = [c for c in ("gcc", "clang") if shutil.which(c)]
MATRIX = [
    (cc, m, std) for cc in ("gcc", "clang") for m in ("-m32", "-m64") for std in ("c99", "c11")
]


def _can_link_m32(cc: str) -> bool:
    if shutil.which(cc) is None:
        return False
    p = subprocess.run(
        [cc, "-m32", "-x", "c", "-", "-o", "/dev/null"],
        input="int main(void){return 0;}",
        capture_output=True,
        text=True,
    )
    return p.returncode == 0


def _build(cc: str, m: str, std: str, out: Path) -> Path:
    codec = can_codec()
    flags = [f for f in STRICT if not f.startswith("-std=")] + [f"-std={std}", m, "-O2"]
    inc = [f"-I{C_DIR / 'include'}", f"-I{codec}", f'-DNAV_POLICY_DATA="{FIXTURE}"']
    out.mkdir(parents=True, exist_ok=True)
    objs = []

    def compile_one(src: Path) -> Path:
        generated = cc == "clang" and src.name == "nav_can.c"
        extra = ["-Wno-double-promotion", "-Wno-unused-function"] if generated else []
        o = out / (src.stem + ".o")
        p = subprocess.run(
            [cc, *flags, *extra, *inc, "-c", str(src), "-o", str(o)],
            capture_output=True,
            text=True,
        )
        assert p.returncode == 0, f"{cc} {m} -std={std} {src.name}:\n{p.stderr}"
        return o

    srcs = sorted((C_DIR / "src").glob("*.c")) + [codec / "nav_can.c"]
    with ThreadPoolExecutor(2) as pool:
        objs = list(pool.map(compile_one, srcs))
    exe = out / "fuzz_node"
    p = subprocess.run(
        [cc, m, f"-std={std}", "-O1", *inc, str(C_DIR / "tests" / "fuzz_node.c"),
         *map(str, objs), "-lm", "-o", str(exe)],
        capture_output=True,
        text=True,
    )  # fmt: skip
    assert p.returncode == 0, f"{cc} {m} -std={std} fuzz_node:\n{p.stderr}"
    return exe


@pytest.mark.parametrize("cc, m, std", MATRIX, ids=lambda v: v.lstrip("-"))
def test_strict_build_and_fuzz_run(tmp_path, cc, m, std):
    if shutil.which(cc) is None:
        pytest.skip(f"{cc} is not installed (.ci/run installs it)")
    if m == "-m32" and not _can_link_m32(cc):
        pytest.skip(f"{cc} cannot link -m32 programs here (.ci/run installs gcc-multilib)")
    exe = _build(cc, m, std, tmp_path / f"{cc}{m}{std}")
    for args in (["20000", "7"], ["20000", "8", "cia402"]):
        r = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        assert r.stdout.startswith("inputs 20000 "), r.stdout
