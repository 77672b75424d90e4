"""The `rcrs-trace/1` file format (protocol/data/traces/README.md): reader and incremental writer.

A trace is gzip-compressed JSON Lines. Line 1 is a header object (``"format": "rcrs-trace/1"``, map,
client, kernel, recorded, framing); every later line is one frame
``{"seq": n, "t": s, "dir": "to_kernel"|"to_agent", "data": <base64 of the frame incl. its length
prefix>}``; a stream that ended inside a frame ends with ``{"seq": n, "dir": ..., "partial": true,
"data": <base64 of the bytes left>}``.

The reader checks everything (header, seq running 0..n-1, direction, base64, each length prefix against
its body) and raises `TraceError` naming the file and the line/seq at fault. The writer is what a live
recording uses: it appends to ``<path>.part``, flushing the gzip stream after every frame so a crash
leaves a file `read_trace(..., recover=True)` can read, and renames it to ``<path>`` on `close`.
"""

from __future__ import annotations

import base64
import binascii
import gzip
import json
import os
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from .errors import TraceError

FORMAT = "rcrs-trace/1"
TO_KERNEL = "to_kernel"
TO_AGENT = "to_agent"
DIRECTIONS = (TO_KERNEL, TO_AGENT)
DEFAULT_FRAMING = (
    "Each message is a serialized protobuf MessageProto preceded by its byte length as a 4-byte "
    "big-endian unsigned integer."
)
_HEADER_KEYS = ("map", "client", "kernel", "recorded", "framing")


@dataclass(frozen=True)
class TraceHeader:
    map: str
    client: str
    kernel: str
    recorded: str
    framing: str = DEFAULT_FRAMING
    #: Any further header keys, kept as read.
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return {"format": FORMAT, "map": self.map, "client": self.client, "kernel": self.kernel,
                "recorded": self.recorded, "framing": self.framing, **self.extra}


@dataclass(frozen=True, slots=True)
class TraceFrame:
    """One complete frame: ``data`` is its exact bytes, the 4-byte length prefix included."""

    seq: int
    t: float
    dir: str
    data: bytes

    @property
    def payload(self) -> bytes:
        return self.data[4:]


@dataclass(frozen=True, slots=True)
class PartialFrame:
    """The bytes of a frame the stream ended inside."""

    seq: int
    dir: str
    data: bytes


@dataclass(frozen=True)
class Trace:
    path: Path
    header: TraceHeader
    frames: tuple[TraceFrame, ...]
    partial: PartialFrame | None = None
    #: True if `recover=True` stopped at a truncated gzip stream or an unfinished last line.
    truncated: bool = False


def _check_frame_bytes(data: bytes, where: str) -> None:
    if len(data) < 4:
        raise TraceError(f"{where}: frame of {len(data)} bytes is shorter than its length prefix")
    n = int.from_bytes(data[:4], "big")
    if n != len(data) - 4:
        raise TraceError(f"{where}: length prefix says {n} bytes, frame body has {len(data) - 4}")


def _b64(value: object, where: str) -> bytes:
    if not isinstance(value, str):
        raise TraceError(f"{where}: 'data' is not a base64 string")
    try:
        return base64.b64decode(value, validate=True)
    except (binascii.Error, ValueError):
        raise TraceError(f"{where}: 'data' is not valid base64") from None


def _parse_header(line: bytes, path: Path) -> TraceHeader:
    try:
        obj = json.loads(line)
    except (ValueError, UnicodeDecodeError):
        raise TraceError(f"{path}: line 1 is not a JSON header") from None
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        fmt = obj.get("format") if isinstance(obj, dict) else None
        raise TraceError(f"{path}: line 1 is not an {FORMAT} header (format {fmt!r})")
    values = {}
    for key in _HEADER_KEYS:
        v = obj.get(key, DEFAULT_FRAMING if key == "framing" else None)
        if not isinstance(v, str):
            raise TraceError(f"{path}: header field {key!r} missing or not a string")
        values[key] = v
    extra = {k: v for k, v in obj.items() if k != "format" and k not in _HEADER_KEYS}
    return TraceHeader(**values, extra=extra)


