"""SARSA eq. (1), ε-greedy selection frequencies and the ε schedule."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.decision.features import NUM_ACTIONS, NUM_STATES
from agent.decision.qtable import QTable
from agent.decision.sarsa import Sarsa

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
unit = st.floats(min_value=0.0, max_value=1.0)
states = st.integers(0, NUM_STATES - 1)
actions = st.integers(0, NUM_ACTIONS - 1)


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), s=states, a=actions, r=finite, s2=states, a2=actions,
       alpha=unit, gamma=unit, terminal=st.booleans())
def test_update_equals_equation_1(seed, s, a, r, s2, a2, alpha, gamma, terminal):
    rng = np.random.default_rng(seed)
    table = QTable(rng.normal(scale=100.0, size=(NUM_STATES, NUM_ACTIONS)))
    before = table.values.copy()
    learner = Sarsa(table, alpha=alpha, gamma=gamma, epsilon=0.0)
    td = learner.update(s, a, r, s2, a2, terminal=terminal)
    bootstrap = 0.0 if terminal else gamma * before[s2, a2]
    expected_td = r + bootstrap - before[s, a]
    expected = before[s, a] + alpha * expected_td
    assert td == pytest.approx(expected_td, rel=1e-12, abs=1e-9)
    assert table.values[s, a] == pytest.approx(expected, rel=1e-12, abs=1e-9)
    changed = np.ones_like(before, dtype=bool)
    changed[s, a] = False
    assert np.array_equal(table.values[changed], before[changed])  # nothing else moves
    assert learner.updates == 1


def test_update_uses_paper_defaults():
    table = QTable.zeros()
    table.values[7, 2] = 10.0
    learner = Sarsa(table, rng=np.random.default_rng(0))
    assert (learner.alpha, learner.gamma, learner.epsilon) == (0.7, 0.5, 1.0)
    learner.update(3, 1, -4.0, 7, 2)
    assert table.values[3, 1] == pytest.approx(0.7 * (-4.0 + 0.5 * 10.0))


def test_non_terminal_update_needs_next_pair_and_valid_indices():
    learner = Sarsa(QTable.zeros(), epsilon=0.0)
    with pytest.raises(ValueError, match="s_next"):
        learner.update(0, 0, -1.0, None, None)
    with pytest.raises(ValueError):
        learner.update(270, 0, -1.0, 0, 0)
    with pytest.raises(ValueError):
        learner.update(0, 4, -1.0, 0, 0)


def test_exploration_needs_a_seeded_generator():
    with pytest.raises(ValueError, match="Generator"):
        Sarsa(QTable.zeros(), epsilon=0.5)
    with pytest.raises(ValueError, match="alpha"):
        Sarsa(QTable.zeros(), alpha=1.5, epsilon=0.0)


@pytest.mark.parametrize("epsilon", [0.0, 0.1, 0.5, 0.9, 1.0])
def test_epsilon_greedy_picks_greedy_with_probability_1_minus_eps_plus_eps_over_4(epsilon):
    table = QTable.zeros()
    state, greedy = 42, 2
    table.values[state] = [-1.0, 0.5, 3.0, 1.0]
    learner = Sarsa(table, epsilon=epsilon, rng=np.random.default_rng(12345))
    n = 20000
    picks = np.array([learner.select(state) for _ in range(n)])
    counts = np.bincount(picks, minlength=NUM_ACTIONS)
    p_greedy = 1 - epsilon + epsilon / 4
    p_other = epsilon / 4
    # Binomial bound: 5 standard deviations (a false failure ~ 1 in 3 million); exact at p in {0, 1}.
    for action, p in enumerate([p_other, p_other, p_greedy, p_other]):
        sd = math.sqrt(p * (1 - p) / n)
        assert abs(counts[action] / n - p) <= 5 * sd + 1e-12, (action, counts)
    assert counts.sum() == n and greedy == int(np.argmax(table.values[state]))


def test_greedy_tie_goes_to_lowest_action_index():
    table = QTable.zeros()
    table.values[5] = [0.0, 2.0, 2.0, 2.0]
    learner = Sarsa(table, epsilon=0.0)
    assert learner.select(5) == 1
    assert learner.select(6) == table.default_action  # never updated: the default action, not index 0
    table.values[7] = [-1.0, -1.0, 0.0, 0.0]
    table.visits[7] = [1, 1, 1, 1]  # all known: a tie of known actions still goes to the lowest index
    assert learner.select(7) == 2


def test_epsilon_decays_by_0_9_per_episode_with_floor():
    table = QTable.zeros()
    learner = Sarsa(table, epsilon=1.0, rng=np.random.default_rng(0), epsilon_floor=0.5)
    assert learner.decay_epsilon() == pytest.approx(0.9)
    assert learner.decay_epsilon() == pytest.approx(0.81)
    for _ in range(20):
        learner.decay_epsilon()
    assert learner.epsilon == 0.5 and learner.episodes == 22
    assert table.epsilon.current == 0.5 and table.epsilon.decay == 0.9 and table.epsilon.initial == 1.0
    unfloored = Sarsa(QTable.zeros(), epsilon=1.0, rng=np.random.default_rng(0))
    for _ in range(3):
        unfloored.decay_epsilon()
    assert unfloored.epsilon == pytest.approx(0.729)


def test_resume_continues_the_stored_schedule():
    table = QTable.zeros()
    learner = Sarsa(table, alpha=0.3, gamma=0.8, epsilon=1.0, rng=np.random.default_rng(0))
    learner.decay_epsilon()
    again = Sarsa.resume(table, np.random.default_rng(1))
    assert (again.alpha, again.gamma) == (0.3, 0.8)
    assert again.epsilon == pytest.approx(0.9) and table.epsilon.initial == 1.0


def test_updates_count_visits_and_average_early_takes_the_running_mean():
    table = QTable.zeros()
    learner = Sarsa(table, alpha=0.1, epsilon=0.0, average_early=True)
    for r in (-10.0, -20.0, -30.0):
        learner.update(4, 2, r, None, None, terminal=True)
    assert table.visits[4, 2] == 3 and table.visits.sum() == 3
    assert table.values[4, 2] == pytest.approx(-20.0)  # steps 1, 1/2, 1/3: the mean of the targets
    plain = QTable.zeros()
    Sarsa(plain, alpha=0.1, epsilon=0.0).update(4, 2, -10.0, None, None, terminal=True)
    assert plain.values[4, 2] == pytest.approx(-1.0)  # eq. (1) with a constant α
