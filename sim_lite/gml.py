"""Loader for RCRS maps: `map/map.gml` + `map/scenario.xml` -> `City` (SIMULATION.md §6).

`load_map(map_dir)` accepts an RCRS map directory (holding `map/map.gml`, or `map/map.gml.xz` as the package ships
its maps) or the `map/` folder itself, and an optional explicit scenario file. It converts the GML the way the kernel's GIS does:

- node coordinates are metres; ``x_mm = (x_m − min_x_m)·1000`` truncated to whole mm, the minimum taken
  over all nodes (likewise y);
- an area's apexes are the start vertices of its directed edges (the edge's start node for orientation
  ``+``, its end node for ``-``);
- centroid = area-weighted polygon centroid truncated to int; ground area = int(|shoelace| in m²);
  floors = min(floors, 3); building code = min(code, 2);
- the scenario re-types buildings (refuge, gas station with importance 5, fire station, police office,
  ambulance centre) and roads (hydrant);
- ``rcr:neighbour`` on a face edge makes the movement graph (not a fire neighbourhood).

The GIS can draw floors and codes at random instead (`gis.map.floor-placement.random`, ...; §6): that is
`randomise_floors_and_codes`, off unless asked for; `with_floors_and_codes` takes those a kernel run drew. Every defect in the input is a `MapError` naming the
file and the element.
"""

from __future__ import annotations

import dataclasses
import logging
import lzma
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim_lite.city import (
    AMBULANCE_CENTRE,
    BUILDING,
    FIRE_STATION,
    GAS_STATION,
    HYDRANT,
    POLICE_OFFICE,
    REFUGE,
    ROAD,
    City,
    Scenario,
)
from sim_lite.geometry import centroid, signed_area
from sim_lite.rcrs_cfg import read_cfg

log = logging.getLogger(__name__)

NS_RCR = "urn:roborescue:map:gml"
NS_GML = "http://www.opengis.net/gml"
NS_XLINK = "http://www.w3.org/1999/xlink"
NS_SCENARIO = "urn:roborescue:map:scenario"

MAX_FLOOR = 3  # gis.map.max-floor
MAX_BUILDING_CODE = 2  # gis.map.max-building-code
GAS_STATION_IMPORTANCE = 5  # the GIS gives gas stations this importance
DEFAULT_BED_CAPACITY = 1000  # gis.map.refuge.default-bedCapacity

# Floor / code weights the test and Kobe gis.cfg use for the random overrides (§6).
DEFAULT_FLOOR_RATES = {1: 2, 2: 1, 3: 1}
DEFAULT_CODE_RATES = {0: 75, 1: 20, 2: 5}


class MapError(Exception):
    """A map directory, GML file or scenario that cannot be loaded; the message names file and element."""


def _q(ns: str, tag: str) -> str:
    return f"{{{ns}}}{tag}"


GML_NAMES = ("map.gml", "map.gml.xz")  # plain, or xz-compressed as the package ships its maps


def _parse_xml(path: Path) -> ET.Element:
    if not path.is_file():
        raise MapError(f"{path}: file not found")
    try:
        if path.suffix == ".xz":
            with lzma.open(path) as fh:
                return ET.parse(fh).getroot()
        return ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise MapError(f"{path}: not well-formed XML ({exc})") from None
    except (OSError, lzma.LZMAError, EOFError) as exc:
        raise MapError(f"{path}: cannot read ({exc})") from None


def resolve_map_files(map_dir: str | Path, scenario: str | Path | None = None) -> tuple[Path, Path]:
    """(map.gml or map.gml.xz, scenario.xml) of a map directory or of its `map/` folder."""
    d = Path(map_dir)
    if not d.exists():
        raise MapError(f"{d}: map directory not found")
    for folder in (d / "map", d):
        for name in GML_NAMES:
            if (folder / name).is_file():
                return folder / name, Path(scenario) if scenario is not None else folder / "scenario.xml"
    raise MapError(f"{d}: no map.gml (looked in {d / 'map'} and {d})")


