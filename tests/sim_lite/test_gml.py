"""The RCRS map loader: the real maps, the GIS conversions, scenario re-typing, and clear errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim_lite.city import BUILDING, GAS_STATION, HYDRANT, POLICE_OFFICE, REFUGE, ROAD
from sim_lite.gml import MapError, load_map, randomise_floors_and_codes, read_gis_randomisation

# ---------------------------------------------------------------------------------------- real maps


def test_test_map(maps_dir):
    city = load_map(maps_dir / "test")
    assert city.name == "test"
    assert city.n_buildings == 37 and len(city.road_ids) == 58
    assert sorted(city.building_ids[city.building_urn == REFUGE].tolist()) == [255, 298]
    assert city.scenario.refuges == (298, 255) and city.scenario.refuge_beds == (2, 3)
    assert city.scenario.civilians == (254,) * 5 and city.scenario.fire_brigades == (256,)
    assert city.scenario.fires == ()
    assert (city.floors == 1).all() and (city.code == 0).all()
    assert (city.ground_area > 0).all()
    # Coordinates are whole mm from the minimum over all nodes.
    pts = np.concatenate(city.building_apexes + city.road_apexes)
    assert pts.min() == 0.0 and (pts == np.trunc(pts)).all()
    assert (city.building_xy == np.trunc(city.building_xy)).all()
    # Movement graph: every link is between known areas and every building reaches some road.
    areas = set(city.building_ids.tolist()) | set(city.road_ids.tolist())
    assert all(set(v) <= areas for v in city.area_neighbours.values())
    assert all(city.area_neighbours[int(b)] for b in city.building_ids)


def test_loading_the_map_folder_itself_is_the_same(maps_dir):
    a = load_map(maps_dir / "test")
    b = load_map(maps_dir / "test" / "map")
    assert b.name == "test"
    assert np.array_equal(a.building_ids, b.building_ids) and np.array_equal(a.ground_area, b.ground_area)


def test_sakae_and_its_fire_era_scenario(maps_dir):
    head = load_map(maps_dir / "sakae")
    era = load_map(maps_dir / "sakae-fire-era")
    assert head.n_buildings == era.n_buildings == 626
    assert head.scenario.fires == ()
    assert len(era.scenario.fires) == 7 and len(era.scenario.civilians) == 300
    assert int((era.road_urn == HYDRANT).sum()) == 53
    gas = era.building_urn == GAS_STATION
    assert int(gas.sum()) == 3 and (era.importance[gas] == 5).all() and era.inflammable[gas].all()
    assert not era.inflammable[era.building_urn == REFUGE].any()
    assert 187376 in set(head.building_ids.tolist())


def test_explicit_scenario_path(maps_dir):
    city = load_map(maps_dir / "sakae", maps_dir / "sakae-fire-era" / "map" / "scenario.xml")
    assert len(city.scenario.fires) == 7


# ------------------------------------------------------------------------------ synthetic GML files
def _gml(nodes: dict[int, tuple[float, float]], edges: dict[int, tuple[int, int]], areas: list[str]) -> str:
    node_xml = "".join(
        f'<gml:Node gml:id="{i}"><gml:pointProperty><gml:Point><gml:coordinates>{x:.3f},{y:.3f}'
        f"</gml:coordinates></gml:Point></gml:pointProperty></gml:Node>"
        for i, (x, y) in nodes.items()
    )
    edge_xml = "".join(
        f'<gml:Edge gml:id="{i}"><gml:directedNode orientation="-" xlink:href="#{a}"/>'
        f'<gml:directedNode orientation="+" xlink:href="#{b}"/></gml:Edge>'
        for i, (a, b) in edges.items()
    )
    buildings = "".join(a for a in areas if a.startswith("<rcr:building"))
    roads = "".join(a for a in areas if a.startswith("<rcr:road"))
    return (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<rcr:map xmlns:rcr="urn:roborescue:map:gml" xmlns:gml="http://www.opengis.net/gml" '
        'xmlns:xlink="http://www.w3.org/1999/xlink">'
        f"<rcr:nodelist>{node_xml}</rcr:nodelist><rcr:edgelist>{edge_xml}</rcr:edgelist>"
        f"<rcr:buildinglist>{buildings}</rcr:buildinglist><rcr:roadlist>{roads}</rcr:roadlist>"
        "<rcr:spacelist/></rcr:map>"
    )


def _face(edges: list[tuple[str, int, int | None]], attrs: str = "") -> str:
    return (
        f"<gml:Face {attrs}>"
        + "".join(
            f'<gml:directedEdge orientation="{o}" xlink:href="#{e}"'
            + (f' rcr:neighbour="{nb}"' if nb is not None else "")
            + "/>"
            for o, e, nb in edges
        )
        + "</gml:Face>"
    )


def write_map(
    tmp_path: Path,
    *,
    floors: int = 5,
    code: int = 4,
    scenario: str | None = None,
    face_edge: int = 3,
    gml: str | None = None,
) -> Path:
    """A 10 × 10 m building (id 10, nodes 1..4 at x 100..110, y -5..5 m) with a road (id 20) below it.

    The building's floors/code exceed the GIS caps; its bottom edge is shared with the road."""
    nodes = {1: (100, -5), 2: (110, -5), 3: (110, 5), 4: (100, 5), 5: (100, -15), 6: (110, -15)}
    edges = {1: (1, 2), 2: (2, 3), 3: (3, 4), 4: (4, 1), 5: (5, 6), 6: (6, 2), 7: (1, 5)}
    building = (
        '<rcr:building gml:id="10">'
        + _face(
            [("+", 1, 20), ("+", 2, None), ("+", face_edge, None), ("+", 4, None)],
            f'rcr:floors="{floors}" rcr:buildingcode="{code}" rcr:importance="2"',
        )
        + "</rcr:building>"
    )
    # Road ring 5 -> 6 -> 2 -> 1: edge 1 traversed backwards ("-": its end node 2 first).
    road = (
        '<rcr:road gml:id="20">'
        + _face([("+", 5, None), ("+", 6, None), ("-", 1, 10), ("+", 7, None)])
        + "</rcr:road>"
    )
    d = tmp_path / "m" / "map"
    d.mkdir(parents=True)
    (d / "map.gml").write_text(gml if gml is not None else _gml(nodes, edges, [building, road]))
    (d / "scenario.xml").write_text(
        scenario
        if scenario is not None
        else '<?xml version="1.0"?><scenario:scenario xmlns:scenario="urn:roborescue:map:scenario">'
        '<scenario:policeoffice scenario:location="10"/><scenario:hydrant scenario:location="20"/>'
        '<scenario:civilian scenario:location="20"/></scenario:scenario>'
    )
    return tmp_path / "m"


