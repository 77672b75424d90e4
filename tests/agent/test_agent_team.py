"""A team of twelve on Sakae (the recorded team in protocol/data/traces/sakae-team): shortest paths without a
whole tree per query, the patrol sectors, the civilian index, the do-nothing baseline, and the team-step replay
of the bench."""

from __future__ import annotations

import math

import fb_worlds as worlds
import numpy as np
import pytest

from agent import tactics
from agent.brigade import Brigade, Move, Rest
from agent.decision.strategies import make_strategy
from agent.world import WorldModel
from protocol.entities import ChangeSet, EntityChange, Property
from protocol.urn import EntityURN as E
from protocol.urn import PropertyURN as P
from tools import datapaths
from tools.agent_bench import time_team_steps

TEAM = datapaths.team_trace_dir()


@pytest.fixture(scope="module")
def sakae(sakae_team_ok) -> WorldModel:
    return WorldModel.from_connect_ok(sakae_team_ok)


def _length(world: WorldModel, path: list[int]) -> float:
    xy = [world.centre_of(a) for a in path]
    return sum(math.dist(a, b) for a, b in zip(xy, xy[1:], strict=False))


def test_one_off_paths_are_shortest_and_walk_passable_edges(sakae):
    g = sakae.graph
    rng = np.random.default_rng(4)
    ids = g.ids.tolist()
    checked = 0
    for _ in range(40):
        s, t = (int(x) for x in rng.choice(ids, size=2, replace=False))
        trees = len(g._trees)
        path = g.path(s, t)  # A* unless a tree for t is cached: a one-off path caches nothing
        assert len(g._trees) == trees
        best = g.distance(s, t)  # the backward tree (cached from now on)
        if path is None:
            assert best == math.inf
            continue
        checked += 1
        assert path[0] == s and path[-1] == t
        assert all(g.connected(a, b) for a, b in zip(path, path[1:], strict=False))
        assert _length(sakae, path) == pytest.approx(best, rel=1e-9)
        assert _length(sakae, g.path(s, t)) == pytest.approx(best, rel=1e-9)  # now from the cached tree
    assert checked >= 30


def test_one_off_nearest_search_stops_at_the_nearest_target(sakae):
    g = sakae.graph
    rng = np.random.default_rng(5)
    ids = g.ids.tolist()
    for _ in range(20):
        s = int(rng.choice(ids))
        targets = [int(x) for x in rng.choice(ids, size=25, replace=False) if int(x) != s]
        found = g.nearest(s, targets, cache=False)
        best = g.tree_to([g.index[t] for t in targets], cache=False)[0][g.index[s]]  # the backward tree
        if found is None:
            assert best == math.inf
            continue
        target, dist, path = found
        assert target in targets and path[0] == s and path[-1] == target
        assert dist == pytest.approx(best, rel=1e-9) and _length(sakae, path) == pytest.approx(dist, rel=1e-9)


def _team(world: WorldModel) -> tuple[list[int], tuple[tuple[int, int], ...]]:
    """The world's fire brigades, and the areas they start in (the initial world every brigade is given)."""
    team = world.fire_brigade_ids()
    return team, tuple((b, world.position_of(b)) for b in team)


