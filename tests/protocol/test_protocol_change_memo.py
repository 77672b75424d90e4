"""The change memo (`protocol._values.decode_changeset_at`) gives exactly what the protobuf runtime alone gives.

Reference everywhere: the runtime's parse of the whole ChangeSetProto, then `decode_changeset` (the path every
KASense took before the memo). Compared on every recorded KASense, cold and warm, across memo generations,
on the world model step by step, and on mutated real change sets (value or error message alike).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from agent.world import WorldModel
from protocol import _values
from protocol._values import clear_change_memo, decode_changeset, decode_changeset_at
from protocol._wire import read_varint
from protocol.entities import ChangeSet, EntityChange, Property
from protocol.errors import DecodeError
from protocol.messages import KAConnectOK, KASense, _entries, _parse_changeset, decode_message, encode_message
from protocol.trace import Trace
from protocol.urn import ComponentURN, EntityURN, PropertyURN


def _reference(buf: bytes, s: int, e: int) -> ChangeSet | str:
    try:
        return decode_changeset(_parse_changeset(buf[s:e]))
    except DecodeError as exc:
        return f"DecodeError: {exc}"


def _memo(buf: bytes, s: int, e: int) -> ChangeSet | str:
    try:
        return decode_changeset_at(buf, s, e, _parse_changeset)
    except DecodeError as exc:
        return f"DecodeError: {exc}"


def _changeset_span(payload: bytes) -> tuple[int, int]:
    """Where the KASense's change set (its MessageComponentProto's field 1) lies in the payload."""
    _, entries = _entries(payload, 0, len(payload))
    for key, vs, ve in entries:
        if key == ComponentURN.UPDATES:
            assert payload[vs] == 0x0A  # changeSet, length-delimited
            n, start = read_varint(payload, vs + 1, ve)
            assert start + n == ve
            return start, ve
    raise AssertionError("a KASense without updates")


def _senses(trace: Trace) -> list[bytes]:
    return [f.payload for f in trace.frames
            if f.dir == "to_agent" and f.payload and isinstance(decode_message(f.payload), KASense)]


@pytest.fixture(scope="module")
def spans(traces: dict[str, Trace]) -> list[tuple[bytes, int, int]]:
    out = []
    for name in sorted(traces):
        for payload in _senses(traces[name]):
            s, e = _changeset_span(payload)
            out.append((payload, s, e))
    assert len(out) > 1000
    return out


def test_every_recorded_change_set_decodes_as_the_runtime_alone_cold_and_warm(spans) -> None:  # noqa: ANN001
    clear_change_memo()
    reference = [_reference(*x) for x in spans]
    assert all(isinstance(r, ChangeSet) for r in reference)
    cold = [_memo(*x) for x in spans]
    warm = [_memo(*x) for x in spans]  # every change is remembered now
    assert cold == reference and warm == reference
    # ...and the decoded KASense is the old one, re-encoding byte for byte.
    for payload, _, _ in spans[::7]:
        assert encode_message(decode_message(payload)) == payload


def test_small_generations_stay_bounded_and_right(spans, monkeypatch: pytest.MonkeyPatch) -> None:  # noqa: ANN001
    monkeypatch.setattr(_values, "MEMO_GENERATION", 16)
    clear_change_memo()
    for x in spans[:600]:
        assert _memo(*x) == _reference(*x)
        assert len(_values._memo_young) <= 16 and len(_values._memo_old) <= 16
    clear_change_memo()


def test_the_world_after_every_step_is_the_runtime_decoded_one(traces: dict[str, Trace]) -> None:
    clear_change_memo()
    for name in ("test-firebrigade-1.jsonl.gz", "testfire-firebrigade-1.jsonl.gz"):
        frames = [f.payload for f in traces[name].frames if f.dir == "to_agent" and f.payload]
        ok = next(m for m in map(decode_message, frames) if isinstance(m, KAConnectOK))
        with_memo, alone = WorldModel.from_connect_ok(ok), WorldModel.from_connect_ok(ok)
        for payload in _senses(traces[name]):
            sense = decode_message(payload)
            reference = _reference(payload, *_changeset_span(payload))
            with_memo.merge_sense(sense)
            alone.merge_sense(KASense(agent_id=sense.agent_id, time=sense.time, updates=reference))
            assert with_memo.snapshot() == alone.snapshot()
            for a in ("fieryness", "temperature", "last_seen"):
                assert np.array_equal(getattr(with_memo, a), getattr(alone, a))


def _change_bytes(change: EntityChange) -> bytes:
    return _values.changeset_body(ChangeSet((change,), ()))


def test_a_bad_change_gives_the_runtimes_error_and_is_not_remembered() -> None:
    clear_change_memo()
    good = EntityChange(int(EntityURN.BUILDING), 905, (Property(int(PropertyURN.FIERYNESS), True, 1),))
    # FIERYNESS as an int list: the wrong oneof member for an int property.
    bad = EntityChange(int(EntityURN.BUILDING), 906, (Property(int(PropertyURN.FIERYNESS), True, (1, 2)),))
    ok_bytes = _change_bytes(good)
    assert _memo(ok_bytes, 0, len(ok_bytes)) == ChangeSet((good,), ())
    both = ok_bytes + _change_bytes(bad)
    error = _memo(both, 0, len(both))
    assert error == _reference(both, 0, len(both))
    assert isinstance(error, str) and "change of entity 906" in error and "FIERYNESS" in error
    assert _memo(both, 0, len(both)) == error  # still an error: the bad change was not remembered
    truncated = ok_bytes + b"\x0a\x04\x08\x01\x1a\x05"  # a sub-message that runs past its own length
    assert _memo(truncated, 0, len(truncated)) == _reference(truncated, 0, len(truncated))
    assert "malformed ChangeSetProto" in _memo(truncated, 0, len(truncated))


def test_deletes_and_unknown_fields_take_the_runtime_path() -> None:
    clear_change_memo()
    change = EntityChange(int(EntityURN.ROAD), 256, (Property(int(PropertyURN.BLOCKADES), True, (7, 8)),))
    with_deletes = _values.changeset_body(ChangeSet((change,), (11, 12)))
    assert _memo(with_deletes, 0, len(with_deletes)) == ChangeSet((change,), (11, 12))
    unknown = _change_bytes(change) + b"\x18\x05"  # field 3, a varint the schema does not know
    assert _memo(unknown, 0, len(unknown)) == _reference(unknown, 0, len(unknown)) == ChangeSet((change,), ())


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data())
def test_mutated_real_change_sets_decode_or_fail_exactly_as_the_runtime(spans, data) -> None:  # noqa: ANN001
    payload, s, e = data.draw(st.sampled_from(spans[::5]))
    body = bytearray(payload[s:e])
    for _ in range(data.draw(st.integers(1, 3))):
        at = data.draw(st.integers(0, len(body) - 1))
        body[at] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, 8))
    body = bytes(body[: len(body) - cut])
    if data.draw(st.booleans()):
        clear_change_memo()
    assert _memo(body, 0, len(body)) == _reference(body, 0, len(body))
    assert _memo(body, 0, len(body)) == _reference(body, 0, len(body))  # warm
    framed = b"\xff" + body + b"\xff"  # inside a larger buffer, as in a frame
    assert _memo(framed, 1, len(framed) - 1) == _reference(framed, 1, len(framed) - 1)

