"""sim_lite's team plays the live agent's tactics: reproducible episodes, search under line of sight, and the
same command from the same situation whether agent/brigade decides it on the kernel's world model or
sim_lite's team adapter on its own view."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from agent.decision.strategies import make_strategy
from agent.fireview import on_fire
from agent.world import NEVER_SEEN
from sim_lite.env import FireEnv, read_map_config, run_episode
from sim_lite.ignition import IgnitionParams
from sim_lite.roads import road_graph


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


def test_the_same_situation_gives_the_same_command_through_agent_brigade_and_the_sim_adapter(
        test_map, map_config, traces_dir) -> None:
    """One situation, built twice: in the live agent's world model (the kernel's KAConnectOK of the test map,
    then the brigade's and the buildings' state merged as KASense changes would, decided by
    `agent.brigade.Brigade`) and in sim_lite (the team's view, decided by `sim_lite.team.SharedTeam`). The
    command is the same for a brigade on every other road, with a full tank or nearly empty, with a fire in
    view or none (a patrol over the third of the city unseen for ten steps)."""
    from agent.brigade import Brigade
    from agent.world import WorldModel
    from protocol.messages import KAConnectOK, decode_message
    from protocol.trace import read_trace
    from protocol.urn import EntityURN, PropertyURN

    trace = traces_dir / "testfire-firebrigade-1.jsonl.gz"
    ok = next(m for m in (decode_message(f.payload) for f in read_trace(trace).frames) if isinstance(m, KAConnectOK))
    env = FireEnv(test_map, n_brigades=1, perception_config=map_config.perception)
    base, _ = env.reset(seed=0)
    g = road_graph(test_map)
    roads = [int(a) for a in test_map.road_ids][::2]
    stale = set(sorted(test_map.building_ids.tolist())[::3])
    fires = [int(b) for b in test_map.building_ids[test_map.inflammable][::7]]
    rng = np.random.default_rng(0)
    kinds: dict[str, int] = {}
    for area in roads:
        for water, fire in ((15000, None), (15000, int(rng.choice(fires))), (600, int(rng.choice(fires)))):
            x, y = (float(v) for v in g.node_xy[g.node(area)])
            # live: the kernel's world, with what the team perceived at steps 2, 10 and 12 merged in
            world = WorldModel.from_connect_ok(ok)
            for t, which in ((2, stale - {fire}), (10, set(test_map.building_ids.tolist()) - stale - {fire})):
                world.time = t
                for b in which:
                    world.merge_change(b, world.entity(b).urn, [(int(PropertyURN.FIERYNESS), True, 0),
                                                                (int(PropertyURN.TEMPERATURE), True, 0)])
            world.time = 12
            if fire is not None:
                world.merge_change(fire, world.entity(fire).urn, [(int(PropertyURN.FIERYNESS), True, 2),
                                                                  (int(PropertyURN.TEMPERATURE), True, 150)])
            world.merge_change(ok.agent_id, int(EntityURN.FIRE_BRIGADE), [
                (int(PropertyURN.POSITION), True, area), (int(PropertyURN.X), True, int(x)),
                (int(PropertyURN.Y), True, int(y)), (int(PropertyURN.WATER_QUANTITY), True, water)])
            live = Brigade(ok.agent_id, world, make_strategy("adf"), team=[ok.agent_id]).decide(12)
            # sim_lite: the same beliefs in the team's view, the brigade where the kernel has it
            ids = base.static.building_ids
            seen = np.array([2 if int(b) in stale else 10 for b in ids], dtype=np.int64)
            fier = np.zeros(len(ids), dtype=np.int64)
            temp = np.zeros(len(ids), dtype=np.float64)
            if fire is not None:
                i = base.static.index_of[fire]
                fier[i], temp[i], seen[i] = 2, 150.0, 12
            env.brigades.node[0], env.brigades.xy[0], env.brigades.water[0] = g.node(area), (x, y), water
            view = dataclasses.replace(base, time=12, fieryness=fier, temperature=temp, last_seen=seen,
                                       brigade_xy=env.brigades.xy.copy(), brigade_water=env.brigades.water.copy())
            sim = env.team(make_strategy("adf")).commands(view, env.brigade_areas())[0]
            assert live == sim, (area, water, fire)
            kinds[type(sim).__name__] = kinds.get(type(sim).__name__, 0) + 1
    assert {"Move", "Extinguish"} <= set(kinds), kinds  # patrols, approaches and shots were all compared


# ----- the radio team (`FireEnv(team="radio")`, as `connect --team radio` plays)


@pytest.fixture(scope="module")
def fire_era_scenario():
    """The fire-era test scenario the kernel launcher plays: 4 brigades, fires 254 and 905."""
    from tools.kernel.scenario import read_scenario
    from tools.kernel.scenarios import shipped_path

    return read_scenario(shipped_path("test"))


@pytest.fixture(scope="module")
def fire_era_map(maps_dir):
    """The test map built with that scenario: its refuges (255, 960) are not the map's own (298, 255)."""
    from sim_lite.gml import load_map
    from tools.kernel.scenarios import shipped_path

    return load_map(maps_dir / "test", Path(str(shipped_path("test"))))


def fire_era_env(city, map_config, scenario, team: str, lam: float = 0.0, steps: int = 30) -> FireEnv:
    return FireEnv(city, profile="fire-era", ignition=IgnitionParams(random_lambda=lam),
                   perception_config=map_config.perception, scenario=scenario, team=team, steps=steps)


def test_a_radio_brigade_hears_what_its_mates_saw_one_step_late(fire_era_map, map_config, fire_era_scenario) -> None:
    """Each brigade's belief holds its own sightings of this step, and its mates' of the step before, never
    newer ones; a heard sighting never overwrites a newer one of its own."""
    env = fire_era_env(fire_era_map, map_config, fire_era_scenario, "radio")
    view, _ = env.reset(seed=1)
    team = env.team(make_strategy("extinguish_nearest_to_me"))
    said_before: list[np.ndarray] | None = None
    checked = 0
    for _ in range(12):
        team.commands(view, env.brigade_areas())
        own = [np.asarray(s) for s in env.sightings]
        t = view.time
        for k in range(len(team.ids)):
            assert (team.last_seen[k, own[k]] == t).all()
            assert team.last_seen[k].max() <= t
            speaking = said_before is not None and t >= 3  # reports are said from ignoreuntil (step 3) on
            mates = [said_before[j] for j in range(len(team.ids)) if j != k] if speaking else []
            for seen in mates:
                fresh = np.setdiff1d(seen, own[k])
                assert (team.last_seen[k, fresh] >= t - 1).all()
                checked += fresh.size
            # What only mates see now is not known yet: it is said with this step's commands.
            mates_now = np.setdiff1d(np.concatenate([own[j] for j in range(len(team.ids)) if j != k]), own[k])
            assert (team.last_seen[k, mates_now] < t).all()
            # Knowledge no brigade could have: a building no one saw at t or t-1 is not dated t or t-1.
            nobody = np.setdiff1d(np.arange(env.static.n_buildings),
                                  np.concatenate(own + (said_before or [])))
            dates = team.last_seen[k, nobody]
            assert ((dates < t - 1) | (dates == NEVER_SEEN)).all()
        said_before = own
        view, *_ = env.step(team.last)
    assert checked > 0


def test_a_radio_brigade_knows_only_the_civilians_it_has_seen_itself(fire_era_map, map_config,
                                                                    fire_era_scenario) -> None:
    """The radio report carries buildings, not civilians (`agent.radio`): each brigade decides on the civilians
    its own perception showed it, while the team's belief holds every brigade's."""
    env = fire_era_env(fire_era_map, map_config, fire_era_scenario, "radio", steps=60)
    view, _ = env.reset(seed=1)
    asked: list[tuple[int, set[int]]] = []
    base = make_strategy("extinguish_nearest_to_civilian")

    class Recording:
        def choose(self, v, me):  # noqa: ANN001, ANN202 - the strategy protocol
            asked.append((me, set(np.asarray(v.civilian_ids).tolist())))
            return base.choose(v, me)

    team = env.team(Recording())
    ids = env.belief.civilian_ids
    own: list[set[int]] = [set() for _ in team.ids]
    fewer = calls = 0
    for _ in range(60):
        asked.clear()
        team.commands(view, env.brigade_areas())
        for k, seen in enumerate(env.civilian_sightings):
            own[k] |= set(ids[seen].tolist())
        for me, civilians in asked:
            assert civilians == own[me]  # what it saw itself, and nothing a mate saw
            calls += bool(civilians)
        team_known = set(ids[env.belief.civ_known].tolist())
        assert all(o <= team_known for o in own)
        fewer += sum(o < team_known for o in own)
        view, *_ = env.step(team.last)
    assert fewer > 0 and calls > 0  # brigades decided with civilians in view, not all knowing the same ones


def test_a_radio_brigade_reads_its_mates_statuses_of_the_step_before(fire_era_map, map_config, fire_era_scenario) -> None:
    env = fire_era_env(fire_era_map, map_config, fire_era_scenario, "radio")
    view, _ = env.reset(seed=1)
    team = env.team(make_strategy("extinguish_nearest_to_me"))
    for _ in range(8):
        team.commands(view, env.brigade_areas())
        t = view.time
        for k, board in enumerate(team.boards):
            mates = [st for b, st in board.status.items() if b != team.ids[k]]
            if t + 1 < 3:  # nothing is decided, so nothing said, before kernel.agents.ignoreuntil
                assert board.status == {}
            else:
                assert board.status[team.ids[k]].time == t
                assert len(mates) == (len(team.ids) - 1 if t + 1 > 3 else 0)
                assert all(st.time == t - 1 for st in mates)
        view, *_ = env.step(team.last)


def test_on_the_test_scenario_the_radio_team_starts_blind_waits_a_step_then_goes_to_the_fires(
        fire_era_map, map_config, fire_era_scenario) -> None:
    """The fault it models (live, kernel seeds 1 and 3): at the first step that counts, the brigades that
    saw neither initial fire know no fire in a radio team, while a shared team knows both at once. They wait
    for their mates' reports (`tactics`, rule 4) and, a step later, go for the fire they heard of."""
    assert set(fire_era_scenario.fires) == {254, 905}
    reasons: dict[str, list[list[str]]] = {}
    for kind in ("radio", "shared"):
        env = fire_era_env(fire_era_map, map_config, fire_era_scenario, kind, steps=10)
        view, _ = env.reset(seed=1)
        team = env.team(make_strategy("extinguish_nearest_to_me"))
        reasons[kind] = []
        while len(reasons[kind]) < 2:
            cmds = team.commands(view, env.brigade_areas())
            if any(c is not None for c in cmds):
                reasons[kind].append([c.reason for c in cmds])
            view, *_ = env.step(cmds)
    first, second = reasons["radio"]
    waited = [k for k, r in enumerate(first) if "waiting for the mates' reports" in r]
    assert waited
    assert all(second[k].split()[0] in ("approach", "verify", "fight") for k in waited), second  # heard
    assert not any(r.startswith("patrol") or "waiting" in r for r in reasons["shared"][0])


def test_a_radio_episode_is_reproducible_and_plays_differently_from_a_shared_one(
        fire_era_map, map_config, fire_era_scenario) -> None:
    def play(kind: str) -> tuple:
        env = fire_era_env(fire_era_map, map_config, fire_era_scenario, kind, lam=0.05, steps=80)
        res = run_episode(env, make_strategy("extinguish_nearest_to_me"), seed=3, history=True)
        return res.history, res.water_used

    radio = play("radio")
    assert play("radio") == radio
    assert play("shared") != radio


def test_a_radio_team_needs_line_of_sight_and_a_known_team(test_map) -> None:
    with pytest.raises(ValueError, match="line-of-sight"):
        FireEnv(test_map, team="radio", perception="omniscient")
    with pytest.raises(ValueError, match="unknown team 'walkie'"):
        FireEnv(test_map, team="walkie")


def test_the_radio_channels_noise_loses_reports_for_all_mates_or_for_one(fire_era_map, map_config, fire_era_scenario):
    """Input failure loses a report for every mate, output dropout for one; the noise is drawn from the
    episode's seed, so a noisy episode is reproducible."""
    from sim_lite.team import RadioNoise

    def play(noise: RadioNoise) -> tuple:
        env = FireEnv(fire_era_map, profile="fire-era", ignition=IgnitionParams(), perception_config=map_config.perception,
                      scenario=fire_era_scenario, team="radio", radio_noise=noise, steps=12)
        view, _ = env.reset(seed=2)
        team = env.team(make_strategy("extinguish_nearest_to_me"))
        mates_heard = 0
        for _ in range(12):
            team.commands(view, env.brigade_areas())
            mates_heard += sum(len(b.status) - 1 for b in team.boards if b.status)
            view, *_ = env.step(team.last)
        return mates_heard, team.last_seen.tobytes()

    n = len(fire_era_scenario.fire_brigades)
    ideal = play(RadioNoise())
    assert ideal[0] == (12 - 3) * n * (n - 1)  # every mate's status from the step after ignoreuntil on
    assert play(RadioNoise(failure=1.0))[0] == 0
    assert play(RadioNoise(dropout=1.0))[0] == 0
    noisy = play(RadioNoise(failure=0.1, dropout=0.05))
    assert 0 < noisy[0] < ideal[0]
    assert play(RadioNoise(failure=0.1, dropout=0.05)) == noisy


def test_both_worlds_split_sakae_into_the_same_patrol_sectors(maps_dir, sakae_team_ok) -> None:
    """The sectors follow the map and where the brigades start, not their ids: sim_lite's team (its own ids)
    and the live agent (the kernel's ids, from the recorded Sakae team's initial world) give every start area
    the same buildings."""
    from agent.brigade import Brigade
    from agent.world import WorldModel
    from sim_lite.gml import load_map
    from tools.kernel.scenarios import shipped_path

    scenario = Path(str(shipped_path("sakae")))  # the scenario the recorded team played (its refuges too)
    env = FireEnv(load_map(maps_dir / "sakae", scenario), profile="fire-era",
                  perception_config=read_map_config(maps_dir / "sakae").perception, team="radio", steps=5)
    view, _ = env.reset(seed=0)
    team = env.team(make_strategy("extinguish_nearest_to_me"))
    while not team.starts:
        view, *_ = env.step(team.commands(view, env.brigade_areas()))
    assert sorted(a for _, a in team.starts) == sorted(int(a) for a in env.city.scenario.fire_brigades)
    ids = team.map.static.building_ids
    sim = {a: frozenset(ids[team.map.sectors(team.starts)[b]].tolist()) for b, a in team.starts}

    world = WorldModel.from_connect_ok(sakae_team_ok)
    brigade = Brigade(sakae_team_ok.agent_id, world, make_strategy("extinguish_nearest_to_me"),
                      team=world.fire_brigade_ids())
    brigade.decide(world.config.ignore_until)
    live_ids = brigade.map.static.building_ids
    live = {a: frozenset(live_ids[brigade.map.sectors(brigade.team_starts)[b]].tolist())
            for b, a in brigade.team_starts}
    assert len(sim) == 12 and live == sim


def test_a_quiet_team_keeps_the_heavy_buildings_wet_and_a_fire_there_goes_out_the_step_it_lights(
        fire_era_map, map_config, fire_era_scenario, kernel_seed_2_buildings) -> None:
    """Rule 6 in sim_lite, on the buildings of live kernel seed 2: once the initial fires are out and the city
    is quiet, the radio team pours water on the heavy buildings, the water stays there, and an ignition of
    such a building is cooled at once (code 5); lit before any wetting, the same building burns."""
    from sim_lite.gml import with_floors_and_codes
    from sim_lite.team import tactical_map

    city = with_floors_and_codes(fire_era_map, *kernel_seed_2_buildings, source="kernel seed 2")
    env = fire_era_env(city, map_config, fire_era_scenario, "radio", steps=150)
    tm = tactical_map(city, env.graph, env.perception_config, env.config)
    heavy = tm.kept_wet((), -1)
    assert {int(city.building_ids[b]) for b in heavy} >= {959, 249}
    b959 = int(np.flatnonzero(city.building_ids == 959)[0])

    view, _ = env.reset(seed=2)
    env.ignite_next([b959])
    env.step([])
    assert on_fire(env.fire.fieryness[b959 : b959 + 1])[0]  # dry, it lights and burns (the truth, not a view)

    view, _ = env.reset(seed=2)
    team = env.team(make_strategy("extinguish_nearest_to_me"))
    for _ in range(120):
        view, *_ = env.step(team.commands(view, env.brigade_areas()))
    assert not on_fire(env.fire.fieryness).any()
    unburnt = heavy[env.fire.fieryness[heavy] <= 4]  # the initial fire 254 is heavy too, and was put out
    assert b959 in unburnt and len(unburnt) >= 2
    held = env.fire.water[unburnt]
    assert (held > 0).all() and (env.fire.fieryness[unburnt] == 4).all()  # wet: water-damaged, never burnt
    assert held.sum() <= sum(tm.wet_quota(b) for b in unburnt)
    env.ignite_next([b959])
    env.step(team.commands(view, env.brigade_areas()))
    assert env.fire.fieryness[b959] == 5  # lit and cooled within the step: put out, minor damage
