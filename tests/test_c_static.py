"""Static checks of runtime_c: cppcheck clean (warnings, style, performance, portability), and
every public function with its contract comment."""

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


def test_every_public_function_states_its_preconditions_changes_and_cost():
    """Each function declared in runtime_c/include has a contract comment (the /// lines above
    it) that names its preconditions, what it changes and its cost."""
    import re

    missing = []
    for header in sorted((C / "include").glob("*.h")):
        lines = header.read_text().split("\n")
        for i, line in enumerate(lines):
            m = re.match(r"^(?:nav_\w+|uint\w+|int|const char \*)\s*\*?(nav_\w+)\(", line)
            if not m:
                continue
            j, comment = i - 1, []
            while j >= 0 and lines[j].startswith("///"):
                comment.insert(0, lines[j].lower())
                j -= 1
            text = " ".join(comment)
            for what, words in (
                ("preconditions", ("pre:", "precondition")),
                ("changes", ("chang",)),
                ("cost", ("cost",)),
            ):
                if not any(w in text for w in words):
                    missing.append(f"{header.name}: {m.group(1)} ({what})")
    assert not missing, missing
