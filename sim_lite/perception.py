"""Line-of-sight perception as the kernel computes it (PROTOCOL.md §5.8), and the team's beliefs built from it.

**What one brigade sees** (the kernel's `LineOfSightPerception`): from the brigade's X, Y, `ray_count` rays of
length `max_distance`, the i-th at angle 2πi/n measured from +y towards +x. A ray meets the outline edges of
the buildings near it; every building whose edge it meets is seen, in order of distance, up to and including
the first *wall* (a building edge with no neighbour across it; doors and road edges never block). A ray
that starts inside a building therefore sees that building and, through its doors, beyond. A human is seen
when it lies inside the ±`max_distance` square around the brigade and the straight line to it crosses no
wall before reaching it. Reported values: a building's FIERYNESS and TEMPERATURE (an integer, as the fire
simulator writes it), another human's HP and DAMAGE rounded half up to `precision.hp` / `precision.damage`.
Road edges are left out here: they never block and sim_lite reports no roads.

The geometry is precomputed once per city (`LineOfSight`): every building edge with its owner and whether it
blocks, bucketed in a grid of `max_distance` cells so a query tests only the edges in the 3 × 3 cells around
it. One query casts all rays against those edges at once (numpy), the parts of each ray–edge test that do
not depend on where the rays start tabled once per city; results are kept per position, since brigades spend
most steps standing (extinguishing, refilling). The buildings seen from every area centre of
the city are also computed up front and stored in the on-disk cache (`sim_lite.cache`), so a later process
on the same map starts with them.

**What the team believes** (`TeamBelief`): the union of its brigades' perceptions folded in step by step,
the way the live agent's `agent.world.WorldModel` merges every KASense of the team — the last value seen of
each building, with the step it was last seen (`last_seen`, `agent.world.NEVER_SEEN` before the first
sighting; unseen buildings read as UNBURNT at 0°, as the live model shows them), and every civilian seen at
least once with its last seen position, HP and damage. A brigade's own position and water are always exact
(each brigade's own KASense carries them).
"""

from __future__ import annotations

import hashlib
import logging
import math
import weakref
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agent.world import NEVER_SEEN
from sim_lite import cache
from sim_lite.city import City
from sim_lite.rcrs_cfg import read_cfg

log = logging.getLogger(__name__)

# The kernel's code defaults (LineOfSightPerception), used for keys a map's perception.cfg does not set.
CODE_DEFAULT_RAYS = 720
CODE_DEFAULT_DISTANCE = 30000
CODE_DEFAULT_HP_PRECISION = 1000
CODE_DEFAULT_DAMAGE_PRECISION = 100
PERCEPTION_KEYS = {
    "max_distance": "perception.los.max-distance",
    "ray_count": "perception.los.ray-count",
    "hp_precision": "perception.los.precision.hp",
    "damage_precision": "perception.los.precision.damage",
}
PERCEPTION_MODES = ("los", "omniscient")
MEMO_SIZE = 8192  # positions whose sight is kept in memory per city
# Cities with at least this many areas keep their per-area sight in the disk cache (small, procedural training
# cities cast it in milliseconds and would only fill the cache).
DISK_CACHE_MIN_AREAS = 500
_PARALLEL = 1e-9  # |cross| / (|ray|·|edge|) below this: parallel, no intersection (the kernel returns NaN)


@dataclass(frozen=True)
class PerceptionConfig:
    """`perception.los.*` of a map. Defaults: the values every shipped map's `perception.cfg` sets."""

    max_distance: int = 30000  # mm
    ray_count: int = 72
    hp_precision: int = 1000
    damage_precision: int = 50

    def __post_init__(self) -> None:
        if self.max_distance <= 0 or self.ray_count <= 0 or self.hp_precision <= 0 or self.damage_precision <= 0:
            raise ValueError(f"perception settings must be positive, got {self}")


