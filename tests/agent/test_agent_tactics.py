"""Tactics on hand-made worlds and on the test map: range and sight, expiring beliefs, water, division of work."""

from __future__ import annotations

import math
from dataclasses import replace

import fb_worlds as worlds
import numpy as np
import pytest
from fb_worlds import sense

from agent import tactics
from agent.brigade import Brigade, Extinguish, Move, Refill, Rest, to_message
from agent.decision.strategies import make_strategy
from agent.tactics import FRESH_STEPS
from agent.world import WorldModel
from protocol.entities import ChangeSet, EntityChange, Property
from protocol.messages import AKExtinguish, AKMove, AKRest, KAConnectOK, decode_message, encode_message
from protocol.trace import read_trace
from protocol.urn import EntityURN as E
from protocol.urn import PropertyURN as P


class Target:
    """A strategy that always names one building (by id) while it burns, or nothing."""

    name = "fixed"

    def __init__(self, building_id: int | None) -> None:
        self.building_id = building_id
        self.calls = 0

    def choose(self, view, me):
        self.calls += 1
        if self.building_id is None:
            return None
        return view.static.index_of[self.building_id]


def team_world(n: int = 2, **kw) -> tuple[WorldModel, list[int]]:
    ents = worlds.strip_entities(**kw)
    ids = [worlds.BRIGADE + k for k in range(n)]
    ents += [worlds.brigade(i, 1, (5000, 5000), 15000) for i in ids[1:]]
    return WorldModel.from_entities(ents, worlds.config()), ids


def test_graph_paths_on_the_strip():
    g = worlds.strip_world().graph
    assert g.path(1, 6) == [1, 2, 3, 4, 5, 6]
    assert g.path(101, 106) == [101, 1, 2, 3, 4, 5, 6, 106]
    assert g.path(1, 300) is None  # walls only
    assert g.connected(3, 200) and not g.connected(1, 3)
    assert g.distance(1, 4) == pytest.approx(30000.0)
    assert g.path_into_range(1, (55000.0, 15000.0), 15000.0) == [1, 2, 3, 4, 5]
    place, dist, path = g.nearest(1, [200, 106])
    assert (place, path) == (200, [1, 2, 3, 200]) and dist == pytest.approx(30000.0)
    assert g.nearest(1, [300]) is None


def test_nothing_before_ignoreuntil_then_one_command_per_step():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, Target(None))
    assert b.decide(1) is None and b.decide(2) is None
    a = b.decide(3)  # no fire known, nothing seen yet: patrol toward a lookout
    assert isinstance(a, Move) and a.reason.startswith("patrol") and a.path[0] == 1
    assert b.stats.steps == 1


def test_extinguish_a_fresh_target_in_range_approach_a_vantage_otherwise():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, Target(101))
    sense(w, 3, {101: 2}, me=(worlds.BRIGADE, 1))
    assert b.decide(3) == Extinguish(101, 3000)  # 10 m from building 101's centre, seen just now
    sense(w, 4, {101: 2}, me=(worlds.BRIGADE, 4))  # 30.4 m away: out of the 15 m reach
    a = b.decide(4)
    # The nearest area within reach from which line of sight shows 101: road 2 (14.1 m from its centre).
    assert a == Move((4, 3, 2), reason="approach 101")
    b.strategy = Target(300)
    sense(w, 5, {300: 2}, me=(worlds.BRIGADE, 1))
    assert b.decide(5) == Rest("target unreachable")


def test_a_stale_target_is_looked_at_before_more_water_goes_on_it():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, Target(101))
    sense(w, 3, {101: (2, 900)}, me=(worlds.BRIGADE, 2))  # too hot for the shots of the next steps to cool
    assert b.decide(3) == Extinguish(101, 3000)
    for t in range(4, 4 + FRESH_STEPS):  # not seen again for a while: a couple more shots are fine
        sense(w, t, me=(worlds.BRIGADE, 2))
        assert isinstance(b.decide(t), Extinguish)
    t = 4 + FRESH_STEPS
    sense(w, t, me=(worlds.BRIGADE, 2))
    # Road 2 should have shown 101 and did not (a ray grazing a corner): no water on the belief, and the
    # brigade walks to the other vantage to look.
    a = b.decide(t)
    assert a == Move((2, 1), reason="verify 101")
    sense(w, t + 1, {101: 6}, me=(worlds.BRIGADE, 1))  # it went out meanwhile: the strategy has nothing
    b.strategy = make_strategy("extinguish_nearest_to_me")
    assert not isinstance(b.decide(t + 1), Extinguish)


