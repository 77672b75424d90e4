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


@pytest.fixture(scope="session")
def sakae_team_ok():
    """The KAConnectOK of the first brigade of the recorded Sakae team (protocol/data/traces/sakae-team): the
    initial world every brigade of that team was given. `WorldModel.from_connect_ok` builds a fresh world of it."""
    from protocol.messages import KAConnectOK, decode_message
    from protocol.trace import read_trace
    from tools.agent_bench import team_traces

    first = team_traces(datapaths.team_trace_dir())[0]
    return next(m for m in (decode_message(f.payload) for f in read_trace(first).frames) if isinstance(m, KAConnectOK))


@pytest.fixture(autouse=True)
def _own_startup_file(tmp_path, monkeypatch):
    """Measured kernel start-ups (tools.kernel.startup) go to a file of the test, never the user's."""
    monkeypatch.setenv("FIREBRIGADE_STARTUP_FILE", str(tmp_path / "kernel-startup.json"))
