"""Expert vs newbie (seed Table 3) on a short budget: shape, pairing and the choice-matters map rule."""

from __future__ import annotations

from agent.decision.qtable import QTable
from tools import experiments, training


def test_experiment_maps_are_lesson_6_scenarios_with_something_to_learn():
    m = experiments.experiment_map(experiments.LEVELS[0], 0)
    assert m.spec.fire_config() == training.lesson_spec(6).fire_config()
    assert len(m.placement.fires) == experiments.LEVELS[0].fires
    assert experiments.room_to_learn(m) >= experiments.CHOICE_SPREAD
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
    a = experiments.expert_vs_newbie(0, expert=experiments.newbie_table("paper"), rule=rule,
                                     levels=(experiments.LEVELS[0],))
    b = experiments.expert_vs_newbie(0, expert=experiments.newbie_table("paper"), rule=rule,
                                     levels=(experiments.LEVELS[0],))
    ra, rb = a.levels[0].run("newbie-same-epsilon"), b.levels[0].run("newbie-same-epsilon")
    assert [c[0] for c in ra.checkpoints] == [0, experiments.CHECK_EVERY]
    assert ra.checkpoints == rb.checkpoints and ra.scores == rb.scores
    # The expert here is a newbie table with the same ε and seeds as newbie-same-epsilon: identical learning.
    assert a.levels[0].run("expert").scores == ra.scores


def test_the_newbie_plays_the_first_action_everywhere_until_it_learns():
    newbie = experiments.newbie_table("paper")
    assert (newbie.values == 0).all() and not newbie.visits.any()
    assert (newbie.greedy_actions() == experiments.NEWBIE_DEFAULT_ACTION).all()
    # The curriculum's own zero table keeps its default (nearest to civilian): only the experiment's newbie is blank.
    assert (QTable.zeros().greedy_actions() != experiments.NEWBIE_DEFAULT_ACTION).all()


def _result(seed: int, converged: dict[str, int | None], start: float = 1.0) -> experiments.ExperimentResult:
    spec = training.lesson_spec(6)
    runs = []
    for who in experiments.LEARNERS:
        lesson = training.LessonResult(spec, [], None, 0.0, 0.0)
        checkpoints = [(0, start if who == "expert" else 0.5), (10, 2.0)]
        runs.append(experiments.Run(who, 0.5, lesson, checkpoints, converged[who]))
    level = experiments.LevelResult(experiments.LEVELS[0], runs)
    return experiments.ExperimentResult(seed, [level], {}, budget=150)


def test_summary_over_seeds_counts_a_never_converged_learner_as_slower_than_any():
    results = [
        _result(0, {"expert": 20, "newbie": 70, "newbie-same-epsilon": 10}, start=2.0),
        _result(1, {"expert": None, "newbie": 40, "newbie-same-epsilon": None}),
        _result(2, {"expert": 0, "newbie": None, "newbie-same-epsilon": 0}),
        _result(3, {"expert": 30, "newbie": 30, "newbie-same-epsilon": 30}),
    ]
    (s,) = experiments.summarise(results)
    assert s.seeds == [0, 1, 2, 3]
    assert s.converged["expert"] == [20, None, 0, 30]
    assert (s.expert_faster, s.expert_slower) == (2, 1)  # seed 3 is a tie
    assert s.median["expert"] == 25.0 and s.median["newbie"] == 55.0  # None counts as 151
    assert s.start["expert"] == (2.0 + 1.0 + 1.0 + 1.0) / 4 and s.start["newbie"] == 0.5
    table = experiments.summary_markdown([s], 150)
    assert "| easy | 20, >150, 0, 30 (25) |" in table and "2 / 1 of 4" in table


def test_cli_refuses_zero_seeds(capsys):
    from tools.cli import main

    assert main(["experiment", "expert-vs-newbie", "--seeds", "0"]) == 2
    assert "--seeds must be ≥ 1" in capsys.readouterr().err