def test_no_blind_shot_at_a_fire_the_last_shots_may_have_put_out():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, Target(101))
    sense(w, 3, {101: (2, 100)}, me=(worlds.BRIGADE, 2))  # a small fire: one shot cools it
    assert b.decide(3) == Extinguish(101, 3000)
    sense(w, 4, me=(worlds.BRIGADE, 2))  # road 2 did not show it this time: our shot may have put it out
    assert b.decide(4) == Move((2, 1), reason="verify 101")


def test_a_mates_shot_makes_news_of_last_step_too_old_to_water():
    """A radio team hears of a fire a step late: if a mate says it fought it, look before watering."""
    w, ids = team_world(2)
    b = Brigade(ids[0], w, Target(101), team=ids)
    sense(w, 3, {101: (2, 100)}, me=(ids[0], 5))  # seen from afar: 101 is out of reach
    sense(w, 4, me=(ids[1], 6))  # the mate shoots from beyond us (so the fire is not left to it)
    sense(w, 4, me=(ids[0], 2))  # now in reach, on road 2, which this time does not show it
    w.fire_claims[ids[1]] = 101
    w.mode_claims[ids[1]] = "fight"
    a = b.decide(4)
    assert isinstance(a, Move) and a.reason == "verify 101"
    # The same news without a mate's shot since: water goes on it.
    w.mode_claims[ids[1]] = "patrol"
    del w.fire_claims[ids[1]]
    assert b.decide(4) == Extinguish(101, 3000)


def test_never_fight_from_inside_a_refuge():
    w = worlds.strip_world(**{"fire.extinguish.max-distance": "30000"})
    b = Brigade(worlds.BRIGADE, w, Target(101))
    sense(w, 3, {101: 2}, me=(worlds.BRIGADE, 200))  # 20 m from 101: in reach, but inside the refuge
    a = b.decide(3)
    assert isinstance(a, Move) and a.path[0] == 200 and a.reason == "approach 101"
    sense(w, 4, {101: 2}, me=(worlds.BRIGADE, a.path[-1]))
    assert b.decide(4) == Extinguish(101, 3000)


def test_water_is_capped_by_tank_and_max_sum():
    w = worlds.strip_world(water=3500)
    b = Brigade(worlds.BRIGADE, w, Target(101))
    sense(w, 3, {101: 2})
    assert b.decide(3) == Extinguish(101, 3000)

    class Thrifty(Target):  # a strategy may refill later (its own threshold): then the tank caps the water
        def refill_threshold(self, config):
            return 0

    w2 = worlds.strip_world(water=2000)
    sense(w2, 3, {101: 2})
    assert Brigade(worlds.BRIGADE, w2, Thrifty(101)).decide(3) == Extinguish(101, 2000)
    w3 = worlds.strip_world(water=5000, **{"fire.extinguish.max-sum": "4000"})
    sense(w3, 3, {101: 2})
    assert Brigade(worlds.BRIGADE, w3, Target(101)).decide(3) == Extinguish(101, 4000)


def test_refill_goes_to_the_refuge_and_stays_until_full():
    w = worlds.strip_world(water=1000)
    strat = Target(101)
    b = Brigade(worlds.BRIGADE, w, strat)
    a = b.decide(3)
    assert isinstance(a, Move) and a.path == (1, 2, 3, 200) and b.refilling
    sense(w, 4, me=(worlds.BRIGADE, 200), water=2500)
    assert b.decide(4) == Refill(200)
    sense(w, 5, me=(worlds.BRIGADE, 200), water=14999)
    assert b.decide(5) == Refill(200)  # not full yet, and no fire calls: stay
    assert strat.calls == 0  # no target asked for while refilling
    sense(w, 6, {101: 2}, me=(worlds.BRIGADE, 200), water=15000)
    a = b.decide(6)
    assert not b.refilling and strat.calls == 1
    assert isinstance(a, Move) and a.path[0] == 200  # back out, towards building 101


def test_a_refilling_brigade_with_some_water_is_called_out_to_a_fresh_fire():
    w = worlds.strip_world(water=1000)
    b = Brigade(worlds.BRIGADE, w, Target(101))
    b.decide(3)
    sense(w, 4, {101: 2}, me=(worlds.BRIGADE, 200), water=2500)
    assert b.decide(4) == Refill(200)  # less than a few shots: keep filling, fire or not
    sense(w, 5, {101: 2}, me=(worlds.BRIGADE, 200), water=9000)
    a = b.decide(5)
    assert isinstance(a, Move) and a.reason == "approach 101" and not b.refilling


