"""`FireView`: the one contract between a world (the live kernel or sim_lite) and the decision module.

A world builds a `FireView` every step from what it knows; the decision module reads nothing else, so a
Q-table means the same thing in both worlds. Everything is in the kernel's units: millimetres for
positions, m² for areas, integer water units, fieryness codes 0–8 (PROTOCOL.md §5.6).

Static parts (ids, centres, areas, the neighbour structure) are built once per map in a `MapStatic` and
shared by every view of that map; only the dynamic arrays change from step to step.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

# Fieryness codes (PROTOCOL.md §5.6). "On fire" is HEATING, BURNING or INFERNO.
UNBURNT, HEATING, BURNING, INFERNO = 0, 1, 2, 3
WATER_DAMAGE, MINOR_DAMAGE, MODERATE_DAMAGE, SEVERE_DAMAGE, BURNT_OUT = 4, 5, 6, 7, 8
# Short names of the codes 0-8, for column headers and labels.
FIERYNESS_NAMES = ("unburnt", "heating", "burning", "inferno", "watered", "minor", "moderate", "severe", "burnt out")
#: Codes of a building that has never burnt: untouched, or watered while not burning (its fuel is whole).
NEVER_BURNT = (UNBURNT, WATER_DAMAGE)
#: Refuge fieryness codes at which the fire simulator refuses to refill (PROTOCOL.md §5.2).
REFUGE_NO_REFILL_FIERYNESS = frozenset((INFERNO, MODERATE_DAMAGE, SEVERE_DAMAGE))

FLOOR_HEIGHT_M = 3.0  # the fire simulator's hard-coded floor height (SIMULATION.md §1.1)
IGNITION_ENERGY_FACTOR = 1.5  # ignition sets a building's energy to this × its ignition point × C (§1.7)
HP_MAX = 10000  # every human's starting HP in RCRS (PROTOCOL.md §5.7)

# Buildings whose centres are closer than this (mm) are fire neighbours; see `fire_neighbours`.
# 50 m leaves 4 % of Sakae's buildings without a neighbour (30 m left 38 %); radiation reaches that far.
NEIGHBOUR_RADIUS_MM = 50000.0


_ON_FIRE_CODES = np.zeros(BURNT_OUT + 1, dtype=bool)
_ON_FIRE_CODES[HEATING:INFERNO + 1] = True


def on_fire(fieryness: np.ndarray) -> np.ndarray:
    """Boolean mask of buildings that are burning (codes 1–3).

    Integer codes are looked up in a table (one array operation; the tactics ask several times a step), codes
    outside 0–8 clipped to 0 or 8, which are not burning either; other values are compared."""
    f = np.asarray(fieryness)
    if f.dtype.kind == "i":
        return _ON_FIRE_CODES.take(f, mode="clip")
    return (f >= HEATING) & (f <= INFERNO)


@dataclass(frozen=True)
class FireConfig:
    """The kernel's fire-brigade limits (agent-visible `fire.*` keys, PROTOCOL.md §4.2 / §5.1–5.2)."""

    max_distance: int = 50000  # fire.extinguish.max-distance, mm
    max_water_per_step: int = 3000  # fire.extinguish.max-sum
    tank_maximum: int = 15000  # fire.tank.maximum
    refill_rate: int = 1500  # fire.tank.refill_rate (refuge)
    hydrant_refill_rate: int = 400  # fire.tank.refill_hydrant_rate

    @classmethod
    def from_config(cls, lookup: Callable[[str, int], int]) -> FireConfig:
        """Build from a config: `lookup(key, default)` returns the integer value of an agent-visible key."""
        defaults = cls()
        return cls(**{name: lookup(key, getattr(defaults, name)) for name, key in FIRE_CONFIG_KEYS.items()})


