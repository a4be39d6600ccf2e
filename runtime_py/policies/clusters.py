"""The compressed policy (sec. 4): the nearest cluster mean in normalized (d, phi, h) -> v_target.

Computed in float32 exactly as the C lookup does (runtime_c/src/nav_policy.c), so both pick the same
cluster: n_i = (x_i - offset_i) * scale_i, dist^2 = sum_i (n_i - m_ji)^2 summed in the order
d, phi, h, the first smallest distance wins.
"""

from pathlib import Path

import numpy as np

from blurnav.runtime_py.features import Features
from blurnav.runtime_py.policies.artifact import load_artifact
from blurnav.runtime_py.policies.base import PolicyError

__all__ = ["CLUSTER_FORMAT", "CLUSTER_VERSION", "ClusterPolicy"]

CLUSTER_FORMAT = "blurnav-cluster-policy"
CLUSTER_VERSION = 1


class ClusterPolicy:
    def __init__(self, offset, scale, means, velocities, spec: str = "clusters"):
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

    def nearest(self, d: float, phi: float, h: float) -> int:
        x = np.array([d, phi, h], dtype=np.float32)
        n = (x - self.offset) * self.scale
        diff = n[None, :] - self.means
        sq = diff * diff
        dist = (sq[:, 0] + sq[:, 1]) + sq[:, 2]  # the C loop's summation order
        return int(np.argmin(dist))

    def __call__(self, f: Features) -> float:
        return float(self.velocities[self.nearest(f.d, f.phi, f.h)])

    @classmethod
    def load(cls, path: str | Path) -> "ClusterPolicy":
        doc = load_artifact(path, CLUSTER_FORMAT, CLUSTER_VERSION)
        try:
            return cls(
                doc["offset"], doc["scale"], doc["means"], doc["velocities"], f"clusters:{path}"
            )
        except (KeyError, TypeError, ValueError) as e:
            raise PolicyError(f"{path}: malformed cluster policy ({e})") from None
