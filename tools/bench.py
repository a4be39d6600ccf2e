"""`make bench`: throughput of the simulation loop, measured side by side in one run.

Prints simulated control ticks per second for the whole loop on the filterpy runtime, and the
split between the world (pymunk, sensors) and the onboard runtime (UKF predict + update,
features, policy, controller); the world's C tick against its Python reference on the same
episodes; the runtime step of each implementation; the learner's own cost per decision; training,
HIL and start-up times.
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from blurnav.runtime_py.policies import parse_policy
from blurnav.sim.reference import ReferenceWorld
from blurnav.sim.scenario import load_scenario
from blurnav.sim.world import World
from blurnav.trainer.argtypes import positive_int, seed_int
from blurnav.trainer.config import load_config
from blurnav.trainer.loop import make_navigator

__all__ = ["bench_learner", "bench_loop", "bench_step", "bench_world", "main"]

ROOT = Path(__file__).resolve().parent.parent


def _step_inputs(k: int):
    """Odometry and 5 landmarks ahead of a robot driving along x (the same as bench_ukf.c)."""
    x = 1.0 + 0.01005 * k
    lms = np.array([[x + 0.25 + 0.05 * j, 0.04 * (j - 2)] for j in range(5)])
    d = lms - [x, 0.0]
    rows = np.column_stack([lms, np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0])])
    return rows


def bench_step(
    cfg, steps: int = 2000, rounds: int = 7, c_steps: int = 200_000
) -> dict[str, list[float]]:
    """Nanoseconds per runtime step (predict + update with 5 landmarks + entropy + policy lookup):
    filterpy and the C core through cffi (double and float builds) over `steps` steps, and C
    alone (runtime_c/bench/bench_ukf.c) over `c_steps`.

    Each of the `rounds` times every implementation once, one after another, so a burst of load
    on a shared machine lands in one round of all of them rather than in all rounds of one; the
    caller reports each one's fastest round (other load only ever slows a round down, as
    `timeit` argues) beside the median. Returns {name: [ns per step, one per round]}.
    """
    import shutil
    import subprocess

    from blurnav.runtime_py.c_core import CPolicyData, c_module, ukf_params
    from blurnav.runtime_py.cbuild import can_codec
    from blurnav.runtime_py.features import pose_entropy
    from blurnav.runtime_py.policies.clusters import ClusterPolicy
    from blurnav.runtime_py.ukf import PoseUKF
    from tools.firmware import FIXTURE_H as fixture_h
    from tools.firmware import FIXTURE_JSON

    pol = ClusterPolicy.load(FIXTURE_JSON)
    x0, P0 = [1.0, 0.0, 0.0], np.diag([0.05**2, 0.05**2, 0.035**2])
    inputs = [_step_inputs(k) for k in range(steps)]

    def filterpy_run() -> float:
        f = PoseUKF(cfg.filter, cfg.robot.wheel_base, x0, P0)
        t0 = time.perf_counter()
        for rows in inputs:
            f.predict(0.01, 0.0101)
            f.update(rows)
            h = pose_entropy(f.P)
            pol.nearest(5.0, 0.0, h)
        return 1e9 * (time.perf_counter() - t0) / steps

    def cffi_run(mod, double: bool):
        ffi, lib = mod.ffi, mod.lib
        data = CPolicyData(mod, pol)
        params = ukf_params(mod, cfg.filter, cfg.robot.wheel_base)
        obs = [ffi.new("nav_obs_t[]", [tuple(r) for r in rows]) for rows in inputs]
        hv = ffi.new("double *" if double else "float *")
        v = ffi.new("float *")

        def run() -> float:
            u = ffi.new("nav_ukf_t *")
            lib.nav_ukf_init(u, params, x0, list(P0.ravel()))
            p = ffi.new("nav_policy_t *")
            lib.nav_policy_init(p, data.data)
            t0 = time.perf_counter()
            for o in obs:
                lib.nav_ukf_predict(u, 0.01, 0.0101)
                lib.nav_ukf_update(u, o, 5)
                lib.nav_ukf_entropy(u, hv)
                lib.nav_policy_lookup(p, 5.0, 0.0, hv[0], 1, v)
            return 1e9 * (time.perf_counter() - t0) / steps

        return run

    def exe_run(exe: Path):
        def run() -> float:
            out = subprocess.run(
                [str(exe), str(c_steps)], capture_output=True, text=True, check=True
            )
            return float(out.stdout.split()[0])

        return run

    runs = {"filterpy": filterpy_run}
    for double in (True, False):  # the pip-built runtime, the fixture policy bound at run time
        runs[f"C via cffi ({'double' if double else 'float'})"] = cffi_run(c_module(double), double)
    with tempfile.TemporaryDirectory() as d:
        if shutil.which("gcc") is not None:
            codec = can_codec()
            for double in (True, False):
                exe = Path(d) / f"bench_{double}"
                cmd = ["gcc", "-std=c99", "-O2", f"-I{ROOT / 'runtime_c' / 'include'}"]
                cmd += [f"-I{codec}", *(["-DNAV_REAL_DOUBLE"] if double else [])]
                cmd += [
                    f'-DNAV_POLICY_DATA="{fixture_h}"',
                    str(ROOT / "runtime_c/bench/bench_ukf.c"),
                ]
                cmd += [str(s) for s in sorted((ROOT / "runtime_c" / "src").glob("*.c"))]
                cmd += [str(codec / "nav_can.c"), "-lm", "-o", str(exe)]
                subprocess.run(cmd, check=True)
                runs[f"C alone ({'double' if double else 'float'})"] = exe_run(exe)
        out = {name: [] for name in runs}
        for _ in range(rounds):
            for name, run in runs.items():
                out[name].append(run())
    return out


def _timed_episodes(world_cls, cfg, scenario, policy, runtime: str, seeds) -> dict:
    """Whole episodes of `policy`, the world's part of each tick (sense, step, ended) and the
    runtime's (navigator step) timed apart; also how each episode ended."""
    t_world = t_nav = 0.0
    ticks, ends = 0, []
    max_ticks = int(scenario.timeout_s / cfg.world.dt)
    for s in seeds:
        world = world_cls(cfg.world, cfg.blur, cfg.robot, scenario, s)
        nav = make_navigator(cfg, scenario, policy, runtime)
        k, end = 0, None
        while end is None and k < max_ticks:
            t0 = time.perf_counter()
            r = world.sense()
            t1 = time.perf_counter()
            out = nav.step(r.odometry[0], r.odometry[1], r.observation.rows)
            t2 = time.perf_counter()
            world.step(out.command.v_left, out.command.v_right)
            end = world.ended()
            t3 = time.perf_counter()
            t_world += (t1 - t0) + (t3 - t2)
            t_nav += t2 - t1
            k += 1
        ticks += k
        ends.append((k, world.t, world.stops, world.distance_travelled))
    return {"t_world": t_world, "t_nav": t_nav, "ticks": ticks, "ends": ends}


