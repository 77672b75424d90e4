"""World model: merge rules (PROTOCOL §4.6), typed access, FireView, against traces and random change sets."""

from __future__ import annotations

import fb_worlds as worlds
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.world import WorldModel
from protocol.entities import ChangeSet, EntityChange, Property
from protocol.messages import KAConnectOK, KASense, decode_message
from protocol.trace import read_trace
from protocol.urn import ENTITY_PROPERTIES
from protocol.urn import EntityURN as E
from protocol.urn import PropertyURN as P


def kernel_side(path):
    msgs = [decode_message(f.payload) for f in read_trace(path).frames if f.dir == "to_agent"]
    ok = next(m for m in msgs if isinstance(m, KAConnectOK))
    return ok, [m for m in msgs if isinstance(m, KASense)]


def independent_fold(ok: KAConnectOK, changesets) -> dict[int, tuple[int, dict]]:
    """The merge of §4.6 written out plainly, as the reference."""
    known = {int(t): {int(p) for p in props} for t, props in ENTITY_PROPERTIES.items()}
    model: dict[int, tuple[int, dict]] = {}
    for e in ok.entities:
        if e.urn in known:
            model[e.id] = (e.urn, {p.urn: p.value for p in e.properties if p.defined and p.urn in known[e.urn]})
    for cs in changesets:
        for c in cs.changes:
            if c.id not in model:
                if c.urn not in known:
                    continue
                model[c.id] = (c.urn, {})
            urn, props = model[c.id]
            for p in c.properties:
                if p.urn not in known[urn]:
                    continue
                if p.defined:
                    props[p.urn] = p.value
                else:
                    props.pop(p.urn, None)
        for d in cs.deletes:
            model.pop(d, None)
    return model


def test_world_after_each_trace_equals_an_independent_fold(brigade_traces):
    for path in brigade_traces:
        if path.name.endswith("-2.jsonl.gz"):
            continue  # refused connections carry no world
        ok, senses = kernel_side(path)
        world = WorldModel.from_connect_ok(ok)
        for s in senses:
            world.merge_sense(s)
        assert world.time == senses[-1].time == 300
        assert world.snapshot() == independent_fold(ok, [s.updates for s in senses]), path.name
        # The FireView arrays follow the entities.
        view = world.to_fireview([ok.agent_id])
        for i, bid in enumerate(view.static.building_ids):
            f = world.entity(int(bid)).get(P.FIERYNESS)
            assert view.fieryness[i] == (0 if f is None else f)
        assert view.brigade_water[0] == world.water_of(ok.agent_id)


def test_testfire_world_sees_building_905_put_out(traces_dir):
    ok, senses = kernel_side(traces_dir / "testfire-firebrigade-1.jsonl.gz")
    world = WorldModel.from_connect_ok(ok)
    i = world.static.index_of[905]
    seen = []
    for s in senses:
        world.merge_sense(s)
        seen.append(int(world.to_fireview([ok.agent_id]).fieryness[i]))
    assert seen[2] == 1 and seen[-1] == 5  # burning at step 3, minor damage (put out) at the end
    assert world.water_of(ok.agent_id) == 0


def test_world_from_test_map_connect_ok(traces_dir):
    ok, _ = kernel_side(traces_dir / "test-firebrigade-1.jsonl.gz")
    w = WorldModel.from_connect_ok(ok)
    assert w.config.ignore_until == 3 and w.config.think_time_ms == 1000
    assert w.config.fire.max_distance == 50000 and w.config.fire.tank_maximum == 15000
    assert w.static.n_buildings == 37 and len(w.graph) == 95
    assert w.refuge_ids == (255, 298) and w.hydrant_ids == ()
    assert w.static.bounds[0] >= 0 and w.static.bounds[2] > w.static.bounds[0]
    b = w.building(905)
    assert b.floors == 3 and b.ground_area == 138 and b.total_area == 414 and b.fieryness is None
    me = w.human(ok.agent_id)
    assert me.position == 256 and me.water == 15000 and me.hp == 10000
    # Fieryness was filtered out of the connect message: unknown, shown as UNBURNT in the view.
    assert not w.to_fireview([ok.agent_id]).fieryness.any()


def test_undefined_unknown_types_and_deletes():
    w = worlds.strip_world()
    w.merge(ChangeSet(changes=(
        EntityChange(E.BUILDING, 101, (Property.of(P.FIERYNESS, 2), Property.of(P.TEMPERATURE, 300))),
        EntityChange(E.CIVILIAN, 77, (Property.of(P.POSITION, 101), Property.of(P.HP, 4000),
                                      Property.of(P.DAMAGE, 50), Property.of(P.X, 5000), Property.of(P.Y, 15000))),
        EntityChange(9999, 78, (Property.of(P.X, 1),)),  # unknown entity type: skipped
        EntityChange(E.ROAD, 2, (Property.of(P.HP, 5),)),  # a road has no HP: skipped
    )))
    assert w.entity(78) is None and P.HP not in w.entity(2).props
    v = w.to_fireview([worlds.BRIGADE])
    i = w.static.index_of[101]
    assert v.fieryness[i] == 2 and v.temperature[i] == 300 and v.burning[i]
    assert list(v.civilian_ids) == [77] and v.civilian_hp[0] == 4000 and v.civilian_building[0] == i
    w.merge(ChangeSet(changes=(EntityChange(E.BUILDING, 101, (Property.undefined(P.FIERYNESS),)),
                               EntityChange(E.CIVILIAN, 77, (Property.undefined(P.HP),)))))
    v = w.to_fireview([worlds.BRIGADE])
    assert w.building(101).fieryness is None and v.fieryness[i] == 0
    assert v.civilian_hp[0] == 10000  # unknown HP: assumed healthy
    w.merge(ChangeSet(deletes=(77,)))
    assert w.entity(77) is None and len(w.to_fireview([worlds.BRIGADE]).civilian_ids) == 0


