"""sim_lite's fire-brigade team: `agent.tactics`, driven the way the live agent drives it.

sim_lite makes no decision of its own. This adapter turns what the team knows after a step (the team's
`FireView` with `last_seen`, every brigade's area, position and water) and a strategy into one
`agent.tactics` command per brigade, with one `tactics.Memory` per brigade and one `tactics.TeamBoard` for
the team: one belief and one board, as the live agent's `connect --team shared` plays. `RadioTeam` plays
`connect --team radio`: one belief and one board per brigade, filled from its own sight and from what its
mates said a step earlier. The rules both worlds need (chooser, refill threshold, refill places, rests) are
`agent.team`'s.

The `TacticalMap` (vantages, lookouts, line of sight) is built per episode from parts made once per city and
kept while the city lives: the path module (`RoadGraph.area_graph`, node k = area index k, and the routes the
tactics found), and the line of sight from every area centre, which is `sim_lite.perception`'s — the kernel's rays on this city's outlines,
disk-cached for the large maps. A new map per episode keeps episodes independent (the tactics learn wrong
vantages and unreachable lookouts as they play), so one seed gives one episode, bit for bit.

Time: the view after step t has ``time == t`` and the commands chosen on it run in step t + 1. The tactics get
``time = t``, so a building seen in that step's perception has age 0, as it has live (the kernel stamps the
KASense of t + 1 with the state at the end of t). Nothing is decided for a step before
`kernel.agents.ignoreuntil`, as live.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from agent import tactics
from agent import team as team_rules
from agent.fireview import FireConfig, FireView
from agent.sight import SightMap
from sim_lite.brigades import IGNORE_UNTIL
from sim_lite.city import City
from sim_lite.perception import PerceptionConfig, TeamBelief, line_of_sight
from sim_lite.roads import RoadGraph

_ROUTES: weakref.WeakKeyDictionary[City, dict] = weakref.WeakKeyDictionary()
_SIGHT_MAPS: weakref.WeakKeyDictionary[City, dict[PerceptionConfig, SightMap]] = weakref.WeakKeyDictionary()


def sight_map(city: City, graph: RoadGraph, config: PerceptionConfig) -> SightMap:
    """Which buildings each area centre sees (node order), from sim_lite's line of sight; once per city."""
    per_city = _SIGHT_MAPS.setdefault(city, {})
    hit = per_city.get(config)
    if hit is None:
        los = line_of_sight(city, config)
        rows = []
        for k, (x, y) in enumerate(graph._xy_list):
            seen = los.buildings_seen(x, y)
            if k < graph.n_buildings:  # standing inside a building one perceives it
                seen = np.union1d(seen, [k])
            rows.append(np.asarray(seen, dtype=np.int64))
        hit = per_city[config] = SightMap.from_rows(rows, city.n_buildings, float(config.max_distance))
    return hit


def tactical_map(city: City, graph: RoadGraph, perception: PerceptionConfig, fire: FireConfig
                 ) -> tactics.TacticalMap:
    """A fresh `TacticalMap` for one episode on `city` (its costly parts are shared, see the module docstring)."""
    static = city.map_static()
    tmap = tactics.TacticalMap.from_outlines(
        static, graph.node_ids.tolist(), graph.node_xy, [() for _ in range(graph.n_nodes)],
        static.refuge_ids.tolist(), static.hydrant_ids.tolist(), fire,
        view_distance=float(perception.max_distance), ray_count=int(perception.ray_count),
        graph=graph.area_graph, sight=sight_map(city, graph, perception),
    )
    tmap.routes = _ROUTES.setdefault(city, {})  # routes depend on the city alone: shared by its episodes
    return tmap


