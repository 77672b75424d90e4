"""The episode API: determinism, kernel timing, reward / score / info, termination, a full test-map episode."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from env_cities import line_city

from agent.decision.reward import step_reward
from agent.decision.strategies import make_strategy
from agent.fireview import BURNT_OUT, FireConfig, on_fire
from sim_lite.env import FireEnv, read_map_config, run_episode
from sim_lite.ignition import IgnitionParams
from sim_lite.procgen import generate_city
from sim_lite.score import Scorer


@pytest.fixture(scope="module")
def test_map(maps_dir):
    from sim_lite.gml import load_map

    return load_map(maps_dir / "test")


def world_env(city, **kw) -> FireEnv:
    """These tests check the env against the true world: the omniscient view, and random ignitions only where a
    test asks for them (the default profile's rate would light fires of its own). Perception and profiles
    have their own tests (test_perception, test_world_profile)."""
    kw.setdefault("perception", "omniscient")
    kw.setdefault("ignition", IgnitionParams())
    return FireEnv(city, **kw)


def fire_era_like(city, fires=(953, 940), brigades=None):
    """The test map with fire-era-like initial fires (the HEAD scenario has none)."""
    scen = city.scenario
    return dataclasses.replace(
        city, scenario=dataclasses.replace(scen, fires=fires, fire_brigades=brigades or scen.fire_brigades)
    )


def trajectory(env: FireEnv, seed: int, strategy: str = "extinguish_nearest_to_me") -> list:
    res = run_episode(env, make_strategy(strategy), seed=seed, history=True)
    return [(h["time"], h["fieryness_counts"], h["reward_parts"]["total"], h["legacy"]) for h in res.history]


def test_same_seed_same_episode(test_map) -> None:
    city = fire_era_like(test_map)
    env = world_env(city, n_brigades=3, ignition=IgnitionParams(random_lambda=0.2), steps=120)
    a = trajectory(env, 11)
    b = trajectory(world_env(city, n_brigades=3, ignition=IgnitionParams(random_lambda=0.2), steps=120), 11)
    assert a == b and len(a) == 120
    assert trajectory(env, 11) == a  # the same env, reset again


def test_reward_info_and_scores_match_their_definitions(test_map) -> None:
    city = fire_era_like(test_map)
    env = world_env(city, n_brigades=2, early_termination=False, steps=40)
    view, info = env.reset(seed=3)
    scorer = Scorer(city.ground_area * city.floors, city.importance)
    assert view.time == 0 and info["time"] == 0
    team = env.team(make_strategy("extinguish_nearest_to_me"))
    truncated = False
    water_before = view.brigade_water.copy()
    while not truncated:
        view, reward, terminated, truncated, info = env.step(team.commands(view, env.brigade_areas()))
        assert not terminated
        assert reward == step_reward(view).total
        assert info["reward_parts"] == step_reward(view).to_json()
        s = scorer.score(view.fieryness, view.civilian_hp)
        assert info["legacy"] == pytest.approx(s.legacy) and info["rsl21"] == pytest.approx(s.rsl21)
        assert info["fieryness_counts"] == np.bincount(view.fieryness, minlength=9).tolist()
        assert info["extinguish_accepted"] <= info["extinguish_sent"] <= 2
        assert info["water_used"] <= 2 * env.config.max_water_per_step
        if view.time < 3:
            assert info["extinguish_sent"] == 0  # kernel.agents.ignoreuntil
        spent = water_before - view.brigade_water
        assert spent.sum() <= info["water_used"]  # refill can only add
        water_before = view.brigade_water.copy()
    assert view.time == 40


def test_full_fire_era_episode_on_the_test_map(test_map) -> None:
    """Two initial fires, two brigades, random ignitions: brigades save buildings compared with a free burn."""
    city = fire_era_like(test_map)
    ign = IgnitionParams(random_lambda=0.02)
    burnt = {}
    for n in (0, 2):
        env = world_env(city, n_brigades=n, ignition=ign)
        results = [run_episode(env, make_strategy("adf"), seed=s) for s in range(3)]
        for r in results:
            assert r.steps == 300 and not r.terminated  # λ > 0: fire can always start again
            assert 0 <= r.legacy <= 6 and 0 <= r.rsl21 <= 5
            assert sum(r.fieryness_counts) == city.n_buildings
        burnt[n] = np.mean([r.fieryness_counts[BURNT_OUT] for r in results])
        if n:
            assert all(r.extinguish_accepted > 0 and r.water_used > 0 for r in results)
    assert burnt[2] < burnt[0]


def test_terminates_when_the_fire_is_out_and_projects_the_final_score(test_map) -> None:
    env = world_env(fire_era_like(test_map, fires=(254,)), n_brigades=2)
    res = run_episode(env, make_strategy("adf"), seed=0, history=True)
    assert res.terminated and res.steps < 300
    last = res.history[-1]
    assert "final" in last and last["final"]["time"] == 300
    view = env.last_view
    assert not on_fire(view.fieryness).any()
    # civilians hurt in the fire keep losing HP until 300: the projected score cannot be above the current one
    assert res.legacy <= last["legacy"] + 1e-9
    assert res.reward_rest <= 0


def test_truncates_at_steps_without_fire_events(test_map) -> None:
    env = world_env(test_map, n_brigades=1, steps=7, early_termination=False)
    env.reset(seed=0)
    for t in range(1, 8):
        _, reward, terminated, truncated, info = env.step([None])
        assert (terminated, truncated) == (False, t == 7)
        assert reward == 0.0 and info["fieryness_counts"][0] == test_map.n_buildings


def test_no_fire_and_no_ignitions_terminates_at_once(test_map) -> None:
    env = world_env(test_map, n_brigades=1)
    env.reset(seed=0)
    _, _, terminated, truncated, info = env.step([None])
    assert terminated and not truncated and info["final"]["legacy"] == pytest.approx(6.0)


def test_random_ignitions_burn_from_the_next_step() -> None:
    city = line_city(n_roads=12, building_at=tuple(range(0, 12, 3)))
    env = world_env(city, n_brigades=0, ignition=IgnitionParams(random_lambda=5.0), early_termination=False, steps=5)
    view, _ = env.reset(seed=2)
    flagged = set()
    for _ in range(5):
        before = set(np.flatnonzero(view.fieryness != 0).tolist())
        pending = set(env._pending.tolist())
        view, *_ = env.step([])
        lit = set(np.flatnonzero(view.fieryness != 0).tolist()) - before
        assert lit <= pending  # nothing lights in the step it is flagged
        flagged |= pending
    assert flagged  # λ = 5 per step flags buildings at once
    assert len(env._ignition._order) == city.n_buildings


def test_ignition_draws_each_building_once_at_rate_lambda() -> None:
    from sim_lite.ignition import Ignition

    city = generate_city(np.random.default_rng(1), blocks=(6, 6), lots_per_block=4)
    ign = Ignition(city, IgnitionParams(random_lambda=0.5), np.random.default_rng(3))
    got = [ign.flags(t, np.zeros(city.n_buildings, dtype=np.int64)) for t in range(1, 401)]
    flat = np.concatenate(got)
    assert len(flat) == len(set(flat.tolist()))
    assert len(flat) == pytest.approx(200, abs=45)  # Poisson(0.5) × 400 steps


def test_gas_station_explodes_once_when_heating() -> None:
    from sim_lite.city import GAS_STATION
    from sim_lite.ignition import Ignition

    city = line_city(n_roads=20, building_at=(0, 4, 5, 9, 10, 15))
    urn = city.building_urn.copy()
    urn[2] = GAS_STATION  # the building above road 5, centre x = 55000
    city = dataclasses.replace(city, building_urn=urn)
    ign = Ignition(city, IgnitionParams(), np.random.default_rng(0))
    f = np.zeros(city.n_buildings, dtype=np.int64)
    assert ign.flags(1, f).size == 0
    f[2] = 1
    hit = ign.flags(2, f)
    # boxes within the 50 m half-side square around x = 55000: roads 0..10 → buildings at 0, 4, 5, 9, 10
    assert hit.tolist() == [0, 1, 2, 3, 4]
    assert ign.flags(3, f).size == 0  # once per gas station


def test_brigades_beyond_the_scenario_are_placed_on_roads_deterministically(test_map) -> None:
    env = world_env(test_map, n_brigades=4)
    v1, _ = env.reset(seed=5)
    v2, _ = env.reset(seed=5)
    assert len(v1.brigade_ids) == 4 and np.array_equal(v1.brigade_xy, v2.brigade_xy)
    assert (np.diff(v1.brigade_ids) > 0).all()
    assert (v1.brigade_water == env.config.tank_maximum).all()


def test_env_on_a_generated_city_with_map_config(maps_dir) -> None:
    cfg = read_map_config(maps_dir / "sakae-fire-era")
    assert cfg.fire_config == FireConfig(60000, 12000, 140000, 10000, 7000)
    assert cfg.random_lambda == pytest.approx(0.09) and cfg.legacy_score and cfg.timesteps == 300
    city = generate_city(np.random.default_rng(4), blocks=(2, 2), n_brigades=2, n_fires=2)
    env = world_env(city, fire_config=cfg.fire_config, steps=60)
    res = run_episode(env, make_strategy("extinguish_easiest"), seed=1)
    assert res.steps <= 60 and res.extinguish_accepted > 0


def test_staged_ignitions_light_just_before_their_step_and_hold_termination(test_map) -> None:
    b953, b940 = test_map.building_index(953), test_map.building_index(940)
    env = world_env(test_map, n_brigades=0, ignite_at={0: [b953], 20: [b940]})
    view, _ = env.reset(seed=1)
    assert view.fieryness[b953] != 0 and view.fieryness[b940] == 0
    for t in range(1, 21):
        view, _, terminated, _, _ = env.step([])
        assert not terminated
        assert (view.fieryness[b940] != 0) == (t >= 20)
    env.ignite_next([test_map.building_index(254)])
    view, *_ = env.step([])
    assert view.fieryness[test_map.building_index(254)] != 0
    with pytest.raises(ValueError):
        env.ignite_next([test_map.n_buildings])


def test_undamaged_civilians_walk_to_a_refuge_when_asked(test_map) -> None:
    # civilians start in building 254; the refuges are 298 and 255; no fire
    env = world_env(test_map, n_brigades=0, civilians_walk=True, early_termination=False, steps=100)
    view, _ = env.reset(seed=0)
    start = view.civilian_xy.copy()
    refuges = {test_map.building_index(r) for r in test_map.scenario.refuges}
    for _ in range(100):
        view, *_ = env.step([])
    assert not np.array_equal(view.civilian_xy, start)
    assert set(view.civilian_building.tolist()) <= refuges and env.civilians.in_refuge.all()
    # hurt civilians stay put: those hurt in their burning start building at step 1 never leave it
    env = world_env(fire_era_like(test_map, fires=(254,)), n_brigades=0, civilians_walk=True, steps=6,
                  early_termination=False)
    env.reset(seed=0)
    view, *_ = env.step([])
    hurt = view.civilian_damage > 0
    assert hurt.any() and not hurt.all()  # 70 % per step: with 5 civilians, seed 0 gives a mix
    for _ in range(5):
        view, *_ = env.step([])
    b254 = test_map.building_index(254)
    assert (view.civilian_building[hurt] == b254).all()
    assert (view.civilian_building[~hurt] != b254).any()  # some unhurt ones got out (slow walkers may not)


def test_optional_earthquake_hurts_and_buries_at_step_2(test_map) -> None:
    env = world_env(test_map, n_brigades=0, collapse=True, early_termination=False, steps=3)
    env.reset(seed=3)
    env.step([])
    assert (env.civilians.d == 0).all()  # the collapse simulator acts at t = 1, misc applies it at t = 2
    env.step([])
    broken = int(env._brokenness[test_map.building_index(254)])
    assert broken > 50  # seed 3 collapses the civilians' wooden building to degree "all"
    assert (env.civilians.buriedness == 60).all()  # wood, all: bury rate 1, value 60
    assert (env.civilians.d[:, 1] > 0).all() and (env.civilians.hp < 10000).all()
    off = world_env(test_map, n_brigades=0, early_termination=False, steps=3)
    off.reset(seed=3)
    off.step([])
    off.step([])
    assert (off.civilians.d == 0).all()  # default: no earthquake


def test_a_scenario_whose_refuges_the_city_lacks_is_refused(test_map) -> None:
    """`scenario=` brings fires, civilians and brigade starts; refuges, hydrants and gas stations are built when
    the map is loaded with its scenario. One naming others would be played without them, so it is refused."""
    scen = test_map.scenario
    assert 960 not in scen.refuges and 960 in test_map.building_ids.tolist()  # the fire-era scenario's refuge
    FireEnv(test_map, scenario=dataclasses.replace(scen, fires=(953,)))  # the city's own places: accepted
    with pytest.raises(ValueError, match=r"refuges the city does not have \(960\).*load_map"):
        FireEnv(test_map, scenario=dataclasses.replace(scen, refuges=(*scen.refuges, 960)))
    with pytest.raises(ValueError, match=r"hydrants the city does not have"):
        FireEnv(dataclasses.replace(test_map, scenario=dataclasses.replace(scen, hydrants=(int(test_map.road_ids[0]),))))
