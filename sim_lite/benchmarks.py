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
the placement per case.

**contested-kinds** (`kind == "kinds"`, `KindsLayout`) is built from the decision features instead: one fixed
city (all wood, 1 floor, with 2-floor districts that two brigades hold only if both fight them at once: the
centre and four zones around it, each holding civilians), no random ignitions, and two kinds of case drawn
½/½. *centre*: a 2-floor fire at the centre and a 1-floor fire nearer to the civilians but beyond the
civilian-distance feature's far edge (state: distance from civilian HIGH), so *nearest to civilian* sends a
brigade to the small fire and the big one escapes. *civilians*: a 2-floor fire next to civilians (distance
from civilian MEDIUM) and a 1-floor fire nearer the centre, so *nearest to centre* and *nearest to me* split
the brigades and the fire by the civilians escapes. The best rule differs by kind, and the state tells the
kinds apart, so the best policy (`nearest to civilian` where a fire is near civilians, `nearest to centre`
elsewhere) beats every single rule; only positions within the template, the small fire's delay and the fire
noise change between cases. Cases come in two disjoint splits drawn from different seed namespaces: ``tuning``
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
from sim_lite.city import BUILDING, REFUGE, City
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
class KindsLayout:
    """The fixed city and the two kinds of case of a `kind == "kinds"` family. Distances are fractions of the
    bounding-box diagonal of the building *centres*, 0.94 of the features' extent (over building outlines) in
    the default city: 0.12 here is 0.113 there, beyond the civilian-distance feature's far edge 0.10."""

    blocks: tuple[int, int] = (5, 4)
    city_seed: int = 1
    centre_r: float = 0.10  # 2-floor district around the centre
    zone_d: float = 0.20  # the four 2-floor civilian zones sit this far from the centre, along the diagonals
    zone_r: float = 0.08
    civilians_per_zone: int = 2  # in the zone's outer half, one per building
    far_from_civilians: float = 0.12  # the centre kind's fires start beyond this (the feature's far edge: 0.10)
    small_fire_at: tuple[int, int] = (0, 3)  # the 1-floor fire's ignition step, inclusive
    refuge_d: float = 0.25  # the refuge is the building nearest this distance from the centre
    start_roads: int = 6  # brigades start on roads among this many nearest the centre
    # Where the city comes from: "generated" (an all-wood 1-floor city from `blocks` and `city_seed`) or the
    # name of an RCRS map folder (its own buildings and roads; test and Sakae are all-wood 1-floor too), whose
    # centre and zones the layout raises to 2 floors the same way.
    base: str = "generated"
    # Generated base only: a new city per case (its seed and block grid drawn from the case's seed, so tuning,
    # held-out and training cases play disjoint cities); `blocks` is then ignored for `city_blocks`.
    city_per_case: bool = False
    city_blocks: tuple[tuple[int, int], ...] = ((5, 4),)
    # The big fire of the (centre, civilians) kind: this many 2-floor buildings lit together (the chosen one
    # and its nearest free 2-floor neighbours). Where one brigade holds a single 2-floor fire too often (the
    # test map's small buildings, Sakae's 140 m³ tank) a pair of them makes a lone brigade lose it.
    big_fire_buildings: tuple[int, int] = (1, 1)
    # Share of *civilians* cases. ½ draws the kind as contested-kinds always did; more of them makes every
    # rule that fails there (*nearest to me*, *centre*, *adf*) lose more √B (the family's calibration lever,
    # since the brigade count is fixed at the two the big fire needs).
    civilians_share: float = 0.5
    # Civilians kind: 0 starts the brigades next to the centre (the small fire the 1-floor one nearest to it);
    # > 0 starts them this far (fraction of the extent) from the big fire towards the centre, the small fire
    # nearest to them there. On a large map (Sakae: 0.2 of the extent is 350 m, 9 steps) a fire by the
    # civilians would otherwise be lost before any brigade could reach it, whatever the rule.
    start_from_big: float = 0.0
    # Civilians kind, with `start_from_big`: > 0 lights the small fire on the far side of the brigades' start,
    # this share of the big fire's distance from it (< 1: still the nearer fire). A brigade strong enough to
    # put out a small fire at hand in one step (Sakae's tank) then walks away from the big one and back.
    small_fire_beyond: float = 0.0
    # Small fires of the (centre, civilians) kind: beyond the first, the 1-floor buildings nearest to it. Two
    # in the civilians kind draw both brigades of a rule that prefers them away from the big fire.
    small_fires: tuple[int, int] = (1, 1)


