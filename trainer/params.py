"""Hyperparameters of the learner (section [learning] of the config)."""

from dataclasses import dataclass, field, replace

from blurnav.runtime_py.features import check_goal_distance

__all__ = ["LOST", "TRACES", "LearningParams"]

UNIT = {"min": 0.0, "max": 1.0}
TRACES = ("replacing", "true_online")
LOST = ("timeout", "discounted")


@dataclass(frozen=True)
class LearningParams:
    alpha: float = field(metadata={"min": 0.0, "min_open": True, "max": 1.0})
    """Step size of Sarsa(lambda), per unit of normalized activation."""
    gamma: float = field(metadata=UNIT)
    """Discount factor per policy decision, or per `discount_period` seconds when that is set."""
    lambda_: float = field(metadata=UNIT)
    """Trace decay, per decision or per `discount_period` seconds, as gamma."""
    discount_period: float = field(metadata={"min": 0.0, "max": 60.0})
    """s: gamma and lambda are per this much time, so a decision of P seconds discounts by
    gamma^(P / discount_period) and decays its traces by lambda^(P / discount_period), and the
    decision period can change without changing the problem; 0: per decision (the paper)."""
    epsilon: float = field(metadata=UNIT)
    """Exploration probability: a non-greedy action, uniformly, with probability epsilon."""
    episodes: int = field(metadata={"min": 1, "max": 10000000})
    """Learning episodes (the paper: 500)."""
    rbf_counts: tuple[int, ...] = field(metadata={"min": 2, "max": 64})
    """RBF centres along (d, phi, h)."""
    d_range: tuple[float, ...] = field(metadata={})
    """Discretization range of d, m."""
    h_range: tuple[float, ...] = field(metadata={})
    """Discretization range of h, nats."""
    rbf_width: float = field(metadata={"min": 1e-3, "max": 100.0})
    """Gaussian std in units of the grid spacing."""
    initial_q: float = field(metadata={"min": -1000.0, "max": 1000.0})
    """Initial Q of every state and action."""
    average_last: int = field(metadata={"min": 0, "max": 10000000})
    """The artifact's weights: the mean over the weights after each of the last this many
    episodes (0: the weights after the last episode)."""
    checkpoint_every: int = field(metadata={"min": 1, "max": 10000000})
    """Episodes between training checkpoints."""
    traces: str = field(metadata={})
    """Eligibility traces: "replacing" (the paper's era) or "true_online" (dutch traces of true
    online Sarsa(lambda)); trainer/sarsa.py says what each does."""
    last_leg: bool = field(metadata={})
    """The state carries whether the current waypoint is the destination (a fourth, binary
    feature beside the paper's three): the RBF grid holds one block of weights for each, so the
    corners and the goal of a mission are learned apart (runtime_py.rbf.RBFGrid.last_leg)."""
    goal_distance: str = field(metadata={})
    """The feature d: "waypoint", the distance to the current waypoint (eq. 7, the paper's), or
    "path", that distance plus the lengths of the legs still ahead after it, the distance to the
    destination along the mission's path. The steering always reads the waypoint's distance."""
    room: bool = field(metadata={})
    """The feature h counts the pose error by the room it has: the entropy with the lateral axis
    in units of the current leg's room (half the corridor's width; outdoors to the mapped edge
    plus world.lost_margin), h - ln(room / 1 m). The 2 m hallway's h is unchanged
    (blurnav.sim.scenario.leg_rooms, runtime_py.Navigator's rooms)."""
    lost: str = field(metadata={})
    """What the step that gets lost (leaves the mapped area outdoors) pays: "timeout", the -dt
    of every decision left until the timeout, undiscounted (what the evaluation counts); or
    "discounted", their sum discounted by gamma, what running out the timeout returns the
    learner (trainer.env)."""

    def per_decision(self, decision_period: float) -> "LearningParams":
        """These parameters with gamma and lambda per decision of `decision_period` seconds (the
        learner's own units): themselves when they are already per decision."""
        if self.discount_period == 0.0:
            return self
        k = decision_period / self.discount_period
        return replace(self, gamma=self.gamma**k, lambda_=self.lambda_**k, discount_period=0.0)

    def __post_init__(self):
        if self.traces not in TRACES:
            raise ValueError(f"traces must be one of {', '.join(TRACES)}, got {self.traces!r}")
        check_goal_distance(self.goal_distance)
        if self.lost not in LOST:
            raise ValueError(f"lost must be one of {', '.join(LOST)}, got {self.lost!r}")
        if len(self.rbf_counts) != 3:
            raise ValueError(f"rbf_counts must have 3 entries (d, phi, h), got {self.rbf_counts}")
        for name in ("d_range", "h_range"):
            lo_hi = getattr(self, name)
            if len(lo_hi) != 2 or not lo_hi[1] > lo_hi[0]:
                raise ValueError(f"{name} must be [low, high] with high > low, got {list(lo_hi)}")
