"""Checking a recorded trace against our codec: decode every frame, re-encode, compare.

A frame passes if re-encoding gives the recorded bytes exactly; if it gives other bytes that decode to
an equal message (the protocol allows map entries in any order), it passes "canonically" and is counted
apart. Anything else — a frame that does not decode, or re-encodes to a different message — fails.
"""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from .errors import ProtocolError
from .messages import RawMessage, decode_message, encode_message
from .trace import TraceReader
from .urn import MESSAGE_BY_CODE


@dataclass
class FrameFailure:
    seq: int
    dir: str
    reason: str


@dataclass
class TraceCheck:
    path: Path
    frames: int = 0
    byte_identical: int = 0
    canonical_only: int = 0  # bytes differ, decoded messages equal (map order only)
    fresh_order_identical: int = 0  # re-encoded in our canonical component order, still byte-identical
    counts: Counter[str] = field(default_factory=Counter)  # "<dir> <MESSAGE>" -> frames
    failed: int = 0  # frames that failed (only the first `max_failures` are listed)
    failures: list[FrameFailure] = field(default_factory=list)
    partial_bytes: int | None = None  # size of a trailing partial frame (not checked), if any
    error: str | None = None  # the trace itself was unreadable

    @property
    def ok(self) -> bool:
        return self.error is None and not self.failures

    @property
    def first_failure(self) -> FrameFailure | None:
        return self.failures[0] if self.failures else None

    def to_json(self) -> dict:
        return {
            "file": str(self.path), "ok": self.ok, "frames": self.frames, "byte_identical": self.byte_identical,
            "canonical_only": self.canonical_only, "failed": self.failed, "fresh_order_identical": self.fresh_order_identical,
            "counts": dict(sorted(self.counts.items())),
            "failures": [{"seq": f.seq, "dir": f.dir, "reason": f.reason} for f in self.failures],
            "partial_bytes": self.partial_bytes, "error": self.error,
        }


def message_name(urn: int) -> str:
    member = MESSAGE_BY_CODE.get(urn)
    return member.name if member is not None else f"URN_{urn}"


def check_trace(path: str | os.PathLike[str], *, max_failures: int = 20) -> TraceCheck:
    """Check every frame of one trace file (never raises for bad input: see ``error``/``failures``)."""
    result = TraceCheck(Path(path))
    try:
        with TraceReader(path) as reader:
            for frame in reader:
                result.frames += 1
                _check_frame(result, frame.seq, frame.dir, frame.payload, max_failures)
            if reader.partial is not None:
                result.partial_bytes = len(reader.partial.data)
    except ProtocolError as exc:
        result.error = str(exc)
    return result


def _check_frame(result: TraceCheck, seq: int, direction: str, payload: bytes, max_failures: int) -> None:
    def fail(reason: str) -> None:
        result.failed += 1
        if len(result.failures) < max_failures:  # keep counting, stop collecting
            result.failures.append(FrameFailure(seq, direction, reason))

    try:
        msg = decode_message(payload)
    except ProtocolError as exc:
        result.counts[f"{direction} UNDECODABLE"] += 1
        fail(f"does not decode: {exc}")
        return
    result.counts[f"{direction} {message_name(msg.urn)}"] += 1
    if isinstance(msg, RawMessage):
        result.counts[f"{direction} (raw)"] += 1
    try:
        again = encode_message(msg)
        fresh = encode_message(msg, keep_order=False)
    except ProtocolError as exc:
        fail(f"does not re-encode: {exc}")
        return
    if fresh == payload:
        result.fresh_order_identical += 1
    if again == payload:
        result.byte_identical += 1
        return
    try:
        same = decode_message(again) == msg
    except ProtocolError:
        same = False
    if same:
        result.canonical_only += 1
    else:
        fail(f"re-encodes to a different message ({len(again)} bytes vs {len(payload)})")