def bench_loop(cfg, scenario, spec: str, episodes: int, seed: int) -> dict:
    """Run whole episodes on the filterpy runtime, timing the world and the runtime parts of
    each tick separately."""
    policy = parse_policy(spec, cfg.policy)
    r = _timed_episodes(World, cfg, scenario, policy, "py", range(seed, seed + episodes))
    ticks, total = r["ticks"], r["t_world"] + r["t_nav"]
    return {
        "policy": spec,
        "episodes": episodes,
        "ticks": ticks,
        "ticks_per_s": ticks / total,
        "runtime_us_per_tick": 1e6 * r["t_nav"] / ticks,
        "world_us_per_tick": 1e6 * r["t_world"] / ticks,
    }


def bench_world(cfg, scenario, episodes: int, seed: int, rounds: int = 3) -> dict:
    """World microseconds per control tick of the C tick (sim.world.World) and of the Python
    reference (sim.reference.ReferenceWorld): the same hallway episodes of dual:-10 on the C
    runtime. Each round runs both, one after the other; the fastest round of each counts. Also
    whether every episode ended alike (ticks, simulated time, stops, path length)."""
    policy = parse_policy("dual:-10", cfg.policy)
    seeds = range(seed, seed + episodes)
    best = {"reference": float("inf"), "c": float("inf")}
    ends = {}
    for _ in range(rounds):
        for name, cls in (("reference", ReferenceWorld), ("c", World)):
            r = _timed_episodes(cls, cfg, scenario, policy, "c", seeds)
            best[name] = min(best[name], 1e6 * r["t_world"] / r["ticks"])
            ends[name] = r["ends"]
    return {
        "reference_us": best["reference"],
        "c_us": best["c"],
        "ratio": best["reference"] / best["c"],
        "same": ends["reference"] == ends["c"],
        "ticks": sum(e[0] for e in ends["c"]),
    }


