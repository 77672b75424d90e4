"""The live fire brigade: adapts the `WorldModel` to `agent.tactics` and encodes its command for the kernel.

Everything the brigade decides is in `agent.tactics` (one module for both worlds). Here only what belongs to
the live agent:

1. nothing before ``kernel.agents.ignoreuntil`` (the kernel discards such commands);
2. a dead or buried brigade rests (its actions are filtered out anyway);
3. the per-map tactical data (line of sight from the map's outlines, vantages, lookouts) is built once per
   world model and shared by the brigades of that model, as is the team's blackboard;
4. refill places as the kernel allows them now: refuges that can refill, and hydrants no lower-id brigade of
   ours stands on (the fire simulator fills only the lowest id on a hydrant);
5. the command becomes an AKMove / AKExtinguish / AKRest. Extinguish targets are checked to be
   Building-family entities: anything else can hang the kernel's fire simulator.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from agent import tactics
from agent import team as team_rules
from agent.fireview import FireView
from agent.sight import DEFAULT_RAY_COUNT, DEFAULT_VIEW_DISTANCE_MM, SightMap
from agent.tactics import (  # noqa: F401  (the command types and limits, re-exported for callers)
    STUCK_AFTER,
    TRAVEL_MM_PER_STEP,
    Command,
    Extinguish,
    Move,
    Refill,
    Rest,
)
from agent.world import WorldModel
from protocol.urn import PropertyURN

log = logging.getLogger(__name__)

Action = Command


def to_message(action: Action, agent_id: int, time: int) -> Any:
    """The protocol command for `action`, stamped with our id and the step's time, every component set."""
    from protocol import messages as m

    if isinstance(action, Extinguish):
        return m.AKExtinguish(agent_id=agent_id, time=time, target=action.target, water=action.water)
    if isinstance(action, Move):
        return m.AKMove(agent_id=agent_id, time=time, path=tuple(action.path),
                        destination_x=action.destination[0], destination_y=action.destination[1])
    return m.AKRest(agent_id=agent_id, time=time)  # Rest, and Refill (the kernel refills whatever we send)


def _config_int(world: WorldModel, key: str, default: int) -> int:
    try:
        return int(str(world.config.raw.get(key, default)).strip())
    except ValueError:
        log.warning("kernel config %r is not an integer; using %d", key, default)
        return default


def tactical_map(world: WorldModel) -> tactics.TacticalMap:
    """The world's `TacticalMap`, built on first use (line of sight from the outlines the kernel sent)."""
    cached = getattr(world, "_tactical_map", None)
    if cached is not None and cached.graph is world.graph:
        return cached
    g = world.graph
    ents = world.entities
    ids = [int(a) for a in g.ids]
    view_distance = _config_int(world, "perception.los.max-distance", DEFAULT_VIEW_DISTANCE_MM)
    ray_count = _config_int(world, "perception.los.ray-count", DEFAULT_RAY_COUNT)
    key = (hash(g.ids.tobytes()), hash(g.xy.tobytes()), hash(world.static.building_ids.tobytes()),
           view_distance, ray_count)
    sight = _SIGHTS.get(key)
    tm = tactics.TacticalMap.from_outlines(
        world.static, ids, g.xy, [ents[a].props.get(int(PropertyURN.EDGES)) or () for a in ids],
        world.refuge_ids, world.hydrant_ids, world.config.fire,
        view_distance=view_distance, ray_count=ray_count, graph=g, sight=sight,
    )
    if len(_SIGHTS) >= 4:
        _SIGHTS.clear()
    _SIGHTS[key] = tm.sight
    world._tactical_map = tm  # type: ignore[attr-defined]
    return tm


#: Line of sight by map fingerprint: brigades that each keep their own world model (a radio team) share
#: it instead of casting every area's rays once per brigade.
_SIGHTS: dict[tuple, SightMap] = {}


def team_board(world: WorldModel) -> tactics.TeamBoard:
    """The blackboard of the brigades that share this world model."""
    board = getattr(world, "_team_board", None)
    if board is None:
        board = tactics.TeamBoard()
        world._team_board = board  # type: ignore[attr-defined]
    return board


# ------------------------------------------------------------------------------------------- brigade


@dataclass
class BrigadeStats:
    steps: int = 0  # KASense answered with a command
    commands: Counter = field(default_factory=Counter)  # command kind -> count
    water_sent: int = 0
    targets: set[int] = field(default_factory=set)  # buildings we sent water to

    def to_json(self) -> dict:
        return {"steps": self.steps, "commands": dict(self.commands), "water_sent": self.water_sent,
                "targets": sorted(self.targets)}


