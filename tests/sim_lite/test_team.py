"""sim_lite's team plays the live agent's tactics: reproducible episodes, search under line of sight, and the
same command from the same situation whether the map comes from the kernel's world model or from sim_lite."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from agent import tactics
from agent import team as team_rules
from agent.decision.strategies import make_strategy
from agent.fireview import on_fire
from agent.world import NEVER_SEEN
from sim_lite.env import FireEnv, read_map_config, run_episode
from sim_lite.ignition import IgnitionParams
from sim_lite.roads import road_graph
from sim_lite.team import tactical_map


@pytest.fixture(scope="module")
def test_map(maps_dir):
    from sim_lite.gml import load_map

    return load_map(maps_dir / "test")


@pytest.fixture(scope="module")
def map_config(maps_dir):
    return read_map_config(maps_dir / "test")


def with_fires(city, fires, brigades=None):
    scen = city.scenario
    return dataclasses.replace(city, scenario=dataclasses.replace(
        scen, fires=tuple(fires), fire_brigades=tuple(brigades) if brigades else scen.fire_brigades))


def test_the_same_seed_gives_the_same_episode_bit_for_bit(test_map, map_config) -> None:
    """Random ignitions, line of sight, patrols and refills: every step's figures and every brigade's final
    position and tank agree exactly between two runs, and between two envs."""
    city = with_fires(test_map, (953, 940))

    def play(env: FireEnv) -> tuple:
        log: list = []
        res = run_episode(env, make_strategy("adf"), seed=5, history=True,
                          on_step=lambda v, i: log.append((v.brigade_xy.tobytes(), v.brigade_water.tobytes(),
                                                           v.fieryness.tobytes(), v.last_seen.tobytes())))
        assert env.brigades.rejected_moves == 0  # the tactics only send paths the kernel accepts
        return res.history, log, res.legacy, res.water_used

    def env() -> FireEnv:
        return FireEnv(city, n_brigades=3, profile="fire-era", ignition=IgnitionParams(random_lambda=0.1),
                       perception_config=map_config.perception, steps=120)

    e = env()
    first = play(e)
    assert len(first[0]) == 120 and first[3] > 0
    assert play(e) == first  # the same env, reset again
    assert play(env()) == first  # a new env on the same city


def test_a_brigade_searches_and_finds_a_fire_it_cannot_see_at_the_start(test_map, map_config) -> None:
    from sim_lite.perception import line_of_sight

    start = test_map.scenario.fire_brigades[0]
    g = road_graph(test_map)
    los = line_of_sight(test_map, map_config.perception)
    seen = set(los.buildings_seen(*g.node_xy[g.node(start)]).tolist())
    d = np.hypot(*(test_map.building_xy - g.node_xy[g.node(start)]).T)
    hidden = [i for i in np.argsort(-d).tolist() if i not in seen and test_map.inflammable[i]]
    fire = int(test_map.building_ids[hidden[0]])  # the farthest building out of sight
    env = FireEnv(with_fires(test_map, (fire,), (start,)), n_brigades=1, ignition=IgnitionParams(),
                  perception_config=map_config.perception, steps=100, early_termination=False)
    i = test_map.building_index(fire)
    found: list[int] = []
    shots: list[int] = []

    def on_step(view, info) -> None:
        if on_fire(view.fieryness[i:i + 1])[0] and not found:
            found.append(view.time)
        shots.append(info["extinguish_accepted"])

    view, _ = env.reset(seed=0)
    assert view.last_seen[i] == NEVER_SEEN and not on_fire(view.fieryness[i:i + 1])[0]
    res = run_episode(env, make_strategy("adf"), seed=0, on_step=on_step)
    assert found and found[0] <= 30, found  # the patrol went to look
    assert res.extinguish_accepted > 0 and sum(shots[found[0]:]) == res.extinguish_accepted  # then fought it


def test_the_same_situation_gives_the_same_command_from_the_live_map_and_the_sim_map(test_map, map_config,
                                                                                     traces_dir) -> None:
    """The tactical map sim_lite builds for the test map (its line of sight, lookouts, vantages, paths) and the
    one the live agent builds from the kernel's KAConnectOK give the same command in the same situation, for
    a brigade on every road, with and without water, with a fire in view or none (patrol)."""
    from agent.brigade import tactical_map as live_tactical_map
    from agent.world import WorldModel
    from protocol.messages import KAConnectOK, decode_message
    from protocol.trace import read_trace

    trace = traces_dir / "testfire-firebrigade-1.jsonl.gz"
    ok = next(m for m in (decode_message(f.payload) for f in read_trace(trace).frames) if isinstance(m, KAConnectOK))
    world = WorldModel.from_connect_ok(ok)
    live = live_tactical_map(world)
    sim = tactical_map(test_map, road_graph(test_map), map_config.perception, map_config.fire_config)
    assert world.config.fire == map_config.fire_config
    live_view = world.to_fireview([ok.agent_id])
    sim_view = FireEnv(test_map, n_brigades=1, perception_config=map_config.perception).reset(seed=0)[0]
    roads = [int(a) for a in sim.graph.ids if int(a) not in set(test_map.building_ids.tolist())]
    fires = [int(b) for b in test_map.building_ids[test_map.inflammable][::7]]
    rng = np.random.default_rng(0)
    stale = sorted(test_map.building_ids.tolist())[::3]
    compared = {"Move": 0, "Extinguish": 0, "Refill": 0, "Rest": 0}
    for area in roads:
        for water, fire in ((15000, None), (15000, int(rng.choice(fires))), (600, int(rng.choice(fires)))):
            commands = []
            for tm, base in ((live, live_view), (sim, sim_view)):
                ids = base.static.building_ids
                fier = np.zeros(len(ids), dtype=np.int64)
                temp = np.zeros(len(ids), dtype=np.float64)
                seen = np.full(len(ids), 10, dtype=np.int64)
                seen[[base.static.index_of[b] for b in stale]] = 2  # unseen for a while: worth a patrol's look
                target = None
                if fire is not None:
                    target = base.static.index_of[fire]
                    fier[target], temp[target], seen[target] = 2, 150.0, 12
                xy = tuple(float(v) for v in tm.graph.xy[tm.graph.index[area]])
                view = dataclasses.replace(base, time=12, fieryness=fier, temperature=temp, last_seen=seen,
                                           brigade_xy=np.array([xy]), brigade_water=np.array([water]))
                refuges = [(int(r), 0) for r in base.static.refuge_ids]
                situation = tactics.Situation(
                    map=tm, view=view, last_seen=seen, time=12, me=tactics.Me(ok.agent_id, area, xy, water),
                    memory=tactics.Memory(), board=tactics.TeamBoard(),
                    chooser=tactics.Chooser(lambda v, t=target: t), refill_threshold=team_rules.refill_threshold(
                        make_strategy("adf"), view.config),
                    refill_places=team_rules.refill_places(refuges, base.static.hydrant_ids.tolist(), []),
                )
                commands.append(tactics.decide(situation))
            assert commands[0] == commands[1], (area, water, fire)
            compared[type(commands[0]).__name__] += 1
    assert compared["Move"] and compared["Extinguish"], compared  # both patrols/approaches and shots compared