def _int_attr(elem: ET.Element, key: str, default: int, where: str) -> int:
    raw = elem.get(_q(NS_RCR, key))
    if raw is None:
        return default
    try:
        return int(float(raw))
    except ValueError:
        raise MapError(f"{where}: attribute rcr:{key}={raw!r} is not a number") from None


@dataclass
class GmlArea:
    """One rcr:building or rcr:road of a GML map: id, polygon (mm), neighbours across its edges, attributes."""

    id: int
    apexes: np.ndarray
    neighbours: list[int]
    floors: int = 1
    code: int = 0
    importance: int = 1
    edge_neighbours: np.ndarray | None = None  # int64 [k]: the area across edge k (apex k -> k+1), 0 = wall


def read_gml_areas(path: Path) -> tuple[list[GmlArea], list[GmlArea]]:
    """Buildings and roads of an RCRS `map.gml`, in file order (apexes in mm from the map's corner)."""
    root = _parse_xml(path)
    if root.tag != _q(NS_RCR, "map"):
        raise MapError(f"{path}: root element is {root.tag!r}, expected rcr:map")

    nodes: dict[str, tuple[float, float]] = {}
    for node in root.iter(_q(NS_GML, "Node")):
        nid = node.get(_q(NS_GML, "id"))
        coords = node.find(f".//{_q(NS_GML, 'coordinates')}")
        where = f"{path}: gml:Node id={nid}"
        if nid is None or coords is None or coords.text is None:
            raise MapError(f"{where}: missing gml:id or gml:coordinates")
        try:
            x, y = (float(v) for v in coords.text.strip().split(",")[:2])
        except ValueError:
            raise MapError(f"{where}: bad coordinates {coords.text.strip()!r}") from None
        nodes[nid] = (x, y)
    if not nodes:
        raise MapError(f"{path}: no gml:Node elements")
    min_x = min(x for x, _ in nodes.values())
    min_y = min(y for _, y in nodes.values())
    # Whole mm, truncated as the GIS's int conversion does.
    node_mm = {
        k: (float(int((x - min_x) * 1000.0)), float(int((y - min_y) * 1000.0))) for k, (x, y) in nodes.items()
    }

    edges: dict[str, tuple[str, str]] = {}
    for edge in root.iter(_q(NS_GML, "Edge")):
        eid = edge.get(_q(NS_GML, "id"))
        start = end = None
        for dn in edge.findall(_q(NS_GML, "directedNode")):
            ref = (dn.get(_q(NS_XLINK, "href")) or "").lstrip("#")
            if ref not in nodes:
                raise MapError(f"{path}: gml:Edge id={eid} references missing node {ref!r}")
            if dn.get("orientation") == "-":
                start = ref
            else:
                end = ref
        if eid is None or start is None or end is None:
            raise MapError(f"{path}: gml:Edge id={eid} needs a start (-) and an end (+) gml:directedNode")
        edges[eid] = (start, end)

    def read_areas(tag: str, with_attributes: bool) -> list[GmlArea]:
        areas = []
        for elem in root.iter(_q(NS_RCR, tag)):
            raw_id = elem.get(_q(NS_GML, "id"))
            where = f"{path}: rcr:{tag} id={raw_id}"
            try:
                aid = int(raw_id)  # type: ignore[arg-type]
            except (TypeError, ValueError):
                raise MapError(f"{where}: gml:id is not an integer entity id") from None
            face = elem.find(_q(NS_GML, "Face"))
            if face is None:
                raise MapError(f"{where}: no gml:Face")
            apexes, neighbours, across = [], [], []
            for de in face.findall(_q(NS_GML, "directedEdge")):
                ref = (de.get(_q(NS_XLINK, "href")) or "").lstrip("#")
                if ref not in edges:
                    raise MapError(f"{where}: face references missing edge {ref!r}")
                start, end = edges[ref]
                apexes.append(node_mm[start if de.get("orientation", "+") == "+" else end])
                nb = de.get(_q(NS_RCR, "neighbour"))
                if nb is not None:
                    try:
                        neighbours.append(int(nb))
                    except ValueError:
                        raise MapError(f"{where}: rcr:neighbour={nb!r} is not an entity id") from None
                across.append(neighbours[-1] if nb is not None else 0)
            if len(apexes) < 3:
                raise MapError(f"{where}: face has {len(apexes)} edges, a polygon needs at least 3")
            area = GmlArea(aid, np.array(apexes, dtype=np.float64), neighbours,
                           edge_neighbours=np.array(across, dtype=np.int64))
            if with_attributes:
                area.floors = _int_attr(face, "floors", 1, where)
                area.code = _int_attr(face, "buildingcode", 0, where)
                area.importance = _int_attr(face, "importance", 1, where)
            areas.append(area)
        return areas

    buildings = read_areas("building", True)
    roads = read_areas("road", False)
    ids = [a.id for a in buildings] + [a.id for a in roads]
    if len(set(ids)) != len(ids):
        dup = sorted({i for i in ids if ids.count(i) > 1})[:5]
        raise MapError(f"{path}: duplicate area ids {dup}")
    return buildings, roads


