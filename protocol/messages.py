"""Typed, immutable messages of the agent protocol and their codec (PROTOCOL.md §2.3–2.4).

``decode_message(payload) -> Message`` and ``encode_message(msg) -> bytes`` work on one frame's payload
(no length prefix; see `framing`). A message URN without a class here decodes to `RawMessage`, never an
error. Every component a message type declares is mandatory on the wire (§2.2), so a missing or
wrongly-typed component is a `DecodeError` naming the message and the component.

Byte-identical re-encoding: a decoded message remembers the order its components arrived in
(``order``; not part of equality), the heard messages and the config keep theirs too, so
``encode_message(decode_message(b)) == b`` for every frame the kernel and the Java agents write.
A freshly built message uses the order the Java code writes (``COMPONENTS``), so our AKConnect,
AKAcknowledge, AKMove, AKExtinguish… are byte-equal to theirs.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, ClassVar, NamedTuple

from google.protobuf.message import DecodeError as _PbDecodeError

from . import schema
from ._values import (
    changeset_body,
    decode_changeset_at,
    decode_entities,
    entity_bytes,
    entity_list_body,
    int_list_body,
)
from ._wire import WT_LEN, WT_VARINT, as_int32, check_int32, length_delimited, read_varint, skip_field, varint
from .entities import ChangeSet, Config, Entity
from .errors import DecodeError, EncodeError
from .urn import COMPONENT_BY_CODE, MESSAGE_BY_CODE, ComponentURN, MessageURN, name_of

#: Messages nest (a KASense holds heard commands); deeper than this is hostile input.
MAX_NESTING = 8


class Kind(Enum):
    """A component's value kind = the MessageComponentProto oneof member it travels in (§2.2)."""

    CHANGE_SET = 1
    COMMAND_LIST = 2
    CONFIG = 3
    ENTITY = 4
    ENTITY_ID = 5
    ENTITY_ID_LIST = 6
    ENTITY_LIST = 7
    FLOAT_LIST = 8
    INT = 9
    INT_LIST = 10
    RAW = 11
    STRING = 12
    STRING_LIST = 13

    @property
    def field_name(self) -> str:
        return _FIELD_NAMES[self.value]


_FIELD_NAMES = {
    1: "changeSet", 2: "commandList", 3: "config", 4: "entity", 5: "entityID", 6: "entityIDList",
    7: "entityList", 8: "floatList", 9: "intValue", 10: "intList", 11: "rawData", 12: "stringValue",
    13: "stringList",
}


class Component(NamedTuple):
    key: ComponentURN
    attr: str
    kind: Kind


C = ComponentURN


# ---- message classes ----------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Message:
    """Base of every message. ``order``: component keys in wire order if decoded (None = canonical)."""

    URN: ClassVar[int]
    COMPONENTS: ClassVar[tuple[Component, ...]] = ()

    order: tuple[int, ...] | None = field(default=None, compare=False, repr=False, kw_only=True)
    #: Components the message type does not declare, kept raw (key, MessageComponentProto bytes).
    extra: tuple[tuple[int, bytes], ...] = field(default=(), repr=False, kw_only=True)

    @property
    def urn(self) -> int:
        return self.URN

    def encode(self) -> bytes:
        """The payload (MessageProto bytes, no length prefix)."""
        return encode_message(self)

    def frame(self) -> bytes:
        """The payload with its 4-byte length prefix, ready to write to the socket."""
        payload = encode_message(self)
        return len(payload).to_bytes(4, "big") + payload


@dataclass(frozen=True, slots=True)
class AKConnect(Message):
    """A→K: ask for an entity of one of `requested_entity_types` (in priority order)."""

    URN = MessageURN.AK_CONNECT
    COMPONENTS = (
        Component(C.REQUEST_ID, "request_id", Kind.INT),
        Component(C.VERSION, "version", Kind.INT),
        Component(C.NAME, "name", Kind.STRING),
        Component(C.REQUESTED_ENTITY_TYPES, "requested_entity_types", Kind.INT_LIST),
    )
    request_id: int
    name: str
    requested_entity_types: tuple[int, ...]
    version: int = 2


