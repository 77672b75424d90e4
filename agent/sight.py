"""Line of sight as the kernel computes it, to plan *where to stand* to see a building (PROTOCOL.md §5.8).

The kernel's perception casts `perception.los.ray-count` rays of `perception.los.max-distance` from the
agent's X, Y (ray i points along (sin a, cos a), a = 2πi/count). Each ray reports every area whose edge it
crosses, up to and including the first *blocking* line: a building edge without a neighbour (a wall).
Road edges and building edges that open onto a neighbour (doors) never block.

`SightMap` precomputes, from the map's outlines alone, which buildings each area's centre sees: the
tactics use it to pick vantage areas (a spot from which the target is in view, so the brigade sees it go
out) and lookouts (a few spots that together see most buildings). It is a prediction: a brigade that stands
off its area's centre, or a ray grazing a corner, can see a little more or less, and the tactics treat a
vantage that did not show its building as wrong (see `agent.tactics`).

World-agnostic: built from plain arrays (area ids, centres, edge segments with their neighbour), so the
live agent and sim_lite can share it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: Kernel defaults when the config lacks the keys (rcrs-server LineOfSightPerception).
DEFAULT_VIEW_DISTANCE_MM = 30000
DEFAULT_RAY_COUNT = 72


@dataclass(frozen=True, eq=False)
class Walls:
    """Every area edge as a segment: (x0, y0, x1, y1), the area index it belongs to, and whether it blocks."""

    seg: np.ndarray  # float64 [S, 4]
    owner: np.ndarray  # int64 [S] area index
    blocking: np.ndarray  # bool [S]

    @staticmethod
    def build(edges: Sequence[Sequence[tuple[int, int, int, int, int]]], is_building: Sequence[bool]) -> Walls:
        """`edges[k]`: area k's edges as (x0, y0, x1, y1, neighbour id or 0); `is_building[k]`: its family."""
        seg: list[tuple[float, float, float, float]] = []
        owner: list[int] = []
        blocking: list[bool] = []
        for k, area_edges in enumerate(edges):
            for x0, y0, x1, y1, nb in area_edges:
                seg.append((float(x0), float(y0), float(x1), float(y1)))
                owner.append(k)
                blocking.append(bool(is_building[k]) and not nb)
        return Walls(np.asarray(seg, dtype=np.float64).reshape(-1, 4), np.asarray(owner, dtype=np.int64),
                     np.asarray(blocking, dtype=bool))


def visible_areas(walls: Walls, point: tuple[float, float], view_distance: float = DEFAULT_VIEW_DISTANCE_MM,
                  ray_count: int = DEFAULT_RAY_COUNT) -> np.ndarray:
    """Sorted indices of the areas the kernel's rays from `point` report (the area one stands in excluded
    unless a ray crosses one of its edges, as in the kernel)."""
    px, py = float(point[0]), float(point[1])
    s = walls.seg
    r = float(view_distance)
    near = ((np.minimum(s[:, 0], s[:, 2]) <= px + r) & (np.maximum(s[:, 0], s[:, 2]) >= px - r)
            & (np.minimum(s[:, 1], s[:, 3]) <= py + r) & (np.maximum(s[:, 1], s[:, 3]) >= py - r))
    idx = np.flatnonzero(near)
    if idx.size == 0:
        return np.zeros(0, dtype=np.int64)
    s = s[idx]
    ang = np.arange(ray_count, dtype=np.float64) * (2.0 * math.pi / ray_count)
    dx = (np.sin(ang) * r)[:, None]  # [R, 1] ray direction scaled to its length
    dy = (np.cos(ang) * r)[:, None]
    ex = (s[:, 2] - s[:, 0])[None, :]  # [1, S]
    ey = (s[:, 3] - s[:, 1])[None, :]
    qx = (s[:, 0] - px)[None, :]
    qy = (s[:, 1] - py)[None, :]
    den = dx * ey - dy * ex  # cross(ray, edge); 0: parallel, never an intersection (as in the kernel)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qx * ey - qy * ex) / den  # along the ray
        u = (qx * dy - qy * dx) / den  # along the edge
    hit = (den != 0) & (t > 0) & (t <= 1) & (u >= 0) & (u <= 1)
    block = hit & walls.blocking[idx][None, :]
    t_block = np.where(block, t, np.inf).min(axis=1, initial=np.inf)  # [R] first wall, inf: none
    seen = hit & (t <= t_block[:, None])
    cols = np.flatnonzero(seen.any(axis=0))
    return np.unique(walls.owner[idx[cols]])


@dataclass(frozen=True, eq=False)
class SightMap:
    """Which buildings each area's centre sees, and from which areas each building is seen (both CSR).

    `area_ptr/area_sees`: buildings (MapStatic indices) seen from area k are
    ``area_sees[area_ptr[k]:area_ptr[k+1]]``; `building_ptr/building_seen_from` is the transpose.
    """

    area_ptr: np.ndarray
    area_sees: np.ndarray
    building_ptr: np.ndarray
    building_seen_from: np.ndarray
    view_distance: float

    @staticmethod
    def build(walls: Walls, area_xy: np.ndarray, area_building: np.ndarray, n_buildings: int,
              view_distance: float = DEFAULT_VIEW_DISTANCE_MM, ray_count: int = DEFAULT_RAY_COUNT) -> SightMap:
        """`area_building[k]`: the MapStatic index of area k if it is a building, else -1."""
        n_areas = len(area_xy)
        rows: list[np.ndarray] = []
        for k in range(n_areas):
            seen = area_building[visible_areas(walls, (area_xy[k, 0], area_xy[k, 1]), view_distance, ray_count)]
            seen = seen[seen >= 0]
            if area_building[k] >= 0:  # standing inside a building one perceives it (its own walls)
                seen = np.union1d(seen, [area_building[k]])
            rows.append(np.unique(seen).astype(np.int64))
        return SightMap.from_rows(rows, n_buildings, view_distance)

    @staticmethod
    def from_rows(rows: Sequence[np.ndarray], n_buildings: int, view_distance: float) -> SightMap:
        ptr = np.zeros(len(rows) + 1, dtype=np.int64)
        ptr[1:] = np.cumsum([len(r) for r in rows])
        sees = np.concatenate(rows).astype(np.int64) if ptr[-1] else np.zeros(0, dtype=np.int64)
        area_of = np.repeat(np.arange(len(rows), dtype=np.int64), np.diff(ptr))
        order = np.argsort(sees, kind="stable")
        bptr = np.zeros(n_buildings + 1, dtype=np.int64)
        bptr[1:] = np.cumsum(np.bincount(sees, minlength=n_buildings))
        return SightMap(ptr, sees, bptr, area_of[order], float(view_distance))

    def sees(self, area: int) -> np.ndarray:
        return self.area_sees[self.area_ptr[area]:self.area_ptr[area + 1]]

    def sees_any(self, areas: Sequence[int]) -> np.ndarray:
        """The buildings seen from any of `areas` (with repeats), in one gather."""
        idx = np.asarray(areas, dtype=np.int64)
        start, stop = self.area_ptr[idx], self.area_ptr[idx + 1]
        lengths = stop - start
        total = int(lengths.sum())
        if total == 0:
            return np.zeros(0, dtype=np.int64)
        offsets = np.repeat(start - np.cumsum(lengths) + lengths, lengths)
        return self.area_sees[offsets + np.arange(total)]

    def seen_from(self, building: int) -> np.ndarray:
        return self.building_seen_from[self.building_ptr[building]:self.building_ptr[building + 1]]
