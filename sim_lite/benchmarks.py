"""Benchmark families: scenarios where the choice of fire-fighting rule decides the outcome.

**contested** (the seed's Fig. 4: *nearest to civilian* saves the civilian while half the city burns). Every
case of a family is a city with

- several civilians (`ContestedFamily.civilians`, within 5–30) in distinct ordinary buildings spread over the
  city;
- more fire than the brigades can hold: waves of staged ignitions (`waves` waves `wave_gap` steps apart, each
  of `fires_per_wave` wooden buildings; each fire next to a random civilian with chance `near_civilian`,
  otherwise far from the fires already chosen), plus random ignitions at the world profile's rate
  (`random_lambda`);
- the kernel's tank, extinguish range and refill rules (`agent.fireview.FireConfig`, or the map's config);
- `n_brigades` brigades on random roads, calibrated per family (`calibrate_brigades`) so that the best fixed
  rule keeps only 40–80 % of the building term √B (it loses 20–60 %).

Generated cities (`kind == "generated"`) are new per case; real maps (`test`, `sakae`) keep the city and draw
the placement per case. Cases come in two disjoint splits drawn from different seed namespaces: ``tuning``
(for calibration, headroom, policy search and choosing a shipped table) and ``heldout`` (for the reported
results). Everything is reproducible from (family, split, case index).
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from agent.fireview import FireConfig
from sim_lite.city import BUILDING, City
from sim_lite.env import PROFILES as ENV_PROFILES
from sim_lite.env import EpisodeResult, FireEnv, read_map_config, run_episode
from sim_lite.fire import cached_fire_model
from sim_lite.ignition import IgnitionParams
from sim_lite.procgen import CityOptions, generate_city

# Seed namespaces of the case splits (disjoint by construction): training episodes, tuning (calibration,
# headroom, choosing a table) and held-out (reported results).
SPLITS = {"tuning": 7101, "heldout": 7102, "training": 7103}
# Random ignitions per building and step in the fire-era world: sakae-fire-era's ignition.random.lambda (0.09)
# over Sakae's 626 buildings. A profile's λ for a city is this rate times the city's building count, so a small
# city sees as many random fires per building as Sakae does.
FIRE_ERA_LAMBDA_PER_BUILDING = 0.09 / 626
# Random-ignition rate per world profile the env knows: none at HEAD (λ 1e-6), the fire-era rate otherwise.
PROFILE_LAMBDA = {p: (0.0 if p == "head" else FIRE_ERA_LAMBDA_PER_BUILDING) for p in ENV_PROFILES}
# The benchmark's default world: fire hurts civilians (so the civilian term depends on the fire fighting).
DEFAULT_PROFILE = "paper" if "paper" in ENV_PROFILES else "fire_era"
# The README's benchmark figures were measured with the whole world in view; "los" (the env's line of sight)
# is a named option until they are measured again.
DEFAULT_PERCEPTION = "omniscient"


@dataclass(frozen=True)
class ContestedFamily:
    name: str
    kind: str  # "generated" (a new city per case) or "map" (an RCRS map directory named `map_name`)
    n_brigades: int  # calibrated with `calibrate_brigades` (see BRIGADE_CALIBRATION in the README)
    civilians: tuple[int, int]  # inclusive range, within 5–30
    waves: int
    fires_per_wave: tuple[int, int]
    wave_gap: int  # steps between waves; wave 0 is lit at reset
    near_civilian: float = 0.5  # chance that a staged fire starts next to a civilian
    blocks: tuple[tuple[int, int], ...] = ((3, 3),)  # generated cities: block grids, one drawn per case
    map_name: str = ""
    steps: int = 300


@dataclass(eq=False)
class ContestedCase:
    family: str
    split: str
    index: int
    seed: int  # the episode seed (fire noise, random ignitions)
    city: City
    civilians: tuple[int, ...]  # building indices
    brigade_roads: tuple[int, ...]  # road indices
    ignite_at: dict[int, tuple[int, ...]]  # step -> building indices lit just before it (0: at reset)
    fire_config: FireConfig
    random_lambda: float
    steps: int
    profile: str
    perception: str = DEFAULT_PERCEPTION


def generated_city_options(blocks: tuple[int, int]) -> CityOptions:
    """The training lessons' city mix (mostly 1-floor, the GIS's material mix) on a block grid."""
    return CityOptions(blocks=blocks, lots_per_block=3, rows_per_block=2, floors=(1, 2), floor_probs=(0.8, 0.2),
                       materials=(0, 1, 2), material_probs=(0.75, 0.20, 0.05), n_refuges=1, n_hydrants=2,
                       n_fires=0, n_civilians=0, n_brigades=0)


FAMILIES: dict[str, ContestedFamily] = {
    f.name: f for f in (
        ContestedFamily("contested-city", "generated", n_brigades=1, civilians=(5, 15), waves=4,
                        fires_per_wave=(1, 2), wave_gap=20, blocks=((3, 3), (4, 3), (4, 4))),
        ContestedFamily("contested-town", "generated", n_brigades=3, civilians=(15, 30), waves=5,
                        fires_per_wave=(2, 3), wave_gap=20, blocks=((5, 5), (6, 5), (6, 6))),
        ContestedFamily("contested-test", "map", n_brigades=1, civilians=(5, 10), waves=6, fires_per_wave=(2, 3),
                        wave_gap=10, map_name="test"),
        ContestedFamily("contested-sakae", "map", n_brigades=3, civilians=(15, 30), waves=5,
                        fires_per_wave=(2, 3), wave_gap=20, map_name="sakae"),
    )
}


def family(name: str | ContestedFamily) -> ContestedFamily:
    """A family by name (a `ContestedFamily` passes through, for variants built with `dataclasses.replace`)."""
    if isinstance(name, ContestedFamily):
        return name
    try:
        return FAMILIES[name]
    except KeyError:
        raise ValueError(f"unknown contested family {name!r}; known: {', '.join(FAMILIES)}") from None


_MAPS: dict[Path, City] = {}


def _map_city(map_dir: Path) -> City:
    from sim_lite.gml import load_map

    key = Path(map_dir).resolve()
    if key not in _MAPS:
        _MAPS[key] = load_map(key)
    return _MAPS[key]


def _spread_fire(xy: np.ndarray, pool: np.ndarray, lit: list[int], rng: np.random.Generator) -> int:
    """A pool building far from those already lit: a random one of the 3 farthest (any, if none lit yet)."""
    if not lit:
        return int(rng.choice(pool))
    d = np.min(np.linalg.norm(xy[pool][:, None, :] - xy[lit][None, :, :], axis=2), axis=1)
    return int(rng.choice(pool[np.argsort(-d, kind="stable")[:3]]))


def _next_to(xy: np.ndarray, centre: int, pool: np.ndarray, rng: np.random.Generator) -> int:
    d = np.linalg.norm(xy[pool] - xy[centre], axis=1)
    return int(rng.choice(pool[np.argsort(d, kind="stable")[:3]]))


def draw_placement(fam: ContestedFamily, city: City, rng: np.random.Generator,
                   n_brigades: int) -> tuple[tuple[int, ...], tuple[int, ...], dict[int, tuple[int, ...]]]:
    """(civilian buildings, brigade roads, staged ignitions) of one case on `city`."""
    xy = city.building_xy
    ordinary = np.flatnonzero(city.building_urn == BUILDING)
    n_civ = min(int(rng.integers(fam.civilians[0], fam.civilians[1] + 1)), max(1, ordinary.size // 3))
    civilians = [int(b) for b in rng.choice(ordinary, size=n_civ, replace=False)]
    wooden = ordinary[(city.code[ordinary] == 0) & ~np.isin(ordinary, civilians)]
    pool = wooden if wooden.size >= 4 else ordinary[~np.isin(ordinary, civilians)]
    lit: list[int] = []
    ignite_at: dict[int, tuple[int, ...]] = {}
    for w in range(fam.waves):
        wave = []
        for _ in range(int(rng.integers(fam.fires_per_wave[0], fam.fires_per_wave[1] + 1))):
            free = pool[~np.isin(pool, lit)]
            if free.size == 0:
                break
            if rng.random() < fam.near_civilian:
                b = _next_to(xy, int(rng.choice(civilians)), free, rng)
            else:
                b = _spread_fire(xy, free, lit, rng)
            lit.append(b)
            wave.append(b)
        if wave:
            ignite_at[w * fam.wave_gap] = tuple(wave)
    roads = rng.choice(len(city.road_ids), size=n_brigades, replace=True)
    return tuple(civilians), tuple(int(r) for r in roads), ignite_at


def make_cases(name: str | ContestedFamily, split: str, count: int, first: int = 0, *, maps_dir: Path | None = None,
               profile: str = DEFAULT_PROFILE, n_brigades: int | None = None,
               perception: str = DEFAULT_PERCEPTION) -> list[ContestedCase]:
    """Cases `first` … `first + count − 1` of a family's split."""
    fam = family(name)
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; known: {', '.join(SPLITS)}")
    if profile not in PROFILE_LAMBDA:
        raise ValueError(f"unknown profile {profile!r}; known: {', '.join(PROFILE_LAMBDA)}")
    brigades = fam.n_brigades if n_brigades is None else int(n_brigades)
    tag = zlib.crc32(fam.name.encode())
    out = []
    for k in range(first, first + count):
        rng = np.random.default_rng([SPLITS[split], tag, k])
        if fam.kind == "generated":
            blocks = fam.blocks[int(rng.integers(len(fam.blocks)))]
            city = generate_city(rng, generated_city_options(blocks))
            city.name = f"{fam.name}-{split}-{k}"
            config, steps = FireConfig(), fam.steps
        else:
            if maps_dir is None:
                raise ValueError(f"family {fam.name} needs the folder holding the {fam.map_name}/ map (maps_dir)")
            map_dir = Path(maps_dir) / fam.map_name
            city = _map_city(map_dir)
            cfg = read_map_config(map_dir)
            config, steps = cfg.fire_config, min(fam.steps, cfg.timesteps)
        civilians, roads, ignite_at = draw_placement(fam, city, rng, brigades)
        lam = PROFILE_LAMBDA[profile] * city.n_buildings
        out.append(ContestedCase(fam.name, split, k, int(rng.integers(0, 2**31 - 1)), city, civilians, roads,
                                 ignite_at, config, lam, steps, profile, perception))
    return out




