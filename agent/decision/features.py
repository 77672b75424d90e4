"""The paper's state features (seed §4.1) computed from a `FireView`, and the 270-state index.

Four features describe a burning city:

``free_edges`` (0–4)
    How many sides the fire can still spread to. The paper draws grid cities (its Fig. 2: a fire that can only
    spread leftwards has one free edge). Real maps are polygons, so we define it by **compass sectors of the
    fire front**: for every fire-neighbour pair (b, c) of the map's neighbour structure
    (`MapStatic.neighbour_ptr/idx`, built by `agent.fireview.fire_neighbours`) where b is on fire (codes 1–3)
    and c can still catch fire (inflammable, not on fire, fuel left: codes 0, 4, 5, 6, 7), the direction
    c − b falls in one of four 90° sectors centred on N (+y), E (+x), S (−y), W (−x). A sector is *free* when at
    least one such pair points into it; ``free_edges`` counts free sectors. Directions exactly on a diagonal
    (|dx| == |dy|) go to N or S, so the rule is total and deterministic. On a 4-connected grid this is the
    paper's count of open sides; a fire boxed in by burnt-out, non-inflammable or no buildings has 0.

``distance_from_center`` (0 low, 1 medium, 2 high)
    Distance from the city centre (`MapStatic.centre`) to the nearest building on fire, as a fraction of the
    map's extent (`MapStatic.extent`, the bounding-box diagonal).

``distance_from_civilian`` (0 low, 1 medium, 2 high)
    Smallest distance between a building on fire and a living civilian (HP > 0) the view knows of, as a
    fraction of the extent. **No living civilian known → 2 (high)**: nothing to protect is the far case.

``volume`` (0 veryLow, 1 low, 2 medium, 3 high, 4 veryHigh, 5 huge)
    Total volume of the buildings on fire as a fraction of the map's total *inflammable* building volume
    (only inflammable buildings can ever burn, so 1.0 means the whole city is alight).

Binning: for edges ``e_0 < e_1 < …`` a value v gets level ``#{k : e_k <= v}``, i.e. an edge is the inclusive
lower bound of the next level. The edges are relative to the map, so one table serves every map; they are
stored with the Q-table (`FeatureBins.to_json`).

**The 270 discrepancy.** The seed says "5×3×3×7 = 270 different states", which does not multiply out
(5·3·3·7 = 315). It also lists exactly six volume levels, and 5·3·3·6 = 270, so we use six volume levels and
270 states.

**No fire** (no building with code 1–3) is not a state: `compute_features` returns None and there is nothing
to decide.
"""

from __future__ import annotations

import json
import weakref
from dataclasses import dataclass

import numpy as np

from agent.fireview import BURNT_OUT, NEIGHBOUR_RADIUS_MM, FireView, MapStatic, on_fire

FREE_EDGE_LEVELS = 5
DISTANCE_LEVELS = 3
VOLUME_LEVELS = 6
NUM_STATES = FREE_EDGE_LEVELS * DISTANCE_LEVELS * DISTANCE_LEVELS * VOLUME_LEVELS  # 270
NUM_ACTIONS = 4

# Names and level counts of the state layout; stored with every Q-table and checked on load.
FEATURE_LAYOUT = (
    ("free_edges", FREE_EDGE_LEVELS),
    ("distance_from_center", DISTANCE_LEVELS),
    ("distance_from_civilian", DISTANCE_LEVELS),
    ("volume", VOLUME_LEVELS),
)
# Bump when the meaning of a feature changes (not its bin edges): tables of another definition are refused.
# Tables record this; it names the neighbour radius freeEdges depends on, so a changed radius refuses old tables.
FEATURE_DEFINITION = (f"compass-sector-free-edges-{NEIGHBOUR_RADIUS_MM / 1000:g}m"
                      "/nearest-fire-distances/inflammable-volume-fraction/v2")

# Compass sectors, in the order N, E, S, W.
SECTOR_NAMES = ("N", "E", "S", "W")

