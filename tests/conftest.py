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


@pytest.fixture(scope="session")
def kernel_seed_2_buildings() -> tuple[dict[int, int], dict[int, int]]:
    """Floors and building codes the kernel's GIS drew on the test map with kernel seed 2 (read from that run's
    game log): 959 and 249 are heavy there, and a random fire in 959 burnt it out live."""
    floors = {247: 2, 248: 2, 249: 2, 250: 3, 251: 3, 253: 1, 254: 2, 255: 1, 298: 2, 905: 3, 934: 1, 935: 3,
              936: 1, 937: 2, 938: 1, 939: 3, 940: 1, 941: 2, 942: 1, 943: 3, 944: 3, 945: 3, 946: 2, 947: 1,
              948: 3, 949: 1, 950: 1, 951: 2, 952: 1, 953: 2, 954: 2, 955: 1, 956: 3, 957: 2, 958: 1, 959: 3,
              960: 3}
    codes = dict.fromkeys(floors, 0) | {247: 1, 942: 1, 953: 1, 955: 1, 956: 1, 254: 2}
    return floors, codes


@pytest.fixture(autouse=True)
def _own_startup_file(tmp_path, monkeypatch):
    """Measured kernel start-ups (tools.kernel.startup) go to a file of the test, never the user's."""
    monkeypatch.setenv("FIREBRIGADE_STARTUP_FILE", str(tmp_path / "kernel-startup.json"))
