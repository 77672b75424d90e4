"""Finding fires: line of sight as the kernel computes it, and a patrol that keeps every building recently seen."""

from __future__ import annotations

import fb_worlds as worlds
import numpy as np
from fb_worlds import sense

from agent.brigade import Brigade, Extinguish, Move, Rest
from agent.decision.strategies import make_strategy
from agent.sight import Walls, visible_areas
from agent.tactics import TRAVEL_MM_PER_STEP
from agent.world import NEVER_SEEN, WorldModel
from protocol.entities import ChangeSet, EntityChange, Property
from protocol.messages import KAConnectOK, KASense, decode_message
from protocol.trace import read_trace
from protocol.urn import BUILDING_TYPES
from protocol.urn import EntityURN as E
from protocol.urn import PropertyURN as P

_BUILDINGS = {int(t) for t in BUILDING_TYPES}


def load(traces_dir, name: str) -> tuple[WorldModel, KAConnectOK, list]:
    msgs = [decode_message(f.payload) for f in read_trace(traces_dir / name).frames if f.dir == "to_agent"]
    ok = next(m for m in msgs if isinstance(m, KAConnectOK))
    return WorldModel.from_connect_ok(ok), ok, [m for m in msgs if isinstance(m, KASense)]


def test_last_seen_counts_only_perceived_buildings():
    w = worlds.strip_world()
    assert (w.last_seen == NEVER_SEEN).all()  # the connect-time world is no perception
    sense(w, 5, {101: 0})
    sense(w, 6, me=(worlds.BRIGADE, 2))  # a brigade-only change sees no building
    assert w.last_seen[w.static.index_of[101]] == 5
    assert w.last_seen[w.static.index_of[106]] == NEVER_SEEN


def test_line_of_sight_predicts_every_recorded_perception(traces_dir):
    """From the brigade's reported X, Y the rays see exactly the buildings the kernel reported."""
    checked = 0
    for name in ("test-firebrigade-1.jsonl.gz", "testfire-firebrigade-1.jsonl.gz"):
        w, ok, senses = load(traces_dir, name)
        ids = [int(a) for a in w.graph.ids]
        is_building = [w.entities[a].urn in _BUILDINGS for a in ids]
        walls = Walls.build([w.entities[a].props.get(int(P.EDGES)) or () for a in ids], is_building)
        distance = int(ok.config.get("perception.los.max-distance", 30000))
        rays = int(ok.config.get("perception.los.ray-count", 72))
        for s in senses:
            w.merge_sense(s)
            reported = {c.id for c in s.updates.changes if c.urn in _BUILDINGS and c.value(P.FIERYNESS) is not None}
            predicted = {ids[k] for k in visible_areas(walls, w.xy_of(ok.agent_id), distance, rays) if is_building[k]}
            assert predicted == reported, (name, s.time)
            checked += 1
    assert checked == 600


def test_a_team_patrol_sees_every_building_every_few_steps_on_the_test_map(traces_dir):
    """Four brigades walking at about the kernel's speed, perceiving by line of sight: with no fire, every
    inflammable building is seen again within 10 steps, and no two mates head for the same lookout."""
    w, ok, _ = load(traces_dir, "test-firebrigade-1.jsonl.gz")
    start = w.position_of(ok.agent_id)
    team = [ok.agent_id + 1000 * k for k in range(4)]
    x, y = w.centre_of(start)
    for m in team[1:]:
        w.merge(ChangeSet(changes=(EntityChange(E.FIRE_BRIGADE, m, (
            Property.of(P.POSITION, start), Property.of(P.X, int(x)), Property.of(P.Y, int(y)),
            Property.of(P.WATER_QUANTITY, 15000), Property.of(P.HP, 10000))),)))
    strategy = make_strategy("extinguish_nearest_to_me")
    brigades = [Brigade(i, w, strategy, team) for i in team]
    tm = brigades[0].map
    g = w.graph
    where = {b.id: start for b in brigades}
    carry = {b.id: 0.0 for b in brigades}  # distance walked toward the next area (a long hop takes steps)
    paths: dict[int, tuple[int, ...]] = {}
    inflammable = np.flatnonzero(w.static.inflammable)
    gaps: list[int] = []
    last = np.full(w.static.n_buildings, -1)
    for t in range(3, 80):
        seen: set[int] = set()
        for b in brigades:  # each brigade perceives from where it stands, then decides
            seen.update(tm.sight.sees(g.index[where[b.id]]).tolist())
        for i in seen:
            if last[i] >= 0:
                gaps.append(t - last[i])
            last[i] = t
        sense(w, t, {int(w.static.building_ids[i]): 0 for i in seen})
        for b in brigades:
            x, y = w.centre_of(where[b.id])
            sense(w, t, me=(b.id, where[b.id]))
        goals = []
        for b in brigades:
            a = b.decide(t)
            assert isinstance(a, Move | Rest) and not isinstance(a, Extinguish)
            if isinstance(a, Move):
                assert a.path[0] == where[b.id]
                assert all(g.connected(p, q) for p, q in zip(a.path, a.path[1:], strict=False))
                where[b.id], carry[b.id] = _walk(g, a.path, carry[b.id] if a.path == paths.get(b.id) else 0.0)
                paths[b.id] = a.path[a.path.index(where[b.id]):]
            if b.patrol_goal is not None:
                goals.append(b.patrol_goal)
        assert len(goals) == len(set(goals)), t
        if t >= 20:
            stale = t - last[inflammable]
            assert stale.max() <= 10, (t, w.static.building_ids[inflammable[stale > 10]])
    assert gaps and np.median(gaps) <= 5


def _walk(g, path: tuple[int, ...], carried: float) -> tuple[int, float]:
    """(area reached, distance walked beyond it) after one step's walk along `path`, centre to centre."""
    left = TRAVEL_MM_PER_STEP + carried
    here = path[0]
    for nxt in path[1:]:
        d = float(np.hypot(*(g.xy[g.index[nxt]] - g.xy[g.index[here]])))
        if d > left:
            return here, left
        left -= d
        here = nxt
    return here, 0.0


def test_a_seen_fire_ends_the_patrol():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, make_strategy("extinguish_nearest_to_me"))
    sense(w, 3, {101: 0}, me=(worlds.BRIGADE, 1))
    assert b.decide(3).reason.startswith("patrol")
    sense(w, 4, {106: 1}, me=(worlds.BRIGADE, 5))  # on the way it sees 106 burning
    assert b.decide(4) == Extinguish(106, 3000)
    assert b.patrol_goal is None


def test_refill_comes_before_patrol():
    w = worlds.strip_world(water=0)
    b = Brigade(worlds.BRIGADE, w, make_strategy("extinguish_nearest_to_me"))
    sense(w, 3)
    assert b.decide(3) == Move((1, 2, 3, 200), reason="refill at 200")
    assert b.patrol_goal is None


def test_with_everything_seen_just_now_a_brigade_stands_at_a_lookout():
    w = worlds.strip_world()
    b = Brigade(worlds.BRIGADE, w, make_strategy("extinguish_nearest_to_me"))
    sense(w, 3, {101: 0, 106: 0, 300: 0, 200: 0}, me=(worlds.BRIGADE, 1))
    a = b.decide(3)
    # Road 3 sees both inflammable buildings it can reach (101 and 106): the best place to stand and watch.
    assert a == Move((1, 2, 3), reason="patrol 3")
    sense(w, 4, {101: 0, 106: 0}, me=(worlds.BRIGADE, 3))
    assert b.decide(4) == Rest("watch from a lookout")