LOW, MEDIUM, HIGH = 0, 1, 2


@dataclass(frozen=True)
class FeatureBins:
    """Bin edges of the three continuous features, relative to the map.

    `center_edges` and `civilian_edges` are fractions of `MapStatic.extent`; `volume_edges` are fractions of
    the total inflammable building volume. Each tuple is strictly increasing.
    """

    center_edges: tuple[float, float] = (0.10, 0.25)
    civilian_edges: tuple[float, float] = (0.03, 0.10)
    volume_edges: tuple[float, float, float, float, float] = (0.005, 0.02, 0.05, 0.10, 0.20)

    def __post_init__(self) -> None:
        for name, edges, n in (
            ("center_edges", self.center_edges, DISTANCE_LEVELS - 1),
            ("civilian_edges", self.civilian_edges, DISTANCE_LEVELS - 1),
            ("volume_edges", self.volume_edges, VOLUME_LEVELS - 1),
        ):
            values = tuple(float(e) for e in edges)
            if len(values) != n:
                raise ValueError(f"FeatureBins.{name}: need {n} edges, got {len(values)}")
            if not all(np.isfinite(values)) or any(e < 0 for e in values):
                raise ValueError(f"FeatureBins.{name}: edges must be finite and >= 0, got {values}")
            if any(b <= a for a, b in zip(values, values[1:], strict=False)):
                raise ValueError(f"FeatureBins.{name}: edges must be strictly increasing, got {values}")
            object.__setattr__(self, name, values)

    @staticmethod
    def default() -> FeatureBins:
        return FeatureBins()

    def to_json(self) -> dict:
        return {
            "definition": FEATURE_DEFINITION,
            "center_edges": list(self.center_edges),
            "civilian_edges": list(self.civilian_edges),
            "volume_edges": list(self.volume_edges),
        }

    @staticmethod
    def from_json(data: dict) -> FeatureBins:
        """Inverse of `to_json`. Raises ValueError on a different feature definition or malformed edges."""
        if not isinstance(data, dict):
            raise ValueError(f"feature bins must be a JSON object, got {type(data).__name__}")
        definition = data.get("definition")
        if definition != FEATURE_DEFINITION:
            raise ValueError(f"feature definition {definition!r} differs from this code's {FEATURE_DEFINITION!r}")
        try:
            return FeatureBins(
                center_edges=tuple(data["center_edges"]),
                civilian_edges=tuple(data["civilian_edges"]),
                volume_edges=tuple(data["volume_edges"]),
            )
        except (KeyError, TypeError) as exc:
            raise ValueError(f"malformed feature bins: {exc}") from None

    def dumps(self) -> str:
        return json.dumps(self.to_json(), sort_keys=True)


@dataclass(frozen=True)
class Features:
    """One situation: the four discrete features of seed §4.1."""

    free_edges: int  # 0..4
    distance_from_center: int  # 0 low, 1 medium, 2 high
    distance_from_civilian: int  # 0 low, 1 medium, 2 high (also: no living civilian known)
    volume: int  # 0 veryLow .. 5 huge

    def __post_init__(self) -> None:
        for (name, levels), value in zip(FEATURE_LAYOUT, self.as_tuple(), strict=True):
            if not 0 <= int(value) < levels:
                raise ValueError(f"Features.{name} = {value} outside 0..{levels - 1}")
            object.__setattr__(self, name, int(value))

    def as_tuple(self) -> tuple[int, int, int, int]:
        return (self.free_edges, self.distance_from_center, self.distance_from_civilian, self.volume)


def state_index(features: Features) -> int:
    """Mixed-radix index of a situation, 0..269 (free_edges most significant, volume least)."""
    f = features
    return ((f.free_edges * DISTANCE_LEVELS + f.distance_from_center) * DISTANCE_LEVELS
            + f.distance_from_civilian) * VOLUME_LEVELS + f.volume


