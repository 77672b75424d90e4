"""What the launcher needs to know of an RCRS GML map: which ids are buildings and roads, and where they lie.

Only ids and rough centres (mean of the face's vertices, metres) are read: enough to check a scenario
and to place a generated one. The fire model's geometry lives in sim_lite.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tools.kernel.errors import MapFilesError

_GML = "{http://www.opengis.net/gml}"
_RCR = "{urn:roborescue:map:gml}"
_XLINK = "{http://www.w3.org/1999/xlink}"


@dataclass(frozen=True)
class MapAreas:
    """Building and road ids of one GML map with their approximate centres (metres, map frame)."""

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
    """Parse `map.gml`; raise MapFilesError naming the file if it is missing or not an RCRS GML map."""
    if not gml_path.is_file():
        raise MapFilesError(f"map file not found: {gml_path}")
    try:
        root = ET.parse(gml_path).getroot()
    except ET.ParseError as exc:
        raise MapFilesError(f"{gml_path} is not valid XML: {exc}") from None
    if root.tag != f"{_RCR}map":
        raise MapFilesError(f"{gml_path} is not an RCRS GML map (root element {root.tag!r})")
    nodes: dict[str, tuple[float, float]] = {}
    for node in root.iter(f"{_GML}Node"):
        coords = node.find(f".//{_GML}coordinates")
        if coords is None or coords.text is None:
            continue
        x, y = coords.text.split(",")[:2]
        nodes[node.get(f"{_GML}id", "")] = (float(x), float(y))
    edges: dict[str, tuple[str, str]] = {}
    for edge in root.iter(f"{_GML}Edge"):
        ends = [d.get(f"{_XLINK}href", "").lstrip("#") for d in edge.findall(f"{_GML}directedNode")]
        if len(ends) == 2:
            edges[edge.get(f"{_GML}id", "")] = (ends[0], ends[1])

    def areas(tag: str) -> tuple[np.ndarray, np.ndarray]:
        ids: list[int] = []
        centres: list[tuple[float, float]] = []
        for area in root.iter(f"{_RCR}{tag}"):
            points = []
            for de in area.iter(f"{_GML}directedEdge"):
                ends = edges.get(de.get(f"{_XLINK}href", "").lstrip("#"))
                if ends is None:
                    continue
                start = ends[0] if de.get("orientation", "+") == "+" else ends[1]
                if start in nodes:
                    points.append(nodes[start])
            ids.append(int(area.get(f"{_GML}id", "-1")))
            centres.append(tuple(np.mean(points, axis=0)) if points else (0.0, 0.0))
        return np.array(ids, dtype=np.int64), np.array(centres, dtype=np.float64).reshape(-1, 2)

    b_ids, b_centres = areas("building")
    r_ids, r_centres = areas("road")
    if len(b_ids) == 0:
        raise MapFilesError(f"{gml_path} has no buildings")
    return MapAreas(b_ids, b_centres, r_ids, r_centres)
