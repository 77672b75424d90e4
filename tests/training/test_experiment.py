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


def test_episode_of_convergence_needs_the_curve_to_stay_at_the_target():
    w = experiments.WINDOW
    rising = [0.0] * 10 + [2.0] * 30
    at = experiments.episode_of_convergence(rising, 2.0)
    assert at is not None and 10 < at <= 10 + w
    assert experiments.episode_of_convergence([0.0] * 40, 2.0) is None  # flat but failing: not converged
    dip = [2.0] * 20 + [0.0] * 3 + [2.0] * 20
    assert experiments.episode_of_convergence(dip, 2.0) > 23
