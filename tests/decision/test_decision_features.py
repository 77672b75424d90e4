"""State features (seed §4.1) on hand-built views, at their bin edges, and the 270-state index."""

from __future__ import annotations

import itertools

import pytest
from decision_views import grid_static, make_static, make_view

from agent.decision.features import (
    NUM_STATES,
    FeatureBins,
    Features,
    compute_features,
    state_features,
    state_index,
)
from agent.fireview import BURNING, BURNT_OUT, HEATING, INFERNO, MODERATE_DAMAGE, UNBURNT, WATER_DAMAGE

BINS = FeatureBins.default()
# A map whose extent is exactly 500 m: bounds 300 m × 400 m, centre (150 m, 200 m).
BOUNDS = (0.0, 0.0, 300000.0, 400000.0)
CX, CY, EXTENT = 150000.0, 200000.0, 500000.0


def test_state_index_is_a_bijection_onto_0_269():
    seen = set()
    for f, c, v, vol in itertools.product(range(5), range(3), range(3), range(6)):
        feats = Features(f, c, v, vol)
        i = state_index(feats)
        assert 0 <= i < NUM_STATES
        assert state_features(i) == feats
        seen.add(i)
    assert seen == set(range(NUM_STATES)) and NUM_STATES == 270


@pytest.mark.parametrize("bad", [-1, 270])
def test_state_features_rejects_out_of_range(bad):
    with pytest.raises(ValueError):
        state_features(bad)


def test_features_reject_out_of_range_levels():
    with pytest.raises(ValueError, match="volume"):
        Features(0, 0, 0, 6)
    with pytest.raises(ValueError, match="free_edges"):
        Features(5, 0, 0, 0)


def test_no_fire_is_explicit_none():
    static = grid_static(3, 3)
    for code in (UNBURNT, WATER_DAMAGE, MODERATE_DAMAGE, BURNT_OUT):
        assert compute_features(make_view(static, {4: code}), 0, BINS) is None


# --- free edges -------------------------------------------------------------------------------------------

def test_free_edges_all_four_sides_open():
    static = grid_static(3, 3)  # centre is index 4
    assert compute_features(make_view(static, {4: BURNING}), 0, BINS).free_edges == 4


def test_free_edges_only_left_side_open_is_one():
    # The paper's Fig. 2: fire can spread only leftwards. Neighbours of 4: 1 (S), 3 (W), 5 (E), 7 (N).
    static = grid_static(3, 3)
    view = make_view(static, {4: BURNING, 1: BURNT_OUT, 5: BURNT_OUT, 7: BURNT_OUT})
    assert compute_features(view, 0, BINS).free_edges == 1


def test_free_edges_zero_when_boxed_in_by_burnt_and_non_inflammable():
    static = grid_static(3, 3, inflammable=[True, True, True, False, True, True, True, True, True])
    view = make_view(static, {4: BURNING, 1: BURNT_OUT, 5: BURNT_OUT, 7: BURNT_OUT})
    assert compute_features(view, 0, BINS).free_edges == 0


def test_free_edges_counts_fuel_left_codes_and_not_burning_neighbours():
    static = grid_static(3, 3)
    # S water-damaged (can re-ignite), E moderate damage (fuel left), W burning (not a spread target), N burnt out.
    view = make_view(static, {4: BURNING, 1: WATER_DAMAGE, 5: MODERATE_DAMAGE, 3: INFERNO, 7: BURNT_OUT})
    feats = compute_features(view, 0, BINS)
    # 3 is on fire too; its own open sides: 0 (S of 3) and 6 (N of 3) -> sectors S and N. So S, E, N: 3.
    assert feats.free_edges == 3


def test_free_edges_sector_is_counted_once_for_a_cluster():
    # A 1×3 row of fires in a 3×5 grid: each fire's N and S neighbours are open, ends open W and E.
    static = grid_static(3, 5)
    view = make_view(static, {6: BURNING, 7: BURNING, 8: HEATING})
    assert compute_features(view, 0, BINS).free_edges == 4
    # Close W and E ends: only N and S remain.
    view = make_view(static, {6: BURNING, 7: BURNING, 8: HEATING, 5: BURNT_OUT, 9: BURNT_OUT})
    assert compute_features(view, 0, BINS).free_edges == 2


def test_free_edges_diagonal_goes_to_north_or_south():
    # Two buildings 10 m apart on an exact diagonal: the direction from the fire is NE -> counted as N.
    static = make_static([(0.0, 0.0), (10000.0, 10000.0), (100000.0, 0.0)])
    assert compute_features(make_view(static, {0: BURNING}), 0, BINS).free_edges == 1
    # From the other end, SW -> S; with both on fire nothing is open.
    assert compute_features(make_view(static, {1: BURNING}), 0, BINS).free_edges == 1
    assert compute_features(make_view(static, {0: BURNING, 1: BURNING}), 0, BINS).free_edges == 0


# --- distance from center ---------------------------------------------------------------------------------

def _line_map(distances_from_centre):
    """Buildings east of the centre of a 500 m-extent map, at the given distances (mm)."""
    return make_static([(CX + d, CY) for d in distances_from_centre], bounds=BOUNDS)


