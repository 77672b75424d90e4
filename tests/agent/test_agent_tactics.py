"""Tactics: path finding, refill and range rules on hand-made worlds and on the test map."""

from __future__ import annotations

import fb_worlds as worlds
import pytest

from agent.brigade import Brigade, Extinguish, Move, Rest, to_message
from agent.decision.strategies import make_strategy
from agent.world import WorldModel
from protocol.entities import ChangeSet, EntityChange, Property
from protocol.messages import AKExtinguish, AKMove, AKRest, KAConnectOK, decode_message, encode_message
from protocol.trace import read_trace
from protocol.urn import EntityURN as E
from protocol.urn import PropertyURN as P


class Target:
    """A strategy that always names one building (by id), or nothing."""

    name = "fixed"

    def __init__(self, building_id: int | None) -> None:
        self.building_id = building_id
        self.calls = 0

    def choose(self, view, me):
        self.calls += 1
        if self.building_id is None:
            return None
        return view.static.index_of[self.building_id]


def move_to(world: WorldModel, eid: int, area: int, water: int | None = None) -> None:
    x, y = world.centre_of(area)
    props = [Property.of(P.POSITION, area), Property.of(P.X, int(x)), Property.of(P.Y, int(y))]
    if water is not None:
        props.append(Property.of(P.WATER_QUANTITY, water))
    world.merge(ChangeSet(changes=(EntityChange(E.FIRE_BRIGADE, eid, tuple(props)),)))


def test_graph_paths_on_the_strip():
    g = worlds.strip_world().graph
    assert g.path(1, 6) == [1, 2, 3, 4, 5, 6]
    assert g.path(101, 106) == [101, 1, 2, 3, 4, 5, 6, 106]
    assert g.path(1, 300) is None  # walls only
    assert g.connected(3, 200) and not g.connected(1, 3)
    assert g.distance(1, 4) == pytest.approx(30000.0)
    # nearest area within 15 m of building 106's centre (55000, 15000): road 5 is 14.1 m away, first on the way
    assert g.path_into_range(1, (55000.0, 15000.0), 15000.0) == [1, 2, 3, 4, 5]
    place, dist, path = g.nearest(1, [200, 106])
    assert (place, path) == (200, [1, 2, 3, 200]) and dist == pytest.approx(30000.0)
    assert g.nearest(1, [300]) is None


def test_nothing_before_ignoreuntil_then_one_command_per_step():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, Target(None))
    assert b.decide(1) is None and b.decide(2) is None
    assert b.decide(3) == Move((1, 101), reason="search 101")  # no fire known: look at the nearest building
    assert b.stats.steps == 1


def test_extinguish_in_range_move_when_not():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, Target(101))
    assert b.decide(3) == Extinguish(101, 3000)  # 10 m from building 101's centre
    b.strategy = Target(106)
    a = b.decide(4)
    assert isinstance(a, Move) and a.path == (1, 2, 3, 4, 5) and a.destination == (-1, -1)
    move_to(w, worlds.BRIGADE, 5)
    assert b.decide(5) == Extinguish(106, 3000)
    b.strategy = Target(300)
    assert b.decide(6) == Rest("target unreachable")


def test_water_is_capped_by_tank_and_max_sum():
    w = worlds.strip_world(water=3500)
    b = Brigade(worlds.BRIGADE, w, Target(101))
    assert b.decide(3) == Extinguish(101, 3000)

    class Thrifty(Target):  # a strategy may refill later (its own threshold): then the tank caps the water
        def refill_threshold(self, config):
            return 0

    w2 = worlds.strip_world(water=2000)
    assert Brigade(worlds.BRIGADE, w2, Thrifty(101)).decide(3) == Extinguish(101, 2000)
    w3 = worlds.strip_world(water=5000, **{"fire.extinguish.max-sum": "4000"})
    assert Brigade(worlds.BRIGADE, w3, Target(101)).decide(3) == Extinguish(101, 4000)


def test_refill_goes_to_the_refuge_and_stays_until_full():
    w = worlds.strip_world(water=1000)
    strat = Target(101)
    b = Brigade(worlds.BRIGADE, w, strat)
    a = b.decide(3)
    assert isinstance(a, Move) and a.path == (1, 2, 3, 200) and b.refilling
    move_to(w, worlds.BRIGADE, 200, water=2500)
    assert b.decide(4) == Rest("refilling")
    move_to(w, worlds.BRIGADE, 200, water=14999)
    assert b.decide(5) == Rest("refilling")  # not full yet: stay, even though a shot is affordable
    assert strat.calls == 0  # no target asked for while refilling
    move_to(w, worlds.BRIGADE, 200, water=15000)
    a = b.decide(6)
    assert not b.refilling and strat.calls == 1
    assert isinstance(a, Move) and a.path[0] == 200  # back towards building 101


