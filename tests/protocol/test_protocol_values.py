"""Config accessors, value types, schema, error naming."""

from __future__ import annotations

import pytest

from protocol import (
    PROPERTY_TYPES,
    AKConnect,
    AKMove,
    ChangeSet,
    ComponentURN,
    Config,
    ConfigError,
    DecodeError,
    Edge,
    EncodeError,
    EntityChange,
    EntityURN,
    KASense,
    MessageURN,
    Property,
    PropertyType,
    PropertyURN,
    ProtocolError,
    RawMessage,
    decode_message,
    encode_message,
    schema,
)
from protocol.urn import ENTITY_PROPERTIES


def test_config_typed_accessors() -> None:
    c = Config({"a.int": "50000", "a.float": "0.5", "a.bool": "true", "a.no": "No", "a.str": "x", "bad": "12a"})
    assert c.get_int("a.int") == 50000 and c.get_float("a.float") == 0.5
    assert c.get_bool("a.bool") is True and c.get_bool("a.no") is False and c.get_str("a.str") == "x"
    assert c.get_int("missing", 7) == 7
    with pytest.raises(ConfigError, match="'missing' is missing"):
        c.get_int("missing")
    with pytest.raises(ConfigError, match=r"'bad': '12a' is not an int"):
        c.get_int("bad")
    with pytest.raises(ConfigError, match="'a.str'"):
        c.get_bool("a.str")
    with pytest.raises(ConfigError, match="'a.str'"):
        c.get_float("a.str")
    assert isinstance(ConfigError("x"), ProtocolError) and isinstance(ConfigError("x"), KeyError)
    assert list(c) == ["a.int", "a.float", "a.bool", "a.no", "a.str", "bad"]
    with pytest.raises(AttributeError):
        c._data = {}  # type: ignore[misc]


def test_urn_tables_are_complete() -> None:
    assert [m.value for m in MessageURN][:25] == list(range(257, 282))
    assert [m.value for m in MessageURN][25:] == list(range(4865, 4877))
    assert [e.value for e in EntityURN] == list(range(4353, 4367))
    assert [p.value for p in PropertyURN] == list(range(4609, 4644))
    assert [c.value for c in ComponentURN] == list(range(513, 535)) + list(range(5121, 5129))
    assert set(PROPERTY_TYPES) == set(PropertyURN)
    assert PROPERTY_TYPES[PropertyURN.EDGES] is PropertyType.EDGE_LIST
    assert PROPERTY_TYPES[PropertyURN.IGNITION] is PropertyType.BOOL
    assert PROPERTY_TYPES[PropertyURN.POSITION] is PropertyType.ENTITY_REF
    assert PROPERTY_TYPES[PropertyURN.HP] is PropertyType.INT
    assert PropertyURN.WATER_QUANTITY in ENTITY_PROPERTIES[EntityURN.FIRE_BRIGADE]
    assert PropertyURN.WATER_QUANTITY not in ENTITY_PROPERTIES[EntityURN.CIVILIAN]


def test_schema_matches_the_spec_field_numbers() -> None:
    d = schema.MessageComponentProto.DESCRIPTOR
    numbers = {f.name: f.number for f in d.fields}
    assert numbers == {"changeSet": 1, "commandList": 2, "config": 3, "entity": 4, "entityID": 5,
                       "entityIDList": 6, "entityList": 7, "floatList": 8, "intValue": 9, "intList": 10,
                       "rawData": 11, "stringValue": 12, "stringList": 13}
    assert [o.name for o in d.oneofs] == ["component"]
    p = {f.name: f.number for f in schema.PropertyProto.DESCRIPTOR.fields}
    assert p == {"urn": 1, "defined": 2, "intValue": 3, "boolValue": 4, "doubleValue": 5, "byteList": 6,
                 "intList": 7, "intMatrix": 8, "edgeList": 9, "point2D": 10}
    change = schema.EntityChangeProto.DESCRIPTOR
    assert {f.name: f.number for f in change.fields} == {"entityID": 1, "urn": 2, "properties": 3}
    assert schema.MessageProto.DESCRIPTOR.fields_by_name["components"].message_type.GetOptions().map_entry
    assert schema.FILE_DESCRIPTOR.package == "" and schema.FILE_DESCRIPTOR.syntax == "proto3"


