"""Entity / property / change-set codec between the protobuf runtime's objects and `entities` values.

Decoding walks the runtime's parsed objects (fast C parse, one Python pass building immutable values); a
KASense's change set goes through the change memo (`decode_changeset_at`: each distinct entity change is
decoded once, as the kernel re-sends the same ones every step); encoding writes the wire bytes directly, field by field in field-number order with proto3's rules
(implicit-presence scalars skipped at their default, oneof members always written, repeated ints
packed) — the same bytes the kernel's Java protobuf writes.
"""

from __future__ import annotations

import struct

from ._wire import check_int32, length_delimited, packed_int32, read_varint, varint
from .entities import ChangeSet, Edge, Entity, EntityChange, Point, Property
from .errors import DecodeError, EncodeError
from .urn import PROPERTY_BY_CODE, PROPERTY_TYPES, PropertyType, name_of

_tnew = tuple.__new__

# The PropertyProto oneof member each standard property type must use (§2.6).
_ONEOF_OF_TYPE = {
    PropertyType.INT: "intValue",
    PropertyType.ENTITY_REF: "intValue",
    PropertyType.BOOL: "boolValue",
    PropertyType.ENTITY_REF_LIST: "intList",
    PropertyType.INT_ARRAY: "intList",
    PropertyType.EDGE_LIST: "edgeList",
}
EXPECTED_ONEOF: dict[int, str] = {int(u): _ONEOF_OF_TYPE[t] for u, t in PROPERTY_TYPES.items()}


def _bad_property(owner: str, urn: int, kind: str | None) -> DecodeError:
    return DecodeError(
        f"{owner}, property {name_of(urn, PROPERTY_BY_CODE)}: value in {kind}, "
        f"expected {EXPECTED_ONEOF.get(urn)}"
    )


# Standard properties whose value is not an intValue: an intValue for one of them is malformed.
_NOT_INT = frozenset(u for u, kind in EXPECTED_ONEOF.items() if kind != "intValue")


def decode_properties(props, owner_kind: str, owner_id: int) -> tuple[Property, ...]:  # noqa: ANN001
    """Typed `Property` tuple from a repeated PropertyProto (the hot loop of every decode).

    A known property whose value sits in the wrong oneof member raises `DecodeError` naming the owner
    (``owner_kind`` + ``owner_id``, formatted only then) and the property.
    """
    out = []
    append = out.append
    not_int = _NOT_INT
    for p in props:
        kind = p.WhichOneof("value")
        urn = p.urn
        if kind == "intValue":
            if urn in not_int:
                raise _bad_property(f"{owner_kind} {owner_id}", urn, kind)
            append(_tnew(Property, (urn, p.defined, p.intValue)))
            continue
        if kind is None:
            append(_tnew(Property, (urn, p.defined, None)))
            continue
        if kind == "intList":
            v = tuple(p.intList.values)
        elif kind == "edgeList":
            v = tuple([_tnew(Edge, (e.startX, e.startY, e.endX, e.endY, e.neighbour)) for e in p.edgeList.edges])
        elif kind == "boolValue":
            v = p.boolValue
        elif kind == "doubleValue":
            v = p.doubleValue
        elif kind == "byteList":
            v = p.byteList
        elif kind == "intMatrix":
            v = tuple([tuple(row.values) for row in p.intMatrix.values])
        else:  # point2D
            v = _tnew(Point, (p.point2D.X, p.point2D.Y))
        want = EXPECTED_ONEOF.get(urn)
        if want is not None and kind != want:
            raise _bad_property(f"{owner_kind} {owner_id}", urn, kind)
        append(_tnew(Property, (urn, p.defined, v)))
    return tuple(out)


def decode_entities(entities) -> tuple[Entity, ...]:  # noqa: ANN001 - repeated EntityProto
    return tuple([
        _tnew(Entity, (e.urn, eid, decode_properties(e.properties, "entity", eid)))
        for e in entities
        for eid in (e.entityID,)
    ])


