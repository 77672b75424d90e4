"""The four actions, the fixed strategies and the tactical water rules on hand-built views."""

from __future__ import annotations

import numpy as np
import pytest
from decision_views import make_static, make_view

from agent.decision import rules
from agent.decision.actions import ACTIONS, action_index, choose_target
from agent.decision.strategies import STRATEGY_NAMES, Strategy, make_strategy
from agent.fireview import BURNING, BURNT_OUT, HEATING, INFERNO, WATER_DAMAGE, FireConfig

BOUNDS = (0.0, 0.0, 400000.0, 400000.0)  # centre (200 km, 200 km)


def _static(xy, ids=None):
    return make_static(xy, ids=ids, bounds=BOUNDS)


def test_action_names_and_indices():
    assert ACTIONS == ("extinguish_easiest", "extinguish_nearest_to_civilian",
                       "extinguish_nearest_to_center", "extinguish_nearest_to_me")
    assert [action_index(a) for a in ACTIONS] == [0, 1, 2, 3]
    with pytest.raises(ValueError, match="unknown action"):
        action_index("extinguish_everything")
    with pytest.raises(ValueError):
        action_index(4)


def test_no_fire_means_no_target():
    static = _static([(0.0, 0.0), (100.0, 0.0)])
    view = make_view(static, {0: WATER_DAMAGE, 1: BURNT_OUT}, civilians=[(0.0, 0.0, 10000)])
    for action in ACTIONS:
        assert choose_target(view, 0, action) is None


def test_easiest_is_lowest_temperature_among_burning():
    static = _static([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (3.0, 0.0)])
    # Index 3 is coolest but not burning (water-damaged), so it cannot be a target.
    view = make_view(static, {0: BURNING, 1: INFERNO, 2: HEATING, 3: WATER_DAMAGE},
                     temperature={0: 300.0, 1: 800.0, 2: 120.0, 3: 20.0})
    assert choose_target(view, 0, "extinguish_easiest") == 2


def test_easiest_tie_goes_to_lowest_building_id():
    # Ids deliberately not in index order: index 2 has the lowest id among the tied.
    static = _static([(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)], ids=[30, 20, 10])
    view = make_view(static, {0: BURNING, 1: BURNING, 2: BURNING}, temperature={0: 100.0, 1: 100.0, 2: 100.0})
    assert choose_target(view, 0, 0) == 2
    view = make_view(static, {0: BURNING, 1: BURNING, 2: BURNING}, temperature={0: 100.0, 1: 100.0, 2: 101.0})
    assert choose_target(view, 0, 0) == 1


def test_nearest_to_civilian():
    static = _static([(0.0, 0.0), (100000.0, 0.0), (300000.0, 0.0), (301000.0, 0.0)])
    # Index 3 is right by the civilian but not burning; the dead civilian at index 0 does not count.
    view = make_view(static, {0: BURNING, 1: BURNING, 2: BURNING},
                     civilians=[(305000.0, 0.0, 8000), (0.0, 0.0, 0)], brigades=[(0.0, 0.0, 15000)])
    assert choose_target(view, 0, "extinguish_nearest_to_civilian") == 2


def test_nearest_to_civilian_tie_and_fallback():
    static = _static([(190000.0, 0.0), (210000.0, 0.0), (150000.0, 0.0)], ids=[7, 5, 9])
    view = make_view(static, {0: BURNING, 1: BURNING, 2: BURNING}, civilians=[(200000.0, 0.0, 9000)])
    assert choose_target(view, 0, 1) == 1  # indices 0 and 1 both 10 km away; id 5 < 7
    # No living civilian: falls back to nearest to me.
    view = make_view(static, {0: BURNING, 1: BURNING, 2: BURNING}, brigades=[(140000.0, 0.0, 15000)])
    assert choose_target(view, 0, 1) == 2


def test_nearest_to_center_and_tie():
    static = _static([(200000.0, 260000.0), (200000.0, 150000.0), (250000.0, 200000.0), (200000.0, 201000.0)],
                     ids=[4, 3, 2, 1])
    view = make_view(static, {0: BURNING, 1: BURNING, 2: BURNING})
    assert choose_target(view, 0, "extinguish_nearest_to_center") == 2  # 1 and 2 both 50 km away; id 2 < 3
    view = make_view(static, {0: BURNING, 1: BURNING, 2: BURNING, 3: HEATING})
    assert choose_target(view, 0, "extinguish_nearest_to_center") == 3


