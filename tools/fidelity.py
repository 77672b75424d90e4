"""Episode fidelity: the same scenario and strategy played K times in sim_lite and on the real kernel.

Per checkpoint step (25, 50, 100, 150, 200, 300) both worlds give the same figures of the world:

- `sqrt_b`: the legacy score's building term √B;
- `burnt_out`: buildings at fieryness 8; `on_fire`: buildings at 1–3;
- `extinguish`: extinguish commands sent up to that step; `water`: water the brigades' tanks lost up to it
  (what reached the fires, less any refill taken in the same step).

sim_lite's K seeds give a range (10 % and 90 % quantiles) for each figure; each kernel run's value is then
inside or outside it. sim_lite plays in the world profile's sim_lite form (its civilians, its random ignition
rate, line-of-sight perception, the sample civilians' walk, the collapse simulator's earthquake), on the same
map and scenario the kernel launcher would use, with the map's fire and perception config, and with floors
and building codes drawn per seed as the kernel's GIS draws them per run, or (`kernel_buildings`) the very
ones the kernel runs drew: sim_lite seed i then plays the buildings of kernel run i mod n. A kernel seed
always draws the same buildings, and on Sakae they move a run's √B by more than the team does (the radio
team on kernel seed 1's buildings: sim_lite mean 0.47; on seed 4's: 0.75), so with few kernel seeds only
this compares like with like. The random ignitions likewise: drawn at the profile's rate, or (`ignitions`)
replayed from kernel run i mod n, which start the same fires at the same steps for every strategy on a seed.
And the burn-rate noise: sim_lite's own draws, or (`kernel_noise_seed`) the one stream that the kernel's fire
simulator hands every building on that random.seed, so that a seed's fires all burn as fast as on the kernel.
With all three, sim_lite plays the kernel seed's own world, and only the fights and the radio are left to differ.

Kernel figures come from the run's game log (`tools.kernel.gamelog.records`): fieryness from the updates,
each brigade's WATER_QUANTITY from the updates, AKExtinguish from the logged commands.
"""

from __future__ import annotations

import logging
import math
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agent.fireview import HEATING
from protocol import iter_fields, read_varint
from protocol.errors import ProtocolError
from protocol.messages import AKExtinguish, decode_message
from protocol.urn import EntityURN, PropertyURN
from sim_lite.score import Scorer

log = logging.getLogger(__name__)

CHECKPOINTS = (25, 50, 100, 150, 200, 300)
METRICS = ("sqrt_b", "burnt_out", "on_fire", "extinguish", "water")
LOW_Q, HIGH_Q = 0.10, 0.90
GIS_NAMESPACE = 9012  # seeds the GIS draw of a sim_lite episode apart from the episode's own seed


class FidelityError(Exception):
    """Bad input (an unreadable results file, a map or scenario that cannot be played): one clear message."""


@dataclass(frozen=True)
class Series:
    """One run's figures after every step 1..T: arrays [T] per metric."""

    sqrt_b: np.ndarray
    burnt_out: np.ndarray
    on_fire: np.ndarray
    extinguish: np.ndarray  # cumulative
    water: np.ndarray  # cumulative

    @property
    def steps(self) -> int:
        return int(self.sqrt_b.shape[0])

    def at(self, step: int) -> dict[str, float]:
        """The figures after `step` (the last step run if the run was shorter)."""
        k = min(step, self.steps) - 1
        return {m: float(getattr(self, m)[k]) for m in METRICS}

    def checkpoints(self, checkpoints: Sequence[int] = CHECKPOINTS) -> dict[str, dict[str, float]]:
        return {str(c): self.at(c) for c in checkpoints if c <= self.steps}

    @staticmethod
    def of(rows: Sequence[dict[str, float]]) -> Series:
        """From per-step rows {sqrt_b, burnt_out, on_fire, extinguish, water} (the last two per step)."""
        col = {m: np.array([r[m] for r in rows], dtype=np.float64) for m in METRICS}
        col["extinguish"] = np.cumsum(col["extinguish"])
        col["water"] = np.cumsum(col["water"])
        return Series(**col)