def test_a_hydrant_on_the_way_does_not_capture_the_brigade():
    w = worlds.strip_world(water=1000, hydrant=2)
    b = Brigade(worlds.BRIGADE, w, Target(None))
    assert b.decide(3) == Move((1, 2, 3, 200), reason="refill at 200")  # refuge: full far sooner
    sense(w, 4, me=(worlds.BRIGADE, 2), water=1400)  # on the hydrant, mid-way
    assert b.decide(4) == Move((2, 3, 200), reason="refill at 200")
    # With the tank nearly full, the hydrant it stands on is the sooner place: it stays there.
    sense(w, 5, me=(worlds.BRIGADE, 2), water=14600)
    assert b.decide(5) == Refill(2)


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


def test_a_free_brigade_tops_up_unless_a_mate_is_refilling_already():
    w, ids = team_world(2, water=6000)
    x, y = w.centre_of(1)
    w.merge(ChangeSet(changes=(EntityChange(E.FIRE_BRIGADE, ids[1], (Property.of(P.WATER_QUANTITY, 6000),)),)))
    first, second = (Brigade(i, w, Target(None), ids) for i in ids)
    a1, a2 = first.decide(3), second.decide(3)
    assert a1 == Move((1, 2, 3, 200), reason="refill at 200") and first.refilling
    assert isinstance(a2, Move) and a2.reason.startswith("patrol") and not second.refilling


def test_strategy_choosing_a_non_building_is_never_sent_water():
    w = worlds.strip_world()

    class Bad:
        def choose(self, view, me):
            return 0

    # Corrupt the static ids so index 0 names a road: the command must not name it as a target.
    b = Brigade(worlds.BRIGADE, w, Bad())
    sense(w, 3, {101: 2})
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
    for action, cls in ((Rest(), AKRest), (Move((1, 2)), AKMove), (Extinguish(101, 3000), AKExtinguish),
                        (Refill(200), AKRest)):
        msg = decode_message(encode_message(to_message(action, 123, 7)))
        assert isinstance(msg, cls) and msg.agent_id == 123 and msg.time == 7
    mv = decode_message(encode_message(to_message(Move((1, 2)), 123, 7)))
    assert mv.path == (1, 2) and (mv.destination_x, mv.destination_y) == (-1, -1)


def test_one_brigade_to_a_small_fire_several_to_a_big_one():
    w, ids = team_world(2)
    strategy = make_strategy("extinguish_nearest_to_me")
    near, far = (Brigade(i, w, strategy, ids) for i in ids)
    sense(w, 3, me=(ids[1], 4))
    sense(w, 3, {101: (1, 60)}, me=(ids[0], 1))  # small, just ignited: one shot cools it
    assert near.decide(3) == Extinguish(101, 3000)
    assert not isinstance(far.decide(3), Extinguish) and far.target is None  # handed elsewhere: patrols
    # A big, hot building needs more than one brigade: both go.
    w, ids = team_world(2, area_101=2000)
    near, far = (Brigade(i, w, strategy, ids) for i in ids)
    sense(w, 3, me=(ids[1], 4))
    sense(w, 3, {101: (2, 400)}, me=(ids[0], 1))
    assert near.decide(3) == Extinguish(101, 3000)
    assert far.decide(3) == Move((4, 3, 2), reason="approach 101")
    tm = near.map
    i = w.static.index_of[101]
    assert tm.brigades_needed(i, 400.0, 4) == 4 and tm.brigades_needed(i, 400.0, 2) == 2


def test_a_stale_fire_sends_one_brigade_to_look():
    w, ids = team_world(2)
    strategy = make_strategy("extinguish_nearest_to_me")
    first, second = (Brigade(i, w, strategy, ids) for i in ids)
    sense(w, 3, {101: (2, 400)}, me=(ids[0], 4))
    sense(w, 3 + FRESH_STEPS + 2, me=(ids[1], 5))
    t = 3 + FRESH_STEPS + 2
    a1, a2 = first.decide(t), second.decide(t)
    assert a1.reason == "verify 101" and not a2.reason.startswith("verify")