class SharedTeam:
    """The team's tactics for one episode: `commands(view, areas)` once per step."""

    def __init__(self, tmap: tactics.TacticalMap, strategy: Any, brigade_ids: Sequence[int],
                 config: FireConfig) -> None:
        self.map = tmap
        self.strategy = strategy
        self.ids = [int(b) for b in brigade_ids]
        self.memories = [tactics.Memory() for _ in self.ids]
        self.board = tactics.TeamBoard()
        self.choosers = [team_rules.chooser(strategy, k) for k in range(len(self.ids))]
        self.threshold = team_rules.refill_threshold(strategy, config)
        self.last: list[tactics.Command | None] = [None] * len(self.ids)
        self.starts: tuple[tuple[int, int], ...] = ()  # where the brigades stood at their first decision
        static = tmap.static
        self._refuge_ids = static.refuge_ids.tolist()
        self._refuge_idx = np.array([static.index_of[int(r)] for r in self._refuge_ids], dtype=np.int64)
        self._hydrants = static.hydrant_ids.tolist()

    def commands(self, view: FireView, areas: Sequence[int]) -> list[tactics.Command | None]:
        """One command per brigade (None: nothing sent, before `ignoreuntil`) for the step after `view`;
        `areas[k]`: the area id brigade k stands in."""
        step = view.time + 1
        n = len(self.ids)
        if step < IGNORE_UNTIL:
            self.last = [None] * n
            return list(self.last)
        last_seen = view.last_seen if view.last_seen is not None else np.full(view.static.n_buildings, view.time)
        refuges = self._refuges(view)
        self.last = [self._play(k, view, last_seen, self.board, refuges, areas) for k in range(n)]
        return list(self.last)

    def _refuges(self, view: FireView) -> list[tuple[int, int]]:
        """(refuge id, fieryness) as `view` believes them, for `team_rules.refill_places`."""
        return list(zip(self._refuge_ids, view.fieryness[self._refuge_idx].tolist(), strict=True))

    def _play(self, k: int, view: FireView, last_seen: np.ndarray, board: tactics.TeamBoard,
              refuges: list[tuple[int, int]], areas: Sequence[int], heard_late: bool = False) -> tactics.Command:
        """Brigade k's command on `view` and `board` (its team's, or its own in a radio team)."""
        bid, mem = self.ids[k], self.memories[k]
        xy = (float(view.brigade_xy[k, 0]), float(view.brigade_xy[k, 1]))
        if not self.starts:
            self.starts = tuple(sorted(zip(self.ids, (int(a) for a in areas), strict=True)))

        def decide() -> tactics.Command:
            return tactics.decide(tactics.Situation(
                map=self.map, view=view, last_seen=last_seen, time=view.time,
                me=tactics.Me(bid, int(areas[k]), xy, int(view.brigade_water[k])),
                memory=mem, board=board, chooser=self.choosers[k], refill_threshold=self.threshold,
                refill_places=team_rules.refill_places(refuges, self._hydrants, areas[:k]), team_size=len(self.ids),
                heard_late=heard_late, team_starts=self.starts,
            ))

        return team_rules.play(self.strategy, mem, view.time + 1, xy, decide)


@dataclass(frozen=True)
class RadioNoise:
    """The team channel's noise (comms.channels.N.noise.*): input failure and output dropout probabilities."""

    failure: float = 0.0
    dropout: float = 0.0

    @property
    def loses(self) -> bool:
        return self.failure > 0 or self.dropout > 0

    @classmethod
    def from_config(cls, config: Mapping[str, str], channel: int) -> RadioNoise:
        """The noise of radio `channel` from a comms config (keys as in the maps' comms*.cfg)."""
        def p(kind: str, name: str) -> float:
            base = f"comms.channels.{channel}.noise.{kind}.{name}"
            if str(config.get(f"{base}.use", "no")).strip().lower() not in ("yes", "true"):
                return 0.0
            raw = config.get(f"{base}.p", "0")
            try:
                value = float(raw)
            except ValueError:
                raise ValueError(f"{base}.p={raw!r} is not a number") from None
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{base}.p={raw!r} is not a probability (0-1)")
            return value

        return cls(failure=p("input", "failure"), dropout=p("output", "dropout"))


@dataclass(frozen=True)
class CivilianSightings:
    """The civilians each brigade perceived in one step (`seen[k]`: indices), beside every civilian's true
    state, which a sighting reports at the map's precision."""

    seen: Sequence[np.ndarray]
    ids: np.ndarray
    xy: np.ndarray
    building: np.ndarray
    hp: np.ndarray
    damage: np.ndarray
    config: PerceptionConfig


