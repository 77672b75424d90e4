"""The RCRS fire model (resq-fire), vectorised: SIMULATION.md §1.

Public API
----------
- `FireParams`: every constant of §1.2–1.3 with its `resq-fire.*` key; `FireParams.from_config(cfg_dir)` reads
  a map's `resq-fire.cfg` (and `random.seed` from `common.cfg` as the ray seed).
- `FirePrecomputed` / `precompute(city, params, use_cache=True)`: the per-map geometry work (walls, A_wall, air
  grid, building×cell coverage, radiation weights), cached on disk (`sim_lite.cache`) under a key hashed from
  the real apex coordinates, the grid/ray parameters and the ray seed.
- `FireModel(city, params, *, rng, precomputed=None, weights=None)`:
  ``ignite(indices)`` (inflammable ones only; E = 1.5·T_ign·C), ``step(water)`` with the water each building
  receives this step (int [N], already validated by the caller: range, tank, per-step sum), properties
  ``fieryness`` (int [N], §1.6), ``temperature`` (float [N]), ``fuel_fraction``, and the raw state arrays
  ``energy``, ``fuel``, ``initial_fuel``, ``capacity``, ``water``, ``watered``, ``air`` (nx × ny), ``time``.
  ``reset()`` returns to the unburnt start without redoing the precomputation.

One `step()` is the fire simulator's part of a kernel cycle, in §1.5 order: water in, burn, cool #1, air
diffusion, building↔air exchange, radiation, cool #2.

Simplifications (all allowed by §1.9) and what they cost, measured against §7
-------------------------------------------------------------------------------
- **Jacobi building↔air exchange**: every building reads the cell temperatures from before the sub-step,
  where the server walks its buildings in hash order and updates shared cells in between. Only cells under
  two footprints differ (Sakae: 1213 of 28333 pairs). Measured on Sakae (seed 1023, 300 steps) against a
  sequential walk: burnt 5/29/135 vs 5/30/135 at 100/200/300, median |ΔT| 0.001°; single buildings can
  ignite a step apart. G1–G3 have no shared cells: exact there.
- **Independent burn noise** (by default): each burning building draws its own g ~ N(μ_b, σ_b) every step
  from the Generator, where the server replays one per-seed sequence for every building. Noise off (σ_b = 0)
  moves our Sakae run from 135 to 139 burnt (server: 225 -> 228); the seed spread is far larger (below).
  `FireParams.kernel_noise_seed` replays the server's own sequence for a kernel seed (`sim_lite.java_random`):
  the fidelity tool uses it to play a kernel run's world.
- **Our own ray draws**: the weights are one numpy draw per ray seed, not Java's `Random(1023)` sequence, so a
  single weight differs from the server's by the binomial ray noise and single runs differ as the server's
  own seeds do. Start points and offset vectors are truncated to whole mm and distances compared in whole mm
  with ties to the first wall in map order, as the server does, so shared walls give w = .25 exactly.
  Sakae, ray seeds 1023–1030: burnt at 300 = 131–246 (mean 178; server seeds 1023/7/99: 225/155/145,
  mean 175), at 200 = 29–82 (server 69), at 100 = 4–7 (server 5);
  Σw mean .448, range .16–.59 (server .45, .19–.60), 14.7 links per building (server 14.9).
- **float32 air grid** (energies, fuel, radiation in float64): max |ΔT| 3e-5° after 300 Sakae steps,
  identical counts.
- **Active region**: diffusion runs on the bounding box of heated cells (+1-cell halo) joined with the cells
  of buildings warmer than `NEGLIGIBLE_HEAT` (1e-3°); colder air cells are set to 0 so the box can shrink.
  Max |ΔT| 1e-4° after 300 Sakae steps against the full grid, identical counts.

§7 with these (tests/sim_lite/test_acceptance.py): G1 first-code steps within ±1–3 steps (e.g. wood 10×10:
15/29/83 vs 14/28/83; steel 20×20: 32/82/148 vs 31/82/148), peaks within 5 %; G2 with the server's weights
injected reproduces every ignition step (12–25) and every "never" (peaks 42° vs 41°, 43° vs 42°); one knife
edge (20×20, 3 m: server peaks at 46°, ours crosses 47° at step 27); G3 every row within ±2 steps and
±0.05 fuel, except 20×20 at W = 1000 from k = 1 (62–67, fuel .17–.29; server "≈ 50–61, ≈ .1"); G4 and G5
inside our seed spread. The §1.9 variants respond as the server's: no radiation 6 burnt at 300 (server 6),
no air exchange 613 by 200 (617), 10 m cells 622 at 300 (626).

Speed (2-core machine, idle-ish): Sakae precomputation 0.8 s (server 7.5 s), then 300 free-burn steps
≈ 0.14 s of CPU (the server core ≈ 0.84 s); the test map ≈ 50 µs per step.
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import math
import time
import weakref
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agent.fireview import BURNING as CODE_BURNING
from agent.fireview import (
    BURNT_OUT,
    FLOOR_HEIGHT_M,
    HEATING,
    IGNITION_ENERGY_FACTOR,
    INFERNO,
    MINOR_DAMAGE,
    MODERATE_DAMAGE,
    SEVERE_DAMAGE,
    UNBURNT,
    WATER_DAMAGE,
)
from sim_lite import cache
from sim_lite.city import City
from sim_lite.geometry import cell_coverage, sample_ray_hits, walls_of
from sim_lite.java_random import gaussians
from sim_lite.rcrs_cfg import read_cfgs

log = logging.getLogger(__name__)

AIR_DTYPE = np.float32  # air grid and building↔air flows (§1.9: float32 is safe); energies stay float64
PRECOMPUTE_VERSION = "fire-pre-2"  # bump when the precomputation's algorithm or layout changes
FUEL_HIGH, FUEL_LOW = 0.66, 0.33  # fieryness fuel bands (§1.6)
# Air-cell and building temperatures below this (degrees) count as cold for the active region, and air cells
# colder than this are set to 0, so the region can shrink (measured effect on temperatures: < 1e-4 degrees).
NEGLIGIBLE_HEAT = 1e-3
#: Cooling passes over at most this many watered buildings run building by building (`FireModel._cool_each`).
SCALAR_COOL_MAX = 8
KERNEL_NOISE_STEPS = 512  # burning steps of the kernel's noise stream drawn up front (a building burns ≤ 200)
FULL_GRID_CELLS = 4096  # grids up to this many cells are diffused whole, larger ones on the active region


def _key(default, key: str = ""):
    """A parameter with its config key ("" = hard-coded in the server)."""
    return dataclasses.field(default=default, metadata={"key": key})


@dataclass(frozen=True)
class FireParams:
    """Fire simulator constants (SIMULATION.md §1.2–1.3); `metadata["key"]` is the config key, if any."""

    cell_size: float = _key(5000.0, "resq-fire.cell_size")
    air_to_building_flow: float = _key(0.0015, "resq-fire.air_to_building_flow")
    air_to_air_flow: float = _key(1.0, "resq-fire.air_to_air_flow")
    air_cell_heat_capacity: float = _key(0.004, "resq-fire.air_cell_heat_capacity")
    energy_loss: float = _key(0.86, "resq-fire.energy_loss")
    radiation_coefficient: float = _key(0.011, "resq-fire.radiation_coefficient")
    stefan_boltzmann: float = _key(5.6704e-8)  # hard-coded
    ambient_offset: float = _key(293.0)  # hard-coded, radiation only
    ray_rate: float = _key(0.0025, "resq-fire.ray_rate")
    max_ray_distance: float = _key(200000.0, "resq-fire.max_ray_distance")
    water_thermal_capacity: float = _key(20.0, "resq-fire.water_thermal_capacity")
    gamma: float = _key(0.2, "resq-fire.gamma")
    burn_rate_mean: float = _key(0.15, "resq-fire.burn-rate-average")
    burn_rate_sd: float = _key(0.02, "resq-fire.burn-rate-variance")
    ignition_factor: float = _key(IGNITION_ENERGY_FACTOR)  # hard-coded
    min_burn_fraction: float = _key(0.005)  # hard-coded
    floor_height: float = _key(FLOOR_HEIGHT_M)  # hard-coded, m
    wooden_capacity: float = _key(1.1, "resq-fire.wooden_capacity")
    steel_capacity: float = _key(1.0, "resq-fire.steel_capacity")
    concrete_capacity: float = _key(1.5, "resq-fire.concrete_capacity")
    wooden_energy: float = _key(2400.0, "resq-fire.wooden_energy")
    steel_energy: float = _key(800.0, "resq-fire.steel_energy")
    concrete_energy: float = _key(350.0, "resq-fire.concrete_energy")
    wooden_ignition: float = _key(47.0, "resq-fire.wooden_ignition")
    steel_ignition: float = _key(47.0, "resq-fire.steel_ignition")
    concrete_ignition: float = _key(47.0, "resq-fire.concrete_ignition")
    ray_seed: int = _key(1023, "random.seed")  # the ray draw (one per seed)
    # The burn-rate noise. None: a fresh draw per building and step (§1.9 allows it). A kernel seed: the server's
    # own stream, in which every building's k-th burn gets the k-th value of java.util.Random(seed)'s Gaussians
    # (§1.4 step 5), so all fires of a run burn fast or slow together, as on the kernel with that random.seed.
    kernel_noise_seed: int | None = None

    @classmethod
    def from_config(cls, cfg_dir: str | Path, **overrides) -> FireParams:
        """Values from `<cfg_dir>/resq-fire.cfg` (and `random.seed` from `common.cfg`) where present."""
        values = read_cfgs([Path(cfg_dir) / "resq-fire.cfg", Path(cfg_dir) / "common.cfg"])
        kwargs = {}
        for f in dataclasses.fields(cls):
            key = f.metadata.get("key")
            if key and key in values:
                try:
                    kwargs[f.name] = int(float(values[key])) if f.type in ("int", int) else float(values[key])
                except ValueError:
                    raise ValueError(f"{cfg_dir}: {key}={values[key]!r} is not a number") from None
        kwargs.update(overrides)
        return cls(**kwargs)

    def material(self, code: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(thermal capacity per m³, fuel per m³, ignition T) per building code; unknown codes are concrete."""
        code = np.asarray(code)
        table = np.array(
            [
                [self.wooden_capacity, self.wooden_energy, self.wooden_ignition],
                [self.steel_capacity, self.steel_energy, self.steel_ignition],
                [self.concrete_capacity, self.concrete_energy, self.concrete_ignition],
            ]
        )
        row = table[np.where((code == 0) | (code == 1), code, 2)]
        return row[:, 0], row[:, 1], row[:, 2]


