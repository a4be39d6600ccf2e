"""The learned policy: greedy action of the RBF Q-function stored in a policy artifact."""

from pathlib import Path

import numpy as np

from blurnav.runtime_py.features import Features, check_goal_distance
from blurnav.runtime_py.policies.artifact import load_artifact
from blurnav.runtime_py.policies.base import PolicyError, check_seen
from blurnav.runtime_py.rbf import RBFGrid

__all__ = ["LEARNED_FORMAT", "LEARNED_VERSION", "LearnedPolicy"]

LEARNED_FORMAT = "blurnav-learned-policy"
LEARNED_VERSION = 1


class LearnedPolicy:
    """v_target = actions[argmax_a W[a] . phi(d, phi, h)]; ties go to the first action."""

    def __init__(
        self,
        grid: RBFGrid,
        weights: np.ndarray,
        actions,
        spec: str = "learned",
        goal_distance: str = "waypoint",
        room: bool = False,
    ):
        try:
            self.goal_distance = check_goal_distance(goal_distance)
        except ValueError as e:
            raise PolicyError(str(e)) from None
        """What its d measured while it learned (runtime_py.features.GOAL_DISTANCES)."""
        if not isinstance(room, bool):
            raise PolicyError(f"rbf.room must be true or false, got {room!r}")
        self.room = room
        """It learned h relative to the room (learning.room; runtime_py.Navigator's rooms)."""
        self.grid = grid
        raw = np.asarray(weights, dtype=object)
        if raw.dtype == object and not all(
            isinstance(v, int | float) and not isinstance(v, bool) for v in raw.ravel()
        ):
            raise PolicyError("weights must be numbers")
        self.weights = np.asarray(weights, dtype=float)
        if not np.isfinite(self.weights).all():
            raise PolicyError("weights must be finite")
        if not all(isinstance(a, int | float) and not isinstance(a, bool) for a in actions):
            raise PolicyError("actions must be numbers")
        self.actions = tuple(float(a) for a in actions)
        if not all(np.isfinite(self.actions)):
            raise PolicyError("actions must be finite")
        if self.weights.shape != (len(self.actions), grid.n_features):
            raise PolicyError(
                f"weights have shape {self.weights.shape}, expected "
                f"({len(self.actions)}, {grid.n_features})"
            )
        self.spec = spec
        self.seen: dict[str, tuple[float, float]] | None = None
        """The range of each feature in the states it learned from (its file's "seen"), or
        None where the file does not say."""

    def q(self, f: Features) -> np.ndarray:
        return self.weights @ self.grid.features(f.d, f.phi, f.h, f.last)

    def __call__(self, f: Features) -> float:
        return self.actions[int(np.argmax(self.q(f)))]

    @classmethod
    def load(cls, path: str | Path) -> "LearnedPolicy":
        doc = load_artifact(path, LEARNED_FORMAT, LEARNED_VERSION)
        try:
            r = doc["rbf"]
            grid = RBFGrid(
                tuple(r["counts"]),
                tuple(r["d_range"]),
                tuple(r["h_range"]),
                r["width"],
                r.get("last_leg", False),  # absent: the state (d, phi, h) alone
            )
            goal = r.get("goal_distance", "waypoint")  # absent: eq. 7's, as before it existed
            room = r.get("room", False)  # absent: eq. 9's h
            policy = cls(grid, doc["weights"], doc["actions"], f"learned:{path}", goal, room)
            policy.seen = check_seen(doc.get("seen"))
            return policy
        except PolicyError as e:
            raise PolicyError(f"{path}: malformed learned policy ({e})") from None
        except (KeyError, TypeError, ValueError, IndexError) as e:
            what = f"missing key {e}" if isinstance(e, KeyError) else str(e)
            raise PolicyError(f"{path}: malformed learned policy ({what})") from None