@dataclass(frozen=True, slots=True)
class KAConnectOK(Message):
    """K→A: the agent now controls `agent_id`; the initial world and the agent config."""

    URN = MessageURN.KA_CONNECT_OK
    COMPONENTS = (
        Component(C.REQUEST_ID, "request_id", Kind.INT),
        Component(C.AGENT_ID, "agent_id", Kind.ENTITY_ID),
        Component(C.ENTITIES, "entities", Kind.ENTITY_LIST),
        Component(C.AGENT_CONFIG, "config", Kind.CONFIG),
    )
    request_id: int
    agent_id: int
    entities: tuple[Entity, ...]
    config: Config


@dataclass(frozen=True, slots=True)
class KAConnectError(Message):
    """K→A: refused (e.g. "No more agents"); the connection stays open."""

    URN = MessageURN.KA_CONNECT_ERROR
    COMPONENTS = (
        Component(C.REQUEST_ID, "request_id", Kind.INT),
        Component(C.REASON, "reason", Kind.STRING),
    )
    request_id: int
    reason: str


@dataclass(frozen=True, slots=True)
class AKAcknowledge(Message):
    """A→K: confirms KAConnectOK; until it arrives the kernel does not add the agent."""

    URN = MessageURN.AK_ACKNOWLEDGE
    COMPONENTS = (
        Component(C.REQUEST_ID, "request_id", Kind.INT),
        Component(C.AGENT_ID, "agent_id", Kind.ENTITY_ID),
    )
    request_id: int
    agent_id: int


@dataclass(frozen=True, slots=True)
class KASense(Message):
    """K→A, every step: what the agent perceives (`updates`) and the messages it hears."""

    URN = MessageURN.KA_SENSE
    COMPONENTS = (
        Component(C.AGENT_ID, "agent_id", Kind.ENTITY_ID),
        Component(C.TIME, "time", Kind.INT),
        Component(C.UPDATES, "updates", Kind.CHANGE_SET),
        Component(C.HEARING, "hearing", Kind.COMMAND_LIST),
    )
    agent_id: int
    time: int
    updates: ChangeSet = ChangeSet()
    hearing: tuple[Message, ...] = ()


@dataclass(frozen=True, slots=True)
class Shutdown(Message):
    """K→A: the simulation is over; the kernel closes the socket next."""

    URN = MessageURN.SHUTDOWN


@dataclass(frozen=True, slots=True)
class Command(Message):
    """Base of agent commands: every command carries the sender and the timestep it answers."""

    agent_id: int
    time: int


_CMD = (Component(C.AGENT_ID, "agent_id", Kind.ENTITY_ID), Component(C.TIME, "time", Kind.INT))


@dataclass(frozen=True, slots=True)
class AKRest(Command):
    URN = MessageURN.AK_REST
    COMPONENTS = _CMD


@dataclass(frozen=True, slots=True)
class AKMove(Command):
    """Walk along `path` (area ids); destination −1/−1 means the last area's centre."""

    URN = MessageURN.AK_MOVE
    COMPONENTS = _CMD + (
        Component(C.PATH, "path", Kind.ENTITY_ID_LIST),
        Component(C.DESTINATION_X, "destination_x", Kind.INT),
        Component(C.DESTINATION_Y, "destination_y", Kind.INT),
    )
    path: tuple[int, ...]
    destination_x: int = -1
    destination_y: int = -1


@dataclass(frozen=True, slots=True)
class AKLoad(Command):
    URN = MessageURN.AK_LOAD
    COMPONENTS = _CMD + (Component(C.TARGET, "target", Kind.ENTITY_ID),)
    target: int


