"""Fire brigades in sim_lite: the kernel's side of their commands, and nothing else.

The brigades' decisions are `agent.tactics` (played for sim_lite's team by `sim_lite.team`); this module only
executes the commands they send, under the rules the kernel and its simulators apply (SIMULATION.md §2,
PROTOCOL.md §5.1–5.3):

- **Refill** before extinguishing, every step, whatever the command, from the position at the start of the
  step: `refill_rate` in a refuge (unless its fieryness is 3, 6 or 7), `hydrant_refill_rate` on a hydrant for
  the lowest-id brigade standing on it only; capped at `tank_maximum`.
- **Extinguish** requests are validated in command order and rejected whole when: the target is not a
  building; water used this step + amount > max-sum; amount > tank; Euclidean distance brigade → building
  centroid > max distance; amount < 0.
- Commands sent before `kernel.agents.ignoreuntil` (3) are dropped; one command per brigade per step. Rest and
  Refill are both an AKRest (the kernel refills whatever the command).
- **Movement** (traffic simulator): the path is a list of area ids. The brigade's current area may come first
  (skipped); every next area must share a passable edge with the one before (the previous area's neighbours,
  `RoadGraph.neighbours`); an id that is not an area or a break in the chain rejects the whole move, and so
  does a destination point with an empty path. The brigade then walks from where it stands in straight lines
  through the door into each next area (the midpoint of the outline edge the two share,
  `RoadGraph.waypoints`) to the last area's centre, or to the destination point when one is given: a walk
  through the shared edges, as the traffic simulator's agents walk, not a zig-zag through every small road
  area's centre (on the test map a brigade walking from 913 covers 36 m towards building 254 in one step
  on the kernel and 33 m through the centres). Speed about 0.7 m/s (Gaussian, sd 0.1 m/s) for 60 s of
  simulated time per step, so `MOVE_MM_PER_STEP` = 42 m per step on a free path (no blockades in
  sim_lite). It may stop anywhere on the way; its area is the one it has entered last. A brigade that
  extinguishes does not move.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

from agent.decision import rules
from agent.fireview import REFUGE_NO_REFILL_FIERYNESS, FireConfig
from agent.tactics import Command, Extinguish, Move
from sim_lite.roads import RoadGraph, walk_waypoints

log = logging.getLogger(__name__)

AGENT_SPEED_MM_PER_S = 700.0  # traffic3 mean rescue-agent velocity, 0.7 m/s (PROTOCOL.md §5.3)
AGENT_SPEED_SD_MM_PER_S = 100.0
SECONDS_PER_STEP = 60.0  # traffic3 simulates 60 s per kernel step
MOVE_MM_PER_STEP = AGENT_SPEED_MM_PER_S * SECONDS_PER_STEP  # 42000 mm
IGNORE_UNTIL = 3  # kernel.agents.ignoreuntil: commands at t < 3 are dropped


class Brigades:
    """State of the team's fire brigades (area, position, tank) and the kernel's execution of their commands."""

    def __init__(
        self,
        graph: RoadGraph,
        building_xy: np.ndarray,
        building_urn_refuge: np.ndarray,
        hydrant_nodes: np.ndarray,
        config: FireConfig,
        ids: Sequence[int],
        start_nodes: Sequence[int],
        speeds_mm: Sequence[float] | None = None,
    ) -> None:
        """`building_urn_refuge`: bool [N], True for refuges; `hydrant_nodes`: graph nodes of hydrants."""
        if len(ids) != len(start_nodes):
            raise ValueError(f"{len(ids)} brigade ids for {len(start_nodes)} start areas")
        order = np.argsort(np.asarray(ids, dtype=np.int64), kind="stable")
        if not np.array_equal(order, np.arange(len(ids))):
            raise ValueError("brigade ids must be given in increasing order (index 0 = lowest id)")
        self.graph = graph
        self.config = config
        self.building_xy = np.asarray(building_xy, dtype=np.float64)
        self.n_buildings = len(self.building_xy)
        self.ids = np.asarray(ids, dtype=np.int64)
        n = len(self.ids)
        self.node = [int(s) for s in start_nodes]  # the area each brigade is in
        self.speed = list(speeds_mm) if speeds_mm is not None else [MOVE_MM_PER_STEP] * n
        self.water = np.full(n, config.tank_maximum, dtype=np.int64)
        self.xy = graph.node_xy[np.asarray(self.node, dtype=np.int64)].copy().reshape(n, 2)
        refuge_nodes = np.flatnonzero(np.asarray(building_urn_refuge, dtype=bool))  # building i = node i
        self.refuge_nodes = refuge_nodes.astype(np.int64)
        self.hydrant_nodes = np.asarray(hydrant_nodes, dtype=np.int64)
        self._refuge_set = set(self.refuge_nodes.tolist())
        self._hydrant_set = set(self.hydrant_nodes.tolist())
        self.rejected_moves = 0  # moves the traffic simulator's validation refused (a tactics bug if > 0)

    @property
    def n(self) -> int:
        return len(self.ids)

    # ---- where a brigade is -------------------------------------------------------------------------
    def area_node(self, b: int) -> int:
        return self.node[b]

    def area_nodes(self) -> list[int]:
        return list(self.node)

    def area_id(self, b: int) -> int:
        return int(self.graph.node_ids[self.node[b]])

    # ---- water --------------------------------------------------------------------------------------
    def refill(self, fieryness: np.ndarray) -> np.ndarray:
        """Kernel refill from start-of-step positions; returns water gained per brigade."""
        cfg = self.config
        gained = np.zeros(self.n, dtype=np.int64)
        hydrant_taken: set[int] = set()
        for b in range(self.n):  # increasing id: the first brigade seen on a hydrant is its lowest id
            a = self.node[b]
            rate = 0
            if a in self._refuge_set:
                if int(fieryness[a]) not in REFUGE_NO_REFILL_FIERYNESS:
                    rate = cfg.refill_rate
            elif a in self._hydrant_set and a not in hydrant_taken:
                hydrant_taken.add(a)
                rate = cfg.hydrant_refill_rate
            if rate:
                w = int(self.water[b])
                new = min(cfg.tank_maximum, w + rate)
                gained[b] = new - w
                self.water[b] = new
        return gained

    def extinguish(self, requests: Sequence[tuple[int, int, int]], n_buildings: int) -> tuple[np.ndarray, int]:
        """Validate (brigade, building index, amount) requests in order, as the fire simulator does.

        Returns water delivered per building (int64 [N]) and the number of accepted requests.
        """
        cfg = self.config
        delivered = np.zeros(n_buildings, dtype=np.int64)
        used: dict[int, int] = {}
        accepted = 0
        for b, target, amount in requests:
            amount = int(amount)
            if not 0 <= target < n_buildings:
                log.warning("extinguish target index %d is not a building; request dropped", target)
                continue
            spent = used.get(b, 0)
            if spent + amount > cfg.max_water_per_step:
                continue
            if amount > int(self.water[b]):
                continue
            if not rules.in_range(self.xy[b], self.building_xy[target], cfg):
                continue
            if amount < 0:
                continue
            used[b] = spent + amount
            self.water[b] -= amount
            delivered[target] += amount
            accepted += 1
        return delivered, accepted

    # ---- movement -----------------------------------------------------------------------------------
    def move(self, b: int, path: Sequence[int], destination: tuple[int, int] = (-1, -1)) -> bool:
        """Walk brigade b along `path` (area ids) as the traffic simulator does; False if the move is rejected."""
        g = self.graph
        here = self.node[b]
        nodes: list[int] = []
        for k, area in enumerate(path):
            node = g.node_of.get(int(area))
            if node is None:
                return self._reject(b, f"{area} is not an area")
            if k == 0 and node == here:
                continue  # the agent's own area may lead the path
            prev = nodes[-1] if nodes else here
            if node not in g.neighbours[prev]:
                return self._reject(b, f"{area} does not neighbour {int(g.node_ids[prev])}")
            nodes.append(node)
        end = None
        if destination[0] != -1 or destination[1] != -1:
            if not path:
                return self._reject(b, "a destination point with an empty path")
            end = (float(destination[0]), float(destination[1]))
        elif not path:
            return True  # nothing to walk
        # The own area alone and no point: to its centre.
        waypoints = g.iter_waypoints(here, nodes, end)
        x, y, node = walk_waypoints(float(self.xy[b, 0]), float(self.xy[b, 1]), here, waypoints, self.speed[b])
        self.xy[b, 0], self.xy[b, 1] = x, y
        self.node[b] = node
        return True

    def _reject(self, b: int, why: str) -> bool:
        self.rejected_moves += 1
        log.debug("brigade %d: move rejected (%s)", int(self.ids[b]), why)
        return False

    def execute(self, commands: Sequence[Command | None], fieryness: np.ndarray, time: int,
                building_index: dict[int, int]) -> tuple[np.ndarray, int, int]:
        """Apply one step's commands (one per brigade, None: nothing sent) in kernel order: refill, extinguish,
        then movement. `building_index`: building id -> index. Returns water delivered per building, the
        number of extinguish commands sent and the number accepted."""
        if len(commands) not in (0, self.n):
            raise ValueError(f"{len(commands)} commands for {self.n} brigades")
        self.refill(fieryness)
        if time < IGNORE_UNTIL or not commands:
            return np.zeros(self.n_buildings, dtype=np.int64), 0, 0  # the kernel drops anything sent now
        requests = [(b, building_index.get(int(c.target), -1), c.water) for b, c in enumerate(commands)
                    if isinstance(c, Extinguish)]
        delivered, accepted = self.extinguish(requests, self.n_buildings)
        for b, c in enumerate(commands):
            if isinstance(c, Move):
                self.move(b, c.path, c.destination)
        return delivered, len(requests), accepted
