"""Radial-basis-function features over the state (d, phi, h): a uniform grid of Gaussian centres
with normalized activations, so that Q(s, a) = W[a] . phi(s) is linear in the weights (sec. 3.4).

The heading dimension phi is periodic: its centres are spaced evenly around the circle, one of
them at phi = 0, and distances to them are wrapped, so -pi and pi are the same state.
"""

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["RBFGrid"]


@dataclass(frozen=True)
class RBFGrid:
    counts: tuple[int, int, int]
    """Centres along d, phi, h."""
    d_range: tuple[float, float]
    """m; states outside are clipped to it."""
    h_range: tuple[float, float]
    """nats; states outside are clipped to it."""
    width: float
    """Gaussian standard deviation in units of the grid spacing."""
    last_leg: bool = False
    """One block of activations for states heading for the destination (the last waypoint) and
    one for states heading for an intermediate waypoint: the state carries which (a fourth,
    binary feature), so a corner and the goal are learned apart."""

    def __post_init__(self):
        if len(self.counts) != 3 or not all(
            isinstance(c, int) and not isinstance(c, bool) for c in self.counts
        ):
            raise ValueError(f"RBF counts must be 3 integers (d, phi, h), got {self.counts}")
        for name, r in (("d_range", self.d_range), ("h_range", self.h_range)):
            if len(r) != 2 or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v) for v in r
            ):
                raise ValueError(f"RBF {name} must be 2 finite numbers, got {r}")
        if isinstance(self.width, bool) or not isinstance(self.width, int | float):
            raise ValueError(f"RBF width must be a number, got {self.width!r}")
        if any(c < 2 for c in self.counts):
            raise ValueError(f"RBF grid needs at least 2 centres per dimension, got {self.counts}")
        for name, (lo, hi) in (("d_range", self.d_range), ("h_range", self.h_range)):
            if not hi > lo:
                raise ValueError(f"RBF {name} must have high > low, got {(lo, hi)}")
        if not self.width > 0:
            raise ValueError(f"RBF width must be > 0, got {self.width}")
        if not isinstance(self.last_leg, bool):
            raise ValueError(f"RBF last_leg must be true or false, got {self.last_leg!r}")
        # the centres and the Gaussians' widths, once (features() runs every decision)
        cd, cphi, ch = self.centres()
        sd = self.width * (cd[1] - cd[0])
        sphi = self.width * 2.0 * math.pi / len(cphi)
        sh = self.width * (ch[1] - ch[0])
        object.__setattr__(self, "_axes", (cd, cphi, ch, sd, sphi, sh))

    @property
    def n_features(self) -> int:
        n = self.counts[0] * self.counts[1] * self.counts[2]
        return 2 * n if self.last_leg else n

    @property
    def lows(self) -> np.ndarray:
        """Lower ends of the discretization ranges of (d, phi, h)."""
        return np.array([self.d_range[0], -math.pi, self.h_range[0]])

    @property
    def highs(self) -> np.ndarray:
        return np.array([self.d_range[1], math.pi, self.h_range[1]])

    def centres(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        nd, nphi, nh = self.counts
        d = np.linspace(self.d_range[0], self.d_range[1], nd)
        # evenly around the circle with one centre straight ahead (phi = 0)
        phi = (2.0 * math.pi * np.arange(nphi) / nphi + math.pi) % (2.0 * math.pi) - math.pi
        h = np.linspace(self.h_range[0], self.h_range[1], nh)
        return d, phi, h

    def features(self, d: float, phi: float, h: float, last: bool = True) -> np.ndarray:
        """Normalized activations (sum 1) of all centres, flattened in (d, phi, h) order; with
        last_leg, in the first block when `last` (the current waypoint is the destination), else
        in the second, the other block zero."""
        cd, cphi, ch, sd, sphi, sh = self._axes
        d = min(max(d, self.d_range[0]), self.d_range[1])
        h = min(max(h, self.h_range[0]), self.h_range[1])
        dphi = (phi - cphi + math.pi) % (2.0 * math.pi) - math.pi
        gd = np.exp(-0.5 * ((d - cd) / sd) ** 2)
        gphi = np.exp(-0.5 * (dphi / sphi) ** 2)
        gh = np.exp(-0.5 * ((h - ch) / sh) ** 2)
        g = np.einsum("i,j,k->ijk", gd, gphi, gh).ravel()
        g /= g.sum()
        if not self.last_leg:
            return g
        z = np.zeros_like(g)
        return np.concatenate((g, z) if last else (z, g))
