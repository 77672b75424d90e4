"""Property tests: the vectorised features and actions agree with plain per-pair definitions, and nothing
depends on the order of the building arrays (ties go by entity id)."""

from __future__ import annotations

import math

import numpy as np
from decision_views import make_static, make_view
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.decision.actions import ACTIONS, choose_target
from agent.decision.features import FeatureBins, compute_features
from agent.fireview import BURNT_OUT, NEIGHBOUR_RADIUS_MM

BINS = FeatureBins.default()


@st.composite
def cities(draw):
    """A small random city on a coarse 10 m lattice (so equal distances and ties do happen)."""
    n = draw(st.integers(2, 14))
    cells = draw(st.lists(st.tuples(st.integers(0, 12), st.integers(0, 12)), min_size=n, max_size=n, unique=True))
    xy = [(10000.0 * x, 10000.0 * y) for x, y in cells]
    ids = draw(st.lists(st.integers(1, 10**6), min_size=n, max_size=n, unique=True))
    areas = draw(st.lists(st.integers(1, 500), min_size=n, max_size=n))
    floors = draw(st.lists(st.integers(1, 3), min_size=n, max_size=n))
    inflammable = draw(st.lists(st.booleans(), min_size=n, max_size=n))
    fier = [draw(st.integers(0, 8)) if inf else 0 for inf in inflammable]
    temps = draw(st.lists(st.integers(0, 5), min_size=n, max_size=n))  # few values: temperature ties
    n_civ = draw(st.integers(0, 4))
    civ = [(10000.0 * draw(st.integers(0, 12)), 10000.0 * draw(st.integers(0, 12)),
            draw(st.sampled_from([0, 3000, 10000]))) for _ in range(n_civ)]
    me = (10000.0 * draw(st.integers(0, 12)), 10000.0 * draw(st.integers(0, 12)), 15000)
    return dict(xy=xy, ids=ids, areas=areas, floors=floors, inflammable=inflammable, fier=fier,
                temps=temps, civ=civ, me=me)


def _build(c, order):
    static = make_static([c["xy"][i] for i in order], ids=[c["ids"][i] for i in order],
                         ground_area=[c["areas"][i] for i in order], floors=[c["floors"][i] for i in order],
                         inflammable=[c["inflammable"][i] for i in order])
    view = make_view(static, [c["fier"][i] for i in order],
                     temperature={k: float(c["temps"][i]) for k, i in enumerate(order)},
                     civilians=c["civ"], brigades=[c["me"]])
    return static, view


def _reference_free_edges(c) -> int:
    """Per-pair definition: sectors of (c − b) over neighbour pairs, b on fire, c able to catch fire."""
    sectors = set()
    n = len(c["xy"])
    for b in range(n):
        if not 1 <= c["fier"][b] <= 3:
            continue
        for o in range(n):
            if o == b or not c["inflammable"][o] or 1 <= c["fier"][o] <= 3 or c["fier"][o] == BURNT_OUT:
                continue
            dx, dy = c["xy"][o][0] - c["xy"][b][0], c["xy"][o][1] - c["xy"][b][1]
            if dx * dx + dy * dy > NEIGHBOUR_RADIUS_MM**2:
                continue
            if abs(dy) >= abs(dx):
                sectors.add("N" if dy >= 0 else "S")
            else:
                sectors.add("E" if dx > 0 else "W")
    return len(sectors)


@settings(max_examples=150, deadline=None)
@given(c=cities())
def test_features_match_the_per_pair_definition(c):
    order = list(range(len(c["xy"])))
    static, view = _build(c, order)
    feats = compute_features(view, 0, BINS)
    burning = [i for i in order if 1 <= c["fier"][i] <= 3]
    if not burning:
        assert feats is None
        return
    assert feats.free_edges == _reference_free_edges(c)
    cx, cy = static.centre
    near_centre = min(math.hypot(c["xy"][i][0] - cx, c["xy"][i][1] - cy) for i in burning) / static.extent
    assert feats.distance_from_center == sum(near_centre >= e for e in BINS.center_edges)
    alive = [(x, y) for x, y, hp in c["civ"] if hp > 0]
    if alive:
        d = min(math.hypot(c["xy"][i][0] - x, c["xy"][i][1] - y) for i in burning for x, y in alive) / static.extent
        assert feats.distance_from_civilian == sum(d >= e for e in BINS.civilian_edges)
    else:
        assert feats.distance_from_civilian == 2
    inflammable_volume = sum(3.0 * c["areas"][i] * c["floors"][i] for i in order if c["inflammable"][i])
    fraction = sum(3.0 * c["areas"][i] * c["floors"][i] for i in burning) / inflammable_volume
    assert feats.volume == sum(fraction >= e for e in BINS.volume_edges)


@settings(max_examples=150, deadline=None)
@given(c=cities(), seed=st.integers(0, 2**16))
def test_nothing_depends_on_building_order(c, seed):
    n = len(c["xy"])
    order = list(range(n))
    shuffled = list(np.random.default_rng(seed).permutation(n))
    s1, v1 = _build(c, order)
    s2, v2 = _build(c, shuffled)
    assert compute_features(v1, 0, BINS) == compute_features(v2, 0, BINS)
    for action in ACTIONS:
        t1, t2 = choose_target(v1, 0, action), choose_target(v2, 0, action)
        assert (t1 is None) == (t2 is None)
        if t1 is not None:
            assert int(s1.building_ids[t1]) == int(s2.building_ids[t2])
            assert 1 <= int(v1.fieryness[t1]) <= 3  # always a building on fire
