"""A speed rule as a cluster policy: what `blurnav check` recommends where the learned policy is
not worth it (`dual:H`, or a constant), in the one form the C runtime, the CAN node and every
board run, so that the recommendation can be flashed as the learned policy is.

The lookup (runtime_py.policies.clusters) takes the nearest cluster mean after scaling each
feature. Here d and phi are scaled by TINY, so their terms of the squared distance underflow to
exactly 0 in float32 and only h decides: `dual:H` is two clusters, the fast one at H - 1 first
and the localizing one at H + 1, so the lookup drives fast while h <= H (a tie at H goes to the
first, as the rule's `<=` does) up to the float32 rounding of h and H. No feature is clamped
(the ranges span +-BIG). A rule learned nothing: the document names the rule instead of a
source policy, and `source_policy_sha256` is the SHA-256 of that name.
"""

import hashlib

import numpy as np

from blurnav.runtime_py.policies import PolicyError, parse_policy
from blurnav.runtime_py.policies.base import ConstantPolicy, DualModePolicy
from blurnav.runtime_py.policies.clusters import CLUSTER_FORMAT, CLUSTER_VERSION, cluster_data

__all__ = ["BIG", "TINY", "rule_clusters"]

TINY = 1e-30
"""The scale of d and phi: (d * TINY)^2 is 0 in float32 for any d a world has."""
BIG = 1e30
"""The ranges' bound: no feature is clamped."""


def rule_clusters(spec: str, params, room: bool) -> dict:
    """The cluster-policy document (without its hash) that runs the rule `spec`, `dual:H` or
    `constant:V`, with the config's policy parameters `params` (the dual rule's speeds); `room`:
    h read against the leg's room, as the config's learning.room has the rules read it. One
    PolicyError line for another kind."""
    rule = parse_policy(spec, params)
    f32 = np.float32
    if isinstance(rule, DualModePolicy):
        h = float(f32(rule.h_thres))
        means = [[0.0, 0.0, h - 1.0], [0.0, 0.0, h + 1.0]]
        velocities = [rule.high, rule.low]
        what = f"{rule.spec} (fast {rule.high:g} m/s while h <= {rule.h_thres:g}, "
        what += f"else {rule.low:g})"
    elif isinstance(rule, ConstantPolicy):
        means, velocities, what = [[0.0, 0.0, 0.0]], [rule.v], f"{rule.spec} (m/s)"
    else:
        raise PolicyError(f"rule {spec!r}: a rule for the board is dual:H or constant:V")
    what += ", h against the room" if room else ""
    doc = {
        "format": CLUSTER_FORMAT,
        "format_version": CLUSTER_VERSION,
        "rule": what,
        "source_policy_sha256": hashlib.sha256(what.encode()).hexdigest(),
        "lo": [-BIG] * 3,
        "hi": [BIG] * 3,
        "offset": [0.0] * 3,
        "scale": [TINY, TINY, 1.0],
        "means": [[float(f32(x)) for x in m] for m in means],
        "velocities": [float(f32(v)) for v in velocities],
        "counts": [0] * len(velocities),
    }
    if room:  # absent: eq. 9's h
        doc["room"] = True
    cluster_data(doc)  # the loader's and the header generator's check
    return doc
