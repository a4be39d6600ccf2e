"""`make train` writes the kept policy byte for byte: its own command (read from the Makefile),
run as from the user's shell (the kernel variables as the shell had them, the pins then the
command's own), learns results/policy.json's bytes again. On an x86-64 CPU without AVX2 and FMA
the kernels are not pinned and the last bits may differ (trainer/kernels.py): skipped there."""

import hashlib
import json
import os
import shlex
import subprocess
from pathlib import Path

import pytest

from blurnav.trainer.kernels import KERNEL_VARIABLES, _has_avx2_fma

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(
    os.uname().machine != "x86_64" or not _has_avx2_fma(),
    reason="the kept bytes hold on x86-64 CPUs with AVX2 and FMA (the pinned kernels)",
)


def _make_train(out: Path) -> list[str]:
    """The command `make train` runs, with its output at `out`."""
    dry = subprocess.run(
        ["make", "-s", "-n", "train", f"POLICY_OUT={out}"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.replace("\\\n", " ")
    (line,) = [ln for ln in dry.splitlines() if "blurnav train" in ln]
    return shlex.split(line)


def _user_env() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in KERNEL_VARIABLES}
    env.update(json.loads(os.environ.get("BLURNAV_TEST_USER_KERNEL_ENV", "{}")))
    return env


@pytest.mark.slow
def test_make_train_writes_the_kept_policy_byte_for_byte(tmp_path):
    out = tmp_path / "policy.json"
    cmd = _make_train(out) + ["--runs-dir", str(tmp_path / "runs")]
    subprocess.run(cmd, cwd=ROOT, env=_user_env(), check=True, capture_output=True)
    kept = ROOT / "results" / "policy.json"
    assert (
        hashlib.sha256(out.read_bytes()).hexdigest()
        == hashlib.sha256(kept.read_bytes()).hexdigest()
    ), "make train no longer writes the kept results/policy.json (make train compress)"
