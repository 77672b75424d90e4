"""SARSA (seed §4.3, eq. 1) with ε-greedy selection over a `QTable`.

    Q(s, a) ← Q(s, a) + α [r + γ Q(s′, a′) − Q(s, a)]

On a terminal transition there is no next state: the target is r alone. Every update counts one visit of
(s, a) in ``QTable.visits``. ε-greedy: with probability ε a uniformly random action (which may be the greedy
one), otherwise the greedy action (`QTable.greedy`: best known action, ties to the lowest index, the table's
default action in a state never updated); so the greedy action is picked with probability 1 − ε + ε/4.
ε is multiplied by 0.9 after each
episode (seed §5.1), never below a configurable floor. Defaults α = 0.7, γ = 0.5 (seed §5.1).

**Step size.** By default α is constant, as in eq. (1). With ``average_early=True`` the step of the n-th
update of (s, a) is ``max(α, 1/n)`` (n counted in ``QTable.visits``): the first 1/α updates take the running
mean of their targets, after that eq. (1) with α as given. Why: the table starts at 0 and every reward is
negative, so with a constant small α an entry updated once is still near 0 and beats the well-sampled
entries of the same state in the greedy choice (measured: small α then lost to every fixed strategy); the
first update taking the whole target removes that bias to the initial zero.

The learner writes its hyper-parameters and current ε into the table's metadata, so a saved table says how it
was trained and `Sarsa.resume` can continue the schedule.
"""

from __future__ import annotations

import numpy as np

from agent.decision.features import NUM_ACTIONS, NUM_STATES
from agent.decision.qtable import EpsilonSchedule, QTable

ALPHA = 0.7
GAMMA = 0.5
EPSILON_DECAY = 0.9


class Sarsa:
    def __init__(
        self,
        qtable: QTable,
        alpha: float = ALPHA,
        gamma: float = GAMMA,
        epsilon: float = 1.0,
        rng: np.random.Generator | None = None,
        epsilon_floor: float = 0.0,
        epsilon_decay: float = EPSILON_DECAY,
        average_early: bool = False,
    ) -> None:
        for name, value in (("alpha", alpha), ("gamma", gamma), ("epsilon", epsilon),
                            ("epsilon_floor", epsilon_floor), ("epsilon_decay", epsilon_decay)):
            if not 0.0 <= float(value) <= 1.0:
                raise ValueError(f"Sarsa {name} must lie in [0, 1], got {value}")
        if rng is None and epsilon > 0:
            raise ValueError("Sarsa with epsilon > 0 needs a seeded numpy.random.Generator (rng=...)")
        self.q = qtable
        self.alpha = float(alpha)
        self.gamma = float(gamma)
        self.epsilon = max(float(epsilon), float(epsilon_floor))
        self.epsilon_floor = float(epsilon_floor)
        self.epsilon_decay = float(epsilon_decay)
        self.rng = rng
        self.average_early = bool(average_early)
        self.updates = 0
        self.episodes = 0
        qtable.alpha, qtable.gamma = self.alpha, self.gamma
        qtable.epsilon = EpsilonSchedule(float(epsilon), self.epsilon_decay, self.epsilon_floor, self.epsilon)

    @staticmethod
    def resume(qtable: QTable, rng: np.random.Generator | None = None) -> Sarsa:
        """A learner continuing the table's stored α, γ and ε schedule (lesson-by-lesson training)."""
        s = qtable.epsilon
        learner = Sarsa(qtable, qtable.alpha, qtable.gamma, s.current, rng, s.floor, s.decay)
        qtable.epsilon = EpsilonSchedule(s.initial, s.decay, s.floor, learner.epsilon)
        return learner

    def select(self, state: int) -> int:
        """ε-greedy action for a state."""
        _check_state(state)
        if self.epsilon > 0 and self.rng.random() < self.epsilon:
            return int(self.rng.integers(NUM_ACTIONS))
        return self.q.greedy(state)

    def update(self, s: int, a: int, r: float, s_next: int | None, a_next: int | None,
               terminal: bool = False) -> float:
        """Apply eq. (1) to Q(s, a); returns the TD error r + γ Q(s′, a′) − Q(s, a) (no bootstrap if terminal)."""
        _check_state(s)
        _check_action(a)
        q = self.q.values
        if terminal:
            target = float(r)
        else:
            if s_next is None or a_next is None:
                raise ValueError("a non-terminal SARSA update needs s_next and a_next")
            _check_state(s_next)
            _check_action(a_next)
            target = float(r) + self.gamma * q[s_next, a_next]
        td = target - q[s, a]
        self.q.visits[s, a] += 1  # makes the entry "known" to QTable.greedy
        step = max(self.alpha, 1.0 / self.q.visits[s, a]) if self.average_early else self.alpha
        q[s, a] += step * td
        self.updates += 1
        return float(td)

    def decay_epsilon(self, factor: float | None = None) -> float:
        """End of an episode: ε ← max(floor, ε · factor) (factor defaults to 0.9). Returns the new ε."""
        f = self.epsilon_decay if factor is None else float(factor)
        self.epsilon = max(self.epsilon_floor, self.epsilon * f)
        self.episodes += 1
        self.q.epsilon.current = self.epsilon
        return self.epsilon


def _check_state(s: int) -> None:
    if not 0 <= int(s) < NUM_STATES:
        raise ValueError(f"state {s} outside 0..{NUM_STATES - 1}")


def _check_action(a: int) -> None:
    if not 0 <= int(a) < NUM_ACTIONS:
        raise ValueError(f"action {a} outside 0..{NUM_ACTIONS - 1}")