@dataclass(frozen=True, slots=True)
class AKUnload(Command):
    URN = MessageURN.AK_UNLOAD
    COMPONENTS = _CMD


@dataclass(frozen=True, slots=True)
class AKSay(Command):
    URN = MessageURN.AK_SAY
    COMPONENTS = _CMD + (Component(C.MESSAGE, "message", Kind.RAW),)
    message: bytes


@dataclass(frozen=True, slots=True)
class AKTell(Command):
    URN = MessageURN.AK_TELL
    COMPONENTS = _CMD + (
        Component(C.CHANNEL, "channel", Kind.INT),
        Component(C.MESSAGE, "message", Kind.RAW),
    )
    channel: int
    message: bytes


@dataclass(frozen=True, slots=True)
class AKExtinguish(Command):
    """Pour `water` units on building `target` (§5.1)."""

    URN = MessageURN.AK_EXTINGUISH
    COMPONENTS = _CMD + (
        Component(C.TARGET, "target", Kind.ENTITY_ID),
        Component(C.WATER, "water", Kind.INT),
    )
    target: int
    water: int


@dataclass(frozen=True, slots=True)
class AKRescue(Command):
    URN = MessageURN.AK_RESCUE
    COMPONENTS = _CMD + (Component(C.TARGET, "target", Kind.ENTITY_ID),)
    target: int


@dataclass(frozen=True, slots=True)
class AKClear(Command):
    URN = MessageURN.AK_CLEAR
    COMPONENTS = _CMD + (Component(C.TARGET, "target", Kind.ENTITY_ID),)
    target: int


@dataclass(frozen=True, slots=True)
class AKClearArea(Command):
    URN = MessageURN.AK_CLEAR_AREA
    COMPONENTS = _CMD + (
        Component(C.DESTINATION_X, "destination_x", Kind.INT),
        Component(C.DESTINATION_Y, "destination_y", Kind.INT),
    )
    destination_x: int
    destination_y: int


@dataclass(frozen=True, slots=True)
class AKSubscribe(Command):
    """Replace all radio subscriptions by `channels`."""

    URN = MessageURN.AK_SUBSCRIBE
    COMPONENTS = _CMD + (Component(C.CHANNELS, "channels", Kind.INT_LIST),)
    channels: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class AKSpeak(Command):
    """Say `message` on `channel`; heard one step later (also inside KASense.hearing)."""

    URN = MessageURN.AK_SPEAK
    COMPONENTS = _CMD + (
        Component(C.CHANNEL, "channel", Kind.INT),
        Component(C.MESSAGE, "message", Kind.RAW),
    )
    channel: int
    message: bytes


@dataclass(frozen=True, slots=True)
class RawMessage(Message):
    """A message whose URN has no class here: its URN and its components as raw bytes, in wire order."""

    URN = 0
    message_urn: int = 0
    components: tuple[tuple[int, bytes], ...] = ()

    @property
    def urn(self) -> int:
        return self.message_urn


MESSAGE_CLASSES: dict[int, type[Message]] = {
    cls.URN: cls
    for cls in (
        AKConnect, KAConnectOK, KAConnectError, AKAcknowledge, KASense, Shutdown, AKRest, AKMove, AKLoad,
        AKUnload, AKSay, AKTell, AKExtinguish, AKRescue, AKClear, AKClearArea, AKSubscribe, AKSpeak,
    )
}

#: Action commands: at most one per agent per step survives the kernel's filter (§4.4).
ACTION_COMMANDS = (AKRest, AKMove, AKLoad, AKUnload, AKRescue, AKClear, AKClearArea, AKExtinguish)


class _Spec(NamedTuple):
    cls: type[Message]
    by_key: dict[int, Component]
    canonical: tuple[int, ...]
    label: str
    what: dict[int, str]  # component key -> how an error names it (built once: encoding is per step)


