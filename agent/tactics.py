"""Fire-brigade tactics for both worlds: from beliefs, the brigade's own state and the road graph, one command.

The decision module (a fixed rule or the learned policy) says *which* burning building to fight; this module
decides *how*, and what to do when no fight is needed. It is pure: no WorldModel, no protobuf, no sockets.
A world hands it a `FireView` (what the team believes), the step at which each building was last perceived,
the brigade's own state (`Me`), per-brigade memory (`Memory`) and the team's blackboard (`TeamBoard`), and
gets back a `Command` with a reason. A world drives it with one `TacticalMap` per map
(`TacticalMap.from_outlines`: line of sight, vantages, lookouts), one `TeamBoard` per team, one `Memory` per
brigade, and `decide(Situation(...))` once per brigade and step; `agent.brigade` does so for the kernel.

Rules, in order (each one answers a failure measured on the real kernel, see the module's tests):

1. **Water.** Refill when the tank cannot pay one useful extinguish (the strategy's threshold). Refill
   where the tank is full soonest (travel + filling time), and only there: a hydrant passed on the way to a
   refuge does not capture the brigade, and a brigade on a slow hydrant leaves for a refuge once that is
   sooner. A free brigade tops up early when few mates are refilling, so the team never drains at once;
   a refilling brigade with a few shots left is called out when a fire nobody covers is in view.
2. **Beliefs expire.** A building's state is only as recent as its last perception. Water goes only on a
   target seen within `FRESH_STEPS` (news older than this step only while the shots fired at it since cannot
   have put it out), never from inside a building (a refuge sees almost nothing), and only
   within the extinguish distance. A fresh target is approached by the nearest spot in range, preferring a
   *vantage* (an area from which line of sight, `agent.sight`, shows the target) when it costs less than a
   step more; a stale one is looked at from the nearest vantage before more water goes on it. A vantage that
   did not show its target is dropped for that building; a fire left without any is no longer chosen.
3. **Divide the work.** A fire needs as many brigades as can cool it within a step or two
   (`brigades_needed`, from its heat capacity and temperature, SIMULATION.md §1); a stale fire needs one (to
   look). A fire is *saturated* for a brigade when that many mates nearer to it already claim it; the
   strategy then chooses again among the fires left (fixed rules only: a learner decides once). The nearest
   brigades fight and the rest are handed the other fires, or patrol. While buildings go unseen and nobody
   patrols, a team of `KEEP_LOOKOUT_FROM` or more keeps a lookout: one free brigade not yet shooting (the one
   with the least water, so every mate names the same one from what it hears) joins no fire a mate already
   claims. It fights only a fire nobody claims, else patrols.
4. **Find fires early.** A brigade with nothing to fight patrols: it heads for the lookout area whose line of
   sight covers the most *stale* buildings per step of travel (staleness squared, capped; next to a known
   fire it counts `NEAR_FIRE_WEIGHT` times), skipping what mates see or are heading to see. On the test map
   four brigades see every building again within 10 steps, half of them within 5. With everything seen
   just now it stands at the lookout that sees most. A goal is kept against mates with higher ids heading
   the same way: a radio mate learns of our goal a step late, and two brigades that picked the same lookout
   would otherwise both drop it, and pick the same next one, step after step. A radio brigade that knows
   no fire at its first decision waits a step for its mates' first reports instead of walking off. With no
   fire known, all but `ROAMING_BRIGADES` hold *stations*, the lookouts that together see the most floor
   area, so a fire in a big building is seen the step it starts; the others patrol. Only where those few
   stations see a good share of the city (the test map, not Sakae). Elsewhere the search is spread by
   *sectors*: the city split into one compact part per brigade, handed out from where the team started
   (`TacticalMap.sectors`), a building outside the brigade's own counting `SECTOR_OUTSIDE_WEIGHT` times, so
   a team that starts crowded in one corner still searches the whole city.
5. **Stuck.** A brigade whose moves leave it in place for `STUCK_AFTER` steps fights any fire within reach.
6. **Keep the heavy buildings wet.** Water poured on a building that is not burning stays in it and cools it
   the step it lights (SIMULATION.md §1.5, §2), so a fire there goes out at once, at the cost of 10 % of that
   building's score (water damage). While the city is quiet (no fire known, every building seen within
   `WET_QUIET_STEPS`), a brigade with nothing to fight pours into each *heavy* building of its sector, one
   whose fire its first brigades could not cool (`TacticalMap.wet_quota`), `WET_MARGIN` times the water
   that cools it at ignition, at most a tank. It shoots only at a building it sees unburnt this step.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from agent.decision import rules
from agent.fireview import (
    BURNT_OUT,
    IGNITION_ENERGY_FACTOR,
    NEVER_BURNT,
    UNBURNT,
    FireConfig,
    FireView,
    on_fire,
)
from agent.sight import SightMap

#: Rough travel speed of a rescue agent, mm per step (≈0.7 m/s over 60 s, PROTOCOL §5.3). Only used to
#: weigh travel against filling time or coverage; never a kernel limit.
TRAVEL_MM_PER_STEP = 40000.0
#: Consecutive moves without any change of position after which a brigade counts as stuck.
STUCK_AFTER = 3
#: A belief seen at most this many steps ago counts as current: water may go on it. Older: look first.
FRESH_STEPS = 2
#: A building not seen for more than this many steps is worth a patrol's look. Fires reach a neighbour a
#: median 12 steps after igniting (test map), and a free brigade has nothing better to do than look.
REVISIT_STEPS = 1
#: Staleness credited per building is capped here, so a far, long-unseen corner does not outweigh a near street.
STALE_CAP = 40
#: Steps a fire should take to cool: brigades needed = water to cool it / (this many full shots each).
COOL_WITHIN_STEPS = 1.0
#: Degrees a burning building gains per step while we cool it, counted twice on top of what it holds (on the
#: test map a 324 m² × 3-floor building at 90–110° gained 10–20° a step between shots).
BURN_GAIN_T = 15.0
#: Energy one water unit removes from a burning building, and the ignition point (SIMULATION.md §1.2, §2).
WATER_ENERGY = 20.0
IGNITION_T = 47.0
#: Heat capacity per m³ by building code (0 wood, 1 steel, 2 concrete; others count as concrete).
HEAT_CAPACITY = {0: 1.1, 1: 1.0, 2: 1.5}
#: Patrol weight of a stale building next to a known fire (`fire_neighbours`), against 1 elsewhere.
NEAR_FIRE_WEIGHT = 4.0
#: A free brigade below this share of a full tank tops up, if few mates are refilling.
TOP_UP_BELOW = 0.6
#: A refilling brigade holding this share of a full tank may be called out to an uncovered fire.
CALL_OUT_AT = 0.4
#: Range margin (mm) for vantage areas, so rounding never leaves a brigade a hair out of range.
RANGE_MARGIN_MM = 500.0
#: Lookouts within this many steps of walking are weighed by their path length, farther ones by `DETOUR`.
LOCAL_REACH_STEPS = 1.0
#: Path length over straight-line distance assumed for farther lookouts.
DETOUR = 1.3
#: Patrol score of a lookout nearer to a mate than to us (the mate's part of the city), against 1.
MATES_LOOKOUT_FACTOR = 0.25
#: Extra path cost (mm) of fighting a fresh fire from an in-range spot that does not see it.
NON_VANTAGE_PENALTY_MM = 40000.0
#: With this many brigades or more, the team's fights never take all of them while buildings go unseen: one
#: patrols.
KEEP_LOOKOUT_FROM = 4
#: Steps a building may go unseen before the team needs a lookout (live, test map seed 2: all four brigades
#: fought and refilled for big building 959 while two fires ignited nearby and were never seen; fires reach a
#: neighbour in ~12 steps).
LOOKOUT_AFTER = 8
#: A teammate's status older than this many steps is ignored (it may have left or lost its connection).
STATUS_MAX_AGE = 2
#: With no fire known, all brigades but this many hold the lookouts that together see the most floor area
#: (`TacticalMap.stations`), and these patrol. Live (test map, kernel seed 2) big building 959 lit while four
#: patrolling brigades stood 38-91 m from it; it was put out when seen a step later, lost when seen 2-4 later.
ROAMING_BRIGADES = 2
#: Stations are held only if together they see at least this share of the inflammable floor area: two see
#: half the test map; on Sakae ten see a fifth, and holding them would leave the search to two brigades.
STATION_MIN_SHARE = 0.4
#: Patrol weight of a building outside the brigade's own sector, against 1 inside (rule 4). Live (Sakae,
#: kernel seeds 1 and 5) the brigades started in the south, searched near where they stood, and five of the
#: seven initial fires, all in the north and west, burnt out unseen.
SECTOR_OUTSIDE_WEIGHT = 0.1
#: Lloyd iterations of the sector partition (it settles within about 20 on the maps we ship).
SECTOR_ITERATIONS = 50
#: A building is kept wet (rule 6) when the water that cools it the step it lights exceeds this many full
#: shots: the one or two brigades that see it first would not hold it. Live (test map, kernel seed 2) a random
#: fire in 3-floor building 959 took 35 shots from all four brigades and burnt out anyway.
WET_ABOVE_SHOTS = 2.0
#: A kept-wet building gets this many times the water that cools it at ignition (at most a tank): heat from
#: the air and from fires nearby spends some of it before it lights.
WET_MARGIN = 2.0
#: The city is quiet, and brigades wet buildings, when no fire is known and every inflammable building was
#: seen within this many steps (before that, early in a run, an initial fire may burn unseen).
WET_QUIET_STEPS = 10


# ------------------------------------------------------------------------------------------- commands


@dataclass(frozen=True)
class Rest:
    reason: str = "nothing to do"


@dataclass(frozen=True)
class Move:
    path: tuple[int, ...]
    reason: str = ""
    destination: tuple[int, int] = (-1, -1)  # -1/-1: walk to the last area's centre


@dataclass(frozen=True)
class Extinguish:
    target: int
    water: int
    reason: str = field(default="", compare=False)


@dataclass(frozen=True)
class Refill:
    """Stay where we are and let the tank fill (the kernel refills whatever the command: sent as a rest)."""

    place: int
    reason: str = field(default="refilling", compare=False)


Command = Rest | Move | Extinguish | Refill


# ------------------------------------------------------------------------------------------- inputs


@dataclass(frozen=True)
class Me:
    """The deciding brigade as it knows itself this step."""

    id: int
    area: int | None  # area id it stands in
    xy: tuple[float, float] | None
    water: int


@dataclass
class Status:
    """What the team knows of one brigade (posted every step it decides)."""

    time: int
    area: int | None
    xy: tuple[float, float] | None
    water: int
    mode: str  # fight | approach | verify | patrol | refill | rest | wet
    target: int | None = None  # building index it fights, approaches or verifies
    goal: int | None = None  # area index its patrol heads for


class TeamBoard:
    """The team's shared blackboard: each brigade's latest `Status`. One per team (in memory or via radio)."""

    def __init__(self) -> None:
        self.status: dict[int, Status] = {}
        self._mates: tuple[tuple[int, int], list[tuple[int, Status]]] | None = None  # one decision asks often

    def post(self, brigade: int, status: Status) -> None:
        self.status[int(brigade)] = status
        self._mates = None

    def mates(self, me: int, time: int) -> list[tuple[int, Status]]:
        """The other brigades' recent statuses by id (read-only: the list is shared until the next post)."""
        key = (int(me), int(time))
        if self._mates is not None and self._mates[0] == key:
            return self._mates[1]
        out = [(b, s) for b, s in sorted(self.status.items()) if b != me and s.time >= time - STATUS_MAX_AGE]
        self._mates = (key, out)
        return out


