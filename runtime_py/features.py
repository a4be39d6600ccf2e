"""The state features of the augmented MDP (eqs. 7-9)."""

import math
from typing import NamedTuple

import numpy as np

__all__ = ["Features", "compute_features", "pose_entropy", "wrap_angle"]

_LOG_2PIE = math.log(2.0 * math.pi * math.e)

try:  # the LAPACK kernel np.linalg.slogdet calls, without its per-call checks (every tick)
    from numpy.linalg import _umath_linalg

    def _slogdet(P: np.ndarray):
        if not (isinstance(P, np.ndarray) and P.dtype == np.float64 and P.ndim == 2):
            return np.linalg.slogdet(P)
        if P.shape[0] != P.shape[1]:
            return np.linalg.slogdet(P)  # its error
        return _umath_linalg.slogdet(P, signature="d->dd")

except ImportError:  # another numpy: the public function
    _slogdet = np.linalg.slogdet


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def pose_entropy(P: np.ndarray) -> float:
    """Differential entropy of a Gaussian pose, eq. 9: h = 1/2 ln((2 pi e)^3 |det P|), nats.

    Uses the log-determinant, so tiny covariances do not underflow to -inf.
    """
    n = P.shape[0]
    sign, logdet = _slogdet(P)
    if sign == 0 or not math.isfinite(logdet):
        raise ValueError("pose covariance is singular: entropy undefined")
    return 0.5 * (n * _LOG_2PIE + logdet)


class Features(NamedTuple):
    """The state (d, phi, h) of one tick; a NamedTuple, immutable and cheap to make (every
    tick makes one)."""

    d: float
    """Distance to the current goal, m (eq. 7)."""
    phi: float
    """Bearing of the goal relative to the heading, rad in [-pi, pi) (eq. 8)."""
    h: float
    """Pose entropy, nats (eq. 9)."""

    def as_array(self) -> np.ndarray:
        return np.array([self.d, self.phi, self.h])


def compute_features(x: np.ndarray, P: np.ndarray, goal: tuple[float, float]) -> Features:
    """Features from the most-likely pose x = (x, y, theta) and its covariance P."""
    dx, dy = goal[0] - x[0], goal[1] - x[1]
    return Features(
        d=math.hypot(dx, dy),
        phi=wrap_angle(math.atan2(dy, dx) - x[2]),
        h=pose_entropy(P),
    )
