"""The `firebrigade kernel`, `kernel-scenario` and `bench kernel` commands: arguments and error paths."""

from __future__ import annotations

import json

import pytest

from tools.cli import main
from tools.kernel.gmlmap import read_map_areas
from tools.kernel.scenario import check_scenario, read_scenario, unfilled_slots


def test_kernel_without_rcrs_home_is_a_usage_error(monkeypatch, capsys):
    monkeypatch.delenv("RCRS_HOME", raising=False)
    assert main(["kernel", "--map", "test"]) == 2
    assert "RCRS_HOME not set" in capsys.readouterr().err


def test_kernel_on_an_unbuilt_checkout_says_so_in_one_line(tmp_path, capsys):
    (tmp_path / "modules" / "kernel").mkdir(parents=True)
    assert main(["kernel", "--rcrs-home", str(tmp_path), "--map", "test"]) == 1
    out = capsys.readouterr()
    assert "ALL network interfaces" in out.out  # the warning, given without --netns
    err = out.err.strip().splitlines()
    assert len(err) == 1 and "is not a built rcrs-server checkout: missing jars/kernel.jar" in err[0]


def test_bench_kernel_without_rcrs_home_is_a_usage_error(monkeypatch, capsys):
    monkeypatch.delenv("RCRS_HOME", raising=False)
    assert main(["bench", "kernel"]) == 2
    assert "RCRS_HOME not set" in capsys.readouterr().err


def test_kernel_scenario_writes_a_valid_scenario(tmp_path, maps_dir, capsys):
    out = tmp_path / "fire.xml"
    code = main(["kernel-scenario", "--map", str(maps_dir / "test"), "-o", str(out), "--seed", "3",
                 "--fires", "4", "--fire-brigades", "2", "--json"])
    assert code == 0
    report = json.loads(capsys.readouterr().out)
    scen = read_scenario(out)
    check_scenario(scen, read_map_areas(maps_dir / "test" / "map" / "map.gml"))
    assert len(scen.fires) == 4 == report["spec"]["fires"] and len(scen.fire_brigades) == 2
    assert unfilled_slots(scen, frozenset({"fire_brigades", "civilians"})) == {}
    assert "seed=3" in out.read_text()


def test_kernel_scenario_on_a_missing_map_is_a_usage_error(tmp_path, capsys):
    assert main(["kernel-scenario", "--map", str(tmp_path), "-o", str(tmp_path / "x.xml")]) == 2
    assert "no map/map.gml" in capsys.readouterr().err
    assert main(["kernel-scenario", "--map", str(tmp_path / "map.gml"), "-o", str(tmp_path / "x.xml")]) == 2
    assert "map.gml: file not found" in capsys.readouterr().err


def test_kernel_scenario_takes_a_shipped_map_by_name(tmp_path, capsys):
    assert main(["kernel-scenario", "--map", "test", "-o", str(tmp_path / "x.xml"), "--seed", "6"]) == 0
    capsys.readouterr()
    from tools.kernel.scenarios import shipped_path

    # Our shipped test-map scenario is what this command made from the map with its per-map defaults, seed 6.
    assert read_scenario(tmp_path / "x.xml") == read_scenario(shipped_path("test"))


@pytest.mark.parametrize("argv", [["kernel", "--help"], ["kernel-scenario", "--help"], ["bench", "kernel", "--help"]])
def test_help_works(argv, capsys):
    assert main(argv) == 0
    assert "usage:" in capsys.readouterr().out
