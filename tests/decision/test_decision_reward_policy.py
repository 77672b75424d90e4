"""Reward parts (seed §4.2) and the learning QPolicy on hand-built views."""

from __future__ import annotations

import numpy as np
import pytest
from decision_views import grid_static, make_view

from agent.decision import (
    FeatureBins,
    QPolicy,
    QTable,
    QTableError,
    Sarsa,
    Strategy,
    compute_features,
    state_index,
    step_reward,
)
from agent.decision.actions import choose_target
from agent.fireview import (
    BURNING,
    BURNT_OUT,
    HEATING,
    INFERNO,
    MINOR_DAMAGE,
    MODERATE_DAMAGE,
    SEVERE_DAMAGE,
    UNBURNT,
    WATER_DAMAGE,
)


def test_reward_parts_per_fieryness_code_and_civilian():
    static = grid_static(3, 4)
    codes = [UNBURNT, HEATING, BURNING, INFERNO, WATER_DAMAGE, WATER_DAMAGE,
             MINOR_DAMAGE, MODERATE_DAMAGE, SEVERE_DAMAGE, BURNT_OUT, BURNT_OUT, BURNT_OUT]
    view = make_view(static, codes, civilians=[(0, 0, 10000), (0, 0, 7500), (0, 0, 0), (0, 0, 9000)])
    parts = step_reward(view)
    assert parts.water_damage == -2.0  # 2 × −1
    assert parts.fiery == -6.0  # 3 × −2
    assert parts.burnt_out == -9.0  # 3 × −3
    assert parts.civilians == pytest.approx(-(2.5 + 10.0 + 1.0))  # −1 per 1000 HP lost; dead = −10
    assert parts.total == pytest.approx(-2 - 6 - 9 - 13.5)
    assert set(parts.to_json()) == {"water_damage", "fiery", "burnt_out", "civilians", "total"}


def test_reward_of_a_quiet_city_is_zero():
    static = grid_static(2, 2)
    parts = step_reward(make_view(static, [UNBURNT, MINOR_DAMAGE, MODERATE_DAMAGE, SEVERE_DAMAGE],
                                  civilians=[(0, 0, 10000)]))
    assert parts.total == 0.0 and parts.civilians == 0.0


# --- QPolicy --------------------------------------------------------------------------------------------------

def _fire_views(static):
    """A short episode: a fire grows, then is put out."""
    return [
        make_view(static, {12: BURNING}, temperature={12: 200.0}, time=1),
        make_view(static, {12: BURNING, 13: HEATING}, temperature={12: 300.0, 13: 60.0}, time=2),
        make_view(static, {12: INFERNO, 13: BURNING, 7: HEATING}, temperature={12: 500.0, 13: 200.0, 7: 50.0},
                  time=3),
        make_view(static, {12: WATER_DAMAGE, 13: MINOR_DAMAGE, 7: WATER_DAMAGE}, time=4),
    ]


def test_greedy_policy_follows_the_table_and_never_changes_it():
    static = grid_static(5, 5)
    table = QTable.zeros()
    view = _fire_views(static)[1]
    s = state_index(compute_features(view, 0, table.bins))
    table.values[s] = [0.0, 0.0, 0.0, 1.0]
    before = table.values.copy()
    policy = QPolicy(table)
    assert isinstance(policy, Strategy)
    assert policy.choose(view, 0) == choose_target(view, 0, "extinguish_nearest_to_me")
    assert policy.last_state(900) == s and policy.last_action(900) == 3
    assert np.array_equal(table.values, before) and policy.updates == 0


