"""Memory of long HIL runs: one episode per duration, each in a fresh interpreter, on the
virtual bus with the C controller and blurnav's drives, whose feedback is cut from the first
tick so that the robot stands and the episode runs to its timeout with every other frame still
flowing (SYNC, the camera's frames, the controller's commands, pose and status). For each: the
peak resident memory of the process and the longest receive queue any node's bus had after a
tick. A bus that a node never reads grows by every frame of the run; flat memory says none does.

    python -m tools.hil_memory 300 3000 30000 [--out results/hil_memory.txt]
"""

import argparse
import dataclasses
import json
import resource
import subprocess
import sys
import time
from pathlib import Path

from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.trainer.argtypes import positive_int

ROOT = Path(__file__).resolve().parent.parent


def _one(duration_s: float) -> dict:
    """The run of `duration_s` simulated seconds (in this process)."""
    from blurnav.runtime_py.policies.clusters import ClusterPolicy
    from blurnav.sim.scenario import load_scenario
    from blurnav.trainer.config import load_config
    from blurnav.trainer.hil import run_hil_episode
    from tools.firmware import FIXTURE_JSON

    cfg = load_config()
    scenario = dataclasses.replace(load_scenario("hallway"), timeout_s=duration_s)
    longest: dict[str, int] = {}

    def watch(k, nodes):
        if k == 0:
            nodes["motor_l"].bus.silent = nodes["motor_r"].bus.silent = True
        for name, node in nodes.items():
            bus = getattr(node, "bus", None)
            q = getattr(getattr(bus, "bus", bus), "queue", None)
            if q is not None:
                longest[name] = max(longest.get(name, 0), q.qsize())

    t0 = time.perf_counter()
    r = run_hil_episode(
        cfg,
        scenario,
        ClusterPolicy.load(FIXTURE_JSON),
        1,
        on_tick=watch,
        faults={"motor_l": {}, "motor_r": {}},
    )
    return {
        "duration_s": duration_s,
        "ticks": r.ticks,
        "outcome": r.outcome,
        "frames": r.link.frames,
        "longest_queue": max(longest.values()),
        "peak_rss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m tools.hil_memory", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument(
        "durations", nargs="+", type=positive_int, help="simulated seconds, one run each"
    )
    ap.add_argument("--out", default=None, help="also write the table here")
    ap.add_argument("--one", action="store_true", help=argparse.SUPPRESS)  # a child's run
    args = ap.parse_args(argv)
    if args.one:
        print(json.dumps(_one(float(args.durations[0]))))
        return 0
    rows = []
    for d in args.durations:
        p = subprocess.run(
            [sys.executable, "-m", "tools.hil_memory", "--one", str(d)],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        )
        rows.append(json.loads(p.stdout.strip().splitlines()[-1]))
        print(rows[-1], flush=True)
    base = rows[0]["peak_rss_kib"]
    lines = [
        "HIL memory over long runs (python -m tools.hil_memory "
        + " ".join(map(str, args.durations))
        + "): one episode each, virtual bus, wheel feedback cut, run to the timeout",
        "",
        "| simulated | ticks | frames | longest bus queue | peak RSS | vs the first | wall |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['duration_s']:.0f} s | {r['ticks']} | {r['frames']} | {r['longest_queue']} "
            f"| {r['peak_rss_kib'] / 1024:.1f} MiB | {r['peak_rss_kib'] / base:.3f} × "
            f"| {r['wall_s']:.0f} s |"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        write_text_atomic(args.out, text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
