"""The `blurnav` command line."""

from blurnav.trainer.kernels import pin_kernels

pin_kernels()  # before anything loads numpy: one set of kernels on AVX2 CPUs (trainer/kernels.py)

import argparse
import errno
import json
import math
import os
import sys
from pathlib import Path

from blurnav.protocol.inputs import load_json
from blurnav.sim.scenario import load_scenario
from blurnav.trainer.argtypes import (
    nonnegative_int,
    positive_int,
    probability,
    seed_int,
    workers_int,
)
from blurnav.trainer.commands import calibrate, camlog, world
from blurnav.trainer.config import load_config, load_drives
from blurnav.trainer.errors import HilError

__all__ = ["main"]


def _floats(text: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated numbers, got {text!r}"
        ) from None
    if not values or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected one or more finite numbers, got {text!r}")
    return values


def _config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", default=None, help="config TOML (default configs/blurnav.toml)")
    p.add_argument(
        "--robot",
        default=None,
        help="robot file (a name in configs/robots/ or a path): body, wheels, limits, camera "
        "and odometry over the config's, before --set (default: the config's robot)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override one config value (repeatable), e.g. --set world.landmark_density=10",
    )


def _cfg(args):
    """The config of a command's --config, --robot and --set."""
    return load_config(args.config, args.set, args.robot)


def _common(p: argparse.ArgumentParser) -> None:
    _config_args(p)
    p.add_argument("--workers", type=workers_int, default=1, help="local processes (joblib)")
    p.add_argument(
        "--runtime",
        choices=["py", "c"],
        default="py",
        help="onboard runtime: filterpy (py) or the C core through cffi (c)",
    )


def _backend_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--backend",
        choices=["joblib", "dask"],
        default="joblib",
        help="where the jobs run: local processes (joblib) or dask.distributed "
        "(a LocalCluster of --workers processes unless --scheduler is given)",
    )
    p.add_argument("--scheduler", default=None, help="dask scheduler address, tcp://HOST:PORT")


