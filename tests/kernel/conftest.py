"""The kernel's tests see the maps as an rcrs-server checkout holds them: map/map.gml uncompressed."""

from __future__ import annotations

from pathlib import Path

import pytest

from tools import datapaths


@pytest.fixture(scope="session")
def maps_dir(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("rcrs-maps")
    for name in ("test", "sakae", "sakae-fire-era"):
        datapaths.export_map(datapaths.find_map(name), root / name)
    return root
