"""Procedural cities: determinism, connectivity, geometry, scenario, and that the fire model accepts them."""

from __future__ import annotations

import numpy as np
import pytest

from sim_lite.city import BUILDING, GAS_STATION, HYDRANT, REFUGE, ROAD
from sim_lite.procgen import CityOptions, generate_city
from sim_lite.roads import RoadGraph


def test_same_seed_same_city_and_different_seed_different_city() -> None:
    a = generate_city(np.random.default_rng(5), blocks=(3, 2))
    b = generate_city(np.random.default_rng(5), blocks=(3, 2))
    c = generate_city(np.random.default_rng(6), blocks=(3, 2))
    for name in ("building_ids", "building_xy", "ground_area", "floors", "code", "building_urn", "road_urn"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert all(np.array_equal(x, y) for x, y in zip(a.building_apexes, b.building_apexes, strict=True))
    assert a.area_neighbours == b.area_neighbours and a.scenario == b.scenario
    assert not np.array_equal(a.building_xy, c.building_xy)


def test_graph_is_connected_and_every_building_touches_a_road() -> None:
    opt = CityOptions(blocks=(4, 3), lots_per_block=4, rows_per_block=2, n_refuges=2, n_hydrants=5, n_gas_stations=1)
    city = generate_city(np.random.default_rng(7), opt)
    assert city.n_buildings == 4 * 3 * 4 * 2
    g = RoadGraph(city)
    assert g.components() == 1
    roads = set(city.road_ids.tolist())
    for bid in city.building_ids.tolist():
        assert any(n in roads for n in city.area_neighbours[bid])
    # neighbour links are symmetric and ids are unique across buildings and roads
    for a, nbs in city.area_neighbours.items():
        for n in nbs:
            assert a in city.area_neighbours[n]
    assert len(set(city.building_ids.tolist()) | roads) == city.n_buildings + len(roads)
    assert (city.building_urn == REFUGE).sum() == 2 and (city.building_urn == GAS_STATION).sum() == 1
    assert (city.road_urn == HYDRANT).sum() == 5 and set(city.road_urn.tolist()) <= {ROAD, HYDRANT}
    assert city.importance[city.building_urn == GAS_STATION].tolist() == [5]
    assert set(city.scenario.refuges) == set(city.building_ids[city.building_urn == REFUGE].tolist())
    fire_urns = {int(city.building_urn[city.building_index(f)]) for f in city.scenario.fires}
    assert fire_urns <= {BUILDING}


def test_buildings_are_separated_by_gaps_and_areas_match_their_outlines() -> None:
    city = generate_city(np.random.default_rng(8), blocks=(2, 2), building_fill=(0.8, 0.95))
    boxes = np.array([[r[:, 0].min(), r[:, 1].min(), r[:, 0].max(), r[:, 1].max()] for r in city.building_apexes])
    n = len(boxes)
    for i in range(n):
        for j in range(i + 1, n):
            overlap_x = min(boxes[i, 2], boxes[j, 2]) - max(boxes[i, 0], boxes[j, 0])
            overlap_y = min(boxes[i, 3], boxes[j, 3]) - max(boxes[i, 1], boxes[j, 1])
            assert overlap_x < 0 or overlap_y < 0  # disjoint, with a positive gap
    w = boxes[:, 2] - boxes[:, 0]
    h = boxes[:, 3] - boxes[:, 1]
    np.testing.assert_array_equal(city.ground_area, (w * h / 1e6).astype(int))
    np.testing.assert_allclose(city.building_xy, np.trunc(np.c_[(boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2]), atol=1)


def test_floor_and_material_options() -> None:
    city = generate_city(np.random.default_rng(9), blocks=(4, 4), floors=(1, 3), floor_probs=(1, 1),
                         materials=(0, 1, 2), material_probs=(0, 1, 0))
    assert set(city.floors.tolist()) == {1, 3} and set(city.code.tolist()) == {1}


def test_bad_options_are_refused() -> None:
    with pytest.raises(ValueError, match="rows_per_block"):
        generate_city(np.random.default_rng(0), rows_per_block=3)
    with pytest.raises(ValueError, match="hydrants"):
        generate_city(np.random.default_rng(0), blocks=(1, 1), n_hydrants=50)


def test_fire_spreads_in_a_generated_city() -> None:
    from sim_lite.fire import FireModel, FireParams

    city = generate_city(np.random.default_rng(10), blocks=(2, 2), n_refuges=0)
    fire = FireModel(city, FireParams(), rng=np.random.default_rng(0), use_cache=False)
    fire.ignite([city.building_index(city.scenario.fires[0])])
    for _ in range(150):
        fire.step(np.zeros(city.n_buildings, dtype=np.int64))
    touched = np.count_nonzero(fire.fieryness != 0)
    assert 2 <= touched  # the fire left its first building
    assert city.map_static().n_buildings == city.n_buildings