def case_env(case: ContestedCase) -> FireEnv:
    """The env of a case; the case's placement goes to the env, the City is not changed (cases share it)."""
    city = case.city
    scenario = replace(
        city.scenario, fires=(), civilians=tuple(int(city.building_ids[c]) for c in case.civilians),
        fire_brigades=tuple(int(city.road_ids[r]) for r in case.brigade_roads), ambulance_teams=(),
        police_forces=())
    return FireEnv(city, scenario=scenario, n_brigades=len(case.brigade_roads), profile=case.profile,
                   fire_config=case.fire_config, perception=case.perception,
                   steps=case.steps, ignition=IgnitionParams(random_lambda=case.random_lambda),
                   ignite_at=case.ignite_at, early_termination=False, fire_factory=cached_fire_model)


def run_case(case: ContestedCase, strategy: Any, env: FireEnv | None = None) -> EpisodeResult:
    """One episode of `strategy` (anything with ``choose(view, me)``) on a case, from the case's seed."""
    return run_episode(env or case_env(case), strategy, case.seed)


def building_term(result: EpisodeResult) -> float:
    return float(result.score["building_term"])


__all__ = ["FAMILIES", "SPLITS", "ContestedCase", "ContestedFamily", "building_term", "case_env", "family",
           "make_cases", "run_case"]