def test_the_test_map_refill_path_and_ranges(traces_dir):
    frames = read_trace(traces_dir / "testfire-firebrigade-1.jsonl.gz").frames
    ok = next(m for m in (decode_message(f.payload) for f in frames if f.dir == "to_agent")
              if isinstance(m, KAConnectOK))
    w = WorldModel.from_connect_ok(ok)
    me = ok.agent_id
    g = w.graph
    for bid in w.static.building_ids:  # every building can be reached from the start along connected areas
        path = g.path(256, int(bid))
        assert path is not None and path[0] == 256 and path[-1] == bid
        assert all(g.connected(a, b) for a, b in zip(path, path[1:], strict=False))
    sense(w, 3, me=(me, 256), water=0)
    b = Brigade(me, w, make_strategy("extinguish_nearest_to_me"))
    a = b.decide(3)
    assert isinstance(a, Move) and a.path[-1] in w.refuge_ids
    # Building 905 (the recorded fire) is within 50 m of road 256, and seen from it: fight from there.
    sense(w, 4, {905: 1}, me=(me, 256), water=15000)
    b = Brigade(me, w, make_strategy("extinguish_nearest_to_me"))
    assert b.decide(4) == Extinguish(905, 3000)
    i = w.static.index_of[905]
    assert g.index[256] in set(b.map.sight.seen_from(i).tolist())
    vantage = b.map.vantage(i)
    assert vantage.size and not b.map.is_building_area[vantage].any()


def test_a_stuck_brigade_fights_what_it_can_reach():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, Target(106))
    moves = []
    for t in (3, 4, 5):
        sense(w, t, {101: 2, 106: 2}, me=(worlds.BRIGADE, 1))
        moves.append(b.decide(t))
    assert all(isinstance(a, Move) for a in moves) and not b.stuck  # 2 moves seen without progress so far
    sense(w, 6, {101: 2, 106: 2}, me=(worlds.BRIGADE, 1))
    assert b.decide(6) == Extinguish(101, 3000)  # 3 moves went nowhere: fight the fire within reach
    assert b.stuck


def test_needed_brigades_grow_with_heat_capacity_and_temperature():
    w = worlds.strip_world(area_101=1000)
    tm = Brigade(worlds.BRIGADE, w, Target(None)).map
    i = w.static.index_of[101]
    low, high = tm.brigades_needed(i, 60.0, 12), tm.brigades_needed(i, 600.0, 12)
    assert 1 <= low < high <= 12
    assert tactics.TacticalMap.brigades_needed(tm, i, 600.0, 3) == 3  # never more than the team


def test_a_refilling_brigade_is_called_out_to_look_at_a_stale_fire():
    """Inside a refuge nothing is seen: a fire known from earlier calls one brigade with a few shots out."""
    w = worlds.strip_world(water=1000)
    b = Brigade(worlds.BRIGADE, w, make_strategy("extinguish_nearest_to_me"))
    sense(w, 3, {106: 2}, me=(worlds.BRIGADE, 1))
    b.decide(3)
    assert b.refilling
    sense(w, 20, me=(worlds.BRIGADE, 200), water=9000)
    a = b.decide(20)
    assert isinstance(a, Move) and a.reason == "verify 106" and not b.refilling


def test_routes_are_shortest_paths_on_the_test_map(traces_dir):
    import numpy as np

    frames = read_trace(traces_dir / "test-firebrigade-1.jsonl.gz").frames
    ok = next(m for m in (decode_message(f.payload) for f in frames if f.dir == "to_agent")
              if isinstance(m, KAConnectOK))
    w = WorldModel.from_connect_ok(ok)
    tm = Brigade(ok.agent_id, w, Target(None)).map
    g = w.graph
    rng = np.random.default_rng(5)
    for a, b in rng.integers(0, len(g), size=(40, 2)):
        path = tm.route(int(a), int(b))
        length = sum(float(np.hypot(*(g.xy[g.index[q]] - g.xy[g.index[p]]))) for p, q in zip(path, path[1:], strict=False))
        assert path[0] == g.ids[a] and path[-1] == g.ids[b]
        assert all(g.connected(p, q) for p, q in zip(path, path[1:], strict=False))
        assert length == pytest.approx(g.distance(int(g.ids[a]), int(g.ids[b])))


