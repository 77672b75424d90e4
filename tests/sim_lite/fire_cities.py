"""Hand-made cities and runners for the fire-model tests (SIMULATION.md §1.8 and §7's stand-alone setups)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim_lite.city import BUILDING, City
from sim_lite.fire import FireModel, FireParams, precompute

WORLD_MM = 200000.0  # §7 ran its isolated buildings and pairs in a 200 m wide air grid


@dataclass(frozen=True)
class Box:
    """An axis-aligned building: lower-left corner (mm), side (m), floors, building code, entity type."""

    x: float
    y: float
    side_m: float
    floors: int = 1
    code: int = 0
    urn: int = BUILDING


def box_city(boxes: list[Box], name: str = "boxes") -> City:
    rings = [
        np.array(
            [
                [b.x, b.y],
                [b.x + b.side_m * 1000, b.y],
                [b.x + b.side_m * 1000, b.y + b.side_m * 1000],
                [b.x, b.y + b.side_m * 1000],
            ],
            dtype=np.float64,
        )
        for b in boxes
    ]
    n = len(boxes)
    return City(
        name=name,
        building_ids=np.arange(1, n + 1, dtype=np.int64),
        building_urn=np.array([b.urn for b in boxes], dtype=np.int64),
        building_apexes=rings,
        building_xy=np.array([r.mean(axis=0) for r in rings]),
        ground_area=np.array([int(b.side_m * b.side_m) for b in boxes], dtype=np.int64),
        floors=np.array([b.floors for b in boxes], dtype=np.int64),
        code=np.array([b.code for b in boxes], dtype=np.int64),
        importance=np.ones(n, dtype=np.int64),
        road_ids=np.zeros(0, dtype=np.int64),
        road_urn=np.zeros(0, dtype=np.int64),
        road_apexes=[],
        road_xy=np.zeros((0, 2)),
        area_neighbours={},
    )


def isolated(side_m: float, floors: int, code: int) -> City:
    """One building centred in the 200 m world."""
    x0 = (WORLD_MM - side_m * 1000) / 2
    return box_city([Box(x0, x0, side_m, floors, code)])


def pair(side_m: float, floors: int, gap_m: float) -> City:
    """Two identical wooden buildings A (index 0), B (index 1) side by side along x, `gap_m` apart."""
    s = side_m * 1000
    x0 = WORLD_MM / 2 - s - gap_m * 500
    y0 = (WORLD_MM - s) / 2
    return box_city([Box(x0, y0, side_m, floors, 0), Box(x0 + s + gap_m * 1000, y0, side_m, floors, 0)])


def world_model(city: City, seed: int = 0, params: FireParams | None = None, weights=None) -> FireModel:
    """A model of `city` with the 200 m air grid of §7, no disk cache."""
    params = params or FireParams(ray_seed=1023 + seed)
    pre = precompute(city, params, use_cache=False, grid_bounds=(0.0, 0.0, WORLD_MM, WORLD_MM))
    return FireModel(city, params, rng=np.random.default_rng(seed), precomputed=pre, weights=weights)


def facing_wall_weight(side_m: float, gap_m: float, n: int = 20000) -> float:
    """Expected w_A→B for two squares `gap_m` apart: only rays from A's facing wall (a quarter of A's rays)
    can hit B, and a ray from a point at s along it does when its direction falls in the angle B subtends."""
    s = (np.arange(n) + 0.5) / n * side_m
    angle = np.arctan(s / gap_m) + np.arctan((side_m - s) / gap_m) if gap_m > 0 else np.full(n, np.pi)
    return float(0.25 * angle.mean() / (2 * np.pi))