@dataclass
class Memory:
    """One brigade's tactical memory between steps."""

    refilling: bool = False
    voluntary: bool = False  # topping up by choice (not forced by an empty tank)
    refill_place: int | None = None
    target: int | None = None  # building id of the current fight/approach
    goal: int | None = None  # area id of the patrol goal
    route: tuple[int, ...] = ()  # area ids from where the patrol started toward `goal`
    stuck_moves: int = 0
    last_command: Command | None = None
    last_xy: tuple[float, float] | None = None
    last_area: int | None = None
    wetted: dict[int, int] = field(default_factory=dict)  # building index -> water we poured on it unburnt

    @property
    def stuck(self) -> bool:
        return self.stuck_moves >= STUCK_AFTER

    def track_motion(self, xy: tuple[float, float] | None) -> None:
        """Count consecutive moves that left us in place (call once per step, before deciding)."""
        if isinstance(self.last_command, Move):
            self.stuck_moves = self.stuck_moves + 1 if xy == self.last_xy else 0


class Chooser:
    """The decision module as the tactics use it. `rechoose`: may it be asked again on a masked view?"""

    def __init__(self, choose: Callable[[FireView], int | None], observe: Callable[[FireView], None] | None = None,
                 rechoose: bool = True) -> None:
        self._choose = choose
        self._observe = observe
        self.rechoose = rechoose

    def choose(self, view: FireView) -> int | None:
        return self._choose(view)

    def observe(self, view: FireView) -> None:
        if self._observe is not None:
            self._observe(view)


# ------------------------------------------------------------------------------------------- the map


