"""Water rules at their limits, refill, movement and tactics of sim_lite's brigades."""

from __future__ import annotations

import math

import numpy as np
import pytest
from env_cities import line_city
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.decision import rules
from agent.fireview import INFERNO, UNBURNT, FireConfig
from sim_lite.brigades import EXTINGUISH, IGNORE_UNTIL, MOVE, MOVE_MM_PER_STEP, REST, Brigades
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


# ---- movement -----------------------------------------------------------------------------------------------


def test_walks_42_m_per_step_along_the_street() -> None:
    city = line_city(n_roads=12, building_at=(11,))
    b = make(city, [100])
    table = b.graph.table("end", [b.graph.node(111)])
    start_x = b.xy[0, 0]
    b.move(0, table)
    assert b.xy[0, 0] - start_x == pytest.approx(MOVE_MM_PER_STEP)
    assert b.xy[0, 1] == 5000
    steps = 1
    while b.next[0] >= 0 or b.node[0] != b.graph.node(111):
        b.move(0, table)
        steps += 1
    assert steps == math.ceil(110000 / MOVE_MM_PER_STEP)
    b.move(0, table)  # at the goal it stays put
    assert b.xy[0, 0] == 115000


def test_turns_back_mid_edge_when_the_goal_is_behind() -> None:
    city = line_city(n_roads=12, building_at=(0,))
    b = make(city, [100])
    g = b.graph
    b.move(0, g.table("east", [g.node(111)]))  # now 2 m past road 104's centre, heading to 105
    x = b.xy[0, 0]
    b.move(0, g.table("west", [g.node(100)]))
    assert b.xy[0, 0] == pytest.approx(x - MOVE_MM_PER_STEP)


def test_road_distances_match_floyd_warshall_on_a_generated_city() -> None:
    from sim_lite.procgen import generate_city

    city = generate_city(np.random.default_rng(3), blocks=(2, 2))
    g = RoadGraph(city)
    n = g.n_nodes
    d = np.full((n, n), np.inf)
    np.fill_diagonal(d, 0.0)
    for u in range(n):
        for v, w in g.adj[u]:
            d[u, v] = w
    for k in range(n):
        d = np.minimum(d, d[:, k : k + 1] + d[k : k + 1, :])
    for goal in (0, 5, n - 1):
        table = g.table(("fw", goal), [goal])
        np.testing.assert_allclose(table.dist, d[:, goal])
        path = g.path(0, table)
        assert path[0] == 0 and path[-1] == goal
        assert sum(g.edge_length(u, v) for u, v in zip(path, path[1:], strict=False)) == pytest.approx(d[0, goal])


# ---- tactics ------------------------------------------------------------------------------------------------


def test_commands_before_ignoreuntil_are_rest() -> None:
    city = line_city(building_at=(0,))
    b = make(city, [100])
    for t in range(1, IGNORE_UNTIL):
        assert b.plan([0], t)[0].kind == REST
    c = b.plan([0], IGNORE_UNTIL)[0]
    assert c.kind == EXTINGUISH and c.water == rules.extinguish_water(15000, CFG) and c.building == 0


def test_out_of_range_target_means_walk_until_in_range_then_extinguish() -> None:
    city = line_city(n_roads=12, building_at=(0, 11))
    b = make(city, [100])
    target = 1  # building above road 111, 110 m away
    kinds = []
    for t in range(3, 10):
        cmds = b.plan([target], t)
        kinds.append(cmds[0].kind)
        b.execute(cmds, np.zeros(2, dtype=np.int64), 2)
    assert kinds[0] == MOVE and EXTINGUISH in kinds
    first = kinds.index(EXTINGUISH)
    assert all(k == MOVE for k in kinds[:first]) and all(k == EXTINGUISH for k in kinds[first:])
    d = math.hypot(*(b.xy[0] - city.building_xy[target]))
    assert d <= CFG.max_distance


def test_needs_refill_goes_to_nearest_refill_point_and_stays_until_full() -> None:
    # refuge above road 0, hydrant on road 9; brigade on road 6 with too little water: the hydrant is nearer
    city = line_city(n_roads=12, building_at=(0, 11), refuge_at=(0,), hydrant_at=(9,))
    b = make(city, [106])
    b.water[0] = rules.refill_threshold(CFG)
    assert rules.needs_refill(int(b.water[0]), CFG)
    fier = np.full(2, UNBURNT, dtype=np.int64)
    cmds = b.plan([1], 3)
    assert cmds[0].kind == MOVE and b.refilling[0]
    t = 3
    while b.water[0] < CFG.tank_maximum:
        b.execute(b.plan([1], t), fier, 2)
        t += 1
        assert t < 200
    assert b.graph.node_ids[b.area_node(0)] == 109  # it refilled on the hydrant
    # full again: the next command serves the target
    assert not b.refilling[0] or b.plan([1], t)[0].kind != REST
    assert b.plan([1], t + 1)[0].kind in (MOVE, EXTINGUISH) and not b.refilling[0]


def test_no_target_means_rest() -> None:
    city = line_city(building_at=(0,))
    b = make(city, [100])
    assert b.plan([None], 5)[0].kind == REST


# ---- the real test map ----------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def test_map(maps_dir):
    from sim_lite.gml import load_map

    return load_map(maps_dir / "test")


def test_paths_on_the_test_map_follow_passable_edges(test_map: City) -> None:
    g = RoadGraph(test_map)
    assert g.components() == 1
    refuges = [g.node(r) for r in test_map.scenario.refuges]
    table = g.table("refuges", refuges)
    for start in range(g.n_nodes):
        path = g.path(start, table)
        assert path and path[-1] in refuges
        length = 0.0
        for u, v in zip(path, path[1:], strict=False):
            assert int(g.node_ids[v]) in test_map.area_neighbours[int(g.node_ids[u])] or \
                int(g.node_ids[u]) in test_map.area_neighbours[int(g.node_ids[v])]
            length += float(np.hypot(*(g.node_xy[u] - g.node_xy[v])))
        assert length == pytest.approx(table.dist[start])
        # no neighbour offers a shorter way (Bellman optimality)
        for v, w in g.adj[start]:
            assert table.dist[start] <= table.dist[v] + w + 1e-6


def test_brigade_walks_from_its_start_to_a_refuge_on_the_test_map(test_map: City) -> None:
    start = test_map.scenario.fire_brigades[0]
    b = make(test_map, [start])
    table = b.refill_table
    dist = table.dist[b.node[0]]
    steps = 0
    while b.next[0] >= 0 or table.dist_list[b.node[0]] > 0:
        b.move(0, table)
        steps += 1
        assert steps < 100
    assert steps == math.ceil(dist / MOVE_MM_PER_STEP)
    assert int(b.graph.node_ids[b.area_node(0)]) in test_map.scenario.refuges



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
