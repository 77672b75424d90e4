"""`Connection`: the sans-IO agent side of one kernel connection, h11-style.

Feed it the bytes the socket gave you, pull typed messages out; give it a message and get the bytes to
write. It owns no socket, no clock and no thread: the caller (agent/client) does the I/O::

    conn.receive_data(chunk)                      # b"" = the peer closed the stream
    while (msg := conn.next_message()) is not None:
        handle(msg)
    sock.sendall(conn.send(AKRest(agent_id, t)))
"""

from __future__ import annotations

from collections import deque

from .errors import DecodeError, FrameError
from .framing import DEFAULT_MAX_FRAME_SIZE, FrameDecoder, encode_frame
from .messages import Message, decode_message, encode_message


class Connection:
    """Bytes in → messages out; messages in → bytes out, for one TCP stream."""

    def __init__(self, max_frame_size: int = DEFAULT_MAX_FRAME_SIZE) -> None:
        self._frames = FrameDecoder(max_frame_size=max_frame_size)
        self._payloads: deque[bytes] = deque()
        self._next_index = 0  # stream index of the next frame next_message() decodes
        self.closed = False  # the peer closed the stream (receive_data(b"") or receive_eof())

    @property
    def buffered(self) -> int:
        """Bytes of an incomplete frame waiting for more data."""
        return self._frames.buffered

    def receive_data(self, data: bytes | bytearray | memoryview) -> None:
        """Add received bytes; ``b""`` means end of stream (see `receive_eof`).

        Raises `FrameError` for a length prefix above ``max_frame_size`` (the stream is lost for good).
        """
        if not data:
            self.receive_eof()
            return
        self._payloads.extend(self._frames.feed(data))

    def receive_eof(self) -> None:
        """The peer closed the stream; raises `FrameError` if it closed inside a frame."""
        self.closed = True
        self._frames.eof()

    def next_message(self) -> Message | None:
        """The next complete message, or None until more data arrives.

        A malformed frame raises `DecodeError` naming its index on this stream; it is dropped, and the
        next call continues with the frame after it (framing is still in sync).
        """
        if not self._payloads:
            return None
        payload = self._payloads.popleft()
        index = self._next_index
        self._next_index += 1
        try:
            return decode_message(payload)
        except DecodeError as exc:
            raise DecodeError(f"frame #{index} ({len(payload)} bytes): {exc}") from None

    def send(self, message: Message) -> bytes:
        """The framed bytes of `message`, to write in one go (PROTOCOL.md §1: never in pieces)."""
        return encode_frame(encode_message(message))


__all__ = ["Connection", "FrameError"]