class TacticalMap:
    """What the tactics precompute once per map: area kinds, line of sight, vantages, patrol lookouts.

    `graph` is an `agent.world.AreaGraph` (ids, xy, index, tree_to, path, nearest); building indices are the
    `MapStatic` ones. `area_building[k]` is the building index of area k, or -1 for roads and hydrants.
    """

    #: Routes and bounded searches kept per map (`route`, `reach`); beyond this the cache starts again.
    ROUTE_CACHE_SIZE = 20000

    def __init__(self, static, graph, sight: SightMap, refuge_ids: Sequence[int], hydrant_ids: Sequence[int],
                 fire: FireConfig) -> None:
        self.static = static
        self.graph = graph
        self.sight = sight
        self.fire = fire
        n = len(graph)
        ids = [int(a) for a in graph.ids]
        self.area_building = np.array([static.index_of.get(a, -1) for a in ids], dtype=np.int64)
        self.is_building_area = self.area_building >= 0
        self.refuge_ids = frozenset(int(r) for r in refuge_ids)
        self.hydrant_ids = frozenset(int(h) for h in hydrant_ids)
        self.is_refuge_area = np.zeros(n, dtype=bool)
        for r in self.refuge_ids:
            if r in graph.index:
                self.is_refuge_area[graph.index[r]] = True
        # Heat capacity of each building (SIMULATION.md §1.1), for the brigades a fire needs.
        cap = np.array([HEAT_CAPACITY.get(int(m), HEAT_CAPACITY[2]) for m in static.material], dtype=np.float64)
        self.heat_capacity = static.volume * cap
        self._vantage: dict[int, np.ndarray] = {}
        self._stations: dict[int, tuple[list[int], float]] = {}
        self._sectors: dict[tuple[tuple[int, int], ...], dict[int, np.ndarray]] = {}
        self._wet_quota: np.ndarray | None = None
        self._kept_wet: dict[tuple[tuple[int, int], ...], tuple[np.ndarray, dict[int, np.ndarray]]] = {}
        self._approach: dict[int, tuple[list[float], list[int]]] = {}
        self.bad_vantage: dict[int, set[int]] = {}  # building index -> area indices that did not show it
        self.hopeless: set[int] = set()  # building indices without any vantage left
        # Patrol lookouts: road areas that see at least one inflammable building; flat (row, building) pairs.
        inflammable = static.inflammable
        self.not_inflammable = ~inflammable
        cand, rows, cols = [], [], []
        for k in range(n):
            if self.is_building_area[k]:
                continue
            seen = sight.sees(k)
            seen = seen[inflammable[seen]]
            if seen.size:
                rows.append(np.full(seen.size, len(cand), dtype=np.int64))
                cols.append(seen)
                cand.append(k)
        self.lookouts = np.asarray(cand, dtype=np.int64)
        self.lookout_row = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
        self.lookout_building = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
        self.lookout_pos = {int(k): i for i, k in enumerate(cand)}
        self.lookout_xy = graph.xy[self.lookouts] if cand else np.zeros((0, 2))
        self.lookout_x = self.lookout_xy[:, 0].copy()  # columns: the patrol's distances in few array operations
        self.lookout_y = self.lookout_xy[:, 1].copy()
        #: Per start area, the lookouts a patrol weighs by path length: (lookout positions, steps of travel).
        self.local_lookouts: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        # Outgoing edges with their lengths, for the bounded searches of the patrol.
        self._out: list[list[tuple[int, float]]] = [[] for _ in range(n)]
        for v, incoming in enumerate(graph._incoming):
            for u, w in incoming:
                self._out[u].append((v, w))
        #: Routes found so far, (start, goal) -> area ids, and bounded searches, (start, -1 - limit) -> their
        #: result: both depend on the map alone, and patrolling brigades ask for the same ones again and again.
        #: Worlds that rebuild the map for the same city may share it.
        self.routes: dict[tuple[int, int], Any] = {}
        #: `_stale_weights` before the mates' views are masked, for the (view, last_seen, time) it was made for.
        self.stale_base: tuple[tuple[Any, ...], np.ndarray] | None = None

    def stations(self, k: int) -> tuple[list[int], float]:
        """Area indices of at most `k` lookouts that together see the most inflammable floor area, picked
        greedily (best first; fewer when they already see all of it), and the share of that area they see."""
        hit = self._stations.get(k)
        if hit is None:
            st = self.static
            area = (st.ground_area * st.floors * st.inflammable).astype(np.float64)
            sees = np.zeros((self.lookouts.size, st.n_buildings), dtype=bool)
            sees[self.lookout_row, self.lookout_building] = True
            unseen = area.copy()
            chosen: list[int] = []
            for _ in range(k):
                gain = sees @ unseen
                best = int(np.argmax(gain)) if gain.size else 0
                if not gain.size or gain[best] <= 0:
                    break
                chosen.append(int(self.lookouts[best]))
                unseen[sees[best]] = 0.0
            total = float(area.sum())
            hit = (chosen, 1.0 - float(unseen.sum()) / total if total > 0 else 0.0)
            self._stations[k] = hit
        return hit

    def sectors(self, starts: tuple[tuple[int, int], ...]) -> dict[int, np.ndarray]:
        """Per brigade id, its patrol sector (a mask over buildings) for a team that started at `starts`,
        (brigade id, area id) pairs; empty for fewer than two brigades.

        The inflammable buildings are split into one compact group per brigade (k-means on their positions,
        seeded spread out over the city, not at the brigades: a team that starts in one corner still splits the
        whole city), and the groups are handed out so that the brigades' walks to them are short in total
        (nearest pairs first, then pairwise swaps). It depends on the map and `starts` alone, so every brigade
        of a radio team computes the same partition."""
        hit = self._sectors.get(starts)
        if hit is not None:
            return hit
        # By start area, not id: the partition follows where the brigades stand, whatever their ids (sim_lite
        # numbers its brigades differently from the kernel).
        known = sorted((a, b, k) for b, a in starts if (k := self.area_index(a)) is not None)
        idx = np.flatnonzero(self.static.inflammable)
        out: dict[int, np.ndarray] = {}
        if len(known) >= 2 and idx.size >= len(known):
            pts = self.static.building_xy[idx].astype(np.float64)
            centre, label = _k_means(pts, len(known))
            start_xy = self.graph.xy[[k for _, _, k in known]].astype(np.float64)
            walk = np.hypot(start_xy[:, None, 0] - centre[None, :, 0], start_xy[:, None, 1] - centre[None, :, 1])
            for (_, brigade, _), group in zip(known, _short_walks(walk), strict=True):
                mask = np.zeros(self.static.n_buildings, dtype=bool)
                mask[idx[label == group]] = True
                out[int(brigade)] = mask
        self._sectors[starts] = out
        return out

    def reach(self, start: int, limit: float) -> tuple[dict[int, float], dict[int, int]]:
        """Areas within path length `limit` of area index `start`: (distance, previous area) by index (cached
        with the routes; callers only read them)."""
        key = (start, -1 - int(limit))
        hit = self.routes.get(key)
        if hit is not None:
            return hit  # type: ignore[return-value]
        if len(self.routes) > self.ROUTE_CACHE_SIZE:
            self.routes.clear()
        dist = {start: 0.0}
        prev: dict[int, int] = {}
        heap = [(0.0, start)]
        out = self._out
        while heap:
            d, u = heapq.heappop(heap)
            if d > dist[u]:
                continue
            for v, w in out[u]:
                nd = d + w
                if nd <= limit and nd < dist.get(v, math.inf):
                    dist[v] = nd
                    prev[v] = u
                    heapq.heappush(heap, (nd, v))
        self.routes[key] = (dist, prev)  # type: ignore[assignment]
        return dist, prev

    def route(self, start: int, goal: int) -> list[int] | None:
        """Shortest path (area ids) between two area indices, by A* with the straight line as the bound:
        a one-off query explores a corridor instead of the whole map."""
        key = (start, goal)
        if key in self.routes:
            hit = self.routes[key]
            return None if hit is None else list(hit)
        if len(self.routes) > self.ROUTE_CACHE_SIZE:
            self.routes.clear()
        found = self._a_star(start, goal)
        self.routes[key] = found
        return None if found is None else list(found)

    def _a_star(self, start: int, goal: int) -> list[int] | None:
        xy = self.graph.xy
        gx, gy = xy[goal]

        def h(k: int) -> float:
            return math.hypot(xy[k, 0] - gx, xy[k, 1] - gy)

        dist = {start: 0.0}
        prev: dict[int, int] = {}
        heap = [(h(start), start)]
        out = self._out
        done: set[int] = set()
        while heap:
            _, u = heapq.heappop(heap)
            if u == goal:
                return self.walk_back(prev, goal)
            if u in done:
                continue
            done.add(u)
            du = dist[u]
            for v, w in out[u]:
                nd = du + w
                if nd < dist.get(v, math.inf):
                    dist[v] = nd
                    prev[v] = u
                    heapq.heappush(heap, (nd + h(v), v))
        return None

    def walk_back(self, prev: dict[int, int], target: int) -> list[int]:
        """Area ids from the search's start to `target`, from a `reach` result."""
        out = [target]
        while out[-1] in prev:
            out.append(prev[out[-1]])
        ids = self.graph.ids
        return [int(ids[k]) for k in reversed(out)]

    def unreachable_lookout(self, pos: int) -> None:
        """Lookout `pos` cannot be reached from here: stop offering it (its buildings count for nothing)."""
        self.lookout_building = self.lookout_building[self.lookout_row != pos]
        self.lookout_row = self.lookout_row[self.lookout_row != pos]

    @staticmethod
    def from_outlines(static, area_ids: Sequence[int], area_xy: np.ndarray,
                      edges: Sequence[Sequence[tuple[int, int, int, int, int]]], refuge_ids: Sequence[int],
                      hydrant_ids: Sequence[int], fire: FireConfig, view_distance: float, ray_count: int,
                      graph=None, sight: SightMap | None = None) -> TacticalMap:
        """Build from plain map data, as any world has it: every area's id, centre and outline (edges as
        (x0, y0, x1, y1, neighbour id or 0)); `graph` defaults to an `AreaGraph` over the same areas, and a
        `sight` computed before for the same map is reused."""
        from agent.sight import Walls
        from agent.world import AreaGraph

        xy = np.asarray(area_xy, dtype=np.float64).reshape(-1, 2)
        if graph is None:
            graph = AreaGraph(area_ids, xy, [[e[4] for e in es if e[4]] for es in edges])
        index_of = static.index_of
        area_building = np.array([index_of.get(int(a), -1) for a in graph.ids], dtype=np.int64)
        if sight is None:
            by_id = dict(zip((int(a) for a in area_ids), edges, strict=True))
            walls = Walls.build([by_id[int(a)] for a in graph.ids], area_building >= 0)
            sight = SightMap.build(walls, graph.xy, area_building, static.n_buildings, view_distance, ray_count)
        return TacticalMap(static, graph, sight, refuge_ids, hydrant_ids, fire)

    def area_index(self, area_id: int | None) -> int | None:
        return None if area_id is None else self.graph.index.get(int(area_id))

    def vantage(self, b: int) -> np.ndarray:
        """Area indices to fight building `b` from: not a building, within extinguish range of its centre, and
        (by line of sight) showing it. Without any: road areas within sight range, then any within reach."""
        hit = self._vantage.get(b)
        if hit is not None:
            return hit
        g = self.graph
        centre = self.static.building_xy[b]
        reach = float(self.fire.max_distance) - RANGE_MARGIN_MM
        d = np.hypot(*(g.xy - centre).T)
        road = ~self.is_building_area
        bad = np.zeros(len(g), dtype=bool)
        bad[list(self.bad_vantage.get(b, ()))] = True
        seen = np.zeros(len(g), dtype=bool)
        seen[self.sight.seen_from(b)] = True
        out = np.flatnonzero(seen & road & (d <= reach) & ~bad)
        if out.size == 0:
            out = np.flatnonzero(road & (d <= min(reach, self.sight.view_distance)) & ~bad)
        if out.size == 0:
            out = np.flatnonzero((d <= reach) & ~self.is_refuge_area & ~bad)
        self._vantage[b] = out
        if out.size == 0:
            self.hopeless.add(int(b))
        return out

    def approach(self, b: int) -> tuple[list[float], list[int]]:
        """(cost, next area) toward the spots to fight building `b` from, for every area index: road areas
        within extinguish range, a vantage at no extra cost and any other at `NON_VANTAGE_PENALTY_MM`, so a
        fresh fire is hit soon and from where it stays in view when that costs little more (cached)."""
        hit = self._approach.get(b)
        if hit is not None:
            return hit
        g = self.graph
        reach = float(self.fire.max_distance) - RANGE_MARGIN_MM
        d = np.hypot(*(g.xy - self.static.building_xy[b]).T)
        start = {int(k): NON_VANTAGE_PENALTY_MM for k in np.flatnonzero(~self.is_building_area & (d <= reach))}
        start.update({int(k): 0.0 for k in self.vantage(b)})
        dist, nxt = g.tree_from_costs(start)
        self._approach[b] = (dist, nxt)
        return dist, nxt

    def approach_path(self, here: int, b: int) -> list[int] | None:
        dist, nxt = self.approach(b)
        if not math.isfinite(dist[here]):
            return None
        out = [here]
        while nxt[out[-1]] >= 0:
            out.append(nxt[out[-1]])
        ids = self.graph.ids
        return [int(ids[k]) for k in out]

    def without_hopeless(self, view: FireView) -> FireView:
        """`view` with the fires we found no spot to see masked out (the strategy would pick them forever)."""
        if not self.hopeless:
            return view
        idx = np.fromiter(self.hopeless, dtype=np.int64)
        if not np.count_nonzero(on_fire(view.fieryness[idx])):
            return view
        fier = view.fieryness.copy()
        fier[idx] = UNBURNT
        return replace(view, fieryness=fier)

    def drop_vantage(self, b: int, area: int) -> None:
        """Area `area` did not show building `b` (the brigade stood off its centre, or a ray grazed a corner)."""
        self.bad_vantage.setdefault(b, set()).add(int(area))
        self._vantage.pop(b, None)
        self._approach.pop(b, None)

    def water_needed(self, b: int, temperature: float, gain_steps: float = 2.0) -> float:
        """Water that cools burning building `b` below ignition, with `gain_steps` steps of burn gain on top."""
        excess = max(float(temperature) - IGNITION_T + 1.0, 0.0) + gain_steps * BURN_GAIN_T
        return excess * float(self.heat_capacity[b]) / WATER_ENERGY

    def wet_quota(self, b: int) -> float:
        """Water to pour on unburnt building `b` so that it goes out the step it lights (rule 6): `WET_MARGIN`
        times what cools it from ignition (`IGNITION_ENERGY_FACTOR` × the ignition point, one step of burn gain), at
        most a tank; 0 for a building that is not heavy (`WET_ABOVE_SHOTS`) or cannot burn."""
        return float(self._wet_quotas()[b])

    def _wet_quotas(self) -> np.ndarray:
        """`wet_quota` of every building, computed once per map."""
        if self._wet_quota is None:
            need = np.array([self.water_needed(k, IGNITION_ENERGY_FACTOR * IGNITION_T, gain_steps=1.0)
                             for k in range(self.static.n_buildings)])
            heavy = self.static.inflammable & (need > WET_ABOVE_SHOTS * float(self.fire.max_water_per_step))
            self._wet_quota = np.where(heavy, np.minimum(WET_MARGIN * need, float(self.fire.tank_maximum)), 0.0)
        return self._wet_quota

    def kept_wet(self, starts: tuple[tuple[int, int], ...], brigade: int) -> np.ndarray:
        """Indices of the heavy buildings `brigade` keeps wet, largest quota first: those of its sector
        (`sectors`, the same split in every brigade of a radio team), or all of them for a brigade whose team's
        starts are unknown."""
        hit = self._kept_wet.get(starts)
        if hit is None:
            quota = self._wet_quotas()
            heavy = np.flatnonzero(quota > 0)
            heavy = heavy[np.argsort(-quota[heavy], kind="stable")]
            hit = heavy, ({b: heavy[mask[heavy]] for b, mask in self.sectors(starts).items()} if starts else {})
            self._kept_wet[starts] = hit
        every, by_brigade = hit
        return by_brigade.get(brigade, every)

    def brigades_needed(self, b: int, temperature: float, team: int) -> int:
        """Brigades that cool burning building `b` within `COOL_WITHIN_STEPS` full shots each."""
        water = self.water_needed(b, temperature)
        per_brigade = COOL_WITHIN_STEPS * float(self.fire.max_water_per_step)
        return int(min(max(1, math.ceil(water / per_brigade)), max(1, team)))