class Brigade:
    """One fire brigade of ours. `team` is the (shared) ordered list of our brigades' ids; `heard_late`: its
    mates' news reaches it a step late, over the radio (`tactics.Situation.heard_late`)."""

    def __init__(self, agent_id: int, world: WorldModel, strategy: Any, team: Sequence[int] | None = None,
                 heard_late: bool = False):
        self.id = int(agent_id)
        self.heard_late = bool(heard_late)
        self.world = world
        self.strategy = strategy
        self.team: Sequence[int] = team if team is not None else [self.id]
        self.memory = tactics.Memory()
        self.team_starts: tuple[tuple[int, int], ...] | None = None  # where the team stood at our first decision
        self.stats = BrigadeStats()
        self.last_view: FireView | None = None
        self.map = tactical_map(world)  # built at connect time, not in the first step's think time
        self._heard: dict[int, tactics.Status] = {}  # mate -> the status we entered for it from its reports

    # Kept for callers that read the brigade's state.
    @property
    def refilling(self) -> bool:
        return self.memory.refilling

    @property
    def target(self) -> int | None:
        return self.memory.target

    @property
    def stuck(self) -> bool:
        return self.memory.stuck

    @property
    def patrol_goal(self) -> int | None:
        return self.memory.goal

    @property
    def search_target(self) -> int | None:
        """The area our patrol heads for (what a radio report tells mates we are about to see)."""
        return self.memory.goal

    @property
    def mode(self) -> str | None:
        """What we did this step, as the tactics posted it (fight, approach, verify, patrol, refill, rest)."""
        st = team_board(self.world).status.get(self.id)
        return None if st is None else st.mode

    def _board(self, time: int) -> tactics.TeamBoard:
        """The team's blackboard; mates that post nothing on it (each with its own world model, as in a radio
        team) are entered from what this world knows of them: position and water, and the patrol goal, fire
        target and mode they reported (`world.search_claims` / `fire_claims` / `mode_claims`)."""
        w = self.world
        board = team_board(w)
        searching = getattr(w, "search_claims", {})
        fighting = getattr(w, "fire_claims", {})
        doing = getattr(w, "mode_claims", {})
        for mate in self.team:
            if mate == self.id:
                continue
            st = board.status.get(mate)
            if st is not None and st.time >= time - 1 and st is not self._heard.get(mate):
                continue  # it decided on this board itself
            area = w.position_of(mate)
            if area is None:
                continue
            target = self.map.static.index_of.get(int(fighting.get(mate, -1)))
            goal = self.map.area_index(searching.get(mate))
            # A mate that did not say what it does (an older report) fights what it claims.
            mode = doing.get(mate) or ("heard" if target is None else "fight")
            self._heard[mate] = heard = tactics.Status(time - 1, area, w.xy_of(mate), w.water_of(mate), mode,
                                                       target, goal)
            board.post(mate, heard)
        return board

    # The whole decision for one step. Returns None before ignoreuntil (send nothing then).
    def decide(self, time: int) -> Action | None:
        w = self.world
        if time < w.config.ignore_until:
            return None
        action = team_rules.play(self.strategy, self.memory, time, w.xy_of(self.id), lambda: self._decide(time))
        self.stats.steps += 1
        self.stats.commands[type(action).__name__] += 1
        if isinstance(action, Extinguish):
            self.stats.water_sent += action.water
            self.stats.targets.add(action.target)
        log.info("brigade %d step %d: %s %s", self.id, time, type(action).__name__, action.reason)
        return action

    def _decide(self, time: int) -> Action:
        w = self.world
        me = w.entity(self.id)
        if me is None:
            return Rest("own entity unknown")
        hp = me.get(PropertyURN.HP)
        if hp is not None and hp <= 0:
            return Rest("dead")
        buried = me.get(PropertyURN.BURIEDNESS)
        if buried is not None and buried > 0:
            return Rest("buried")
        position = w.position_of(self.id)
        if position is not None and w.is_building(position):
            w.mark_seen(position, time)  # standing inside it: we know its state
        view = w.to_fireview(self.team)
        self.last_view = view
        team = list(self.team)
        me_idx = team.index(self.id) if self.id in team else 0
        if self.team_starts is None:  # mates have not moved before our first decision: the initial world's places
            self.team_starts = tuple(sorted((b, a) for b in team if (a := w.position_of(b)) is not None))
            log.debug("brigade %d: start areas of %d of %d brigades known", self.id, len(self.team_starts), len(team))
        situation = tactics.Situation(
            map=self.map, view=view, last_seen=w.last_seen, time=time,
            me=tactics.Me(self.id, position, w.xy_of(self.id), w.water_of(self.id)),
            memory=self.memory, board=self._board(time), chooser=team_rules.chooser(self.strategy, me_idx),
            refill_threshold=team_rules.refill_threshold(self.strategy, w.config.fire),
            refill_places=self.refill_places(), team_size=len(team), heard_late=self.heard_late,
            team_starts=self.team_starts,
        )
        action = tactics.decide(situation)
        if isinstance(action, Extinguish) and not w.is_building(action.target):
            log.warning("brigade %d: target %d is not a building; resting", self.id, action.target)
            return Rest("invalid target")
        return action

    def refill_places(self) -> list[int]:
        """Refuges that can refill now, and hydrants no lower-id brigade of ours stands on."""
        w = self.world

        def fieryness(r: int) -> int | None:
            e = w.entity(r)
            return None if e is None else e.get(PropertyURN.FIERYNESS)

        return team_rules.refill_places([(r, fieryness(r)) for r in w.refuge_ids], w.hydrant_ids,
                                  [w.position_of(b) for b in self.team if b < self.id])