def _spec(urn: int, cls: type[Message]) -> _Spec:
    label = name_of(urn, MESSAGE_BY_CODE)
    keys = tuple(c.key.value for c in cls.COMPONENTS)
    return _Spec(cls, {c.key.value: c for c in cls.COMPONENTS}, keys, label,
                 {k: f"{label} component {name_of(k, COMPONENT_BY_CODE)}" for k in keys})


_SPECS: dict[int, _Spec] = {urn: _spec(urn, cls) for urn, cls in MESSAGE_CLASSES.items()}


# ---- decoding -----------------------------------------------------------------------------------

def _component_value(buf: bytes, s: int, e: int) -> tuple[int, int, int, int]:
    """(oneof field number, wire type, value start, value end) of a MessageComponentProto in buf[s:e].

    Like protobuf: the last oneof member present wins; unknown fields are skipped. One-byte tags and lengths
    (nearly all of them) are read in place; `read_varint` reads, and names the faults of, everything else.
    """
    found = None
    pos = s
    while pos < e:
        tag = buf[pos]
        if tag < 0x80:
            pos += 1
        else:
            tag, pos = read_varint(buf, pos, e)
        number, wt = tag >> 3, tag & 7
        if wt == WT_VARINT:
            start = pos
            pos = read_varint(buf, pos, e)[1]
        elif wt == WT_LEN:
            if pos < e and buf[pos] < 0x80:
                n, start = buf[pos], pos + 1
            else:
                n, start = read_varint(buf, pos, e)
            pos = start + n
            if pos > e:
                raise DecodeError(f"field {number} of length {n} runs past the end of the component")
        elif wt == 1:
            start, pos = pos, pos + 8
        elif wt == 5:
            start, pos = pos, pos + 4
        else:
            raise DecodeError(f"unsupported wire type {wt} in field {number}")
        if pos > e:
            raise DecodeError("component truncated")
        if 1 <= number <= 13:
            found = (number, wt, start, pos)
        elif number == 0:
            raise DecodeError("field number 0")
    if found is None:
        raise DecodeError("component holds no value")
    return found


def _parse(cls, data: bytes):  # noqa: ANN001, ANN202 - protobuf class and instance
    try:
        return cls.FromString(data)
    except (_PbDecodeError, RuntimeError, ValueError) as exc:
        raise DecodeError(f"malformed {cls.DESCRIPTOR.name}: {exc}") from None


def _parse_changeset(data: bytes):  # noqa: ANN202 - ChangeSetProto
    return _parse(schema.ChangeSetProto, data)


def _decode_config(buf: bytes, s: int, e: int) -> Config:
    data: dict[str, str] = {}
    pos = s
    while pos < e:
        tag, pos = read_varint(buf, pos, e)
        if tag & 7 != WT_LEN:
            if tag >> 3 == 0:
                raise DecodeError("field number 0 in config")
            pos = skip_field(buf, pos, e, tag & 7)
            continue
        n, pos = read_varint(buf, pos, e)
        end = pos + n
        if end > e:
            raise DecodeError("config entry runs past the end of the config")
        if tag >> 3 != 1:
            pos = end
            continue
        key = value = ""
        q = pos
        while q < end:
            t, q = read_varint(buf, q, end)
            if t & 7 != WT_LEN:
                q = skip_field(buf, q, end, t & 7)
                continue
            m, q = read_varint(buf, q, end)
            if q + m > end:
                raise DecodeError("config entry field runs past the end of the entry")
            try:
                text = buf[q : q + m].decode("utf-8")
            except UnicodeDecodeError:
                raise DecodeError(f"config entry is not valid UTF-8 (after key {key!r})") from None
            if t >> 3 == 1:
                key = text
            elif t >> 3 == 2:
                value = text
            q += m
        data[key] = value
        pos = end
    return Config(data)


