"""Mean and 95% intervals on known samples."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tools.evaluation import bootstrap_ci95, mean_ci95, paired_difference, t975


@pytest.mark.parametrize("df,expected", [(1, 12.7062), (2, 4.3027), (4, 2.7764), (9, 2.2622), (29, 2.0452),
                                         (100, 1.9840)])
def test_t_quantiles_match_tables(df, expected):
    assert t975(df) == pytest.approx(expected, abs=2e-4)


def test_mean_ci95_of_one_to_five():
    s = mean_ci95([1, 2, 3, 4, 5])
    half = 2.7764 * math.sqrt(2.5) / math.sqrt(5)
    assert s.mean == 3.0 and s.n == 5
    assert s.lo == pytest.approx(3 - half, abs=1e-3) and s.hi == pytest.approx(3 + half, abs=1e-3)
    assert s.to_json()["ci95"] == [s.lo, s.hi]


def test_single_value_and_constant_samples_have_zero_width():
    assert mean_ci95([2.5]).lo == mean_ci95([2.5]).hi == 2.5
    s = mean_ci95([1.0] * 7)
    assert s.lo == s.hi == 1.0


def test_empty_sample_is_an_error():
    with pytest.raises(ValueError):
        mean_ci95([])


def test_interval_covers_the_mean_about_95_percent_of_the_time():
    rng = np.random.default_rng(1)
    covered = 0
    for _ in range(2000):
        s = mean_ci95(rng.normal(10.0, 2.0, 8))
        covered += s.lo <= 10.0 <= s.hi
    assert 0.93 <= covered / 2000 <= 0.97


def test_paired_difference_and_bootstrap():
    a, b = [2.0, 3.0, 4.0, 5.0], [1.0, 2.5, 3.0, 4.5]
    d = paired_difference(a, b)
    assert d.mean == pytest.approx(0.75)
    with pytest.raises(ValueError):
        paired_difference(a, b[:3])
    lo1, hi1 = bootstrap_ci95(a, np.random.default_rng(5))
    lo2, hi2 = bootstrap_ci95(a, np.random.default_rng(5))
    assert (lo1, hi1) == (lo2, hi2) and 2.0 <= lo1 <= 3.5 <= hi1 <= 5.0