class RadioTeam(SharedTeam):
    """A radio team, as `connect --team radio` plays: each brigade decides on what it has seen itself and
    what its mates said one step earlier (`agent.radio`), with one belief and one board per brigade.

    Each step every brigade reports what it perceived that step and its status (position, water, mode,
    target, patrol goal). The kernel hands an AKSpeak of step t to the mates in their KASense of t + 1, so a
    mate's sighting arrives one step old and replaces only older knowledge (`WorldModel.merge_report`),
    and the mates' statuses on a brigade's board are those of the step before. Nothing is said before
    `kernel.agents.ignoreuntil`. Every report fits the channel (the test map's 1024 bytes a step leave 256 per
    brigade, about 60 sightings); the channel's noise (`noise`, from the map's comms config) loses a report
    for every mate with the input `failure` probability and empties it for one mate with the output `dropout`
    probability (live on the test map 85.7 % of the reports were heard; 0.9 × 0.95 = 85.5 %).

    The report carries buildings, not civilians (`agent.radio`), so a brigade knows only the civilians it has
    seen itself, as a live radio brigade's own world does.

    `sightings()`: the building indices each brigade perceived in the step just run (`FireEnv.sightings`);
    `rng`: the noise's generator (needed when `noise` loses anything); `civilians()`: what each brigade saw
    of the civilians in that step (`FireEnv`), or None to leave every brigade the view's civilians.
    """

    def __init__(self, tmap: tactics.TacticalMap, strategy: Any, brigade_ids: Sequence[int], config: FireConfig,
                 sightings: Callable[[], Sequence[np.ndarray]], noise: RadioNoise | None = None,
                 rng: np.random.Generator | None = None,
                 civilians: Callable[[], CivilianSightings | None] | None = None) -> None:
        super().__init__(tmap, strategy, brigade_ids, config)
        n, nb = len(self.ids), tmap.static.n_buildings
        self.noise = noise or RadioNoise()
        if self.noise.loses and rng is None:
            raise ValueError("a noisy radio needs a random generator (rng)")
        self._rng = rng
        self._sightings = sightings
        self.fieryness = np.zeros((n, nb), dtype=np.int64)
        self.temperature = np.zeros((n, nb), dtype=np.float64)
        self.last_seen = np.full((n, nb), -1, dtype=np.int64)
        self.boards = [tactics.TeamBoard() for _ in self.ids]
        self._said: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] | None = None  # last step's reports
        self._civilians = civilians
        self._known_civilians: list[TeamBelief] | None = None  # per brigade, from the first step

    def _hear(self) -> None:
        """Fold the reports said last step into every mate's belief, where they are newer."""
        if self._said is None:
            return
        n = len(self.ids)
        heard = self._heard_by(n)
        for j, (time, idx, fier, temp) in enumerate(self._said):
            for k in range(n):
                if k == j or not heard[j, k]:
                    continue
                newer = self.last_seen[k, idx] < time
                b = idx[newer]
                self.fieryness[k, b] = fier[newer]
                self.temperature[k, b] = temp[newer]
                self.last_seen[k, b] = time
        for k, board in enumerate(self.boards):
            for j, bid in enumerate(self.ids):
                st = self.boards[j].status.get(bid) if j != k and heard[j, k] else None
                if st is not None:
                    board.post(bid, st)

    @staticmethod
    def _own_civilians(known: TeamBelief) -> dict[str, np.ndarray]:
        """A brigade's own civilians, as the FireView fields that hold them."""
        idx = known.civ_known.nonzero()[0]
        return {"civilian_ids": known.civilian_ids[idx], "civilian_xy": known.civ_xy[idx],
                "civilian_building": known.civ_building[idx], "civilian_hp": known.civ_hp[idx],
                "civilian_damage": known.civ_damage[idx]}

    def _heard_by(self, n: int) -> np.ndarray:
        """heard[j, k]: brigade k heard what j said last step (the channel's noise drew it so)."""
        heard = np.ones((n, n), dtype=bool)
        noise, rng = self.noise, self._rng
        if not noise.loses or rng is None:
            return heard
        heard &= (rng.random(n) >= noise.failure)[:, None]  # lost on the way in: for every mate
        heard &= rng.random((n, n)) >= noise.dropout  # emptied on the way out: for one mate
        return heard

    def commands(self, view: FireView, areas: Sequence[int]) -> list[tactics.Command | None]:
        step, t = view.time + 1, view.time
        n = len(self.ids)
        self._hear()
        seen = self._sightings()
        for k in range(n):
            idx = seen[k]
            self.fieryness[k, idx] = view.fieryness[idx]
            self.temperature[k, idx] = view.temperature[idx]
            self.last_seen[k, idx] = t
        civ = self._civilians() if self._civilians is not None else None
        if civ is not None:
            if self._known_civilians is None:
                self._known_civilians = [TeamBelief(0, civ.ids, civ.config) for _ in range(n)]
            nothing = np.zeros(0, dtype=np.int64)
            for k, known in enumerate(self._known_civilians):
                known.observe(t, nothing, nothing, nothing, civ.seen[k], civ.xy, civ.building, civ.hp, civ.damage)
        if step < IGNORE_UNTIL:
            self._said = None
            self.last = [None] * n
            return list(self.last)
        self._said = [(t, seen[k], view.fieryness[seen[k]].copy(), view.temperature[seen[k]].copy())
                      for k in range(n)]
        out: list[tactics.Command | None] = []
        for k in range(n):
            civilians = {} if self._known_civilians is None else self._own_civilians(self._known_civilians[k])
            own = replace(view, fieryness=self.fieryness[k].copy(), temperature=self.temperature[k].copy(),
                          last_seen=self.last_seen[k].copy(), **civilians)
            out.append(self._play(k, own, own.last_seen, self.boards[k], self._refuges(own), areas, heard_late=True))
        self.last = out
        return list(out)
