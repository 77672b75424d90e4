"""Training improves play: a table trained by the curriculum beats the zero table it started from on
held-out generated cases, beyond noise (a paired 95 % t-interval that excludes 0).

Both tables are the seed's zero table (`experiments.newbie_table`: every state plays the first action until it
learns), so the gain is what SARSA learnt, not the curriculum tables' stated default action. Kept short: the
two lessons with the kernel's limits (5 and 6), at most 48 episodes each, then 40 held-out cases of
`heldout-4fires` (a new generated city per case, from evaluation's seed namespace, never trained on). Since
sim_lite plays the live tactics (issue 12), which search, divide the work and refill where the tank fills
soonest, a weak target choice costs less and the gain is smaller beside the same noise (+0.20 [−0.09, +0.48]
on 20 cases, +0.24 [+0.03, +0.45] on 40), hence 40.
"""

from __future__ import annotations

import pytest

from tools import evaluation, experiments, training


@pytest.mark.slow
def test_a_trained_table_beats_the_zero_table_it_started_from_on_held_out_cases():
    zero = experiments.newbie_table("paper")
    trained = training.train_curriculum([5, 6], seed=0, table=zero.copy(), hyper=training.RECIPE,
                                        rule=training.Convergence(max_episodes=48)).table
    assert int(trained.visits.sum()) > 0
    family = evaluation.scenario_families()["heldout-4fires"]
    cases = evaluation.make_cases(family, 40, 2, first_seed=500)
    ours = [evaluation.run_case(c, [evaluation.QTABLE], trained)[0].score for c in cases]
    before = [evaluation.run_case(c, [evaluation.QTABLE], zero)[0].score for c in cases]
    gain = evaluation.paired_difference(ours, before)
    assert gain.lo > 0.0, f"trained − zero table {gain.mean:+.3f} [{gain.lo:+.3f}, {gain.hi:+.3f}] over {gain.n} cases"