# ------------------------------------------------------------------------------------------- sim_lite


def sim_series(env: Any, strategy_factory: Callable[[int], Any], seed: int) -> Series:
    """Play one sim_lite episode to its last step and record the figures after every step."""
    from sim_lite.env import run_episode

    scorer = Scorer(env.city.ground_area * env.city.floors, env.city.importance)
    rows: list[dict[str, float]] = []
    tank = [np.full(env.n_brigades, env.config.tank_maximum, dtype=np.int64)]  # every tank is full at reset

    def on_step(view, info) -> None:  # noqa: ANN001 - run_episode's callback
        fier = np.asarray(info["fieryness_counts"])
        water = env.brigades.water.astype(np.int64)
        lost = int(np.maximum(tank[0] - water, 0).sum())
        tank[0] = water.copy()
        rows.append({"sqrt_b": math.sqrt(scorer.building_ratio(env._fier)), "burnt_out": int(fier[8]),
                     "on_fire": int(fier[1:4].sum()), "extinguish": int(info["extinguish_sent"]), "water": lost})

    run_episode(env, strategy_factory(seed), seed=seed, on_step=on_step)
    return Series.of(rows)


def sim_env(map_dir: Path, scenario_path: Path | None, profile: str, steps: int, *, perception: str = "los",
            gis_seed: int | None = None, team: str = "shared", buildings: KernelBuildings | None = None,
            ignitions: KernelIgnitions | None = None, kernel_noise_seed: int | None = None):
    """The sim_lite env of a fidelity run (see the module docstring). With `gis_seed`, floors and building
    codes are drawn as the kernel's GIS draws them when the map's gis.cfg asks for it (the test map and Sakae
    do: floors 1–3, codes 75/20/5 %), a fresh draw per seed as each kernel seed makes its own. With
    `buildings` (instead), they are the ones a kernel run drew. With `ignitions`, the random ignitions are
    that kernel run's, at its steps, instead of drawn at the profile's rate. With `kernel_noise_seed`, the
    fires burn with the noise stream the kernel's fire simulator draws on that random.seed."""
    from sim_lite.env import FireEnv, read_map_config
    from sim_lite.fire import FireParams
    from sim_lite.gml import MapError, load_map, with_floors_and_codes
    from sim_lite.ignition import IgnitionParams
    from sim_lite.world_profile import get_profile

    try:
        gis = None if gis_seed is None or buildings is not None else np.random.default_rng([GIS_NAMESPACE, gis_seed])
        city = load_map(map_dir, scenario_path, gis_rng=gis)
        if buildings is not None:
            city = with_floors_and_codes(city, buildings.floors, buildings.codes, buildings.source)
        cfg = read_map_config(map_dir)
        params = (FireParams.from_config(map_dir / "config", kernel_noise_seed=kernel_noise_seed)
                  if (map_dir / "config").is_dir() else FireParams(kernel_noise_seed=kernel_noise_seed))
    except (MapError, ValueError) as exc:
        raise FidelityError(str(exc)) from None
    world = get_profile(profile)
    lam = world.ignition_rate(cfg.random_lambda)
    if ignitions is not None:  # the kernel run's random fires instead of our own draws
        lam = 0.0
    return FireEnv(city, profile=world, fire_config=cfg.fire_config, params=params, steps=steps,
                   ignition=IgnitionParams(random_lambda=lam), early_termination=False, civilians_walk=True,
                   ignite_at=None if ignitions is None else ignitions.ignite_at(city),
                   collapse=True, perception=perception, perception_config=cfg.perception, team=team,
                   radio_noise=cfg.radio_noise)


def kernel_scenario_file(map_dir: Path, scenario: Path | None, workdir: Path) -> Path | None:
    """The scenario the kernel launcher would play on this map: the given file, else its default for the map
    (the shipped fire scenario), written to `workdir` so sim_lite reads the very same one."""
    if scenario is not None:
        return scenario
    from sim_lite.gml import MapError, resolve_map_files
    from tools.kernel.errors import KernelError
    from tools.kernel.gmlmap import read_map_areas
    from tools.kernel.scenario import write_scenario
    from tools.kernel.scenarios import default_scenario

    try:
        scen, origin = default_scenario(map_dir.name, read_map_areas(resolve_map_files(map_dir)[0]))
    except (KernelError, MapError) as exc:
        raise FidelityError(str(exc)) from None
    path = workdir / "scenario.xml"
    write_scenario(scen, path, comment=f"firebrigade fidelity: {origin}")
    return path