@dataclass(frozen=True, eq=False)
class FirePrecomputed:
    """Per-map geometry of the fire model (§1.4); depends on apexes and grid/ray parameters only.

    Coverage pairs: building `pair_building[k]` covers air cell `pair_cell[k]` (flat index i·ny + j) with
    fraction `pair_fraction[k]` = p/100. Radiation links: `w_{link_src→link_dst} = link_weight`.
    """

    key: str
    min_x: float
    min_y: float
    nx: int
    ny: int
    wall_area: np.ndarray  # float64 [N] m²: 3·Σℓ over the walls except the closing one
    pair_building: np.ndarray  # int64 [P]
    pair_cell: np.ndarray  # int64 [P]
    pair_fraction: np.ndarray  # float64 [P]
    link_src: np.ndarray  # int64 [L]
    link_dst: np.ndarray  # int64 [L]
    link_weight: np.ndarray  # float64 [L]
    n_walls: int = 0
    n_rays: int = 0

    _ARRAYS = (
        "wall_area",
        "pair_building",
        "pair_cell",
        "pair_fraction",
        "link_src",
        "link_dst",
        "link_weight",
    )

    def weight_matrix(self, n: int) -> np.ndarray:
        """Dense w[b, j] (for tests and inspection)."""
        w = np.zeros((n, n))
        np.add.at(w, (self.link_src, self.link_dst), self.link_weight)
        return w

    def with_weights(self, weights: np.ndarray) -> FirePrecomputed:
        """A copy with the radiation weights replaced by a dense N×N matrix w[b, j]."""
        w = np.asarray(weights, dtype=np.float64)
        src, dst = np.nonzero(w)
        return dataclasses.replace(
            self, link_src=src, link_dst=dst, link_weight=w[src, dst], key=self.key + "+w"
        )

    def to_arrays(self) -> dict[str, np.ndarray]:
        out = {name: getattr(self, name) for name in self._ARRAYS}
        out["grid"] = np.array(
            [self.min_x, self.min_y, self.nx, self.ny, self.n_walls, self.n_rays], dtype=np.float64
        )
        return out

    @classmethod
    def from_arrays(cls, key: str, arrays: dict[str, np.ndarray], n: int) -> FirePrecomputed | None:
        """Rebuild from cached arrays; None if they are inconsistent with an N-building map."""
        try:
            g = arrays["grid"]
            pre = cls(
                key=key,
                min_x=float(g[0]),
                min_y=float(g[1]),
                nx=int(g[2]),
                ny=int(g[3]),
                n_walls=int(g[4]),
                n_rays=int(g[5]),
                **{name: arrays[name] for name in cls._ARRAYS},
            )
        except (KeyError, IndexError, ValueError):
            return None
        ncell = pre.nx * pre.ny
        ok = (
            pre.wall_area.shape == (n,)
            and len(pre.pair_building) == len(pre.pair_cell) == len(pre.pair_fraction)
            and len(pre.link_src) == len(pre.link_dst) == len(pre.link_weight)
            and (
                len(pre.pair_building) == 0 or (pre.pair_building.min() >= 0 and pre.pair_building.max() < n)
            )
            and (len(pre.pair_cell) == 0 or (pre.pair_cell.min() >= 0 and pre.pair_cell.max() < ncell))
            and (
                len(pre.link_src) == 0
                or (
                    min(pre.link_src.min(), pre.link_dst.min()) >= 0
                    and max(pre.link_src.max(), pre.link_dst.max()) < n
                )
            )
            and np.all(np.isfinite(pre.link_weight))
        )
        return pre if ok else None