def test_gis_conversion(tmp_path):
    city = load_map(write_map(tmp_path))
    assert city.name == "m"
    ring = city.building_apexes[0]
    # min over all nodes is (100, -15) m: node 1 (100, -5) -> (0, 10000) mm.
    assert ring.tolist() == [[0, 10000], [10000, 10000], [10000, 20000], [0, 20000]]
    assert city.road_apexes[0].tolist() == [[0, 0], [10000, 0], [10000, 10000], [0, 10000]]
    assert city.ground_area.tolist() == [100]
    assert city.building_xy.tolist() == [[5000, 15000]]
    assert city.floors.tolist() == [3] and city.code.tolist() == [2]  # min(5, 3), min(4, 2)
    assert city.importance.tolist() == [2]
    assert city.building_urn.tolist() == [POLICE_OFFICE] and not city.inflammable[0]
    assert city.road_urn.tolist() == [HYDRANT]
    assert city.area_neighbours == {10: (20,), 20: (10,)}
    assert city.scenario.civilians == (20,)


def test_defaults_when_face_attributes_missing(tmp_path):
    d = write_map(tmp_path)
    gml = (d / "map" / "map.gml").read_text()
    gml = gml.replace(' rcr:floors="5" rcr:buildingcode="4" rcr:importance="2"', "")
    (d / "map" / "map.gml").write_text(gml)
    city = load_map(d)
    assert city.floors.tolist() == [1] and city.code.tolist() == [0] and city.importance.tolist() == [1]
    assert city.building_urn.tolist() == [POLICE_OFFICE]


