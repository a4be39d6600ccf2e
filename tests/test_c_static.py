"""Static analysis of runtime_c: cppcheck clean (warnings, style, performance, portability)."""

import shutil
import subprocess
from pathlib import Path

import pytest

C = Path(__file__).resolve().parent.parent / "runtime_c"


@pytest.mark.skipif(
    shutil.which("cppcheck") is None,
    reason="cppcheck is not installed (apt-get install cppcheck; .ci/run installs it)",
)
def test_cppcheck_is_clean():
    header = C / "fixtures" / "nav_policy_data.h"
    p = subprocess.run(
        [
            "cppcheck",
            "--enable=warning,style,performance,portability",
            "--std=c99",
            "--error-exitcode=1",
            "-q",
            f"-I{C / 'include'}",
            f'-DNAV_POLICY_DATA="{header}"',
            str(C / "src"),
            str(C / "include"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p.returncode == 0, p.stderr