def test_mates_known_only_from_their_reports_share_the_work():
    """A brigade with its own world model (radio team) counts a mate it heard of: the mate reported standing
    at road 2 and fighting building 101, so the small fire is covered and this brigade patrols instead."""
    w, ids = team_world(2)
    me, mate = ids
    sense(w, 5, {101: (1, 60)}, me=(me, 4))
    heard = (Property.of(P.POSITION, 2), Property.of(P.X, 15000), Property.of(P.Y, 5000))
    w.merge(ChangeSet(changes=(EntityChange(E.FIRE_BRIGADE, mate, heard),)))
    w.fire_claims = {mate: 101}  # what the radio reported
    b = Brigade(me, w, make_strategy("extinguish_nearest_to_me"), ids)
    a = b.decide(5)
    assert isinstance(a, Move) and a.reason.startswith("patrol")
    w.fire_claims = {}  # the mate went quiet about its target: the fire is ours
    assert b.decide(6).reason == "approach 101"


def test_a_fight_for_the_whole_team_leaves_one_brigade_looking_out():
    ents = worlds.strip_entities(area_101=2000)
    ids = [worlds.BRIGADE + k for k in range(4)]
    ents += [worlds.brigade(i, 1, (5000, 5000), 15000) for i in ids[1:]]
    w = WorldModel.from_entities(ents, worlds.config())
    strategy = make_strategy("extinguish_nearest_to_me")
    team = [Brigade(i, w, strategy, ids) for i in ids]
    sense(w, 3, {106: 0})  # 106 seen once, then not for a long while
    t = 30
    for b in ids:
        sense(w, t, me=(b, 1))
    sense(w, t, {101: (2, 400)})
    actions = [b.decide(t) for b in team]
    fighting = [a for a in actions if isinstance(a, Extinguish)]
    assert len(fighting) == 3
    assert sum(isinstance(a, Move) and a.reason.startswith("patrol") for a in actions) == 1


def _test_map_situation(traces_dir, mates: list[tactics.Status], me_area: int,
                        floors: dict[int, int] | None = None) -> tactics.Situation:
    """Building 959 burning hot on the test map, every other building unseen for 20 steps, and `mates`; the
    recorded run's buildings, or these `floors`."""
    msgs = [decode_message(f.payload) for f in read_trace(traces_dir / "test-firebrigade-1.jsonl.gz").frames
            if f.dir == "to_agent"]
    ok = next(m for m in msgs if isinstance(m, KAConnectOK))
    entities = list(ok.entities)
    if floors:
        entities = [e._replace(properties=tuple(p._replace(value=floors[e.id]) if p.urn == P.FLOORS else p
                                                for p in e.properties)) if e.id in floors else e
                    for e in entities]
    w = WorldModel.from_entities(entities, ok.config)
    t = 30
    sense(w, 10, {int(b): 0 for b in w.static.building_ids})
    sense(w, t, {959: (1, 300)})
    tm = Brigade(worlds.BRIGADE, w, Target(959)).map
    board = tactics.TeamBoard()
    for k, st in enumerate(mates):
        board.post(worlds.BRIGADE + 1 + k, st)
    b959 = w.static.index_of[959]
    xy = tuple(float(c) for c in w.centre_of(me_area))
    return tactics.Situation(map=tm, view=w.to_fireview([worlds.BRIGADE]), last_seen=w.last_seen, time=t,
                             me=tactics.Me(worlds.BRIGADE, me_area, xy, 15000), memory=tactics.Memory(),
                             board=board, chooser=tactics.Chooser(lambda v: b959), refill_threshold=3000,
                             refill_places=[255, 960], team_size=1 + len(mates))


