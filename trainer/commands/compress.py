"""blurnav compress: X-means compression of a learned policy, refined and tuned, and its C header
(trainer.compress)."""

import argparse

from blurnav.trainer.argtypes import (
    nonnegative_int,
    positive_int,
    seed_int,
)
from blurnav.trainer.commands._args import (
    HelpFormatter,
    common,
    config_of,
)

NAME = "compress"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser("compress", help="X-means compression of a learned policy + C header")
    p.add_argument("--policy", required=True, help="learned policy artifact (JSON)")
    cw = p.add_mutually_exclusive_group()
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
    p.add_argument("--episodes", type=positive_int, default=100, help="episodes sampled")
    p.add_argument("--seed", type=seed_int, default=1, help="first episode's seed")
    p.add_argument(
        "--max-clusters",
        type=positive_int,
        default=8,
        help="the most clusters compress may keep (default 8: 8 x 16 B + 24 B = 152 B of "
        "policy data); it keeps the smallest K whose time on the validation worlds is within "
        "--tolerance of the full policy's",
    )
    p.add_argument(
        "--clusters",
        type=positive_int,
        default=None,
        help="keep K clusters (the best-BIC X-means model with at most K) instead of choosing "
        "by time; X-means alone would split these trajectory-shaped samples up to any cap",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=0.01,
        help="the time a cluster policy may cost over the full policy, as a fraction",
    )
    p.add_argument(
        "--validation-seed",
        type=seed_int,
        default=1001,
        help="validation worlds: seeds S..S+N-1 (default 1001: apart from the sampled worlds "
        "and from those the results report)",
    )
    p.add_argument(
        "--validation-episodes",
        type=positive_int,
        default=100,
        help="episodes comparing the clusters with the learned policy",
    )
    p.add_argument(
        "--v-weight",
        type=float,
        default=0.5,
        help="v's span in the clustered space, against 1 for d, phi and h (default 0.5; the "
        "paper's normalization is 1; docs/choices.md)",
    )
    p.add_argument(
        "--h-weight",
        type=float,
        default=3.0,
        help="h's span in the clustered and lookup space, against 1 for d and phi (default 3, "
        "what make compress ships; 1 is the paper's normalization; docs/research/midpoint.md)",
    )
    p.add_argument(
        "--refine",
        choices=("q_regret", "none"),
        default="q_regret",
        help="q_regret (default): move the X-means means and choose each cluster's velocity "
        "among the actions to lower the samples' Q-regret under the nearest-mean lookup; none: "
        "X-means' means and mean velocities, the paper's (docs/choices.md)",
    )
    p.add_argument(
        "--tune-episodes",
        type=nonnegative_int,
        default=40,
        help="episodes per policy of the tuning on measured time (default 40, what make "
        "compress ships; 0: no tuning): a coordinate search over the kept clusters' velocities "
        "and means on the tuning worlds, kept if no slower on the validation worlds",
    )
    p.add_argument(
        "--tune-seed",
        type=seed_int,
        default=2001,
        help="tuning worlds: seeds S..S+N-1 (default 2001: apart from the sampled, validation "
        "and reported worlds)",
    )
    p.add_argument(
        "--tune-evaluations",
        type=positive_int,
        default=48,
        help="at most this many policies the tuning tries (default 48)",
    )
    p.add_argument("--out", required=True, help="cluster policy to write (JSON)")
    p.add_argument("--header", default=None, help="C header to write")
    p.add_argument("--plot", default=None, help="Fig. 11/12-style plot (PNG)")
    common(p)
    p.set_defaults(runtime="c")  # what make compress ships (equal to py: tests/test_c_runtime.py)
    p.formatter_class = HelpFormatter
    return p


def run(args) -> int:
    from blurnav.runtime_py.policies.learned import LearnedPolicy
    from blurnav.trainer.compress import compress, table_sizes
    from blurnav.trainer.worlds import resolve_worlds

    cfg = config_of(args)
    LearnedPolicy.load(args.policy)  # a file that is not a sound learned policy: before any work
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