def test_learning_policy_updates_the_table_by_equation_1():
    static = grid_static(5, 5)
    views = _fire_views(static)
    table = QTable.zeros()
    learner = Sarsa(table, epsilon=0.0)  # greedy: every new state is unvisited -> the table's default action
    d = table.default_action
    policy = QPolicy(table, learner=learner)
    states = [state_index(compute_features(v, 0, table.bins)) for v in views[:3]]

    policy.choose(views[0], 0)
    assert policy.updates == 0 and not table.values.any()  # first decision: nothing to update yet
    policy.choose(views[1], 0)
    r1 = step_reward(views[1]).total
    assert policy.updates == 1
    assert table.values[states[0], d] == pytest.approx(0.7 * (r1 + 0.5 * 0.0 - 0.0))
    assert len(set(states)) == 3  # the fire grows: volume low -> medium -> high
    policy.choose(views[2], 0)
    r2 = step_reward(views[2]).total
    assert table.values[states[1], d] == pytest.approx(0.7 * (r2 + 0.5 * 0.0))
    # The fire is out: the pending transition closes as terminal, and nothing is chosen.
    before = table.values[states[2], d]
    assert policy.choose(views[3], 0) is None
    r3 = step_reward(views[3]).total
    assert policy.updates == 3
    assert table.values[states[2], d] == pytest.approx(before + 0.7 * (r3 - before))
    assert policy.last_state(900) is None
    # Nothing left to close at the episode's end, but ε still decays.
    assert policy.end_episode(views[3]) == 0 and learner.episodes == 1


def test_end_episode_closes_pending_transitions_and_decays_epsilon():
    static = grid_static(5, 5)
    views = _fire_views(static)
    table = QTable.zeros()
    learner = Sarsa(table, epsilon=1.0, rng=np.random.default_rng(3))
    policy = QPolicy(table, learner=learner)
    # Two brigades share the table; both decide on the first two views.
    for v in views[:2]:
        for me in range(2):
            policy.choose(make_view(static, v.fieryness, brigades=[(0, 0, 15000), (50000, 0, 9000)]), me)
    assert policy.updates == 2
    done = policy.end_episode(views[2])
    assert done == 2 and policy.updates == 4
    assert learner.epsilon == pytest.approx(0.9) and table.epsilon.current == pytest.approx(0.9)
    assert np.count_nonzero(table.values) >= 1


def test_observed_steps_add_to_the_next_transition_reward():
    static = grid_static(5, 5)
    views = _fire_views(static)
    table = QTable.zeros()
    policy = QPolicy(table, learner=Sarsa(table, epsilon=0.0, gamma=0.0))
    s0 = state_index(compute_features(views[0], 0, table.bins))
    policy.choose(views[0], 0)
    policy.observe(views[1], 0)  # e.g. the brigade was refilling
    policy.choose(views[2], 0)
    expected = step_reward(views[1]).total + step_reward(views[2]).total
    assert table.values[s0, table.default_action] == pytest.approx(0.7 * expected)


def test_policy_rejects_bins_or_learner_of_another_table():
    table = QTable.zeros()
    with pytest.raises(QTableError, match="bins"):
        QPolicy(table, bins=FeatureBins(center_edges=(0.2, 0.3)))
    with pytest.raises(ValueError, match="same QTable"):
        QPolicy(table, learner=Sarsa(QTable.zeros(), epsilon=0.0))


def test_reward_readings_weigh_civilians_and_building_area():
    from agent.decision.reward import READINGS, reward_reading

    static = grid_static(2, 2)
    static.ground_area[:] = [100.0, 100.0, 100.0, 500.0]  # building 3 holds 5/8 of the floor area
    view = make_view(static, [BURNT_OUT, UNBURNT, UNBURNT, BURNT_OUT], civilians=[(0, 0, 7500)])
    paper = step_reward(view, READINGS["paper"])
    assert paper == step_reward(view)  # the default reading is the paper's
    assert paper.civilians == pytest.approx(-2.5)
    assert step_reward(view, reward_reading("paper-hp")).civilians == pytest.approx(-250.0)  # seed HP units
    area = step_reward(view, reward_reading("area"))
    assert area.burnt_out == pytest.approx(-3.0 * 4 * (100 + 500) / 800)  # N · area share, mean weight 1
    assert paper.burnt_out == -6.0
    with pytest.raises(ValueError, match="unknown reward reading"):
        reward_reading("nope")


def test_learning_uses_the_tables_reward_reading():
    static = grid_static(5, 5)
    views = _fire_views(static)
    table = QTable.zeros(reward="paper-hp")
    from agent.decision.reward import reward_reading

    policy = QPolicy(table, learner=Sarsa(table, epsilon=0.0, gamma=0.0))
    s0 = state_index(compute_features(views[0], 0, table.bins))
    policy.choose(views[0], 0)
    policy.choose(views[1], 0)
    expected = step_reward(views[1], reward_reading("paper-hp")).total
    assert table.values[s0, table.default_action] == pytest.approx(0.7 * expected)
