"""blurnav header: the C header of a cluster policy and the parameter header nav_params.h
(trainer.cgen)."""

import argparse
import os

from blurnav.protocol.inputs import load_json
from blurnav.trainer.commands._args import (
    HelpFormatter,
    config_args,
    config_of,
)
from blurnav.trainer.config import load_drives

NAME = "header"


def add_subparser(sub) -> argparse.ArgumentParser:
    p = sub.add_parser(
        "header",
        help="write the C header of a cluster policy (--clusters, --out) or of a rule (--rule, "
        "--out) and/or the parameter header nav_params.h of a config and drive file (--params)",
    )
    p.add_argument("--clusters", default=None, help="cluster policy (JSON)")
    p.add_argument(
        "--rule",
        default=None,
        metavar="SPEC",
        help="instead of --clusters: a rule, dual:H or constant:V (what blurnav check "
        "recommends where the learned policy is not worth it), as a cluster policy that drives "
        "as the rule does (h against the room when the config's learning.room says so)",
    )
    p.add_argument(
        "--clusters-out",
        default=None,
        help="with --rule: also write the rule's cluster policy (JSON), for blurnav eval and hil",
    )
    p.add_argument("--out", default=None, help="C header of the cluster policy to write")
    p.add_argument(
        "--params",
        default=None,
        help="nav_params.h to write: the config's runtime and node parameters, "
        "nav_node_params_default() (the policy header it includes is NAV_POLICY_DATA)",
    )
    p.add_argument(
        "--drives",
        default=None,
        help="with --params: a drive file (configs/drives/*.toml) for the CiA 402 motor profile",
    )
    config_args(p)
    p.add_argument(
        "--name",
        default="nav_policy",
        help="prefix of the C names (<name>_data is the descriptor nav_policy_init binds); "
        "headers of different names can be included in one program (default nav_policy)",
    )
    p.formatter_class = HelpFormatter
    return p


def run(args) -> int:

    from blurnav.runtime_py.policies.artifact import write_artifact
    from blurnav.runtime_py.policies.clusters import ClusterPolicy
    from blurnav.trainer.cgen import params_header, write_header

    if args.clusters is not None and args.rule is not None:
        raise ValueError("--clusters or --rule: one policy per header")
    if args.clusters_out is not None and args.rule is None:
        raise ValueError("--clusters-out writes a rule's cluster policy: give --rule too")
    policy_in = args.clusters if args.clusters is not None else args.rule
    if (policy_in is None) != (args.out is None):
        raise ValueError("--clusters (or --rule) and --out go together (the policy and its header)")
    if policy_in is None and args.params is None:
        raise ValueError("nothing to write: give --clusters and --out, or --params, or both")
    if args.drives is not None and args.params is None:
        raise ValueError("--drives is for the parameter header: give --params too")
    if args.params is not None:
        cfg = config_of(args)
        drives = load_drives(args.drives) if args.drives is not None else None
        cmd = f"blurnav header --params {args.params}"
        cmd += f" --config {args.config}" if args.config else ""
        cmd += f" --robot {args.robot}" if args.robot else ""
        cmd += f" --drives {args.drives}" if args.drives else ""
        cmd += "".join(f" --set {x}" for x in args.set)
        write_header(params_header(cfg, drives, cmd), args.params)
        print(f"wrote {args.params}")
    if policy_in is None:
        return 0
    from blurnav.trainer.cgen import policy_header

    guard = "NAV_POLICY_DATA_H"
    if args.rule is not None:
        doc, cmd = _rule_policy(args)
    else:
        if os.path.realpath(args.out) == os.path.realpath(args.clusters):
            raise ValueError(f"{args.out} is the cluster policy itself; name another header")
        ClusterPolicy.load(args.clusters)  # verifies format, version and hash
        doc = load_json(args.clusters, "cluster policy")
        cmd = f"blurnav header --clusters {args.clusters} --out {args.out}"
    if args.name != "nav_policy":
        cmd += f" --name {args.name}"
        guard = args.name.upper() + "_DATA_H"
    text = policy_header(doc, cmd, guard=guard, prefix=args.name)  # checked before any write
    if args.clusters_out is not None:
        write_artifact(doc, args.clusters_out)  # stamped with the hash the header names
        print(f"wrote {args.clusters_out}")
    write_header(text, args.out)
    print(f"wrote {args.out}" + (f" ({doc['rule']})" if args.rule is not None else ""))
    return 0


def _rule_policy(args) -> tuple[dict, str]:
    """--rule: the rule's cluster policy (trainer.rules, with its hash) and the command line
    that makes it."""
    from blurnav.runtime_py.policies.artifact import content_hash
    from blurnav.trainer.rules import rule_clusters

    cfg = config_of(args)
    doc = rule_clusters(args.rule, cfg.policy, cfg.learning.room)
    doc["sha256"] = content_hash(doc)  # what write_artifact stamps
    cmd = f"blurnav header --rule {args.rule} --out {args.out}"
    cmd += f" --config {args.config}" if args.config else ""
    cmd += f" --robot {args.robot}" if args.robot else ""
    cmd += "".join(f" --set {x}" for x in args.set)
    return doc, cmd