# ------------------------------------------------------------------------------------------- kernel


_COMMAND = 3
_INITIAL_CONDITIONS = 2
_UPDATE = 6


@dataclass(frozen=True)
class KernelBuildings:
    """The floors and building codes one kernel run's GIS drew (its game log's initial world), per building
    id. A kernel seed always draws the same ones, so sim_lite can play the very buildings of that seed."""

    floors: dict[int, int]
    codes: dict[int, int]
    source: str = "kernel run"

    def to_json(self) -> list[list[int]]:
        return [[b, self.floors[b], self.codes[b]] for b in sorted(self.floors)]

    @staticmethod
    def from_json(rows: Sequence[Sequence[int]], source: str) -> KernelBuildings:
        try:
            floors = {int(b): int(f) for b, f, _c in rows}
            codes = {int(b): int(c) for b, _f, c in rows}
        except (TypeError, ValueError) as exc:
            raise FidelityError(f"{source}: kernel buildings are not [id, floors, code] rows ({exc})") from None
        return KernelBuildings(floors, codes, source)


@dataclass(frozen=True)
class KernelIgnitions:
    """The IGNITION flags one kernel run raised after its start, as (step, building id), and the step each gas
    station first showed fieryness 1. The random ignitions are the flags no gas-station blast explains. The
    ignition simulator draws them from its own shuffled list (SIMULATION.md §4), so a kernel seed always starts
    the same random fires, whatever the brigades do."""

    flags: tuple[tuple[int, int], ...]
    gas_heating: dict[int, int]  # gas station id -> first step at fieryness 1
    source: str = "kernel run"

    def ignite_at(self, city: Any) -> dict[int, list[int]]:
        """The random ignitions as `FireEnv(ignite_at=...)` on `city` (building indices): a flag raised at step
        t lights its building just before step t + 1, as on the kernel. A gas-station blast is left out, since
        sim_lite's own stations raise theirs when its fires get there. Which flags are blasts, sim_lite's
        ignition simulator says, given the steps at which the kernel's stations first heated."""
        from sim_lite.ignition import Ignition, IgnitionParams

        index = {int(b): i for i, b in enumerate(city.building_ids.tolist())}
        foreign = sorted({b for _, b in self.flags if b not in index}
                         | {g for g in self.gas_heating if g not in index})
        if foreign:
            raise FidelityError(f"{self.source}: its ignitions are not this map's (buildings {foreign[:5]} "
                                "are not on it)")
        stations = Ignition(city, IgnitionParams(), np.random.default_rng(0))  # no random draws: blasts only
        heated = np.zeros(city.n_buildings, dtype=np.int64)
        out: dict[int, list[int]] = {}
        for t in sorted({t for t, _ in self.flags}):
            heated[:] = 0
            heated[[index[g] for g, h in self.gas_heating.items() if h == t - 1]] = HEATING
            blasted = set(stations.flags(t, heated).tolist())
            lit = sorted({index[b] for s, b in self.flags if s == t} - blasted)
            if lit:
                out[t + 1] = lit
        return out

    def to_json(self) -> dict:
        return {"flags": [list(f) for f in self.flags],
                "gas_heating": sorted([g, t] for g, t in self.gas_heating.items())}

    @staticmethod
    def from_json(data: Any, source: str) -> KernelIgnitions:
        try:
            flags = tuple((int(t), int(b)) for t, b in data["flags"])
            heating = {int(g): int(t) for g, t in data["gas_heating"]}
        except (KeyError, TypeError, ValueError) as exc:
            raise FidelityError(f"{source}: kernel ignitions are not {{flags: [[step, id]], gas_heating: "
                                f"[[id, step]]}} ({exc!r})") from None
        return KernelIgnitions(flags, heating, source)