def _version() -> str:
    """The installed distribution's version (its metadata, from pyproject.toml)."""
    import importlib.metadata

    try:
        return importlib.metadata.version("blurnav")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed)"


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="blurnav", description=__doc__)
    ap.add_argument("--version", action="version", version=f"blurnav {_version()}")
    sub = ap.add_subparsers(dest="cmd", required=True)

    ev = sub.add_parser("eval", help="evaluate a policy: time to goal, success, stops")
    ev.add_argument(
        "--policy", required=True, help="constant:V | dual:H | learned:PATH | clusters:PATH"
    )
    evw = ev.add_mutually_exclusive_group()
    evw.add_argument(
        "--scenario", default=None, help="scenario name or TOML path (default hallway)"
    )
    evw.add_argument(
        "--family",
        nargs="+",
        default=None,
        help="generated worlds instead: episode SEED+i in world SEED+i of family (SEED+i) mod N",
    )
    ev.add_argument("--episodes", type=positive_int, default=100, help="episodes to run")
    ev.add_argument("--seed", type=seed_int, default=1, help="episode i uses seed SEED+i")
    ev.add_argument("--json", action="store_true", help="print one JSON object")
    ev.add_argument("--plot", metavar="PNG", help="draw the first episode like Fig. 6")
    ev.add_argument(
        "--animate",
        metavar="GIF",
        help="the first episode as an animated GIF: the robot, its estimate and 2-sigma ellipse, "
        "the landmarks detected, v_target and h over time",
    )
    ev.add_argument(
        "--mcap",
        metavar="FILE",
        help="the first episode as MCAP for Foxglove: true and estimated pose, covariance, "
        "landmarks seen, d, phi, h, the target velocity (docs/results.md: Looking at an episode)",
    )
    _common(ev)

    hl = sub.add_parser("hil", help="hardware-in-the-loop: the C runtime as a CAN node")
    hl.add_argument("--policy", required=True, help="clusters:PATH")
    hl.add_argument("--scenario", default="hallway", help="scenario name or TOML path")
    hl.add_argument("--episodes", type=positive_int, default=100, help="episodes to run")
    hl.add_argument("--seed", type=seed_int, default=1, help="episode i uses seed SEED+i")
    hl.add_argument(
        "--interface", default="virtual", help="python-can interface (virtual, socketcan)"
    )
    hl.add_argument("--channel", default=None, help="bus channel (socketcan: vcan0)")
    hl.add_argument("--loss", type=probability, default=0.0, help="random frame loss on every node")
    hl.add_argument("--log", metavar="FILE", help="write the bus traffic (.asc or .blf)")
    hl.add_argument(
        "--mcap",
        metavar="FILE",
        help="the episode as MCAP for Foxglove: the world's and the C node's topics as eval "
        "--mcap writes them, and every bus frame decoded by the DBC (/can/<MESSAGE>)",
    )
    hl.add_argument(
        "--motor-profile",
        choices=("blurnav", "cia402"),
        default="blurnav",
        help="the wheel drives: blurnav's own frames, or CANopen CiA 402 drives",
    )
    hl.add_argument(
        "--drives",
        metavar="TOML",
        default=None,
        help="the CiA 402 drive file (default configs/drives/cia402.toml)",
    )
    hl.add_argument("--json", action="store_true", help="print one JSON object")
    _common(hl)

    ck = sub.add_parser(
        "check",
        help="is the shipped policy worth it on your worlds? its cluster policy on the C runtime "
        "against the constants and the dual-mode rule swept on them",
    )
    ck.add_argument(
        "--clusters",
        default="results/policy.clusters.json",
        help="the cluster policy to check (what the board runs)",
    )
    ck.add_argument(
        "--scenario", nargs="+", default=[], help="scenario names or TOML paths, a set each"
    )
    ck.add_argument(
        "--family", nargs="+", default=[], help="family names or TOML paths, a set of worlds each"
    )
    ck.add_argument("--episodes", type=positive_int, default=50, help="episodes per set")
    ck.add_argument(
        "--seed",
        type=seed_int,
        default=5001,
        help="episode i uses seed SEED+i (and world SEED+i of a family); the default lies "
        "apart from the seeds compression samples and validates on",
    )
    ck.add_argument(
        "--also",
        action="append",
        default=[],
        metavar="SPEC",
        help="another policy to run beside it on the same episodes (learned:PATH, ...); repeatable",
    )
    ck.add_argument(
        "--out", default=None, help="also write the tables (check.md) and numbers (check.json) here"
    )
    ck.add_argument("--json", action="store_true", help="print one JSON object")
    _common(ck)

    tr = sub.add_parser("train", help="learn a velocity policy with Sarsa(lambda)")
    where = tr.add_mutually_exclusive_group()
    where.add_argument(
        "--scenario", default="hallway", help="scenario name or TOML path to learn in"
    )
    where.add_argument(
        "--family",
        nargs="+",
        default=None,
        help="learn over families of generated worlds (configs/families/NAME.toml or paths): "
        "episode k in a world of family k mod their number, drawn from the episode's seed",
    )
    tr.add_argument(
        "--episodes", type=positive_int, default=None, help="default: learning.episodes"
    )
    tr.add_argument("--seed", type=seed_int, default=1, help="seed of the run (episode k: SEED, k)")
    tr.add_argument(
        "--runs",
        type=positive_int,
        default=1,
        help="learn this many runs (seeds SEED.., on --workers processes) and write their mean "
        "weights; each run is kept in --runs-dir, an interrupted one resumes on the next call",
    )
    tr.add_argument(
        "--runs-dir",
        default=None,
        help="where --runs keeps its runs (default build/runs/<OUT's name>)",
    )
    tr.add_argument("--out", required=True, help="policy artifact to write (JSON)")
    tr.add_argument("--resume", action="store_true", help="continue from OUT.ckpt")
    _common(tr)

    av = sub.add_parser(
        "average",
        help="one learned policy from runs that differ only in their seed: their mean weights",
    )
    av.add_argument("policies", nargs="+", help="learned policy files (JSON), two or more")
    av.add_argument("--out", required=True, help="policy artifact to write (JSON)")

    cp = sub.add_parser("compress", help="X-means compression of a learned policy + C header")
    cp.add_argument("--policy", required=True, help="learned policy artifact (JSON)")
    cw = cp.add_mutually_exclusive_group()
    cw.add_argument(
        "--scenario",
        default=None,
        help="sample and validate on this scenario (default: the worlds the policy learned over)",
    )
    cw.add_argument(
        "--family",
        nargs="+",
        default=None,
        help="sample and validate on these families' generated worlds (default: as --scenario)",
    )
    cp.add_argument("--episodes", type=positive_int, default=100, help="episodes sampled")
    cp.add_argument("--seed", type=seed_int, default=1, help="first episode's seed")
    cp.add_argument(
        "--max-clusters",
        type=positive_int,
        default=8,
        help="the most clusters compress may keep (default 8: 8 x 16 B + 24 B = 152 B of "
        "policy data); it keeps the smallest K whose time on the validation worlds is within "
        "--tolerance of the full policy's",
    )
    cp.add_argument(
        "--clusters",
        type=positive_int,
        default=None,
        help="keep K clusters (the best-BIC X-means model with at most K) instead of choosing "
        "by time; X-means alone would split these trajectory-shaped samples up to any cap",
    )
    cp.add_argument(
        "--tolerance",
        type=float,
        default=0.01,
        help="the time a cluster policy may cost over the full policy, as a fraction (0.01)",
    )
    cp.add_argument(
        "--validation-seed",
        type=seed_int,
        default=1001,
        help="validation worlds: seeds S..S+N-1 (default 1001: apart from the sampled worlds "
        "and from those the results report)",
    )
    cp.add_argument(
        "--validation-episodes",
        type=positive_int,
        default=100,
        help="episodes comparing the clusters with the learned policy",
    )
    cp.add_argument(
        "--v-weight",
        type=float,
        default=0.5,
        help="v's span in the clustered space, against 1 for d, phi and h (default 0.5; the "
        "paper's normalization is 1; docs/choices.md)",
    )
    cp.add_argument(
        "--h-weight",
        type=float,
        default=3.0,
        help="h's span in the clustered and lookup space, against 1 for d and phi (default 3, "
        "what make compress ships; 1 is the paper's normalization; docs/research/midpoint.md)",
    )
    cp.add_argument(
        "--refine",
        choices=("q_regret", "none"),
        default="q_regret",
        help="q_regret (default): move the X-means means and choose each cluster's velocity "
        "among the actions to lower the samples' Q-regret under the nearest-mean lookup; none: "
        "X-means' means and mean velocities, the paper's (docs/choices.md)",
    )
    cp.add_argument(
        "--tune-episodes",
        type=nonnegative_int,
        default=40,
        help="episodes per policy of the tuning on measured time (default 40, what make "
        "compress ships; 0: no tuning): a coordinate search over the kept clusters' velocities "
        "and means on the tuning worlds, kept if no slower on the validation worlds",
    )
    cp.add_argument(
        "--tune-seed",
        type=seed_int,
        default=2001,
        help="tuning worlds: seeds S..S+N-1 (default 2001: apart from the sampled, validation "
        "and reported worlds)",
    )
    cp.add_argument(
        "--tune-evaluations",
        type=positive_int,
        default=48,
        help="at most this many policies the tuning tries (default 48)",
    )
    cp.add_argument("--out", required=True, help="cluster policy to write (JSON)")
    cp.add_argument("--header", default=None, help="C header to write")
    cp.add_argument("--plot", default=None, help="Fig. 11/12-style plot (PNG)")
    _common(cp)
    cp.set_defaults(runtime="c")  # what make compress ships (equal to py: tests/test_c_runtime.py)

    hp = sub.add_parser(
        "header",
        help="write the C header of a cluster policy (--clusters, --out) and/or the parameter "
        "header nav_params.h of a config and drive file (--params)",
    )
    hp.add_argument("--clusters", default=None, help="cluster policy (JSON)")
    hp.add_argument("--out", default=None, help="C header of the cluster policy to write")
    hp.add_argument(
        "--params",
        default=None,
        help="nav_params.h to write: the config's runtime and node parameters, "
        "nav_node_params_default() (the policy header it includes is NAV_POLICY_DATA)",
    )
    hp.add_argument(
        "--drives",
        default=None,
        help="with --params: a drive file (configs/drives/*.toml) for the CiA 402 motor profile",
    )
    _config_args(hp)
    hp.add_argument(
        "--name",
        default="nav_policy",
        help="prefix of the C names (<name>_data is the descriptor nav_policy_init binds); "
        "headers of different names can be included in one program (default nav_policy)",
    )

    cm = sub.add_parser(
        "compare",
        help="ratio and significance of two `eval --json` outputs: paired tests (t and Wilcoxon) "
        "when both ran the same seeds, else Welch's t-test",
    )
    cm.add_argument("a", help="eval JSON of policy A")
    cm.add_argument("b", help="eval JSON of policy B (or a sweep.json: its best constant/dual)")
    cm.add_argument(
        "--pick",
        choices=["best_constant", "best_dual"],
        default=None,
        help="with a sweep.json as B: which of its baselines to compare with",
    )
    cm.add_argument(
        "--paired",
        action="store_true",
        help="require the paired tests (refuse runs over different seeds); without it they are "
        "used whenever the seeds agree",
    )

    rp = sub.add_parser("reproduce", help="the paper's experiments with K policies per cell")
    rp.add_argument("--policies", type=positive_int, default=50, help="K (the paper: 50)")
    rp.add_argument("--episodes", type=positive_int, default=None, help="learning episodes")
    rp.add_argument(
        "--eval-episodes", type=positive_int, default=100, help="evaluation episodes per policy"
    )
    rp.add_argument("--out", default="results/reproduce", help="folder of the tables")
    rp.add_argument(
        "--cache",
        default=None,
        help="folder of the learned policies and evaluations (default: build/cache/...)",
    )
    rp.add_argument("--config", default=None, help="config TOML (default configs/blurnav.toml)")
    rp.add_argument("--workers", type=workers_int, default=1, help="local processes (joblib)")
    rp.add_argument(
        "--runtime", choices=["py", "c"], default="py", help="onboard runtime of every job"
    )
    _backend_args(rp)

    sw = sub.add_parser("sweep", help="constant-velocity and dual-mode threshold sweeps")
    sw.add_argument("--scenario", default="hallway", help="scenario name or TOML path")
    sw.add_argument("--episodes", type=positive_int, default=100, help="episodes per baseline")
    sw.add_argument("--seed", type=seed_int, default=1, help="episode i uses seed SEED+i")
    sw.add_argument("--constants", type=_floats, default=None, help="e.g. 0.1,0.2,0.4,1.0")
    sw.add_argument("--thresholds", type=_floats, default=None, help="e.g. -12,-10,-8")
    sw.add_argument("--out", default="results/sweep", help="output folder")
    _common(sw)
    _backend_args(sw)
    world.add_subparser(sub)
    calibrate.add_subparser(sub)
    camlog.add_subparser(sub, _config_args)
    for command in sub.choices.values():  # the one --debug, on every command
        command.add_argument("--debug", action="store_true", help="show tracebacks")
    return ap