def _decode_commands(buf: bytes, s: int, e: int, depth: int) -> tuple[Message, ...]:
    out = []
    pos = s
    while pos < e:
        tag, pos = read_varint(buf, pos, e)
        if tag != 0x0A:  # MessageListProto.commands = 1, length-delimited
            if tag >> 3 == 0:
                raise DecodeError("field number 0 in command list")
            pos = skip_field(buf, pos, e, tag & 7)
            continue
        n, pos = read_varint(buf, pos, e)
        if pos + n > e:
            raise DecodeError("command runs past the end of the command list")
        try:
            out.append(_decode(buf, pos, pos + n, depth + 1))
        except DecodeError as exc:
            raise DecodeError(f"command #{len(out)}: {exc}") from None
        pos += n
    return tuple(out)


_KIND_NUMBER = {k: k.value for k in Kind}  # a dict lookup, not the enum's property, on every component


def _decode_component(kind: Kind, buf: bytes, s: int, e: int, depth: int) -> Any:
    number, wt, vs, ve = _component_value(buf, s, e)
    if number != _KIND_NUMBER[kind]:
        raise DecodeError(f"value in {_FIELD_NAMES[number]}, expected {kind.field_name}")
    if number in (5, 9):  # entityID, intValue
        if wt != WT_VARINT:
            raise DecodeError(f"{kind.field_name} has wire type {wt}")
        return as_int32(read_varint(buf, vs, ve)[0])
    if wt != WT_LEN:
        raise DecodeError(f"{kind.field_name} has wire type {wt}")
    if kind is Kind.CHANGE_SET:
        return decode_changeset_at(buf, vs, ve, _parse_changeset)
    if kind is Kind.INT_LIST or kind is Kind.ENTITY_ID_LIST:
        return tuple(_parse(schema.IntListProto, buf[vs:ve]).values)
    if kind is Kind.RAW:
        return buf[vs:ve]
    if kind is Kind.STRING:
        try:
            return buf[vs:ve].decode("utf-8")
        except UnicodeDecodeError:
            raise DecodeError("stringValue is not valid UTF-8") from None
    if kind is Kind.COMMAND_LIST:
        if depth >= MAX_NESTING:
            raise DecodeError(f"messages nested deeper than {MAX_NESTING}")
        return _decode_commands(buf, vs, ve, depth)
    if kind is Kind.ENTITY_LIST:
        return decode_entities(_parse(schema.EntityListProto, buf[vs:ve]).entities)
    if kind is Kind.CONFIG:
        return _decode_config(buf, vs, ve)
    if kind is Kind.ENTITY:
        return decode_entities((_parse(schema.EntityProto, buf[vs:ve]),))[0]
    if kind is Kind.STRING_LIST:
        return tuple(_parse(schema.StrListProto, buf[vs:ve]).values)
    # FLOAT_LIST
    return tuple(_parse(schema.FloatListProto, buf[vs:ve]).values)


def _entries(buf: bytes, s: int, e: int) -> tuple[int, list[tuple[int, int, int]]]:
    """(message urn, [(component key, value start, value end), ...] in wire order) of a MessageProto.

    One-byte tags and lengths are read in place (as in `_component_value`), everything else by `read_varint`.
    """
    urn = 0
    entries = []
    pos = s
    while pos < e:
        tag = buf[pos]
        if tag < 0x80:
            pos += 1
        else:
            tag, pos = read_varint(buf, pos, e)
        if tag == 0x12:  # components = 2: one map entry
            if pos < e and buf[pos] < 0x80:
                n = buf[pos]
                pos += 1
            else:
                n, pos = read_varint(buf, pos, e)
            end = pos + n
            if end > e:
                raise DecodeError(f"component entry #{len(entries)} runs past the end of the message")
            key = 0
            vs = ve = -1
            q = pos
            while q < end:
                t = buf[q]
                if t < 0x80:
                    q += 1
                else:
                    t, q = read_varint(buf, q, end)
                if t == 0x08:
                    k, q = read_varint(buf, q, end)
                    key = as_int32(k)
                elif t == 0x12:
                    if q < end and buf[q] < 0x80:
                        m = buf[q]
                        q += 1
                    else:
                        m, q = read_varint(buf, q, end)
                    vs, ve = q, q + m
                    q = ve
                    if q > end:
                        raise DecodeError(f"component entry #{len(entries)}: value runs past the entry")
                else:
                    if t >> 3 == 0:
                        raise DecodeError(f"component entry #{len(entries)}: field number 0")
                    q = skip_field(buf, q, end, t & 7)
            if vs < 0:  # an entry without value holds an empty MessageComponentProto
                vs = ve = end
            entries.append((key, vs, ve))
            pos = end
        elif tag == 0x08:  # urn = 1
            v, pos = read_varint(buf, pos, e)
            urn = as_int32(v)
        else:
            if tag >> 3 == 0:
                raise DecodeError("field number 0 in message")
            pos = skip_field(buf, pos, e, tag & 7)
    return urn, entries


