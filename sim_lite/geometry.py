"""Planar geometry for the fire model's per-map precomputation (SIMULATION.md §1.4).

Everything here works on building outlines given as ordered rings of apexes in mm (k × 2, no repeated
closing point) and is vectorised with numpy:

- polygon utilities: `signed_area`, `centroid`, `points_in_polygon` (the half-open insideness rule);
- `walls_of`: the wall segments of a set of rings, with the closing wall flagged;
- `cell_coverage`: the air cells under a footprint and their coverage p (the 100-point test);
- `sample_ray_hits`: the radiation-weight ray sampling (nearest wall hit by each ray).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Rays resolved against ever longer prefixes of their length: a hit found within the first L_k metres is the
# nearest hit, and candidate walls for a prefix are only those near the emitting building. Most rays hit a
# wall within a few metres, so few rays need the long (map-wide) search.
RAY_STAGES_MM = (10000.0, 40000.0, 120000.0)
# Cap on ray × wall test matrices, to bound memory on large maps.
MAX_TEST_ELEMENTS = 2_000_000
# Tolerance on the segment parameters: a ray starting exactly on another building's coincident wall (a shared
# wall) hits it at t = 0, as in the server's inclusive test.
_EPS = 1e-9


def signed_area(ring: np.ndarray) -> float:
    """Shoelace area of a ring, mm² (positive when counter-clockwise)."""
    x, y = ring[:, 0], ring[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def centroid(ring: np.ndarray) -> np.ndarray:
    """Area-weighted centroid of a ring (falls back to the apex mean for a degenerate ring)."""
    x, y = ring[:, 0], ring[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cross = x * yn - xn * y
    a = cross.sum() / 2.0
    if abs(a) < 1e-9:
        return ring.mean(axis=0)
    cx = ((x + xn) * cross).sum() / (6.0 * a)
    cy = ((y + yn) * cross).sum() / (6.0 * a)
    return np.array([cx, cy])


def points_in_polygon(px: np.ndarray, py: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Crossing-number insideness with the half-open rule of Java AWT shapes.

    A point on the boundary is inside only if the interior lies towards +x or +y: min-x / min-y sides count,
    max sides do not. Counting an edge when ``(y1 > py) != (y2 > py)`` and ``px < x_cross`` gives exactly that.
    """
    x1, y1 = ring[:, 0], ring[:, 1]
    x2, y2 = np.roll(x1, -1), np.roll(y1, -1)
    pyc = py[:, None]
    crosses = (y1 > pyc) != (y2 > pyc)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = x1 + (pyc - y1) * (x2 - x1) / (y2 - y1)
    left = px[:, None] < x_cross
    return (np.count_nonzero(crosses & left, axis=1) & 1).astype(bool)


@dataclass(frozen=True)
class Walls:
    """Wall segments of many rings: wall k runs (x1, y1) -> (x2, y2) and belongs to building `owner[k]`."""

    x1: np.ndarray
    y1: np.ndarray
    x2: np.ndarray
    y2: np.ndarray
    owner: np.ndarray  # int64 building index
    closing: np.ndarray  # bool: last apex -> first apex

    @property
    def length(self) -> np.ndarray:
        return np.hypot(self.x2 - self.x1, self.y2 - self.y1)

    def __len__(self) -> int:
        return int(self.x1.shape[0])


def walls_of(rings: list[np.ndarray]) -> Walls:
    """All walls of all rings; zero-length walls are dropped (the server ignores them)."""
    parts = []
    for b, ring in enumerate(rings):
        k = len(ring)
        if k < 2:
            continue
        a, nxt = ring, np.roll(ring, -1, axis=0)
        closing = np.zeros(k, dtype=bool)
        closing[-1] = True
        keep = np.any(a != nxt, axis=1)
        parts.append((a[keep], nxt[keep], np.full(int(keep.sum()), b, dtype=np.int64), closing[keep]))
    if not parts:
        z = np.zeros(0)
        return Walls(z, z, z, z, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool))
    a = np.concatenate([p[0] for p in parts]).astype(np.float64)
    b = np.concatenate([p[1] for p in parts]).astype(np.float64)
    return Walls(
        a[:, 0],
        a[:, 1],
        b[:, 0],
        b[:, 1],
        np.concatenate([p[2] for p in parts]),
        np.concatenate([p[3] for p in parts]),
    )