def geometry_key(
    city: City, params: FireParams, grid_bounds: tuple[float, float, float, float] | None = None
) -> str:
    """Hash of the real apex coordinates (in building order) and every parameter the precomputation uses."""
    h = hashlib.sha256()
    h.update(PRECOMPUTE_VERSION.encode())
    if grid_bounds is not None:
        h.update(np.array(grid_bounds, dtype=np.float64).tobytes())
    h.update(
        np.array(
            [params.cell_size, params.ray_rate, params.max_ray_distance, params.ray_seed], dtype=np.float64
        ).tobytes()
    )
    h.update(np.int64(city.n_buildings).tobytes())
    for ring in city.building_apexes:
        h.update(np.int64(len(ring)).tobytes())
        h.update(np.ascontiguousarray(ring, dtype=np.float64).tobytes())
    return h.hexdigest()[:32]


def build_precomputed(
    city: City,
    params: FireParams,
    key: str | None = None,
    grid_bounds: tuple[float, float, float, float] | None = None,
) -> FirePrecomputed:
    """Walls, A_wall, the air grid, coverage and the ray-sampled radiation weights (§1.4).

    The air grid spans all building apexes as the server's does; `grid_bounds` (min_x, min_y, max_x, max_y, mm)
    can only enlarge it (used to reproduce §7's stand-alone runs, whose grid was 200 m wide).
    """
    t0 = time.perf_counter()
    n = city.n_buildings
    if n == 0:
        raise ValueError(f"city {city.name!r} has no buildings: nothing for the fire model to do")
    rings = [np.asarray(r, dtype=np.float64) for r in city.building_apexes]
    walls = walls_of(rings)
    lengths_m = walls.length / 1000.0
    wall_area = np.bincount(
        walls.owner, weights=np.where(walls.closing, 0.0, lengths_m) * params.floor_height, minlength=n
    )

    pts = np.concatenate(rings)
    min_x, min_y = float(pts[:, 0].min()), float(pts[:, 1].min())
    max_x, max_y = float(pts[:, 0].max()), float(pts[:, 1].max())
    if grid_bounds is not None:
        min_x, min_y = min(min_x, grid_bounds[0]), min(min_y, grid_bounds[1])
        max_x, max_y = max(max_x, grid_bounds[2]), max(max_y, grid_bounds[3])
    s = params.cell_size
    nx = 1 + int((max_x - min_x) // s)
    ny = 1 + int((max_y - min_y) // s)
    pb, pc, pf = [], [], []
    for b, ring in enumerate(rings):
        ci, cj, p = cell_coverage(ring, min_x, min_y, s, nx, ny)
        pb.append(np.full(len(ci), b, dtype=np.int64))
        pc.append(ci * ny + cj)
        pf.append(p / 100.0)

    rng = np.random.default_rng(params.ray_seed)
    ray_owner, hit_owner, rays_per_building = sample_ray_hits(
        walls, params.ray_rate, params.max_ray_distance, rng
    )
    linked = (hit_owner >= 0) & (hit_owner != ray_owner)
    pair = ray_owner[linked] * n + hit_owner[linked]
    uniq, counts = np.unique(pair, return_counts=True)
    src, dst = uniq // n, uniq % n
    weight = counts / np.maximum(rays_per_building[src], 1)
    pre = FirePrecomputed(
        key=key or geometry_key(city, params, grid_bounds),
        min_x=min_x,
        min_y=min_y,
        nx=nx,
        ny=ny,
        wall_area=wall_area,
        pair_building=np.concatenate(pb),
        pair_cell=np.concatenate(pc),
        pair_fraction=np.concatenate(pf),
        link_src=src.astype(np.int64),
        link_dst=dst.astype(np.int64),
        link_weight=weight.astype(np.float64),
        n_walls=len(walls),
        n_rays=len(ray_owner),
    )
    log.info(
        "fire precomputation for %s: %d buildings, %d walls, %d rays, %dx%d grid, %d pairs, %d links in %.2f s",
        city.name,
        n,
        len(walls),
        len(ray_owner),
        nx,
        ny,
        len(pre.pair_cell),
        len(src),
        time.perf_counter() - t0,
    )
    return pre


def precompute(
    city: City,
    params: FireParams = FireParams(),
    *,
    use_cache: bool = True,
    cache_dir: Path | None = None,
    grid_bounds: tuple[float, float, float, float] | None = None,
) -> FirePrecomputed:
    """`build_precomputed`, through the on-disk cache unless `use_cache` is False."""
    key = geometry_key(city, params, grid_bounds)
    if use_cache:
        arrays = cache.load("fire", key, ("grid", *FirePrecomputed._ARRAYS), cache_dir)
        if arrays is not None:
            pre = FirePrecomputed.from_arrays(key, arrays, city.n_buildings)
            if pre is not None:
                log.debug("fire precomputation for %s from cache (%s)", city.name, key)
                return pre
            log.warning(
                "cached fire precomputation %s is inconsistent with %s; rebuilding it", key, city.name
            )
    pre = build_precomputed(city, params, key, grid_bounds)
    if use_cache:
        cache.store("fire", key, pre.to_arrays(), cache_dir)
    return pre


def fieryness_of(t, fuel, f0, watered, inflammable, t_ign) -> np.ndarray:
    """Fieryness codes (§1.6), rules evaluated top to bottom; non-inflammable buildings are always 0."""
    conditions = np.empty((_CONDITIONS, np.shape(fuel)[0]), dtype=bool)
    return _fieryness_codes(conditions, t, fuel, f0, FUEL_HIGH * f0, FUEL_LOW * f0, watered, inflammable, t_ign)


def _fieryness_rules(high, low, has_fuel, full, hot, watered, inflammable) -> np.ndarray:
    """The §1.6 rules, top to bottom, on the seven conditions they test (fuel ≥ 66 % and ≥ 33 % of the
    initial fuel, fuel left, fuel untouched, temperature ≥ ignition, watered, inflammable)."""
    out = np.where(high, MINOR_DAMAGE, np.where(low, MODERATE_DAMAGE, np.where(has_fuel, SEVERE_DAMAGE, BURNT_OUT)))
    out = np.where(full, np.where(watered, WATER_DAMAGE, UNBURNT), out)
    burning = np.where(high, HEATING, np.where(low, CODE_BURNING, INFERNO))
    out = np.where(hot & has_fuel, burning, out)
    return np.where(inflammable, out, UNBURNT).astype(np.int64, copy=False)


# The code depends on the seven conditions alone: the rules are evaluated once on every combination, and a
# building's code is looked up by its conditions' bits (three array operations instead of a dozen per step).
_CONDITIONS = 7
_CODE_TABLE = _fieryness_rules(*((np.arange(1 << _CONDITIONS)[None, :] >> np.arange(_CONDITIONS)[:, None]) & 1 == 1))


def _fieryness_codes(conditions, t, fuel, f0, high_fuel, low_fuel, watered, inflammable, t_ign) -> np.ndarray:
    """`fieryness_of` with the band edges ``FUEL_HIGH * f0`` and ``FUEL_LOW * f0`` given (a model keeps them),
    its conditions written into `conditions` (bool [7, N], rows in `_fieryness_rules`' order)."""
    high, low, has_fuel, full, hot, wet, infl = conditions
    np.greater_equal(fuel, high_fuel, out=high)
    np.greater_equal(fuel, low_fuel, out=low)
    np.greater(fuel, 0, out=has_fuel)
    np.equal(fuel, f0, out=full)
    np.greater_equal(t, t_ign, out=hot)
    np.copyto(wet, watered)
    np.copyto(infl, inflammable)
    return _CODE_TABLE.take(np.packbits(conditions, axis=0, bitorder="little")[0])


class FireModel:
    """Fire simulation state of one city; see the module docstring for the API and the simplifications."""

    def __init__(
        self,
        city: City,
        params: FireParams = FireParams(),
        *,
        rng: np.random.Generator,
        precomputed: FirePrecomputed | None = None,
        weights: np.ndarray | None = None,
        use_cache: bool = True,
    ) -> None:
        self.city = city
        self.params = params
        self.rng = rng
        pre = precomputed if precomputed is not None else precompute(city, params, use_cache=use_cache)
        if weights is not None:
            pre = pre.with_weights(weights)
        self.pre = pre
        n = city.n_buildings
        self.n = n
        p = params

        c_mat, rho, t_ign = p.material(city.code)
        volume = city.ground_area.astype(np.float64) * city.floors * p.floor_height
        self.capacity = volume * c_mat
        self.initial_fuel = volume * rho
        self._high_fuel, self._low_fuel = FUEL_HIGH * self.initial_fuel, FUEL_LOW * self.initial_fuel  # §1.6 bands
        self._conditions = np.empty((_CONDITIONS, n), dtype=bool)  # scratch of `fieryness`
        self.ignition_temperature = t_ign
        self.inflammable = city.inflammable.copy()
        self._has_capacity = self.capacity > 0
        self._cap_safe = np.where(self._has_capacity, self.capacity, 1.0)
        self._inv_cap = np.where(self._has_capacity, 1.0 / self._cap_safe, 0.0)  # T = E·(1/C); 0 without C
        self._burnable = self.inflammable & self._has_capacity
        self._warm_energy = NEGLIGIBLE_HEAT * self._cap_safe
        self._rad_coef = p.radiation_coefficient * p.stefan_boltzmann * pre.wall_area
        self._kernel_noise = (None if p.kernel_noise_seed is None
                              else gaussians(p.kernel_noise_seed, KERNEL_NOISE_STEPS))

        # Building↔air coupling: Q = α_ab·S·(p/100)·(T_c − T_b); buildings without capacity do not couple.
        # Pairs are kept sorted by building so per-building sums are contiguous segments (np.add.reduceat).
        keep = np.flatnonzero(self._has_capacity[pre.pair_building])
        keep = keep[np.argsort(pre.pair_building[keep], kind="stable")]
        self._pair_b = pre.pair_building[keep]
        pair_cell = pre.pair_cell[keep]
        self._pair_coef = (p.air_to_building_flow * p.cell_size * pre.pair_fraction[keep]).astype(AIR_DTYPE)
        self._inv_cell_capacity = AIR_DTYPE(1.0 / (p.air_cell_heat_capacity * p.cell_size))
        self._pair_seg, self._pair_seg_b = _segments(self._pair_b)
        self._pair_every = np.array_equal(self._pair_seg_b, np.arange(n))  # a segment per building, in order
        # Air lives in a zero-bordered (nx+2)×(ny+2) array: the border is the off-grid zero padding.
        self.nx, self.ny = pre.nx, pre.ny
        self._pad = np.zeros((self.nx + 2, self.ny + 2), dtype=AIR_DTYPE)
        self._air_flat = self._pad.reshape(-1)
        ci, cj = pair_cell // self.ny, pair_cell % self.ny
        self._pair_pad = (ci + 1) * (self.ny + 2) + (cj + 1)
        # Cells under two footprints need an accumulating update; all others a plain store.
        shared = np.bincount(self._pair_pad, minlength=self._air_flat.size)[self._pair_pad] > 1
        self._single = np.flatnonzero(~shared)
        self._shared = np.flatnonzero(shared)
        self._single_cell = self._pair_pad[self._single]
        self._shared_cell = self._pair_pad[self._shared]
        self._shared_cells = np.unique(self._shared_cell)
        # Per building, the padded-grid box of its cells (for the active region).
        self._b_lo_i = np.full(n, np.iinfo(np.int64).max)
        self._b_hi_i = np.full(n, -1)
        self._b_lo_j = np.full(n, np.iinfo(np.int64).max)
        self._b_hi_j = np.full(n, -1)
        np.minimum.at(self._b_lo_i, self._pair_b, ci + 1)
        np.maximum.at(self._b_hi_i, self._pair_b, ci + 1)
        np.minimum.at(self._b_lo_j, self._pair_b, cj + 1)
        np.maximum.at(self._b_hi_j, self._pair_b, cj + 1)
        self._has_cells = self._b_hi_i >= 0
        # Small grids are diffused whole: cheaper than keeping track of an active region.
        self._full_grid = self.nx * self.ny <= FULL_GRID_CELLS
        self._rows = np.zeros((self.nx, self.ny + 2), dtype=AIR_DTYPE)
        self._ring = np.zeros((self.nx, self.ny), dtype=AIR_DTYPE)
        # Radiation links sorted by receiver, for the same segment sums.
        order = np.argsort(pre.link_dst, kind="stable")
        self._link_src, self._link_w = pre.link_src[order], pre.link_weight[order]
        self._link_seg, self._link_seg_b = _segments(pre.link_dst[order])
        self._link_every = np.array_equal(self._link_seg_b, np.arange(n))
        self.reset()

    # ----------------------------------------------------------------------------------------------- state
    def reset(self) -> None:
        """Back to the unburnt start (no energy, full fuel, no water, cold air); keeps the precomputation."""
        self.energy = np.zeros(self.n)
        self.fuel = self.initial_fuel.copy()
        self.water = np.zeros(self.n, dtype=np.int64)
        self.watered = np.zeros(self.n, dtype=bool)
        self._pad[:] = 0.0
        # Active air region (padded-grid [i0, i1) × [j0, j1)); None = all air is cold.
        self._box: tuple[int, int, int, int] | None = None
        self.time = 0
        self._burns = np.zeros(self.n, dtype=np.int64)  # burning steps so far, per building (the kernel's noise)

    @property
    def air(self) -> np.ndarray:
        """Air cell temperatures, nx × ny (a view)."""
        return self._pad[1:-1, 1:-1]

    @property
    def temperature(self) -> np.ndarray:
        return self.energy * self._inv_cap

    @property
    def fuel_fraction(self) -> np.ndarray:
        return np.where(
            self.initial_fuel > 0, self.fuel / np.where(self.initial_fuel > 0, self.initial_fuel, 1.0), 1.0
        )

    @property
    def fieryness(self) -> np.ndarray:
        return _fieryness_codes(
            self._conditions,
            self.temperature,
            self.fuel,
            self.initial_fuel,
            self._high_fuel,
            self._low_fuel,
            self.watered,
            self.inflammable,
            self.ignition_temperature,
        )

    def can_ignite(self) -> np.ndarray:
        """Mask of buildings the ignition simulator may ignite: inflammable with fieryness 0 or 4 (§1.7)."""
        f = self.fieryness
        return self.inflammable & ((f == UNBURNT) | (f == WATER_DAMAGE))

    def ignite(self, indices) -> None:
        """Start fires: E = 1.5·T_ign·C (overwriting the energy) in the inflammable ones of `indices`."""
        idx = np.atleast_1d(np.asarray(indices, dtype=np.int64))
        idx = idx[self.inflammable[idx]]
        self.energy[idx] = self.params.ignition_factor * self.ignition_temperature[idx] * self.capacity[idx]

    # ------------------------------------------------------------------------------------------------ step
    def step(self, water: np.ndarray | None = None) -> None:
        """One fire-simulator cycle (§1.5 steps 2–8). `water`: int [N] delivered to each building now."""
        if water is not None:
            water = np.asarray(water)
            if np.count_nonzero(water):  # most steps deliver none: one test (count_nonzero: no .any() wrapper)
                got = water > 0
                if np.count_nonzero(got):
                    self.water += water.astype(np.int64)
                    self.watered |= got
        self._burn()
        self._cool()
        self._diffuse()
        self._exchange()
        self._radiate()
        self._cool()
        self.time += 1

    def _burn(self) -> None:
        p = self.params
        e, fuel = self.energy, self.fuel
        t = e * self._inv_cap
        mask = t >= self.ignition_temperature
        mask &= self._burnable
        mask &= fuel > 0
        idx = mask.nonzero()[0]
        if idx.size == 0:
            return
        f0 = self.initial_fuel[idx]
        if self._kernel_noise is not None:
            k = self._burns[idx]
            if k.max() >= self._kernel_noise.size:  # a building that burned that long: draw the stream further
                self._kernel_noise = gaussians(p.kernel_noise_seed, 2 * int(k.max()) + 1)
            g = p.burn_rate_mean + p.burn_rate_sd * self._kernel_noise[k]
            self._burns[idx] = k + 1
        elif p.burn_rate_sd > 0:
            g = self.rng.normal(p.burn_rate_mean, p.burn_rate_sd, idx.size)
        else:
            g = p.burn_rate_mean
        left = fuel[idx]
        frac = np.maximum(p.min_burn_fraction, t[idx] / 1000.0 * (left / f0) * g)
        burnt = np.minimum(left, f0 * frac)
        e[idx] += burnt
        fuel[idx] = left - burnt

    def _cool(self) -> None:
        """Water cooling pass (§1.5 step 4): integer water, surplus kept for later passes."""
        if not np.count_nonzero(self.water):
            return
        idx = ((self.water > 0) & (self.energy > 0)).nonzero()[0]
        if idx.size == 0:
            return
        if idx.size <= SCALAR_COOL_MAX:
            self._cool_each(idx.tolist())
        else:
            self._cool_all(idx)

    def _cool_all(self, idx: np.ndarray) -> None:
        p = self.params
        e = self.energy[idx]
        w = self.water[idx]
        # Fieryness 1–3 ("on fire") is exactly: T ≥ T_ign, F > 0, inflammable (§1.6).
        on_fire = e * self._inv_cap[idx] >= self.ignition_temperature[idx]
        on_fire &= self.fuel[idx] > 0
        on_fire &= self.inflammable[idx]
        k = np.where(on_fire, p.water_thermal_capacity, p.gamma * p.water_thermal_capacity)
        q = w * k
        enough = q <= e
        self.energy[idx] = np.where(enough, e - q, 0.0)
        used = np.where(enough, w, np.floor(w * e / np.where(q > 0, q, 1.0)).astype(np.int64))
        self.water[idx] = w - used

    def _cool_each(self, idx: list[int]) -> None:
        """`_cool_all` one building at a time, in Python floats (IEEE doubles, the same operations in the same
        order, so the same bits): a few watered buildings cost less than two dozen array operations."""
        p = self.params
        on_fire_k, off_fire_k = p.water_thermal_capacity, p.gamma * p.water_thermal_capacity
        energy, water, inv_cap, t_ign = self.energy, self.water, self._inv_cap, self.ignition_temperature
        fuel, inflammable = self.fuel, self.inflammable
        for i in idx:
            e = float(energy[i])
            w = int(water[i])
            on_fire = e * float(inv_cap[i]) >= float(t_ign[i]) and fuel[i] > 0 and inflammable[i]
            q = w * (on_fire_k if on_fire else off_fire_k)
            if q <= e:
                energy[i] = e - q
                water[i] = 0
            else:
                energy[i] = 0.0
                water[i] = w - math.floor(w * e / (q if q > 0 else 1.0))

    def _warm_box(self) -> tuple[int, int, int, int] | None:
        """Padded-grid box of the cells under buildings warmer than NEGLIGIBLE_HEAT (those can heat the air)."""
        warm = np.flatnonzero((self.energy > self._warm_energy) & self._has_cells)
        if warm.size == 0:
            return None
        return (
            int(self._b_lo_i[warm].min()),
            int(self._b_hi_i[warm].max()) + 1,
            int(self._b_lo_j[warm].min()),
            int(self._b_hi_j[warm].max()) + 1,
        )

    def _diffuse(self) -> None:
        """§1.5 step 5: T' = max(0, λ(T + α(N̄ − T))), N̄ the 8-neighbour mean with zero padding.

        Computed on the box of heated cells grown by one cell (all other cells are 0 and stay 0). Afterwards
        the remembered box is the heated cells' box joined with the cells of warm buildings, so it holds
        every cell the exchange sub-step can heat.
        """
        if self._full_grid:
            self._diffuse_full()
            return
        warm = self._warm_box()
        box = self._box
        if box is not None:
            i0, i1 = max(1, box[0] - 1), min(self.nx + 1, box[1] + 1)
            j0, j1 = max(1, box[2] - 1), min(self.ny + 1, box[3] + 1)
            p = self.params
            src = self._pad[i0 - 1 : i1 + 1, j0 - 1 : j1 + 1]
            rows = src[:-2] + src[1:-1] + src[2:]
            ring = rows[:, :-2] + rows[:, 1:-1]
            ring += rows[:, 2:]
            centre = src[1:-1, 1:-1]
            ring -= centre
            a = p.energy_loss * (1.0 - p.air_to_air_flow)
            ring *= p.energy_loss * p.air_to_air_flow / 8.0
            if a != 0.0:
                ring += a * centre
            ring[ring < NEGLIGIBLE_HEAT] = 0.0  # also the max(0, ·)
            self._pad[i0:i1, j0:j1] = ring
            nz_i = np.flatnonzero(ring.any(axis=1))
            if nz_i.size:
                nz_j = np.flatnonzero(ring.any(axis=0))
                box = (i0 + int(nz_i[0]), i0 + int(nz_i[-1]) + 1, j0 + int(nz_j[0]), j0 + int(nz_j[-1]) + 1)
            else:
                box = None
        if warm is not None:
            box = (
                warm
                if box is None
                else (min(box[0], warm[0]), max(box[1], warm[1]), min(box[2], warm[2]), max(box[3], warm[3]))
            )
        self._box = box

    def _diffuse_full(self) -> None:
        """`_diffuse` over the whole grid, into preallocated buffers (small maps)."""
        p = self.params
        src, rows, ring = self._pad, self._rows, self._ring
        np.add(src[:-2], src[1:-1], out=rows)
        rows += src[2:]
        np.add(rows[:, :-2], rows[:, 1:-1], out=ring)
        ring += rows[:, 2:]
        centre = src[1:-1, 1:-1]
        ring -= centre
        ring *= p.energy_loss * p.air_to_air_flow / 8.0
        a = p.energy_loss * (1.0 - p.air_to_air_flow)
        if a != 0.0:
            ring += a * centre
        ring[ring < NEGLIGIBLE_HEAT] = 0.0  # also the max(0, ·)
        centre[...] = ring
        self._box = (1, self.nx + 1, 1, self.ny + 1)

    def _exchange(self) -> None:
        """§1.5 step 6, simultaneous (Jacobi): each pair moves α·S·p·(T_c − T_b) from cell to building.

        Cells colder than NEGLIGIBLE_HEAT afterwards are set to 0; such a cell can only lie outside the
        remembered box if a building barely warmer than ambient heated it.
        """
        if self._box is None and not np.count_nonzero(self.energy):
            return
        t_b = (self.energy * self._inv_cap).astype(AIR_DTYPE)
        t_c = self._air_flat[self._pair_pad]
        q = t_c - t_b[self._pair_b]
        q *= self._pair_coef
        gained = np.add.reduceat(q, self._pair_seg, dtype=np.float64)
        if self._pair_every:  # the same sums, added without a gather and scatter
            self.energy += gained
        else:
            self.energy[self._pair_seg_b] += gained
        q *= self._inv_cell_capacity  # now the cell's temperature change
        t_c -= q
        t_c[t_c < NEGLIGIBLE_HEAT] = 0.0
        if self._shared.size == 0:
            self._air_flat[self._pair_pad] = t_c
            return
        self._air_flat[self._single_cell] = t_c[self._single]
        np.subtract.at(self._air_flat, self._shared_cell, q[self._shared])
        cells = self._air_flat[self._shared_cells]
        cells[cells < NEGLIGIBLE_HEAT] = 0.0
        self._air_flat[self._shared_cells] = cells

    def _radiate(self) -> None:
        """§1.5 step 7: R_b = min(E_b, κσ·A_wall·(T_b + 293)⁴); E += Wᵀr − r."""
        e = self.energy
        r = e * self._inv_cap
        r += self.params.ambient_offset
        r *= r
        r *= r
        r *= self._rad_coef
        np.minimum(e, r, out=r)  # energies are never negative, so cold buildings give r = 0
        if self._link_w.size:
            received = np.add.reduceat(self._link_w * r[self._link_src], self._link_seg)
            if self._link_every:
                e += received
            else:
                e[self._link_seg_b] += received
        e -= r


def _segments(sorted_keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(start index, key) of each run of equal values in a sorted array, for np.add.reduceat."""
    if sorted_keys.size == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    starts = np.flatnonzero(np.r_[True, sorted_keys[1:] != sorted_keys[:-1]])
    return starts, sorted_keys[starts]


_PRECOMPUTED: weakref.WeakKeyDictionary[City, FirePrecomputed] = weakref.WeakKeyDictionary()


def cached_fire_model(city: City, params: FireParams | None, rng: np.random.Generator) -> FireModel:
    """A `FireEnv` fire factory that keeps each city's precomputation in memory while the city lives: an
    episode's reset then costs no geometry work (training lessons and benchmark cases reuse their cities)."""
    params = params or FireParams()
    pre = _PRECOMPUTED.get(city)
    if pre is None:
        pre = _PRECOMPUTED[city] = precompute(city, params)
    return FireModel(city, params, rng=rng, precomputed=pre)