def _decode(buf: bytes, s: int, e: int, depth: int) -> Message:
    urn, entries = _entries(buf, s, e)
    spec = _SPECS.get(urn)
    if spec is None:
        return RawMessage(message_urn=urn, components=tuple((k, buf[vs:ve]) for k, vs, ve in entries))
    values: dict[str, Any] = {}
    extra = []
    by_key = spec.by_key
    for key, vs, ve in entries:
        comp = by_key.get(key)
        if comp is None:
            extra.append((key, buf[vs:ve]))
            continue
        try:
            values[comp.attr] = _decode_component(comp.kind, buf, vs, ve, depth)
        except DecodeError as exc:
            raise DecodeError(f"{spec.label} component {name_of(key, COMPONENT_BY_CODE)}: {exc}") from None
    if len(values) != len(by_key):
        missing = [name_of(c.key, COMPONENT_BY_CODE) for c in spec.cls.COMPONENTS if c.attr not in values]
        raise DecodeError(f"{spec.label}: missing component(s) {', '.join(missing)}")
    keys = tuple(k for k, _, _ in entries)
    order = None if keys == spec.canonical else keys
    return spec.cls(**values, order=order, extra=tuple(extra))


def decode_message(payload: bytes | bytearray | memoryview) -> Message:
    """Decode one frame's payload. Raises `DecodeError` (a `ProtocolError`) for anything malformed."""
    buf = bytes(payload)
    try:
        return _decode(buf, 0, len(buf), 0)
    except DecodeError:
        raise
    except (IndexError, ValueError, OverflowError, TypeError, RecursionError, _PbDecodeError) as exc:
        raise DecodeError(f"malformed message: {exc}") from None


# ---- encoding -----------------------------------------------------------------------------------


def _float_list_body(values: tuple[float, ...]) -> bytes:
    if not values:
        return b""
    try:
        return length_delimited(b"\x0a", struct.pack(f"<{len(values)}f", *values))
    except (struct.error, OverflowError) as exc:
        raise EncodeError(f"float list: {exc}") from None


def _str_bytes(s: str, what: str) -> bytes:
    if not isinstance(s, str):
        raise EncodeError(f"{what}: expected str, got {type(s).__name__}")
    return s.encode("utf-8")


def _config_body(config: Config) -> bytes:
    # Map entries as the kernel writes them: key (1) and value (2) always present, in the mapping's order.
    return b"".join([
        length_delimited(b"\x0a", length_delimited(b"\x0a", _str_bytes(k, "config key"))
                         + length_delimited(b"\x12", _str_bytes(v, f"config value of {k!r}")))
        for k, v in config.items()
    ])