def bench_learner(cfg, scenario, episodes: int, seed: int) -> dict:
    """The learner's own cost in a real training run (C runtime): wall time of the RBF features,
    the epsilon-greedy choice and the Sarsa(lambda) update per decision, against the whole
    decision (its control ticks of world and runtime included)."""
    from blurnav.trainer.sarsa import SarsaLambda
    from blurnav.trainer.train import train

    spent = {"features": 0.0, "act": 0.0, "update": 0.0}
    calls = {"update": 0}
    originals = {name: getattr(SarsaLambda, name) for name in spent}

    def timed(name):
        f = originals[name]

        def wrapper(*a, **kw):
            t0 = time.perf_counter()
            try:
                return f(*a, **kw)
            finally:
                spent[name] += time.perf_counter() - t0
                if name == "update":
                    calls["update"] += 1

        return wrapper

    try:
        for name in spent:
            setattr(SarsaLambda, name, timed(name))
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            train(cfg, scenario, episodes, seed, Path(d) / "p.json", runtime="c")
            wall = time.perf_counter() - t0
    finally:
        for name, f in originals.items():
            setattr(SarsaLambda, name, f)
    n = calls["update"]
    per = {name: 1e6 * t / n for name, t in spent.items()}
    return {"decisions": n, "wall_s": wall, "decision_us": 1e6 * wall / n, **per}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.bench")
    ap.add_argument("--config", default=None)
    ap.add_argument("--episodes", type=positive_int, default=20)
    ap.add_argument("--seed", type=seed_int, default=1)
    ap.add_argument("--train-episodes", type=positive_int, default=500, help="the paper's 500")
    ap.add_argument(
        "--rounds", type=positive_int, default=7, help="interleaved rounds of the step timing"
    )
    args = ap.parse_args(argv)
    cfg = load_config(args.config)
    scenario = load_scenario("hallway")
    print("blurnav bench — hallway, one process")
    print(
        f"{'policy':<14} {'ticks':>7} {'ticks/s':>9} {'runtime us/tick':>16} {'world us/tick':>14}"
    )
    for spec in ("constant:0.2", "dual:-10"):
        r = bench_loop(cfg, scenario, spec, args.episodes, args.seed)
        print(
            f"{r['policy']:<14} {r['ticks']:>7} {r['ticks_per_s']:>9.0f} "
            f"{r['runtime_us_per_tick']:>16.1f} {r['world_us_per_tick']:>14.1f}"
        )
    print("runtime = filterpy UKF predict + stacked update, features, policy, controller")
    print()
    w = bench_world(cfg, scenario, args.episodes, args.seed)
    print(
        f"world tick, C (sim/csrc) against its Python reference (sim/reference.py): "
        f"{args.episodes} hallway episodes of dual:-10 on the C runtime, {w['ticks']} ticks; "
        "sense + step + ended per tick, the fastest of 3 interleaved rounds:"
    )
    print(f"  Python reference  {w['reference_us']:8.1f} us/tick")
    print(f"  C tick            {w['c_us']:8.1f} us/tick   reference / C = {w['ratio']:.2f}x")
    print(f"  every episode alike (ticks, time, stops, path length): {w['same']}")
    print()
    steps = bench_step(cfg, rounds=args.rounds)
    best = {name: min(ns) for name, ns in steps.items()}
    base = best["filterpy"]
    print(
        "runtime step (UKF predict + update with 5 landmarks + entropy + policy lookup), "
        f"the fastest of {args.rounds} interleaved rounds (their median):"
    )
    for name, ns in steps.items():
        print(
            f"  {name:<22} {best[name] / 1000:9.2f} us/step ({float(np.median(ns)) / 1000:7.2f})"
            f"   filterpy / this = {base / best[name]:7.1f}"
        )
    print()
    from blurnav.trainer.train import train

    n = args.train_episodes
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        doc = train(cfg, scenario, n, args.seed, Path(d) / "p.json")
        wall = time.perf_counter() - t0
    decisions = sum(doc["curve"]["steps"])
    ticks = decisions * cfg.decision_ticks
    print(f"training (filterpy runtime): {n} episodes in {wall:.1f} s")
    print(
        f"  {n / wall:.2f} episodes/s, {decisions / wall:.0f} decisions/s, "
        f"about {ticks / wall:.0f} control ticks/s"
    )
    from blurnav.runtime_py.c_core import c_module

    c_module(True)  # build outside the timing
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        doc_c = train(cfg, scenario, n, args.seed, Path(d) / "p.json", runtime="c")
        wall_c = time.perf_counter() - t0
    same = doc_c["curve"] == doc["curve"]
    print(
        f"training (C core, --runtime c): {n} episodes in {wall_c:.1f} s: "
        f"{wall / wall_c:.2f}x the filterpy path; same learning curve: {same}"
    )
    lrn = bench_learner(cfg, scenario, 100, args.seed)
    print(
        f"learner per decision (100 training episodes, C runtime, {lrn['decisions']} decisions, "
        f"{lrn['decision_us']:.0f} us each in all):"
    )
    for name in ("features", "act", "update"):
        share = 100 * lrn[name] / lrn["decision_us"]
        print(f"  {name:<9} {lrn[name]:7.1f} us  ({share:4.1f} % of a decision)")
    print()
    bench_hil(cfg, scenario, args.seed)
    print()
    bench_startup()
    return 0


