"""Fire brigades in sim_lite: water (refill, extinguish validation) as the kernel enforces it, movement on
the road graph, and the brigade tactics that turn a target building into a command.

Kernel rules reproduced (SIMULATION.md §2, PROTOCOL.md §5.1–5.3):

- **Refill** before extinguishing, every step, whatever the command, from the position at the start of the
  step: `refill_rate` in a refuge (unless its fieryness is 3, 6 or 7), `hydrant_refill_rate` on a hydrant for
  the lowest-id brigade standing on it only; capped at `tank_maximum`.
- **Extinguish** requests are validated in command order and rejected whole when: water used this step +
  amount > max-sum; amount > tank; Euclidean distance brigade → building centroid > max distance; amount < 0.
- Commands sent before `kernel.agents.ignoreuntil` (3) are dropped; one command per brigade per step.
- A brigade that extinguishes does not move.
- **Movement**: the traffic simulator walks rescue agents at about 0.7 m/s (Gaussian, sd 0.1 m/s) for 60 s of
  simulated time per step (PROTOCOL.md §5.3), so `MOVE_MM_PER_STEP` = 0.7 m/s × 60 s = 42 m per step on a free
  path (no blockades in sim_lite). Agents walk area centre to area centre along the path and may stop between
  two areas when the step's distance is used up; their area is then the nearer end.

Tactics (the part `agent/brigade` does in the live world), given a target building or None:
refill first (go to the nearest refuge or hydrant by road distance and stay until the tank is full), else
extinguish with `extinguish_water` when in range, else walk towards the nearest road area within range of the
target, else rest. The thresholds are `agent.decision.rules`, never restated here.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from agent.decision import rules
from agent.fireview import REFUGE_NO_REFILL_FIERYNESS, FireConfig
from sim_lite.roads import PathTable, RoadGraph, area_of_walker, walk

log = logging.getLogger(__name__)

AGENT_SPEED_MM_PER_S = 700.0  # traffic3 mean rescue-agent velocity, 0.7 m/s (PROTOCOL.md §5.3)
AGENT_SPEED_SD_MM_PER_S = 100.0
SECONDS_PER_STEP = 60.0  # traffic3 simulates 60 s per kernel step
MOVE_MM_PER_STEP = AGENT_SPEED_MM_PER_S * SECONDS_PER_STEP  # 42000 mm
IGNORE_UNTIL = 3  # kernel.agents.ignoreuntil: commands at t < 3 are dropped

# Command kinds.
REST, MOVE, EXTINGUISH = 0, 1, 2
# Goals of a move "into range" sit this far inside the extinguish distance, so float rounding of the
# range test can never leave a brigade at a goal that is a hair out of range.
RANGE_MARGIN_MM = 1.0


@dataclass(frozen=True)
class Command:
    """One brigade command for a step: REST, MOVE (along the goal table `goal`), EXTINGUISH(building, water)."""

    kind: int
    building: int = -1
    water: int = 0
    goal: PathTable | None = None


class Brigades:
    """State of the team's fire brigades: position on the graph, tank, refill mode."""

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
        self.ids = np.asarray(ids, dtype=np.int64)
        n = len(self.ids)
        self.node = [int(s) for s in start_nodes]
        self.next = [-1] * n
        self.offset = [0.0] * n
        self.edge_len = [0.0] * n
        self.speed = list(speeds_mm) if speeds_mm is not None else [MOVE_MM_PER_STEP] * n
        self.water = np.full(n, config.tank_maximum, dtype=np.int64)
        self.refilling = [False] * n
        self.xy = graph.node_xy[np.asarray(self.node, dtype=np.int64)].copy().reshape(n, 2)
        refuge_nodes = np.flatnonzero(np.asarray(building_urn_refuge, dtype=bool))  # building i = node i
        self.refuge_nodes = refuge_nodes.astype(np.int64)
        self.hydrant_nodes = np.asarray(hydrant_nodes, dtype=np.int64)
        self._refuge_set = set(self.refuge_nodes.tolist())
        self._hydrant_set = set(self.hydrant_nodes.tolist())
        goals = np.concatenate([self.refuge_nodes, self.hydrant_nodes])
        self.refill_table: PathTable | None = graph.table("refill", goals.tolist()) if goals.size else None

    @property
    def n(self) -> int:
        return len(self.ids)

    # ---- where a brigade is -------------------------------------------------------------------------
    def area_node(self, b: int) -> int:
        """The area brigade b is in: its node, or the nearer end of the edge it is walking."""
        return area_of_walker(self.node[b], self.next[b], self.offset[b], self.edge_len[b])

    def area_nodes(self) -> list[int]:
        return [self.area_node(b) for b in range(self.n)]

    # ---- water --------------------------------------------------------------------------------------
    def refill(self, fieryness: np.ndarray) -> np.ndarray:
        """Kernel refill from start-of-step positions; returns water gained per brigade."""
        cfg = self.config
        gained = np.zeros(self.n, dtype=np.int64)
        hydrant_taken: set[int] = set()
        for b in range(self.n):  # increasing id: the first brigade seen on a hydrant is its lowest id
            a = self.area_node(b)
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
    def range_table(self, building: int) -> PathTable:
        """Goal table for 'be within extinguish range of `building`': road areas within range (any area if
        no road is), cached on the graph."""
        key = ("range", int(building), self.config.max_distance)
        t = self.graph._tables.get(key)
        if t is None:
            radius = float(self.config.max_distance) - RANGE_MARGIN_MM
            goals = self.graph.nodes_within(self.building_xy[building], radius, roads_only=True)
            if goals.size == 0:
                goals = self.graph.nodes_within(self.building_xy[building], radius)
            if goals.size == 0:  # a building always contains its own centre; keep this for odd inputs
                goals = np.array([building], dtype=np.int64)
            t = self.graph.table(key, goals.tolist())
        return t

    def move(self, b: int, table: PathTable) -> None:
        """Walk brigade b up to its step distance towards the nearest goal of `table`."""
        u, v, s, length, x, y = walk(
            self.graph, table, self.node[b], self.next[b], self.offset[b], self.edge_len[b], self.speed[b]
        )
        self.node[b], self.next[b], self.offset[b], self.edge_len[b] = u, v, s, length
        self.xy[b, 0], self.xy[b, 1] = x, y

    # ---- tactics ------------------------------------------------------------------------------------
    def update_refill_mode(self, b: int, refill_threshold: int | None = None) -> bool:
        """Enter refill mode when the tank runs low, leave it once full (`agent.decision.rules`); returns
        whether brigade b is refilling. Without a refuge or hydrant a brigade never enters it."""
        w = int(self.water[b])
        if self.refilling[b]:
            if rules.refill_complete(w, self.config):
                self.refilling[b] = False
        elif self.refill_table is not None and rules.needs_refill(w, self.config, refill_threshold):
            self.refilling[b] = True
        return self.refilling[b]

    def plan(
        self, targets: Sequence[int | None], time: int, refill_threshold: int | None = None
    ) -> list[Command]:
        """One command per brigade from its target building (index or None); see the module docstring."""
        if len(targets) != self.n:
            raise ValueError(f"{len(targets)} targets for {self.n} brigades")
        cfg = self.config
        out: list[Command] = []
        for b in range(self.n):
            if time < IGNORE_UNTIL:
                out.append(Command(REST))  # the kernel would drop anything sent now
                continue
            w = int(self.water[b])
            if self.update_refill_mode(b, refill_threshold):
                at = self.next[b] < 0 and self.refill_table.dist_list[self.node[b]] == 0.0
                out.append(Command(REST) if at else Command(MOVE, goal=self.refill_table))
                continue
            target = targets[b]
            if target is None:
                out.append(Command(REST))
                continue
            target = int(target)
            if rules.in_range(self.xy[b], self.building_xy[target], cfg):
                amount = rules.extinguish_water(w, cfg)
                # A zero-water request would be accepted yet deliver nothing: send nothing instead.
                out.append(Command(EXTINGUISH, target, amount) if amount > 0 else Command(REST))
            else:
                out.append(Command(MOVE, goal=self.range_table(target)))
        return out

    def execute(self, commands: Sequence[Command], fieryness: np.ndarray, n_buildings: int) -> tuple[np.ndarray, int]:
        """Apply one step's commands in kernel order: refill, extinguish, then movement.

        Returns water delivered per building and the number of accepted extinguish requests."""
        self.refill(fieryness)
        requests = [(b, c.building, c.water) for b, c in enumerate(commands) if c.kind == EXTINGUISH]
        delivered, accepted = self.extinguish(requests, n_buildings)
        for b, c in enumerate(commands):
            if c.kind == MOVE and c.goal is not None:
                self.move(b, c.goal)
        return delivered, accepted
