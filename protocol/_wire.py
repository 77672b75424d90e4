"""Protobuf wire-format primitives: varints, tags, length-delimited fields.

The decoder reads the *maps* of the schema (MessageProto.components, ConfigProto.data) at this level
because the protobuf runtime forgets the order map entries arrived in, and the kernel's frames only
re-encode byte-identically when that order is kept. Everything else is parsed by the protobuf runtime.
Every read is bounds-checked and raises `DecodeError`.
"""

from __future__ import annotations

from .errors import DecodeError, EncodeError

WT_VARINT, WT_I64, WT_LEN, WT_I32 = 0, 1, 2, 5
_U64 = 1 << 64
_INT32_MIN, _INT32_MAX = -(1 << 31), (1 << 31) - 1


def read_varint(buf: bytes, pos: int, end: int) -> tuple[int, int]:
    """(value as unsigned 64-bit, position after it)."""
    if pos >= end:
        raise DecodeError("truncated varint")
    b = buf[pos]
    if b < 0x80:
        return b, pos + 1
    result = b & 0x7F
    shift = 7
    pos += 1
    while True:
        if pos >= end:
            raise DecodeError("truncated varint")
        b = buf[pos]
        pos += 1
        result |= (b & 0x7F) << shift
        if b < 0x80:
            if shift >= 63 and result >= _U64:
                raise DecodeError("varint longer than 64 bits")
            return result, pos
        shift += 7
        if shift > 63:
            raise DecodeError("varint longer than 10 bytes")


def as_int32(v: int) -> int:
    """A varint read as protobuf int32 (the low 32 bits, two's complement)."""
    v &= 0xFFFFFFFF
    return v - 0x100000000 if v & 0x80000000 else v


def skip_field(buf: bytes, pos: int, end: int, wire_type: int) -> int:
    """Position after the value of a field of `wire_type` starting at `pos`."""
    if wire_type == WT_VARINT:
        return read_varint(buf, pos, end)[1]
    if wire_type == WT_LEN:
        n, pos = read_varint(buf, pos, end)
        pos += n
    elif wire_type == WT_I64:
        pos += 8
    elif wire_type == WT_I32:
        pos += 4
    else:
        raise DecodeError(f"unsupported wire type {wire_type}")
    if pos > end:
        raise DecodeError("field runs past the end of its message")
    return pos


def iter_fields(buf: bytes, pos: int, end: int):
    """Yield (field number, wire type, value start, value end) for every field in buf[pos:end].

    For a varint field the value span covers the varint bytes; for a length-delimited field it covers
    the payload without its length.
    """
    while pos < end:
        tag, pos = read_varint(buf, pos, end)
        number, wire_type = tag >> 3, tag & 7
        if number == 0:
            raise DecodeError("field number 0")
        if wire_type == WT_LEN:
            n, pos = read_varint(buf, pos, end)
            start, pos = pos, pos + n
            if pos > end:
                raise DecodeError(f"field {number}: length {n} runs past the end of its message")
            yield number, wire_type, start, pos
        else:
            start = pos
            pos = skip_field(buf, pos, end, wire_type)
            yield number, wire_type, start, pos


# ---- encoding -----------------------------------------------------------------------------------


def _varint(v: int) -> bytes:
    if v < 0:
        v += _U64
    out = bytearray()
    while v >= 0x80:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    out.append(v)
    return bytes(out)


#: Every varint below 2**14 (lengths, keys, codes, small values): the encoder's most frequent call is a lookup.
_SMALL_VARINTS = tuple(_varint(v) for v in range(1 << 14))
_MINUS_ONE = _varint(-1)  # "no destination" and other absent coordinates


def varint(v: int) -> bytes:
    """Unsigned varint; a negative int32 is written as its 64-bit two's complement (10 bytes)."""
    if 0 <= v < 16384:
        return _SMALL_VARINTS[v]
    if v == -1:
        return _MINUS_ONE
    return _varint(v)


def check_int32(v: int, what: str) -> int:
    if not isinstance(v, int):
        raise EncodeError(f"{what}: expected an int, got {type(v).__name__}")
    if not _INT32_MIN <= v <= _INT32_MAX:
        raise EncodeError(f"{what}: {v} is outside int32")
    return v


def length_delimited(tag: bytes, payload: bytes) -> bytes:
    return tag + varint(len(payload)) + payload


def packed_int32(values) -> bytes:  # noqa: ANN001 - any iterable of ints
    return b"".join([varint(v) for v in values])
