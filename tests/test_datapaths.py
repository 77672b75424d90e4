"""The data the defaults and tests need ships with the package; one resolver finds maps and traces."""

from __future__ import annotations

import fnmatch
import tomllib
from pathlib import Path

import pytest

from sim_lite.gml import load_map
from tools import cli, datapaths

REPO = Path(__file__).resolve().parent.parent


def test_the_shipped_maps_load_with_their_sizes():
    assert load_map(datapaths.find_map("test")).n_buildings == 37
    sakae = load_map(datapaths.find_map("sakae"))
    era = load_map(datapaths.find_map("sakae-fire-era"))
    assert sakae.n_buildings == era.n_buildings == 626
    assert len(era.scenario.fires) == 7 and len(era.scenario.civilians) == 300 and not sakae.scenario.fires
    for name in ("test", "sakae", "sakae-fire-era"):
        assert (datapaths.find_map(name) / "config" / "resq-fire.cfg").is_file()


def test_the_shipped_traces_are_all_26():
    assert len(sorted(datapaths.traces_dir().glob("*.jsonl.gz"))) == 26


def test_every_shipped_data_file_is_package_data():
    """`pip install .` (not editable) must carry every file the resolver points at: each one under a package's
    data/ is matched by a package-data pattern of pyproject.toml."""
    patterns = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    for package in ("sim_lite", "protocol"):
        root = REPO / package
        files = [p.relative_to(root).as_posix() for p in (root / "data").rglob("*") if p.is_file()]
        assert files
        missing = [f for f in files if not any(fnmatch.fnmatchcase(f, pat) for pat in patterns[package])]
        assert not missing, f"{package}: not package data: {missing}"


def test_every_origin_is_recorded():
    for readme in (datapaths.shipped_maps_dir() / "README.md", datapaths.traces_dir() / "README.md"):
        text = readme.read_text()
        assert "rcrs-server" in text and "0680463a" in text


def test_a_directory_is_taken_as_given_and_a_name_is_looked_up(tmp_path, monkeypatch):
    assert datapaths.find_map(datapaths.shipped_maps_dir() / "test") == datapaths.shipped_maps_dir() / "test"
    monkeypatch.delenv("RCRS_HOME", raising=False)
    with pytest.raises(datapaths.DataNotFoundError, match=r"map 'kobe'.*known: .*sakae.*test"):
        datapaths.find_map("kobe")
    with pytest.raises(datapaths.DataNotFoundError, match="not an RCRS map directory"):
        datapaths.find_map(tmp_path)


@pytest.mark.parametrize("where", ["rcrs_home", "RCRS_HOME", "FIREBRIGADE_SHARED"])
def test_a_checkout_or_the_shared_folder_adds_maps_but_the_shipped_ones_come_first(tmp_path, monkeypatch, where):
    root = tmp_path / "place"
    datapaths.export_map(datapaths.find_map("test"), root / "maps" / "kobe")
    datapaths.export_map(datapaths.find_map("test"), root / "maps" / "test")
    monkeypatch.delenv("RCRS_HOME", raising=False)
    monkeypatch.delenv("FIREBRIGADE_SHARED", raising=False)
    home = None
    if where == "rcrs_home":
        home = root
    else:
        monkeypatch.setenv(where, str(root))
    assert datapaths.find_map("kobe", rcrs_home=home) == root / "maps" / "kobe"
    assert (root / "maps" / "kobe" / "map" / "map.gml").is_file()  # exported uncompressed, as the kernel wants
    assert datapaths.find_map("test", rcrs_home=home) == datapaths.shipped_maps_dir() / "test"
    assert "kobe" in datapaths.known_maps(home)


def test_the_defaults_of_sim_run_and_freeburn_have_fire(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert cli.main(["sim", "run", "--steps", "30", "--png"]) == 0
    out = capsys.readouterr().out
    assert "fires at the start: 905, 254" in out and (tmp_path / "sim-run.png").is_file()
    assert "burning (2)" in out and "burnt out (8)" in out  # every count is named
    assert cli.main(["sim", "freeburn", "--steps", "40", "--checkpoints", "40", "--json"]) == 0
    import json

    data = json.loads(capsys.readouterr().out)
    assert data["ignite"] == [905, 254] and sum(data["counts"]["0"]["40"][1:]) >= 2


def test_freeburn_names_its_columns(capsys):
    assert cli.main(["sim", "freeburn", "--steps", "10", "--checkpoints", "10"]) == 0
    header = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("seed"))
    assert header.split()[:4] == ["seed", "step", "0", "unburnt"] and header.rstrip().endswith("8 burnt out")


def test_map_info_lists_ids_areas_refuges_and_the_largest_and_most_central(capsys):
    import json

    assert cli.main(["map", "info", "test", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert info["buildings_count"] == len(info["buildings"]) == 37
    assert info["refuges"] == [255, 298] and info["hydrants"] == []
    by_id = {b["id"]: b for b in info["buildings"]}
    areas = sorted((b["floor_area_m2"] for b in info["buildings"]), reverse=True)
    assert [by_id[b]["floor_area_m2"] for b in info["largest"]] == areas[:len(info["largest"])]
    assert set(by_id[info["largest"][0]]) >= {"ground_area_m2", "floors", "material", "kind"}
    cx, cy = info["centre_mm"]
    dist = sorted(((b["x_mm"] - cx) ** 2 + (b["y_mm"] - cy) ** 2) for b in info["buildings"])
    first = by_id[info["most_central"][0]]
    assert (first["x_mm"] - cx) ** 2 + (first["y_mm"] - cy) ** 2 == dist[0]
    assert cli.main(["map", "info", "sakae-fire-era"]) == 0
    out = capsys.readouterr().out
    assert "hydrants: 187585" in out and "largest buildings" in out and "most central buildings" in out
