"""The policy interface (features -> target velocity, m/s), its error, and the two baselines
of Fig. 7a and 7c."""

import math
from typing import Protocol

from blurnav.runtime_py.features import Features

__all__ = ["ConstantPolicy", "DualModePolicy", "Policy", "PolicyError"]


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
