"""Frozen velocity policies behind one interface: features -> target velocity (m/s).

Specs (as on the command line): `constant:V`, `dual:H`, `learned:PATH`, `clusters:PATH`. Further
kinds register with `register_policy_kind`.
"""

import math
from collections.abc import Callable
from typing import Protocol

from runtime_py.features import Features
from runtime_py.params import PolicyParams

__all__ = [
    "ConstantPolicy",
    "DualModePolicy",
    "Policy",
    "PolicyError",
    "parse_policy",
    "register_policy_kind",
]


class PolicyError(ValueError):
    """A policy spec or policy file that cannot be used."""


class Policy(Protocol):
    spec: str

    def __call__(self, f: Features) -> float:
        """Target velocity of the camera, m/s, for the features f."""
        ...


class ConstantPolicy:
    """Always the same target velocity (Fig. 7a)."""

    def __init__(self, v: float):
        if not (math.isfinite(v) and v > 0.0):
            raise PolicyError(f"constant velocity must be a positive number, got {v!r}")
        self.v = float(v)
        self.spec = f"constant:{v:g}"

    def __call__(self, f: Features) -> float:
        return self.v


class DualModePolicy:
    """Cassandra et al. (1996), sec. 5.2.2: the localizing velocity while h > h_thres, else fast."""

    def __init__(self, h_thres: float, low: float, high: float):
        if not math.isfinite(h_thres):
            raise PolicyError(f"dual-mode threshold must be a finite number, got {h_thres!r}")
        self.h_thres, self.low, self.high = float(h_thres), low, high
        self.spec = f"dual:{h_thres:g}"

    def __call__(self, f: Features) -> float:
        return self.low if f.h > self.h_thres else self.high


PolicyFactory = Callable[[str, PolicyParams], Policy]
_KINDS: dict[str, PolicyFactory] = {}


def register_policy_kind(kind: str, factory: PolicyFactory) -> None:
    """Make `kind:ARG` specs build policies with `factory(ARG, params)`."""
    _KINDS[kind] = factory


def _number(arg: str, kind: str) -> float:
    try:
        return float(arg)
    except ValueError:
        raise PolicyError(f"policy '{kind}:{arg}': '{arg}' is not a number") from None


register_policy_kind("constant", lambda arg, p: ConstantPolicy(_number(arg, "constant")))
register_policy_kind(
    "dual", lambda arg, p: DualModePolicy(_number(arg, "dual"), p.dual_low, p.dual_high)
)


def _learned(arg: str, p: PolicyParams) -> Policy:
    from runtime_py.learned import LearnedPolicy  # imports this module: load on first use

    return LearnedPolicy.load(arg)


def _clusters(arg: str, p: PolicyParams) -> Policy:
    from runtime_py.clusters import ClusterPolicy

    return ClusterPolicy.load(arg)


register_policy_kind("learned", _learned)
register_policy_kind("clusters", _clusters)


def parse_policy(spec: str, params: PolicyParams) -> Policy:
    """Build a policy from its spec, e.g. 'constant:0.4' or 'dual:-2'."""
    kind, sep, arg = spec.partition(":")
    if not sep or not arg:
        raise PolicyError(f"policy spec must look like KIND:ARG, got {spec!r} (kinds: {_kinds()})")
    if kind not in _KINDS:
        raise PolicyError(f"unknown policy kind {kind!r} in {spec!r} (kinds: {_kinds()})")
    return _KINDS[kind](arg, params)


def _kinds() -> str:
    return ", ".join(sorted(_KINDS))