def test_nearest_to_me_uses_my_brigade():
    static = _static([(0.0, 0.0), (100000.0, 0.0), (200000.0, 0.0)])
    view = make_view(static, {0: BURNING, 1: BURNING, 2: BURNING},
                     brigades=[(10000.0, 0.0, 15000), (190000.0, 0.0, 15000)])
    assert choose_target(view, 0, "extinguish_nearest_to_me") == 0
    assert choose_target(view, 1, "extinguish_nearest_to_me") == 2
    tie = make_view(static, {0: BURNING, 1: BURNING, 2: BURNING}, brigades=[(150000.0, 0.0, 15000)])
    assert choose_target(tie, 0, "extinguish_nearest_to_me") == 1  # ids 1001 < 1002


# --- strategies ---------------------------------------------------------------------------------------------

def test_make_strategy_covers_every_name():
    rng = np.random.default_rng(0)
    assert STRATEGY_NAMES == (*ACTIONS, "random", "adf")
    for name in STRATEGY_NAMES:
        s = make_strategy(name, rng)
        assert isinstance(s, Strategy) and s.name == name
    with pytest.raises(ValueError, match="seeded"):
        make_strategy("random")
    with pytest.raises(ValueError, match="unknown strategy"):
        make_strategy("smartest")


def test_fixed_strategies_match_their_action():
    static = _static([(0.0, 0.0), (100000.0, 0.0), (200000.0, 200000.0)])
    view = make_view(static, {0: BURNING, 1: BURNING, 2: BURNING}, temperature={0: 500.0, 1: 90.0, 2: 300.0},
                     civilians=[(0.0, 1000.0, 10000)], brigades=[(110000.0, 0.0, 15000)])
    expected = {"extinguish_easiest": 1, "extinguish_nearest_to_civilian": 0,
                "extinguish_nearest_to_center": 2, "extinguish_nearest_to_me": 1}
    for name, target in expected.items():
        assert make_strategy(name).choose(view, 0) == target
        assert choose_target(view, 0, name) == target


def test_random_strategy_is_seeded_and_covers_all_actions():
    static = _static([(0.0, 0.0), (100000.0, 0.0), (200000.0, 200000.0)])
    view = make_view(static, {0: BURNING, 1: BURNING, 2: BURNING}, temperature={0: 500.0, 1: 90.0, 2: 300.0},
                     civilians=[(0.0, 1000.0, 10000)], brigades=[(110000.0, 0.0, 15000)])
    a = make_strategy("random", np.random.default_rng(42))
    b = make_strategy("random", np.random.default_rng(42))
    picks_a = [a.choose(view, 0) for _ in range(200)]
    assert picks_a == [b.choose(view, 0) for _ in range(200)]
    assert set(picks_a) == {0, 1, 2}
    assert make_strategy("random", np.random.default_rng(1)).choose(make_view(static), 0) is None


def test_adf_prefers_nearest_non_inferno_then_nearest_inferno():
    static = _static([(0.0, 0.0), (50000.0, 0.0), (150000.0, 0.0)])
    adf = make_strategy("adf")
    view = make_view(static, {0: INFERNO, 1: INFERNO, 2: BURNING}, brigades=[(0.0, 0.0, 15000)])
    assert adf.choose(view, 0) == 2
    view = make_view(static, {0: INFERNO, 1: INFERNO, 2: BURNT_OUT}, brigades=[(60000.0, 0.0, 15000)])
    assert adf.choose(view, 0) == 1
    assert adf.choose(make_view(static), 0) is None


def test_refill_thresholds_differ_between_rules_and_adf():
    cfg = FireConfig()  # 3000 per step, tank 15000
    adf = make_strategy("adf")
    easiest = make_strategy("extinguish_easiest")
    # Exactly one full shot left: our rule fires it, ADF goes to refill.
    assert not rules.needs_refill(3000, cfg, easiest.refill_threshold(cfg))
    assert rules.needs_refill(3000, cfg, adf.refill_threshold(cfg))
    assert rules.needs_refill(2999, cfg) and not rules.needs_refill(3001, cfg)
    assert rules.needs_refill(0, cfg)


# --- water rules ----------------------------------------------------------------------------------------------

def test_extinguish_water_is_capped_by_tank_and_step_limit():
    cfg = FireConfig(max_water_per_step=3000)
    assert rules.extinguish_water(15000, cfg) == 3000
    assert rules.extinguish_water(1200, cfg) == 1200
    assert rules.extinguish_water(0, cfg) == 0
    assert rules.extinguish_water(-5, cfg) == 0


def test_in_range_is_inclusive_at_max_distance():
    cfg = FireConfig(max_distance=50000)
    assert rules.in_range((0.0, 0.0), (30000.0, 40000.0), cfg)  # exactly 50 m
    assert not rules.in_range((0.0, 0.0), (30000.0, 40001.0), cfg)
    assert rules.in_range(np.array([5.0, 5.0]), np.array([5.0, 5.0]), cfg)


def test_refill_complete_when_full():
    cfg = FireConfig(tank_maximum=15000)
    assert rules.refill_complete(15000, cfg) and not rules.refill_complete(14999, cfg)