def test_the_free_brigade_with_least_water_not_shooting_keeps_the_lookout(traces_dir):
    """Live (radio team, seed 2): all four brigades fought and refilled for big building 959 while 247 and 939
    ignited nearby and were never seen. With buildings unseen and nobody patrolling, one brigade free to fight
    and not shooting (the one with least water, which every mate can tell from the board) joins no claimed
    fight."""
    g = _test_map_situation(traces_dir, [], 968).map.graph
    b959 = _test_map_situation(traces_dir, [], 968).view.static.index_of[959]

    def mate(area: int, water: int, mode: str, target: int | None = None) -> tactics.Status:
        return tactics.Status(29, area, tuple(float(c) for c in g.xy[g.index[area]]), water, mode, target)

    def decide(mates: list[tactics.Status], mine: str | None = None, water: int = 15000) -> tactics.Command:
        s = _test_map_situation(traces_dir, mates, 968)
        s = replace(s, me=replace(s.me, water=water))
        if mine is not None:  # what we did last step
            s.board.post(s.me.id, tactics.Status(29, 968, s.me.xy, 15000, mine, b959))
        return tactics.decide(s)

    def patrols(a: tactics.Command) -> bool:
        return isinstance(a, Move) and a.reason.startswith("patrol")

    near = [mate(275, 12000, "fight", b959), mate(266, 12000, "fight", b959)]
    assert patrols(decide([*near, mate(255, 3000, "refill")]))  # the refilling mate cannot look
    assert patrols(decide([*near, mate(924, 12000, "fight", b959)]))  # every mate shoots: we look
    # Someone looks already, or a mate not shooting has less water (or as much and a higher id), or we
    # shoot: we fight.
    assert not patrols(decide([*near, mate(924, 12000, "patrol")]))
    assert not patrols(decide([*near, mate(924, 12000, "approach", b959)]))  # it has less water than we
    assert not patrols(decide([*near, mate(924, 15000, "approach", b959)]))  # as much: the higher id looks
    assert patrols(decide([*near, mate(924, 12000, "approach", b959)], water=9000))  # we have less
    assert not patrols(decide([*near, mate(924, 12000, "fight", b959)], mine="fight"))
    # Every other building seen just now: no lookout is needed.
    s = _test_map_situation(traces_dir, [*near, mate(924, 12000, "fight", b959)], 968)
    s.last_seen[:] = s.time
    assert not patrols(tactics.decide(s))


def test_the_lookout_fights_a_fire_nobody_claims(traces_dir):
    """The lookout leaves claimed fights to its mates, not a fire that nobody fights."""
    s = _test_map_situation(traces_dir, [], 968)
    g, static = s.map.graph, s.view.static
    b959, b939 = static.index_of[959], static.index_of[939]
    for k in range(3):
        st = tactics.Status(29, 275, tuple(float(c) for c in g.xy[g.index[275]]), 12000, "fight", b959)
        s.board.post(worlds.BRIGADE + 1 + k, st)
    fier, temp = s.view.fieryness.copy(), s.view.temperature.copy()
    fier[b939], temp[b939] = 1, 150
    s.last_seen[b939] = s.time
    view = replace(s.view, fieryness=fier, temperature=temp)
    hottest = tactics.Chooser(lambda v: int(np.argmax(np.where(v.fieryness == 1, v.temperature, -1))))
    a = tactics.decide(replace(s, view=view, chooser=hottest, team_size=4))
    assert isinstance(a, Move | Extinguish) and a.reason.endswith("939"), a


def _no_fire(s: tactics.Situation) -> tactics.Situation:
    """`s` with nothing burning, and a strategy that then chooses nothing."""
    view = replace(s.view, fieryness=np.zeros_like(s.view.fieryness), temperature=np.zeros_like(s.view.temperature))
    return replace(s, view=view, chooser=tactics.Chooser(lambda v: None))


def test_a_radio_brigade_that_knows_no_fire_waits_its_first_step_for_its_mates_reports(traces_dir):
    """Live (radio team, test map seeds 1 and 3) two brigades that saw no fire patrolled away on their first
    step, their mates' reports of the big initial fire 254 came a step later, and it burnt out."""
    s = _no_fire(_test_map_situation(traces_dir, [], 968))

    def first(heard_late: bool, memory: tactics.Memory) -> tactics.Command:
        return tactics.decide(replace(s, heard_late=heard_late, memory=memory, team_size=4))

    a = first(True, tactics.Memory())
    assert isinstance(a, Rest) and "waiting" in a.reason
    assert isinstance(first(False, tactics.Memory()), Move)  # a shared team knows what its mates know
    assert isinstance(first(True, tactics.Memory(last_command=a)), Move)  # once only


def test_a_patrol_goal_is_kept_against_a_mate_with_a_higher_id_heading_there_and_left_to_a_lower_one(traces_dir):
    """Radio mates learn each other's goals a step late: two brigades that picked the same lookout both
    dropped it, and picked the same next one, step after step (sim_lite radio team, test map)."""
    s = _no_fire(_test_map_situation(traces_dir, [], 968))
    tm = s.map
    first = tactics.decide(replace(s, memory=tactics.Memory()))
    assert isinstance(first, Move) and first.reason.startswith("patrol")
    goal = int(first.reason.split()[-1])

    def again(mate: int) -> str:
        board = tactics.TeamBoard()
        board.post(mate, tactics.Status(s.time - 1, 968, s.me.xy, 15000, "patrol", None, tm.area_index(goal)))
        memory = tactics.Memory(goal=goal, route=tuple(first.path), last_command=first)
        a = tactics.decide(replace(s, board=board, memory=memory, team_size=2))
        assert isinstance(a, Move), a
        return a.reason

    assert again(worlds.BRIGADE + 1) == f"patrol {goal}"
    assert again(worlds.BRIGADE - 1) != f"patrol {goal}"