def read_perception_config(map_dir: str | Path) -> PerceptionConfig:
    """`perception.los.*` from an RCRS map's `config/perception.cfg`; the kernel's code defaults for keys the
    file does not set (and the shipped values when there is no file at all)."""
    path = Path(map_dir) / "config" / "perception.cfg"
    if not path.is_file():
        return PerceptionConfig()
    keys = read_cfg(path)
    defaults = {"max_distance": CODE_DEFAULT_DISTANCE, "ray_count": CODE_DEFAULT_RAYS,
                "hp_precision": CODE_DEFAULT_HP_PRECISION, "damage_precision": CODE_DEFAULT_DAMAGE_PRECISION}
    values = {}
    for name, key in PERCEPTION_KEYS.items():
        raw = keys.get(key)
        try:
            values[name] = defaults[name] if raw is None else int(raw)
        except ValueError:
            raise ValueError(f"{path}: {key}={raw!r} is not an integer") from None
    return PerceptionConfig(**values)


def round_to_precision(values: np.ndarray, precision: int) -> np.ndarray:
    """The kernel's rounding of another human's HP / damage: half up to a multiple of `precision`
    (precision 1 leaves the value alone, as the kernel does)."""
    v = np.asarray(values, dtype=np.int64)
    if precision == 1:
        return v.copy()
    if precision % 2 == 0:  # half up: the same multiple as below, in three operations instead of five
        return (v + precision // 2) // precision * precision
    rem = v % precision
    return v - rem + np.where(rem >= precision // 2, precision, 0)


# ------------------------------------------------------------------------------------------ geometry


def building_doors(city: City) -> list[np.ndarray]:
    """Per building, a bool per edge (apex k -> k+1): True where another area lies across it (not a wall).

    From `City.building_edge_neighbours` when the city has it (GML maps, procedural cities). Otherwise each of
    the building's movement-graph neighbours gets one door: the edge whose midpoint is nearest to that
    neighbour's centre (hand-made cities list neighbours but no per-edge data)."""
    if city.building_edge_neighbours is not None:
        return [np.asarray(nb, dtype=np.int64) != 0 for nb in city.building_edge_neighbours]
    out = []
    for i, bid in enumerate(city.building_ids.tolist()):
        ring = city.building_apexes[i]
        doors = np.zeros(len(ring), dtype=bool)
        mid = (ring + np.roll(ring, -1, axis=0)) / 2.0
        for nb in city.area_neighbours.get(int(bid), ()):
            c = city.area_xy(int(nb))
            doors[int(np.argmin(np.hypot(*(mid - c).T)))] = True
        out.append(doors)
    return out


@dataclass(frozen=True, eq=False)
class Edges:
    """Building outline edges: edge k runs (x1, y1) -> (x2, y2), belongs to building `owner[k]`, blocks sight
    when `wall[k]`."""

    x1: np.ndarray
    y1: np.ndarray
    x2: np.ndarray
    y2: np.ndarray
    owner: np.ndarray
    wall: np.ndarray

    @staticmethod
    def of(city: City) -> Edges:
        doors = building_doors(city)
        rings = city.building_apexes
        if not rings:
            z = np.zeros(0)
            return Edges(z, z, z, z, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=bool))
        a = np.concatenate(rings)
        b = np.concatenate([np.roll(r, -1, axis=0) for r in rings])
        owner = np.concatenate([np.full(len(r), i, dtype=np.int64) for i, r in enumerate(rings)])
        wall = ~np.concatenate(doors)
        return Edges(a[:, 0].copy(), a[:, 1].copy(), b[:, 0].copy(), b[:, 1].copy(), owner, wall)

    def __len__(self) -> int:
        return int(self.x1.shape[0])

    def __post_init__(self) -> None:
        # Each edge's direction and length, once (every cast tests dozens of rays against them).
        object.__setattr__(self, "dx", self.x2 - self.x1)
        object.__setattr__(self, "dy", self.y2 - self.y1)
        object.__setattr__(self, "length", np.hypot(self.dx, self.dy))


def _crossings(px: float, py: float, dx: np.ndarray, dy: np.ndarray, e: Edges, idx: np.ndarray,
               length: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Segments from (px, py) along (dx, dy) [S] against edges `idx` [K]: (t [S, K], hit [S, K]).

    t is the fraction of the segment at which it meets the edge (any value where there is no hit); hit holds
    where 0 < t ≤ 1 and the crossing lies on the edge (its ends included), the kernel's test. `length`: the
    segments' lengths, ``np.hypot(dx, dy)``, when the caller has them already."""
    ex = e.dx[idx]
    ey = e.dy[idx]
    cx = e.x1[idx] - px
    cy = e.y1[idx] - py
    dxs, dys = dx[:, None], dy[:, None]
    d = dxs * ey - dys * ex
    scale = (np.hypot(dx, dy) if length is None else length)[:, None] * e.length[idx]
    ok = np.abs(d) > _PARALLEL * np.maximum(scale, 1e-300)
    d[~ok] = 1.0  # parallel: no hit whatever t and u say (and no division by zero, so no errstate needed)
    t = (cx * ey - cy * ex) / d
    u = (cx * dys - cy * dxs) / d
    hit = ok & (t > 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)
    return t, hit


def _ray_edge_tables(e: Edges, dx: np.ndarray, dy: np.ndarray, length: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What `_crossings` computes for a ray and an edge without the ray's start, for every edge × ray ([E, S]):
    the cross product (1.0 where the two are parallel) and whether they are not parallel. The same expressions
    as `_crossings`, so a cast from the tables gives its numbers bit for bit. Memory: 9 bytes per edge and ray
    (Sakae, 72 rays: 2.6 MB)."""
    d = dx[:, None] * e.dy[None, :] - dy[:, None] * e.dx[None, :]
    ok = np.abs(d) > _PARALLEL * np.maximum(length[:, None] * e.length[None, :], 1e-300)
    d[~ok] = 1.0
    return np.ascontiguousarray(d.T), np.ascontiguousarray(ok.T)


class LineOfSight:
    """The kernel's line-of-sight perception on one city (see the module docstring)."""

    def __init__(self, city: City, config: PerceptionConfig | None = None, *, use_disk_cache: bool = True) -> None:
        self.config = config or PerceptionConfig()
        self.n_buildings = city.n_buildings
        self.edges = e = Edges.of(city)
        r = float(self.config.max_distance)
        angles = np.arange(self.config.ray_count) * (2.0 * np.pi / self.config.ray_count)
        self._ray_dx = np.sin(angles) * r
        self._ray_dy = np.cos(angles) * r
        self._ray_len = np.hypot(self._ray_dx, self._ray_dy)  # once, not at every cast
        self._cross, self._crosses = _ray_edge_tables(e, self._ray_dx, self._ray_dy, self._ray_len)
        # Grid of r × r cells: edge k is listed in every cell its bounding box touches.
        self._cell = r
        lo_x = np.minimum(e.x1, e.x2)
        hi_x = np.maximum(e.x1, e.x2)
        lo_y = np.minimum(e.y1, e.y2)
        hi_y = np.maximum(e.y1, e.y2)
        self._box = (lo_x, hi_x, lo_y, hi_y)
        self._grid: dict[tuple[int, int], np.ndarray] = {}
        self._block: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}
        self._last_near: tuple[float, float, np.ndarray] | None = None
        if len(e):
            cx0, cx1 = np.floor(lo_x / r).astype(np.int64), np.floor(hi_x / r).astype(np.int64)
            cy0, cy1 = np.floor(lo_y / r).astype(np.int64), np.floor(hi_y / r).astype(np.int64)
            cells: dict[tuple[int, int], list[int]] = {}
            for k in range(len(e)):
                for i in range(int(cx0[k]), int(cx1[k]) + 1):
                    for j in range(int(cy0[k]), int(cy1[k]) + 1):
                        cells.setdefault((i, j), []).append(k)
            self._grid = {c: np.asarray(v, dtype=np.int64) for c, v in cells.items()}
        self._memo: OrderedDict[tuple[float, float], np.ndarray] = OrderedDict()
        self._preloaded: OrderedDict[tuple[float, float], np.ndarray] = OrderedDict()
        self._area_xy = np.concatenate([city.building_xy, city.road_xy]).astype(np.float64).reshape(-1, 2)
        self._preload(city, use_disk_cache)

    # ---- queries ---------------------------------------------------------------------------------------
    def _near(self, x: float, y: float) -> np.ndarray:
        """Edges whose bounding box meets the ±max_distance square around (x, y) (read-only: the last query's
        answer is kept, as a new position is asked for its buildings and then for its humans)."""
        last = self._last_near
        if last is not None and last[0] == x and last[1] == y:
            return last[2]
        r = self._cell
        i, j = math.floor(x / r), math.floor(y / r)
        block = self._block.get((i, j))
        if block is None:  # the edges of the 3 × 3 cells around cell (i, j) and their boxes, once per cell
            parts = [self._grid[c] for c in ((i + a, j + b) for a in (-1, 0, 1) for b in (-1, 0, 1))
                     if c in self._grid]
            cand = np.unique(np.concatenate(parts)) if parts else np.zeros(0, dtype=np.int64)
            block = self._block[(i, j)] = (cand, *(side[cand] for side in self._box))
        cand, lo_x, hi_x, lo_y, hi_y = block
        if cand.size == 0:
            return cand
        keep = (hi_x >= x - r) & (lo_x <= x + r) & (hi_y >= y - r) & (lo_y <= y + r)
        near = cand[keep]
        self._last_near = (x, y, near)
        return near

    def _cast(self, x: float, y: float) -> np.ndarray:
        """`_crossings` of every ray against the edges near (x, y), edge by ray ([K, S]), with the parts that
        do not depend on (x, y) taken from the tables: the same numbers, at every pair, as `_crossings`."""
        idx = self._near(x, y)
        if idx.size == 0:
            return np.zeros(0, dtype=np.int64)
        e = self.edges
        ex, ey = e.dx[idx], e.dy[idx]
        cx, cy = e.x1[idx] - x, e.y1[idx] - y
        d = self._cross[idx]
        t = (cx * ey - cy * ex)[:, None] / d
        u = (cx[:, None] * self._ray_dy - cy[:, None] * self._ray_dx) / d
        hit = (t > 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0) & self._crosses[idx]  # `_crossings`' hit
        # Per ray, the first wall (inf: none); an edge is seen where a ray meets it no farther than that.
        stop = np.minimum.reduce(t, axis=0, where=hit & e.wall[idx][:, None], initial=np.inf)
        seen = np.logical_or.reduce(t <= stop, axis=1, where=hit, initial=False)
        return np.bincount(e.owner[idx[seen]]).nonzero()[0]  # the owners, sorted, once each

    def buildings_seen(self, x: float, y: float) -> np.ndarray:
        """Sorted indices of the buildings a brigade at (x, y) sees (int64, read-only)."""
        key = (float(x), float(y))
        hit = self._memo.get(key)
        if hit is not None:
            self._memo.move_to_end(key)
            return hit
        out = self._cast(*key)
        out.setflags(write=False)
        self._memo[key] = out
        if len(self._memo) > MEMO_SIZE:
            self._memo.popitem(last=False)
        return out

    def humans_seen(self, x: float, y: float, hx: np.ndarray, hy: np.ndarray) -> np.ndarray:
        """Bool mask: which humans at (hx, hy) a brigade at (x, y) sees (inside the square, no wall between)."""
        hx = np.asarray(hx, dtype=np.float64)
        hy = np.asarray(hy, dtype=np.float64)
        r = float(self.config.max_distance)
        inside = (np.abs(hx - x) <= r) & (np.abs(hy - y) <= r)
        out = np.zeros(hx.shape, dtype=bool)
        cand = inside.nonzero()[0]
        if cand.size == 0:
            return out
        idx = self._near(x, y)
        idx = idx[self.edges.wall[idx]]
        if idx.size == 0:
            out[cand] = True
            return out
        t, hit = _crossings(x, y, hx[cand] - x, hy[cand] - y, self.edges, idx)
        # Visible when no wall cuts the line before the human (a wall exactly at it still lets it be seen).
        out[cand] = ~(hit & (t < 1.0)).any(axis=1)
        return out

    # ---- per-map precomputation --------------------------------------------------------------------
    def _cache_key(self) -> str:
        e = self.edges
        h = hashlib.sha256()
        for arr in (e.x1, e.y1, e.x2, e.y2, e.owner, e.wall.astype(np.int8), self._area_xy):
            h.update(np.ascontiguousarray(arr).tobytes())
        c = self.config
        h.update(f"los/1 {c.max_distance} {c.ray_count}".encode())
        return h.hexdigest()[:32]

    def _preload(self, city: City, use_disk_cache: bool) -> None:
        """Sight from every area centre (where brigades stand most): from the disk cache, or cast and stored."""
        n = len(self._area_xy)
        if n == 0 or len(self.edges) == 0:
            return
        use_disk_cache = use_disk_cache and n >= DISK_CACHE_MIN_AREAS
        key = self._cache_key() if use_disk_cache else ""
        data = cache.load("los", key, ("ptr", "idx")) if use_disk_cache else None
        if data is not None and len(data["ptr"]) == n + 1:
            ptr, idx = data["ptr"], data["idx"]
            rows = [idx[ptr[k]:ptr[k + 1]].astype(np.int64) for k in range(n)]
        else:
            rows = [self._cast(float(px), float(py)) for px, py in self._area_xy]
            if use_disk_cache:
                ptr = np.zeros(n + 1, dtype=np.int64)
                ptr[1:] = np.cumsum([len(rw) for rw in rows])
                idx = np.concatenate(rows) if ptr[-1] else np.zeros(0, dtype=np.int64)
                cache.store("los", key, {"ptr": ptr, "idx": idx.astype(np.int32)})
        for (px, py), row in zip(self._area_xy.tolist(), rows, strict=True):
            row.setflags(write=False)
            self._memo[(float(px), float(py))] = row
        self._preloaded = OrderedDict(self._memo)

    def forget_positions(self) -> None:
        """Drop the sight of positions met so far, keeping the per-area precomputation (benchmarks: a cold run)."""
        self._memo = OrderedDict(self._preloaded)


_SIGHTS: weakref.WeakKeyDictionary[City, dict[PerceptionConfig, LineOfSight]] = weakref.WeakKeyDictionary()


def line_of_sight(city: City, config: PerceptionConfig | None = None) -> LineOfSight:
    """The city's `LineOfSight` for `config`, built once per city and kept while the city lives."""
    config = config or PerceptionConfig()
    per_city = _SIGHTS.setdefault(city, {})
    los = per_city.get(config)
    if los is None:
        los = per_city[config] = LineOfSight(city, config)
    return los


# ------------------------------------------------------------------------------------------ beliefs


class TeamBelief:
    """What a team of brigades knows of the buildings and civilians (see the module docstring)."""

    def __init__(self, n_buildings: int, civilian_ids: np.ndarray, config: PerceptionConfig) -> None:
        self.config = config
        self.fieryness = np.zeros(n_buildings, dtype=np.int64)
        self.temperature = np.zeros(n_buildings, dtype=np.float64)
        self.last_seen = np.full(n_buildings, NEVER_SEEN, dtype=np.int64)
        c = len(civilian_ids)
        self.civilian_ids = np.asarray(civilian_ids, dtype=np.int64)
        self.civ_known = np.zeros(c, dtype=bool)
        self.civ_last_seen = np.full(c, NEVER_SEEN, dtype=np.int64)
        self.civ_xy = np.zeros((c, 2), dtype=np.float64)
        self.civ_building = np.full(c, -1, dtype=np.int64)
        self.civ_hp = np.zeros(c, dtype=np.int64)
        self.civ_damage = np.zeros(c, dtype=np.int64)

    def observe(self, time: int, buildings: np.ndarray, fieryness: np.ndarray, temperature: np.ndarray,
                civilians: np.ndarray, civ_xy: np.ndarray, civ_building: np.ndarray, civ_hp: np.ndarray,
                civ_damage: np.ndarray) -> None:
        """Fold in one step's perception: `buildings` / `civilians` are the indices seen by any brigade; the
        other arrays are the true state (all buildings / all civilians), reported at the kernel's precision."""
        b = np.asarray(buildings, dtype=np.int64)
        if b.size:
            self.fieryness[b] = np.asarray(fieryness)[b]
            self.temperature[b] = np.trunc(np.asarray(temperature, dtype=np.float64)[b])  # int on the wire
            self.last_seen[b] = time
        c = np.asarray(civilians, dtype=np.int64)
        if c.size:
            self.civ_known[c] = True
            self.civ_last_seen[c] = time
            self.civ_xy[c] = np.asarray(civ_xy, dtype=np.float64)[c]
            self.civ_building[c] = np.asarray(civ_building)[c]
            self.civ_hp[c] = round_to_precision(np.asarray(civ_hp)[c], self.config.hp_precision)
            self.civ_damage[c] = round_to_precision(np.asarray(civ_damage)[c], self.config.damage_precision)


__all__ = [
    "PERCEPTION_MODES", "PerceptionConfig", "read_perception_config", "round_to_precision", "building_doors",
    "Edges", "LineOfSight", "line_of_sight", "TeamBelief",
]
