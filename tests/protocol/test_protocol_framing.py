"""Framing: any chunking yields the same frames; hostile or truncated streams raise FrameError."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import (
    AKRest,
    Connection,
    DecodeError,
    FrameDecoder,
    FrameError,
    ProtocolError,
    encode_frame,
    split_frame,
)

payloads = st.lists(st.binary(max_size=300), max_size=12)


def _split(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts})
    out, prev = [], 0
    for p in points + [len(data)]:
        out.append(data[prev:p])
        prev = p
    return out


@settings(max_examples=1500, deadline=None)
@given(payloads, st.lists(st.integers(min_value=0, max_value=10_000), max_size=30))
def test_any_chunking_yields_the_same_frames(frames: list[bytes], cuts: list[int]) -> None:
    stream = b"".join(encode_frame(p) for p in frames)
    dec = FrameDecoder(max_frame_size=1000)
    got: list[bytes] = []
    for chunk in _split(stream, cuts):
        got.extend(dec.feed(chunk))
    assert got == frames
    assert dec.buffered == 0
    dec.eof()


@settings(max_examples=800, deadline=None)
@given(payloads.filter(bool), st.data())
def test_stream_cut_inside_a_frame_fails_at_eof(frames: list[bytes], data: st.DataObject) -> None:
    stream = b"".join(encode_frame(p) for p in frames)
    boundaries = set()
    pos = 0
    for p in frames:
        boundaries.add(pos)
        pos += 4 + len(p)
    cut = data.draw(st.integers(min_value=1, max_value=len(stream) - 1).filter(lambda c: c not in boundaries))
    dec = FrameDecoder()
    dec.feed(stream[:cut])
    assert dec.buffered > 0
    with pytest.raises(FrameError, match="stream ended inside"):
        dec.eof()


def test_hostile_length_prefix_is_refused_before_buffering() -> None:
    dec = FrameDecoder(max_frame_size=1 << 20)
    with pytest.raises(FrameError, match="exceeds the maximum frame size"):
        dec.feed(b"\x7f\xff\xff\xff")
    with pytest.raises(FrameError):  # the stream stays failed
        dec.feed(b"\x00")
    # Split header: refused as soon as its fourth byte is in, with nothing of the payload buffered.
    dec = FrameDecoder(max_frame_size=10)
    assert dec.feed(b"\x00\x00") == []
    with pytest.raises(FrameError, match="frame #0 at stream offset 0"):
        dec.feed(b"\x00\x0b" + b"x" * 5)


def test_frame_at_the_limit_is_accepted() -> None:
    dec = FrameDecoder(max_frame_size=10)
    assert dec.feed(encode_frame(b"0123456789")) == [b"0123456789"]


def test_error_names_the_frame_index_and_offset() -> None:
    dec = FrameDecoder(max_frame_size=3)
    dec.feed(encode_frame(b"abc") + encode_frame(b"de"))
    with pytest.raises(FrameError, match=r"frame #2 at stream offset 13"):
        dec.feed(encode_frame(b"toolong"))


def test_split_frame_checks_the_prefix() -> None:
    assert split_frame(encode_frame(b"xy")) == b"xy"
    with pytest.raises(FrameError):
        split_frame(b"\x00\x00\x00\x05ab")
    with pytest.raises(FrameError):
        split_frame(b"\x00\x00")


def test_connection_decodes_sends_and_survives_a_bad_frame() -> None:
    conn = Connection(max_frame_size=1000)
    good = AKRest(agent_id=7, time=3)
    stream = conn.send(good) + encode_frame(b"\xff\xff") + conn.send(good)
    conn.receive_data(stream[:5])
    assert conn.next_message() is None
    conn.receive_data(stream[5:])
    assert conn.next_message() == good
    with pytest.raises(DecodeError, match="frame #1"):
        conn.next_message()
    assert conn.next_message() == good
    assert conn.next_message() is None
    conn.receive_data(b"")  # clean EOF
    assert conn.closed


def test_connection_eof_inside_frame() -> None:
    conn = Connection()
    conn.receive_data(AKRest(1, 1).frame()[:-1])
    with pytest.raises(FrameError):
        conn.receive_eof()


@settings(max_examples=1500, deadline=None)
@given(st.binary(max_size=400), st.integers(min_value=0, max_value=64))
def test_random_streams_raise_only_protocol_errors(data: bytes, limit: int) -> None:
    conn = Connection(max_frame_size=limit)
    try:
        conn.receive_data(data)
        while True:
            try:
                if conn.next_message() is None:
                    break
            except DecodeError:
                continue
        conn.receive_eof()
    except ProtocolError:
        pass
