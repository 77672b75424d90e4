"""The live agent's world model: what the kernel told us at connect time, kept current from every KASense.

Built from a KAConnectOK's entities and config, then merged with each KASense change set by the rules of
PROTOCOL.md §4.6: an unknown entity type or a property its type does not have is skipped, a property sent
with ``defined=false`` becomes unknown (it is removed from the entity), deletes remove entities.

Besides the generic store (`entities`: id -> `EntityState`), the model keeps what the fire brigade needs in
typed form: building centres/areas/floors/codes (`static`, a `MapStatic` built once), the live fieryness and
temperature arrays aligned with it (updated during the merge, so `to_fireview` only copies), civilians, the
road graph with cached shortest paths (`graph`), refuges and hydrants, and the kernel config as typed values.

With the shared team (`connect --team shared`) several brigades of one process share a `WorldModel` and merge
their own KASense into it. Each perception reports current values of what that brigade sees now, so folding
them in arrival order gives the union of the team's knowledge, newest first; every brigade's own water and
position come only from its own sense (the kernel never sends another brigade's water after the start).
With the radio team (the default) each brigade has its own model and folds in what its mates report over the
radio (`agent.radio`, `merge_report`).
"""

from __future__ import annotations

import heapq
import logging
import math
from collections import OrderedDict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from agent.fireview import HP_MAX, UNBURNT, FireConfig, FireView, MapStatic
from protocol.entities import ChangeSet, Entity
from protocol.errors import ConfigError
from protocol.urn import AREA_TYPES, BUILDING_TYPES, ENTITY_PROPERTIES, HUMAN_TYPES, EntityURN, PropertyURN

log = logging.getLogger(__name__)

P = PropertyURN
#: Building types the fire simulator can burn; refuges and the centres are non-inflammable (PROTOCOL §5.1).
INFLAMMABLE_TYPES: frozenset[int] = frozenset((EntityURN.BUILDING, EntityURN.GAS_STATION))
_BUILDING_CODES = frozenset(int(t) for t in BUILDING_TYPES)
# Property-set lookup by plain int type code: the merge's hot path avoids enum hashing.
_ALLOWED: dict[int, frozenset[int]] = {
    int(t): frozenset(int(p) for p in props) for t, props in ENTITY_PROPERTIES.items()
}
_FIERYNESS, _TEMPERATURE = int(P.FIERYNESS), int(P.TEMPERATURE)
_EDGES, _X, _Y = int(P.EDGES), int(P.X), int(P.Y)
_CIVILIAN = int(EntityURN.CIVILIAN)
#: `WorldModel.last_seen` of a building no KASense has reported yet.
NEVER_SEEN = -1


# --------------------------------------------------------------------------------------------- config


@dataclass(frozen=True)
class KernelConfig:
    """The agent-visible kernel config (PROTOCOL.md §4.2) as typed values."""

    think_time_ms: int
    ignore_until: int
    connect_time_ms: int
    fire: FireConfig
    raw: Mapping[str, str]

    @staticmethod
    def from_strings(data: Mapping[str, str]) -> KernelConfig:
        """Parse the config map of a KAConnectOK. Missing or non-integer keys raise `ConfigError`."""

        def integer(key: str, default: int | None = None) -> int:
            text = data.get(key)
            if text is None:
                if default is None:
                    raise ConfigError(f"kernel config lacks {key!r}")
                log.warning("kernel config lacks %r; using %d", key, default)
                return default
            try:
                return int(str(text).strip())
            except ValueError:
                raise ConfigError(f"kernel config {key!r} is not an integer: {text!r}") from None

        # The extinguish limits and the tank are required; refill rates fall back to the defaults with a warning.
        required = {"fire.extinguish.max-distance", "fire.extinguish.max-sum", "fire.tank.maximum"}
        fire = FireConfig.from_config(lambda key, default: integer(key, None if key in required else default))
        return KernelConfig(
            think_time_ms=integer("kernel.agents.think-time"),
            ignore_until=integer("kernel.agents.ignoreuntil"),
            connect_time_ms=integer("kernel.startup.connect-time", 300000),
            fire=fire,
            raw=dict(data),
        )