# scenario.xml element -> `Scenario` field, in the order the kernel's own files list them (SIMULATION.md §6).
SCENARIO_ELEMENTS: tuple[tuple[str, str], ...] = (
    ("refuge", "refuges"),
    ("fire", "fires"),
    ("hydrant", "hydrants"),
    ("gasstation", "gas_stations"),
    ("firestation", "fire_stations"),
    ("policeoffice", "police_offices"),
    ("ambulancecentre", "ambulance_centres"),
    ("civilian", "civilians"),
    ("firebrigade", "fire_brigades"),
    ("policeforce", "police_forces"),
    ("ambulanceteam", "ambulance_teams"),
)
# Where each field's locations must lie: a building, a road (hydrants), or any area (humans' start areas).
BUILDING_FIELDS = ("refuges", "fires", "gas_stations", "fire_stations", "police_offices", "ambulance_centres")
HUMAN_FIELDS = ("civilians", "fire_brigades", "police_forces", "ambulance_teams")
_FIELD_OF = dict(SCENARIO_ELEMENTS)


def read_scenario(path: Path, building_ids: set[int], road_ids: set[int]) -> Scenario:
    """Parse `scenario.xml`, checking every location against the map's areas."""
    root = _parse_xml(path)
    if root.tag != _q(NS_SCENARIO, "scenario"):
        raise MapError(f"{path}: root element is {root.tag!r}, expected scenario:scenario")
    lists: dict[str, list[int]] = {f.name: [] for f in dataclasses.fields(Scenario)}
    for elem in root:
        if not isinstance(elem.tag, str) or not elem.tag.startswith(f"{{{NS_SCENARIO}}}"):
            continue
        kind = elem.tag.split("}", 1)[1]
        if kind == "aftershock":
            continue  # collapse input, not part of the city
        raw = elem.get(_q(NS_SCENARIO, "location"))
        where = f"{path}: scenario:{kind} location={raw}"
        slot = _FIELD_OF.get(kind)
        if slot is None:
            log.warning("%s: unknown scenario element ignored", where)
            continue
        try:
            loc = int(raw)  # type: ignore[arg-type]
        except (TypeError, ValueError):
            raise MapError(f"{where}: location is not an entity id") from None
        if slot in BUILDING_FIELDS:
            if loc not in building_ids:
                raise MapError(f"{where}: {loc} is not a building of the map")
            lists[slot].append(loc)
            if kind == "refuge":
                raw_beds = elem.get(_q(NS_SCENARIO, "bedCapacity"), str(DEFAULT_BED_CAPACITY))
                try:
                    lists["refuge_beds"].append(int(raw_beds))
                except ValueError:
                    raise MapError(f"{where}: bedCapacity={raw_beds!r} is not an integer") from None
        elif slot == "hydrants":
            if loc not in road_ids:
                raise MapError(f"{where}: {loc} is not a road of the map")
            lists[slot].append(loc)
        else:
            if loc not in building_ids and loc not in road_ids:
                raise MapError(f"{where}: {loc} is not an area of the map")
            lists[slot].append(loc)
    return Scenario(**{k: tuple(v) for k, v in lists.items()})