_TYPES = [E.ROAD, E.BUILDING, E.REFUGE, E.CIVILIAN, E.FIRE_BRIGADE, E.BLOCKADE, 4400]
_PROPS = [P.X, P.Y, P.FIERYNESS, P.TEMPERATURE, P.HP, P.DAMAGE, P.POSITION, P.WATER_QUANTITY, P.BLOCKADES,
          P.BURIEDNESS, 4700]
_IDS = [1, 3, 101, 106, 200, 500, 501, worlds.BRIGADE]


def _prop(urn: int, defined: bool, n: int) -> Property:
    if not defined:
        return Property.undefined(urn)
    if urn == P.BLOCKADES:
        return Property.of(urn, (n, n + 1))
    if urn == P.POSITION:
        return Property.of(urn, _IDS[n % 5])
    return Property.of(urn, n)


changes = st.builds(
    lambda eid, urn, props: EntityChange(urn, eid, tuple(_prop(p, d, n) for p, d, n in props)),
    st.sampled_from(_IDS), st.sampled_from(_TYPES),
    st.lists(st.tuples(st.sampled_from(_PROPS), st.booleans(), st.integers(0, 8)), max_size=5,
             unique_by=lambda t: t[0]),
)
changesets = st.builds(lambda cs, ds: ChangeSet(tuple(cs), tuple(ds)),
                       st.lists(changes, max_size=6), st.lists(st.sampled_from([500, 501, 3]), max_size=1))


@settings(max_examples=100, deadline=None)
@given(st.lists(changesets, max_size=8))
def test_random_changeset_sequences_fold_like_the_reference(seq):
    ents = worlds.strip_entities()
    w = WorldModel.from_entities(ents, worlds.config())

    class _Ok:  # the reference fold reads a KAConnectOK-like object
        entities = ents

    for cs in seq:
        w.merge(cs)
    assert w.snapshot() == independent_fold(_Ok, seq)
    v = w.to_fireview([worlds.BRIGADE])
    for i, bid in enumerate(w.static.building_ids):
        e = w.entity(int(bid))
        f = None if e is None else e.get(P.FIERYNESS)
        assert v.fieryness[i] == (0 if f is None else f)
    civ = sorted(i for i, e in w.entities.items() if e.urn == E.CIVILIAN and w.xy_of(i) is not None)
    assert list(v.civilian_ids) == civ


def test_fireview_is_a_copy_and_fast_path_keeps_arrays_fresh():
    w = worlds.strip_world()
    v1 = w.to_fireview([worlds.BRIGADE])
    w.merge(ChangeSet(changes=(EntityChange(E.BUILDING, 106, (Property.of(P.FIERYNESS, 3),)),)))
    v2 = w.to_fireview([worlds.BRIGADE])
    i = w.static.index_of[106]
    assert v1.fieryness[i] == 0 and v2.fieryness[i] == 3
    assert v2.static is v1.static  # MapStatic built once per world


def test_missing_fire_config_is_a_clear_error():
    from protocol.entities import Config
    from protocol.errors import ConfigError

    data = dict(worlds.config())
    del data["fire.extinguish.max-distance"]
    with pytest.raises(ConfigError, match="fire.extinguish.max-distance"):
        WorldModel.from_entities(worlds.strip_entities(), Config(data))
    data = dict(worlds.config(**{"kernel.agents.ignoreuntil": "soon"}))
    with pytest.raises(ConfigError, match="ignoreuntil"):
        WorldModel.from_entities(worlds.strip_entities(), Config(data))


def test_shared_team_world_adds_other_brigades():
    w = worlds.strip_world()

    class _Ok:
        entities = (*worlds.strip_entities(), worlds.brigade(worlds.OTHER_BRIGADE, 6, (55000, 5000), 7000))

    w.add_agent(_Ok)
    v = w.to_fireview([worlds.BRIGADE, worlds.OTHER_BRIGADE])
    assert list(v.brigade_water) == [15000, 7000]
    assert np.allclose(v.brigade_xy[1], (55000, 5000))


def test_one_view_per_step_and_team_until_the_world_changes():
    w = worlds.strip_world()
    team = [worlds.BRIGADE]
    v = w.to_fireview(team)
    assert w.to_fireview(team) is v  # brigades and the team reward of one step share it
    assert w.to_fireview([worlds.BRIGADE, worlds.OTHER_BRIGADE]) is not v  # another team
    w.merge(ChangeSet(changes=(EntityChange(E.BUILDING, 101, (Property.of(P.FIERYNESS, 1),)),)))
    after = w.to_fireview(team)
    i = w.static.index_of[101]
    assert after is not v and after.fieryness[i] == 1 and v.fieryness[i] == 0  # the old view is untouched
    w.merge_sense(KASense(agent_id=worlds.BRIGADE, time=w.time + 1, updates=ChangeSet()))
    assert w.to_fireview(team) is not after and w.to_fireview(team).time == after.time + 1
    w.delete(101)
    assert w.to_fireview(team).fieryness[i] == 0