def _change_of(c) -> EntityChange:  # noqa: ANN001 - EntityChangeProto
    eid = c.entityID
    return _tnew(EntityChange, (c.urn, eid, decode_properties(c.properties, "change of entity", eid)))


def decode_changeset(cs) -> ChangeSet:  # noqa: ANN001 - ChangeSetProto
    return ChangeSet(tuple([_change_of(c) for c in cs.changes]), tuple(cs.deletes))


# ---- the change memo ----------------------------------------------------------------------------
#
# The kernel re-sends, every step, everything an agent perceives: on the recorded test-map traces 98 % of a
# KASense's entity changes are byte for byte one of the step before (blockades, roads, quiet buildings).
# Their decoded values are immutable, so one decode per distinct EntityChangeProto is enough, and a dict
# lookup replaces the protobuf runtime's per-field access (most of a step's cost). Two generations bound
# the memory: when the young one holds `MEMO_GENERATION` changes it becomes the old one, and a change
# found in the old one moves back to the young. 1024 a generation: at most about 2 MB; a recorded Sakae team
# of 12 brigades in one process misses 12.8 % of its changes with it, the same as with an unbounded memo (12.6 %:
# every miss is a change not seen before), and a test-map brigade sees fewer than 200 distinct changes a game.

MEMO_GENERATION = 1024
_memo_young: dict[bytes, EntityChange] = {}
_memo_old: dict[bytes, EntityChange] = {}


def clear_change_memo() -> None:
    """Forget every decoded change (a benchmark's cold start; decoding never needs it)."""
    global _memo_old
    _memo_young.clear()
    _memo_old = {}


def _remember(key: bytes, change: EntityChange) -> None:
    global _memo_young, _memo_old
    if len(_memo_young) >= MEMO_GENERATION:
        _memo_old, _memo_young = _memo_young, {}
    _memo_young[key] = change


def decode_changeset_at(buf: bytes, s: int, e: int, parse) -> ChangeSet:  # noqa: ANN001 - bytes -> ChangeSetProto
    """`decode_changeset(parse(buf[s:e]))`, with each change decoded once per distinct bytes.

    Only the kernel's plain form takes the memo: nothing but changes (field 1, length-delimited). Anything
    else (deletes, unknown fields, odd varints) goes whole to `parse` (the runtime's ChangeSetProto parse,
    raising `DecodeError`) and `decode_changeset`. Changes not in the memo are decoded from that same
    parse (its changes come in wire order), so the value and every error are what the runtime alone gives:
    a remembered change decoded without error, so the first bad one is still the one reported.
    """
    keys = []
    pos = s
    while pos < e:
        if buf[pos] != 0x0A or pos + 1 >= e:
            return decode_changeset(parse(buf[s:e]))
        n = buf[pos + 1]
        pos += 2
        if n >= 0x80:
            try:
                n, pos = read_varint(buf, pos - 1, e)
            except DecodeError:
                return decode_changeset(parse(buf[s:e]))
        end = pos + n
        if end > e:
            return decode_changeset(parse(buf[s:e]))
        keys.append(buf[pos:end])
        pos = end
    changes: list[EntityChange | None] = []
    missed = False
    young = _memo_young
    for k in keys:
        c = young.get(k)
        if c is None:
            c = _memo_old.get(k)
            if c is None:
                missed = True
            else:
                _remember(k, c)
                young = _memo_young
        changes.append(c)
    if missed:
        protos = parse(buf[s:e]).changes
        for i, c in enumerate(changes):
            if c is None:
                changes[i] = c = _change_of(protos[i])
                _remember(keys[i], c)
    return ChangeSet(tuple(changes), ())


# ---- encoding -----------------------------------------------------------------------------------

_DOUBLE = struct.Struct("<d")
_ZERO8 = bytes(8)


def _double_field(tag: bytes, x: float) -> bytes:
    raw = _DOUBLE.pack(x)
    return b"" if raw == _ZERO8 else tag + raw  # proto3: +0.0 is the default and is not written