def load_map(
    map_dir: str | Path,
    scenario: str | Path | None = None,
    *,
    name: str | None = None,
    gis_rng: np.random.Generator | None = None,
) -> City:
    """Load an RCRS map directory (or its `map/` folder) into a `City` with the scenario applied.

    `scenario` overrides the map's own `scenario.xml`; a map without any scenario file loads with an empty
    scenario only when no explicit path was given. With `gis_rng`, floors and building codes are drawn at
    random as the kernel's GIS does (rates from the map's `config/gis.cfg`, or the test/Kobe defaults).
    """
    gml_path, scenario_path = resolve_map_files(map_dir, scenario)
    buildings, roads = read_gml_areas(gml_path)
    if not buildings:
        raise MapError(f"{gml_path}: no rcr:building elements")
    b_ids = {a.id for a in buildings}
    r_ids = {a.id for a in roads}
    if scenario is None and not scenario_path.is_file():
        log.warning("%s: no scenario.xml, using an empty scenario", gml_path.parent)
        scen = Scenario()
    else:
        scen = read_scenario(scenario_path, b_ids, r_ids)

    b_apexes = [a.apexes for a in buildings]
    b_urn = np.full(len(buildings), BUILDING, dtype=np.int64)
    importance = np.array([a.importance for a in buildings], dtype=np.int64)
    index = {a.id: i for i, a in enumerate(buildings)}
    for ids, urn in (
        (scen.refuges, REFUGE),
        (scen.gas_stations, GAS_STATION),
        (scen.fire_stations, FIRE_STATION),
        (scen.police_offices, POLICE_OFFICE),
        (scen.ambulance_centres, AMBULANCE_CENTRE),
    ):
        for bid in ids:
            b_urn[index[bid]] = urn
            if urn == GAS_STATION:
                importance[index[bid]] = GAS_STATION_IMPORTANCE
    r_urn = np.full(len(roads), ROAD, dtype=np.int64)
    r_index = {a.id: i for i, a in enumerate(roads)}
    for rid in scen.hydrants:
        r_urn[r_index[rid]] = HYDRANT

    neighbours: dict[int, set[int]] = {}
    for a in (*buildings, *roads):
        neighbours.setdefault(a.id, set()).update(n for n in a.neighbours if n != a.id)
    known = b_ids | r_ids
    for aid, nbs in neighbours.items():
        missing = nbs - known
        if missing:
            raise MapError(
                f"{gml_path}: area {aid} has rcr:neighbour {sorted(missing)[0]} that is not an area"
            )

    if name is None:
        name = gml_path.parent.parent.name if gml_path.parent.name == "map" else gml_path.parent.name
    city = City(
        name=name,
        building_ids=np.array([a.id for a in buildings], dtype=np.int64),
        building_urn=b_urn,
        building_apexes=b_apexes,
        building_xy=np.array([np.trunc(centroid(r)) for r in b_apexes], dtype=np.float64),
        ground_area=np.array([int(abs(signed_area(r)) / 1e6) for r in b_apexes], dtype=np.int64),
        floors=np.array([min(a.floors, MAX_FLOOR) for a in buildings], dtype=np.int64),
        code=np.array([min(a.code, MAX_BUILDING_CODE) for a in buildings], dtype=np.int64),
        importance=importance,
        road_ids=np.array([a.id for a in roads], dtype=np.int64),
        road_urn=r_urn,
        road_apexes=[a.apexes for a in roads],
        road_xy=np.array([np.trunc(centroid(a.apexes)) for a in roads], dtype=np.float64).reshape(-1, 2),
        area_neighbours={k: tuple(sorted(v)) for k, v in neighbours.items()},
        scenario=scen,
        building_edge_neighbours=[a.edge_neighbours for a in buildings],
    )
    if gis_rng is None:
        return city
    cfg = gml_path.parent.parent / "config"
    floor_rates, code_rates = (
        read_gis_randomisation(cfg)
        if (cfg / "gis.cfg").is_file()
        else (DEFAULT_FLOOR_RATES, DEFAULT_CODE_RATES)
    )
    return randomise_floors_and_codes(city, gis_rng, floor_rates, code_rates)