KINDS = ("centre", "civilians")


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
    layout: KindsLayout | None = None  # kind == "kinds" only
    random_ignitions: bool = True  # at the world profile's rate; off where only the staged fires should decide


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
    situation: str = ""  # kind == "kinds": which kind of case (`KINDS`)


def generated_city_options(blocks: tuple[int, int]) -> CityOptions:
    """The training lessons' city mix (mostly 1-floor, the GIS's material mix) on a block grid."""
    return CityOptions(blocks=blocks, lots_per_block=3, rows_per_block=2, floors=(1, 2), floor_probs=(0.8, 0.2),
                       materials=(0, 1, 2), material_probs=(0.75, 0.20, 0.05), n_refuges=1, n_hydrants=2,
                       n_fires=0, n_civilians=0, n_brigades=0)


_KINDS_FIRES = dict(civilians=(8, 8), waves=1, fires_per_wave=(2, 2), wave_gap=0, random_ignitions=False)

# The benchmark's families (`firebrigade evaluate --benchmark contested` plays these by default).
FAMILIES: dict[str, ContestedFamily] = {
    f.name: f for f in (
        ContestedFamily("contested-test", "map", n_brigades=1, civilians=(5, 10), waves=6, fires_per_wave=(2, 3),
                        wave_gap=10, map_name="test"),
        ContestedFamily("contested-sakae", "map", n_brigades=3, civilians=(15, 30), waves=5,
                        fires_per_wave=(2, 3), wave_gap=20, map_name="sakae"),
        ContestedFamily("contested-kinds", "kinds", n_brigades=2, steps=200, layout=KindsLayout(), **_KINDS_FIRES),
        # The kinds recipe on a new generated city per case; it replaces contested-city and contested-town.
        ContestedFamily("contested-kinds-cities", "kinds", n_brigades=2, steps=200, **_KINDS_FIRES,
                        layout=KindsLayout(city_per_case=True, city_blocks=((5, 4), (6, 4), (5, 5)),
                                           civilians_share=2 / 3)),
    )
}
# Families replaced by a better one on the same kind of city (the README's contested section says which);
# still playable by name, so earlier figures can be reproduced.
RETIRED: dict[str, ContestedFamily] = {
    f.name: f for f in (
        ContestedFamily("contested-city", "generated", n_brigades=1, civilians=(5, 15), waves=4,
                        fires_per_wave=(1, 2), wave_gap=20, blocks=((3, 3), (4, 3), (4, 4))),
        ContestedFamily("contested-town", "generated", n_brigades=3, civilians=(15, 30), waves=5,
                        fires_per_wave=(2, 3), wave_gap=20, blocks=((5, 5), (6, 5), (6, 6))),
    )
}
# The kinds recipe on the real maps, measured and left out of the benchmark (no headroom that carries; the
# README's contested section has the figures); playable by name.
TRIALS: dict[str, ContestedFamily] = {
    f.name: f for f in (
        # 37 buildings within 190 m: both brigades reach every fire in 1–3 steps, so no first choice loses.
        ContestedFamily("contested-kinds-test", "kinds", n_brigades=2, steps=200, **_KINDS_FIRES,
                        layout=KindsLayout(base="test", big_fire_buildings=(2, 2))),
        # Sakae's tank (140 m³, 12 m³ a step) lets one brigade hold a 2-floor fire in 2 of 3 cases; the
        # civilians kind starts the brigades 0.03 of the extent (52 m) from the big fire, two small fires beyond.
        ContestedFamily("contested-kinds-sakae", "kinds", n_brigades=2, steps=300, **_KINDS_FIRES,
                        layout=KindsLayout(base="sakae", start_from_big=0.03, small_fire_beyond=0.8,
                                           small_fires=(1, 2))),
    )
}
ALL_FAMILIES = {**FAMILIES, **RETIRED, **TRIALS}


def family(name: str | ContestedFamily) -> ContestedFamily:
    """A family by name (a `ContestedFamily` passes through, for variants built with `dataclasses.replace`)."""
    if isinstance(name, ContestedFamily):
        return name
    try:
        return ALL_FAMILIES[name]
    except KeyError:
        raise ValueError(f"unknown contested family {name!r}; known: {', '.join(ALL_FAMILIES)}") from None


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


@dataclass(frozen=True, eq=False)
class KindsCity:
    """A `KindsLayout`'s city and the distances its placement draws from (fractions of the extent)."""

    city: City
    from_centre: np.ndarray  # [N]
    from_zone: np.ndarray  # [N, 4]
    centre: np.ndarray  # [2] mm


_KINDS_CITIES: dict[tuple[KindsLayout, Path | None], KindsCity] = {}
_KINDS_CITY_CACHE = 64  # per-case cities: keep the most recent ones only (each holds a fire model)


