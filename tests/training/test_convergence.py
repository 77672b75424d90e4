"""The convergence rule on synthetic score series."""

from __future__ import annotations

import numpy as np

from tools.training import Convergence, ConvergenceTracker, converged_at

RULE = Convergence(window=4, patience=4, band=0.02, max_episodes=100)


def test_constant_series_converges_as_soon_as_window_and_patience_are_filled():
    assert converged_at([1.5] * 20, RULE) == RULE.window + RULE.patience


def test_rising_series_converges_only_after_the_plateau():
    scores = list(np.linspace(0.0, 2.0, 30)) + [2.0] * 20
    at = converged_at(scores, RULE)
    assert at is not None and at >= 30 + RULE.window


def test_steady_trend_never_converges():
    assert converged_at(list(np.linspace(0.0, 3.0, 60)), RULE) is None


def test_noise_inside_the_band_converges_noise_outside_does_not():
    rng = np.random.default_rng(0)
    small = 2.0 + rng.uniform(-0.005, 0.005, 40)
    big = 2.0 + rng.normal(0.0, 0.5, 40)
    assert converged_at(small, RULE) == RULE.window + RULE.patience
    assert converged_at(big, RULE) is None


def test_band_is_relative_to_the_score_level():
    # A 0.15 swing is 3.75 % of a score of 4 (outside a 2 % band) but the rule scales with max(1, level).
    wobble = [4.0, 4.15] * 20
    assert converged_at(wobble, Convergence(window=2, patience=4, band=0.02)) is not None  # averages constant
    assert converged_at([4.0, 4.0, 4.3, 4.3] * 10, Convergence(window=2, patience=4, band=0.02)) is None


def test_tracker_records_first_episode_and_keeps_it():
    t = ConvergenceTracker(RULE)
    flags = [t.add(s) for s in [1.0] * 8 + [0.0] * 8]
    assert t.converged_at == 8
    assert flags[7] and all(flags[7:])