def _parse_line(line: bytes, lineno: int, expect_seq: int, path: Path) -> TraceFrame | PartialFrame:
    where = f"{path}: line {lineno}"
    try:
        obj = json.loads(line)
    except (ValueError, UnicodeDecodeError):
        raise TraceError(f"{where}: not a JSON object") from None
    if not isinstance(obj, dict):
        raise TraceError(f"{where}: not a JSON object")
    seq = obj.get("seq")
    if type(seq) is not int:
        raise TraceError(f"{where}: 'seq' missing or not an integer")
    where = f"{path}: seq {seq} (line {lineno})"
    if seq != expect_seq:
        raise TraceError(f"{where}: expected seq {expect_seq}")
    direction = obj.get("dir")
    if direction not in DIRECTIONS:
        raise TraceError(f"{where}: 'dir' is {direction!r}, expected one of {DIRECTIONS}")
    data = _b64(obj.get("data"), where)
    if obj.get("partial") is True:
        return PartialFrame(seq, direction, data)
    t = obj.get("t")
    if type(t) not in (int, float):
        raise TraceError(f"{where}: 't' missing or not a number")
    _check_frame_bytes(data, where)
    return TraceFrame(seq, float(t), direction, data)


class TraceReader:
    """Streams a trace: ``header`` on open, then iterate for `TraceFrame`s; ``partial`` afterwards."""

    def __init__(self, path: str | os.PathLike[str], *, recover: bool = False) -> None:
        self.path = Path(path)
        self.recover = recover
        self.partial: PartialFrame | None = None
        self.truncated = False
        try:
            self._file: BinaryIO = gzip.open(self.path, "rb")  # type: ignore[assignment]
        except OSError as exc:
            raise TraceError(f"{self.path}: cannot open: {exc.strerror or exc}") from None
        try:
            first = self._file.readline()
        except (OSError, EOFError, zlib.error) as exc:
            self._file.close()
            raise TraceError(f"{self.path}: not a readable gzip file ({exc})") from None
        if not first:
            self._file.close()
            raise TraceError(f"{self.path}: empty trace (no header line)")
        try:
            self.header = _parse_header(first, self.path)
        except TraceError:
            self._file.close()
            raise

    def __enter__(self) -> TraceReader:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        self._file.close()

    def __iter__(self) -> Iterator[TraceFrame]:
        seq = 0
        lineno = 1
        f = self._file
        while True:
            try:
                line = f.readline()
            except (OSError, EOFError, zlib.error) as exc:
                if self.recover:
                    self.truncated = True
                    return
                raise TraceError(f"{self.path}: gzip stream truncated or corrupt after seq {seq - 1} ({exc})") from None
            if not line:
                return
            lineno += 1
            if not line.endswith(b"\n"):
                # Every line the writer produces ends in a newline; without it the file was cut.
                if self.recover:
                    self.truncated = True
                    return
            if not line.strip():
                raise TraceError(f"{self.path}: line {lineno} is empty")
            if self.partial is not None:
                raise TraceError(f"{self.path}: line {lineno}: frame after the partial line (seq {self.partial.seq})")
            item = _parse_line(line, lineno, seq, self.path)
            seq += 1
            if isinstance(item, PartialFrame):
                self.partial = item
                continue
            yield item


def iter_trace(path: str | os.PathLike[str]) -> Iterator[TraceFrame]:
    """The frames of a trace, read lazily (the header is checked first)."""
    with TraceReader(path) as reader:
        yield from reader


def read_trace(path: str | os.PathLike[str], *, recover: bool = False) -> Trace:
    """The whole trace. With ``recover``, a truncated file gives the frames read before the cut."""
    with TraceReader(path, recover=recover) as reader:
        frames = tuple(reader)
        return Trace(reader.path, reader.header, frames, reader.partial, reader.truncated)


