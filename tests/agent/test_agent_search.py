"""Search: with no fire known a brigade walks toward buildings not seen recently, spread apart from its mates."""

from __future__ import annotations

import fb_worlds as worlds
import numpy as np

from agent.brigade import SEARCH_REVISIT_AFTER, Brigade, Extinguish, Move, Rest
from agent.decision.strategies import make_strategy
from agent.world import NEVER_SEEN, WorldModel
from protocol.entities import ChangeSet, EntityChange, Property
from protocol.messages import KAConnectOK, KASense, decode_message
from protocol.trace import read_trace
from protocol.urn import EntityURN as E
from protocol.urn import PropertyURN as P

SIGHT_MM = 30000.0  # the kernel's line of sight on the test map, roughly


def sense(world: WorldModel, time: int, seen: dict[int, int] | None = None, me: tuple[int, int] | None = None) -> None:
    """Fold in a KASense at `time`: buildings `seen` (id -> fieryness) and optionally (brigade, area)."""
    changes = [EntityChange(E.BUILDING, b, (Property.of(P.FIERYNESS, f), Property.of(P.TEMPERATURE, 20)))
               for b, f in (seen or {}).items()]
    if me is not None:
        x, y = world.centre_of(me[1])
        changes.append(EntityChange(E.FIRE_BRIGADE, me[0], (
            Property.of(P.POSITION, me[1]), Property.of(P.X, int(x)), Property.of(P.Y, int(y)))))
    world.merge_sense(KASense(agent_id=worlds.BRIGADE, time=time, updates=ChangeSet(changes=tuple(changes))))


def assert_valid_move(world: WorldModel, action: Move, position: int) -> None:
    assert action.path[0] == position and len(action.path) >= 2
    assert all(world.graph.connected(a, b) for a, b in zip(action.path, action.path[1:], strict=False))


def test_last_seen_counts_only_perceived_buildings():
    w = worlds.strip_world()
    assert (w.last_seen == NEVER_SEEN).all()  # the connect-time world is no perception
    sense(w, 5, {101: 0})
    sense(w, 6, me=(worlds.BRIGADE, 2))  # a brigade-only change sees no building
    assert w.last_seen[w.static.index_of[101]] == 5
    assert w.last_seen[w.static.index_of[106]] == NEVER_SEEN


def test_searches_nearest_unseen_building_then_rests_when_all_seen_recently():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, make_strategy("extinguish_nearest_to_me"))
    sense(w, 3)
    assert b.decide(3) == Move((1, 101), reason="search 101")
    sense(w, 4, {101: 0})  # 101 seen: head for the other reachable building
    a = b.decide(4)
    assert a == Move((1, 2, 3, 4, 5, 6, 106), reason="search 106")
    sense(w, 5, {106: 0})
    # Everything reachable seen just now (300 has walls only, the refuge cannot burn): truly nothing to do.
    assert b.decide(5) == Rest("nothing reachable to search")
    assert b.decide(4 + SEARCH_REVISIT_AFTER) == Rest("nothing reachable to search")
    assert b.decide(5 + SEARCH_REVISIT_AFTER) == Move((1, 101), reason="search 101")  # 101 is stale again


def test_keeps_its_search_target_until_seen():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, make_strategy("extinguish_nearest_to_me"))
    sense(w, 3, {101: 0})
    assert b.decide(3).path[-1] == 106
    sense(w, 4, me=(worlds.BRIGADE, 4))
    assert b.decide(4) == Move((4, 5, 6, 106), reason="search 106")
    assert b.search_target == 106 and w.search_claims == {worlds.BRIGADE: 106}
    # Early in the run too (nothing seen yet): pushed nearer another building, it keeps its target.
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, make_strategy("extinguish_nearest_to_me"))
    sense(w, 3, me=(worlds.BRIGADE, 3))
    assert b.decide(3) == Move((3, 2, 1, 101), reason="search 101")
    sense(w, 4, me=(worlds.BRIGADE, 5))
    assert b.decide(4) == Move((5, 4, 3, 2, 1, 101), reason="search 101")


def test_stops_searching_and_fights_once_a_fire_is_seen():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, make_strategy("extinguish_nearest_to_me"))
    sense(w, 3, {101: 0})
    assert b.decide(3).reason == "search 106"
    sense(w, 4, {106: 1}, me=(worlds.BRIGADE, 5))  # on the way it sees 106 burning
    assert b.decide(4) == Extinguish(106, 3000)
    assert b.search_target is None and w.search_claims == {}


