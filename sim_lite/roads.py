"""The movement graph of a `City` and shortest paths along it.

Nodes are areas: building i is node i, road j is node N + j. Edges are `City.area_neighbours` (passable
shared edges), weighted by the Euclidean distance between the two areas' centres, so a path is walked
centre to centre as the traffic simulator does when no destination point is given (PROTOCOL.md §5.3).

Paths are answered from per-target-set tables: one multi-source Dijkstra from a set of goal nodes gives,
for every node, the road distance to the nearest goal and the next node on the way there. Tables are
cached on the graph, so an episode pays for each goal set once, and later episodes on the same city pay
nothing.
"""

from __future__ import annotations

import heapq
import logging
from collections.abc import Hashable, Iterable
from dataclasses import dataclass

import numpy as np

from sim_lite.city import City

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class PathTable:
    """Road distance (mm, inf if unreachable) from every node to the nearest goal, and the next node (-1 at
    a goal or when unreachable)."""

    goals: np.ndarray  # int64 node indices
    dist: np.ndarray  # float64 [V]
    next_node: np.ndarray  # int64 [V]
    next_list: list[int]  # next_node as a list (fast scalar access in the per-step loop)
    dist_list: list[float]


class RoadGraph:
    """Movement graph over all areas of a city, with cached goal tables."""

    def __init__(self, city: City) -> None:
        self.city = city
        n_b = city.n_buildings
        self.n_buildings = n_b
        self.node_ids = np.concatenate([city.building_ids, city.road_ids]).astype(np.int64)
        self.node_xy = np.concatenate([city.building_xy, city.road_xy]).astype(np.float64).reshape(-1, 2)
        self.is_road = np.zeros(len(self.node_ids), dtype=bool)
        self.is_road[n_b:] = True
        self.node_of = {int(a): k for k, a in enumerate(self.node_ids)}
        adj: list[list[tuple[int, float]]] = [[] for _ in range(len(self.node_ids))]
        missing = 0
        for a, nbs in city.area_neighbours.items():
            u = self.node_of.get(int(a))
            if u is None:
                missing += 1
                continue
            for b in nbs:
                v = self.node_of.get(int(b))
                if v is None or v == u:
                    missing += 1
                    continue
                length = float(np.hypot(*(self.node_xy[u] - self.node_xy[v])))
                adj[u].append((v, length))
        if missing:
            log.debug("%s: %d neighbour links to unknown areas ignored", city.name, missing)
        # Make the graph symmetric: a passable edge is passable both ways.
        sym: list[dict[int, float]] = [dict() for _ in adj]
        for u, lst in enumerate(adj):
            for v, length in lst:
                sym[u][v] = length
                sym[v][u] = length
        self.adj: list[list[tuple[int, float]]] = [sorted(d.items()) for d in sym]
        self._tables: dict[Hashable, PathTable] = {}
        self._xy_list = self.node_xy.tolist()

    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)

    def node(self, area_id: int) -> int:
        return self.node_of[int(area_id)]

    def edge_length(self, u: int, v: int) -> float:
        for w, length in self.adj[u]:
            if w == v:
                return length
        raise KeyError(f"areas {self.node_ids[u]} and {self.node_ids[v]} are not neighbours")

    def table(self, key: Hashable, goals: Iterable[int]) -> PathTable:
        """The goal table for `goals`, cached under `key` (callers pick keys that name the goal set)."""
        t = self._tables.get(key)
        if t is None:
            t = self._dijkstra(np.unique(np.fromiter(goals, dtype=np.int64)))
            self._tables[key] = t
        return t

    def _dijkstra(self, goals: np.ndarray) -> PathTable:
        n = self.n_nodes
        dist = [float("inf")] * n
        nxt = [-1] * n
        heap: list[tuple[float, int]] = []
        for g in goals.tolist():
            dist[g] = 0.0
            heap.append((0.0, g))
        heapq.heapify(heap)
        adj = self.adj
        while heap:
            d, u = heapq.heappop(heap)
            if d > dist[u]:
                continue
            for v, length in adj[u]:
                nd = d + length
                if nd < dist[v]:
                    dist[v] = nd
                    nxt[v] = u  # walking from v, the next node towards the goal is u
                    heapq.heappush(heap, (nd, v))
        return PathTable(goals, np.asarray(dist), np.asarray(nxt, dtype=np.int64), nxt, dist)

    def path(self, start: int, table: PathTable) -> list[int]:
        """Node indices from `start` to the nearest goal (both included); [] if unreachable."""
        if not np.isfinite(table.dist_list[start]):
            return []
        out = [start]
        while table.next_list[out[-1]] != -1:
            out.append(table.next_list[out[-1]])
        return out

    def road_distance(self, a: int, b: int) -> float:
        """Shortest road distance between two nodes, mm (inf if not connected)."""
        return self.table(("node", b), [b]).dist_list[a]

    def nodes_within(self, xy: np.ndarray, radius: float, *, roads_only: bool = False) -> np.ndarray:
        """Nodes whose centre lies within `radius` mm (Euclidean, inclusive) of `xy`."""
        d2 = ((self.node_xy - np.asarray(xy, dtype=np.float64)) ** 2).sum(axis=1)
        mask = d2 <= radius * radius
        if roads_only:
            mask &= self.is_road
        return np.flatnonzero(mask)

    def components(self) -> int:
        """Number of connected components (1 for a well-formed city)."""
        seen = np.zeros(self.n_nodes, dtype=bool)
        count = 0
        for s in range(self.n_nodes):
            if seen[s]:
                continue
            count += 1
            stack = [s]
            seen[s] = True
            while stack:
                u = stack.pop()
                for v, _ in self.adj[u]:
                    if not seen[v]:
                        seen[v] = True
                        stack.append(v)
        return count


def area_of_walker(u: int, v: int, s: float, length: float) -> int:
    """The area a walker is in: node u when at a node (v = -1), else the nearer end of the edge u → v."""
    return u if v < 0 or 2.0 * s < length else v


def walk(
    graph: RoadGraph, table: PathTable, u: int, v: int, s: float, length: float, budget: float
) -> tuple[int, int, float, float, float, float]:
    """Advance a walker by `budget` mm towards the nearest goal of `table`, centre to centre.

    The walker is at node u (v = -1), or on the edge u → v (of `length`) at `s` mm from u. Mid-edge it carries
    on or turns back, whichever end is closer to the goal along the road. It stops at a goal, when the goal is
    unreachable, or where the budget runs out. Returns (u, v, s, length, x, y).
    """
    dist, nxt = table.dist_list, table.next_list
    if v >= 0:
        if dist[u] + s < dist[v] + (length - s):
            u, v, s = v, u, length - s
        rest = length - s
        if budget >= rest:
            budget -= rest
            u, v, s = v, -1, 0.0
        else:
            s += budget
            budget = 0.0
    while budget > 0.0 and v < 0:
        w = nxt[u]
        if w < 0:  # at a goal, or the goal is unreachable from here
            break
        length = graph.edge_length(u, w)
        if budget >= length:
            budget -= length
            u = w
        else:
            v, s = w, budget
            budget = 0.0
    xy = graph._xy_list
    if v < 0:
        x, y = xy[u]
        return u, -1, 0.0, 0.0, x, y
    f = s / length if length > 0 else 0.0
    (x0, y0), (x1, y1) = xy[u], xy[v]
    return u, v, s, length, x0 + f * (x1 - x0), y0 + f * (y1 - y0)