def kinds_city(layout: KindsLayout, maps_dir: Path | None = None) -> KindsCity:
    """The layout's city, its centre and four zones raised to 2 floors (built once per layout; cases share it
    and never change it). A map base is copied from `maps_dir`/`layout.base`, never changed in place."""
    import copy

    key = (layout, None if layout.base == "generated" else Path(maps_dir or ".").resolve())
    if key in _KINDS_CITIES:
        return _KINDS_CITIES[key]
    if layout.base == "generated":
        options = CityOptions(blocks=layout.blocks, lots_per_block=3, rows_per_block=2, floors=(1,),
                              floor_probs=(1.0,), materials=(0,), material_probs=(1.0,), n_refuges=0, n_hydrants=2,
                              n_fires=0, n_civilians=0, n_brigades=0)
        city = generate_city(np.random.default_rng([7200, layout.city_seed]), options)
        name = f"contested-kinds-{layout.blocks[0]}x{layout.blocks[1]}-{layout.city_seed}"
    else:
        if maps_dir is None:
            raise ValueError(f"a kinds layout on map {layout.base!r} needs the folder holding {layout.base}/ (maps_dir)")
        city = copy.deepcopy(_map_city(Path(maps_dir) / layout.base))
        city.__dict__.pop("_static", None)  # derived from the floors raised below
        name = f"contested-kinds-{layout.base}"
    xy = city.building_xy
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    centre = (lo + hi) / 2.0
    extent = float(np.hypot(*(hi - lo)))
    from_centre = np.linalg.norm(xy - centre, axis=1) / extent
    diagonal = (hi - lo) / extent
    zones = np.array([centre + layout.zone_d * extent * diagonal * np.array(sign, dtype=np.float64)
                      for sign in ((-1, -1), (1, -1), (-1, 1), (1, 1))])
    from_zone = np.linalg.norm(xy[:, None, :] - zones[None, :, :], axis=2) / extent
    raised = ((from_centre < layout.centre_r) | (from_zone.min(axis=1) < layout.zone_r)) \
        & (city.building_urn == BUILDING)
    city.floors[raised] = 2
    if layout.base == "generated" or not np.any(city.building_urn == REFUGE):
        refuge = int(np.argmin(np.abs(from_centre - layout.refuge_d)))
        city.building_urn[refuge] = REFUGE
        city.scenario = replace(city.scenario, refuges=(int(city.building_ids[refuge]),))
    city.name = name
    out = KindsCity(city, from_centre, from_zone, centre)
    if layout.city_per_case and len(_KINDS_CITIES) >= _KINDS_CITY_CACHE:
        _KINDS_CITIES.pop(next(iter(_KINDS_CITIES)))
    _KINDS_CITIES[key] = out
    return out


def case_layout(layout: KindsLayout, rng: np.random.Generator) -> KindsLayout:
    """The layout of one case: itself, or (`city_per_case`) with a city seed and block grid drawn from `rng`."""
    if not layout.city_per_case:
        return layout
    blocks = layout.city_blocks[int(rng.integers(len(layout.city_blocks)))]
    return replace(layout, blocks=blocks, city_seed=int(rng.integers(1, 2**31 - 1)))