def bench_startup(runs: int = 5) -> None:
    """Wall time of a command's start in a fresh interpreter, the median of `runs`: `blurnav
    --help`, and the imports `blurnav eval --runtime c` makes before its first episode.

    Measured as every start after the first runs: with Python's bytecode cache written. The
    processes run without PYTHONDONTWRITEBYTECODE, and one start before the timed ones writes
    the cache; with that variable set and no cache, each start compiles blurnav's sources again
    (about 30 ms here)."""
    import os
    import statistics
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}

    exe = Path(sys.executable).with_name("blurnav")
    eval_imports = (
        "import time; t = time.perf_counter(); import blurnav.trainer.cli, "
        "blurnav.trainer.evaluate, blurnav.trainer.loop, blurnav.runtime_py.policies, "
        "blurnav.runtime_py.c_core; print(time.perf_counter() - t)"
    )
    subprocess.run([str(exe), "--help"], capture_output=True, check=True, env=env)  # the cache
    subprocess.run([sys.executable, "-c", eval_imports], capture_output=True, check=True, env=env)
    walls = []
    for _ in range(runs):
        t0 = time.perf_counter()
        subprocess.run([str(exe), "--help"], capture_output=True, check=True, env=env)
        walls.append(time.perf_counter() - t0)
    imports = [
        float(subprocess.run([sys.executable, "-c", eval_imports], capture_output=True,
                             text=True, check=True, env=env).stdout)
        for _ in range(runs)
    ]  # fmt: skip
    print(f"start-up, median of {runs} fresh processes (bytecode cache written):")
    print(f"  blurnav --help: {statistics.median(walls):.3f} s (the whole process)")
    print(f"  blurnav eval --runtime c, its imports before the first episode: "
          f"{statistics.median(imports):.3f} s")  # fmt: skip


def bench_hil(cfg, scenario, seed: int, episodes: int = 5) -> None:
    """HIL control ticks per second on the virtual bus, and the bus load per tick."""
    from blurnav.runtime_py.policies.clusters import ClusterPolicy
    from blurnav.trainer.hil import run_hil_episode
    from tools.firmware import FIXTURE_JSON

    policy = ClusterPolicy.load(FIXTURE_JSON)
    run_hil_episode(cfg, scenario, policy, seed)  # loads the module outside the timing
    rs = [run_hil_episode(cfg, scenario, policy, seed + i) for i in range(episodes)]
    ticks = sum(r.ticks for r in rs)
    wall = sum(r.link.wall_s for r in rs)
    frames, bits = sum(r.link.frames for r in rs) / ticks, sum(r.link.bits for r in rs) / ticks
    stuffed = sum(r.link.bits_stuffed for r in rs) / ticks
    rate = 1.0 / cfg.world.dt
    load, load_st = 100 * bits * rate / cfg.can.bitrate, 100 * stuffed * rate / cfg.can.bitrate
    print(f"HIL on the virtual bus ({episodes} hallway episodes, {FIXTURE_JSON.name}):")
    print(f"  {ticks / wall:.0f} control ticks/s ({ticks} ticks in {wall:.1f} s)")
    print(
        f"  bus load: {frames:.2f} frames/tick, {bits:.0f} bits/tick ({stuffed:.0f} with worst-case"
        f" stuffing); at {rate:g} ticks/s on {cfg.can.bitrate / 1000:g} kbit/s: "
        f"{load:.2f} % ({load_st:.2f} %)"
    )
    from blurnav.trainer.config import load_drives

    drives = load_drives()
    rc = [run_hil_episode(cfg, scenario, policy, seed + i, drives=drives) for i in range(episodes)]
    ticks_c, wall_c = sum(r.ticks for r in rc), sum(r.link.wall_s for r in rc)
    bits_c = sum(r.link.bits for r in rc) / ticks_c
    print(
        f"  with CiA 402 drives (canopen stack): {ticks_c / wall_c:.0f} control ticks/s "
        f"({(ticks / wall) / (ticks_c / wall_c):.2f}x slower than blurnav's own drives), "
        f"{sum(r.link.frames for r in rc) / ticks_c:.2f} frames/tick, "
        f"bus load {100 * bits_c * rate / cfg.can.bitrate:.2f} %"
    )


if __name__ == "__main__":
    raise SystemExit(main())
