"""Scenario files and generation, checked against the real maps."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

from sim_lite.city import Scenario
from tools.kernel.errors import MapFilesError, ScenarioError
from tools.kernel.gmlmap import read_map_areas
from tools.kernel.scenario import (
    AGENT_SLOT_FIELDS,
    FireScenarioSpec,
    check_scenario,
    generate_fire_scenario,
    read_scenario,
    unfilled_slots,
    write_scenario,
)
from tools.kernel.scenarios import SHIPPED, SPECS, default_scenario

FILLABLE = frozenset({"fire_brigades", "civilians"})


@pytest.fixture(scope="module")
def test_areas(maps_dir):
    return read_map_areas(maps_dir / "test" / "map" / "map.gml")


@pytest.fixture(scope="module")
def sakae_areas(maps_dir):
    return read_map_areas(maps_dir / "sakae" / "map" / "map.gml")


def test_map_reader_finds_the_test_maps_areas(test_areas):
    assert len(test_areas.building_ids) == 37 and len(test_areas.road_ids) == 58  # SIMULATION.md §6
    assert not test_areas.buildings & test_areas.roads
    assert np.isfinite(test_areas.building_centres).all()


def test_map_reader_refuses_a_file_that_is_no_map(tmp_path):
    bad = tmp_path / "map.gml"
    bad.write_text("<html/>")
    with pytest.raises(MapFilesError, match="expected rcr:map"):
        read_map_areas(bad)
    with pytest.raises(MapFilesError, match="file not found"):
        read_map_areas(tmp_path / "missing.gml")


@pytest.mark.parametrize("map_name", ["test", "sakae"])
def test_shipped_scenarios_fit_their_maps_and_have_only_fillable_slots(map_name, maps_dir):
    areas = read_map_areas(maps_dir / map_name / "map" / "map.gml")
    path = resources.files("tools.kernel.scenarios").joinpath(SHIPPED[map_name])
    scen = read_scenario(path)
    check_scenario(scen, areas)
    assert unfilled_slots(scen, FILLABLE) == {}
    spec = SPECS[map_name]
    assert len(scen.fires) == spec.fires > 0
    assert len(scen.fire_brigades) == spec.fire_brigades and len(scen.civilians) == spec.civilians
    assert len(scen.refuges) == spec.refuges and len(scen.hydrants) == spec.hydrants
    assert not set(scen.fires) & set(scen.refuges)
    assert set(scen.fires) <= areas.buildings and set(scen.hydrants) <= areas.roads
    # The shipped file is what the generator makes for the map with the recorded seed.
    assert default_scenario(map_name, areas)[0] == scen


def test_the_official_fire_era_scenario_fits_sakae_but_has_slots_we_cannot_fill(maps_dir, sakae_areas):
    official = read_scenario(maps_dir / "sakae-fire-era" / "map" / "scenario.xml")
    check_scenario(official, sakae_areas)
    assert len(official.fires) == 7 and len(official.hydrants) == 53
    assert unfilled_slots(official, FILLABLE) == {"police_forces": 42, "ambulance_teams": 45}


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_generated_scenarios_use_valid_ids_and_only_fillable_slots(seed, test_areas):
    spec = FireScenarioSpec(fires=3, fire_brigades=5, civilians=8, refuges=2, hydrants=4, gas_stations=1)
    scen = generate_fire_scenario(test_areas, spec, np.random.default_rng(seed))
    check_scenario(scen, test_areas)
    assert unfilled_slots(scen, FILLABLE) == {}
    assert len(set(scen.fires)) == 3 and len(set(scen.hydrants)) == 4
    assert not set(scen.fires) & (set(scen.refuges) | set(scen.gas_stations))
    assert set(scen.fire_brigades) <= test_areas.roads
    assert not set(scen.civilians) & set(scen.fires)
    assert all(not getattr(scen, f) for f in AGENT_SLOT_FIELDS if f not in FILLABLE)


def test_generation_is_reproducible_from_its_seed(test_areas):
    spec = FireScenarioSpec()
    a = generate_fire_scenario(test_areas, spec, np.random.default_rng(5))
    b = generate_fire_scenario(test_areas, spec, np.random.default_rng(5))
    c = generate_fire_scenario(test_areas, spec, np.random.default_rng(6))
    assert a == b and a != c


def test_initial_fires_are_spread_over_the_map(sakae_areas):
    spec = FireScenarioSpec(fires=5, fire_brigades=1, civilians=0, refuges=0, hydrants=0)
    scen = generate_fire_scenario(sakae_areas, spec, np.random.default_rng(0))
    idx = {int(b): i for i, b in enumerate(sakae_areas.building_ids)}
    pts = sakae_areas.building_centres[[idx[f] for f in scen.fires]]
    gaps = [np.linalg.norm(p - q) for i, p in enumerate(pts) for q in pts[i + 1:]]
    extent = np.ptp(sakae_areas.building_centres, axis=0).max()
    assert min(gaps) > extent / 10


def test_asking_for_more_buildings_than_the_map_has_is_refused(test_areas):
    with pytest.raises(ScenarioError, match="37 buildings"):
        generate_fire_scenario(test_areas, FireScenarioSpec(fires=30, refuges=10), np.random.default_rng(0))


def test_ids_of_the_wrong_kind_are_named(test_areas):
    road = int(test_areas.road_ids[0])
    building = int(test_areas.building_ids[0])
    with pytest.raises(ScenarioError, match=rf"fires \[{road}, 999999\] are not buildings"):
        check_scenario(Scenario(fires=(road, 999999)), test_areas)
    with pytest.raises(ScenarioError, match=rf"hydrants \[{building}\] are not roads"):
        check_scenario(Scenario(hydrants=(building,)), test_areas)
    with pytest.raises(ScenarioError, match="both refuges and gas_stations"):
        check_scenario(Scenario(refuges=(building,), gas_stations=(building,)), test_areas)
    with pytest.raises(ScenarioError, match="civilians start at"):
        check_scenario(Scenario(civilians=(123456789,)), test_areas)


def test_write_then_read_gives_the_same_scenario(tmp_path, test_areas):
    scen = generate_fire_scenario(test_areas, FireScenarioSpec(gas_stations=1), np.random.default_rng(1))
    path = tmp_path / "sub" / "scenario.xml"
    write_scenario(scen, path, comment="a -- comment")
    assert read_scenario(path) == scen
    assert [p.name for p in path.parent.iterdir()] == ["scenario.xml"]  # no temp file left


@pytest.mark.parametrize("text, match", [
    ("<scenario", "not valid XML"),
    ("<other/>", "not an RCRS scenario"),
    ('<s:scenario xmlns:s="urn:roborescue:map:scenario"><s:fire s:location="x"/></s:scenario>', "no integer location"),
    ('<s:scenario xmlns:s="urn:roborescue:map:scenario"><s:dragon s:location="1"/></s:scenario>', "unknown scenario element"),
])
def test_bad_scenario_files_are_named(tmp_path, text, match):
    path = tmp_path / "scenario.xml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=match):
        read_scenario(path)


def test_unknown_map_gets_a_generated_scenario_sized_to_it(test_areas):
    scen, origin = default_scenario("somewhere", test_areas)
    assert "generated" in origin
    check_scenario(scen, test_areas)
    assert scen.fires and scen.fire_brigades and unfilled_slots(scen, FILLABLE) == {}


def test_shipped_scenario_that_does_not_fit_is_replaced(sakae_areas, test_areas):
    # Sakae's shipped ids are not in the test map: a map folder named "sakae" with other content.
    scen, origin = default_scenario("sakae", test_areas)
    assert "generated" in origin
    check_scenario(scen, test_areas)
    assert set(scen.fires) <= test_areas.buildings