def draw_kinds_placement(layout: KindsLayout, kc: KindsCity, rng: np.random.Generator, n_brigades: int
                         ) -> tuple[str, tuple[int, ...], tuple[int, ...], dict[int, tuple[int, ...]]]:
    """(kind, civilian buildings, brigade roads, staged ignitions) of one case of a kinds family."""
    city, d, dz = kc.city, kc.from_centre, kc.from_zone
    xy = city.building_xy
    extent = float(np.hypot(*(xy.max(axis=0) - xy.min(axis=0))))
    ordinary = np.flatnonzero(city.building_urn == BUILDING)
    civilians: list[int] = []
    for z in range(dz.shape[1]):
        zone = ordinary[dz[ordinary, z] < layout.zone_r]
        outer = zone[d[zone] >= np.median(d[zone])]
        civilians += [int(b) for b in rng.choice(outer, size=min(layout.civilians_per_zone, outer.size),
                                                  replace=False)]
    to_civilian = np.min(np.linalg.norm(xy[:, None, :] - xy[civilians][None, :, :], axis=2), axis=1) / extent
    free = ordinary[~np.isin(ordinary, civilians)]
    one_floor = free[city.floors[free] == 1]
    if layout.civilians_share == 0.5:
        kind = KINDS[int(rng.integers(len(KINDS)))]
    else:
        kind = "civilians" if rng.random() < layout.civilians_share else "centre"
    if kind == "centre":
        # A decoy must exist: a 1-floor building beyond the far edge, yet nearer to a civilian than the big fire.
        def decoys(b: int) -> np.ndarray:
            return one_floor[(to_civilian[one_floor] > layout.far_from_civilians)
                             & (to_civilian[one_floor] < to_civilian[b] - 0.005)]

        bigs = [int(b) for b in free[(d[free] < layout.centre_r) & (to_civilian[free] > layout.far_from_civilians)]
                if decoys(int(b)).size]
        if not bigs:
            raise ValueError(f"layout {layout} leaves no centre fire with a decoy; widen centre_r or move the zones")
        big = int(rng.choice(bigs))
        pool = decoys(big)
        small = int(rng.choice(pool[np.argsort(to_civilian[pool], kind="stable")[:8]]))
    else:
        # A zone holding a free 2-floor building (every zone of a generated city does; a small map may not).
        zones = [z for z in range(dz.shape[1]) if np.any((city.floors[free] == 2) & (dz[free, z] < layout.zone_r))]
        if not zones:
            raise ValueError(f"layout {layout} leaves no free 2-floor building in any civilian zone")
        z = zones[int(rng.integers(len(zones)))]
        two_floor = free[(city.floors[free] == 2) & (dz[free, z] < layout.zone_r)]
        big = int(rng.choice(two_floor[np.argsort(to_civilian[two_floor], kind="stable")[:2]]))
        start = kc.centre
        if layout.start_from_big > 0:
            to_centre = kc.centre - xy[big]
            start = xy[big] + to_centre * min(1.0, layout.start_from_big * extent / float(np.hypot(*to_centre)))
        aim = start + (start - xy[big]) * layout.small_fire_beyond
        near_start = np.linalg.norm(xy[one_floor] - aim, axis=1)
        small = int(rng.choice(one_floor[np.argsort(near_start, kind="stable")[:6]]))
    bigs = [big]
    size = layout.big_fire_buildings[KINDS.index(kind)]
    if size > 1:
        others = free[(city.floors[free] == 2) & (free != big) & (free != small)]
        near = others[np.argsort(np.linalg.norm(xy[others] - xy[big], axis=1), kind="stable")]
        bigs += [int(b) for b in near[:size - 1]]
    at = int(rng.integers(layout.small_fire_at[0], layout.small_fire_at[1] + 1))
    smalls = [small]
    extra = layout.small_fires[KINDS.index(kind)] - 1
    if extra > 0:
        others = one_floor[(one_floor != small) & ~np.isin(one_floor, bigs)]
        near = others[np.argsort(np.linalg.norm(xy[others] - xy[small], axis=1), kind="stable")]
        smalls += [int(b) for b in near[:extra]]
    ignite_at = {0: (*bigs, *smalls)} if at == 0 else {0: tuple(bigs), at: tuple(smalls)}
    origin = start if kind == "civilians" else kc.centre
    near = np.argsort(np.linalg.norm(city.road_xy - origin, axis=1), kind="stable")[:layout.start_roads]
    roads = tuple(int(rng.choice(near)) for _ in range(n_brigades))
    return kind, tuple(civilians), roads, ignite_at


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
        situation = ""
        if fam.kind == "kinds":
            layout = case_layout(fam.layout or KindsLayout(), rng)
            kc, config, steps = None, FireConfig(), fam.steps
            for _ in range(20):  # a per-case city that leaves no decoy is skipped for the next seed
                kc = kinds_city(layout, maps_dir)
                try:
                    situation, civilians, roads, ignite_at = draw_kinds_placement(layout, kc, rng, brigades)
                    break
                except ValueError:
                    if not layout.city_per_case:
                        raise
                    layout = case_layout(layout, rng)
            else:
                raise ValueError(f"family {fam.name}: 20 cities in a row left no centre fire with a decoy")
            city = kc.city
            if layout.base != "generated":
                cfg = read_map_config(Path(maps_dir) / layout.base)
                config, steps = cfg.fire_config, min(fam.steps, cfg.timesteps)
        elif fam.kind == "generated":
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
        if fam.kind != "kinds":
            civilians, roads, ignite_at = draw_placement(fam, city, rng, brigades)
        lam = PROFILE_LAMBDA[profile] * city.n_buildings if fam.random_ignitions else 0.0
        out.append(ContestedCase(fam.name, split, k, int(rng.integers(0, 2**31 - 1)), city, civilians, roads,
                                 ignite_at, config, lam, steps, profile, perception, situation))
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


__all__ = ["ALL_FAMILIES", "FAMILIES", "RETIRED", "TRIALS", "KINDS", "SPLITS", "ContestedCase", "ContestedFamily", "KindsLayout", "building_term",
           "case_env", "family", "kinds_city", "make_cases", "run_case"]