def _k_means(pts: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """`n` centres of `pts` (Lloyd's iterations from farthest-point seeds, deterministic) and each point's."""
    d2 = ((pts - pts.mean(axis=0)) ** 2).sum(axis=1)
    seeds = [int(np.argmin(d2))]
    d2 = ((pts - pts[seeds[0]]) ** 2).sum(axis=1)
    for _ in range(n - 1):  # the farthest point next: seeds over the whole city
        seeds.append(int(np.argmax(d2)))
        d2 = np.minimum(d2, ((pts - pts[seeds[-1]]) ** 2).sum(axis=1))
    centre = pts[seeds]
    label = np.zeros(len(pts), dtype=np.int64)
    for _ in range(SECTOR_ITERATIONS):
        label = ((pts[:, None, :] - centre[None, :, :]) ** 2).sum(axis=2).argmin(axis=1)
        moved = centre.copy()
        for j in range(n):
            if (label == j).any():
                moved[j] = pts[label == j].mean(axis=0)
        if np.array_equal(moved, centre):
            break
        centre = moved
    return centre, label


def _short_walks(walk: np.ndarray) -> list[int]:
    """One group per walker, `walk[i, j]` the walk of walker i to group j: the shortest pairs first, then
    pairwise swaps while a swap shortens the two walks (by more than a millimetre)."""
    n = walk.shape[0]
    owner, taken = [-1] * n, set()
    for flat in np.argsort(walk, axis=None, kind="stable").tolist():
        i, j = divmod(flat, n)
        if owner[i] < 0 and j not in taken:
            owner[i] = j
            taken.add(j)
    swapped = True
    while swapped:
        swapped = False
        for i in range(n):
            for k in range(i + 1, n):
                a, b = owner[i], owner[k]
                if walk[i, b] + walk[k, a] < walk[i, a] + walk[k, b] - 1.0:
                    owner[i], owner[k] = b, a
                    swapped = True
    return owner


# ------------------------------------------------------------------------------------------- deciding


@dataclass
class Situation:
    """Everything one decision reads. `last_seen[i]`: step building i was last perceived (-1: never)."""

    map: TacticalMap
    view: FireView
    last_seen: np.ndarray
    time: int
    me: Me
    memory: Memory
    board: TeamBoard
    chooser: Chooser
    refill_threshold: int
    refill_places: Sequence[int]  # area ids usable now (refuges that can refill, hydrants free for us)
    team_size: int = 1
    #: Mates' sightings and statuses reach us a step late (a radio team); False when they share one board.
    heard_late: bool = False
    #: (brigade id, area id) where each brigade of the team stood at its first decision, sorted by id: the
    #: patrol sectors (`TacticalMap.sectors`). Empty: no sectors.
    team_starts: tuple[tuple[int, int], ...] = ()

    @property
    def config(self) -> FireConfig:
        return self.view.config

    def age(self, b: int) -> int:
        seen = int(self.last_seen[b])
        return 10 ** 6 if seen < 0 else self.time - seen


def decide(s: Situation) -> Command:
    """This step's command for `s.me` (see the module docstring for the rules)."""
    me, mem, cfg = s.me, s.memory, s.config
    here = s.map.area_index(me.area)
    if here is None:
        return _post(s, "rest", None, Rest("own position unknown"))

    if mem.refilling and rules.refill_complete(me.water, cfg):
        mem.refilling = mem.voluntary = False
        mem.refill_place = None
    if not mem.refilling and rules.needs_refill(me.water, cfg, s.refill_threshold):
        mem.refilling, mem.voluntary = True, False
    if mem.refilling:
        called = _called_out(s)
        if called is None:
            s.chooser.observe(s.view)  # a learner still counts the reward of steps it did not decide
            return _refill(s, here)
        mem.refilling = mem.voluntary = False
        mem.refill_place = None
        return _fight(s, here, called)

    target = _choose_target(s)
    if target is not None and _claimed(s)[target] and _on_lookout(s):
        target = _choose_unclaimed(s)
    if target is None:
        mem.target = None
        wet = _wet(s, here)
        if wet is not None:
            return wet
        if _should_top_up(s):
            mem.refilling, mem.voluntary = True, True
            return _refill(s, here)
        return _patrol(s, here)
    return _fight(s, here, target)


def _post(s: Situation, mode: str, target: int | None, command: Command, goal: int | None = None) -> Command:
    s.board.post(s.me.id, Status(s.time, s.me.area, s.me.xy, s.me.water, mode, target, goal))
    return command


# ----- choosing what to fight


def _saturated(s: Situation, view: FireView) -> np.ndarray:
    """Burning buildings that enough mates nearer than us already claim (see rule 3)."""
    out = np.zeros(view.static.n_buildings, dtype=bool)
    if s.me.xy is None:
        return out
    claims: dict[int, list[tuple[float, int]]] = {}
    for mate, st in _claiming(s):
        if st.xy is not None:
            claims.setdefault(st.target, []).append((_dist(st.xy, view.static.building_xy[st.target]), mate))
    for b, cl in claims.items():
        if not on_fire(view.fieryness[b : b + 1])[0]:
            continue
        mine = (_dist(s.me.xy, view.static.building_xy[b]), s.me.id)
        nearer = sum(1 for c in cl if c < mine)
        if nearer >= _needed(s, b):
            out[b] = True
    return out


def _needed(s: Situation, b: int) -> int:
    if s.age(b) > FRESH_STEPS:
        return 1  # only a look is needed before anything else
    return s.map.brigades_needed(b, float(s.view.temperature[b]), s.team_size)


#: The modes in which a mate's `Status.target` is a fire it has taken on.
CLAIMING_MODES = ("fight", "approach", "verify")


def _claiming(s: Situation) -> list[tuple[int, Status]]:
    """Mates that say they fight, approach or verify a fire (their `target`)."""
    return [(b, st) for b, st in s.board.mates(s.me.id, s.time)
            if st.target is not None and st.mode in CLAIMING_MODES]


def _claimed(s: Situation) -> np.ndarray:
    """Buildings some mate claims."""
    out = np.zeros(s.view.static.n_buildings, dtype=bool)
    for _, st in _claiming(s):
        out[st.target] = True
    return out


def _on_lookout(s: Situation) -> bool:
    """Is this brigade the team's lookout (rule 3)? Brigades free to fight are those not refilling; the
    lookout is the free one with the least water among those not shooting (ties: the highest id), as the
    board shows them. A refilling brigade cannot look (a refuge sees almost nothing), a shooting one should
    not stop, and a look needs no water while a big fire needs all there is."""
    if s.team_size < KEEP_LOOKOUT_FROM:
        return False
    free = [(b, st) for b, st in s.board.mates(s.me.id, s.time) if st.mode != "refill"]
    if not free:
        return False  # we are the only brigade free to fight
    mine = s.board.status.get(s.me.id)
    if mine is not None and mine.time >= s.time - 1 and mine.mode == "fight":
        return False
    me = (s.me.water, -s.me.id)
    if not all(st.mode == "fight" or (st.water, -b) > me for b, st in free):
        return False
    return _lookout_wanted(s)  # last: it scans every building


def _lookout_wanted(s: Situation) -> bool:
    """Some building has gone unseen for `LOOKOUT_AFTER` steps and no mate is patrolling."""
    if any(st.mode == "patrol" for _, st in s.board.mates(s.me.id, s.time)):
        return False
    seen = np.maximum(s.last_seen, 0)  # never seen: unseen since the start
    unseen = s.map.static.inflammable & (s.view.fieryness != BURNT_OUT) & (seen < s.time - LOOKOUT_AFTER)
    return bool(unseen.any())


def _choose_target(s: Situation) -> int | None:
    """The strategy's target; when it is saturated, the strategy's choice among the fires left (fixed rules)."""
    view = s.map.without_hopeless(s.view)
    target = s.chooser.choose(view)
    if target is None or not s.chooser.rechoose:
        return target
    saturated = _saturated(s, view)
    if not saturated[target]:
        return target
    return _choose_without(s, view, saturated)


def _choose_unclaimed(s: Situation) -> int | None:
    """The lookout's fight: the strategy's choice among the fires no mate claims (fixed rules), else none."""
    if not s.chooser.rechoose:
        return None
    return _choose_without(s, s.map.without_hopeless(s.view), _claimed(s))


def _choose_without(s: Situation, view: FireView, masked: np.ndarray) -> int | None:
    """The strategy asked again with the `masked` fires hidden; None when no fire is left."""
    fier = view.fieryness.copy()
    fier[masked] = UNBURNT
    if not np.count_nonzero(on_fire(fier)):
        return None
    return s.chooser.choose(replace(view, fieryness=fier))


def _called_out(s: Situation) -> int | None:
    """While refilling with a few shots in the tank: a fire nobody nearer covers, or None. A brigade in a
    refuge sees nothing, so a whole team refilling would otherwise wait there while the city burns."""
    if not s.chooser.rechoose or s.me.water < CALL_OUT_AT * s.config.tank_maximum:
        return None
    if not s.view.has_fire:
        return None
    target = _choose_target(s)  # a stale fire calls out one brigade to look (it needs one)
    if target is None or s.age(target) > FRESH_STEPS:
        return target
    # A fresh one only if our water finishes it: short trips with a few shots each spend the team's time
    # walking between the refuge and a fire too big for them.
    need = s.map.water_needed(target, float(s.view.temperature[target]))
    return target if need <= s.me.water else None


def _wet(s: Situation, here: int) -> Command | None:
    """While the city is quiet, pour water on the next heavy building of ours that still needs some (rule 6),
    or walk to where we can; None when there is nothing to wet or the city is not quiet."""
    me, mem, tm, cfg = s.me, s.memory, s.map, s.config
    if s.view.has_fire or me.water < cfg.max_water_per_step or me.xy is None or tm.is_building_area[here]:
        return None
    fier = s.view.fieryness
    due = [(b, left) for b in tm.kept_wet(s.team_starts, me.id).tolist()
           if (left := tm.wet_quota(b) - mem.wetted.get(b, 0)) > 0 and int(fier[b]) in NEVER_BURNT]
    if not due:  # most steps: every one of ours has its quota (the scan below is over the whole city)
        return None
    if ((s.last_seen < max(0, s.time - WET_QUIET_STEPS)) & tm.static.inflammable & (fier != BURNT_OUT)).any():
        return None  # a fire may burn where nobody looked lately
    for b, left in due:
        if s.age(b) == 0 and rules.in_range(me.xy, s.view.static.building_xy[b], cfg):
            amount = int(min(cfg.max_water_per_step, me.water, math.ceil(left)))
            mem.wetted[b] = mem.wetted.get(b, 0) + amount
            return _post(s, "wet", b, Extinguish(int(s.view.static.building_ids[b]), amount,
                                                 reason=f"wet {int(s.view.static.building_ids[b])}"))
    walk_to = due[0][0]
    path = tm.approach_path(here, walk_to)
    if path is None or len(path) < 2:
        return None
    return _post(s, "wet", walk_to, Move(tuple(path), reason=f"wet {int(s.view.static.building_ids[walk_to])}"))


def _should_top_up(s: Situation) -> bool:
    cfg = s.config
    if s.me.water >= TOP_UP_BELOW * cfg.tank_maximum or not s.refill_places:
        return False
    refilling = sum(1 for _, st in s.board.mates(s.me.id, s.time) if st.mode == "refill")
    return refilling < max(1, s.team_size // 3)


# ----- fighting


def _fight(s: Situation, here: int, b: int) -> Command:
    me, mem, tm, cfg = s.me, s.memory, s.map, s.config
    bid = int(s.view.static.building_ids[b])
    mem.target, mem.goal = bid, None
    fresh = s.age(b) <= FRESH_STEPS and not _maybe_out(s, b)
    in_building = bool(tm.is_building_area[here])
    if fresh and not in_building and me.xy is not None and rules.in_range(me.xy, s.view.static.building_xy[b], cfg):
        amount = rules.extinguish_water(me.water, cfg)
        if amount > 0:
            return _post(s, "fight", b, Extinguish(bid, amount, reason=f"fight {bid}"))
    mode = "approach" if fresh else "verify"
    spots = tm.vantage(b)
    if here in set(spots.tolist()):
        # We stand on a vantage, yet cannot fight from it: the last perception did not show the target, or
        # it is out of range. Off the area's centre (a move cut short), step to it; else the vantage is wrong.
        centre = tm.graph.xy[here]
        if me.xy is not None and _dist(me.xy, centre) > RANGE_MARGIN_MM:
            return _post(s, mode, b, Move((int(me.area),), reason=f"{mode} {bid}: to the centre"))
        tm.drop_vantage(b, here)
        spots = tm.vantage(b)
    if mem.stuck or spots.size == 0:
        fallback = _fire_within_reach(s, here)
        if fallback is not None:
            return fallback
    if spots.size == 0:
        return _post(s, "rest", None, Rest(f"no spot to see {bid}"))
    if fresh:
        path = tm.approach_path(here, b)
    else:
        found = tm.graph.nearest(me.area, [int(tm.graph.ids[k]) for k in spots])
        path = None if found is None else found[2]
    if path is None or len(path) < 2:
        return _post(s, "rest", None, Rest("target unreachable"))
    return _post(s, mode, b, Move(tuple(path), reason=f"{mode} {bid}"))


def _maybe_out(s: Situation, b: int) -> bool:
    """News of fire `b` from `age` ≥ 1 steps ago, while the shots fired at it since (by mates that say they
    fight it, and our own last one) may have put it out. Live, a radio team acted on mates' reports of a fire
    a mate's shot had just finished: 6–14 % of its extinguish commands hit buildings already out."""
    age = s.age(b)
    if age == 0:
        return False
    shooters = sum(1 for _, st in s.board.mates(s.me.id, s.time) if st.mode == "fight" and st.target == b)
    last = s.memory.last_command
    bid = int(s.view.static.building_ids[b])
    if isinstance(last, Extinguish) and last.target == bid:
        shooters += 1
    if shooters == 0:
        return False
    water = shooters * max(1, age) * float(s.config.max_water_per_step)
    # No burn gain on top: whether those shots may have been enough, not what a fight should bring.
    return water >= s.map.water_needed(b, float(s.view.temperature[b]), gain_steps=0.0)


def _fire_within_reach(s: Situation, here: int) -> Command | None:
    """Extinguish the nearest burning building within max-distance (ties: lowest id), if we have water."""
    me, cfg, view = s.me, s.config, s.view
    amount = rules.extinguish_water(me.water, cfg)
    if me.xy is None or amount <= 0 or s.map.is_refuge_area[here]:
        return None
    burning = np.flatnonzero(on_fire(view.fieryness))
    if burning.size == 0:
        return None
    d = view.static.building_xy[burning] - np.asarray(me.xy)
    d2 = np.einsum("ij,ij->i", d, d)
    _, bid, i = min(zip(d2.tolist(), view.static.building_ids[burning].tolist(), burning.tolist(), strict=True))
    if not rules.in_range(me.xy, view.static.building_xy[i], cfg):
        return None
    return _post(s, "fight", int(i), Extinguish(int(bid), amount, reason=f"stuck: fight {bid}"))


# ----- patrolling


def _patrol(s: Situation, here: int) -> Command:
    """Head for the lookout that sees the most stale buildings per step of travel (rule 4).

    A brigade perceives only where each step ends, so lookouts within `LOCAL_REACH_STEPS` are weighed by
    their true path length; farther ones by the straight line (times `DETOUR`). The goal is kept until it
    is reached or no longer worth the trip.
    """
    tm, mem = s.map, s.memory
    if tm.lookouts.size == 0:
        return _post(s, "rest", None, Rest("nothing to search"))
    if s.heard_late and mem.last_command is None:
        # Live (test map, kernel seeds 1 and 3) the radio team's first patrol step led two brigades away from
        # the big initial fire their mates reported a step later, and it burnt out.
        return _post(s, "rest", None, Rest("first step: waiting for the mates' reports"))
    watch = _station(s, here)
    if watch is not None:
        return watch
    goal = tm.area_index(mem.goal)
    if goal is not None and goal != here:
        keep = _patrol_weights(s, yield_to=lambda mate: mate < s.me.id)
        if np.count_nonzero(keep[tm.sight.sees(goal)]):  # weights are never negative: a sum > 0
            path = _follow(s, here, goal)
            if path is not None and len(path) > 1:
                return _post(s, "patrol", None, Move(tuple(path), reason=f"patrol {mem.goal}"), goal)
    weight = _patrol_weights(s)
    mem.goal = None
    value = np.bincount(tm.lookout_row, weights=weight[tm.lookout_building], minlength=tm.lookouts.size)
    station = not np.count_nonzero(value)  # the weights are never negative
    if station:  # everything seen just now: stand where we see the most that no mate sees
        value = np.bincount(tm.lookout_row, weights=_coverage_weights(s)[tm.lookout_building],
                            minlength=tm.lookouts.size)
    x, y = map(float, tm.graph.xy[here] if s.me.xy is None else s.me.xy)
    dx, dy = tm.lookout_x - x, tm.lookout_y - y
    steps = DETOUR * np.hypot(dx, dy) / TRAVEL_MM_PER_STEP
    dist, prev = tm.reach(here, LOCAL_REACH_STEPS * TRAVEL_MM_PER_STEP)
    local = tm.local_lookouts.get(here)
    if local is None:
        near = [(tm.lookout_pos[k], d) for k, d in dist.items() if k in tm.lookout_pos]
        local = tm.local_lookouts[here] = (np.array([p for p, _ in near], dtype=np.int64),
                                           np.array([d for _, d in near], dtype=np.float64) / TRAVEL_MM_PER_STEP)
    steps[local[0]] = local[1]
    score = value / (1.0 + steps)
    mates = [st.xy for _, st in s.board.mates(s.me.id, s.time) if st.xy is not None]
    if mates:  # a lookout nearer to a mate is the mate's to visit: the team spreads over the city
        if len(mates) == 1:  # one mate: no 2-D arrays
            mx, my = tm.lookout_x - float(mates[0][0]), tm.lookout_y - float(mates[0][1])
            d_mate = mx * mx + my * my
        else:
            m = np.array(mates, dtype=np.float64).reshape(-1, 2)
            mx, my = tm.lookout_x[:, None] - m[:, 0], tm.lookout_y[:, None] - m[:, 1]
            d_mate = (mx * mx + my * my).min(axis=1)
        score[d_mate < dx * dx + dy * dy] *= MATES_LOOKOUT_FACTOR
    if here in tm.lookout_pos and not station:
        score[tm.lookout_pos[here]] = 0.0  # what it sees, we see now
    best = int(score.argmax())
    if score[best] <= 0:
        return _post(s, "rest", None, Rest("nothing reachable to search"))
    target = int(tm.lookouts[best])
    if station and target == here:
        return _post(s, "patrol", None, Rest("watch from a lookout"), here)
    goal_id = int(tm.graph.ids[target])
    mem.goal = goal_id
    if target in dist:
        path = tm.walk_back(prev, target)
        mem.route = tuple(path)
    else:
        path = _follow(s, here, target)
    if path is None or len(path) < 2:
        mem.goal = None
        tm.unreachable_lookout(best)
        return _post(s, "rest", None, Rest("nothing reachable to search"))
    return _post(s, "patrol", None, Move(tuple(path), reason=f"patrol {goal_id}"), target)


def _station(s: Situation, here: int) -> Command | None:
    """With no fire known, the brigade of id rank r (among itself and the mates it hears) holds the team's
    station r while r < team size − `ROAMING_BRIGADES`; None for the others, when a fire is known, or when
    the stations see too little of the city (`STATION_MIN_SHARE`)."""
    if not _stations_used(s) or s.view.has_fire:
        return None
    stations, _ = s.map.stations(s.team_size - ROAMING_BRIGADES)
    team = sorted({s.me.id, *(mate for mate, _ in s.board.mates(s.me.id, s.time))})
    rank = team.index(s.me.id)
    if rank >= len(stations):
        return None
    goal = stations[rank]
    if goal == here:
        return _post(s, "patrol", None, Rest("hold a station"), here)
    path = _follow(s, here, goal)
    if path is None or len(path) < 2:
        return None
    s.memory.goal = int(s.map.graph.ids[goal])
    return _post(s, "patrol", None, Move(tuple(path), reason=f"station {s.memory.goal}"), goal)


def _stations_used(s: Situation) -> bool:
    """Does this team hold stations on this map (`STATION_MIN_SHARE`)? Where it does not, the search is
    spread by sectors instead."""
    holders = s.team_size - ROAMING_BRIGADES
    return holders > 0 and s.map.stations(holders)[1] >= STATION_MIN_SHARE


def _follow(s: Situation, here: int, goal: int) -> list[int] | None:
    """The rest of the remembered route to area index `goal` if we are on it, else a new one."""
    mem, tm = s.memory, s.map
    goal_id = int(tm.graph.ids[goal])
    route = mem.route
    if route and route[-1] == goal_id and s.me.area in route:
        return list(route[route.index(s.me.area):])
    path = tm.route(here, goal)
    mem.route = tuple(path) if path else ()
    return path


def _coverage_weights(s: Situation) -> np.ndarray:
    """1 for every building that can still burn and no mate sees from where it stands or heads."""
    weight = (s.map.static.inflammable & (s.view.fieryness != BURNT_OUT)).astype(np.float64)
    _mask_mates_view(s, weight)
    return weight


def _mask_mates_view(s: Situation, weight: np.ndarray, yield_to: Callable[[int], bool] | None = None) -> None:
    """Zero what mates see from where they stand, and from where they head (only the mates we `yield_to`,
    if given)."""
    tm = s.map
    index = tm.graph.index
    areas = []
    for mate, st in s.board.mates(s.me.id, s.time):
        if st.goal is not None and (yield_to is None or yield_to(mate)):
            areas.append(st.goal)
        if st.area is not None and (a := index.get(int(st.area))) is not None:
            areas.append(a)
    if len(areas) > 8:  # a big team: one gather
        weight[tm.sight.sees_any(areas)] = 0.0
        return
    for a in areas:
        weight[tm.sight.sees(a)] = 0.0


def _stale_weights(s: Situation, yield_to: Callable[[int], bool] | None = None) -> np.ndarray:
    """Per building: how much a look is worth now. Zero for buildings seen within REVISIT_STEPS, burnt out,
    or in view of a mate's position or patrol goal (`_mask_mates_view`)."""
    tm = s.map
    key = (s.view, s.last_seen, s.time)  # the brigades of a shared team decide on the same view each step
    hit = tm.stale_base
    if hit is not None and hit[0][0] is s.view and hit[0][1] is s.last_seen and hit[0][2] == s.time:
        weight = hit[1].copy()
        _mask_mates_view(s, weight, yield_to)
        return weight
    seen = s.last_seen
    # Steps unseen beyond REVISIT_STEPS, capped (never seen: the cap); whole numbers, so exact in float64.
    age = float(s.time - REVISIT_STEPS) - seen
    weight = np.minimum(np.maximum(age, 0.0, out=age), float(STALE_CAP), out=age)
    weight[seen < 0] = STALE_CAP
    # Squared: a building twice as stale is worth four times the look, so far corners are not starved by
    # the near streets that re-age every few steps.
    weight *= weight
    fier = s.view.fieryness
    burning = on_fire(fier).nonzero()[0]
    if burning.size:  # fires spread to their neighbours: look there first
        st = tm.static
        near = np.concatenate([st.neighbour_idx[st.neighbour_ptr[b]:st.neighbour_ptr[b + 1]] for b in burning])
        weight[near] *= NEAR_FIRE_WEIGHT
    weight[tm.not_inflammable | (fier == BURNT_OUT)] = 0.0
    tm.stale_base = (key, weight.copy())
    _mask_mates_view(s, weight, yield_to)
    return weight


def _patrol_weights(s: Situation, yield_to: Callable[[int], bool] | None = None) -> np.ndarray:
    """`_stale_weights`, with buildings outside the brigade's sector counted `SECTOR_OUTSIDE_WEIGHT` times
    (where the team holds no stations and knows where it started)."""
    weight = _stale_weights(s, yield_to)
    if s.team_starts and not _stations_used(s):
        sector = s.map.sectors(s.team_starts).get(s.me.id)
        if sector is not None:
            weight[~sector] *= SECTOR_OUTSIDE_WEIGHT
    return weight


# ----- refilling


def _fill_rate(s: Situation, place: int) -> int:
    cfg = s.config
    return cfg.hydrant_refill_rate if place in s.map.hydrant_ids else cfg.refill_rate


def _refill(s: Situation, here: int) -> Command:
    """Go where the tank is full soonest (travel + filling), staying counts as a place with no travel."""
    me, mem, cfg, g = s.me, s.memory, s.config, s.map.graph
    places = list(s.refill_places)
    need = max(0, cfg.tank_maximum - me.water)
    best: tuple[float, int, list[int]] | None = None
    if me.area in places:
        best = (need / max(1, _fill_rate(s, me.area)), int(me.area), [int(me.area)])
    hydrants = s.map.hydrant_ids
    for group in ([p for p in places if p not in hydrants], [p for p in places if p in hydrants]):
        found = g.nearest(me.area, group) if group else None
        if found is None:
            continue
        place, dist, path = found
        cost = dist / TRAVEL_MM_PER_STEP + need / max(1, _fill_rate(s, place)) + (1.0 if place != me.area else 0.0)
        if best is None or (cost, place) < (best[0], best[1]):
            best = (cost, int(place), path)
    if best is None:
        return _post(s, "rest", None, Rest("no reachable refill place"))
    mem.refill_place = best[1]
    if best[1] == me.area:
        return _post(s, "refill", None, Refill(best[1]))
    if mem.stuck:
        fallback = _fire_within_reach(s, here)
        if fallback is not None:
            return fallback
    return _post(s, "refill", None, Move(tuple(best[2]), reason=f"refill at {best[1]}"))


def _dist(a, b) -> float:
    return float(math.hypot(float(a[0]) - float(b[0]), float(a[1]) - float(b[1])))