def _component_bytes(kind: Kind, value: Any, what: str, keep_order: bool) -> bytes:
    """MessageComponentProto bytes holding `value` in the oneof member of `kind`."""
    if kind is Kind.INT:
        return b"\x48" + varint(check_int32(value, what))
    if kind is Kind.ENTITY_ID:
        return b"\x28" + varint(check_int32(value, what))
    if kind is Kind.ENTITY_ID_LIST:
        return length_delimited(b"\x32", int_list_body(value, what))
    if kind is Kind.INT_LIST:
        return length_delimited(b"\x52", int_list_body(value, what))
    if kind is Kind.STRING:
        return length_delimited(b"\x62", _str_bytes(value, what))
    if kind is Kind.RAW:
        if not isinstance(value, bytes | bytearray | memoryview):
            raise EncodeError(f"{what}: expected bytes, got {type(value).__name__}")
        return length_delimited(b"\x5a", bytes(value))
    if kind is Kind.CHANGE_SET:
        return length_delimited(b"\x0a", changeset_body(value))
    if kind is Kind.COMMAND_LIST:
        body = b"".join([length_delimited(b"\x0a", _encode(m, keep_order)) for m in value])
        return length_delimited(b"\x12", body)
    if kind is Kind.ENTITY_LIST:
        return length_delimited(b"\x3a", entity_list_body(value))
    if kind is Kind.CONFIG:
        return length_delimited(b"\x1a", _config_body(value))
    if kind is Kind.ENTITY:
        return length_delimited(b"\x22", entity_bytes(value))
    if kind is Kind.STRING_LIST:
        return length_delimited(b"\x6a", b"".join([length_delimited(b"\x0a", _str_bytes(s, what)) for s in value]))
    return length_delimited(b"\x42", _float_list_body(value))


def _entry(key: int, component: bytes) -> bytes:
    return length_delimited(b"\x12", b"\x08" + varint(key) + length_delimited(b"\x12", component))


def _encode(msg: Message, keep_order: bool) -> bytes:
    if isinstance(msg, RawMessage):
        head = b"\x08" + varint(check_int32(msg.message_urn, "message urn")) if msg.message_urn else b""
        return head + b"".join([_entry(check_int32(k, "component key"), bytes(v)) for k, v in msg.components])
    spec = _SPECS.get(msg.URN)
    if spec is None or not isinstance(msg, spec.cls):
        raise EncodeError(f"cannot encode {type(msg).__name__}: not a protocol message")
    by_key = spec.by_key
    extra = dict(msg.extra)
    keys = spec.canonical if msg.extra == () else spec.canonical + tuple(extra)
    if keep_order and msg.order is not None:
        wanted = set(keys)
        keys = tuple(k for k in dict.fromkeys(msg.order) if k in wanted) + tuple(
            k for k in keys if k not in msg.order
        )
    parts = [b"\x08" + varint(msg.URN)]
    for key in keys:
        comp = by_key.get(key)
        if comp is None:
            parts.append(_entry(key, bytes(extra[key])))
            continue
        what = spec.what[key]
        try:
            body = _component_bytes(comp.kind, getattr(msg, comp.attr), what, keep_order)
        except (TypeError, AttributeError, ValueError) as exc:
            raise EncodeError(f"{what}: {exc}") from None
        parts.append(_entry(key, body))
    return b"".join(parts)


def encode_message(msg: Message, *, keep_order: bool = True) -> bytes:
    """The MessageProto bytes of `msg` (no length prefix).

    With ``keep_order`` (default) a decoded message's components go out in the order they came in;
    otherwise, and for freshly built messages, in the order the Java kernel and agents write them.
    """
    return _encode(msg, keep_order)


__all__ = [
    "ACTION_COMMANDS", "AKAcknowledge", "AKClear", "AKClearArea", "AKConnect", "AKExtinguish", "AKLoad",
    "AKMove", "AKRescue", "AKRest", "AKSay", "AKSpeak", "AKSubscribe", "AKTell", "AKUnload", "Command",
    "Component", "KAConnectError", "KAConnectOK", "KASense", "Kind", "MESSAGE_CLASSES", "Message",
    "RawMessage", "Shutdown", "decode_message", "encode_message",
]
