"""The movement graph of a `City`: what executing a move needs, and the one path module's graph over it.

Nodes are areas: building i is node i, road j is node N + j. `neighbours[k]` are the areas node k shares a
passable edge with, as `City.area_neighbours` lists them (the traffic simulator checks the *previous*
area's edges, PROTOCOL.md §5.3, so the relation is directed as the map gives it; shipped maps are
symmetric). Moves are walked centre to centre, straight lines between the areas' centres.

sim_lite chooses no path of its own: `area_graph` is the tactics' `agent.world.AreaGraph` over the same
nodes in the same order (node k = area index k), built once per graph; anything in sim_lite that needs a
route (civilians walking to a refuge) asks it, as the brigades' tactics do.
"""

from __future__ import annotations

import logging
import math
import weakref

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


def nearer_area(x: float, y: float, leg_from: int, leg_to: int, xy: list[list[float]]) -> int:
    """The area of a walker stopped at (x, y) on its way from area `leg_from`'s centre to `leg_to`: the one
    whose centre is nearer (ties: the one it walks into)."""
    fx, fy = xy[leg_from]
    tx, ty = xy[leg_to]
    return leg_to if math.hypot(x - tx, y - ty) <= math.hypot(x - fx, y - fy) else leg_from


def walk_waypoints(x: float, y: float, area: int, waypoints: list[tuple[int, float, float]], budget: float,
                   xy: list[list[float]]) -> tuple[float, float, int]:
    """Walk from (x, y) in `area` through `waypoints` (area, point) in straight lines for `budget` mm.

    Returns where the walk ends: (x, y, area). A walker that reaches a waypoint is in its area; one stopped
    between two is in the area whose centre is nearer (`nearer_area`)."""
    for node, tx, ty in waypoints:
        d = math.hypot(tx - x, ty - y)
        if budget >= d:
            budget -= d
            x, y, area = tx, ty, node
            continue
        if d > 0.0:
            f = budget / d
            x, y = x + f * (tx - x), y + f * (ty - y)
        if node != area:
            area = nearer_area(x, y, area, node, xy)
        break
    return x, y, area


def follow_tree(graph: RoadGraph, nxt: list[int], x: float, y: float, area: int, budget: float
                ) -> tuple[float, float, int]:
    """Walk up to `budget` mm along a shortest-path tree of `graph.area_graph` (`tree_to`'s next areas),
    from (x, y) in `area`: straight to the next area's centre (as a brigade's move skips the area it stands
    in), then centre to centre; at the tree's root, to its centre."""
    xy = graph._xy_list
    route: list[tuple[int, float, float]] = []
    k = area if nxt[area] < 0 else nxt[area]
    while k >= 0 and len(route) < 64:  # a step never walks 64 areas; the cap bounds the list
        route.append((k, *xy[k]))
        k = nxt[k]
    return walk_waypoints(x, y, area, route, budget, xy)


_GRAPHS: weakref.WeakKeyDictionary[City, RoadGraph] = weakref.WeakKeyDictionary()


def road_graph(city: City) -> RoadGraph:
    """The city's `RoadGraph`, built once and kept while the city lives (its path trees with it)."""
    g = _GRAPHS.get(city)
    if g is None:
        g = _GRAPHS[city] = RoadGraph(city)
    return g