# The agent-visible config key behind each FireConfig field (PROTOCOL.md §4.2): the one mapping every world reads.
FIRE_CONFIG_KEYS = {
    "max_distance": "fire.extinguish.max-distance",
    "max_water_per_step": "fire.extinguish.max-sum",
    "tank_maximum": "fire.tank.maximum",
    "refill_rate": "fire.tank.refill_rate",
    "hydrant_refill_rate": "fire.tank.refill_hydrant_rate",
}


@dataclass(frozen=True, eq=False)
class MapStatic:
    """What a world knows of the map's buildings before anything burns. Built once per map.

    Building arrays are aligned: index i in every array is the same building. `neighbour_ptr` /
    `neighbour_idx` are a CSR adjacency over building indices (neighbours of i are
    ``neighbour_idx[neighbour_ptr[i]:neighbour_ptr[i+1]]``), built by `fire_neighbours` in both worlds.
    """

    building_ids: np.ndarray  # int64 [N] entity ids
    building_xy: np.ndarray  # float64 [N, 2] centroid, mm (the extinguish-distance reference point)
    ground_area: np.ndarray  # float64 [N] m²
    floors: np.ndarray  # int64 [N]
    material: np.ndarray  # int64 [N] building code: 0 wood, 1 steel, 2 concrete
    inflammable: np.ndarray  # bool [N]: False for refuges, fire stations, police offices, ambulance centres
    neighbour_ptr: np.ndarray  # int64 [N+1]
    neighbour_idx: np.ndarray  # int64 [M]
    bounds: tuple[float, float, float, float]  # min_x, min_y, max_x, max_y over buildings, mm
    refuge_xy: np.ndarray  # float64 [R, 2]
    refuge_ids: np.ndarray  # int64 [R]
    hydrant_xy: np.ndarray  # float64 [H, 2]
    hydrant_ids: np.ndarray  # int64 [H]
    index_of: dict[int, int] = field(default_factory=dict)  # building id -> index

    @property
    def n_buildings(self) -> int:
        return int(self.building_ids.shape[0])

    @property
    def total_area(self) -> np.ndarray:
        return self.ground_area * self.floors

    @property
    def volume(self) -> np.ndarray:
        """m³, as the fire simulator computes it: ground area × floors × 3 m."""
        return self.ground_area * self.floors * FLOOR_HEIGHT_M

    @property
    def centre(self) -> tuple[float, float]:
        """The city centre: the middle of the buildings' bounding box."""
        x0, y0, x1, y1 = self.bounds
        return ((x0 + x1) / 2.0, (y0 + y1) / 2.0)

    @property
    def extent(self) -> float:
        """Diagonal of the bounding box, mm: the map's length scale for distance bins."""
        x0, y0, x1, y1 = self.bounds
        return float(np.hypot(x1 - x0, y1 - y0))

    def neighbours(self, i: int) -> np.ndarray:
        return self.neighbour_idx[self.neighbour_ptr[i] : self.neighbour_ptr[i + 1]]

    @staticmethod
    def build(
        building_ids,
        building_xy,
        ground_area,
        floors,
        material,
        inflammable,
        refuge_ids=(),
        refuge_xy=(),
        hydrant_ids=(),
        hydrant_xy=(),
        bounds: tuple[float, float, float, float] | None = None,
    ) -> MapStatic:
        """Build from per-building sequences; computes the neighbour structure and bounds."""
        ids = np.asarray(building_ids, dtype=np.int64)
        xy = np.asarray(building_xy, dtype=np.float64).reshape(-1, 2)
        ptr, idx = fire_neighbours(xy)
        if bounds is None:
            bounds = (
                (float(xy[:, 0].min()), float(xy[:, 1].min()), float(xy[:, 0].max()), float(xy[:, 1].max()))
                if len(xy)
                else (0.0, 0.0, 0.0, 0.0)
            )
        return MapStatic(
            building_ids=ids,
            building_xy=xy,
            ground_area=np.asarray(ground_area, dtype=np.float64),
            floors=np.asarray(floors, dtype=np.int64),
            material=np.asarray(material, dtype=np.int64),
            inflammable=np.asarray(inflammable, dtype=bool),
            neighbour_ptr=ptr,
            neighbour_idx=idx,
            bounds=tuple(float(b) for b in bounds),
            refuge_xy=np.asarray(refuge_xy, dtype=np.float64).reshape(-1, 2),
            refuge_ids=np.asarray(refuge_ids, dtype=np.int64),
            hydrant_xy=np.asarray(hydrant_xy, dtype=np.float64).reshape(-1, 2),
            hydrant_ids=np.asarray(hydrant_ids, dtype=np.int64),
            index_of={int(b): i for i, b in enumerate(ids)},
        )


