"""Fire-brigade tactics: turn the decision module's target building into one command per step.

The strategy (or learned policy) only says *which* building to fight; this module decides *how*, following
the kernel's rules (PROTOCOL.md §5, SIMULATION.md §2) through `agent.decision.rules`:

1. nothing before ``kernel.agents.ignoreuntil`` (the kernel discards such commands);
2. a dead or buried brigade rests (its actions are filtered out anyway);
3. refill when the tank cannot pay a useful extinguish: go to the refuge or hydrant that fills us soonest
   (path length plus filling time) and stay there until the tank is full;
4. otherwise ask the strategy for a target; extinguish with ``min(water, max-sum)`` when the target centre is
   within ``max-distance`` of us, else move along the shortest path to the nearest area within range;
5. with no target (no fire known) search: walk toward the nearest reachable building nobody of the team has
   seen for `SEARCH_REVISIT_AFTER` steps (or ever), skipping buildings near a mate's search target so the
   team spreads out (see `Brigade._search`);
6. rest when there is nothing to do (every reachable building seen recently, and no fire known).

A brigade whose moves have not changed its position for `STUCK_AFTER` steps (blockades: without police a
brigade that starts inside one never moves) fights the nearest burning building within reach instead of an
unreachable target or refill place, as long as it has water; it keeps trying its move otherwise.

Every limit comes from the kernel's config (`WorldModel.config.fire`). Extinguish targets are checked to be
Building-family entities: anything else can hang the kernel's fire simulator.
"""

from __future__ import annotations

import logging
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from agent.decision import rules
from agent.fireview import REFUGE_NO_REFILL_FIERYNESS, FireConfig, FireView, on_fire
from agent.world import NEVER_SEEN, WorldModel
from protocol.urn import EntityURN, PropertyURN

log = logging.getLogger(__name__)

#: Rough travel speed of a rescue agent, mm per step (≈0.7 m/s over 60 s, PROTOCOL §5.3). Only used to
#: weigh a nearer slow hydrant against a farther fast refuge; never a kernel limit.
TRAVEL_MM_PER_STEP = 40000.0
#: Consecutive moves without any change of position after which a brigade counts as stuck.
STUCK_AFTER = 3
#: Steps after which a seen building is worth another look: perception is line of sight only, and a fire
#: ignites and grows unseen (a building goes from unburnt to burning within a few dozen steps).
SEARCH_REVISIT_AFTER = 30
#: Search targets closer than this to a team mate's are skipped (while others remain), so mates do not sweep
#: the same street; about the kernel's line-of-sight range on the test map.
SEARCH_SPREAD_MM = 30000.0


# ------------------------------------------------------------------------------------------- actions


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


Action = Rest | Move | Extinguish


def to_message(action: Action, agent_id: int, time: int) -> Any:
    """The protocol command for `action`, stamped with our id and the step's time, every component set."""
    from protocol import messages as m

    if isinstance(action, Extinguish):
        return m.AKExtinguish(agent_id=agent_id, time=time, target=action.target, water=action.water)
    if isinstance(action, Move):
        return m.AKMove(agent_id=agent_id, time=time, path=tuple(action.path),
                        destination_x=action.destination[0], destination_y=action.destination[1])
    return m.AKRest(agent_id=agent_id, time=time)


