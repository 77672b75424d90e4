"""The city model every part of sim_lite works on: buildings, roads, the movement graph and a scenario.

Both sources of cities produce a `City`: the RCRS map loader (GML + scenario.xml, SIMULATION.md §6) and
the procedural generator used by the training lessons. Units are the kernel's: mm, m², entity ids.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from agent.fireview import MapStatic

# Entity type codes (PROTOCOL.md §3.1) used as building / road kinds.
BUILDING, REFUGE, GAS_STATION, FIRE_STATION, AMBULANCE_CENTRE, POLICE_OFFICE = 4356, 4357, 4359, 4360, 4361, 4362
ROAD, HYDRANT = 4354, 4358
NON_INFLAMMABLE = (REFUGE, FIRE_STATION, AMBULANCE_CENTRE, POLICE_OFFICE)


@dataclass(frozen=True)
class Scenario:
    """What `scenario.xml` says (SIMULATION.md §6): entity ids; human entries are start-area ids, repeatable."""

    fires: tuple[int, ...] = ()
    refuges: tuple[int, ...] = ()
    hydrants: tuple[int, ...] = ()
    gas_stations: tuple[int, ...] = ()
    fire_stations: tuple[int, ...] = ()
    police_offices: tuple[int, ...] = ()
    ambulance_centres: tuple[int, ...] = ()
    civilians: tuple[int, ...] = ()
    fire_brigades: tuple[int, ...] = ()
    police_forces: tuple[int, ...] = ()
    ambulance_teams: tuple[int, ...] = ()
    # Bed capacity of each refuge, aligned with `refuges` (scenario `bedCapacity`, default 1000); may be empty.
    refuge_beds: tuple[int, ...] = ()


@dataclass(eq=False)
class City:
    """A map with its scenario applied (refuges, hydrants … already re-typed).

    Building arrays are aligned by index; `building_apexes[i]` is building i's outline as an ordered ring of
    vertices (k × 2, mm, no repeated closing point). Roads likewise. `area_neighbours` is the movement graph:
    area id -> ids of the areas it shares a passable edge with (roads and buildings alike).
    `building_edge_neighbours[i][k]` is the area across building i's edge k (apex k -> apex k+1), 0 for a wall
    (GML `rcr:neighbour`); None when the source has no per-edge data (line-of-sight perception then infers the
    doors, see `sim_lite.perception.building_doors`).
    """

    name: str
    building_ids: np.ndarray  # int64 [N]
    building_urn: np.ndarray  # int64 [N]: BUILDING, REFUGE, GAS_STATION, FIRE_STATION, ...
    building_apexes: list[np.ndarray]  # N rings, float64 [k, 2] mm
    building_xy: np.ndarray  # float64 [N, 2] area-weighted centroid, truncated to int as the GIS does
    ground_area: np.ndarray  # int64 [N] m², int(|shoelace|)
    floors: np.ndarray  # int64 [N]
    code: np.ndarray  # int64 [N] 0 wood, 1 steel, 2 concrete
    importance: np.ndarray  # int64 [N]
    road_ids: np.ndarray  # int64 [R]
    road_urn: np.ndarray  # int64 [R]: ROAD or HYDRANT
    road_apexes: list[np.ndarray]
    road_xy: np.ndarray  # float64 [R, 2]
    area_neighbours: dict[int, tuple[int, ...]]
    scenario: Scenario = field(default_factory=Scenario)
    building_edge_neighbours: list[np.ndarray] | None = None  # N arrays of int64 [k]

    @property
    def n_buildings(self) -> int:
        return int(self.building_ids.shape[0])

    @property
    def inflammable(self) -> np.ndarray:
        return ~np.isin(self.building_urn, NON_INFLAMMABLE)

    def area_xy(self, area_id: int) -> np.ndarray:
        """Centre of a building or road by id."""
        i = self._building_index().get(area_id)
        if i is not None:
            return self.building_xy[i]
        j = self._road_index()[area_id]
        return self.road_xy[j]

    def _building_index(self) -> dict[int, int]:
        if not hasattr(self, "_bidx"):
            self._bidx = {int(b): i for i, b in enumerate(self.building_ids)}
        return self._bidx

    def _road_index(self) -> dict[int, int]:
        if not hasattr(self, "_ridx"):
            self._ridx = {int(r): i for i, r in enumerate(self.road_ids)}
        return self._ridx

    def building_index(self, building_id: int) -> int:
        return self._building_index()[int(building_id)]

    def map_static(self) -> MapStatic:
        """The decision module's static view of this city (bounds over all building apexes)."""
        if not hasattr(self, "_static"):
            pts = np.concatenate(self.building_apexes) if self.building_apexes else np.zeros((0, 2))
            bounds = (
                (float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()), float(pts[:, 1].max()))
                if len(pts)
                else None
            )
            refuges = np.flatnonzero(self.building_urn == REFUGE)
            hydrants = np.flatnonzero(self.road_urn == HYDRANT)
            self._static = MapStatic.build(
                self.building_ids,
                self.building_xy,
                self.ground_area,
                self.floors,
                self.code,
                self.inflammable,
                refuge_ids=self.building_ids[refuges],
                refuge_xy=self.building_xy[refuges],
                hydrant_ids=self.road_ids[hydrants],
                hydrant_xy=self.road_xy[hydrants],
                bounds=bounds,
            )
        return self._static