def _cmd_hil(args) -> int:
    from joblib import Parallel, delayed
    from tqdm import tqdm

    from blurnav.runtime_py.policies.clusters import ClusterPolicy
    from blurnav.trainer.evaluate import summarize
    from blurnav.trainer.hil import check_fits_protocol, run_hil_episode

    if not args.policy.startswith("clusters:"):
        raise ValueError(
            f"hil runs the C runtime with a cluster policy: clusters:PATH, got {args.policy!r}"
        )
    if args.interface != "virtual" and args.workers > 1:
        raise ValueError("one kernel CAN bus carries one run at a time: use --workers 1")
    if (args.log or args.mcap) and args.episodes != 1:
        raise ValueError("--log and --mcap record one run: use them with --episodes 1")
    if args.drives is not None and args.motor_profile != "cia402":
        raise ValueError("--drives describes CiA 402 drives: use it with --motor-profile cia402")
    cfg = _cfg(args)
    drives = load_drives(args.drives) if args.motor_profile == "cia402" else None
    scenario = load_scenario(args.scenario)
    check_fits_protocol(scenario)
    policy = ClusterPolicy.load(args.policy.split(":", 1)[1])
    faults = (
        {n: {"loss": args.loss} for n in ("sync", "motor_l", "motor_r", "camera", "mission", "nav")}
        if args.loss
        else None
    )
    seeds = [args.seed + i for i in range(args.episodes)]
    run = delayed(run_hil_episode)
    jobs = (
        run(
            cfg,
            scenario,
            policy,
            s,
            interface=args.interface,
            channel=args.channel,
            faults=faults,
            log_path=args.log,
            drives=drives,
            mcap_path=args.mcap,
        )
        for s in seeds
    )
    results = list(
        tqdm(
            Parallel(n_jobs=args.workers, return_as="generator")(jobs),
            total=len(seeds),
            desc="hil",
            disable=args.json,
        )
    )
    s = summarize(args.policy, scenario, args.seed, results)
    frames = sum(r.link.frames for r in results) / sum(r.ticks for r in results)
    doc = s.to_json() | {
        "runtime": "hil-c",
        "motor_profile": args.motor_profile,
        "interface": args.interface,
        "loss": args.loss,
        "frames_per_tick": round(frames, 3),
        "controller_faults": {
            k: sum(r.link.controller[k] for r in results) for k in results[0].link.controller
        },
    }
    doc["refused_by_node"] = {
        node: {k: sum(r.link.refused_by_node[node][k] for r in results) for k in counts}
        for node, counts in results[0].link.refused_by_node.items()
    }
    if drives is not None:
        master = [r.link.drives["master"] for r in results]
        doc["drive_master"] = {k: sum(m[k] for m in master) for k in master[0]}
    if args.json:
        print(json.dumps(doc))
    else:
        print(
            f"{s.policy} on {s.scenario} over CAN ({args.interface}, {args.motor_profile} "
            f"drives), {s.episodes} episodes "
            f"(seeds {s.seed}..):\n"
            f"  success rate     {s.success_rate:.1%}\n"
            f"  time to goal     {s.time_mean_s:.2f} {_pm(s.time_ci95_s)} s (95 % CI)\n"
            f"  frames / tick    {frames:.2f}\n"
            f"  controller       {doc['controller_faults']}"
        )
    return 0