def _refill_threshold(strategy: Any, config: FireConfig) -> int:
    fn = getattr(strategy, "refill_threshold", None)
    return int(fn(config)) if callable(fn) else rules.refill_threshold(config)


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
    """One fire brigade's tactics. `team` is the (shared) ordered list of our brigades' ids."""

    def __init__(self, agent_id: int, world: WorldModel, strategy: Any, team: Sequence[int] | None = None):
        self.id = int(agent_id)
        self.world = world
        self.strategy = strategy
        self.team: Sequence[int] = team if team is not None else [self.id]
        self.refilling = False
        self.refill_place: int | None = None
        self.target: int | None = None
        self.search_target: int | None = None  # building we walk toward while no fire is known
        self._search_since = 0  # step at which search_target was picked
        self.stats = BrigadeStats()
        self.last_view: FireView | None = None
        self.stuck_moves = 0  # consecutive Move commands after which our position did not change
        self._last_action: Action | None = None
        self._last_xy: tuple[float, float] | None = None

    # The whole decision for one step. Returns None before ignoreuntil (send nothing then).
    def decide(self, time: int) -> Action | None:
        w = self.world
        if time < w.config.ignore_until:
            return None
        self._track_motion()
        # The do-nothing baseline (strategy `rest`): a command every step, and nothing else.
        action = Rest("rest strategy") if getattr(self.strategy, "rests", False) else self._decide(time)
        self._last_action = action
        self._last_xy = w.xy_of(self.id)
        self.stats.steps += 1
        self.stats.commands[type(action).__name__] += 1
        if isinstance(action, Extinguish):
            self.stats.water_sent += action.water
            self.stats.targets.add(action.target)
        return action

    @property
    def stuck(self) -> bool:
        return self.stuck_moves >= STUCK_AFTER

    def _track_motion(self) -> None:
        if not isinstance(self._last_action, Move):
            return
        if self.world.xy_of(self.id) == self._last_xy:
            self.stuck_moves += 1
        else:
            self.stuck_moves = 0

    def _fire_within_reach(self, water: int, cfg: FireConfig) -> Extinguish | None:
        """Extinguish the nearest burning building within max-distance (ties: lowest id), if we have water."""
        my_xy = self.world.xy_of(self.id)
        amount = rules.extinguish_water(water, cfg)
        if my_xy is None or amount <= 0:
            return None
        static = self.world.static
        burning = np.flatnonzero(on_fire(self.world.fieryness))
        if burning.size == 0:
            return None
        d = static.building_xy[burning] - np.asarray(my_xy)
        d2 = np.einsum("ij,ij->i", d, d)
        # The nearest burning building is in range exactly when any is; the range rule lives in `rules`.
        _, bid, i = min(zip(d2.tolist(), static.building_ids[burning].tolist(), burning.tolist(), strict=True))
        if not rules.in_range(my_xy, static.building_xy[i], cfg):
            return None
        return Extinguish(int(bid), amount)

    def _decide(self, time: int) -> Action:
        w = self.world
        cfg = w.config.fire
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
        water = w.water_of(self.id)

        if self.refilling and rules.refill_complete(water, cfg):
            self.refilling = False
            self.refill_place = None
        if not self.refilling and rules.needs_refill(water, cfg, _refill_threshold(self.strategy, cfg)):
            self.refilling = True
        if self.refilling:
            self._drop_search()
            observe = getattr(self.strategy, "observe", None)
            if callable(observe):  # a learner still counts the reward of steps it did not decide
                observe(w.to_fireview(self.team), list(self.team).index(self.id))
            action = self._refill(position, water, cfg)
            if isinstance(action, Move) and self.stuck:
                return self._fire_within_reach(water, cfg) or action
            return action

        view = w.to_fireview(self.team)
        self.last_view = view
        me_idx = list(self.team).index(self.id)
        choice = self.strategy.choose(view, me_idx)
        if choice is None:
            self.target = None
            return self._search(time, position)
        self._drop_search()
        bid = int(view.static.building_ids[int(choice)])
        if not w.is_building(bid):
            log.warning("brigade %d: strategy chose %d, not a building; resting", self.id, bid)
            return Rest("invalid target")
        self.target = bid
        bxy = view.static.building_xy[int(choice)]
        my_xy = w.xy_of(self.id)
        if my_xy is not None and rules.in_range(my_xy, bxy, cfg):
            amount = rules.extinguish_water(water, cfg)
            if amount > 0:
                return Extinguish(bid, amount)
            return Rest("tank empty")
        if position is None:
            return Rest("own position unknown")
        path = w.graph.path_into_range(position, (float(bxy[0]), float(bxy[1])), float(cfg.max_distance))
        if path is None or self.stuck:
            fallback = self._fire_within_reach(water, cfg)
            if fallback is not None:
                return fallback
        if path is None:
            return Rest("target unreachable")
        return Move(tuple(path), reason=f"approach {bid}")

    # ----- searching

    def _drop_search(self) -> None:
        self.search_target = None
        self.world.search_claims.pop(self.id, None)

    def _search_wanted(self, time: int, position: int) -> np.ndarray:
        """Building indices worth a look: inflammable, not seen for SEARCH_REVISIT_AFTER steps, not where we
        stand, not near a team mate's search target (unless that leaves none)."""
        w = self.world
        static = w.static
        stale = static.inflammable & (w.last_seen < time - SEARCH_REVISIT_AFTER)
        stale |= static.inflammable & (w.last_seen == NEVER_SEEN)
        here = static.index_of.get(position)
        if here is not None:
            stale[here] = False
        wanted = np.flatnonzero(stale)
        claimed = [static.index_of[b] for mate, b in w.search_claims.items()
                   if mate != self.id and mate in self.team and b in static.index_of]
        if wanted.size and claimed:
            d = static.building_xy[wanted][:, None, :] - static.building_xy[claimed][None, :, :]
            far = (np.einsum("ijk,ijk->ij", d, d) >= SEARCH_SPREAD_MM ** 2).all(axis=1)
            if far.any():
                wanted = wanted[far]
            else:  # everything left is near a mate's target: at least avoid the very same building
                taken = np.isin(wanted, claimed)
                if not taken.all():
                    wanted = wanted[~taken]
        return wanted

    def _search(self, time: int, position: int | None) -> Action:
        """Walk toward a building not seen recently; rest when there is none we can reach.

        The target is kept until it has been seen again (or becomes unreachable) so a brigade sweeps instead
        of dithering; a new one is the nearest by path among `_search_wanted` (ties broken deterministically).
        """
        w = self.world
        if position is None or position not in w.graph.index:
            self._drop_search()
            return Rest("own position unknown")
        if w.is_building(position):
            w.mark_seen(position, time)  # standing inside it: we know its state
        static = w.static
        current = self.search_target
        if current is not None:
            i = static.index_of.get(current)
            if i is None or w.last_seen[i] >= self._search_since:  # seen since we picked it: done
                current = None
            else:
                path = w.graph.path(position, current)
                if path is not None and len(path) > 1:
                    return Move(tuple(path), reason=f"search {current}")
                current = None
        self._drop_search()
        wanted = self._search_wanted(time, position)
        if wanted.size == 0:
            return Rest("nothing to search")
        found = w.graph.nearest(position, static.building_ids[wanted].tolist(), cache=False)
        if found is None or len(found[2]) < 2:
            return Rest("nothing reachable to search")
        target, _, path = found
        self.search_target = int(target)
        self._search_since = time
        w.search_claims[self.id] = int(target)
        return Move(tuple(path), reason=f"search {target}")

    # ----- refilling

    def refill_places(self) -> list[int]:
        """Refuges that can refill now, and hydrants no lower-id brigade of ours stands on."""
        w = self.world
        out = []
        for r in w.refuge_ids:
            e = w.entity(r)
            f = None if e is None else e.get(PropertyURN.FIERYNESS)
            if f not in REFUGE_NO_REFILL_FIERYNESS:
                out.append(r)
        taken = {w.position_of(b) for b in self.team if b < self.id}
        out.extend(h for h in w.hydrant_ids if h not in taken)
        return out

    def _fill_rate(self, place: int, cfg: FireConfig) -> int:
        e = self.world.entity(place)
        return cfg.hydrant_refill_rate if e is not None and e.urn == EntityURN.HYDRANT else cfg.refill_rate

    def _refill(self, position: int | None, water: int, cfg: FireConfig) -> Action:
        places = self.refill_places()
        if position is not None and position in places:
            self.refill_place = position
            return Rest("refilling")
        if position is None:
            return Rest("own position unknown")
        g = self.world.graph
        if position not in g.index:
            return Rest("own position off the road graph")
        need = max(0, cfg.tank_maximum - water)
        # The nearest place of each kind by path, then the one that fills us soonest (travel + filling).
        hydrant = set(self.world.hydrant_ids)
        best: tuple[float, int, list[int]] | None = None
        for group in ([p for p in places if p not in hydrant], [p for p in places if p in hydrant]):
            found = g.nearest(position, group) if group else None
            if found is None:
                continue
            place, dist, path = found
            cost = dist / TRAVEL_MM_PER_STEP + need / max(1, self._fill_rate(place, cfg))
            if best is None or (cost, place) < (best[0], best[1]):
                best = (cost, place, path)
        if best is None:
            return Rest("no reachable refill place")
        self.refill_place, path = best[1], best[2]
        return Move(tuple(path), reason=f"refill at {self.refill_place}")
