"""The recorded kernel traces are our real peer: every frame must decode and re-encode byte for byte."""

from __future__ import annotations

import base64
import gzip
import json
from pathlib import Path

import pytest

from protocol import (
    AKAcknowledge,
    AKConnect,
    AKExtinguish,
    AKMove,
    AKSpeak,
    EntityURN,
    KAConnectError,
    KAConnectOK,
    KASense,
    PropertyURN,
    Shutdown,
    decode_message,
    encode_message,
)
from protocol.trace import TO_AGENT, TO_KERNEL, Trace
from protocol.tracecheck import check_trace

FIRE_BRIGADE_ID = 210552869  # from protocol/data/traces/README.md


def test_every_frame_of_every_trace_round_trips(traces: dict[str, Trace]) -> None:
    checked = 0
    for name, trace in traces.items():
        for frame in trace.frames:
            msg = decode_message(frame.payload)
            assert encode_message(msg) == frame.payload, f"{name} seq {frame.seq}"
            checked += 1
    assert checked == 10210  # the README's frame count


def test_check_trace_reports_every_file_byte_identical(trace_files: list[Path]) -> None:
    for path in trace_files[:4]:
        r = check_trace(path)
        assert r.ok, (path, r.failures, r.error)
        assert r.byte_identical == r.frames > 0
        assert r.canonical_only == 0


def _decoded(trace: Trace, direction: str, cls: type) -> list:
    out = []
    for frame in trace.frames:
        if frame.dir == direction:
            msg = decode_message(frame.payload)
            if isinstance(msg, cls):
                out.append((frame, msg))
    return out


def test_frames_we_build_equal_the_recorded_agent_frames(traces: dict[str, Trace]) -> None:
    """AKConnect / AKAcknowledge / AKMove / AKExtinguish built from the recorded values, not decoded ones."""
    seen = {AKConnect: 0, AKAcknowledge: 0, AKMove: 0, AKExtinguish: 0}
    for trace in traces.values():
        for frame, m in _decoded(trace, TO_KERNEL, AKConnect):
            built = AKConnect(request_id=m.request_id, name=m.name,
                              requested_entity_types=tuple(int(t) for t in m.requested_entity_types))
            assert built.frame() == frame.data
            seen[AKConnect] += 1
        for frame, m in _decoded(trace, TO_KERNEL, AKAcknowledge):
            assert AKAcknowledge(request_id=m.request_id, agent_id=m.agent_id).frame() == frame.data
            seen[AKAcknowledge] += 1
        for frame, m in _decoded(trace, TO_KERNEL, AKMove):
            if m.destination_x == -1 and m.destination_y == -1:
                built = AKMove(m.agent_id, m.time, tuple(m.path))  # defaults -1/-1
            else:
                built = AKMove(m.agent_id, m.time, tuple(m.path), m.destination_x, m.destination_y)
            assert built.frame() == frame.data
            seen[AKMove] += 1
        for frame, m in _decoded(trace, TO_KERNEL, AKExtinguish):
            assert AKExtinguish(m.agent_id, m.time, target=m.target, water=m.water).frame() == frame.data
            seen[AKExtinguish] += 1
    assert seen[AKConnect] == 26 and seen[AKAcknowledge] == 16 and seen[AKExtinguish] == 6
    assert seen[AKMove] == 4280


def test_fire_brigade_handshake_values(traces: dict[str, Trace]) -> None:
    trace = traces["testfire-firebrigade-1.jsonl.gz"]
    (_, connect), = _decoded(trace, TO_KERNEL, AKConnect)
    assert connect.version == 2 and connect.name == "sample.SampleFireBrigade"
    assert connect.requested_entity_types == (EntityURN.FIRE_BRIGADE,)
    (_, ok), = _decoded(trace, TO_AGENT, KAConnectOK)
    assert ok.agent_id == FIRE_BRIGADE_ID and ok.request_id == connect.request_id
    assert len(ok.entities) == 98
    me = next(e for e in ok.entities if e.id == FIRE_BRIGADE_ID)
    assert me.urn == EntityURN.FIRE_BRIGADE
    assert me.value(PropertyURN.WATER_QUANTITY) == 15000
    # Config values arrive as strings and read as typed values.
    assert ok.config.get_int("fire.tank.maximum") == 15000
    assert ok.config.get_int("fire.extinguish.max-sum") == 3000
    assert ok.config.get_int("kernel.agents.ignoreuntil") == 3
    # Buildings carry their outline as typed edges; a wall has neighbour 0.
    building = next(e for e in ok.entities if e.urn == EntityURN.BUILDING)
    edges = building.value(PropertyURN.EDGES)
    assert edges and all(len(e) == 5 for e in edges)
    assert any(not e.passable for e in edges) and any(e.passable for e in edges)
    # The outline is closed: each edge starts where the previous one ended.
    for a, b in zip(edges, edges[1:] + edges[:1], strict=True):
        assert (a.end_x, a.end_y) == (b.start_x, b.start_y)
    assert building.get(PropertyURN.FIERYNESS) is None  # stripped from KAConnectOK (§4.2)