def _pm(ci) -> str:
    """'± 0.18', or what stands in for it when one episode gives no interval (inf, or null in
    JSON)."""
    if ci is None or not math.isfinite(ci):
        return "± n/a (one episode)"
    return f"± {ci:.2f}"


def _cmd_eval(args) -> int:
    from blurnav.runtime_py.policies import parse_policy
    from blurnav.sim.generator import world_for
    from blurnav.trainer.evaluate import evaluate
    from blurnav.trainer.loop import run_episode
    from blurnav.trainer.worlds import resolve_worlds

    cfg = _cfg(args)
    scenario, _ = resolve_worlds(args.scenario, args.family)
    parse_policy(args.policy, cfg.policy)
    s = evaluate(
        cfg,
        scenario,
        args.policy,
        args.episodes,
        args.seed,
        args.workers,
        progress=not args.json,
        runtime=args.runtime,
    )
    if args.plot or args.mcap or args.animate:
        first = world_for(scenario, args.seed)
        res = run_episode(cfg, first, parse_policy(args.policy, cfg.policy), args.seed, True)
        if args.plot:
            from blurnav.trainer.plots import plot_episode

            plot_episode(res, first, args.plot, f"{args.policy} on {first.name}")
        if args.animate:
            from blurnav.trainer.plots import animate_episode

            body = (cfg.robot.length, cfg.robot.width)
            n = animate_episode(res, first, args.animate, body, f"{args.policy} on {first.name}")
            if not args.json:
                print(f"wrote {args.animate}: {n} frames of episode seed {args.seed}")
        if args.mcap:
            from blurnav.trainer.mcap_log import write_mcap

            n = write_mcap(res, args.mcap)
            if not args.json:
                print(f"wrote {args.mcap}: {n} messages of episode seed {args.seed}")
    if args.json:
        print(json.dumps(s.to_json()))
    else:
        print(
            f"{s.policy} on {s.scenario}, {s.episodes} episodes (seeds {s.seed}..):\n"
            f"  success rate     {s.success_rate:.1%}\n"
            f"  time to goal     {s.time_mean_s:.2f} {_pm(s.time_ci95_s)} s (95 % CI; "
            "failures count at their world's timeout)\n"
            f"  stops / episode  {s.stops_mean:.2f}\n"
            f"  timeouts         {s.timeouts}\n"
            f"  lost             {s.lost}"
            + (
                f"\n  outside learned {s.outside:.2%} of the decisions in a state beyond the "
                "ranges it learned from"
                if s.outside is not None
                else ""
            )
        )
    return 0


