"""The compressed policy (sec. 4): the nearest cluster mean in the normalized state -> v_target.

Computed in float32 exactly as the C lookup does (runtime_c/src/nav_policy.c), so both pick the same
cluster: each of (d, phi, h) is clamped to the range it was learned over, [lo, hi]; then
n_i = (x_i - offset_i) * scale_i, dist^2 = sum_i (n_i - m_ji)^2 summed in the order d, phi, h, the
first smallest distance wins. phi is an angle, as in the learner's RBF grid: its difference
n_phi - m_phi is taken the shorter way round, over the period p = 2 pi scale_phi (its size |e|, or
p - |e| when that exceeds p / 2), so -pi and pi are one heading.

A policy learned with learning.last_leg holds two sets of clusters: the first `last_count` serve
the leg to the destination, the others the legs to the waypoints before it (the state's fourth
feature picks the set). One learned with learning.room reads h against the leg's room,
h - ln(room / 1 m): the navigator computes it (runtime_py.Navigator's rooms); the lookup is the
same.
"""

import struct
import zlib
from pathlib import Path

import numpy as np

from blurnav.runtime_py.features import Features, check_goal_distance
from blurnav.runtime_py.policies.artifact import load_artifact
from blurnav.runtime_py.policies.base import PolicyError, check_seen

__all__ = [
    "CLUSTER_FORMAT",
    "CLUSTER_VERSION",
    "FEATURE_LAST",
    "FEATURE_ROOM",
    "MAX_CLUSTERS",
    "MAX_VELOCITY",
    "POLICY_DATA_VERSION",
    "ClusterPolicy",
    "cluster_data",
    "features_of",
    "goal_distance_of",
    "policy_crc32",
    "wrapped_size",
]

CLUSTER_FORMAT = "blurnav-cluster-policy"
CLUSTER_VERSION = 3
"""2: phi is measured around the circle; 3: the learned ranges (lo, hi), the last-leg cluster
sets (last_count) and h against the room (room)."""
MAX_CLUSTERS = 64
"""The most clusters a policy file may hold (the C header generator's limit too)."""
MAX_VELOCITY = 10.0
"""m/s, the largest velocity a policy file may hold (NAV_POLICY_MAX_VELOCITY)."""
POLICY_DATA_VERSION = 4
"""The C policy data's format version (nav_policy_data_t.version, NAV_POLICY_EXPECTED_VERSION):
what a generated header and a host loader (runtime_py.c_core.CPolicyData) both write."""
FEATURE_LAST = 1
"""NAV_POLICY_F_LAST: two cluster sets, the destination's leg and the legs before it."""
FEATURE_ROOM = 2
"""NAV_POLICY_F_ROOM: h is read against the leg's room."""
_F32_MAX = float(np.finfo(np.float32).max)
TWO_PI_F32 = np.float32(2.0 * np.pi)
"""NAV_POLICY_TWO_PI: 2 pi rounded to float32, phi's period in radians."""
_UNBOUNDED = (np.full(3, -_F32_MAX, np.float32), np.full(3, _F32_MAX, np.float32))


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


def cluster_data(doc: dict) -> dict:
    """The lookup data of a cluster-policy document as ClusterPolicy's keyword arguments
    (float32 arrays lo, hi, offset, scale, means, velocities; last_count; room), or one
    PolicyError line saying what is wrong: 1..MAX_CLUSTERS clusters, three finite numbers for lo
    < hi, for the offset and for a scale > 0, K x 3 finite means, K velocities in
    (0, MAX_VELOCITY], a last_count in 1..K-1 if there is one, room true or false. The loader and
    the C header generator both take the data through this one check (nav_policy_check's)."""
    if not isinstance(doc, dict):
        raise PolicyError("cluster policy: not a JSON object")
    vel = doc.get("velocities")
    k = len(vel) if isinstance(vel, list) else -1
    if not 1 <= k <= MAX_CLUSTERS:
        raise PolicyError(f"cluster policy: needs 1..{MAX_CLUSTERS} velocities, got {k}")
    data = {key: _numbers(doc, key, (3,)) for key in ("lo", "hi", "offset", "scale")}
    data["means"] = _numbers(doc, "means", (k, 3))
    data["velocities"] = _numbers(doc, "velocities", (k,))
    if not np.all(data["lo"] < data["hi"]):
        raise PolicyError("cluster policy: 'lo' must be below 'hi' in each feature")
    if not np.all(data["scale"] > 0):
        raise PolicyError("cluster policy: 'scale' must be > 0")
    v = data["velocities"]
    if not np.all((v > 0) & (v <= MAX_VELOCITY)):
        raise PolicyError(f"cluster policy: 'velocities' must be in (0, {MAX_VELOCITY:g}] m/s")
    last = doc.get("last_count")
    if last is not None and (
        isinstance(last, bool) or not isinstance(last, int) or not 1 <= last < k
    ):
        raise PolicyError(f"cluster policy: 'last_count' must be an integer in 1..{k - 1}")
    room = doc.get("room", False)
    if not isinstance(room, bool):
        raise PolicyError(f"cluster policy: 'room' must be true or false, got {room!r}")
    return dict(data, last_count=last, room=room)


