"""Sarsa(lambda) on a linear RBF Q-function (sec. 3.2-3.4).

Q(s, a) = W[a] . phi(s) with normalized RBF activations phi (sum 1).

Traces: *replacing*, generalized to continuous features as e[a] <- max(gamma lambda e[a], phi(s))
for the taken action a (the other actions' traces only decay). Why: the robot sits in nearly the
same (d, phi, h) for many consecutive ticks (standing at a wall, driving slowly); accumulating
traces would then sum to up to 1/(1 - gamma lambda) = 5.1 per feature and multiply the effective
step size by that, which with alpha = 0.2 overshoots. Replacing traces keep every trace <= 1 and so
the step per feature <= alpha; they were also the recommendation of the paper's era (Singh & Sutton
1996; Sutton & Barto 1998, sec. 7.8).

`learning.traces = "true_online"` is the other kind: true online Sarsa(lambda) (van Seijen and
Sutton 2014; Sutton and Barto 2018, sec. 12.8) with dutch traces,
e <- gamma lambda e + (1 - alpha gamma lambda e[a].phi) phi in the taken action's block, and a
correction term that makes the weights after each step equal to those of the forward view
(lambda-return) on the data seen so far. Repeated visits pile up less than with accumulating
traces: the (1 - alpha gamma lambda e.phi) factor shrinks each increment by what the trace already
holds along phi. `make iterates-grid` measures the two kinds against each other (docs/choices.md).

Exploration: epsilon-greedy; with probability epsilon a non-greedy action, uniformly (sec. 3.2);
ties between greedy actions are broken at random.
"""

import numpy as np

from blurnav.runtime_py.rbf import RBFGrid
from blurnav.trainer.params import LearningParams

__all__ = ["SarsaLambda", "sarsa_update_loop", "true_online_update_loop"]


class SarsaLambda:
    def __init__(self, grid: RBFGrid, n_actions: int, params: LearningParams, weights=None):
        self.grid, self.n_actions, self.p = grid, n_actions, params
        shape = (n_actions, grid.n_features)
        if weights is None:
            # activations sum to 1, so W = c everywhere means Q = c in every state
            self.W = np.full(shape, params.initial_q)
        else:
            self.W = np.array(weights, dtype=float)
        if self.W.shape != shape:
            raise ValueError(f"weights have shape {self.W.shape}, expected {shape}")
        self.e = np.zeros(shape)
        self.q_old = 0.0  # true online: Q(s', a') of the previous step, 0 at an episode start

    def features(self, obs) -> np.ndarray:
        last = len(obs) < 4 or bool(obs[3])  # (d, phi, h[, last]): see BlurNavEnv
        return self.grid.features(float(obs[0]), float(obs[1]), float(obs[2]), last)

    def act(self, phi: np.ndarray, rng: np.random.Generator, epsilon: float) -> int:
        # Q over a handful of actions: Python floats and lists, not numpy reductions; a random
        # pick is rng.integers(0, n) into the candidates, the draw rng.choice makes for them
        q = (self.W @ phi).tolist()
        if any(v != v for v in q):
            raise FloatingPointError(f"Q values are not numbers: {q}")
        q_max = max(q)
        best = [a for a, v in enumerate(q) if v == q_max]
        greedy = best[0] if len(best) == 1 else best[int(rng.integers(0, len(best)))]
        if epsilon > 0.0 and self.n_actions > 1 and rng.random() < epsilon:
            others = [a for a in range(self.n_actions) if a != greedy]
            return others[int(rng.integers(0, len(others)))]
        return greedy

    def reset_traces(self) -> None:
        self.e[:] = 0.0
        self.q_old = 0.0

    def update(self, phi, a: int, r: float, phi_next, a_next: int | None) -> float:
        """One Sarsa(lambda) step for (s, a, r, s', a'); a_next None at a terminal s'.

        e <- gamma lambda e;  e[a] <- max(e[a], phi)
        delta = r + gamma Q(s', a') - Q(s, a)   (r - Q(s, a) at a terminal)
        W <- W + alpha delta e
        Returns delta. With true online traces see `_update_true_online`.
        """
        if self.p.traces == "true_online":
            return self._update_true_online(phi, a, r, phi_next, a_next)
        p = self.p
        self.e *= p.gamma * p.lambda_
        np.maximum(self.e[a], phi, out=self.e[a])
        delta = r - self.W[a] @ phi
        if a_next is not None:
            delta += p.gamma * (self.W[a_next] @ phi_next)
        self.W += p.alpha * delta * self.e
        return float(delta)

    def _update_true_online(self, phi, a: int, r: float, phi_next, a_next: int | None) -> float:
        """True online Sarsa(lambda), x = phi in the block of a:

        q = Q(s, a);  q' = Q(s', a') (0 at a terminal);  delta = r + gamma q' - q
        e <- gamma lambda e + (1 - alpha gamma lambda e[a].phi) x
        W <- W + alpha (delta + q - q_old) e - alpha (q - q_old) x;  q_old <- q'
        """
        p = self.p
        gl = p.gamma * p.lambda_
        q = float(self.W[a] @ phi)
        q_next = float(self.W[a_next] @ phi_next) if a_next is not None else 0.0
        delta = r + p.gamma * q_next - q
        dutch = 1.0 - p.alpha * gl * float(self.e[a] @ phi)
        self.e *= gl
        self.e[a] += dutch * phi
        self.W += p.alpha * (delta + q - self.q_old) * self.e
        self.W[a] -= p.alpha * (q - self.q_old) * phi
        self.q_old = q_next
        return delta