def _cmd_check(args) -> int:
    import time

    from blurnav.runtime_py.fileio import write_text_atomic
    from blurnav.runtime_py.policies import parse_policy
    from blurnav.runtime_py.policies.clusters import ClusterPolicy
    from blurnav.sim.generator import family_from_dict, load_family
    from blurnav.trainer.check import (
        against,
        as_json,
        check_sets,
        check_unseen,
        report_lines,
        verdict,
    )

    cfg = _cfg(args)
    policy = ClusterPolicy.load(args.clusters)
    doc = load_json(args.clusters, "cluster policy")
    learned = None
    for spec in args.also:
        parse_policy(spec, cfg.policy)  # refuse a bad spec before any episode
    learned_path = Path(args.clusters).with_name(
        Path(args.clusters).name.replace(".clusters.json", ".json")
    )
    if learned_path.is_file() and learned_path != Path(args.clusters):
        learned = load_json(learned_path, "learned policy")
    unseen = check_unseen(doc, learned, args.seed, args.episodes)
    learned_over = [family_from_dict(f, args.clusters) for f in doc.get("families", [])]
    sets, held_out = [], []
    for name in args.scenario:
        s = load_scenario(name)
        sets.append((s.name, s))
    for name in args.family:
        f = load_family(name)
        (sets if f in learned_over else held_out).append((f.name, (f,)))
    if not sets and not held_out:
        raise ValueError("check: name your worlds: --scenario FILE ... and/or --family FILE ...")
    label = f"clusters:{args.clusters}"
    policies = {label: policy, **{spec: spec for spec in args.also}}
    t0 = time.monotonic()
    progress = None if args.json else (lambda m: print(f"  running {m}", file=sys.stderr))
    groups = []
    for title, group in (
        ("worlds like those it learned over, and scenarios", sets),
        ("held-out families (generalization: none learned over)", held_out),
    ):
        if group:
            res = check_sets(
                cfg, policies, group, args.episodes, args.seed, args.workers, "c", progress
            )
            groups.append((title, res))
    wall = time.monotonic() - t0
    out = {
        "clusters": args.clusters,
        "unseen": unseen,
        "episodes": args.episodes,
        "seed": args.seed,
        "wall_s": round(wall, 1),
        "groups": [
            {
                "title": title,
                "verdicts": {p: verdict(res, p) for p in policies},
                "sets": as_json(res),
            }
            for title, res in groups
        ],
    }
    lines = [
        f"blurnav check --clusters {args.clusters}: {args.episodes} episodes per set, {unseen}",
        f"(wall time {wall / 60:.1f} min, {args.workers} worker(s))",
    ]
    for g, (_, res) in zip(out["groups"], groups, strict=True):
        lines += ["", f"## {g['title']}", ""]
        for p in policies:
            lines += report_lines(g["verdicts"][p], f"{p}" + (" (C runtime)" if p == label else ""))
            lines.append("")
        g["against"] = {spec: against(res, label, spec) for spec in args.also}
        for spec, rows in g["against"].items():
            lines.append(f"{label} against {spec}, paired over the same episodes:")
            lines += [f"  {r['set']:<16} ratio {r['ratio']:.3f}  p {r['p']:.2g}" for r in rows] + [
                ""
            ]
    if args.out:
        folder = Path(args.out)
        folder.mkdir(parents=True, exist_ok=True)
        write_text_atomic(folder / "check.json", json.dumps(out) + "\n")
        write_text_atomic(folder / "check.md", "\n".join(lines) + "\n")
    print(json.dumps(out) if args.json else "\n".join(lines))
    return 0


def _cmd_train(args) -> int:
    from blurnav.trainer.plots import plot_curve
    from blurnav.trainer.train import checkpoint_path, train

    ckpt = checkpoint_path(args.out)
    if ckpt.is_file() and not args.resume:
        # a fresh start would overwrite the interrupted run's progress
        raise ValueError(
            f"{ckpt}: an interrupted run's checkpoint; --resume continues it, "
            "deleting it starts over"
        )
    cfg = _cfg(args)
    if args.family is not None:
        from blurnav.sim.generator import load_family

        scenario = tuple(load_family(f) for f in args.family)
    else:
        scenario = load_scenario(args.scenario)
    episodes = args.episodes if args.episodes is not None else cfg.learning.episodes
    if args.runs > 1:
        from blurnav.trainer.train import train_runs

        runs_dir = Path(args.runs_dir or Path("build") / "runs" / Path(args.out).stem)
        try:
            doc = train_runs(
                cfg,
                scenario,
                episodes,
                args.seed,
                args.runs,
                args.out,
                runs_dir,
                args.workers,
                args.runtime,
            )
        except KeyboardInterrupt:
            print(f"blurnav: interrupted; the same command resumes the runs in {runs_dir}")
            return 130
        print(
            f"wrote {args.out} (sha256 {doc['sha256'][:12]}): the mean of {args.runs} runs, "
            f"seeds {doc['seeds']}, each of {episodes} episodes (kept in {runs_dir})"
        )
        return 0
    try:
        doc = train(
            cfg,
            scenario,
            episodes,
            args.seed,
            args.out,
            args.resume,
            progress=True,
            runtime=args.runtime,
        )
    except KeyboardInterrupt:
        print(f"blurnav: interrupted; resume with --resume (checkpoint {ckpt})")
        return 130
    png = Path(args.out).with_suffix(".curve.png")
    plot_curve(doc["curve"], png, f"{doc['scenario']}, seed {args.seed}")
    c = doc["curve"]
    last = c["time_s"][-50:]
    print(
        f"wrote {args.out} (sha256 {doc['sha256'][:12]}), learning curve {png}\n"
        f"  {episodes} episodes, {sum(c['steps'])} decisions; mean time of the last "
        f"{len(last)} episodes {sum(last) / len(last):.2f} s (with exploration)"
    )
    return 0