def test_team_mates_pick_different_targets():
    ents = worlds.strip_entities() + [worlds.brigade(worlds.OTHER_BRIGADE, 1, (5000, 5000), 15000)]
    w = WorldModel.from_entities(ents, worlds.config())
    team = [worlds.BRIGADE, worlds.OTHER_BRIGADE]
    strategy = make_strategy("extinguish_nearest_to_me")
    first, second = (Brigade(i, w, strategy, team) for i in team)
    sense(w, 3)
    a1, a2 = first.decide(3), second.decide(3)
    assert a1.path[-1] == 101 and a2.path[-1] == 106
    # Either order of decision: the second to decide avoids the first one's target.
    w2 = WorldModel.from_entities(ents, worlds.config())
    first, second = (Brigade(i, w2, strategy, team) for i in team)
    sense(w2, 3)
    assert second.decide(3).path[-1] == 101 and first.decide(3).path[-1] == 106


def test_refill_comes_before_search():
    w = worlds.strip_world(water=0)
    b = Brigade(worlds.BRIGADE, w, make_strategy("extinguish_nearest_to_me"))
    sense(w, 3)
    assert b.decide(3) == Move((1, 2, 3, 200), reason="refill at 200")
    assert w.search_claims == {}


# ---- the test map: a team sweeps the whole map with valid moves, then rests; a seen fire ends the sweep


def load_test_map(traces_dir) -> tuple[WorldModel, KAConnectOK]:
    frames = read_trace(traces_dir / "test-firebrigade-1.jsonl.gz").frames
    ok = next(m for m in (decode_message(f.payload) for f in frames if f.dir == "to_agent")
              if isinstance(m, KAConnectOK))
    return WorldModel.from_connect_ok(ok), ok


def perceive_around(w: WorldModel, time: int, moves: dict[int, int]) -> None:
    """Each brigade walks to its path's end and sees the buildings within SIGHT_MM of it."""
    seen: dict[int, int] = {}
    for bid, area in moves.items():
        sense(w, time, me=(bid, area))
        d = w.static.building_xy - np.asarray(w.centre_of(area))
        near = np.flatnonzero(np.hypot(d[:, 0], d[:, 1]) <= SIGHT_MM)
        seen.update({int(w.static.building_ids[i]): 0 for i in near})
    sense(w, time, seen)


def test_a_team_sweeps_the_test_map_then_rests(traces_dir):
    w, ok = load_test_map(traces_dir)
    start = w.position_of(ok.agent_id)
    mates = [ok.agent_id + 1000, ok.agent_id + 2000]
    for m in mates:  # two more brigades at the same start
        x, y = w.centre_of(start)
        w.merge(ChangeSet(changes=(EntityChange(E.FIRE_BRIGADE, m, (
            Property.of(P.POSITION, start), Property.of(P.X, int(x)), Property.of(P.Y, int(y)),
            Property.of(P.WATER_QUANTITY, 15000), Property.of(P.HP, 10000))),)))
    team = [ok.agent_id, *mates]
    strategy = make_strategy("extinguish_nearest_to_me")
    brigades = [Brigade(i, w, strategy, team) for i in team]
    reachable = {int(b) for b in w.static.building_ids[w.static.inflammable]
                 if w.graph.path(start, int(b)) is not None}
    sense(w, 3)
    rested_at = None
    for t in range(3, 3 + SEARCH_REVISIT_AFTER):
        moves = {}
        for b in brigades:
            a = b.decide(t)
            if isinstance(a, Move):
                assert_valid_move(w, a, w.position_of(b.id))
                moves[b.id] = a.path[-1]
            else:
                assert isinstance(a, Rest) and a.reason.startswith("nothing")
        targets = [b.search_target for b in brigades if b.search_target is not None]
        assert len(targets) == len(set(targets))  # never two mates on one target
        if t == 3:
            assert len(targets) == 3
        if not moves:
            rested_at = t
            break
        perceive_around(w, t, moves)
    assert rested_at is not None, "the sweep did not finish within the revisit period"
    assert all(w.last_seen[w.static.index_of[b]] >= 3 for b in reachable)
    # A fire seen ends the rest: every brigade fights it (extinguishes in range, approaches otherwise).
    fire = int(w.static.building_ids[w.static.inflammable][0])
    sense(w, rested_at + 1, {fire: 1})
    for b in brigades:
        a = b.decide(rested_at + 1)
        assert a == Extinguish(fire, 3000) or (isinstance(a, Move) and a.reason == f"approach {fire}")
    assert all(b.search_target is None for b in brigades)