@pytest.mark.parametrize(
    "setup,message",
    [
        (lambda p: p / "nowhere", "map directory not found"),
        (lambda p: (p / "empty").mkdir() or p / "empty", "no map.gml"),
        (lambda p: write_map(p, gml="<rcr:map><unclosed></rcr:map>"), "not well-formed XML"),
        (lambda p: write_map(p, face_edge=99), "rcr:building id=10: face references missing edge '99'"),
        (lambda p: write_map(p, gml='<?xml version="1.0"?><other/>'), "expected rcr:map"),
        (lambda p: write_map(p, scenario="<scenario:scenario"), "scenario.xml: not well-formed XML"),
        (
            lambda p: write_map(
                p,
                scenario='<scenario:scenario xmlns:scenario="urn:roborescue:map:scenario">'
                '<scenario:refuge scenario:location="20"/></scenario:scenario>',
            ),
            "scenario:refuge location=20: 20 is not a building",
        ),
        (
            lambda p: write_map(
                p,
                scenario='<scenario:scenario xmlns:scenario="urn:roborescue:map:scenario">'
                '<scenario:hydrant scenario:location="10"/></scenario:scenario>',
            ),
            "scenario:hydrant location=10: 10 is not a road",
        ),
        (
            lambda p: write_map(
                p,
                scenario='<scenario:scenario xmlns:scenario="urn:roborescue:map:scenario">'
                '<scenario:civilian scenario:location="77"/></scenario:scenario>',
            ),
            "77 is not an area",
        ),
        (
            lambda p: write_map(
                p,
                scenario='<scenario:scenario xmlns:scenario="urn:roborescue:map:scenario">'
                '<scenario:fire scenario:location="x"/></scenario:scenario>',
            ),
            "location is not an entity id",
        ),
    ],
)
def test_clear_errors(tmp_path, setup, message):
    with pytest.raises(MapError) as exc:
        load_map(setup(tmp_path))
    assert message in str(exc.value)


def test_missing_scenario_file(tmp_path):
    d = write_map(tmp_path)
    (d / "map" / "scenario.xml").unlink()
    assert load_map(d).scenario.civilians == ()  # the map's own scenario is optional ...
    with pytest.raises(MapError, match="file not found"):
        load_map(d, tmp_path / "missing.xml")  # ... an explicitly named one is not


def test_freeburn_reports_map_errors_as_usage_errors(tmp_path):
    import argparse

    from tools import cmd_sim_freeburn
    from tools.cli import UsageError

    parser = argparse.ArgumentParser()
    cmd_sim_freeburn.add_arguments(parser)
    d = write_map(tmp_path, face_edge=99)
    args = parser.parse_args(["--map", str(d), "--ignite", "10", "--steps", "5"])
    with pytest.raises(UsageError) as exc:
        cmd_sim_freeburn.run(args)
    assert "missing edge" in str(exc.value) and "\n" not in str(exc.value)


# ------------------------------------------------------------------------------- GIS randomisation
def test_random_floors_and_codes(maps_dir):
    city = load_map(maps_dir / "sakae")
    floor_rates, code_rates = read_gis_randomisation(maps_dir / "test" / "config")
    assert floor_rates == {1: 2, 2: 1, 3: 1} and code_rates == {0: 75, 1: 20, 2: 5}
    a = randomise_floors_and_codes(city, np.random.default_rng(3), floor_rates, code_rates)
    b = randomise_floors_and_codes(city, np.random.default_rng(3), floor_rates, code_rates)
    assert np.array_equal(a.floors, b.floors) and np.array_equal(a.code, b.code)
    assert np.bincount(a.floors, minlength=4)[1:] / city.n_buildings == pytest.approx(
        [0.5, 0.25, 0.25], abs=0.06
    )
    assert np.bincount(a.code, minlength=3) / city.n_buildings == pytest.approx([0.75, 0.20, 0.05], abs=0.05)
    assert (city.floors == 1).all()  # the original is untouched
    only_codes = randomise_floors_and_codes(city, np.random.default_rng(3), None, code_rates)
    assert (only_codes.floors == 1).all()


def test_load_map_with_gis_randomisation(maps_dir):
    plain = load_map(maps_dir / "test")
    a = load_map(maps_dir / "test", gis_rng=np.random.default_rng(1))
    b = load_map(maps_dir / "test", gis_rng=np.random.default_rng(1))
    assert np.array_equal(a.floors, b.floors) and np.array_equal(a.code, b.code)
    assert (a.floors > 1).any() and set(a.floors.tolist()) <= {1, 2, 3} and set(a.code.tolist()) <= {0, 1, 2}
    assert np.array_equal(a.building_ids, plain.building_ids) and np.array_equal(
        a.ground_area, plain.ground_area
    )


def test_building_kinds_are_entity_types():
    assert {BUILDING, ROAD} == {4356, 4354}
