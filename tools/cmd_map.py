"""`firebrigade map info`: what a map holds, so building ids for `--ignite` and scenarios can be picked.

Prints the map's totals, its refuges, hydrants and other special buildings, the ids of the largest buildings
(by floor area: ground area × floors) and of the buildings closest to the city centre (the middle of the
buildings' bounding box, the centre the decision module's *nearest to centre* uses), and with `--buildings`
every building: id, kind, ground area, floors, floor area, material, centre. `--json` prints all of it.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from tools.cli import UsageError

MATERIALS = ("wood", "steel", "concrete")  # building code 0, 1, 2 (SIMULATION.md §6)
TOP = 5  # ids listed as "largest" and "most central"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("map", nargs="?", default="test", help="RCRS map directory or map name (default test)")
    p.add_argument("--scenario", help="scenario.xml to apply instead of the map's own")
    p.add_argument("--buildings", action="store_true", help="also list every building (one row each)")
    p.add_argument("--json", action="store_true", help="print one JSON object (always with every building)")


def describe(city) -> dict:  # noqa: ANN001 - sim_lite.city.City
    """The map's figures as plain JSON-able data."""
    from sim_lite.city import AMBULANCE_CENTRE, FIRE_STATION, GAS_STATION, HYDRANT, POLICE_OFFICE, REFUGE

    kinds = {REFUGE: "refuge", GAS_STATION: "gas station", FIRE_STATION: "fire station",
             POLICE_OFFICE: "police office", AMBULANCE_CENTRE: "ambulance centre"}
    static = city.map_static()
    cx, cy = static.centre
    floor_area = city.ground_area * city.floors
    dist = np.hypot(city.building_xy[:, 0] - cx, city.building_xy[:, 1] - cy)
    ids = city.building_ids
    buildings = [
        {"id": int(ids[i]), "kind": kinds.get(int(city.building_urn[i]), "building"),
         "ground_area_m2": int(city.ground_area[i]), "floors": int(city.floors[i]),
         "floor_area_m2": int(floor_area[i]), "material": MATERIALS[int(city.code[i])] if 0 <= city.code[i] < 3
         else str(int(city.code[i])), "x_mm": int(city.building_xy[i, 0]), "y_mm": int(city.building_xy[i, 1])}
        for i in range(city.n_buildings)
    ]
    largest = np.argsort(-floor_area, kind="stable")[:TOP]
    central = np.argsort(dist, kind="stable")[:TOP]
    special = {name: [int(b) for b in ids[city.building_urn == urn]] for urn, name in kinds.items()}
    scen = city.scenario
    return {
        "map": city.name,
        "buildings_count": city.n_buildings,
        "roads_count": int(city.road_ids.size),
        "total_floor_area_m2": int(floor_area.sum()),
        "materials": {m: int((city.code == k).sum()) for k, m in enumerate(MATERIALS)},
        "centre_mm": [round(cx), round(cy)],
        "refuges": special["refuge"],
        "hydrants": [int(r) for r in city.road_ids[city.road_urn == HYDRANT]],
        "gas_stations": special["gas station"],
        "fire_stations": special["fire station"],
        "police_offices": special["police office"],
        "ambulance_centres": special["ambulance centre"],
        "largest": [int(ids[i]) for i in largest],
        "most_central": [int(ids[i]) for i in central],
        "scenario": {"fires": list(scen.fires), "civilians": len(scen.civilians),
                     "fire_brigades": len(scen.fire_brigades)},
        "buildings": buildings,
    }


def run(args: argparse.Namespace) -> int:
    from sim_lite.gml import MapError, load_map
    from tools.datapaths import DataNotFoundError, find_map

    try:
        city = load_map(find_map(args.map), args.scenario)
    except (DataNotFoundError, MapError) as exc:
        raise UsageError(str(exc)) from None
    info = describe(city)
    if args.json:
        print(json.dumps(info))
        return 0
    by_id = {b["id"]: b for b in info["buildings"]}

    def listed(values: list[int]) -> str:
        return ", ".join(map(str, values)) or "none"

    def with_area(values: list[int]) -> str:
        return ", ".join(f"{b} ({by_id[b]['floor_area_m2']} m², {by_id[b]['floors']} floors, "
                         f"{by_id[b]['material']})" for b in values)

    print(f"map {info['map']}: {info['buildings_count']} buildings, {info['roads_count']} roads, "
          f"floor area {info['total_floor_area_m2']} m²; materials "
          + ", ".join(f"{m} {n}" for m, n in info["materials"].items()))
    print(f"refuges: {listed(info['refuges'])}")
    print(f"hydrants: {listed(info['hydrants'])}")
    for key in ("gas_stations", "fire_stations", "police_offices", "ambulance_centres"):
        if info[key]:
            print(f"{key.replace('_', ' ')}: {listed(info[key])}")
    print(f"largest buildings (floor area = ground area × floors): {with_area(info['largest'])}")
    print(f"most central buildings (closest to the centre {info['centre_mm'][0]}, {info['centre_mm'][1]} mm): "
          f"{with_area(info['most_central'])}")
    sc = info["scenario"]
    print(f"scenario: fires {listed(sc['fires'])}; {sc['civilians']} civilians, {sc['fire_brigades']} fire brigades")
    if args.buildings:
        print()
        print("| id | kind | ground area m² | floors | floor area m² | material | x mm | y mm |")
        print("|---|---|---|---|---|---|---|---|")
        for b in info["buildings"]:
            print(f"| {b['id']} | {b['kind']} | {b['ground_area_m2']} | {b['floors']} | {b['floor_area_m2']} | "
                  f"{b['material']} | {b['x_mm']} | {b['y_mm']} |")
    else:
        print("(--buildings lists every building with its id, area, floors and material)")
    return 0


def register(cli) -> None:  # noqa: ANN001 - tools.cli.CommandLine
    cli.command("map info", help="a map's buildings (ids, areas, floors, materials), refuges, hydrants, and the "
                                 "largest and most central buildings", add_arguments=add_arguments, run=run)