def _loop_dot(u, v) -> float:
    total = 0.0
    for j in range(len(v)):
        total += u[j] * v[j]
    return total


def _loop_q(W, phi, a, phi_next, a_next) -> tuple[float, float]:
    """Q(s, a) and Q(s', a') (0 at a terminal, a_next None), one product at a time."""
    return _loop_dot(W[a], phi), (_loop_dot(W[a_next], phi_next) if a_next is not None else 0.0)


def sarsa_update_loop(W, e, phi, a, r, phi_next, a_next, alpha, gamma, lam) -> float:
    """The same update as SarsaLambda.update, one weight at a time: the obviously-right reference
    the vectorized version is tested against. Updates W and e in place."""
    n_actions, n = len(W), len(phi)
    q_sa, q_next = _loop_q(W, phi, a, phi_next, a_next)
    for i in range(n_actions):
        for j in range(n):
            e[i][j] = gamma * lam * e[i][j]
            if i == a and phi[j] > e[i][j]:
                e[i][j] = phi[j]
    delta = r + (gamma * q_next if a_next is not None else 0.0) - q_sa
    for i in range(n_actions):
        for j in range(n):
            W[i][j] += alpha * delta * e[i][j]
    return delta


def true_online_update_loop(W, e, q_old, phi, a, r, phi_next, a_next, alpha, gamma, lam):
    """SarsaLambda's true online update, one weight at a time (the reference of the tests).
    Updates W and e in place; returns (delta, the next q_old)."""
    n_actions, n = len(W), len(phi)
    q, q_next = _loop_q(W, phi, a, phi_next, a_next)
    delta = r + gamma * q_next - q
    e_dot_x = _loop_dot(e[a], phi)
    for i in range(n_actions):
        for j in range(n):
            x = phi[j] if i == a else 0.0
            e[i][j] = gamma * lam * e[i][j] + (1.0 - alpha * gamma * lam * e_dot_x) * x
    for i in range(n_actions):
        for j in range(n):
            x = phi[j] if i == a else 0.0
            W[i][j] += alpha * (delta + q - q_old) * e[i][j] - alpha * (q - q_old) * x
    return delta, q_next
