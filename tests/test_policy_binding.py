"""Policies are data bound at run time: one host process evaluates two different cluster
policies on the C runtime (in process and as the CAN controller node) and starts no compiler,
indeed no process at all (strace -f -e trace=execve)."""

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from blurnav.runtime_py.policies.artifact import write_artifact

ROOT = Path(__file__).resolve().parent.parent
FIXTURE = ROOT / "tests" / "data" / "clusters_fixture.json"

SCRIPT = """
import json, sys
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.config import load_config
from blurnav.trainer.hil import run_hil_episode
from blurnav.trainer.loop import run_episode

cfg, sc = load_config(), load_scenario("hallway")
out = []
for path in sys.argv[1:]:
    p = ClusterPolicy.load(path)
    r = run_episode(cfg, sc, p, 1, runtime="c")
    h = run_hil_episode(cfg, sc, p, 1, double=False)
    out.append([r.outcome, r.time_s, h.outcome, h.time_s])
print(json.dumps(out))
"""


@pytest.mark.skipif(shutil.which("strace") is None, reason="strace is not installed")
def test_two_cluster_policies_in_one_process_without_a_compiler(tmp_path):
    doc = json.loads(FIXTURE.read_text())
    slow = {k: v for k, v in doc.items() if k != "sha256"}
    slow["velocities"] = [0.3] * len(doc["velocities"])  # another policy: 0.3 m/s everywhere
    other = tmp_path / "slow.clusters.json"
    write_artifact(slow, other)
    trace = tmp_path / "execve.txt"
    cmd = ["strace", "-f", "-qq", "-e", "trace=execve", "-o", str(trace)]
    cmd += [sys.executable, "-c", SCRIPT, str(FIXTURE), str(other)]
    p = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert p.returncode == 0, p.stderr[-2000:]
    (a_eval, a_time, a_hil, a_hil_time), (b_eval, b_time, b_hil, b_hil_time) = json.loads(
        p.stdout.splitlines()[-1]
    )
    assert a_eval == a_hil == b_eval == b_hil == "goal"
    assert b_time > a_time + 1.0 and b_hil_time > a_hil_time + 1.0  # each ran its own policy
    calls = re.findall(r'execve\("([^"]+)"', trace.read_text())
    assert calls == [sys.executable], calls  # the interpreter itself, nothing after it
