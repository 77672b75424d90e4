"""Legacy and RSL21 scores (SIMULATION.md §5) on hand-built states."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_lite.score import BUILDING_FACTOR, Scorer, civilian_score


def test_building_factors_are_the_score_cfg_values() -> None:
    np.testing.assert_allclose(BUILDING_FACTOR, [1.0, 0.66, 0.33, 0.0, 0.90, 0.75, 0.5, 0.25, 0.0])


def test_legacy_and_rsl21_on_a_hand_built_state() -> None:
    # buildings: total areas 100, 200, 300, 400 (importance 1, 1, 1, 2); codes 0, 4, 8, 2
    scorer = Scorer(np.array([100, 200, 300, 400]), np.array([1, 1, 1, 2]))
    fier = np.array([0, 4, 8, 2])
    b = (100 * 1.0 + 200 * 0.9 + 300 * 0.0 + 800 * 0.33) / (100 + 200 + 300 + 800)
    assert scorer.building_ratio(fier) == pytest.approx(b)
    hp = np.array([10000, 5000, 0, 2500])  # N = 4, A = 3, H = 17500 / 40000
    s = scorer.score(fier, hp)
    h = 17500 / 40000
    assert (s.alive, s.n_civilians) == (3, 4)
    assert s.health == pytest.approx(h)
    assert s.legacy == pytest.approx((3 + h) * math.sqrt(b))
    assert s.rsl21 == pytest.approx(3 * math.exp(-5 * (1 - h)))
    assert s.civilian_term == pytest.approx(3 + h) and s.building_term == pytest.approx(math.sqrt(b))


def test_limits() -> None:
    scorer = Scorer(np.array([50, 70]), np.array([1, 1]))
    perfect = scorer.score(np.array([0, 0]), np.full(5, 10000))
    assert perfect.legacy == pytest.approx(6.0) and perfect.rsl21 == pytest.approx(5.0)  # N+1 and N
    burnt = scorer.score(np.array([8, 3]), np.full(5, 10000))
    assert burnt.legacy == 0.0 and burnt.rsl21 == pytest.approx(5.0)  # RSL21 ignores buildings
    dead = scorer.score(np.array([0, 0]), np.zeros(5, dtype=int))
    assert dead.legacy == 0.0 and dead.rsl21 == 0.0


def test_no_civilians_scores_zero_but_keeps_the_building_term() -> None:
    s = civilian_score(np.zeros(0, dtype=int), 0.64)
    assert s.legacy == 0.0 and s.rsl21 == 0.0 and s.building_term == pytest.approx(0.8)
