"""The compressed policy (sec. 4): the nearest cluster mean in normalized (d, phi, h) -> v_target.

Computed in float32 exactly as the C lookup does (runtime_c/src/nav_policy.c), so both pick the same
cluster: n_i = (x_i - offset_i) * scale_i, dist^2 = sum_i (n_i - m_ji)^2 summed in the order
d, phi, h, the first smallest distance wins. phi is an angle, as in the learner's RBF grid: its
difference n_phi - m_phi is taken the shorter way round, over the period p = 2 pi |scale_phi|
(its size |e|, or p - |e| when that exceeds p / 2), so -pi and pi are one heading.
"""

import struct
import zlib
from pathlib import Path

import numpy as np

from blurnav.runtime_py.features import Features, check_goal_distance
from blurnav.runtime_py.policies.artifact import load_artifact
from blurnav.runtime_py.policies.base import PolicyError

__all__ = [
    "CLUSTER_FORMAT",
    "CLUSTER_VERSION",
    "MAX_CLUSTERS",
    "POLICY_DATA_VERSION",
    "ClusterPolicy",
    "cluster_data",
    "goal_distance_of",
    "policy_crc32",
    "wrapped_size",
]

CLUSTER_FORMAT = "blurnav-cluster-policy"
CLUSTER_VERSION = 2
"""2: phi is measured around the circle (clustered on it, its means circular, looked up wrapped)."""
MAX_CLUSTERS = 64
"""The most clusters a policy file may hold (the C header generator's limit too)."""
POLICY_DATA_VERSION = 3
"""The C policy data's format version (nav_policy_data_t.version, NAV_POLICY_EXPECTED_VERSION):
what a generated header and a host loader (runtime_py.c_core.CPolicyData) both write."""
_F32_MAX = float(np.finfo(np.float32).max)
TWO_PI_F32 = np.float32(2.0 * np.pi)
"""NAV_POLICY_TWO_PI: 2 pi rounded to float32, phi's period in radians."""


def _numbers(doc: dict, key: str, shape: tuple[int, ...]) -> np.ndarray:
    """doc[key] as float32 of `shape`: JSON numbers only (no strings, booleans or null), each
    finite and within float32's range."""
    value = doc.get(key)

    def flat(v, depth):
        if depth == 0:
            if isinstance(v, bool) or not isinstance(v, int | float):
                raise PolicyError(f"cluster policy: '{key}' holds {v!r}, not a number")
            if not (abs(v) <= _F32_MAX):  # also NaN
                raise PolicyError(f"cluster policy: '{key}' holds {v!r}, not a finite float32")
            return [float(v)]
        if not isinstance(v, list):
            raise PolicyError(f"cluster policy: '{key}' must be a list, got {type(v).__name__}")
        return [x for item in v for x in flat(item, depth - 1)]

    values = flat(value, len(shape))
    arr = np.asarray(values, dtype=np.float32)
    if arr.size != int(np.prod(shape)):
        raise PolicyError(
            f"cluster policy: '{key}' must have shape {shape}, got {arr.size} numbers"
        )
    return arr.reshape(shape)


def cluster_data(doc: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(offset, scale, means, velocities) of a cluster-policy document, float32, or one
    PolicyError line saying what is wrong: 1..MAX_CLUSTERS clusters, three finite numbers for
    the offset and for a non-zero scale, K x 3 finite means, K finite velocities > 0. The loader
    and the C header generator both take the data through this one check."""
    if not isinstance(doc, dict):
        raise PolicyError("cluster policy: not a JSON object")
    vel = doc.get("velocities")
    k = len(vel) if isinstance(vel, list) else -1
    if not 1 <= k <= MAX_CLUSTERS:
        raise PolicyError(f"cluster policy: needs 1..{MAX_CLUSTERS} velocities, got {k}")
    offset = _numbers(doc, "offset", (3,))
    scale = _numbers(doc, "scale", (3,))
    means = _numbers(doc, "means", (k, 3))
    velocities = _numbers(doc, "velocities", (k,))
    if np.any(scale == 0):
        raise PolicyError("cluster policy: 'scale' must be non-zero")
    if not np.all(velocities > 0):
        raise PolicyError("cluster policy: 'velocities' must all be > 0 m/s")
    return offset, scale, means, velocities


def policy_crc32(version: int, offset, scale, means, velocities) -> int:
    """CRC-32 over version, count (uint32 LE) and the float32 data (LE), as nav_policy.c does."""
    means = np.asarray(means, dtype=np.float32).reshape(-1, 3)
    data = struct.pack("<II", version, len(means))
    for arr in (offset, scale, means.ravel(), velocities):
        data += np.asarray(arr, dtype="<f4").tobytes()
    return zlib.crc32(data) & 0xFFFFFFFF


def wrapped_size(e: np.ndarray, p: np.float32) -> np.ndarray:
    """|e| (float32) the shorter way round a period p, as nav_policy.c's wrapped_size."""
    a = np.abs(np.asarray(e, dtype=np.float32))
    return np.where(a > np.float32(0.5) * p, p - a, a).astype(np.float32)


def goal_distance_of(doc: dict) -> str:
    """What a policy document's d measures (runtime_py.features.GOAL_DISTANCES): its
    "goal_distance" key, absent meaning the distance to the current waypoint (eq. 7)."""
    try:
        return check_goal_distance(doc.get("goal_distance", "waypoint"), "'goal_distance'")
    except ValueError as e:
        raise PolicyError(f"cluster policy: {e}") from None


class ClusterPolicy:
    def __init__(
        self,
        offset,
        scale,
        means,
        velocities,
        spec: str = "clusters",
        goal_distance: str = "waypoint",
    ):
        self.offset = np.asarray(offset, dtype=np.float32)
        self.scale = np.asarray(scale, dtype=np.float32)
        self.means = np.asarray(means, dtype=np.float32)
        self.velocities = np.asarray(velocities, dtype=np.float32)
        k = len(self.velocities)
        if self.offset.shape != (3,) or self.scale.shape != (3,) or self.means.shape != (k, 3):
            raise PolicyError("cluster policy: offset, scale must have 3 entries, means K x 3")
        if k < 1 or not (np.all(np.isfinite(self.means)) and np.all(self.velocities > 0)):
            raise PolicyError("cluster policy: needs >= 1 cluster, finite means, velocities > 0")
        self.spec = spec
        self.goal_distance = goal_distance_of({"goal_distance": goal_distance})
        """What d measured where it was learned (runtime_py.features.GOAL_DISTANCES)."""

    def nearest(self, d: float, phi: float, h: float) -> int:
        x = np.array([d, phi, h], dtype=np.float32)
        n = (x - self.offset) * self.scale
        diff = n[None, :] - self.means
        diff[:, 1] = wrapped_size(diff[:, 1], TWO_PI_F32 * np.abs(self.scale[1]))
        sq = diff * diff
        dist = (sq[:, 0] + sq[:, 1]) + sq[:, 2]  # the C loop's summation order
        return int(np.argmin(dist))

    def __call__(self, f: Features) -> float:
        return float(self.velocities[self.nearest(f.d, f.phi, f.h)])

    @classmethod
    def load(cls, path: str | Path) -> "ClusterPolicy":
        doc = load_artifact(path, CLUSTER_FORMAT, CLUSTER_VERSION)
        try:
            return cls(*cluster_data(doc), f"clusters:{path}", goal_distance_of(doc))
        except PolicyError as e:
            raise PolicyError(f"{path}: {e}") from None