def test_hydrant_used_only_if_no_lower_id_team_mate_stands_on_it():
    w = worlds.strip_world(water=1000, hydrant=True)

    class _Ok:
        entities = (worlds.brigade(800, 6, (55000, 5000), 15000),)

    w.add_agent(_Ok)
    team = [worlds.BRIGADE, 800]
    b = Brigade(worlds.BRIGADE, w, Target(101), team)
    assert 6 not in b.refill_places() and 200 in b.refill_places()
    lone = Brigade(800, w, Target(101), team)
    assert 6 in lone.refill_places()


def test_a_refuge_on_fire_does_not_refill():
    w = worlds.strip_world(water=1000)
    w.merge(ChangeSet(changes=(EntityChange(E.REFUGE, 200, (Property.of(P.FIERYNESS, 3),)),)))
    b = Brigade(worlds.BRIGADE, w, Target(101))
    assert b.refill_places() == []
    assert b.decide(3) == Rest("no reachable refill place")


def test_strategy_choosing_a_non_building_is_refused():
    w = worlds.strip_world()

    class Bad:
        def choose(self, view, me):
            return 0

    # Corrupt the static ids so index 0 names a road: the tactics must not send that as a target.
    b = Brigade(worlds.BRIGADE, w, Bad())
    w.static.building_ids[0] = 3
    assert b.decide(3) == Rest("invalid target")


def test_dead_or_buried_brigade_rests():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, Target(101))
    w.merge(ChangeSet(changes=(EntityChange(E.FIRE_BRIGADE, worlds.BRIGADE, (Property.of(P.BURIEDNESS, 4),)),)))
    assert b.decide(3) == Rest("buried")
    w.merge(ChangeSet(changes=(EntityChange(E.FIRE_BRIGADE, worlds.BRIGADE, (Property.of(P.HP, 0),)),)))
    assert b.decide(4) == Rest("dead")


def test_commands_carry_time_id_and_every_component():
    for action, cls in ((Rest(), AKRest), (Move((1, 2)), AKMove), (Extinguish(101, 3000), AKExtinguish)):
        msg = decode_message(encode_message(to_message(action, 123, 7)))
        assert isinstance(msg, cls) and msg.agent_id == 123 and msg.time == 7
    mv = decode_message(encode_message(to_message(Move((1, 2)), 123, 7)))
    assert mv.path == (1, 2) and (mv.destination_x, mv.destination_y) == (-1, -1)


def test_on_the_test_map_refill_path_and_ranges(traces_dir):
    frames = read_trace(traces_dir / "testfire-firebrigade-1.jsonl.gz").frames
    ok = next(m for m in (decode_message(f.payload) for f in frames if f.dir == "to_agent")
              if isinstance(m, KAConnectOK))
    w = WorldModel.from_connect_ok(ok)
    me = ok.agent_id
    g = w.graph
    # Every building can be reached from the brigade's start, along connected areas.
    for bid in w.static.building_ids:
        path = g.path(256, int(bid))
        assert path is not None and path[0] == 256 and path[-1] == bid
        assert all(g.connected(a, b) for a, b in zip(path, path[1:], strict=False))
    move_to(w, me, 256, water=0)
    b = Brigade(me, w, make_strategy("extinguish_nearest_to_me"))
    a = b.decide(3)
    assert isinstance(a, Move) and a.path[-1] in w.refuge_ids
    # Range: building 905 (the recorded fire) is within 50 m of 256's brigade position, 254 is not.
    w.merge(ChangeSet(changes=(EntityChange(E.BUILDING, 905, (Property.of(P.FIERYNESS, 1),)),)))
    move_to(w, me, 256, water=15000)
    b = Brigade(me, w, make_strategy("extinguish_nearest_to_me"))
    assert b.decide(3) == Extinguish(905, 3000)


def test_a_stuck_brigade_fights_what_it_can_reach():
    w = worlds.strip_world()
    w.merge(ChangeSet(changes=(EntityChange(E.BUILDING, 101, (Property.of(P.FIERYNESS, 2),)),)))
    b = Brigade(worlds.BRIGADE, w, Target(106))
    moves = [b.decide(t) for t in (3, 4, 5)]
    assert all(isinstance(a, Move) for a in moves) and not b.stuck  # 2 moves seen without progress so far
    assert b.decide(6) == Extinguish(101, 3000)  # 3 moves went nowhere: fight the fire within reach
    assert b.stuck
    b2 = Brigade(worlds.BRIGADE, worlds.strip_world(), Target(106))
    for t in (3, 4, 5, 6):
        assert isinstance(b2.decide(t), Move)  # stuck, but nothing burns within reach: keep trying