def test_sense_water_and_fieryness_follow_the_recorded_fire(traces: dict[str, Trace]) -> None:
    trace = traces["testfire-firebrigade-1.jsonl.gz"]
    senses = [m for _, m in _decoded(trace, TO_AGENT, KASense)]
    assert [s.time for s in senses] == list(range(1, 301))
    water = []
    fieryness_905 = []
    for s in senses:
        assert s.agent_id == FIRE_BRIGADE_ID
        for c in s.updates.changes:
            if c.id == FIRE_BRIGADE_ID and c.get(PropertyURN.WATER_QUANTITY) is not None:
                water.append(c.value(PropertyURN.WATER_QUANTITY))
            if c.id == 905 and c.get(PropertyURN.FIERYNESS) is not None:
                fieryness_905.append(c.value(PropertyURN.FIERYNESS))
    assert water[0] == 15000 and min(water) == 0
    drops = {a - b for a, b in zip(water, water[1:], strict=False) if b < a}
    assert drops == {3000}
    assert fieryness_905[0] == 0 and fieryness_905[-1] == 5
    heard = [h for s in senses for h in s.hearing]
    assert heard and all(isinstance(h, AKSpeak) and isinstance(h.message, bytes) for h in heard)


def test_refused_connection_and_shutdown(traces: dict[str, Trace]) -> None:
    (_, err), = _decoded(traces["test-civilian-6.jsonl.gz"], TO_AGENT, KAConnectError)
    assert err.reason == "No more agents"
    last = traces["test-firebrigade-1.jsonl.gz"].frames[-1]
    assert isinstance(decode_message(last.payload), Shutdown)


def test_reencoding_in_canonical_order_after_shuffling_is_equal_up_to_order(traces: dict[str, Trace]) -> None:
    """A frame whose components arrive in another order decodes equal and re-encodes to its own bytes."""
    frame = traces["testfire-firebrigade-1.jsonl.gz"].frames[1]
    ok = decode_message(frame.payload)
    shuffled = encode_message(KAConnectOK(ok.request_id, ok.agent_id, ok.entities, ok.config,
                                          order=(525, 523, 514, 513)))
    assert shuffled != frame.payload and len(shuffled) == len(frame.payload)
    again = decode_message(shuffled)
    assert again == ok and again.order == (525, 523, 514, 513)
    assert encode_message(again) == shuffled
    assert encode_message(again, keep_order=False) == frame.payload


def test_trace_header_matches_readme(traces: dict[str, Trace]) -> None:
    for name, trace in traces.items():
        assert trace.header.map == name.split("-")[0]
        assert trace.header.kernel == "rcrs-server 0680463a"
        assert trace.partial is None and not trace.truncated
        assert [f.seq for f in trace.frames] == list(range(len(trace.frames)))


def test_raw_lines_match_reader(trace_files: list[Path]) -> None:
    path = trace_files[0]
    lines = gzip.open(path).read().splitlines()
    from protocol import read_trace

    t = read_trace(path)
    for line, frame in zip(lines[1:], t.frames, strict=True):
        obj = json.loads(line)
        assert base64.b64decode(obj["data"]) == frame.data and obj["seq"] == frame.seq


@pytest.mark.parametrize("name", ["test-policeforce-1.jsonl.gz"])
def test_police_clear_area_and_speak(traces: dict[str, Trace], name: str) -> None:
    from protocol import AKClearArea

    cleared = _decoded(traces[name], TO_KERNEL, AKClearArea)
    assert len(cleared) == 257
    spoken = _decoded(traces[name], TO_KERNEL, AKSpeak)
    assert len(spoken) == 257 and all(m.message for _, m in spoken)
