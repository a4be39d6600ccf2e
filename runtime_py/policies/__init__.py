"""Frozen velocity policies behind one interface: features -> target velocity (m/s).

Specs, as on the command line: `constant:V`, `dual:H`, `learned:PATH`, `clusters:PATH`. A caller
with policies of its own (a research probe) passes them to `parse_policy` as `kinds`; nothing
registers globally.
"""

from collections.abc import Callable, Mapping

from blurnav.runtime_py.params import PolicyParams
from blurnav.runtime_py.policies.base import ConstantPolicy, DualModePolicy, Policy, PolicyError
from blurnav.runtime_py.policies.clusters import ClusterPolicy
from blurnav.runtime_py.policies.learned import LearnedPolicy

__all__ = [
    "KINDS",
    "ClusterPolicy",
    "ConstantPolicy",
    "DualModePolicy",
    "LearnedPolicy",
    "Policy",
    "PolicyError",
    "PolicyFactory",
    "parse_policy",
]

PolicyFactory = Callable[[str, PolicyParams], Policy]
"""Builds the policy of a spec `kind:ARG` from ARG and the [policy] parameters."""


def _number(arg: str, kind: str) -> float:
    try:
        return float(arg)
    except ValueError:
        raise PolicyError(f"policy '{kind}:{arg}': '{arg}' is not a number") from None


KINDS: Mapping[str, PolicyFactory] = {
    "constant": lambda arg, p: ConstantPolicy(_number(arg, "constant")),
    "dual": lambda arg, p: DualModePolicy(_number(arg, "dual"), p.dual_low, p.dual_high),
    "learned": lambda arg, p: LearnedPolicy.load(arg),
    "clusters": lambda arg, p: ClusterPolicy.load(arg),
}
"""The product's policy kinds."""


def parse_policy(
    spec: str, params: PolicyParams, kinds: Mapping[str, PolicyFactory] | None = None
) -> Policy:
    """Build a policy from its spec, e.g. 'constant:0.4' or 'dual:-2'. `kinds` adds the caller's
    own kinds to the product's (a caller's kind may not shadow one of the product's)."""
    table = dict(KINDS)
    for k, f in (kinds or {}).items():
        if k in KINDS:
            raise ValueError(f"policy kind {k!r} is one of the product's; choose another name")
        table[k] = f
    kind, sep, arg = spec.partition(":")
    if not sep or not arg:
        raise PolicyError(
            f"policy spec must look like KIND:ARG, got {spec!r} (kinds: {_names(table)})"
        )
    if kind not in table:
        raise PolicyError(f"unknown policy kind {kind!r} in {spec!r} (kinds: {_names(table)})")
    return table[kind](arg, params)


def _names(table: Mapping) -> str:
    return ", ".join(sorted(table))