def state_features(index: int) -> Features:
    """Inverse of `state_index`."""
    if not 0 <= int(index) < NUM_STATES:
        raise ValueError(f"state index {index} outside 0..{NUM_STATES - 1}")
    rest, volume = divmod(int(index), VOLUME_LEVELS)
    rest, civilian = divmod(rest, DISTANCE_LEVELS)
    free, center = divmod(rest, DISTANCE_LEVELS)
    return Features(free, center, civilian, volume)


# --------------------------------------------------------------------------------------------------------
# Per-map precomputation, cached by MapStatic object (MapStatic is immutable and compared by identity).


@dataclass(frozen=True, eq=False)
class MapCache:
    """What the per-step path needs from a MapStatic, computed once."""

    extent: float  # mm, never 0 (a one-building map uses 1 mm)
    centre: np.ndarray  # float64 [2]
    xy_c: np.ndarray  # float64 [N, 2] centres relative to the map centre (keeps squared distances exact-ish)
    fire_rows: np.ndarray  # float64 [N, 4] rows (x, y, x² + y², 1) of xy_c, for one-product squared distances
    dist_center: np.ndarray  # float64 [N] mm from the city centre
    volume: np.ndarray  # float64 [N] m³
    inflammable_volume: float  # m³, never 0
    inflammable: np.ndarray  # bool [N]
    ids: np.ndarray  # int64 [N]
    edge_src: np.ndarray  # int64 [M] neighbour pairs (src, dst), both directions
    edge_dst: np.ndarray  # int64 [M]
    edge_sector: np.ndarray  # int64 [M] compass sector of dst − src: 0 N, 1 E, 2 S, 3 W


_MAP_CACHE: weakref.WeakKeyDictionary[MapStatic, MapCache] = weakref.WeakKeyDictionary()