# --------------------------------------------------------------------------------------------- entities


class EntityState:
    """One entity as the agent knows it: its type code and its *defined* properties (urn -> value)."""

    __slots__ = ("urn", "props")

    def __init__(self, urn: int, props: dict[int, Any] | None = None) -> None:
        self.urn = int(urn)
        self.props: dict[int, Any] = props if props is not None else {}

    def get(self, prop: int, default: Any = None) -> Any:
        return self.props.get(prop, default)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, EntityState) and self.urn == other.urn and self.props == other.props

    def __repr__(self) -> str:
        return f"EntityState({self.urn}, {self.props!r})"


@dataclass(frozen=True)
class BuildingInfo:
    id: int
    urn: int
    centre: tuple[float, float]
    ground_area: int
    total_area: int
    floors: int
    code: int
    fieryness: int | None  # None: unknown (never seen burning state)
    temperature: int | None


@dataclass(frozen=True)
class HumanInfo:
    id: int
    urn: int
    position: int | None  # area id (or a carrying ambulance)
    xy: tuple[float, float] | None
    hp: int | None
    damage: int | None
    buriedness: int | None
    water: int | None  # fire brigades only


# --------------------------------------------------------------------------------------------- graph


class AreaGraph:
    """Roads and buildings joined through their edges' non-zero neighbours, with cached shortest paths.

    Edge weight = Euclidean distance between the two areas' centres (their X, Y), mm. Passability follows
    the area's own edge list (the traffic simulator checks the previous area's edges), so adjacency is
    directed as the map gives it; shipped maps are symmetric.

    Every query is answered from a shortest-path tree rooted at its *targets* (one area, a set of refill
    places, the areas within reach of a building), grown backwards over incoming edges and cached by target
    set. Brigades move every step but aim at the same few places, so a tree is computed once per target and
    each brigade's path is then a walk along it: cheap even for dozens of brigades on a large map.
    """

    CACHE_SIZE = 256

    def __init__(self, ids: Sequence[int], xy: np.ndarray, neighbours: Sequence[Sequence[int]]) -> None:
        self.ids = np.asarray(ids, dtype=np.int64)
        self._ids_list = [int(a) for a in ids]
        self.index: dict[int, int] = {a: i for i, a in enumerate(self._ids_list)}
        self.xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        self._xs: list[float] = self.xy[:, 0].tolist()  # plain floats for the searches' inner loops
        self._ys: list[float] = self.xy[:, 1].tolist()
        index = self.index
        src: list[int] = []
        dst: list[int] = []
        rows: list[list[int]] = []
        for i, nbs in enumerate(neighbours):
            row: list[int] = []
            for nb in nbs:
                j = index.get(nb)
                if j is not None and j != i and j not in row:
                    row.append(j)
            rows.append(row)
            src.extend([i] * len(row))
            dst.extend(row)
        # All edge weights at once: centre-to-centre distance, mm.
        s_idx = np.asarray(src, dtype=np.int64)
        d_idx = np.asarray(dst, dtype=np.int64)
        weights = np.hypot(*(self.xy[d_idx] - self.xy[s_idx]).T).tolist() if src else []
        # Incoming edges: for area v, the (u, w) with a passable edge u -> v (the backward search walks these).
        self._incoming: list[list[tuple[int, float]]] = [[] for _ in rows]
        self._outgoing: list[list[tuple[int, float]]] = [[] for _ in rows]
        for u, v, w in zip(src, dst, weights, strict=True):
            self._incoming[v].append((u, w))
            self._outgoing[u].append((v, w))
        ids_list = self._ids_list
        self.neighbour_sets: list[frozenset[int]] = [frozenset(ids_list[j] for j in row) for row in rows]
        self._trees: OrderedDict[tuple[int, ...], tuple[list[float], list[int]]] = OrderedDict()
        self._in_range: dict[tuple[float, float, float], np.ndarray] = {}

    def __len__(self) -> int:
        return len(self._ids_list)

    def connected(self, a: int, b: int) -> bool:
        """True if area `a` has a passable edge to area `b`."""
        i = self.index.get(int(a))
        return i is not None and int(b) in self.neighbour_sets[i]

    def tree_to(self, targets: Iterable[int], cache: bool = True) -> tuple[list[float], list[int]]:
        """(distance to the nearest target, next area index on the way) for every area (cached).

        `targets` are area *indices*. Unreachable areas have distance inf and next -1; targets have next -1.
        With ``cache=False`` a tree not cached yet is not stored either (one-off target sets, e.g. a search's
        stale buildings, would only push the trees of refill places and fires out of the cache).
        """
        key = tuple(sorted(set(int(t) for t in targets)))
        hit = self._trees.get(key)
        if hit is not None:
            self._trees.move_to_end(key)
            return hit
        result = self.tree_from_costs({t: 0.0 for t in key})
        if not cache:
            return result
        self._trees[key] = result
        if len(self._trees) > self.CACHE_SIZE:
            self._trees.popitem(last=False)
        return result

    def tree_from_costs(self, start_costs: dict[int, float]) -> tuple[list[float], list[int]]:
        """`tree_to` with a cost already paid at each target (area index -> cost), uncached: for every area the
        cheapest (cost + path length) to any target, and the next area index on the way there."""
        n = len(self._ids_list)
        dist = [math.inf] * n
        nxt = [-1] * n
        heap: list[tuple[float, int]] = []
        for t, c in start_costs.items():
            dist[t] = c
            heap.append((c, t))
        heapq.heapify(heap)
        incoming = self._incoming
        while heap:
            d, v = heapq.heappop(heap)
            if d > dist[v]:
                continue
            for u, w in incoming[v]:
                nd = d + w
                if nd < dist[u]:
                    dist[u] = nd
                    nxt[u] = v
                    heapq.heappush(heap, (nd, u))
        return dist, nxt

    def _walk(self, nxt: list[int], start: int) -> list[int]:
        out = [self._ids_list[start]]
        j = nxt[start]
        while j >= 0:
            out.append(self._ids_list[j])
            j = nxt[j]
        return out

    def _route(self, source: int, target_idx: Iterable[int], cache: bool = True) -> tuple[float, list[int]] | None:
        s = self.index.get(int(source))
        if s is None:
            return None
        dist, nxt = self.tree_to(target_idx, cache)
        if not math.isfinite(dist[s]):
            return None
        return dist[s], self._walk(nxt, s)

    def path(self, source: int, target: int) -> list[int] | None:
        """Area ids from `source` to `target` inclusive, shortest by centre distance; None if unreachable.

        From a cached tree when there is one; otherwise an A* search (nothing cached): one-off targets such
        as a search's building would each cost a whole tree on a large map.
        """
        t = self.index.get(int(target))
        if t is None:
            return None
        if (t,) in self._trees:
            route = self._route(source, (t,))
            return None if route is None else route[1]
        s = self.index.get(int(source))
        return None if s is None else self._a_star(s, t)

    def _a_star(self, s: int, t: int) -> list[int] | None:
        """A* from `s` to `t`; the straight-line distance to `t` never overestimates (weights are centre
        distances), so the path found is a shortest one."""
        xy = self.xy
        tx, ty = float(xy[t, 0]), float(xy[t, 1])
        xs, ys = self._xs, self._ys
        hypot = math.hypot
        dist: dict[int, float] = {s: 0.0}
        prev: dict[int, int] = {}
        heap: list[tuple[float, float, int]] = [(hypot(xs[s] - tx, ys[s] - ty), 0.0, s)]
        outgoing = self._outgoing
        done: set[int] = set()
        while heap:
            _, d, v = heapq.heappop(heap)
            if v in done:
                continue
            if v == t:
                path = [v]
                while path[-1] != s:
                    path.append(prev[path[-1]])
                ids = self._ids_list
                return [ids[j] for j in reversed(path)]
            done.add(v)
            for u, w in outgoing[v]:
                nd = d + w
                if nd < dist.get(u, math.inf):
                    dist[u] = nd
                    prev[u] = v
                    heapq.heappush(heap, (nd + hypot(xs[u] - tx, ys[u] - ty), nd, u))
        return None

    def distance(self, source: int, target: int) -> float:
        s, t = self.index.get(int(source)), self.index.get(int(target))
        if s is None or t is None:
            return math.inf
        return self.tree_to((t,))[0][s]

    def nearest(self, source: int, targets: Iterable[int],
                cache: bool = True) -> tuple[int, float, list[int]] | None:
        """The reachable target area nearest to `source` by path: (its id, the distance, the path).

        With ``cache=False`` (a one-off target set) and no cached tree for it, the search runs forward from
        `source` and stops at the first target it settles: far cheaper than a whole tree on a large map.
        """
        idx = [self.index[t] for t in (int(x) for x in targets) if t in self.index]
        if not idx:
            return None
        if not cache and tuple(sorted(set(idx))) not in self._trees:
            s = self.index.get(int(source))
            return None if s is None else self._nearest_forward(s, idx)
        route = self._route(source, idx, cache)
        if route is None:
            return None
        return route[1][-1], route[0], route[1]

    def _nearest_forward(self, s: int, targets: list[int]) -> tuple[int, float, list[int]] | None:
        """Dijkstra from `s` over outgoing edges until the first target is settled (ties: lowest index)."""
        wanted = set(targets)
        dist: dict[int, float] = {s: 0.0}
        prev: dict[int, int] = {}
        heap: list[tuple[float, int]] = [(0.0, s)]
        outgoing = self._outgoing
        while heap:
            d, v = heapq.heappop(heap)
            if d > dist[v]:
                continue
            if v in wanted:
                path = [v]
                while path[-1] != s:
                    path.append(prev[path[-1]])
                ids = self._ids_list
                return ids[v], d, [ids[j] for j in reversed(path)]
            for u, w in outgoing[v]:
                nd = d + w
                if nd < dist.get(u, math.inf):
                    dist[u] = nd
                    prev[u] = v
                    heapq.heappush(heap, (nd, u))
        return None

    def areas_within(self, point: tuple[float, float], radius: float) -> np.ndarray:
        """Indices of the areas whose centre lies within `radius` mm of `point` (cached per query)."""
        key = (float(point[0]), float(point[1]), float(radius))
        hit = self._in_range.get(key)
        if hit is None:
            d = self.xy - np.asarray(point, dtype=np.float64)
            hit = np.flatnonzero(np.einsum("ij,ij->i", d, d) <= radius * radius)
            if len(self._in_range) > 4096:
                self._in_range.clear()
            self._in_range[key] = hit
        return hit

    def path_into_range(self, source: int, point: tuple[float, float], radius: float) -> list[int] | None:
        """Shortest path from `source` to the nearest area whose centre is within `radius` of `point`."""
        cand = self.areas_within(point, radius)
        if cand.size == 0:
            return None
        route = self._route(source, cand.tolist())
        return None if route is None else route[1]


