"""The kernel's execution of brigade commands in sim_lite: water rules at their limits, refill, movement."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from env_cities import line_city
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.decision import rules
from agent.fireview import INFERNO, FireConfig
from agent.tactics import Extinguish, Move, Refill, Rest
from sim_lite.brigades import IGNORE_UNTIL, MOVE_MM_PER_STEP, Brigades
from sim_lite.city import HYDRANT, REFUGE, City
from sim_lite.roads import RoadGraph

CFG = FireConfig()  # test-map values: 50000 mm, 3000 per step, tank 15000, refuge 1500, hydrant 400


def make(city: City, starts: list[int], ids: list[int] | None = None, config: FireConfig = CFG) -> Brigades:
    g = RoadGraph(city)
    hydrants = np.flatnonzero(city.road_urn == HYDRANT) + city.n_buildings
    ids = ids if ids is not None else [1000 + k for k in range(len(starts))]
    return Brigades(g, city.building_xy, city.building_urn == REFUGE, hydrants, config, ids,
                    [g.node(a) for a in starts])


def at(b: Brigades, k: int, x: float, y: float) -> None:
    b.xy[k] = (x, y)


def test_move_figure_is_the_traffic_simulators_speed() -> None:
    assert MOVE_MM_PER_STEP == pytest.approx(0.7 * 1000 * 60)  # 0.7 m/s × 60 s per step


# ---- extinguish validation ------------------------------------------------------------------------------


def test_distance_exactly_max_is_accepted_one_mm_more_is_rejected() -> None:
    city = line_city(building_at=(0,))
    bx, by = city.building_xy[0]
    b = make(city, [100, 100])
    at(b, 0, bx + 30000, by + 40000)  # exactly 50000 mm (3-4-5)
    at(b, 1, bx + 50001, by)
    delivered, accepted = b.extinguish([(0, 0, 1000), (1, 0, 1000)], 1)
    assert accepted == 1 and delivered[0] == 1000
    assert list(b.water) == [14000, 15000]
    at(b, 1, bx + 50000, by)
    assert b.extinguish([(1, 0, 1000)], 1)[1] == 1
    # and the tactics' own range rule agrees with the validator at the limit
    assert rules.in_range((bx + 50000, by), (bx, by), CFG) and not rules.in_range((bx + 50001, by), (bx, by), CFG)


def test_max_sum_per_brigade_per_step() -> None:
    city = line_city(building_at=(0,))
    b = make(city, [100])
    at(b, 0, *city.building_xy[0])
    delivered, accepted = b.extinguish([(0, 0, 2000), (0, 0, 1001)], 1)
    assert accepted == 1 and delivered[0] == 2000  # 2000 + 1001 > 3000: the second is rejected whole
    delivered, accepted = b.extinguish([(0, 0, 2000), (0, 0, 1000)], 1)
    assert accepted == 2 and delivered[0] == 3000
    assert b.extinguish([(0, 0, 3001)], 1)[1] == 0


def test_tank_limit_and_negative_amounts() -> None:
    city = line_city(building_at=(0,))
    b = make(city, [100])
    at(b, 0, *city.building_xy[0])
    b.water[0] = 1200
    assert b.extinguish([(0, 0, 1201)], 1)[1] == 0
    assert b.water[0] == 1200
    delivered, accepted = b.extinguish([(0, 0, 1200)], 1)
    assert accepted == 1 and b.water[0] == 0 and delivered[0] == 1200
    b.water[0] = 500
    assert b.extinguish([(0, 0, -1)], 1)[1] == 0
    assert b.water[0] == 500


def test_two_brigades_water_adds_up_on_one_building() -> None:
    city = line_city(building_at=(0,))
    b = make(city, [100, 100])
    delivered, accepted = b.extinguish([(0, 0, 3000), (1, 0, 3000)], 1)
    assert accepted == 2 and delivered[0] == 6000


# ---- refill -------------------------------------------------------------------------------------------------


def test_refuge_refill_rate_and_cap() -> None:
    city = line_city(building_at=(0, 3), refuge_at=(3,))
    b = make(city, [4])  # brigade inside the refuge (building id 4)
    fier = np.zeros(2, dtype=np.int64)
    b.water[0] = 0
    assert b.refill(fier)[0] == 1500 and b.water[0] == 1500
    b.water[0] = 14000
    assert b.refill(fier)[0] == 1000 and b.water[0] == 15000
    assert b.refill(fier)[0] == 0 and b.water[0] == 15000
    # a refuge showing inferno (impossible for a non-inflammable refuge, but the kernel checks) gives nothing
    b.water[0] = 0
    fier[1] = INFERNO
    assert b.refill(fier)[0] == 0


def test_hydrant_refills_only_the_lowest_id_brigade() -> None:
    city = line_city(building_at=(0,), hydrant_at=(2,))
    b = make(city, [102, 102, 101], ids=[7, 8, 9])
    b.water[:] = 0
    gained = b.refill(np.zeros(1, dtype=np.int64))
    assert list(gained) == [400, 0, 0]
    b.water[0] = 14900
    b.refill(np.zeros(1, dtype=np.int64))
    assert b.water[0] == 15000  # capped


def test_brigade_ids_must_be_sorted() -> None:
    city = line_city(building_at=(0,))
    with pytest.raises(ValueError):
        make(city, [100, 100], ids=[9, 3])


# ---- movement (the traffic simulator's validation and walk) ---------------------------------------------------


def street_path(frm: int, to: int) -> tuple[int, ...]:
    step = 1 if to >= frm else -1
    return tuple(range(frm, to + step, step))


def test_walks_42_m_per_step_along_the_street() -> None:
    city = line_city(n_roads=12, building_at=(11,))
    b = make(city, [100])
    start_x = b.xy[0, 0]
    assert b.move(0, street_path(100, 111))
    assert b.xy[0, 0] - start_x == pytest.approx(MOVE_MM_PER_STEP)
    assert b.xy[0, 1] == 5000
    steps = 1
    while b.xy[0, 0] != 115000:
        assert b.move(0, street_path(b.area_id(0), 111))  # each step the path starts at the area we are in
        steps += 1
    assert steps == math.ceil(110000 / MOVE_MM_PER_STEP) and b.area_id(0) == 111


def test_a_stop_between_two_areas_counts_as_the_nearer_one() -> None:
    city = line_city(n_roads=12, building_at=(0,))
    b = make(city, [100])
    b.speed[0] = 14000.0  # 1.4 areas: stops 4 m past road 101's centre, nearer 101 than 102
    assert b.move(0, street_path(100, 105))
    assert b.xy[0, 0] == pytest.approx(19000.0) and b.area_id(0) == 101
    b.speed[0] = 7000.0  # from 19 m to 26 m: now nearer road 102's centre (25 m)
    assert b.move(0, street_path(101, 105))
    assert b.xy[0, 0] == pytest.approx(26000.0) and b.area_id(0) == 102
    # turning back walks straight from where it stands (no detour through the area's centre)
    assert b.move(0, street_path(102, 100))
    assert b.xy[0, 0] == pytest.approx(19000.0) and b.area_id(0) == 101


def test_invalid_paths_are_rejected_whole_as_the_kernel_does() -> None:
    city = line_city(n_roads=12, building_at=(0,))
    b = make(city, [100])
    x0 = b.xy[0].copy()
    assert not b.move(0, (102, 103))  # 102 does not neighbour the area we stand in
    assert not b.move(0, (100, 101, 103))  # a break in the chain
    assert not b.move(0, (100, 101, 999))  # not an area
    assert not b.move(0, (), destination=(20000, 5000))  # a point with an empty path
    assert b.rejected_moves == 4 and (b.xy[0] == x0).all() and b.area_id(0) == 100
    assert b.move(0, (101, 102))  # our own area may lead the path, but need not
    assert b.area_id(0) == 102 and b.rejected_moves == 4


def test_a_destination_point_and_the_own_area_alone() -> None:
    city = line_city(n_roads=12, building_at=(0,))
    b = make(city, [100])
    assert b.move(0, (100, 101), destination=(18000, 7000))  # to a point in the last area, not its centre
    assert tuple(b.xy[0]) == (18000.0, 7000.0) and b.area_id(0) == 101
    assert b.move(0, (101,))  # the own area alone, no point: back to its centre
    assert tuple(b.xy[0]) == (15000.0, 5000.0)
    assert b.move(0, (101,), destination=(12000, 3000))  # a point inside the own area
    assert tuple(b.xy[0]) == (12000.0, 3000.0) and b.area_id(0) == 101


def test_execute_drops_commands_before_ignoreuntil_but_refills_and_validates_in_order() -> None:
    city = line_city(n_roads=12, building_at=(0, 3), refuge_at=(3,))
    b = make(city, [4, 100])  # brigade 0 inside the refuge (id 4), brigade 1 under building 1
    b.water[:] = [0, 15000]
    fier = np.zeros(2, dtype=np.int64)
    index = {1: 0, 4: 1}
    shots = [Refill(4), Extinguish(1, 3000)]
    for t in range(1, IGNORE_UNTIL):
        delivered, sent, accepted = b.execute(shots, fier, t, index)
        assert (sent, accepted, int(delivered.sum())) == (0, 0, 0)  # the kernel drops them
    assert b.water[0] == 1500 * (IGNORE_UNTIL - 1)  # the refuge refills whatever is sent
    delivered, sent, accepted = b.execute([Rest(), Extinguish(1, 3000)], fier, IGNORE_UNTIL, index)
    assert (sent, accepted, int(delivered[0])) == (1, 1, 3000) and b.water[1] == 12000
    # not a building, or more than max-sum: rejected whole; a Move beside it still walks
    delivered, sent, accepted = b.execute([Move((4, 103)), Extinguish(100, 3000)], fier, 4, index)
    assert (sent, accepted) == (1, 0) and b.water[1] == 12000 and b.area_id(0) == 103


def test_the_executor_holds_no_tactics_of_its_own() -> None:
    """sim_lite decides nothing: no module of it searches paths (heapq), asks the refill rules, sizes a shot
    or picks a spot in range; those are `agent.tactics`' (via `sim_lite.team`)."""
    import sim_lite

    root = Path(sim_lite.__file__).parent
    decisions = ("heapq", "needs_refill", "refill_complete", "extinguish_water",
                 "def plan", "range_table", "nearest(", "tree_to(")
    found = {}
    for path in sorted(root.rglob("*.py")):
        text = path.read_text()
        hits = [d for d in decisions if d in text]
        if path.name == "civilians.py":  # civilians walk to the nearest refuge on the one path module's tree
            hits = [h for h in hits if h != "tree_to("]
        if hits:
            found[path.name] = hits
    assert found == {}