def test_sectors_split_the_whole_city_and_send_brigades_where_none_started(sakae, sakae_team_ok):
    """Live (Sakae, kernel seeds 1 and 5) the team started in the south, searched near where it stood, and
    five of the seven initial fires, in the north and west, burnt out unseen. The sectors split every
    inflammable building among the brigades, half the city's north to more brigades than started there."""
    team, starts = _team(sakae)
    tm = Brigade(team[0], sakae, make_strategy("extinguish_nearest_to_me"), team=team).map
    sectors = tm.sectors(starts)
    assert sorted(sectors) == team
    masks = np.array([sectors[b] for b in team])
    assert (masks.sum(axis=0) == tm.static.inflammable).all()  # each inflammable building in one sector
    assert masks.sum(axis=1).min() > 0
    y = tm.static.building_xy[:, 1].astype(float)
    middle = float(np.median(y[tm.static.inflammable]))
    start_xy = np.array([tm.graph.xy[tm.graph.index[a]] for _, a in starts], dtype=float)
    owns_north = sum(int((y[m] > middle).sum() > (y[m] <= middle).sum()) for m in masks)
    assert (start_xy[:, 1] > middle).sum() <= 3 and owns_north >= 5
    # Handed out for short walks: swapping two brigades' sectors never shortens their two walks.
    centre = np.array([tm.static.building_xy[m].mean(axis=0) for m in masks], dtype=float)
    walk = np.hypot(*(start_xy[:, None, :] - centre[None, :, :]).transpose(2, 0, 1))
    n = len(team)
    assert all(walk[i, i] + walk[k, k] <= walk[i, k] + walk[k, i] + 1.0 for i in range(n) for k in range(i + 1, n))
    # Every brigade of a radio team computes the same partition from its own copy of the initial world.
    other = WorldModel.from_connect_ok(sakae_team_ok)
    again = Brigade(team[1], other, make_strategy("extinguish_nearest_to_me"), team=team).map.sectors(_team(other)[1])
    assert all((again[b] == sectors[b]).all() for b in team)


def test_the_first_patrol_of_every_brigade_heads_into_its_own_sector(monkeypatch, sakae_team_ok):
    """With nothing seen yet, most brigades' first patrol goals look into their own sectors; without sectors
    half of them or more would look around the start, where the team stands crowded."""

    def into_own_sector() -> int:
        """How many brigades' first patrol goals see some building of their own sector."""
        world = WorldModel.from_connect_ok(sakae_team_ok)
        team, _ = _team(world)
        brigades = [Brigade(b, world, make_strategy("extinguish_nearest_to_me"), team=team) for b in team]
        count = 0
        for b in brigades:
            a = b.decide(world.config.ignore_until)
            assert isinstance(a, Move) and a.reason.startswith("patrol"), a
            sector = b.map.sectors(b.team_starts)[b.id]
            count += int(sector[b.map.sight.sees(b.map.area_index(b.memory.goal))].any())
        return count

    assert into_own_sector() >= 9  # three in four: a lookout at hand outside may still be worth more
    monkeypatch.setattr(tactics, "SECTOR_OUTSIDE_WEIGHT", 1.0)
    assert into_own_sector() <= 6


def test_the_civilian_index_follows_merges_and_deletes():
    w = worlds.strip_world()
    assert w.civilian_ids() == []
    civ = EntityChange(E.CIVILIAN, 77, (Property.of(P.POSITION, 1), Property.of(P.HP, 9000)))
    w.merge(ChangeSet(changes=(civ,)))
    assert w.civilian_ids() == [77] and w.to_fireview([worlds.BRIGADE]).civilian_ids.tolist() == [77]
    w.merge(ChangeSet(changes=(), deletes=(77,)))
    assert w.civilian_ids() == [] and w.to_fireview([worlds.BRIGADE]).civilian_ids.tolist() == []


def test_the_rest_strategy_rests_every_step_even_with_a_fire_in_reach_and_an_empty_tank():
    w = worlds.strip_world(water=0)
    w.merge(ChangeSet(changes=(EntityChange(E.BUILDING, 101, (Property.of(P.FIERYNESS, 2),)),)))
    b = Brigade(worlds.BRIGADE, w, make_strategy("rest"))
    assert b.decide(2) is None  # before ignoreuntil, like every strategy
    assert [b.decide(t) for t in (3, 4, 5)] == [Rest("rest strategy")] * 3
    assert b.stats.commands == {"Rest": 3} and not b.refilling


def test_the_team_replay_times_twelve_brigades_per_step():
    timing = time_team_steps(TEAM, lambda: make_strategy("extinguish_nearest_to_me"), max_steps=12)
    assert timing is not None and timing.brigades == 12 and timing.steps == 12
    assert 0 < timing.p50_ms <= timing.p99_ms <= timing.max_ms
    assert timing.bare_p99_ms > 0 and timing.ratio_p99 > 1  # decoding, merging and deciding cost more than parsing
