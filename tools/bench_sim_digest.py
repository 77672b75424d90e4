"""A digest of every step of many sim_lite episodes: a speed change must leave it as it was.

`firebrigade bench sim --digest` plays a fixed set of episodes and hashes, per step, the env's info (reward
parts, score, fieryness counts, extinguish and water figures), every brigade's command, position and water,
and the team's view of the buildings (fieryness, temperature, last seen). Run it before and after a change
meant to make episodes faster: equal digests mean no decision and no perception changed on these episodes.

Cases: the bench's own test-map episode (two brigades, fires at 953 and 940, `adf`) with the omniscient view
and with line of sight; the test map in the fire-era world (random ignitions, four brigades, walking
civilians, several strategies) by line of sight, with the shared team and with the radio team; short Sakae fire-era episodes by line of sight (many
brigades, perception over several grid cells; one unless asked for more).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

TEST_FIRES = (953, 940)
FIRE_ERA_STRATEGIES = ("extinguish_nearest_to_me", "extinguish_easiest", "adf")


@dataclasses.dataclass(frozen=True)
class Case:
    name: str
    make_env: Callable[[], Any]
    strategy: str
    seeds: tuple[int, ...]


def _cases(maps: Path, seeds: int, sakae_steps: int, sakae_seeds: int = 1) -> list[Case]:
    from sim_lite.env import FireEnv, read_map_config
    from sim_lite.fire import FireParams
    from sim_lite.gml import load_map

    test = load_map(maps / "test")
    params = FireParams.from_config(maps / "test" / "config")
    cfg = read_map_config(maps / "test")
    two_fires = dataclasses.replace(test, scenario=dataclasses.replace(test.scenario, fires=TEST_FIRES))
    one_fire = dataclasses.replace(test, scenario=dataclasses.replace(test.scenario, fires=TEST_FIRES[:1]))
    out = []
    for mode in ("omniscient", "los"):
        out.append(Case(f"test 2 fires adf {mode}", lambda mode=mode: FireEnv(
            two_fires, n_brigades=2, params=params, steps=300, early_termination=False, perception=mode,
            perception_config=cfg.perception), "adf", tuple(range(seeds))))
    for team in ("shared", "radio"):
        for strategy in FIRE_ERA_STRATEGIES:
            out.append(Case(f"test fire-era {strategy} los {team}", lambda team=team: FireEnv(
                one_fire, n_brigades=4, profile="fire-era", params=params, fire_config=cfg.fire_config, steps=300,
                civilians_walk=True, perception="los", perception_config=cfg.perception, team=team), strategy,
                tuple(range(100, 100 + max(1, seeds // 2)))))
    era = maps / "sakae-fire-era"
    scenario = era / "map" / "scenario.xml"
    if sakae_steps > 0 and scenario.is_file():
        era_cfg = read_map_config(era)
        city = load_map(era, scenario)
        era_params = FireParams.from_config(era / "config")
        out.append(Case("sakae fire-era adf los", lambda: FireEnv(
            city, profile="fire-era", params=era_params, fire_config=era_cfg.fire_config, steps=sakae_steps,
            early_termination=False, perception="los", perception_config=era_cfg.perception), "adf",
            tuple(range(1, 1 + max(1, sakae_seeds)))))
    return out


def _step_record(env: Any, commands: list, info: dict[str, Any]) -> bytes:
    view = env.last_view
    parts = [
        json.dumps(info, sort_keys=True, default=repr).encode(),
        repr(commands).encode(),
        view.brigade_xy.tobytes(), view.brigade_water.tobytes(),
        np.ascontiguousarray(view.fieryness).tobytes(), np.ascontiguousarray(view.temperature).tobytes(),
    ]
    if view.last_seen is not None:
        parts.append(np.ascontiguousarray(view.last_seen).tobytes())
    return b"\0".join(parts)


def episode_digests(maps: Path, seeds: int = 6, sakae_steps: int = 60, only: str | None = None,
                    sakae_seeds: int = 1) -> dict[str, str]:
    """{case name: sha256 over every step of every seed} and "all" over the cases, in order; `only`: the cases
    whose name contains it; `sakae_seeds`: episodes of the Sakae case (seeds 1, 2, ...)."""
    from agent.decision.strategies import make_strategy

    total = hashlib.sha256()
    out: dict[str, str] = {}
    for case in _cases(maps, seeds, sakae_steps, sakae_seeds):
        if only is not None and only not in case.name:
            continue
        env = case.make_env()
        h = hashlib.sha256()
        for seed in case.seeds:
            strategy = make_strategy(case.strategy)
            view, _ = env.reset(seed=seed)
            team = env.team(strategy)
            done = False
            while not done:
                commands = team.commands(view, env.brigade_areas())
                view, _, terminated, truncated, info = env.step(commands)
                h.update(_step_record(env, commands, info))
                done = terminated or truncated
        out[case.name] = h.hexdigest()
        total.update(out[case.name].encode())
    out["all"] = total.hexdigest()
    return out
