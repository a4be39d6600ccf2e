"""The policy interface (features -> target velocity, m/s), its error, and the two baselines
of Fig. 7a and 7c."""

import math
from typing import Protocol

from blurnav.runtime_py.features import Features

__all__ = ["ConstantPolicy", "DualModePolicy", "Policy", "PolicyError", "check_seen", "outside"]

SEEN_FEATURES = ("d", "phi", "h")


class PolicyError(ValueError):
    """A policy spec or policy file that cannot be used."""


def check_seen(value) -> dict[str, tuple[float, float]] | None:
    """A policy file's "seen" (the range of each feature it learned from, as trainer.train
    records it: {"d": [low, high], ...}) or None when absent; one PolicyError line otherwise."""
    if value is None:
        return None
    if not isinstance(value, dict) or not set(value) <= set(SEEN_FEATURES):
        raise PolicyError(f"'seen' must map some of {', '.join(SEEN_FEATURES)} to [low, high]")
    out = {}
    for name, r in value.items():
        ok = isinstance(r, list) and len(r) == 2
        ok = ok and all(isinstance(x, int | float) and not isinstance(x, bool) for x in r)
        if not ok or not all(math.isfinite(x) for x in r) or r[0] > r[1]:
            raise PolicyError(f"'seen'.{name} must be [low, high], finite, low <= high, got {r!r}")
        out[name] = (float(r[0]), float(r[1]))
    return out


def outside(seen: dict[str, tuple[float, float]], f: Features) -> bool:
    """Whether the state f lies outside the ranges `seen` in any feature."""
    return any(not lo <= getattr(f, name) <= hi for name, (lo, hi) in seen.items())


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