def compass_sector(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Sector of a direction: 0 N, 1 E, 2 S, 3 W; diagonals (|dx| == |dy|) go to N/S."""
    vertical = np.abs(dy) >= np.abs(dx)
    return np.where(vertical, np.where(dy >= 0, 0, 2), np.where(dx > 0, 1, 3)).astype(np.int64)


def map_cache(static: MapStatic) -> MapCache:
    cached = _MAP_CACHE.get(static)
    if cached is not None:
        return cached
    n = static.n_buildings
    centre = np.asarray(static.centre, dtype=np.float64)
    xy_c = static.building_xy - centre
    volume = np.asarray(static.volume, dtype=np.float64)
    inflammable = np.asarray(static.inflammable, dtype=bool)
    counts = np.diff(static.neighbour_ptr)
    src = np.repeat(np.arange(n, dtype=np.int64), counts)
    dst = np.asarray(static.neighbour_idx, dtype=np.int64)
    delta = static.building_xy[dst] - static.building_xy[src]
    cached = MapCache(
        extent=static.extent if static.extent > 0 else 1.0,
        centre=centre,
        xy_c=xy_c,
        fire_rows=np.column_stack([xy_c, np.einsum("ij,ij->i", xy_c, xy_c), np.ones(n)]),
        dist_center=np.hypot(xy_c[:, 0], xy_c[:, 1]),
        volume=volume,
        inflammable_volume=float(volume[inflammable].sum()) or 1.0,
        inflammable=inflammable,
        ids=np.asarray(static.building_ids, dtype=np.int64),
        edge_src=src,
        edge_dst=dst,
        edge_sector=compass_sector(delta[:, 0], delta[:, 1]),
    )
    _MAP_CACHE[static] = cached
    return cached


# --------------------------------------------------------------------------------------------------------
# Per-view analysis shared by the features and the actions, so one decision computes each thing once.


@dataclass(eq=False)
class FireAnalysis:
    """Derived arrays of one view. `fire_idx` holds the building indices on fire, ascending."""

    view: FireView
    cache: MapCache
    burning: np.ndarray  # bool [N]
    fire_idx: np.ndarray  # int64 [K]
    _civ_d2: np.ndarray | None = None  # [K, C] squared mm, fires × living civilians
    _civ_done: bool = False

    def _civilian_d2(self) -> np.ndarray | None:
        if not self._civ_done:
            self._civ_d2 = _civilian_sq_distances(self)
            self._civ_done = True
        return self._civ_d2

    def civilian_min_distance(self) -> float | None:
        """mm between the closest (building on fire, living civilian) pair; None if no living civilian."""
        d2 = self._civilian_d2()
        return None if d2 is None else float(np.sqrt(max(float(d2.min()), 0.0)))

    def civilian_sq_distance(self) -> np.ndarray | None:
        """Squared mm from each building on fire to its nearest living civilian [K]; None if none alive."""
        d2 = self._civilian_d2()
        return None if d2 is None else np.maximum(d2.min(axis=1), 0.0)


def analyse(view: FireView) -> FireAnalysis:
    burning = on_fire(np.asarray(view.fieryness))
    return FireAnalysis(view, map_cache(view.static), burning, np.flatnonzero(burning))


def _civilian_sq_distances(a: FireAnalysis) -> np.ndarray | None:
    view = a.view
    alive = np.asarray(view.civilian_hp) > 0
    if not alive.any() or a.fire_idx.size == 0:
        return None
    civ = np.asarray(view.civilian_xy, dtype=np.float64).reshape(-1, 2)[alive] - a.cache.centre
    # |f − c|² = |f|² + |c|² − 2 f·c as ONE product of (x, y, |f|², 1) rows with (−2cx, −2cy, 1, |c|²) columns:
    # several times faster than a [K, C] difference array (whose temporaries dominate). einsum, not `@`: BLAS
    # would start threads for big fires, and on a machine shared with the kernel their latency spikes past
    # 1 ms. With whole-mm coordinates every term is an exact float64, so equal distances stay equal
    # (deterministic ties) and bin edges are hit exactly.
    civ_cols = np.empty((4, civ.shape[0]))
    civ_cols[0], civ_cols[1] = -2.0 * civ[:, 0], -2.0 * civ[:, 1]
    civ_cols[2], civ_cols[3] = 1.0, np.einsum("ij,ij->i", civ, civ)
    return np.einsum("ik,kj->ij", a.cache.fire_rows[a.fire_idx], civ_cols)  # (k, j) layout: 4× faster einsum


def _level(value: float, edges: tuple[float, ...]) -> int:
    return int(np.searchsorted(np.asarray(edges), value, side="right"))


def free_edges(a: FireAnalysis) -> int:
    """Number of compass sectors the fire can still spread into (see the module docstring)."""
    c = a.cache
    fier = np.asarray(a.view.fieryness)
    # Can catch fire: inflammable, not on fire, fuel left (codes 0, 4–7).
    can_catch = c.inflammable & ~a.burning & (fier != BURNT_OUT)
    open_pairs = a.burning[c.edge_src] & can_catch[c.edge_dst]
    return int(np.count_nonzero(np.bincount(c.edge_sector[open_pairs], minlength=4)))


def features_of(a: FireAnalysis, bins: FeatureBins) -> Features | None:
    if a.fire_idx.size == 0:
        return None
    c = a.cache
    center = float(c.dist_center[a.fire_idx].min()) / c.extent
    civ = a.civilian_min_distance()
    civilian = HIGH if civ is None else _level(civ / c.extent, bins.civilian_edges)
    volume = float(c.volume[a.fire_idx].sum()) / c.inflammable_volume
    return Features(
        free_edges=free_edges(a),
        distance_from_center=_level(center, bins.center_edges),
        distance_from_civilian=civilian,
        volume=_level(volume, bins.volume_edges),
    )


def compute_features(view: FireView, me: int, bins: FeatureBins | None = None) -> Features | None:
    """The situation seen by brigade `me` (index into `view.brigade_*`); None when nothing is on fire.

    The features describe the city, not the brigade, so `me` does not change them today; it is part of the
    signature so a world that gives each brigade its own partial view can pass it through unchanged.
    """
    del me  # the same situation for every brigade of the view
    return features_of(analyse(view), bins or FeatureBins.default())
