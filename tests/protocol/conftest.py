"""Fixtures for the protocol tests: the recorded traces, loaded once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from protocol import read_trace
from protocol.trace import Trace


@pytest.fixture(scope="session")
def trace_files(traces_dir: Path) -> list[Path]:
    files = sorted(traces_dir.glob("*.jsonl.gz"))
    assert len(files) >= 26, f"expected the 26 recorded traces in {traces_dir}"
    return files


@pytest.fixture(scope="session")
def traces(trace_files: list[Path]) -> dict[str, Trace]:
    return {f.name: read_trace(f) for f in trace_files}


@pytest.fixture(scope="session")
def sample_payloads(traces: dict[str, Trace]) -> list[bytes]:
    """A few payloads of every message type seen (small ones first), for fuzzing around real frames."""
    by_urn: dict[bytes, list[bytes]] = {}
    for trace in traces.values():
        for frame in trace.frames:
            by_urn.setdefault(frame.payload[:3], []).append(frame.payload)
    out: list[bytes] = []
    for payloads in by_urn.values():
        payloads.sort(key=len)
        out.extend(payloads[:2])
        out.append(payloads[len(payloads) // 2])
    return out
