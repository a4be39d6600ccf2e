"""runtime_c is a C product: its CAN codec is committed and is what the DBC generates, and it
builds and runs its own C tests with a C compiler and make alone, no Python on the PATH."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

from blurnav.runtime_py.cbuild import C_DIR, CODEC_DIR, generate_codec

pytestmark = pytest.mark.skipif(shutil.which("make") is None, reason="make is not installed")


def test_the_committed_codec_is_what_the_dbc_generates(tmp_path):
    """If this fails, protocol/blurnav.dbc changed without `make codec`."""
    out = generate_codec(tmp_path)
    for f in ("nav_can.c", "nav_can.h"):
        assert (out / f).read_bytes() == (CODEC_DIR / f).read_bytes(), f"{f}: run `make codec`"


def test_runtime_c_builds_and_checks_with_make_and_a_compiler_alone(tmp_path):
    """`make -C runtime_c lib check` in an environment of PATH=/usr/bin:/bin only (no .venv,
    no Python needed), the C tests at small sizes; CI runs them at full size."""
    env = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp")}
    sizes = ["PROP_STEPS=2000", "FUZZ_FRAMES=20000", "FUZZ_CIA402=5000", "TRAFFIC_TICKS=5000"]
    p = subprocess.run(
        ["make", "-C", str(C_DIR), "lib", "check", f"BUILD={tmp_path}", *sizes],
        env=env,
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stdout[-2000:] + p.stderr[-2000:]
    assert (tmp_path / "libnav.a").stat().st_size > 10_000
    out = p.stdout
    assert out.count("violations=0") == 2 and "inputs 20000" in out and "ticks 5000" in out
    assert not list(Path(C_DIR).glob("build"))  # everything went to BUILD
