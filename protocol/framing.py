"""Frames on the byte stream: a 4-byte big-endian length (payload only) + one serialized MessageProto.

`FrameDecoder` is fed arbitrary chunks and returns complete payloads; `encode_frame` is its inverse.
Sans-IO: no sockets, no clock. The length prefix is checked against `max_frame_size` as soon as its four
bytes are in, so a hostile prefix is refused before the decoder buffers or allocates anything for it.
"""

from __future__ import annotations

from .errors import FrameError

HEADER_SIZE = 4
#: Default ceiling on one payload. KAConnectOK of a big map is a few MB (PROTOCOL.md §1); 64 MiB leaves room.
DEFAULT_MAX_FRAME_SIZE = 64 * 1024 * 1024
#: The kernel reads the prefix as a signed 32-bit int, so nothing larger can ever be valid.
PROTOCOL_MAX_FRAME_SIZE = 2**31 - 1


def encode_frame(payload: bytes) -> bytes:
    """`payload` with its length prefix."""
    n = len(payload)
    if n > PROTOCOL_MAX_FRAME_SIZE:
        raise FrameError(f"payload of {n} bytes does not fit a frame (limit {PROTOCOL_MAX_FRAME_SIZE})")
    return n.to_bytes(4, "big") + payload


def split_frame(frame: bytes) -> bytes:
    """The payload of one complete frame (prefix included); raises `FrameError` if it is not exactly one."""
    if len(frame) < HEADER_SIZE:
        raise FrameError(f"frame of {len(frame)} bytes is shorter than its 4-byte length prefix")
    n = int.from_bytes(frame[:HEADER_SIZE], "big")
    if n != len(frame) - HEADER_SIZE:
        raise FrameError(f"length prefix says {n} bytes but the frame holds {len(frame) - HEADER_SIZE}")
    return bytes(frame[HEADER_SIZE:])


class FrameDecoder:
    """Incremental frame splitter: ``feed(chunk) -> [payload, ...]``, then ``eof()`` at end of stream.

    After a `FrameError` the stream is out of sync for good: every later call raises again.
    """

    def __init__(self, max_frame_size: int = DEFAULT_MAX_FRAME_SIZE) -> None:
        if not 0 <= max_frame_size <= PROTOCOL_MAX_FRAME_SIZE:
            raise ValueError(f"max_frame_size must be in 0..{PROTOCOL_MAX_FRAME_SIZE}, got {max_frame_size}")
        self.max_frame_size = max_frame_size
        self._buf = bytearray()
        self._need: int | None = None  # payload length of the frame in progress, once its header is in
        self._failed: FrameError | None = None
        self.frames_decoded = 0  # complete frames returned so far
        self.bytes_consumed = 0  # stream offset of the first buffered byte

    @property
    def buffered(self) -> int:
        """Bytes received but not yet returned as part of a frame (an unfinished frame's header included)."""
        return len(self._buf) + (HEADER_SIZE if self._need is not None else 0)

    def feed(self, data: bytes | bytearray | memoryview) -> list[bytes]:
        """Add `data` to the stream; return the payloads of every frame it completed, in order."""
        if self._failed is not None:
            raise FrameError(f"stream already failed: {self._failed}")
        buf = self._buf
        buf += data
        out: list[bytes] = []
        pos = 0
        end = len(buf)
        while True:
            need = self._need
            if need is None:
                if end - pos < HEADER_SIZE:
                    break
                need = int.from_bytes(buf[pos : pos + HEADER_SIZE], "big")
                if need > self.max_frame_size:
                    self._failed = FrameError(
                        f"frame #{self.frames_decoded} at stream offset {self.bytes_consumed + pos}: "
                        f"length prefix {need} exceeds the maximum frame size {self.max_frame_size}"
                    )
                    del buf[:]
                    raise self._failed
                pos += HEADER_SIZE
                self._need = need
            if end - pos < need:
                break
            out.append(bytes(buf[pos : pos + need]))
            pos += need
            self._need = None
            self.frames_decoded += 1
        if pos:
            del buf[:pos]
            self.bytes_consumed += pos
        return out

    @property
    def in_frame(self) -> bool:
        """True if some bytes of an unfinished frame are buffered (or its header has been read)."""
        return self._need is not None or bool(self._buf)

    def eof(self) -> None:
        """The stream ended: raise `FrameError` if it ended inside a frame."""
        if self._failed is not None:
            raise FrameError(f"stream already failed: {self._failed}")
        if self._need is not None:
            raise FrameError(
                f"stream ended inside frame #{self.frames_decoded}: {len(self._buf)} of {self._need} "
                "payload bytes received"
            )
        if self._buf:
            raise FrameError(
                f"stream ended inside the length prefix of frame #{self.frames_decoded} "
                f"({len(self._buf)} of 4 bytes)"
            )

    def pending(self) -> bytes:
        """The bytes of the unfinished frame (header included), e.g. for a trace's partial line."""
        head = self._need.to_bytes(4, "big") if self._need is not None else b""
        return head + bytes(self._buf)