def test_with_no_fire_known_all_but_two_brigades_hold_the_stations_that_see_most_floor_area(traces_dir):
    """Live (test map, kernel seed 2) big building 959 lit while four patrolling brigades stood 38-91 m from
    it: seen a step later it was put out, seen 2-4 steps later it burnt out. With no fire known, the brigades
    of the lowest ids hold the lookouts that together see the most floor area; the two others patrol."""
    s = _no_fire(_test_map_situation(traces_dir, [], 968))
    tm, st = s.map, s.map.static
    stations, share = tm.stations(2)
    area = st.ground_area * st.floors * st.inflammable
    sees = np.zeros((tm.lookouts.size, st.n_buildings), dtype=bool)
    sees[tm.lookout_row, tm.lookout_building] = True
    first = tm.lookout_pos[stations[0]]
    assert len(stations) == 2 and sees[first] @ area == max(sees @ area)  # greedy: the best single lookout first
    seen = sees[[tm.lookout_pos[a] for a in stations]].any(axis=0)
    assert share == pytest.approx(area[seen].sum() / area.sum()) and share >= tactics.STATION_MIN_SHARE

    def play(rank: int, fieryness: np.ndarray | None = None, me_area: int = 968,
             starts: tuple[tuple[int, int], ...] = ()) -> tactics.Command:
        board = tactics.TeamBoard()
        for k in range(3):  # three mates, heard just now; we are the (rank + 1)-th lowest id
            mate = worlds.BRIGADE + (k - rank if k < rank else k + 1)
            board.post(mate, tactics.Status(s.time, 968, s.me.xy, 15000, "patrol", None))
        view = s.view if fieryness is None else replace(s.view, fieryness=fieryness)
        xy = tuple(float(c) for c in tm.graph.xy[tm.graph.index[me_area]])
        return tactics.decide(replace(s, view=view, board=board, team_size=4, memory=tactics.Memory(),
                                      me=replace(s.me, area=me_area, xy=xy), team_starts=starts))

    for rank, station in enumerate(stations):
        a = play(rank)
        assert isinstance(a, Move) and a.reason == f"station {int(tm.graph.ids[station])}", a
        assert play(rank, me_area=int(tm.graph.ids[station])) == Rest("hold a station")
    assert all(play(rank).reason.startswith("patrol") for rank in (2, 3))  # the roamers
    # Where stations spread the search, sectors do not: the roamers patrol as they would without them.
    starts = tuple((worlds.BRIGADE + k, a) for k, a in enumerate((968, 255, 960, 275)))
    assert tm.sectors(starts) and all(play(rank, starts=starts) == play(rank) for rank in (2, 3))
    burning = np.zeros_like(s.view.fieryness)
    burning[st.index_of[959]] = 1
    held = play(0, burning)
    assert not (isinstance(held, Move) and held.reason.startswith("station"))  # a known fire: no stations
    # Where the stations see too little of the city (Sakae: ten see a fifth) nobody holds one.
    tm._stations[2] = (stations, tactics.STATION_MIN_SHARE - 0.01)
    assert play(0).reason.startswith("patrol")


def test_the_quota_of_a_heavy_building_is_twice_the_water_that_cools_it_the_step_it_lights(
        traces_dir, kernel_seed_2_buildings):
    """Rule 6's quota, from the fire model's numbers (SIMULATION.md §1.1, §1.7): a wooden building holds
    heat 1.1 per m³ of its 3 m floors; ignition sets it to 70.5°; each water unit takes 20 energy away."""
    s = _test_map_situation(traces_dir, [], 968, kernel_seed_2_buildings[0])
    tm, st = s.map, s.map.static
    cooled = 0
    for b in range(st.n_buildings):
        if not st.inflammable[b]:
            assert tm.wet_quota(b) == 0.0  # a refuge cannot burn
            continue
        capacity = st.ground_area[b] * st.floors[b] * 3.0 * tactics.HEAT_CAPACITY.get(int(st.material[b]), 1.5)
        need = (70.5 - 47.0 + 1.0 + tactics.BURN_GAIN_T) * capacity / 20.0
        expected = min(2.0 * need, 15000.0) if need > 2 * 3000 else 0.0
        assert tm.wet_quota(b) == pytest.approx(expected)
        cooled += expected > 0
    assert tm.wet_quota(st.index_of[959]) > 0  # 324 m², 3 floors: the live seed-2 loss
    assert 2 <= cooled <= st.n_buildings // 4  # a few heavy buildings, not the city
    # The recorded run drew 2 floors for 959 and no building as heavy.
    light = _test_map_situation(traces_dir, [], 968).map
    assert not any(light.wet_quota(b) for b in range(st.n_buildings))


