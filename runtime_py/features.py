"""The state features of the augmented MDP (eqs. 7-9)."""

import math
from typing import NamedTuple

import numpy as np

__all__ = [
    "GOAL_DISTANCES",
    "Features",
    "bearing_distance",
    "check_goal_distance",
    "compute_features",
    "pose_entropy",
    "wrap_angle",
]

GOAL_DISTANCES = ("waypoint", "path")
"""What the feature d measures: the distance to the current waypoint (eq. 7), or that plus the
lengths of the mission's legs after it (the distance to the destination along the path)."""


def check_goal_distance(value, name: str = "goal_distance") -> str:
    """`value` if it is one of GOAL_DISTANCES, else one ValueError line naming `name`."""
    if value not in GOAL_DISTANCES:
        raise ValueError(f"{name} must be one of {', '.join(GOAL_DISTANCES)}, got {value!r}")
    return value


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
    """Distance to the current goal, m (eq. 7); with goal distance "path" (GOAL_DISTANCES) plus
    the legs after it."""
    phi: float
    """Bearing of the goal relative to the heading, rad in [-pi, pi) (eq. 8)."""
    h: float
    """Pose entropy, nats (eq. 9)."""
    last: bool = True
    """The current goal is the destination (the mission's last waypoint). Not one of the
    paper's features: only a learner with learning.last_leg reads it."""

    def as_array(self) -> np.ndarray:
        return np.array([self.d, self.phi, self.h])


def bearing_distance(x, point: tuple[float, float]) -> tuple[float, float]:
    """Bearing (rad, eq. 8, wrapped) and distance (m, eq. 7) of `point` from the pose x =
    (x, y, theta)."""
    dx, dy = point[0] - x[0], point[1] - x[1]
    return wrap_angle(math.atan2(dy, dx) - x[2]), math.hypot(dx, dy)


def compute_features(
    x: np.ndarray, P: np.ndarray, goal: tuple[float, float], last: bool = True
) -> Features:
    """Features from the most-likely pose x = (x, y, theta) and its covariance P, heading for
    `goal` (`last`: the destination)."""
    phi, d = bearing_distance(x, goal)
    return Features(d=d, phi=phi, h=pose_entropy(P), last=last)
