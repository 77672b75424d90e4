"""Shared test fixtures: where the test data (recorded traces, maps) lives.

Both come with the package (`tools.datapaths`: `protocol/data/traces`, `sim_lite/data/maps`), so the tests need
nothing beside the checkout.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tools import datapaths


@pytest.fixture(scope="session")
def traces_dir() -> Path:
    return datapaths.traces_dir()


@pytest.fixture(scope="session")
def maps_dir() -> Path:
    """The shipped maps folder: test/, sakae/, sakae-fire-era/."""
    return datapaths.shipped_maps_dir()