def test_a_quiet_city_keeps_its_heavy_buildings_wet(traces_dir, kernel_seed_2_buildings):
    """Live (test map, kernel seed 2) a random fire in heavy building 959 took 35 shots from all four brigades
    and burnt out. Kept wet, the same ignition on the same seed went out the step it lit (code 5, 16°). With
    no fire known and every building seen lately, a brigade with nothing to fight pours each heavy building's
    quota on it from where it sees it, largest first, then walks to the next."""
    s = _no_fire(_test_map_situation(traces_dir, [], 968, kernel_seed_2_buildings[0]))
    tm, static = s.map, s.view.static
    s.last_seen[:] = s.time
    heavy = tm.kept_wet((), s.me.id).tolist()
    assert heavy and [tm.wet_quota(b) for b in heavy] == sorted((tm.wet_quota(b) for b in heavy), reverse=True)
    first = heavy[0]
    spot = int(tm.graph.ids[tm.vantage(first)[0]])
    xy = tuple(float(c) for c in tm.graph.xy[tm.graph.index[spot]])
    memory = tactics.Memory()
    s = replace(s, memory=memory, me=replace(s.me, area=spot, xy=xy))
    quota, poured = tm.wet_quota(first), 0
    bid = int(static.building_ids[first])
    while poured < quota:
        a = tactics.decide(s)
        assert a == Extinguish(bid, int(min(3000, math.ceil(quota - poured))), reason=f"wet {bid}"), a
        poured += a.water
    assert memory.wetted == {first: poured} and s.board.status[s.me.id].mode == "wet"
    # Its quota given, the brigade turns to the next heavy building, walking if it is out of range.
    a = tactics.decide(s)
    assert isinstance(a, Extinguish | Move) and a.reason == f"wet {int(static.building_ids[heavy[1]])}", a

    def fresh(**kw) -> tactics.Command:
        return tactics.decide(replace(s, memory=tactics.Memory(), **kw))

    assert fresh() == Extinguish(bid, 3000, reason=f"wet {bid}")
    wet = s.view.fieryness.copy()
    wet[first] = 4  # water-damaged: still wetted until its quota is in
    assert fresh(view=replace(s.view, fieryness=wet)) == Extinguish(bid, 3000, reason=f"wet {bid}")
    # Not when a fire is known, nor while part of the city has gone unseen, nor with less than a shot left.
    burning = s.view.fieryness.copy()
    burning[static.index_of[939]] = 1
    assert not fresh(view=replace(s.view, fieryness=burning)).reason.startswith("wet")
    unseen = s.last_seen.copy()
    unseen[static.index_of[939]] = s.time - tactics.WET_QUIET_STEPS - 1
    assert not fresh(last_seen=unseen).reason.startswith("wet")
    assert not fresh(me=replace(s.me, water=2999)).reason.startswith("wet")
    # A building that has burnt (put out, code 5) is left alone.
    done = s.view.fieryness.copy()
    done[first] = 5
    assert fresh(view=replace(s.view, fieryness=done)).reason != f"wet {bid}"


def test_each_heavy_building_is_kept_wet_by_one_brigade_of_the_team(traces_dir, kernel_seed_2_buildings):
    """A radio brigade cannot hear how much water a mate poured: each heavy building belongs to the brigade
    whose sector holds it, a split every brigade computes alike from the team's start areas."""
    s = _test_map_situation(traces_dir, [], 968, kernel_seed_2_buildings[0])
    tm = s.map
    starts = tuple((worlds.BRIGADE + k, a) for k, a in enumerate((968, 255, 960, 275)))
    owned = [tm.kept_wet(starts, b).tolist() for b, _ in starts]
    everyone = sorted(b for part in owned for b in part)
    assert everyone == sorted(tm.kept_wet((), worlds.BRIGADE).tolist())  # each heavy building once
    assert sum(1 for part in owned if part) >= 2
