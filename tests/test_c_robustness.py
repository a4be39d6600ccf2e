"""The C filter under random and hostile input: 10^6 predict/update steps keep P symmetric positive
definite and never produce NaN; a sanitizer build (ASan + UBSan) of the same runs clean."""

import shutil
import subprocess
from pathlib import Path

import pytest

from blurnav.runtime_py.cbuild import STRICT_WARNINGS

ROOT = Path(__file__).resolve().parent.parent
C = ROOT / "runtime_c"
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")


def _build(tmp_path, name, extra):
    exe = tmp_path / name
    srcs = [C / "tests" / "prop_ukf.c", C / "src" / "nav_ukf.c", C / "src" / "nav_status.c"]
    # the test program itself mixes doubles into float inputs on purpose: strict flags on the
    # runtime sources only
    objs = []
    for src in srcs[1:]:
        obj = tmp_path / f"{name}_{src.stem}.o"
        subprocess.run(
            [
                "gcc",
                *STRICT_WARNINGS,
                "-O2",
                *extra,
                f"-I{C / 'include'}",
                "-c",
                str(src),
                "-o",
                str(obj),
            ],
            check=True,
        )
        objs.append(str(obj))
    subprocess.run(
        [
            "gcc",
            "-std=c99",
            "-O2",
            *extra,
            f"-I{C / 'include'}",
            str(srcs[0]),
            *objs,
            "-lm",
            "-o",
            str(exe),
        ],
        check=True,
    )
    return exe


def _run(exe, steps, seed):
    p = subprocess.run(
        [str(exe), str(steps), str(seed)], capture_output=True, text=True, timeout=600
    )
    fields = dict(kv.split("=") for kv in p.stdout.split())
    return p.returncode, {k: int(v) for k, v in fields.items()}, p.stderr


@pytest.mark.parametrize("real", ["float", "double"])
def test_a_million_random_steps_keep_P_positive_definite(tmp_path, real):
    extra = ["-DNAV_REAL_DOUBLE"] if real == "double" else []
    rc, out, err = _run(_build(tmp_path, f"prop_{real}", extra), 1_000_000, 1)
    assert rc == 0 and out["steps"] == 1_000_000 and out["violations"] == 0, (out, err)
    assert out["nonfinite"] > 0 and out["range"] > 0, "bad inputs were part of the run, refused"


def test_sanitizer_build_runs_clean(tmp_path):
    san = ["-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g"]
    rc, out, err = _run(_build(tmp_path, "prop_san", [*san, "-DNAV_REAL_DOUBLE"]), 100_000, 2)
    assert rc == 0 and out["violations"] == 0, (out, err)
    assert "runtime error" not in err and "AddressSanitizer" not in err
