"""Kernel scenarios (`scenario.xml`, SIMULATION.md §6): read, write, check against a map, generate.

The scenario type is sim_lite's `Scenario`, so a scenario means the same in both worlds. A fire-era scenario
for our runs holds only slots the launcher fills: fire brigades (our agent) and civilians (the checkout's
sample civilians). Police, ambulance and centre slots would make the kernel wait for agents nobody starts.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from agent.atomic import atomic_write
from sim_lite.city import Scenario
from sim_lite.gml import BUILDING_FIELDS, HUMAN_FIELDS, NS_SCENARIO, SCENARIO_ELEMENTS
from tools.kernel.errors import ScenarioError
from tools.kernel.gmlmap import MapAreas

_NS = NS_SCENARIO
_FIELD_OF = dict(SCENARIO_ELEMENTS)
# Slots an agent must connect for; the kernel waits for each before step 1.
AGENT_SLOT_FIELDS = ("fire_brigades", "civilians", "police_forces", "ambulance_teams",
                     "fire_stations", "police_offices", "ambulance_centres")


def read_scenario(path: Path) -> Scenario:
    """Read a `scenario.xml`; ScenarioError names the file and what is wrong with it."""
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise ScenarioError(f"scenario file not found: {path}") from None
    except ET.ParseError as exc:
        raise ScenarioError(f"{path} is not valid XML: {exc}") from None
    if root.tag != f"{{{_NS}}}scenario":
        raise ScenarioError(f"{path} is not an RCRS scenario (root element {root.tag!r})")
    lists: dict[str, list[int]] = {f.name: [] for f in fields(Scenario)}
    for child in root:
        name = child.tag.removeprefix(f"{{{_NS}}}")
        if name == "aftershock":
            continue
        if name not in _FIELD_OF:
            raise ScenarioError(f"{path}: unknown scenario element {name!r}")
        location = child.get(f"{{{_NS}}}location")
        try:
            lists[_FIELD_OF[name]].append(int(location or ""))
        except ValueError:
            raise ScenarioError(f"{path}: <{name}> has no integer location ({location!r})") from None
    return Scenario(**{k: tuple(v) for k, v in lists.items()})


def scenario_xml(scenario: Scenario, comment: str = "") -> str:
    """The scenario as the kernel's `scenario.xml` text."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>']
    if comment:
        lines.append(f"<!-- {comment.replace('--', '- -')} -->")
    lines.append(f'<scenario:scenario xmlns:scenario="{_NS}">')
    for element, name in SCENARIO_ELEMENTS:
        for location in getattr(scenario, name):
            lines.append(f'  <scenario:{element} scenario:location="{location}" />')
    lines.append("</scenario:scenario>")
    return "\n".join(lines) + "\n"


def write_scenario(scenario: Scenario, path: Path, comment: str = "") -> None:
    """Write atomically (temp file + rename)."""
    atomic_write(path, scenario_xml(scenario, comment))


def check_scenario(scenario: Scenario, areas: MapAreas, *, source: str = "scenario") -> None:
    """Raise ScenarioError unless every id is the right kind of area of this map and no building has two roles."""
    buildings, roads = areas.buildings, areas.roads
    problems: list[str] = []
    for name in BUILDING_FIELDS:
        bad = sorted({i for i in getattr(scenario, name) if i not in buildings})
        if bad:
            problems.append(f"{name} {bad} are not buildings of the map")
    bad = sorted({i for i in scenario.hydrants if i not in roads})
    if bad:
        problems.append(f"hydrants {bad} are not roads of the map")
    for name in HUMAN_FIELDS:
        bad = sorted({i for i in getattr(scenario, name) if i not in buildings and i not in roads})
        if bad:
            problems.append(f"{name} start at {bad}, which are not areas of the map")
    # A building becomes one entity type: refuge, gas station or a centre, never two of them.
    roles: dict[int, str] = {}
    for name in ("refuges", "gas_stations", "fire_stations", "police_offices", "ambulance_centres"):
        for i in set(getattr(scenario, name)):
            if i in roles:
                problems.append(f"building {i} is both {roles[i]} and {name}")
            roles[i] = name
    if problems:
        raise ScenarioError(f"{source}: " + "; ".join(problems))


def unfilled_slots(scenario: Scenario, filled: frozenset[str]) -> dict[str, int]:
    """Agent slots of the scenario (per field) that nothing in `filled` will connect for."""
    return {name: len(getattr(scenario, name)) for name in AGENT_SLOT_FIELDS
            if getattr(scenario, name) and name not in filled}


@dataclass(frozen=True)
class FireScenarioSpec:
    """How many of each thing a generated fire scenario holds."""

    fires: int = 3
    fire_brigades: int = 4
    civilians: int = 10
    refuges: int = 2
    hydrants: int = 4
    gas_stations: int = 0


def generate_fire_scenario(areas: MapAreas, spec: FireScenarioSpec, rng: np.random.Generator) -> Scenario:
    """A fire scenario for this map with only fillable slots (brigades and civilians).

    Initial fires are spread out (farthest-point picks) so they do not merge into one fire at once;
    refuges and gas stations never burn at start; brigades start on roads, civilians in buildings
    that are not on fire.
    """
    n_b = len(areas.building_ids)
    needed = spec.fires + spec.refuges + spec.gas_stations
    if needed > n_b:
        raise ScenarioError(f"the map has {n_b} buildings, the scenario asks for {needed} distinct ones")
    if spec.hydrants > len(areas.road_ids) or (spec.fire_brigades and not len(areas.road_ids)):
        raise ScenarioError(f"the map has {len(areas.road_ids)} roads, too few for the hydrants and brigades asked")
    order = rng.permutation(n_b)
    refuges = order[: spec.refuges]
    gas = order[spec.refuges: spec.refuges + spec.gas_stations]
    free = order[spec.refuges + spec.gas_stations:]
    fires = _spread_out(areas.building_centres, free, spec.fires, rng)
    not_burning = np.setdiff1d(free, fires)
    homes = not_burning if len(not_burning) else free
    civilians = rng.choice(homes, size=spec.civilians, replace=True) if spec.civilians else np.array([], int)
    hydrants = rng.choice(len(areas.road_ids), size=spec.hydrants, replace=False)
    starts = rng.choice(len(areas.road_ids), size=spec.fire_brigades, replace=True)
    b, r = areas.building_ids, areas.road_ids
    return Scenario(
        fires=tuple(int(b[i]) for i in fires),
        refuges=tuple(int(b[i]) for i in refuges),
        hydrants=tuple(sorted(int(r[i]) for i in hydrants)),
        gas_stations=tuple(int(b[i]) for i in gas),
        civilians=tuple(int(b[i]) for i in civilians),
        fire_brigades=tuple(int(r[i]) for i in starts),
    )


def _spread_out(centres: np.ndarray, candidates: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """k of `candidates`: a random first one, then each next the farthest from those already taken."""
    if k <= 0:
        return np.array([], dtype=np.int64)
    chosen = [int(rng.choice(candidates))]
    dist = np.linalg.norm(centres[candidates] - centres[chosen[0]], axis=1)
    for _ in range(k - 1):
        dist[np.isin(candidates, chosen)] = -1.0
        nxt = int(candidates[int(np.argmax(dist))])
        chosen.append(nxt)
        dist = np.minimum(dist, np.linalg.norm(centres[candidates] - centres[nxt], axis=1))
    return np.array(chosen, dtype=np.int64)
