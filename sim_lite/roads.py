"""The movement graph of a `City`: what executing a move needs, and the one path module's graph over it.

Nodes are areas: building i is node i, road j is node N + j. `neighbours[k]` are the areas node k shares a
passable edge with, as `City.area_neighbours` lists them (the traffic simulator checks the *previous*
area's edges, PROTOCOL.md §5.3, so the relation is directed as the map gives it; shipped maps are
symmetric). A walk crosses from one area into the next through their *door*, the midpoint of the outline
edge they share (`doors`, `waypoints`), and ends at the last area's centre.

sim_lite chooses no path of its own: `area_graph` is the tactics' `agent.world.AreaGraph` over the same
nodes in the same order (node k = area index k), built once per graph; anything in sim_lite that needs a
route (civilians walking to a refuge) asks it, as the brigades' tactics do.
"""

from __future__ import annotations

import logging
import math
import weakref
from collections.abc import Iterable, Iterator, Sequence

import numpy as np

from agent.world import AreaGraph
from sim_lite.city import City

log = logging.getLogger(__name__)


class RoadGraph:
    """Areas of a city as nodes: ids, centres, kinds and passable neighbours."""

    def __init__(self, city: City) -> None:
        self.city = city
        n_b = city.n_buildings
        self.n_buildings = n_b
        self.node_ids = np.concatenate([city.building_ids, city.road_ids]).astype(np.int64)
        self.node_xy = np.concatenate([city.building_xy, city.road_xy]).astype(np.float64).reshape(-1, 2)
        self.is_road = np.zeros(len(self.node_ids), dtype=bool)
        self.is_road[n_b:] = True
        self.node_of = {int(a): k for k, a in enumerate(self.node_ids)}
        rows: list[list[int]] = [[] for _ in range(len(self.node_ids))]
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
                if v not in rows[u]:
                    rows[u].append(v)
        if missing:
            log.debug("%s: %d neighbour links to unknown areas ignored", city.name, missing)
        self.neighbours: list[frozenset[int]] = [frozenset(r) for r in rows]
        self._rows = rows
        self._xy_list: list[list[float]] = self.node_xy.tolist()
        self._area_graph: AreaGraph | None = None
        self.doors = _doors(city, rows, self._xy_list)

    @property
    def n_nodes(self) -> int:
        return len(self.node_ids)

    def node(self, area_id: int) -> int:
        return self.node_of[int(area_id)]

    @property
    def area_graph(self) -> AreaGraph:
        """The tactics' path module over these nodes (same order), built on first use."""
        if self._area_graph is None:
            self._area_graph = AreaGraph(self.node_ids.tolist(), self.node_xy,
                                         [[int(self.node_ids[v]) for v in row] for row in self._rows])
        return self._area_graph

    def waypoints(self, here: int, nodes: Sequence[int], end: tuple[float, float] | None = None
                  ) -> list[tuple[int, float, float]]:
        """The points a walk from area `here` through `nodes` heads for, with the area it is in on the way to
        each: the door into every next area, then the last area's centre (or `end`, a point in it)."""
        return list(self.iter_waypoints(here, nodes, end))

    def iter_waypoints(self, here: int, nodes: Sequence[int], end: tuple[float, float] | None = None
                       ) -> Iterator[tuple[int, float, float]]:
        """`waypoints` one at a time: a step's walk stops after the first few of a long path."""
        doors = self.doors
        prev = here
        for node in nodes:
            yield (prev, *doors[(prev, node)])
            prev = node
        yield (prev, *(self._xy_list[prev] if end is None else end))

    def components(self) -> int:
        """Number of connected components, links taken both ways (1 for a well-formed city)."""
        both: list[set[int]] = [set(r) for r in self._rows]
        for u, row in enumerate(self._rows):
            for v in row:
                both[v].add(u)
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
                for v in both[u]:
                    if not seen[v]:
                        seen[v] = True
                        stack.append(v)
        return count


def _doors(city: City, rows: list[list[int]], xy: list[list[float]]) -> dict[tuple[int, int], tuple[float, float]]:
    """For every pair of neighbouring nodes, the point a walker crosses from one into the other: the midpoint
    of the longest outline edge they share (GML maps share their edges exactly), else, where the outlines
    share none (generated cities link a building to the road side it faces), the midpoint of their centres."""
    rings = list(city.building_apexes) + list(city.road_apexes)
    shared: dict[tuple[tuple[int, int], tuple[int, int]], list[int]] = {}
    for k, ring in enumerate(rings):
        pts = [tuple(p) for p in np.asarray(ring, dtype=np.float64).round().astype(np.int64).tolist()]
        for i, a in enumerate(pts):
            b = pts[(i + 1) % len(pts)]
            shared.setdefault((a, b) if a < b else (b, a), []).append(k)
    best: dict[tuple[int, int], tuple[float, tuple[float, float]]] = {}
    for (a, b), owners in shared.items():
        if len(owners) < 2:
            continue
        length = math.hypot(a[0] - b[0], a[1] - b[1])
        mid = ((a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0)
        for u in owners:
            for v in owners:
                if u != v and length > best.get((u, v), (-1.0, mid))[0]:
                    best[(u, v)] = (length, mid)
    doors: dict[tuple[int, int], tuple[float, float]] = {}
    for u, row in enumerate(rows):
        for v in row:
            hit = best.get((u, v))
            doors[(u, v)] = hit[1] if hit else ((xy[u][0] + xy[v][0]) / 2.0, (xy[u][1] + xy[v][1]) / 2.0)
    return doors


def walk_waypoints(x: float, y: float, area: int, waypoints: Iterable[tuple[int, float, float]], budget: float
                   ) -> tuple[float, float, int]:
    """Walk from (x, y) in `area` through `waypoints` (area walked in, point) in straight lines for `budget` mm.

    Returns where the walk ends: (x, y, area). Reaching a door means entering the next waypoint's area."""
    for node, tx, ty in waypoints:
        area = node
        d = math.hypot(tx - x, ty - y)
        if budget >= d:
            budget -= d
            x, y = tx, ty
            continue
        if d > 0.0:
            f = budget / d
            x, y = x + f * (tx - x), y + f * (ty - y)
        break
    return x, y, area


def follow_tree(graph: RoadGraph, nxt: list[int], x: float, y: float, area: int, budget: float
                ) -> tuple[float, float, int]:
    """Walk up to `budget` mm along a shortest-path tree of `graph.area_graph` (`tree_to`'s next areas),
    from (x, y) in `area`, as a brigade walks a path (`RoadGraph.waypoints`)."""
    nodes: list[int] = []
    k = nxt[area]
    while k >= 0 and len(nodes) < 64:  # a step never walks 64 areas; the cap bounds the list
        nodes.append(k)
        k = nxt[k]
    return walk_waypoints(x, y, area, graph.iter_waypoints(area, nodes), budget)


_GRAPHS: weakref.WeakKeyDictionary[City, RoadGraph] = weakref.WeakKeyDictionary()


def road_graph(city: City) -> RoadGraph:
    """The city's `RoadGraph`, built once and kept while the city lives (its path trees with it)."""
    g = _GRAPHS.get(city)
    if g is None:
        g = _GRAPHS[city] = RoadGraph(city)
    return g
