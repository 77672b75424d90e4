"""What the launcher needs to know of an RCRS GML map: which ids are buildings and roads, and where they lie.

Only ids and rough centres (mean of the face's vertices, mm from the map's corner) are kept: enough to
check a scenario and to place a generated one. The file is read by sim_lite's GML reader, the one place that
parses the format.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim_lite.gml import MapError, read_gml_areas
from tools.kernel.errors import MapFilesError


@dataclass(frozen=True)
class MapAreas:
    """Building and road ids of one GML map with their approximate centres (mm, from the map's corner)."""

    building_ids: np.ndarray  # int64, file order
    building_centres: np.ndarray  # float64 (n, 2)
    road_ids: np.ndarray
    road_centres: np.ndarray

    @property
    def buildings(self) -> frozenset[int]:
        return frozenset(int(i) for i in self.building_ids)

    @property
    def roads(self) -> frozenset[int]:
        return frozenset(int(i) for i in self.road_ids)


def read_map_areas(gml_path: Path) -> MapAreas:
    """Parse `map.gml` with sim_lite's reader; raise MapFilesError naming the file if it is missing or not an
    RCRS GML map."""
    try:
        buildings, roads = read_gml_areas(gml_path)
    except MapError as exc:
        raise MapFilesError(str(exc)) from None
    if not buildings:
        raise MapFilesError(f"{gml_path} has no buildings")

    def table(areas) -> tuple[np.ndarray, np.ndarray]:
        ids = np.array([a.id for a in areas], dtype=np.int64)
        centres = np.array([a.apexes.mean(axis=0) for a in areas], dtype=np.float64).reshape(-1, 2)
        return ids, centres

    return MapAreas(*table(buildings), *table(roads))