def _int_field(tag: bytes, v: int, what: str) -> bytes:
    return tag + varint(check_int32(v, what)) if v else b""


def int_list_body(values, what: str) -> bytes:  # noqa: ANN001 - sequence of int
    """An IntListProto's bytes: one packed field 1, absent when empty."""
    if not values:
        return b""
    for v in values:
        check_int32(v, what)
    return length_delimited(b"\x0a", packed_int32(values))


def _edge_body(e: Edge, what: str) -> bytes:
    return b"".join((
        _int_field(b"\x08", e[0], what), _int_field(b"\x10", e[1], what), _int_field(b"\x18", e[2], what),
        _int_field(b"\x20", e[3], what), _int_field(b"\x28", e[4], what),
    ))


def _value_field(urn: int, value: object, what: str) -> bytes:
    """The PropertyProto oneof field holding `value`, chosen by its Python type (and the URN for tuples)."""
    if value is None:
        return b""
    if isinstance(value, bool):
        return b"\x20\x01" if value else b"\x20\x00"
    if isinstance(value, int):
        return b"\x18" + varint(check_int32(value, what))
    if isinstance(value, Point):
        return length_delimited(b"\x52", _double_field(b"\x09", value.x) + _double_field(b"\x11", value.y))
    if isinstance(value, float):
        return b"\x29" + _DOUBLE.pack(value)
    if isinstance(value, bytes | bytearray):
        return length_delimited(b"\x32", bytes(value))
    if isinstance(value, tuple | list):
        want = EXPECTED_ONEOF.get(urn)
        if want == "edgeList" or (want is None and value and isinstance(value[0], Edge)):
            body = b"".join([length_delimited(b"\x0a", _edge_body(Edge(*e), what)) for e in value])
            return length_delimited(b"\x4a", body)
        if want is None and value and isinstance(value[0], tuple | list):
            rows = b"".join([length_delimited(b"\x0a", int_list_body(r, what)) for r in value])
            return length_delimited(b"\x42", rows)
        return length_delimited(b"\x3a", int_list_body(value, what))
    raise EncodeError(f"{what}: cannot encode a value of type {type(value).__name__}")


def property_bytes(p: Property, owner: str) -> bytes:
    if len(p) != 3:
        raise EncodeError(f"{owner}: a property is (urn, defined, value), got {p!r}")
    urn, defined, value = p
    what = f"{owner}, property {name_of(urn, PROPERTY_BY_CODE)}"
    return b"".join((
        _int_field(b"\x08", urn, what),
        b"\x10\x01" if defined else b"",
        _value_field(urn, value, what),
    ))


def _properties_bytes(props: tuple[Property, ...], owner: str) -> bytes:
    return b"".join([length_delimited(b"\x1a", property_bytes(Property(*p), owner)) for p in props])


def entity_bytes(e: Entity) -> bytes:
    """EntityProto: urn 1, entityID 2, properties 3."""
    owner = f"entity {e.id}"
    return b"".join((
        _int_field(b"\x08", e.urn, owner), _int_field(b"\x10", e.id, owner), _properties_bytes(e.properties, owner),
    ))


def entity_list_body(entities: tuple[Entity, ...]) -> bytes:
    return b"".join([length_delimited(b"\x0a", entity_bytes(e)) for e in entities])


def changeset_body(cs: ChangeSet) -> bytes:
    """ChangeSetProto: changes 1 (EntityChangeProto: entityID 1, urn 2, properties 3), deletes 2 packed."""
    parts = []
    for c in cs.changes:
        owner = f"change of entity {c.id}"
        parts.append(length_delimited(b"\x0a", b"".join((
            _int_field(b"\x08", c.id, owner), _int_field(b"\x10", c.urn, owner),
            _properties_bytes(c.properties, owner),
        ))))
    if cs.deletes:
        for d in cs.deletes:
            check_int32(d, "deleted entity id")
        parts.append(length_delimited(b"\x12", packed_int32(cs.deletes)))
    return b"".join(parts)
