"""Fixtures for the agent tests: the recorded fire-brigade traces."""

from __future__ import annotations

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def brigade_traces(traces_dir: Path) -> list[Path]:
    found = sorted(traces_dir.glob("*-firebrigade-*.jsonl.gz"))
    assert found, f"no fire-brigade traces in {traces_dir}"
    return found