def kernel_series(game_log: Path) -> Series:
    """The figures after every logged step of a kernel run, from its game log."""
    return kernel_run(game_log)[0]


def kernel_run(game_log: Path) -> tuple[Series, KernelBuildings, KernelIgnitions]:
    """The figures after every logged step of a kernel run, the buildings it played and the fires its
    ignition simulator started, from its game log."""
    from tools.kernel.errors import KernelRunError
    from tools.kernel.gamelog import initial_world, records, update_record

    fier: np.ndarray | None = None
    buildings: KernelBuildings | None = None
    index: dict[int, int] = {}
    water: dict[int, int] = {}
    scorer: Scorer | None = None
    extinguish: dict[int, int] = {}
    flags: list[tuple[int, int]] = []
    gas: set[int] = set()
    gas_heating: dict[int, int] = {}
    rows: list[dict[str, float]] = []
    try:
        for number, payload in records(Path(game_log)):
            if number == _INITIAL_CONDITIONS:
                world = initial_world(payload)
                index, fier, scorer = world.index, world.fieryness, world.scorer
                water = {e.id: int(e.value(PropertyURN.WATER_QUANTITY, 0)) for e in world.entities
                         if e.urn == EntityURN.FIRE_BRIGADE}
                gas = {e.id for e in world.entities if e.urn == EntityURN.GAS_STATION and e.id in index}
                drawn = [e for e in world.entities if e.value(PropertyURN.FLOORS) is not None]
                buildings = KernelBuildings({e.id: int(e.value(PropertyURN.FLOORS)) for e in drawn},
                                            {e.id: int(e.value(PropertyURN.BUILDING_CODE, 0)) for e in drawn},
                                            str(game_log))
            elif number == _COMMAND:
                time, n = 0, 0
                for f, _wt, s, e in iter_fields(payload, 0, len(payload)):
                    if f == 1:
                        time = read_varint(payload, s, e)[0]
                    elif f == 2 and isinstance(decode_message(payload[s:e]), AKExtinguish):
                        n += 1
                extinguish[int(time)] = extinguish.get(int(time), 0) + n
            elif number == _UPDATE and fier is not None and scorer is not None:
                time, changes = update_record(payload)
                lost = 0
                if changes is not None:
                    for c in changes.changes:
                        if c.id in index:
                            v = c.value(PropertyURN.FIERYNESS)
                            if v is not None:
                                fier[index[c.id]] = int(v)
                                if c.id in gas and int(v) == HEATING:
                                    gas_heating.setdefault(c.id, int(time))
                            if c.value(PropertyURN.IGNITION):
                                flags.append((int(time), c.id))
                        elif c.id in water:
                            v = c.value(PropertyURN.WATER_QUANTITY)
                            if v is not None:
                                lost += max(water[c.id] - int(v), 0)
                                water[c.id] = int(v)
                rows.append({"sqrt_b": math.sqrt(scorer.building_ratio(fier)),
                             "burnt_out": int(np.count_nonzero(fier == 8)),
                             "on_fire": int(np.count_nonzero((fier >= 1) & (fier <= 3))),
                             "extinguish": extinguish.get(int(time), 0), "water": lost})
    except (ProtocolError, ValueError) as exc:
        raise KernelRunError(f"{game_log}: unreadable game log ({exc})") from None
    if fier is None or buildings is None:
        raise KernelRunError(f"{game_log} holds no initial world (not a complete rcrs-server game log?)")
    return Series.of(rows), buildings, KernelIgnitions(tuple(flags), gas_heating, str(game_log))


# ------------------------------------------------------------------------------------------- comparing