def features_of(last_count, room: bool) -> int:
    """nav_policy_data_t.features of a policy with these properties."""
    return (FEATURE_LAST if last_count is not None else 0) | (FEATURE_ROOM if room else 0)


def policy_crc32(
    version: int, features: int, last_count: int, lo, hi, offset, scale, means, velocities
) -> int:
    """CRC-32 over version, features, count, last_count (uint32 LE) and the float32 data (LE), as
    nav_policy.c's nav_policy_data_crc does."""
    means = np.asarray(means, dtype=np.float32).reshape(-1, 3)
    data = struct.pack("<IIII", version, features, len(means), last_count)
    for arr in (lo, hi, offset, scale, means.ravel(), velocities):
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
    """The lookup. `lo`, `hi` default to no clamp (float32's whole range); `last_count` K_last:
    the first K_last clusters serve the destination's leg, the rest the legs before (None: one set
    for every leg); `room`: h is read against the leg's room."""

    def __init__(
        self,
        offset,
        scale,
        means,
        velocities,
        spec: str = "clusters",
        goal_distance: str = "waypoint",
        lo=None,
        hi=None,
        last_count: int | None = None,
        room: bool = False,
    ):
        self.offset = np.asarray(offset, dtype=np.float32)
        self.scale = np.asarray(scale, dtype=np.float32)
        self.means = np.asarray(means, dtype=np.float32)
        self.velocities = np.asarray(velocities, dtype=np.float32)
        self.lo = np.asarray(_UNBOUNDED[0] if lo is None else lo, dtype=np.float32)
        self.hi = np.asarray(_UNBOUNDED[1] if hi is None else hi, dtype=np.float32)
        k = len(self.velocities)
        if (
            self.offset.shape != (3,)
            or self.scale.shape != (3,)
            or self.lo.shape != (3,)
            or self.hi.shape != (3,)
            or self.means.shape != (k, 3)
        ):
            raise PolicyError(
                "cluster policy: lo, hi, offset, scale must have 3 entries, means K x 3"
            )
        if k < 1 or not (np.all(np.isfinite(self.means)) and np.all(self.velocities > 0)):
            raise PolicyError("cluster policy: needs >= 1 cluster, finite means, velocities > 0")
        if not (np.all(self.lo < self.hi) and np.all(self.scale > 0)):
            raise PolicyError("cluster policy: needs lo < hi and scale > 0 in each feature")
        if last_count is not None and not 1 <= last_count < k:
            raise PolicyError(f"cluster policy: last_count must be in 1..{k - 1}, got {last_count}")
        self.last_count = last_count
        """Clusters of the destination's leg (the first ones), or None: one set for every leg."""
        self.room = bool(room)
        """It reads h against the leg's room (learning.room; runtime_py.Navigator's rooms)."""
        self.spec = spec
        self.goal_distance = goal_distance_of({"goal_distance": goal_distance})
        """What d measured where it was learned (runtime_py.features.GOAL_DISTANCES)."""
        self.seen: dict[str, tuple[float, float]] | None = None
        """The feature ranges its learned policy learned from (the file's "seen"), or None."""

    @property
    def features(self) -> int:
        """nav_policy_data_t.features."""
        return features_of(self.last_count, self.room)

    def cluster_range(self, last: bool) -> range:
        """The clusters a state heading for the destination (`last`) or a corner may look up."""
        k = len(self.velocities)
        if self.last_count is None:
            return range(k)
        return range(self.last_count) if last else range(self.last_count, k)

    def normalized(self, X: np.ndarray) -> np.ndarray:
        """States (n x 3, any float) as the lookup normalizes them: float32, clamped, scaled."""
        x = np.minimum(np.maximum(np.asarray(X, dtype=np.float32), self.lo), self.hi)
        return (x - self.offset) * self.scale

    def nearest(self, d: float, phi: float, h: float, last: bool = True) -> int:
        n = self.normalized(np.array([d, phi, h], dtype=np.float32))
        r = self.cluster_range(last)
        diff = n[None, :] - self.means[r.start : r.stop]
        diff[:, 1] = wrapped_size(diff[:, 1], TWO_PI_F32 * self.scale[1])
        sq = diff * diff
        dist = (sq[:, 0] + sq[:, 1]) + sq[:, 2]  # the C loop's summation order
        return r.start + int(np.argmin(dist))

    def __call__(self, f: Features) -> float:
        return float(self.velocities[self.nearest(f.d, f.phi, f.h, f.last)])

    @classmethod
    def load(cls, path: str | Path) -> "ClusterPolicy":
        doc = load_artifact(path, CLUSTER_FORMAT, CLUSTER_VERSION)
        try:
            policy = cls(
                spec=f"clusters:{path}", goal_distance=goal_distance_of(doc), **cluster_data(doc)
            )
            policy.seen = check_seen(doc.get("seen"))
            return policy
        except PolicyError as e:
            raise PolicyError(f"{path}: {e}") from None
