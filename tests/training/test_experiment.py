"""Expert vs newbie (seed Table 3) on a short budget: shape, pairing and the choice-matters map rule."""

from __future__ import annotations

from agent.decision.qtable import QTable
from tools import experiments, training


def test_experiment_maps_are_lesson_6_scenarios_where_the_choice_matters():
    m = experiments.experiment_map(experiments.LEVELS[0], 0)
    assert m.spec.fire_config() == training.lesson_spec(6).fire_config()
    assert len(m.placement.fires) == experiments.LEVELS[0].fires
    assert experiments.choice_spread(m) >= experiments.CHOICE_SPREAD
    again = experiments.experiment_map(experiments.LEVELS[0], 0)
    assert again.placement == m.placement


def test_expert_vs_newbie_runs_every_learner_and_leaves_the_expert_untouched():
    expert = QTable.zeros()
    expert.values[:, 1] = -1.0
    before = expert.values.copy()
    rule = training.Convergence(window=2, patience=10**9, band=0.0, max_episodes=6)
    res = experiments.expert_vs_newbie(0, expert=expert, rule=rule, levels=(experiments.LEVELS[0],))
    assert (expert.values == before).all()
    (level,) = res.levels
    assert [r.learner for r in level.runs] == ["expert", "newbie", "newbie-same-epsilon"]
    for r in level.runs:
        assert len(r.result.episodes) == 6
    assert level.run("newbie").epsilon == 1.0 and level.run("expert").epsilon == 0.5
    assert "| easy |" in res.markdown()


def test_convergence_is_the_first_checkpoint_from_which_the_greedy_score_stays_at_the_target():
    band = experiments.BAND * 2.0
    rising = [(0, 0.0), (10, 0.5), (20, 2.0), (30, 2.0 - band / 2), (40, 2.0)]
    assert experiments.checkpoint_of_convergence(rising, 2.0) == 20
    assert experiments.checkpoint_of_convergence([(e, 0.0) for e in range(0, 50, 10)], 2.0) is None  # flat, failing
    dip = [(0, 2.0), (10, 2.0), (20, 2.0 - 2 * band), (30, 2.0), (40, 2.0)]
    assert experiments.checkpoint_of_convergence(dip, 2.0) == 30
    assert experiments.checkpoint_of_convergence([(0, 2.0), (10, 2.0)], 2.0) == 0  # good from the start


def test_greedy_checkpoints_do_not_change_training_and_are_deterministic():
    rule = training.Convergence(window=2, patience=10**9, band=0.0, max_episodes=experiments.CHECK_EVERY)
    a = experiments.expert_vs_newbie(0, expert=QTable.zeros(), rule=rule, levels=(experiments.LEVELS[0],))
    b = experiments.expert_vs_newbie(0, expert=QTable.zeros(), rule=rule, levels=(experiments.LEVELS[0],))
    ra, rb = a.levels[0].run("newbie-same-epsilon"), b.levels[0].run("newbie-same-epsilon")
    assert [c[0] for c in ra.checkpoints] == [0, experiments.CHECK_EVERY]
    assert ra.checkpoints == rb.checkpoints and ra.scores == rb.scores
    # The expert here is a zero table with the same ε and seeds as newbie-same-epsilon: identical learning.
    assert a.levels[0].run("expert").scores == ra.scores