def test_missing_component_is_named() -> None:
    full = AKMove(1, 2, (3,)).encode()
    pb = schema.MessageProto.FromString(full)
    del pb.components[ComponentURN.DESTINATION_Y]
    with pytest.raises(DecodeError, match=r"AK_MOVE\(4866\): missing component\(s\) DESTINATION_Y\(5123\)"):
        decode_message(pb.SerializeToString())


def test_unknown_urn_is_raw_and_empty_payload_is_named() -> None:
    raw = decode_message(bytes.fromhex("08 8f 4e 12 07 08 01 12 03 48 e8 07"))
    assert isinstance(raw, RawMessage) and raw.urn == 9999 and raw.components == ((1, bytes.fromhex("48 e8 07")),)
    assert encode_message(raw) == bytes.fromhex("08 8f 4e 12 07 08 01 12 03 48 e8 07")
    assert isinstance(decode_message(b""), RawMessage)  # urn 0, no components: nothing to refuse
    with pytest.raises(DecodeError, match="truncated varint"):
        decode_message(b"\x08")


def test_wrong_oneof_is_named() -> None:
    pb = schema.MessageProto.FromString(AKConnect(1, "x", (4364,)).encode())
    pb.components[ComponentURN.NAME].intValue = 5
    with pytest.raises(DecodeError, match=r"AK_CONNECT\(274\) component NAME\(516\): value in intValue, expected stringValue"):
        decode_message(pb.SerializeToString())


def test_wrong_property_value_type_is_named() -> None:
    bad = KASense(1, 2, ChangeSet((EntityChange(EntityURN.BUILDING, 905, (Property(PropertyURN.EDGES, True, 3),)),)))
    with pytest.raises(DecodeError, match=r"KA_SENSE\(278\) component UPDATES\(527\): change of entity 905, property EDGES\(4627\): value in intValue"):
        decode_message(bad.encode())


def test_encode_rejects_out_of_range_values() -> None:
    with pytest.raises(EncodeError, match=r"AK_MOVE\(4866\) component TIME\(526\).*outside int32"):
        encode_message(AKMove(1, 2**31, ()))
    with pytest.raises(EncodeError, match="expected str"):
        AKConnect(1, b"x", (1,)).encode()  # type: ignore[arg-type]


def test_property_values_round_trip_with_their_types() -> None:
    change = EntityChange(EntityURN.ROAD, 7, (
        Property.of(PropertyURN.EDGES, (Edge(0, 0, 10, 0, 0), Edge(10, 0, 10, 10, 8))),
        Property.of(PropertyURN.BLOCKADES, ()),
        Property.of(PropertyURN.IGNITION, False),
        Property.undefined(PropertyURN.HP),
    ))
    sense = decode_message(KASense(1, 2, ChangeSet((change,), (99,))).encode())
    got = sense.updates.changes[0]
    assert got == change and sense.updates.deletes == (99,)
    edges = got.value(PropertyURN.EDGES)
    assert isinstance(edges[1], Edge) and edges[1].neighbour == 8 and edges[1].passable
    assert got.value(PropertyURN.IGNITION) is False and got.get(PropertyURN.HP).defined is False
    assert got.value(PropertyURN.HP, -1) == -1


def test_nesting_beyond_the_limit_is_refused() -> None:
    from protocol.messages import MAX_NESTING

    msg = KASense(1, 1)
    for _ in range(MAX_NESTING):
        msg = KASense(1, 1, hearing=(msg,))
    with pytest.raises(DecodeError, match="nested deeper"):
        decode_message(msg.encode())
    ok = KASense(1, 1, hearing=(KASense(1, 1, hearing=(KASense(2, 2),)),))
    assert decode_message(ok.encode()) == ok
