"""docs/your-robot.md, run: every shell block of the page, in order, from the repository's root,
with the user's folder mine/ a temporary folder and the heavy steps at test sizes (SIZES). Then
what each step promised: the robot file calibrated and read by every command, a policy learned
on the map's family for that robot, the check's table, an image with the robot's parameters.
`make guide-test` runs it (the CI runs that target)."""

import json
import os
import re
import shlex
import subprocess
from pathlib import Path

import pytest

from blurnav.trainer.config import load_config

pytestmark = pytest.mark.guide

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "your-robot.md"


def commands(text: str) -> list[str]:
    """The page's shell blocks as commands: continuation lines joined, comments dropped; a
    heredoc stays one command with its body."""
    out = []
    for block in re.findall(r"```sh\n(.*?)```", text, flags=re.S):
        lines, i = block.splitlines(), 0
        while i < len(lines):
            line = lines[i].rstrip()
            i += 1
            if not line or line.lstrip().startswith("#"):
                continue
            while line.endswith("\\"):
                line = line[:-1] + " " + lines[i].strip()
                i += 1
            if m := re.search(r"<<'(\w+)'$", line):
                body = []
                while lines[i] != m.group(1):
                    body.append(lines[i])
                    i += 1
                i += 1
                line = "\n".join([line, *body, m.group(1)])
            out.append(line)
    return out


def test_the_page_has_each_step():
    cmds = commands(PAGE.read_text())
    for step in ("blurnav world", "blurnav calibrate", "make train compress", "blurnav check",
                 "make flash"):  # fmt: skip
        assert any(c.startswith(step) for c in cmds), step


def test_every_command_of_the_page_runs(tmp_path):
    mine = tmp_path / "mine"
    out = tmp_path / "out"
    out.mkdir()
    # the heavy steps at test sizes; the main job's outputs in the temporary folder, not the
    # checkout's results/ and runtime_c/generated/
    main_job = {
        "EPISODES": "12",
        "RUNS": "1",
        "POLICY_OUT": f"{out}/policy.json",
        "CLUSTERS_OUT": f"{out}/policy.clusters.json",
        "NAV_POLICY_HEADER": f"{out}/nav_policy_data.h",
        "CLUSTERS_PLOT": f"{out}/clusters.png",
        "COMPRESS_ARGS": "--episodes 6 --validation-episodes 6 --tune-episodes 0",
    }
    sizes = {
        "make train compress": " ".join(f"{k}={shlex.quote(v)}" for k, v in main_job.items()),
        "blurnav camlog": "--frames 120",
        "make flash": f"POLICY={out}/nav_policy_data.h",
    }
    env = {**os.environ, "PATH": f"{ROOT / '.venv' / 'bin'}:{os.environ['PATH']}"}
    flashed = None
    for cmd in commands(PAGE.read_text()):
        cmd = cmd.replace("mine/", f"{mine}/").replace("mkdir -p mine", f"mkdir -p {mine}")
        cmd = cmd.replace("results/policy.clusters.json", main_job["CLUSTERS_OUT"])
        cmd = cmd.replace("--episodes 100", "--episodes 4")
        for prefix, extra in sizes.items():
            if cmd.startswith(prefix):
                cmd = f"{cmd} {extra}"
        p = subprocess.run(
            ["bash", "-c", cmd], cwd=ROOT, env=env, capture_output=True, text=True, timeout=900
        )
        if cmd.startswith("make flash"):
            flashed = p  # no probe here: it builds, then says nothing was flashed
            continue
        assert p.returncode == 0, f"{cmd}\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}"

    robot = load_config(robot=mine / "robot.toml")
    assert robot.robot.wheel_base == 0.36
    cal = json.loads((mine / "calibration.json").read_text())
    lo, hi = cal["blur"]["s2"]["ci95"]
    assert lo <= robot.blur.s2 <= hi and set(robot.ranges) >= {"blur_speed_scale", "range_std"}
    policy = json.loads(Path(main_job["POLICY_OUT"]).read_text())
    assert [f["name"] for f in policy["families"]] == ["my_floor"]
    assert policy["config"]["robot"]["wheel_base"] == 0.36 and "ranges" in policy["config"]
    assert Path(main_job["NAV_POLICY_HEADER"]).is_file()
    assert "verdict: " in (mine / "check" / "check.md").read_text()  # it says which to ship
    assert flashed.returncode in (1, 2), flashed.stdout + flashed.stderr
    said = flashed.stdout + flashed.stderr
    assert f"with the robot {mine}/robot.toml" in said, said
    assert "nothing flashed" in said or "is an ST-LINK probe connected?" in said, said
    params = (ROOT / "build" / "firmware" / "stm32f405" / "nav_params.h").read_text()
    assert ".wheel_base = 0.36f," in params
