"""Procedural cities for the training lessons: a grid of blocks of rectangular buildings between roads.

Layout (all in mm, y up). The city is `nx × ny` blocks. Each block is split into lots, `lots_per_block`
along x and 1 or 2 rows along y; every lot holds one rectangular building whose street side is flush with
the block edge, so each building touches a road, and whose other sides are set back by a random gap, so
neighbouring buildings are separated by gaps of a few metres (fire then spreads by radiation and air,
as in a real map, instead of through shared walls). Roads run around every block: one square road
area at every crossing and one rectangular road area for every block side between two crossings. The
movement graph (`City.area_neighbours`) links each road side to its two crossings and each building to the
road side it faces, so the graph is connected by construction.

Deterministic: the same `rng` state and options give the same `City`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sim_lite.city import BUILDING, GAS_STATION, HYDRANT, REFUGE, ROAD, City, Scenario
from sim_lite.geometry import centroid, signed_area


@dataclass(frozen=True)
class CityOptions:
    """Knobs of the generator. Probabilities are normalised; sizes are metres."""

    blocks: tuple[int, int] = (3, 3)  # nx, ny
    lots_per_block: int = 3  # lots along x in one row
    rows_per_block: int = 2  # 1 or 2 rows of lots along y
    lot_size_m: tuple[float, float] = (20.0, 20.0)  # lot width (x), depth (y)
    building_fill: tuple[float, float] = (0.75, 0.95)  # building side / lot side, uniform: gaps of 1–5 m
    road_width_m: float = 10.0
    floors: Sequence[int] = (1, 2, 3)
    floor_probs: Sequence[float] = (1.0, 0.0, 0.0)
    materials: Sequence[int] = (0, 1, 2)  # building codes: wood, steel, concrete
    material_probs: Sequence[float] = (1.0, 0.0, 0.0)
    n_refuges: int = 1
    n_hydrants: int = 2
    n_gas_stations: int = 0
    n_fires: int = 1
    n_civilians: int = 5
    n_brigades: int = 2


def generate_city(rng: np.random.Generator, options: CityOptions | None = None, **overrides) -> City:
    """Build a procedural `City` with its `Scenario`; keyword overrides replace fields of `options`."""
    opt = options or CityOptions()
    if overrides:
        opt = CityOptions(**{**opt.__dict__, **overrides})
    _check(opt)
    nx, ny = opt.blocks
    rows = opt.rows_per_block
    lot_w, lot_d = opt.lot_size_m[0] * 1000.0, opt.lot_size_m[1] * 1000.0
    road = opt.road_width_m * 1000.0
    block_w, block_h = opt.lots_per_block * lot_w, rows * lot_d
    pitch_x, pitch_y = block_w + road, block_h + road

    next_id = [1]

    def new_id() -> int:
        next_id[0] += 1
        return next_id[0] - 1

    # Roads: crossing (i, j) for i in 0..nx, j in 0..ny sits at the lower-left of block (i, j).
    road_ids: list[int] = []
    road_rings: list[np.ndarray] = []
    neighbours: dict[int, list[int]] = {}

    def add_road(x0: float, y0: float, x1: float, y1: float) -> int:
        rid = new_id()
        road_ids.append(rid)
        road_rings.append(_rect(x0, y0, x1, y1))
        neighbours[rid] = []
        return rid

    def link(a: int, b: int) -> None:
        neighbours[a].append(b)
        neighbours[b].append(a)

    crossing = {}
    for j in range(ny + 1):
        for i in range(nx + 1):
            x0, y0 = i * pitch_x, j * pitch_y
            crossing[i, j] = add_road(x0, y0, x0 + road, y0 + road)
    horizontal = {}  # road side below block (i, j) (j = ny: above the top row)
    for j in range(ny + 1):
        for i in range(nx):
            x0, y0 = i * pitch_x + road, j * pitch_y
            rid = add_road(x0, y0, x0 + block_w, y0 + road)
            horizontal[i, j] = rid
            link(rid, crossing[i, j])
            link(rid, crossing[i + 1, j])
    vertical = {}  # road side left of block (i, j)
    for j in range(ny):
        for i in range(nx + 1):
            x0, y0 = i * pitch_x, j * pitch_y + road
            rid = add_road(x0, y0, x0 + road, y0 + block_h)
            vertical[i, j] = rid
            link(rid, crossing[i, j])
            link(rid, crossing[i, j + 1])

    # Buildings, lot by lot; the street side stays flush, the other sides are set back.
    b_ids: list[int] = []
    b_rings: list[np.ndarray] = []
    b_doors: list[np.ndarray] = []  # per edge of the ring: the street road across it, 0 for a wall
    lo_fill, hi_fill = opt.building_fill
    for j in range(ny):
        for i in range(nx):
            bx, by = i * pitch_x + road, j * pitch_y + road
            for r in range(rows):
                for k in range(opt.lots_per_block):
                    lx0, ly0 = bx + k * lot_w, by + r * lot_d
                    w = lot_w * rng.uniform(lo_fill, hi_fill)
                    d = lot_d * rng.uniform(lo_fill, hi_fill)
                    # Centre across the lot width (gap shared by both sides); flush to the street along y.
                    x0 = lx0 + (lot_w - w) / 2.0
                    if r == 0:  # flush with the road below: the ring's edge 0 (bottom) is the street side
                        y0, street, side = ly0, horizontal[i, j], 0
                    else:  # flush with the road above: edge 2 (top)
                        y0, street, side = ly0 + lot_d - d, horizontal[i, j + 1], 2
                    bid = new_id()
                    b_ids.append(bid)
                    b_rings.append(_rect(round(x0), round(y0), round(x0 + w), round(y0 + d)))
                    doors = np.zeros(4, dtype=np.int64)
                    doors[side] = street
                    b_doors.append(doors)
                    neighbours[bid] = []
                    link(bid, street)

    n = len(b_ids)
    floors = rng.choice(np.asarray(opt.floors, dtype=np.int64), size=n, p=_norm(opt.floor_probs))
    code = rng.choice(np.asarray(opt.materials, dtype=np.int64), size=n, p=_norm(opt.material_probs))
    urn = np.full(n, BUILDING, dtype=np.int64)
    importance = np.ones(n, dtype=np.int64)
    special = rng.permutation(n)
    refuges = special[: opt.n_refuges]
    gas = special[opt.n_refuges : opt.n_refuges + opt.n_gas_stations]
    urn[refuges] = REFUGE
    urn[gas] = GAS_STATION
    importance[gas] = 5  # as the GIS sets for gas stations (SIMULATION.md §4.3)

    r_urn = np.full(len(road_ids), ROAD, dtype=np.int64)
    sides = np.array(sorted(set(horizontal.values()) | set(vertical.values())), dtype=np.int64)
    road_index = {rid: q for q, rid in enumerate(road_ids)}
    hydrant_ids = rng.choice(sides, size=opt.n_hydrants, replace=False) if opt.n_hydrants else np.zeros(0, int)
    r_urn[[road_index[int(h)] for h in hydrant_ids]] = HYDRANT

    ordinary = np.flatnonzero(urn == BUILDING)
    fires = rng.choice(ordinary, size=min(opt.n_fires, len(ordinary)), replace=False)
    civilians = rng.choice(ordinary, size=opt.n_civilians, replace=True) if len(ordinary) else []
    brigades = rng.choice(sides, size=opt.n_brigades, replace=True)

    b_ids_arr = np.asarray(b_ids, dtype=np.int64)
    scenario = Scenario(
        fires=tuple(int(b_ids_arr[f]) for f in fires),
        refuges=tuple(int(b_ids_arr[f]) for f in refuges),
        hydrants=tuple(int(h) for h in hydrant_ids),
        gas_stations=tuple(int(b_ids_arr[f]) for f in gas),
        civilians=tuple(int(b_ids_arr[f]) for f in civilians),
        fire_brigades=tuple(int(s) for s in brigades),
    )
    return City(
        name=f"procgen-{nx}x{ny}",
        building_ids=b_ids_arr,
        building_urn=urn,
        building_apexes=b_rings,
        building_xy=np.array([np.trunc(centroid(r)) for r in b_rings], dtype=np.float64).reshape(-1, 2),
        ground_area=np.array([int(abs(signed_area(r)) / 1e6) for r in b_rings], dtype=np.int64),
        floors=floors.astype(np.int64),
        code=code.astype(np.int64),
        importance=importance,
        road_ids=np.asarray(road_ids, dtype=np.int64),
        road_urn=r_urn,
        road_apexes=road_rings,
        road_xy=np.array([np.trunc(centroid(r)) for r in road_rings], dtype=np.float64).reshape(-1, 2),
        area_neighbours={a: tuple(sorted(set(v))) for a, v in neighbours.items()},
        scenario=scenario,
        building_edge_neighbours=b_doors,
    )


def _check(opt: CityOptions) -> None:
    nx, ny = opt.blocks
    if nx < 1 or ny < 1 or opt.lots_per_block < 1:
        raise ValueError(f"blocks and lots_per_block must be ≥ 1, got {opt.blocks}, {opt.lots_per_block}")
    if opt.rows_per_block not in (1, 2):
        raise ValueError(f"rows_per_block must be 1 or 2 (every building must face a road), got {opt.rows_per_block}")
    lo, hi = opt.building_fill
    if not 0.0 < lo <= hi <= 1.0:
        raise ValueError(f"building_fill must satisfy 0 < lo ≤ hi ≤ 1, got {opt.building_fill}")
    n = nx * ny * opt.lots_per_block * opt.rows_per_block
    if opt.n_refuges + opt.n_gas_stations > n:
        raise ValueError(f"{opt.n_refuges} refuges + {opt.n_gas_stations} gas stations exceed {n} buildings")
    n_sides = (ny + 1) * nx + ny * (nx + 1)
    if opt.n_hydrants > n_sides:
        raise ValueError(f"{opt.n_hydrants} hydrants exceed the {n_sides} road sides")


def _norm(p: Sequence[float]) -> np.ndarray:
    a = np.asarray(p, dtype=np.float64)
    if a.ndim != 1 or (a < 0).any() or a.sum() <= 0:
        raise ValueError(f"probabilities must be non-negative with a positive sum, got {list(p)}")
    return a / a.sum()


def _rect(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Counter-clockwise ring without the closing point."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