# ---- the real test map ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def test_map(maps_dir):
    from sim_lite.gml import load_map

    return load_map(maps_dir / "test")


def test_walks_cross_each_shared_edge_at_its_door_as_on_the_kernel(test_map: City) -> None:
    """On the test map every pair of neighbours shares an outline edge, and the walk crosses it at its midpoint.
    Kernel seed 1 (fire-era, the shipped scenario) walked a brigade from road 913 to (107932, 105520) in area
    257 in its first moving step, in range of building 254; through the areas' centres (913, 263, 270 zig-zag
    down and up) it would end 1 m past 257's centre, 51 m from 254 and out of range."""
    g = RoadGraph(test_map)
    fallback = [(u, v) for (u, v), p in g.doors.items() if p == tuple((g.node_xy[u] + g.node_xy[v]) / 2)]
    assert len(g.doors) == sum(len(n) for n in g.neighbours) and not fallback
    b = make(test_map, [913])
    assert b.move(0, (913, 263, 270, 257, 280))
    assert b.area_id(0) == 257
    assert math.dist(b.xy[0], (107932, 105520)) < 5000  # within 5 m of where the kernel's brigade stood
    assert rules.in_range(b.xy[0], test_map.building_xy[test_map.building_index(254)], CFG)


def test_the_path_module_walks_passable_edges_on_the_test_map(test_map: City) -> None:
    g = RoadGraph(test_map)
    assert g.components() == 1
    refuges = [g.node(r) for r in test_map.scenario.refuges]
    dist, nxt = g.area_graph.tree_to(refuges)
    b = make(test_map, [test_map.scenario.fire_brigades[0]])
    for start in range(g.n_nodes):
        path = [start]
        while nxt[path[-1]] >= 0:
            path.append(nxt[path[-1]])
        assert path[-1] in refuges
        ids = tuple(int(g.node_ids[k]) for k in path)
        b.node[0], b.xy[0] = start, g.node_xy[start]
        assert b.move(0, ids)  # every shortest path the tactics can send passes the kernel's validation
    assert b.rejected_moves == 0


@settings(max_examples=150, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 2), st.integers(-500, 4000)), max_size=12),
    st.lists(st.integers(0, 15000), min_size=3, max_size=3),
)
def test_extinguish_invariants(requests, tanks) -> None:
    """Whatever is asked: tanks stay in [0, max], no brigade pours more than max-sum in a step, water is
    conserved, and every accepted request was within range."""
    city = line_city(building_at=(0,))
    b = make(city, [100, 100, 100])
    b.water[:] = tanks
    bx, by = city.building_xy[0]
    for k in range(3):
        at(b, k, bx + 20000.0 * k + 15000.0, by)  # 15, 35, 55 m away: the third is out of range
    reqs = [(k, 0, amount) for k, amount in requests]
    before = b.water.copy()
    delivered, accepted = b.extinguish(reqs, 1)
    spent = before - b.water
    assert (b.water >= 0).all() and (spent >= 0).all() and (spent <= CFG.max_water_per_step).all()
    assert spent.sum() == delivered.sum() and accepted <= len(reqs)
    assert spent[2] == 0  # out of range: nothing accepted