def _cmd_average(args) -> int:
    from blurnav.trainer.train import average_policies

    doc = average_policies(args.policies, args.out)
    print(f"wrote {args.out} (sha256 {doc['sha256'][:12]}): the mean of seeds {doc['seeds']}")
    return 0


def _cmd_compress(args) -> int:
    from blurnav.runtime_py.policies.learned import LearnedPolicy
    from blurnav.trainer.compress import compress, table_sizes
    from blurnav.trainer.worlds import resolve_worlds

    cfg = _cfg(args)
    scenario, which = resolve_worlds(args.scenario, args.family, args.policy)
    print(f"compress: sampling and validating on {which}")
    command = (
        f"blurnav compress --policy {args.policy} --episodes {args.episodes} --seed {args.seed}"
        f" --v-weight {args.v_weight:g} --h-weight {args.h_weight:g} --refine {args.refine}"
        + (
            f" --clusters {args.clusters}"
            if args.clusters
            else f" --max-clusters {args.max_clusters}"
        )
        + f" --tolerance {args.tolerance:g} --validation-seed {args.validation_seed}"
        f" --validation-episodes {args.validation_episodes} --tune-episodes {args.tune_episodes}"
        f" --tune-seed {args.tune_seed} --tune-evaluations {args.tune_evaluations}"
        f" --runtime {args.runtime} --out {args.out}"
        + (f" --header {args.header}" if args.header else "")
    )
    doc, samples = compress(
        cfg,
        scenario,
        args.policy,
        args.out,
        args.header,
        command,
        args.episodes,
        args.seed,
        max_clusters=args.max_clusters,
        v_weight=args.v_weight,
        h_weight=args.h_weight,
        refine_with=args.refine,
        clusters=args.clusters,
        tolerance=args.tolerance,
        validation_seed=args.validation_seed,
        validation_episodes=args.validation_episodes,
        tune_episodes=args.tune_episodes,
        tune_seed=args.tune_seed,
        tune_evaluations=args.tune_evaluations,
        workers=args.workers,
        runtime=args.runtime,
    )
    sel = doc["selection"]
    v0, v1 = sel["validation_seed"], sel["validation_seed"] + sel["validation_episodes"] - 1
    print(
        f"  validation worlds {v0}..{v1}: full learned policy {sel['full_time_s']:.3f} s, "
        f"success {100 * sel['full_success']:.0f} %"
    )
    print(f"  refined: {doc['refine']}; regret = mean Q-regret per sample of the lookup")
    print("     K  episodes  time [s]  success  ratio   paired p  Wilcoxon p  regret")
    for c in sel["candidates"]:
        mark = "  <- kept" if c["clusters"] == sel["chosen"] else ""
        stopped = (
            "  (stopped: fails more than the full policy)" if c["episodes"] < v1 - v0 + 1 else ""
        )
        print(
            f"  {c['clusters']:4d}  {c['episodes']:8d}  {c['time_s']:8.3f}  "
            f"{100 * c['success']:6.0f} %  {c['ratio']:.3f}  {c['p_paired']:9.2g}  "
            f"{c['p_wilcoxon']:10.2g}  {c['regret']:6.3f}{mark}{stopped}"
        )
    print(f"  kept K = {sel['chosen']}: {sel['reason']}")
    if "tuning" in doc:
        t = doc["tuning"]
        s0, s1 = t["seed"], t["seed"] + t["episodes"] - 1
        print(
            f"  tuned on worlds {s0}..{s1}: {t['evaluations']} policies tried, geometric mean "
            f"{t['start_gmean_s']:.3f} -> {t['tuned_gmean_s']:.3f} s with {len(t['changes'])} "
            f"changes; validation {t['validation_untuned_s']:.3f} -> "
            f"{t['validation_tuned_s']:.3f} s: "
            + ("kept" if t["kept"] else "not kept (slower or less successful there)")
        )
    k = len(doc["velocities"])
    vel = ", ".join(f"{v:.3f}" for v in doc["velocities"])
    print(f"wrote {args.out}" + (f" and {args.header}" if args.header else ""))
    print(f"  {doc['samples']} samples from {args.episodes} greedy episodes -> {k} clusters")
    print(f"  cluster velocities [m/s]: {vel}; samples per cluster: {doc['counts']}")
    sizes = table_sizes(LearnedPolicy.load(args.policy), k)
    print(
        f"  sizes: full RBF weight table {sizes['rbf_weights']} B (float32), the paper's "
        f"hand-reduced 120-entry table {sizes['hand_reduced_120']} B, cluster data "
        f"{sizes['cluster_data']} B"
    )
    if args.plot:
        from blurnav.trainer.plots import plot_clusters

        plot_clusters(*samples, doc, args.plot)
        print(f"  plot {args.plot}")
    return 0


