"""Small hand-made cities for the brigade / env tests."""

from __future__ import annotations

import numpy as np

from sim_lite.city import BUILDING, HYDRANT, REFUGE, ROAD, City, Scenario

ROAD_LEN = 10000.0  # mm, length of one road area along x
BUILDING_Y = 17000.0  # centroid y of the buildings above the road


def rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def line_city(
    n_roads: int = 12,
    building_at: tuple[int, ...] = (0, 5, 11),
    refuge_at: tuple[int, ...] = (),
    hydrant_at: tuple[int, ...] = (),
    brigades_at: tuple[int, ...] = (0,),
    civilians_in: tuple[int, ...] = (),
) -> City:
    """A straight street of `n_roads` 10 m road areas (ids 100 + k, centres (10000k + 5000, 5000)), with one
    10 × 10 m building (id 1 + k, centre (10000k + 5000, 17000)) above road k for k in `building_at`, linked to
    road k only. `refuge_at` / `civilians_in` name road positions k of buildings; `hydrant_at` road positions;
    brigades start on roads."""
    road_ids = np.array([100 + k for k in range(n_roads)], dtype=np.int64)
    road_rings = [rect(k * ROAD_LEN, 0, (k + 1) * ROAD_LEN, 10000) for k in range(n_roads)]
    road_xy = np.array([[k * ROAD_LEN + 5000, 5000] for k in range(n_roads)], dtype=np.float64)
    b_ids = np.array([1 + k for k in building_at], dtype=np.int64)
    b_rings = [rect(k * ROAD_LEN, 12000, (k + 1) * ROAD_LEN, 22000) for k in building_at]
    b_xy = np.array([[k * ROAD_LEN + 5000, BUILDING_Y] for k in building_at], dtype=np.float64).reshape(-1, 2)
    urn = np.array([REFUGE if k in refuge_at else BUILDING for k in building_at], dtype=np.int64)
    r_urn = np.array([HYDRANT if k in hydrant_at else ROAD for k in range(n_roads)], dtype=np.int64)
    nb: dict[int, set[int]] = {int(r): set() for r in road_ids}
    for k in range(n_roads - 1):
        nb[100 + k].add(101 + k)
        nb[101 + k].add(100 + k)
    for k in building_at:
        nb[1 + k] = {100 + k}
        nb[100 + k].add(1 + k)
    n = len(b_ids)
    return City(
        name="line",
        building_ids=b_ids,
        building_urn=urn,
        building_apexes=b_rings,
        building_xy=b_xy,
        ground_area=np.full(n, 100, dtype=np.int64),
        floors=np.ones(n, dtype=np.int64),
        code=np.zeros(n, dtype=np.int64),
        importance=np.ones(n, dtype=np.int64),
        road_ids=road_ids,
        road_urn=r_urn,
        road_apexes=road_rings,
        road_xy=road_xy,
        area_neighbours={a: tuple(sorted(v)) for a, v in nb.items()},
        scenario=Scenario(
            refuges=tuple(1 + k for k in refuge_at),
            hydrants=tuple(100 + k for k in hydrant_at),
            fire_brigades=tuple(100 + k for k in brigades_at),
            civilians=tuple(1 + k for k in civilians_in),
        ),
    )