# --------------------------------------------------------------------------------------------- world


class WorldModel:
    """Entities by id, typed views for the fire brigade, the road graph and the kernel config."""

    def __init__(self, entities: Iterable[tuple[int, int, Iterable[tuple[int, bool, Any]]]],
                 config: KernelConfig) -> None:
        """`entities`: (id, type code, (property code, defined, value) triples) of the initial world."""
        self.config = config
        self.time = 0
        self.entities: dict[int, EntityState] = {}
        for eid, urn, props in entities:
            allowed = _ALLOWED.get(urn)
            if allowed is None:
                continue  # unknown entity type
            self.entities[eid] = EntityState(urn, {p: v for p, d, v in props if d and p in allowed})
        # Kept as entities come and go: scanning every entity for civilians each step costs ms on Sakae.
        self._civilians: set[int] = {i for i, e in self.entities.items() if e.urn == _CIVILIAN}
        self._build_static()
        self._civ_dirty = True
        self._civ_cache: tuple[np.ndarray, ...] | None = None
        self._view: tuple[tuple[int, tuple[int, ...]], FireView] | None = None  # see `to_fireview`
        self.merges = 0

    # ----- construction

    @staticmethod
    def from_entities(entities: Iterable[Entity], config: Mapping[str, str]) -> WorldModel:
        """World from protocol `Entity` objects (a KAConnectOK's Entities) and its AgentConfig."""
        return WorldModel(
            ((e.id, e.urn, e.properties) for e in entities),
            KernelConfig.from_strings(config),
        )

    @staticmethod
    def from_connect_ok(message: Any) -> WorldModel:
        """World from a decoded KAConnectOK."""
        return WorldModel.from_entities(message.entities, message.config)

    def add_agent(self, message: Any) -> None:
        """Fold in what another brigade's KAConnectOK adds: its own (complete) entity and other humans.

        The areas are the same map; re-merging them would cost a full rebuild for nothing.
        """
        for e in message.entities:
            if e.urn in HUMAN_TYPES:
                self.merge_change(e.id, e.urn, [p for p in e.properties if p.defined])

    def _build_static(self) -> None:
        ents = self.entities
        area_ids = sorted(i for i, e in ents.items() if e.urn in AREA_TYPES)
        xy = np.zeros((len(area_ids), 2), dtype=np.float64)
        neighbours: list[list[int]] = []
        x_lo = y_lo = math.inf
        x_hi = y_hi = -math.inf
        for k, aid in enumerate(area_ids):
            e = ents[aid]
            g = e.props.get
            xy[k, 0] = g(_X, 0)
            xy[k, 1] = g(_Y, 0)
            edges = g(_EDGES) or ()
            neighbours.append([ed[4] for ed in edges if ed[4] != 0])  # Edge.neighbour; 0 = wall
            if edges and e.urn in _BUILDING_CODES:  # bounds over building apexes = edge start points
                xs = [ed[0] for ed in edges]
                ys = [ed[1] for ed in edges]
                x_lo, x_hi = min(x_lo, min(xs)), max(x_hi, max(xs))
                y_lo, y_hi = min(y_lo, min(ys)), max(y_hi, max(ys))
        self.graph = AreaGraph(area_ids, xy, neighbours)

        b_ids = [a for a in area_ids if ents[a].urn in _BUILDING_CODES]
        b_xy = [(ents[b].props.get(P.X, 0), ents[b].props.get(P.Y, 0)) for b in b_ids]
        refuges = [a for a in area_ids if ents[a].urn == EntityURN.REFUGE]
        hydrants = [a for a in area_ids if ents[a].urn == EntityURN.HYDRANT]
        bounds = (float(x_lo), float(y_lo), float(x_hi), float(y_hi)) if math.isfinite(x_lo) else None
        centre = self.graph.xy
        gi = self.graph.index
        self.static = MapStatic.build(
            building_ids=b_ids,
            building_xy=np.asarray(b_xy, dtype=np.float64).reshape(-1, 2),
            ground_area=[ents[b].props.get(P.BUILDING_AREA_GROUND, 0) for b in b_ids],
            floors=[ents[b].props.get(P.FLOORS, 1) for b in b_ids],
            material=[ents[b].props.get(P.BUILDING_CODE, 0) for b in b_ids],
            inflammable=[ents[b].urn in INFLAMMABLE_TYPES for b in b_ids],
            refuge_ids=refuges,
            refuge_xy=[centre[gi[r]] for r in refuges],
            hydrant_ids=hydrants,
            hydrant_xy=[centre[gi[h]] for h in hydrants],
            bounds=bounds,
        )
        self.refuge_ids: tuple[int, ...] = tuple(refuges)
        self.hydrant_ids: tuple[int, ...] = tuple(hydrants)
        self._bindex = self.static.index_of
        n = len(b_ids)
        self.fieryness = np.full(n, UNBURNT, dtype=np.int64)
        self.temperature = np.zeros(n, dtype=np.float64)
        # Step at which each building was last perceived (NEVER_SEEN: not since connect). The connect-time
        # world lists every building, so only a KASense counts: the search behaviour heads for stale ones.
        self.last_seen = np.full(n, NEVER_SEEN, dtype=np.int64)
        # brigade id -> building it is searching toward (shared by the team so mates spread apart).
        self.search_claims: dict[int, int] = {}
        # brigade id -> building it fights, as a mate reported it over the radio (so the team divides fires).
        self.fire_claims: dict[int, int] = {}
        # brigade id -> what it said it is doing (`agent.tactics.Status.mode`), heard over the radio.
        self.mode_claims: dict[int, str] = {}
        for i, b in enumerate(b_ids):
            self._sync_building(i, ents[b])

    def _sync_building(self, i: int, e: EntityState) -> None:
        f = e.props.get(_FIERYNESS)
        self.fieryness[i] = UNBURNT if f is None else f
        t = e.props.get(_TEMPERATURE)
        self.temperature[i] = 0.0 if t is None else t

    # ----- merging

    def merge_change(self, eid: int, urn: int, props: Iterable[tuple[int, bool, Any]]) -> None:
        """Merge one entity change: (property code, defined, value) triples, PROTOCOL §4.6."""
        self._view = None
        e = self.entities.get(eid)
        if e is None:
            if urn not in _ALLOWED:
                return  # unknown entity type: skipped
            e = EntityState(urn)
            self.entities[eid] = e
            if urn == _CIVILIAN:
                self._civilians.add(eid)
        allowed = _ALLOWED[e.urn]
        store = e.props
        edges_changed = False
        seen = False
        for purn, defined, value in props:
            if purn not in allowed:
                continue
            if purn == _FIERYNESS or purn == _TEMPERATURE:
                seen = True
            if defined:
                store[purn] = value
            else:
                store.pop(purn, None)
            if purn == _EDGES:
                edges_changed = True
        if e.urn in _BUILDING_CODES:
            i = self._bindex.get(eid)
            if i is not None:
                self._sync_building(i, e)
                if seen:
                    self.last_seen[i] = self.time
        elif e.urn == _CIVILIAN:
            self._civ_dirty = True
        if edges_changed:
            # Never seen in practice (edges are not re-sent), but a changed outline changes the graph.
            log.info("edges of entity %d changed: rebuilding the area graph", eid)
            self._rebuild_graph_only()

    def _rebuild_graph_only(self) -> None:
        ents = self.entities
        ids = [int(a) for a in self.graph.ids]
        neighbours = [
            [ed[4] for ed in ((ents[a].props.get(_EDGES) if a in ents else None) or ()) if ed[4] != 0]
            for a in ids
        ]
        self.graph = AreaGraph(ids, self.graph.xy, neighbours)

    def delete(self, eid: int) -> None:
        self._view = None
        e = self.entities.pop(int(eid), None)
        if e is None:
            return
        if e.urn == _CIVILIAN:
            self._civ_dirty = True
            self._civilians.discard(int(eid))
        elif e.urn in _BUILDING_CODES and int(eid) in self._bindex:
            # A deleted building is unknown from now on (buildings are never deleted in practice).
            i = self._bindex[int(eid)]
            self.fieryness[i] = UNBURNT
            self.temperature[i] = 0.0

    def merge(self, changes: ChangeSet) -> None:
        """Merge one change set (PROTOCOL §4.6): every change, then the deletes."""
        merge_change = self.merge_change
        for c in changes.changes:
            merge_change(c.id, c.urn, c.properties)
        for eid in changes.deletes:
            self.delete(eid)
        self.merges += 1

    def merge_sense(self, sense: Any) -> None:
        """Merge a decoded KASense: its time and its change set."""
        if sense.time > self.time:
            self.time = int(sense.time)
        self.merge(sense.updates)

    def merge_report(self, building_id: int, fieryness: int, temperature: int | None, time: int) -> bool:
        """Fold in a team mate's sighting from its perception of step `time` (heard over the radio).

        Applied only if it is newer than what we know of the building (`last_seen`), so our own perception
        and later reports win. Returns True if it changed our model.
        """
        i = self._bindex.get(int(building_id))
        if i is None or time <= self.last_seen[i]:
            return False
        e = self.entities.get(int(building_id))
        if e is None:
            return False
        self._view = None
        e.props[_FIERYNESS] = int(fieryness)
        if temperature is not None:
            e.props[_TEMPERATURE] = int(temperature)
        elif not 1 <= int(fieryness) <= 3:
            e.props[_TEMPERATURE] = 0  # a quiet report without temperature: nothing hot to remember
        self._sync_building(i, e)
        self.last_seen[i] = int(time)
        return True

    def mark_seen(self, building_id: int, time: int) -> None:
        """Count a building as perceived at `time` (a brigade standing inside it knows its state)."""
        i = self._bindex.get(int(building_id))
        if i is not None and time > self.last_seen[i]:
            self.last_seen[i] = int(time)

    # ----- typed access

    def entity(self, eid: int) -> EntityState | None:
        return self.entities.get(int(eid))

    def is_building(self, eid: int) -> bool:
        e = self.entities.get(int(eid))
        return e is not None and e.urn in _BUILDING_CODES

    def is_area(self, eid: int) -> bool:
        e = self.entities.get(int(eid))
        return e is not None and e.urn in AREA_TYPES

    def centre_of(self, area_id: int) -> tuple[float, float] | None:
        i = self.graph.index.get(int(area_id))
        if i is None:
            return None
        return float(self.graph.xy[i, 0]), float(self.graph.xy[i, 1])

    def building(self, eid: int) -> BuildingInfo | None:
        e = self.entities.get(int(eid))
        if e is None or e.urn not in _BUILDING_CODES:
            return None
        g = e.props.get
        return BuildingInfo(
            id=int(eid), urn=e.urn, centre=(float(g(P.X, 0)), float(g(P.Y, 0))),
            ground_area=int(g(P.BUILDING_AREA_GROUND, 0)), total_area=int(g(P.BUILDING_AREA_TOTAL, 0)),
            floors=int(g(P.FLOORS, 1)), code=int(g(P.BUILDING_CODE, 0)),
            fieryness=g(_FIERYNESS), temperature=g(_TEMPERATURE),
        )

    def human(self, eid: int) -> HumanInfo | None:
        e = self.entities.get(int(eid))
        if e is None or e.urn not in HUMAN_TYPES:
            return None
        g = e.props.get
        return HumanInfo(
            id=int(eid), urn=e.urn, position=g(P.POSITION), xy=self.xy_of(int(eid)),
            hp=g(P.HP), damage=g(P.DAMAGE), buriedness=g(P.BURIEDNESS), water=g(P.WATER_QUANTITY),
        )

    def position_of(self, eid: int) -> int | None:
        e = self.entities.get(int(eid))
        return None if e is None else e.props.get(P.POSITION)

    def xy_of(self, eid: int) -> tuple[float, float] | None:
        """An entity's X, Y; for a human without them, its position area's centre; None if unknown."""
        e = self.entities.get(int(eid))
        if e is None:
            return None
        x, y = e.props.get(P.X), e.props.get(P.Y)
        if x is not None and y is not None:
            return float(x), float(y)
        pos = e.props.get(P.POSITION)
        return None if pos is None else self.centre_of(pos)

    def water_of(self, eid: int) -> int:
        e = self.entities.get(int(eid))
        w = None if e is None else e.props.get(P.WATER_QUANTITY)
        return 0 if w is None else int(w)

    def civilian_ids(self) -> list[int]:
        return sorted(self._civilians)

    def fire_brigade_ids(self) -> list[int]:
        """The fire brigades this world knows, by id: a radio brigade's team is those of its connect-time world."""
        return sorted(i for i, e in self.entities.items() if e.urn == EntityURN.FIRE_BRIGADE)

    def civilians(self) -> list[HumanInfo]:
        return [h for h in (self.human(i) for i in self.civilian_ids()) if h is not None]

    # ----- FireView

    def _civilian_arrays(self) -> tuple[np.ndarray, ...]:
        if not self._civ_dirty and self._civ_cache is not None:
            return self._civ_cache
        ids, xy, bidx, hp, dmg = [], [], [], [], []
        for cid in self.civilian_ids():
            loc = self.xy_of(cid)
            if loc is None:
                continue  # seen without any position: nothing a decision could use
            g = self.entities[cid].props.get
            ids.append(cid)
            xy.append(loc)
            pos = g(P.POSITION)
            bidx.append(self._bindex.get(pos, -1) if pos is not None else -1)
            h = g(P.HP)
            hp.append(HP_MAX if h is None else h)  # unknown HP: assume healthy
            d = g(P.DAMAGE)
            dmg.append(0 if d is None else d)
        self._civ_cache = (
            np.asarray(ids, dtype=np.int64),
            np.asarray(xy, dtype=np.float64).reshape(-1, 2),
            np.asarray(bidx, dtype=np.int64),
            np.asarray(hp, dtype=np.int64),
            np.asarray(dmg, dtype=np.int64),
        )
        self._civ_dirty = False
        return self._civ_cache

    def to_fireview(self, team: Sequence[int]) -> FireView:
        """This step's FireView for the brigades `team` (their order gives the `me` indices).

        Building arrays are copies (a learner may keep last step's view); civilian arrays are rebuilt only
        when a civilian changed and are never mutated afterwards, so sharing them is safe. Until the world
        changes (any merge or delete) the same team and time get the same view object back, so the brigades
        of a team and the team's reward share one view per step, and `QPolicy` analyses it once.
        """
        key = (self.time, tuple(int(b) for b in team))
        if self._view is not None and self._view[0] == key:
            return self._view[1]
        civ = self._civilian_arrays()
        n = len(team)
        bxy = np.zeros((n, 2), dtype=np.float64)
        bw = np.zeros(n, dtype=np.int64)
        for k, bid in enumerate(team):
            loc = self.xy_of(bid)
            if loc is not None:
                bxy[k] = loc
            bw[k] = self.water_of(bid)
        view = FireView(
            static=self.static,
            time=self.time,
            fieryness=self.fieryness.copy(),
            temperature=self.temperature.copy(),
            civilian_ids=civ[0],
            civilian_xy=civ[1],
            civilian_building=civ[2],
            civilian_hp=civ[3],
            civilian_damage=civ[4],
            brigade_ids=np.asarray(team, dtype=np.int64),
            brigade_xy=bxy,
            brigade_water=bw,
            config=self.config.fire,
            last_seen=self.last_seen.copy(),
        )
        self._view = (key, view)
        return view

    def snapshot(self) -> dict[int, tuple[int, dict[int, Any]]]:
        """{id: (type code, {property: value})}: the store as plain data (for comparisons and tests)."""
        return {i: (e.urn, dict(e.props)) for i, e in self.entities.items()}