def _cmd_header(args) -> int:

    from blurnav.runtime_py.policies.clusters import ClusterPolicy
    from blurnav.trainer.cgen import params_header, write_header

    if (args.clusters is None) != (args.out is None):
        raise ValueError("--clusters and --out go together (the policy header and its input)")
    if args.clusters is None and args.params is None:
        raise ValueError("nothing to write: give --clusters and --out, or --params, or both")
    if args.drives is not None and args.params is None:
        raise ValueError("--drives is for the parameter header: give --params too")
    if args.params is not None:
        cfg = _cfg(args)
        drives = load_drives(args.drives) if args.drives is not None else None
        cmd = f"blurnav header --params {args.params}"
        cmd += f" --config {args.config}" if args.config else ""
        cmd += f" --robot {args.robot}" if args.robot else ""
        cmd += f" --drives {args.drives}" if args.drives else ""
        cmd += "".join(f" --set {x}" for x in args.set)
        write_header(params_header(cfg, drives, cmd), args.params)
        print(f"wrote {args.params}")
    if args.clusters is None:
        return 0
    from blurnav.trainer.cgen import policy_header

    if os.path.realpath(args.out) == os.path.realpath(args.clusters):
        raise ValueError(f"{args.out} is the cluster policy itself; name another header")
    ClusterPolicy.load(args.clusters)  # verifies format, version and hash
    doc = load_json(args.clusters, "cluster policy")
    cmd = f"blurnav header --clusters {args.clusters} --out {args.out}"
    guard = "NAV_POLICY_DATA_H"
    if args.name != "nav_policy":
        cmd += f" --name {args.name}"
        guard = args.name.upper() + "_DATA_H"
    write_header(policy_header(doc, cmd, guard=guard, prefix=args.name), args.out)
    print(f"wrote {args.out}")
    return 0


def _cmd_compare(args) -> int:

    from blurnav.trainer.stats import paired, welch

    def read(path, pick=None):
        doc = load_json(path, "evaluation result")
        if pick is not None:
            if pick not in doc:
                raise ValueError(f"{path}: no {pick!r} (is it a sweep.json?)")
            doc = doc[pick]
        if not isinstance(doc, dict) or "times_s" not in doc:
            raise ValueError(f"{path}: no per-episode times (use `blurnav eval --json`)")
        for key in ("policy", "scenario", "episodes", "seed", "time_mean_s", "time_ci95_s"):
            if key not in doc:
                raise ValueError(f"{path}: no {key!r} (not the JSON of `blurnav eval --json`)")
        times = doc["times_s"]
        if not isinstance(times, list) or not all(
            isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t)
            for t in times
        ):
            raise ValueError(f"{path}: times_s must be a list of finite numbers")
        n = doc["episodes"]
        if not isinstance(n, int) or isinstance(n, bool) or n != len(times) or n < 1:
            raise ValueError(
                f"{path}: episodes = {n!r} but times_s holds {len(times)} times: not one run"
            )
        mean = doc["time_mean_s"]
        if not isinstance(mean, int | float) or not abs(mean - math.fsum(times) / n) <= 1e-5:
            raise ValueError(
                f"{path}: time_mean_s = {mean!r} is not the mean of its times_s "
                f"({math.fsum(times) / n:.6f}): not one run"
            )
        return doc

    a, b = read(args.a), read(args.b, args.pick)
    if a.get("scenario") != b.get("scenario"):
        raise ValueError(
            f"{args.a} is on {a.get('scenario')!r} and {args.b} on {b.get('scenario')!r}: "
            "times on different scenarios do not compare"
        )
    # episode i of a run has the world of seed S + i: the same (seed, episodes) = the same worlds
    same_worlds = (a.get("seed"), a.get("episodes")) == (b.get("seed"), b.get("episodes"))
    same_worlds = same_worlds and len(a["times_s"]) == len(b["times_s"]) >= 2
    if args.paired and not same_worlds:
        raise ValueError(
            f"--paired needs the same episodes: {args.a} has seeds {a.get('seed')}.. x "
            f"{a.get('episodes')}, {args.b} {b.get('seed')}.. x {b.get('episodes')}"
        )
    if same_worlds:
        r = paired(a["times_s"], b["times_s"])
        print(
            f"{a['policy']}: {a['time_mean_s']:.2f} s; {b['policy']}: {b['time_mean_s']:.2f} s "
            f"({a['episodes']} paired episodes, seeds {a['seed']}.., {r.identical} identical)\n"
            f"ratio {r.ratio:.3f}, mean difference {r.mean_diff:+.3f} {_pm(r.ci95_diff)} s\n"
            f"paired tests (the same worlds): paired t = {r.t:.2f}, p = {r.p:.2g}; "
            f"Wilcoxon signed-rank p = {r.p_wilcoxon:.2g}: "
            f"{'significant' if r.significant else 'not significant'} at 95 % (paired t)"
        )
        return 0
    w = welch(a["times_s"], b["times_s"])
    print(
        f"{a['policy']}: {a['time_mean_s']:.2f} {_pm(a['time_ci95_s'])} s; "
        f"{b['policy']}: {b['time_mean_s']:.2f} {_pm(b['time_ci95_s'])} s\n"
        f"ratio {w.ratio:.3f}; Welch's t-test (the runs met different worlds: seeds "
        f"{a.get('seed')}.. and {b.get('seed')}..): t = {w.t:.2f}, p = {w.p:.2g}: "
        f"{'significant' if w.significant else 'not significant'} at 95 %"
    )
    return 0


def _cmd_reproduce(args) -> int:
    import time

    from blurnav.trainer.jobs import Backend
    from blurnav.trainer.report import default_cache
    from blurnav.trainer.reproduce import reproduce, write_report

    load_config(args.config)  # refuse a bad config before any job starts
    t0 = time.perf_counter()
    res = reproduce(
        args.config,
        args.policies,
        args.cache or default_cache(args.out),
        Backend.from_args(args),
        args.episodes,
        args.eval_episodes,
        runtime=args.runtime,
    )
    print(f"reproduce: {time.perf_counter() - t0:.0f} s wall time", file=sys.stderr)
    cmd = f"blurnav reproduce --policies {args.policies}"
    if args.episodes:
        cmd += f" --episodes {args.episodes}"
    for p in write_report(res, args.out, cmd):
        print(f"wrote {p}")
    print(Path(args.out, "reproduce.md").read_text())
    return 0