def fire_neighbours(xy: np.ndarray, radius: float = NEIGHBOUR_RADIUS_MM) -> tuple[np.ndarray, np.ndarray]:
    """CSR adjacency of buildings whose centres lie within `radius` mm of each other (self excluded).

    One rule for both worlds: the live agent cannot see the fire simulator's radiation weights, so
    "neighbour" is defined from centres alone, which every world has.
    """
    n = len(xy)
    if n == 0:
        return np.zeros(1, dtype=np.int64), np.zeros(0, dtype=np.int64)
    # Sort by x and sweep, so cost stays near O(n·k) on large maps.
    order = np.argsort(xy[:, 0], kind="stable")
    sx = xy[order, 0]
    rows: list[np.ndarray] = []
    for i in range(n):
        lo = np.searchsorted(sx, xy[i, 0] - radius, side="left")
        hi = np.searchsorted(sx, xy[i, 0] + radius, side="right")
        cand = order[lo:hi]
        d2 = (xy[cand, 0] - xy[i, 0]) ** 2 + (xy[cand, 1] - xy[i, 1]) ** 2
        nb = np.sort(cand[(d2 <= radius * radius) & (cand != i)])
        rows.append(nb)
    ptr = np.zeros(n + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([len(r) for r in rows])
    idx = np.concatenate(rows).astype(np.int64) if ptr[-1] else np.zeros(0, dtype=np.int64)
    return ptr, idx


@dataclass(frozen=True, eq=False)
class FireView:
    """One step's view of the fire world, as a brigade (or the team of brigades) knows it.

    Dynamic building arrays are aligned with `static`. Unknown values (a building never seen by the
    live agent) are reported as UNBURNT / temperature 0; `last_seen` says how old each value is. Civilians are those the world knows of.
    `brigade_*` arrays list the team's brigades; decisions are made for one of them, named by index `me`.
    """

    static: MapStatic
    time: int
    fieryness: np.ndarray  # int64 [N] codes 0–8
    temperature: np.ndarray  # float64 [N]
    civilian_ids: np.ndarray  # int64 [C]
    civilian_xy: np.ndarray  # float64 [C, 2] mm
    civilian_building: np.ndarray  # int64 [C] building index the civilian is in, -1 if not in a building
    civilian_hp: np.ndarray  # int64 [C] 0..10000; 0 = dead
    civilian_damage: np.ndarray  # int64 [C] HP lost per step (0 = undamaged)
    brigade_ids: np.ndarray  # int64 [B]
    brigade_xy: np.ndarray  # float64 [B, 2] mm
    brigade_water: np.ndarray  # int64 [B]
    config: FireConfig = field(default_factory=FireConfig)
    # int64 [N]: the step at which each building's state was last perceived (`agent.world.NEVER_SEEN` = -1:
    # not yet); None for a world that sees everything every step (sim_lite's omniscient view).
    last_seen: np.ndarray | None = None

    @property
    def burning(self) -> np.ndarray:
        """Boolean mask of buildings on fire (codes 1–3)."""
        return on_fire(self.fieryness)

    @property
    def has_fire(self) -> bool:
        return np.count_nonzero(self.burning) > 0  # a C call, cheaper than .any() on small arrays