@pytest.mark.parametrize(
    "distance, level",
    [
        (0.0, 0),
        (0.10 * EXTENT - 1, 0),
        (0.10 * EXTENT, 1),  # an edge is the inclusive lower bound of the next level
        (0.25 * EXTENT - 1, 1),
        (0.25 * EXTENT, 2),
    ],
)
def test_distance_from_center_bin_edges(distance, level):
    static = _line_map([distance, 140000.0])
    assert static.extent == EXTENT
    view = make_view(static, {0: BURNING})
    assert compute_features(view, 0, BINS).distance_from_center == level


def test_distance_from_center_uses_the_nearest_fire():
    static = _line_map([140000.0, 60000.0, 10000.0])
    view = make_view(static, {0: BURNING, 1: BURNING})  # nearest fire 60 km -> 0.12 -> medium
    assert compute_features(view, 0, BINS).distance_from_center == 1


# --- distance from civilian -------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "distance, level",
    [
        (0.0, 0),
        (0.03 * EXTENT - 1, 0),
        (0.03 * EXTENT, 1),
        (0.10 * EXTENT - 1, 1),
        (0.10 * EXTENT, 2),
    ],
)
def test_distance_from_civilian_bin_edges(distance, level):
    static = _line_map([0.0, 100000.0])
    view = make_view(static, {0: BURNING}, civilians=[(CX, CY + distance, 10000), (CX + 100000.0, CY, 10000)])
    assert compute_features(view, 0, BINS).distance_from_civilian == level


def test_distance_from_civilian_is_high_without_living_civilians():
    static = _line_map([0.0, 100000.0])
    assert compute_features(make_view(static, {0: BURNING}), 0, BINS).distance_from_civilian == 2
    dead_next_door = make_view(static, {0: BURNING}, civilians=[(CX, CY, 0)])
    assert compute_features(dead_next_door, 0, BINS).distance_from_civilian == 2


def test_distance_from_civilian_pairs_nearest_fire_and_nearest_civilian():
    static = _line_map([0.0, 100000.0, 200000.0])
    # Fire at +100 km and +200 km; civilians at +210 km and -50 km: closest pair is 10 km apart -> 0.02 -> low.
    view = make_view(static, {1: BURNING, 2: BURNING},
                     civilians=[(CX + 210000.0, CY, 5000), (CX - 50000.0, CY, 10000)])
    assert compute_features(view, 0, BINS).distance_from_civilian == 0


# --- volume -----------------------------------------------------------------------------------------------

@pytest.mark.parametrize(
    "area, level",
    [(1, 0), (4, 0), (5, 1), (19, 1), (20, 2), (49, 2), (50, 3), (99, 3), (100, 4), (199, 4), (200, 5), (1000, 5)],
)
def test_volume_bin_edges(area, level):
    # Inflammable total 1000 m² (one floor); a refuge of 5000 m² does not count. Edges 0.5 %, 2 %, 5 %, 10 %, 20 %.
    static = make_static(
        [(0.0, 0.0), (500000.0, 0.0), (0.0, 500000.0)],
        ground_area=[area, 1000 - area, 5000],
        inflammable=[True, True, False],
    )
    view = make_view(static, {0: BURNING})
    assert compute_features(view, 0, BINS).volume == level


def test_volume_counts_floors():
    static = make_static([(0.0, 0.0), (500000.0, 0.0)], ground_area=[10, 1000], floors=[2, 1])
    # 10 m² × 2 floors of 1020 m² floor area in total: 1.96 % -> low; 3 floors: 30 / 1030 = 2.9 % -> medium.
    assert compute_features(make_view(static, {0: BURNING}), 0, BINS).volume == 1
    static3 = make_static([(0.0, 0.0), (500000.0, 0.0)], ground_area=[10, 1000], floors=[3, 1])
    assert compute_features(make_view(static3, {0: BURNING}), 0, BINS).volume == 2


# --- bins ---------------------------------------------------------------------------------------------------

def test_bins_json_round_trip_and_validation():
    bins = FeatureBins(center_edges=(0.2, 0.3), civilian_edges=(0.01, 0.5), volume_edges=(0.1, 0.2, 0.3, 0.4, 0.5))
    assert FeatureBins.from_json(bins.to_json()) == bins
    assert FeatureBins.default() == FeatureBins()
    with pytest.raises(ValueError, match="increasing"):
        FeatureBins(center_edges=(0.3, 0.2))
    with pytest.raises(ValueError, match="need 5"):
        FeatureBins(volume_edges=(0.1, 0.2))
    data = bins.to_json()
    data["definition"] = "something-else"
    with pytest.raises(ValueError, match="definition"):
        FeatureBins.from_json(data)


def test_custom_bins_change_the_level():
    static = _line_map([60000.0, 140000.0])
    view = make_view(static, {0: BURNING})  # 0.12 of the extent
    assert compute_features(view, 0, BINS).distance_from_center == 1
    wide = FeatureBins(center_edges=(0.2, 0.3))
    assert compute_features(view, 0, wide).distance_from_center == 0


def test_cache_is_per_map_object():
    a = _line_map([0.0, 140000.0])
    b = make_static([(CX + 130000.0, CY), (CX, CY)], bounds=BOUNDS)
    assert compute_features(make_view(a, {0: BURNING}), 0, BINS).distance_from_center == 0
    assert compute_features(make_view(b, {0: BURNING}), 0, BINS).distance_from_center == 2