def _cmd_sweep(args) -> int:
    from blurnav.trainer.jobs import Backend
    from blurnav.trainer.sweep import DEFAULT_CONSTANTS, DEFAULT_THRESHOLDS, run_sweep, write_sweep

    if args.episodes < 2:
        raise ValueError("a sweep compares policies by Welch's test: it needs --episodes >= 2")
    cfg = _cfg(args)
    scenario = load_scenario(args.scenario)
    result = run_sweep(
        cfg,
        scenario,
        args.episodes,
        args.seed,
        args.constants if args.constants is not None else DEFAULT_CONSTANTS,
        args.thresholds if args.thresholds is not None else DEFAULT_THRESHOLDS,
        args.workers,
        progress=True,
        backend=Backend.from_args(args),
    )
    for p in write_sweep(result, args.out):
        print(f"wrote {p}")
    print(Path(args.out, "sweep.md").read_text())
    return 0


COMMANDS = {
    "average": _cmd_average,
    "compare": _cmd_compare,
    "check": _cmd_check,
    "compress": _cmd_compress,
    "eval": _cmd_eval,
    "header": _cmd_header,
    "hil": _cmd_hil,
    "reproduce": _cmd_reproduce,
    "sweep": _cmd_sweep,
    "train": _cmd_train,
    world.NAME: world.run,
    calibrate.NAME: calibrate.run,
    camlog.NAME: camlog.run,
}


FOLDER_OUTPUTS = {"sweep", "reproduce", "check"}
"""Commands whose --out is a folder; every other output option names a file."""


def _writable_folder(folder: Path, option: str, value: str) -> None:
    """The nearest existing ancestor of `folder` must be a folder this process can write in."""
    anc = folder if str(folder) else Path(".")
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir() or not os.access(anc, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {value}: cannot write in {anc}")


def _lock(path: Path, option: str, value: str, held: list) -> None:
    """An exclusive lock on `path` for this run (`.NAME.lock` beside it, released when the
    process ends): a second run writing the same output is refused, not raced. The lock holds
    only if the file locked is still the one at `.NAME.lock` (a run that releases removes it,
    so a run that opened it just before holds a lock on nothing): else it opens it again."""
    import fcntl

    lock = path.parent / f".{path.name}.lock"
    for _ in range(LOCK_ATTEMPTS):
        try:
            lock.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(lock, os.O_CREAT | os.O_RDWR | os.O_NOFOLLOW, 0o666)
        except OSError as e:
            why = "it is a symbolic link" if e.errno == errno.ELOOP else e.strerror
            raise ValueError(f"{option} {value}: cannot lock {lock}: {why}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ValueError(
                f"{option} {value}: another blurnav run is writing it ({lock})"
            ) from None
        try:
            same = os.stat(lock, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            held.append((fd, lock))
            return
        os.close(fd)  # released and removed by its holder meanwhile: lock the file there now
    raise ValueError(f"{option} {value}: {lock} keeps changing; another run is racing this one")


LOCK_ATTEMPTS = 5


def _release(held: list) -> None:
    """Remove each lock file while still holding it, then let go (see _lock)."""
    for fd, lock in held:
        lock.unlink(missing_ok=True)
        os.close(fd)


def check_outputs(args, held: list | None = None) -> None:
    """Every output a command will write, checked before any work: a file option that names a
    folder (or ends in '/'), a device, a FIFO, or lies in a folder this process cannot write is
    refused with one line; so is a folder output that exists as something else. Derived
    outputs (train's OUT.ckpt and OUT.curve.png) are checked too. With `held` (a list), each
    output is also locked for the run (`_lock`)."""
    from blurnav.runtime_py.fileio import check_output

    outputs = ("out", "header", "params", "plot", "log", "mcap", "animate", "report")
    for name in (*outputs, "detections_out"):
        value = getattr(args, name, None)
        if value is None:
            continue
        option, path = f"--{name}", Path(value)
        if name == "out" and args.cmd in FOLDER_OUTPUTS:
            if path.exists() and not path.is_dir():
                raise ValueError(f"{option} {value}: exists and is not a folder")
            _writable_folder(path, option, value)
            if held is not None:
                _lock(path, option, value, held)
            continue
        if value.endswith(("/", os.sep)) or path.is_dir():
            raise ValueError(f"{option} {value}: names a folder; give the file to write")
        paths = [path]
        if args.cmd == "train" and name == "out":
            from blurnav.trainer.train import checkpoint_path

            paths += [checkpoint_path(path), path.with_suffix(".curve.png")]
        for p in paths:
            try:
                target = check_output(p)
            except ValueError as e:
                raise ValueError(f"{option}: {e}") from None
            _writable_folder(target.parent, option, value)
        if held is not None:
            _lock(check_output(path), option, value, held)


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    held: list = []
    try:
        check_outputs(args, held)
        return COMMANDS[args.cmd](args)
    except (ValueError, OSError, HilError) as e:
        if args.debug:
            raise
        print(f"blurnav: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("blurnav: interrupted", file=sys.stderr)
        return 130
    finally:
        _release(held)


if __name__ == "__main__":
    sys.exit(main())