class TraceWriter:
    """Writes a trace incrementally: ``write_frame(dir, data, t)`` per frame, then ``close()``.

    Writes ``<path>.part`` and flushes the gzip stream after every frame (``flush_every=1``), so a
    crashed run loses at most the frames since the last flush; `close` finishes the gzip stream, syncs
    and renames the file to ``path`` (atomic). Time stamps are passed in: the writer has no clock.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        map: str,  # noqa: A002 - the header's field name
        client: str,
        kernel: str,
        recorded: str,
        framing: str = DEFAULT_FRAMING,
        flush_every: int = 1,
    ) -> None:
        self.path = Path(path)
        self.part_path = self.path.with_name(self.path.name + ".part")
        self.header = TraceHeader(map=map, client=client, kernel=kernel, recorded=recorded, framing=framing)
        self.flush_every = max(1, flush_every)
        self._seq = 0
        self._since_flush = 0
        self._closed = False
        self._partial_written = False
        try:
            self._raw = open(self.part_path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise TraceError(f"{self.part_path}: cannot create trace file: {exc.strerror or exc}") from None
        self._gz = gzip.GzipFile(filename="", mode="wb", fileobj=self._raw, mtime=0)
        self._write_line(self.header.to_json())
        self._flush()

    @property
    def frames_written(self) -> int:
        return self._seq

    def _write_line(self, obj: dict[str, Any]) -> None:
        try:
            self._gz.write(json.dumps(obj).encode("utf-8") + b"\n")
        except OSError as exc:
            raise TraceError(f"{self.part_path}: write failed: {exc.strerror or exc}") from None

    def _flush(self) -> None:
        try:
            self._gz.flush()  # Z_SYNC_FLUSH: everything so far is decompressible
            self._raw.flush()
        except OSError as exc:
            raise TraceError(f"{self.part_path}: write failed: {exc.strerror or exc}") from None

    def _check_open(self, direction: str) -> None:
        if self._closed:
            raise TraceError(f"{self.path}: trace writer already closed")
        if self._partial_written:
            raise TraceError(f"{self.path}: nothing may follow the partial line")
        if direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {DIRECTIONS}, got {direction!r}")

    def write_frame(self, direction: str, data: bytes, t: float) -> int:
        """Append one complete frame (length prefix included); returns its seq."""
        self._check_open(direction)
        data = bytes(data)
        _check_frame_bytes(data, f"{self.path}: frame seq {self._seq}")
        seq = self._seq
        self._write_line({"seq": seq, "t": round(float(t), 6), "dir": direction,
                          "data": base64.b64encode(data).decode("ascii")})
        self._seq += 1
        self._since_flush += 1
        if self._since_flush >= self.flush_every:
            self._flush()
            self._since_flush = 0
        return seq

    def write_partial(self, direction: str, data: bytes) -> None:
        """Record the bytes of a frame the stream ended inside; must be the last line."""
        self._check_open(direction)
        self._write_line({"seq": self._seq, "dir": direction, "partial": True,
                          "data": base64.b64encode(bytes(data)).decode("ascii")})
        self._seq += 1
        self._partial_written = True
        self._flush()

    def close(self) -> Path:
        """Finish the file and move it into place; returns the final path."""
        if self._closed:
            return self.path
        self._closed = True
        try:
            self._gz.close()
            self._raw.flush()
            os.fsync(self._raw.fileno())
            self._raw.close()
            os.replace(self.part_path, self.path)
        except OSError as exc:
            raise TraceError(f"{self.part_path}: could not finish the trace: {exc.strerror or exc}") from None
        return self.path

    def __enter__(self) -> TraceWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        # Even on an exception what was recorded is a valid trace: finish it rather than lose it.
        self.close()


__all__ = [
    "DIRECTIONS", "FORMAT", "PartialFrame", "TO_AGENT", "TO_KERNEL", "Trace", "TraceFrame", "TraceHeader",
    "TraceReader", "TraceWriter", "iter_trace", "read_trace",
]