def _draw(rates: dict[int, int], n: int, rng: np.random.Generator) -> np.ndarray:
    values = np.array(sorted(rates), dtype=np.int64)
    weights = np.array([rates[v] for v in values], dtype=np.float64)
    if len(values) == 0 or weights.sum() <= 0 or (weights < 0).any():
        raise ValueError(f"bad placement rates {rates}")
    return rng.choice(values, size=n, p=weights / weights.sum())


def randomise_floors_and_codes(
    city: City,
    rng: np.random.Generator,
    floor_rates: dict[int, int] | None = DEFAULT_FLOOR_RATES,
    code_rates: dict[int, int] | None = DEFAULT_CODE_RATES,
) -> City:
    """A copy of `city` with GIS-style random floors and/or building codes (§6); None keeps the GML values.

    Defaults are the test/Kobe `gis.cfg` rates: floors 1:2, 2:1, 3:1 and codes 0:75, 1:20, 2:5.
    """
    floors = city.floors if floor_rates is None else _draw(floor_rates, city.n_buildings, rng)
    code = city.code if code_rates is None else _draw(code_rates, city.n_buildings, rng)
    return dataclasses.replace(
        city, floors=np.minimum(floors, MAX_FLOOR), code=np.minimum(code, MAX_BUILDING_CODE)
    )


def with_floors_and_codes(city: City, floors: Mapping[int, int], codes: Mapping[int, int], source: str) -> City:
    """A copy of `city` with the floors and building codes a kernel's GIS drew for one run (per building id,
    from `source`, e.g. a game log), so sim_lite plays the very buildings that run played."""
    ids = city.building_ids.tolist()
    missing = sorted(set(ids) - set(floors) | set(ids) - set(codes))
    extra = sorted(set(floors) - set(ids))
    if missing or extra:
        some = (missing or extra)[:3]
        raise MapError(f"{source}: its buildings are not this map's ({len(missing)} of the map's missing, "
                       f"{len(extra)} not on the map, e.g. {some})")
    f = np.array([floors[b] for b in ids], dtype=np.int64)
    c = np.array([codes[b] for b in ids], dtype=np.int64)
    return dataclasses.replace(city, floors=np.minimum(f, MAX_FLOOR), code=np.minimum(c, MAX_BUILDING_CODE))


def read_gis_randomisation(cfg_dir: str | Path) -> tuple[dict[int, int] | None, dict[int, int] | None]:
    """(floor_rates, code_rates) from a map's `config/gis.cfg`; None where the random placement is off."""
    path = Path(cfg_dir) / "gis.cfg"
    if not path.is_file():
        return None, None
    keys = read_cfg(path)

    def rates(prefix: str, rate_key: str) -> dict[int, int] | None:
        if keys.get(prefix, "false").lower() != "true":
            return None
        out = {}
        for k, v in keys.items():
            if k.startswith(f"{prefix}.{rate_key}."):
                try:
                    out[int(k.rsplit(".", 1)[1])] = int(float(v))
                except ValueError:
                    raise MapError(f"{path}: {k}={v!r} is not a number") from None
        return out or None

    return rates("gis.map.floor-placement.random", "floor-rate"), rates(
        "gis.map.building-code-placement.random", "code-rate"
    )
