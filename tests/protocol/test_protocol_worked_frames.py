"""The worked frames of PROTOCOL.md §2.8 (their map order differs from the Java one, which is legal)."""

from __future__ import annotations

import pytest

from protocol import (
    AKAcknowledge,
    AKExtinguish,
    AKRest,
    Shutdown,
    decode_message,
    encode_message,
    split_frame,
)

REST = "00 00 00 15 | 08 81 26 | 12 07 08 8e 04 12 02 48 05 | 12 07 08 82 04 12 02 28 7b"
EXTINGUISH = (
    "00 00 00 29 08 87 26 12 08 08 84 28 12 03 48 e8 07 12 08 08 81 28 12 03 28 c8 03 12 07 08 8e 04 12 02 "
    "48 05 12 07 08 82 04 12 02 28 7b"
)
ACKNOWLEDGE = "00 00 00 15 08 93 02 12 07 08 82 04 12 02 28 7b 12 07 08 81 04 12 02 48 01"
SHUTDOWN = "00 00 00 03 08 97 02"


def _bytes(spec: str) -> bytes:
    return bytes.fromhex(spec.replace("|", " "))


@pytest.mark.parametrize(
    ("hex_frame", "expected", "size"),
    [
        (REST, AKRest(agent_id=123, time=5), 25),
        (EXTINGUISH, AKExtinguish(agent_id=123, time=5, target=456, water=1000), 45),
        (ACKNOWLEDGE, AKAcknowledge(request_id=1, agent_id=123), 25),
        (SHUTDOWN, Shutdown(), 7),
    ],
)
def test_worked_frame(hex_frame: str, expected, size: int) -> None:  # noqa: ANN001
    frame = _bytes(hex_frame)
    assert len(frame) == size
    msg = decode_message(split_frame(frame))
    assert msg == expected
    # Kept order: the very same bytes; canonical (Java) order: the same bytes as a fresh message.
    assert encode_message(msg) == frame[4:]
    assert encode_message(msg, keep_order=False) == expected.encode()
    assert len(expected.frame()) == size


def test_negative_int_takes_ten_bytes() -> None:
    body = AKRest(agent_id=1, time=-1).encode()
    assert bytes.fromhex("48 ff ff ff ff ff ff ff ff ff 01") in body
    assert decode_message(body).time == -1
