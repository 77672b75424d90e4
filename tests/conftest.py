"""Shared test fixtures: where the project's shared data (traces, maps, specs) lives."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent


def shared_dir() -> Path:
    """`../shared` beside the checkout, or FIREBRIGADE_SHARED."""
    return Path(os.environ.get("FIREBRIGADE_SHARED", REPO.parent / "shared")).resolve()


@pytest.fixture(scope="session")
def shared() -> Path:
    path = shared_dir()
    if not (path / "traces").is_dir():
        # In CI the shared data must be there: a silent skip would hide every trace and map test.
        if os.environ.get("CI"):
            pytest.fail(f"shared data not found at {path} (set FIREBRIGADE_SHARED)")
        pytest.skip(f"shared data not found at {path} (set FIREBRIGADE_SHARED)")
    return path


@pytest.fixture(scope="session")
def traces_dir(shared: Path) -> Path:
    return shared / "traces"


@pytest.fixture(scope="session")
def maps_dir(shared: Path) -> Path:
    return shared / "maps"


@pytest.fixture(autouse=True)
def _own_startup_file(tmp_path, monkeypatch):
    """Measured kernel start-ups (tools.kernel.startup) go to a file of the test, never the user's."""
    monkeypatch.setenv("FIREBRIGADE_STARTUP_FILE", str(tmp_path / "kernel-startup.json"))