def quantile_range(values: Sequence[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=np.float64)
    return float(np.quantile(a, LOW_Q)), float(np.quantile(a, HIGH_Q))


def compare(sim: Sequence[Series], kernel: Sequence[Series], checkpoints: Sequence[int] = CHECKPOINTS) -> dict:
    """Per checkpoint and metric: sim_lite's 10–90 % range, the kernel's values and which lie inside."""
    rows = []
    for c in checkpoints:
        row: dict[str, Any] = {"step": c}
        for m in METRICS:
            sv = [s.at(c)[m] for s in sim]
            kv = [k.at(c)[m] for k in kernel]
            lo, hi = quantile_range(sv) if sv else (math.nan, math.nan)
            row[m] = {"sim_range": [lo, hi], "sim_mean": float(np.mean(sv)) if sv else math.nan,
                      "kernel": kv, "inside": [bool(lo <= v <= hi) for v in kv]}
        rows.append(row)
    return {"checkpoints": rows}


def final_values(series: Sequence[Series], steps: int) -> dict[str, list[float]]:
    return {"sqrt_b": [s.at(steps)["sqrt_b"] for s in series], "burnt_out": [s.at(steps)["burnt_out"] for s in series]}


def report_json(sim: Sequence[Series], kernel: Sequence[Series], steps: int, meta: dict,
                kernel_seeds: Sequence[int], kernel_buildings: Sequence[KernelBuildings] | None = None,
                kernel_ignitions: Sequence[KernelIgnitions] | None = None,
                sim_worlds: Sequence[int] | None = None) -> dict:
    """`kernel_seeds[i]` is the seed of kernel run i; a seed listed again is a repeat of it, and the mean
    difference then weighs each seed by its repeats' mean. `kernel_buildings[i]` and `kernel_ignitions[i]`:
    the buildings run i played and the fires it started (saved, so a later run can play sim_lite on them).
    `sim_worlds[j]`: the kernel seed whose world sim_lite seed j played, when it played one; each kernel run
    is then also judged against the sim_lite seeds of its own world (`by_kernel_seed`)."""
    cps = tuple(c for c in CHECKPOINTS if c <= steps)
    saved = tuple(sorted({*cps, steps}))  # the runs keep the last step too, so a saved file gives the finals
    out = {**meta, **compare(sim, kernel, cps),
           "sim": {"seeds": list(range(len(sim))), "final": final_values(sim, steps),
                   "runs": [s.checkpoints(saved) for s in sim]},
           "kernel": {"seeds": list(kernel_seeds), "final": final_values(kernel, steps),
                      "runs": [k.checkpoints(saved) for k in kernel]}}
    if kernel_buildings:
        out["kernel"]["buildings"] = [b.to_json() for b in kernel_buildings]
    if kernel_ignitions:
        out["kernel"]["ignitions"] = [i.to_json() for i in kernel_ignitions]
    if kernel:
        from tools.evaluation import seed_means, seed_spread

        by_seed: dict[int, list[float]] = {}
        for seed, b in zip(kernel_seeds, out["kernel"]["final"]["sqrt_b"], strict=True):
            by_seed.setdefault(int(seed), []).append(float(b))
        # Repeats of a seed: the kernel's own timing noise beside the spread between seeds.
        out["kernel"]["sqrt_b_spread"] = seed_spread(by_seed).to_json()
        kernel_mean = float(np.mean(list(seed_means(by_seed).values())))
        fs, fk = out["sim"]["final"], out["kernel"]["final"]
        lo_b, hi_b = quantile_range(fs["sqrt_b"])
        lo_n, hi_n = quantile_range(fs["burnt_out"])
        both = [lo_b <= b <= hi_b and lo_n <= n <= hi_n for b, n in zip(fk["sqrt_b"], fk["burnt_out"], strict=True)]
        out["final_inside"] = {"both": both, "count": int(sum(both)), "of": len(both),
                               "mean_sqrt_b_difference": kernel_mean - float(np.mean(fs["sqrt_b"]))}
        if sim_worlds is not None:
            out["by_kernel_seed"] = _by_kernel_seed(fs, fk, kernel_seeds, sim_worlds)
            same = [ok for row in out["by_kernel_seed"] for ok in row["inside"]]
            out["final_inside"]["same_world"] = {"count": int(sum(same)), "of": len(same)}
    return out


def _by_kernel_seed(fs: dict, fk: dict, kernel_seeds: Sequence[int], sim_worlds: Sequence[int]) -> list[dict]:
    """Per kernel seed: its runs' final √B and burnt-out beside the range of the sim_lite seeds that played
    its world."""
    rows = []
    for seed in sorted(set(int(s) for s in kernel_seeds)):
        runs = [i for i, s in enumerate(kernel_seeds) if int(s) == seed]
        sims = [j for j, w in enumerate(sim_worlds) if int(w) == seed]
        if not sims:
            continue
        sb, sn = [fs["sqrt_b"][j] for j in sims], [fs["burnt_out"][j] for j in sims]
        (lo_b, hi_b), (lo_n, hi_n) = quantile_range(sb), quantile_range(sn)
        kb, kn = [fk["sqrt_b"][i] for i in runs], [fk["burnt_out"][i] for i in runs]
        rows.append({"seed": seed, "kernel_sqrt_b": kb, "kernel_burnt_out": kn, "sim_seeds": len(sims),
                     "sim_mean": float(np.mean(sb)), "sim_range": [lo_b, hi_b], "sim_burnt_out_range": [lo_n, hi_n],
                     # On its own world sim_lite may barely vary (no brigades: not at all), so its range can be a
                     # point; the difference of the means says how close the worlds are all the same.
                     "mean_sqrt_b_difference": float(np.mean(kb) - np.mean(sb)),
                     "inside": [bool(lo_b <= b <= hi_b and lo_n <= n <= hi_n) for b, n in zip(kb, kn, strict=True)]})
    return rows


def kernel_runs_from_json(data: dict, source: str) -> tuple[list[Series], list[int]]:
    """Kernel runs saved by an earlier run's --json ("kernel": {"runs": [...per checkpoint...], "seeds"})."""
    try:
        k = data["kernel"]
        seeds = [int(s) for s in k["seeds"]]
        runs = []
        for run in k["runs"]:
            steps = sorted(int(c) for c in run)
            # Only the checkpoints were saved: hold each value from its checkpoint to the next.
            rows = []
            for t in range(1, steps[-1] + 1):
                c = next(s for s in steps if s >= t)
                rows.append(run[str(c)])
            col = {m: np.array([r[m] for r in rows], dtype=np.float64) for m in METRICS}
            runs.append(Series(**col))
    except (KeyError, TypeError, ValueError, StopIteration, IndexError) as exc:
        raise FidelityError(f"{source}: not a fidelity --json result with kernel runs ({exc!r})") from None
    if len(runs) != len(seeds):
        raise FidelityError(f"{source}: {len(runs)} kernel runs for {len(seeds)} seeds")
    return runs, seeds


def kernel_buildings_from_json(data: dict, source: str) -> list[KernelBuildings] | None:
    """The buildings of each saved kernel run ("kernel": {"buildings": [...]}), None if the file has none."""
    return _per_kernel_run(data, "buildings", KernelBuildings.from_json, source)


def kernel_ignitions_from_json(data: dict, source: str) -> list[KernelIgnitions] | None:
    """The fires each saved kernel run started ("kernel": {"ignitions": [...]}), None if the file has none."""
    return _per_kernel_run(data, "ignitions", KernelIgnitions.from_json, source)


def _per_kernel_run(data: dict, key: str, parse: Callable[[Any, str], Any], source: str) -> list | None:
    rows = data.get("kernel", {}).get(key) if isinstance(data.get("kernel"), dict) else None
    if rows is None:
        return None
    if not isinstance(rows, list) or len(rows) != len(data["kernel"].get("runs", ())):
        raise FidelityError(f"{source}: kernel {key} must be one entry per kernel run")
    return [parse(r, f"{source} (kernel run {i + 1})") for i, r in enumerate(rows)]


def temp_workdir() -> tempfile.TemporaryDirectory:
    return tempfile.TemporaryDirectory(prefix="firebrigade-fidelity-")


__all__ = ["CHECKPOINTS", "METRICS", "Series", "FidelityError", "KernelBuildings", "KernelIgnitions", "sim_series",
           "sim_env", "kernel_series", "kernel_run", "compare", "report_json", "kernel_runs_from_json",
           "kernel_buildings_from_json", "kernel_ignitions_from_json", "kernel_scenario_file", "quantile_range"]