def cell_coverage(
    ring: np.ndarray, min_x: float, min_y: float, cell: float, nx: int, ny: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Air cells (i, j) under a footprint with their coverage p in 1..100 (SIMULATION.md §1.4 step 3).

    p counts the lattice points ``(min_x + i·S + a·S/10, min_y + j·S + b·S/10)``, a, b in 0..9, inside the
    footprint. Only cells in the footprint's bounding box can have p > 0; cells with p = 0 are dropped.
    """
    lo = np.floor((ring.min(axis=0) - (min_x, min_y)) / cell).astype(np.int64)
    hi = np.floor((ring.max(axis=0) - (min_x, min_y)) / cell).astype(np.int64)
    i0, j0 = max(int(lo[0]), 0), max(int(lo[1]), 0)
    i1, j1 = min(int(hi[0]), nx - 1), min(int(hi[1]), ny - 1)
    if i1 < i0 or j1 < j0:
        e = np.zeros(0, dtype=np.int64)
        return e, e, e
    ci, cj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1), indexing="ij")
    ci, cj = ci.ravel(), cj.ravel()
    step = np.arange(10) * (cell / 10.0)
    p = np.zeros(len(ci), dtype=np.int64)
    chunk = max(1, MAX_TEST_ELEMENTS // (100 * len(ring)))  # bound the points × edges matrices
    for lo in range(0, len(ci), chunk):
        sl = slice(lo, lo + chunk)
        ox = (min_x + ci[sl] * cell)[:, None, None] + step[None, :, None]  # [cells, a, b]
        oy = (min_y + cj[sl] * cell)[:, None, None] + step[None, None, :]
        ox, oy = np.broadcast_arrays(ox, oy)
        p[sl] = points_in_polygon(ox.ravel(), oy.ravel(), ring).reshape(-1, 100).sum(axis=1)
    keep = p > 0
    return ci[keep], cj[keep], p[keep].astype(np.int64)


def _nearest_hits(
    sx: np.ndarray,
    sy: np.ndarray,
    dx: np.ndarray,
    dy: np.ndarray,
    t_max: float,
    walls: Walls,
    cand: np.ndarray,
    emitter: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """For rays start (sx, sy) + t·(dx, dy), the nearest candidate wall hit with t in [0, t_max].

    Returns (wall index or -1, t). The emitting wall `emitter[r]` is never a hit.
    """
    n = len(sx)
    best_wall = np.full(n, -1, dtype=np.int64)
    best_t = np.full(n, np.inf)
    if n == 0 or len(cand) == 0:
        return best_wall, best_t
    chunk = max(1, MAX_TEST_ELEMENTS // len(cand))
    ray_len = np.hypot(dx, dy)
    cand = np.sort(cand)
    qx, qy = walls.x1[cand], walls.y1[cand]
    ex, ey = walls.x2[cand] - qx, walls.y2[cand] - qy
    for lo in range(0, n, chunk):
        sl = slice(lo, min(n, lo + chunk))
        rdx, rdy = dx[sl, None], dy[sl, None]
        denom = rdx * ey - rdy * ex
        wx, wy = qx - sx[sl, None], qy - sy[sl, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wx * ey - wy * ex) / denom
            u = (wx * rdy - wy * rdx) / denom
        ok = (t >= -_EPS) & (t <= t_max) & (u >= -_EPS) & (u <= 1.0 + _EPS)
        ok &= cand[None, :] != emitter[sl, None]
        # Distances compared in whole mm, ties going to the first wall in map order: as in the server, where
        # the crossing point is truncated to int mm and only a strictly nearer wall replaces the best one.
        # This decides which of two coincident (shared) walls a ray from inside a building hits.
        dist = np.where(ok, np.floor(t * ray_len[sl, None]), np.inf)
        k = np.argmin(dist, axis=1)
        rows = np.arange(dist.shape[0])
        hit = np.isfinite(dist[rows, k])
        best_wall[sl] = np.where(hit, cand[k], -1)
        best_t[sl] = np.where(hit, t[rows, k], np.inf)
    return best_wall, best_t


def sample_ray_hits(
    walls: Walls, ray_rate: float, max_distance: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray sampling for the radiation weights (SIMULATION.md §1.4 step 4).

    Wall k emits ⌈L_k·ray_rate⌉ rays from uniformly random points on it, in uniformly random directions,
    each a segment `max_distance` long; the first wall each ray crosses (any wall but the emitting one) is
    its hit. As the server does, the start point is truncated to whole mm and so is the ray's offset vector.

    Returns (ray_owner, hit_owner, rays_per_building): the emitting building of every ray, the building whose
    wall it hits first (-1 if none), and the number of rays each building emits.
    """
    n_walls = len(walls)
    n_buildings = int(walls.owner.max()) + 1 if n_walls else 0
    if n_walls == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e, np.zeros(0, dtype=np.int64)
    rays_per_wall = np.ceil(walls.length * ray_rate).astype(np.int64)
    ray_wall = np.repeat(np.arange(n_walls), rays_per_wall)
    n_rays = len(ray_wall)
    s = rng.random(n_rays)
    angle = rng.random(n_rays) * 2.0 * np.pi
    sx = np.floor(walls.x1[ray_wall] + s * (walls.x2[ray_wall] - walls.x1[ray_wall]))
    sy = np.floor(walls.y1[ray_wall] + s * (walls.y2[ray_wall] - walls.y1[ray_wall]))
    dx = np.trunc(np.sin(angle) * max_distance)
    dy = np.trunc(np.cos(angle) * max_distance)
    ray_owner = walls.owner[ray_wall]
    hit_wall = np.full(n_rays, -1, dtype=np.int64)

    wx0 = np.minimum(walls.x1, walls.x2)
    wx1 = np.maximum(walls.x1, walls.x2)
    wy0 = np.minimum(walls.y1, walls.y2)
    wy1 = np.maximum(walls.y1, walls.y2)
    wall_order = np.argsort(walls.owner, kind="stable")
    wall_ptr = np.searchsorted(walls.owner[wall_order], np.arange(n_buildings + 1))
    ray_order = np.argsort(ray_owner, kind="stable")
    ray_ptr = np.searchsorted(ray_owner[ray_order], np.arange(n_buildings + 1))
    stages = [d for d in RAY_STAGES_MM if d < max_distance] + [max_distance]

    for b in range(n_buildings):
        rays = ray_order[ray_ptr[b] : ray_ptr[b + 1]]
        if len(rays) == 0:
            continue
        own = wall_order[wall_ptr[b] : wall_ptr[b + 1]]
        bx0, bx1 = wx0[own].min(), wx1[own].max()
        by0, by1 = wy0[own].min(), wy1[own].max()
        pending = rays
        for reach in stages:
            near = np.flatnonzero(
                (wx1 >= bx0 - reach) & (wx0 <= bx1 + reach) & (wy1 >= by0 - reach) & (wy0 <= by1 + reach)
            )
            wall, _ = _nearest_hits(
                sx[pending],
                sy[pending],
                dx[pending],
                dy[pending],
                reach / max_distance,
                walls,
                near,
                ray_wall[pending],
            )
            found = wall >= 0
            hit_wall[pending[found]] = wall[found]
            pending = pending[~found]
            if len(pending) == 0:
                break
    hit_owner = np.where(hit_wall >= 0, walls.owner[np.maximum(hit_wall, 0)], -1)
    rays_per_building = np.bincount(walls.owner, weights=rays_per_wall, minlength=n_buildings).astype(
        np.int64
    )
    return ray_owner, hit_owner, rays_per_building
