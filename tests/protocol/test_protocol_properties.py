"""Property tests: arbitrary valid messages round-trip; malformed bytes raise ProtocolError and nothing else."""

from __future__ import annotations

from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from protocol import (
    MESSAGE_CLASSES,
    PROPERTY_TYPES,
    ChangeSet,
    Config,
    Edge,
    Entity,
    EntityChange,
    Message,
    Point,
    Property,
    PropertyType,
    ProtocolError,
    RawMessage,
    decode_message,
    encode_message,
    schema,
)
from protocol.messages import Kind, _component_bytes

int32 = st.integers(min_value=-(2**31), max_value=2**31 - 1)
ids = st.integers(min_value=1, max_value=2**31 - 1)
int_tuples = st.lists(int32, max_size=8).map(tuple)
edges = st.builds(Edge, int32, int32, int32, int32, st.one_of(st.just(0), ids))

_VALUE_OF_TYPE = {
    PropertyType.INT: int32,
    PropertyType.ENTITY_REF: ids,
    PropertyType.BOOL: st.booleans(),
    PropertyType.ENTITY_REF_LIST: st.lists(ids, max_size=6).map(tuple),
    PropertyType.INT_ARRAY: int_tuples,
    PropertyType.EDGE_LIST: st.lists(edges, max_size=6).map(tuple),
}
standard_property = st.sampled_from(sorted(PROPERTY_TYPES)).flatmap(
    lambda urn: st.one_of(
        _VALUE_OF_TYPE[PROPERTY_TYPES[urn]].map(lambda v, u=urn: Property(int(u), True, v)),
        st.just(Property(int(urn), False, None)),
    )
)
# URNs outside the standard set may use the schema's other value kinds.
other_urn = st.integers(min_value=1, max_value=4608)
other_property = st.builds(
    Property,
    other_urn,
    st.booleans(),
    st.one_of(
        st.none(), int32, st.booleans(), st.floats(allow_nan=False), st.binary(max_size=16),
        st.builds(Point, st.floats(allow_nan=False), st.floats(allow_nan=False)),
        st.lists(int32, min_size=1, max_size=5).map(tuple),
        st.lists(edges, min_size=1, max_size=3).map(tuple),
        st.lists(st.lists(int32, max_size=3).map(tuple), min_size=1, max_size=3).map(tuple),
    ),
)
properties = st.lists(st.one_of(standard_property, other_property), max_size=6).map(tuple)
entity_urn = st.integers(min_value=4353, max_value=4366)
entities = st.lists(st.builds(Entity, entity_urn, ids, properties), max_size=4).map(tuple)
changesets = st.builds(
    ChangeSet,
    st.lists(st.builds(EntityChange, entity_urn, ids, properties), max_size=4).map(tuple),
    st.lists(ids, max_size=4).map(tuple),
)
configs = st.dictionaries(st.text(max_size=12), st.text(max_size=12), max_size=6).map(Config)


def _leaf_command() -> st.SearchStrategy[Message]:
    from protocol import AKSpeak

    return st.builds(AKSpeak, ids, int32, int32, st.binary(max_size=20))


_KIND_VALUES = {
    Kind.INT: int32,
    Kind.ENTITY_ID: ids,
    Kind.ENTITY_ID_LIST: st.lists(ids, max_size=6).map(tuple),
    Kind.INT_LIST: int_tuples,
    Kind.STRING: st.text(max_size=30),
    Kind.RAW: st.binary(max_size=30),
    Kind.CHANGE_SET: changesets,
    Kind.COMMAND_LIST: st.lists(_leaf_command(), max_size=3).map(tuple),
    Kind.ENTITY_LIST: entities,
    Kind.CONFIG: configs,
}


@st.composite
def messages(draw: st.DrawFn) -> Message:
    cls = draw(st.sampled_from(sorted(MESSAGE_CLASSES.values(), key=lambda c: c.URN)))
    values = {c.attr: draw(_KIND_VALUES[c.kind]) for c in cls.COMPONENTS}
    keys = [int(c.key) for c in cls.COMPONENTS]
    order = tuple(draw(st.permutations(keys))) if keys else ()
    return cls(**values, order=order)


raw_messages = st.builds(
    RawMessage,
    message_urn=st.integers(min_value=1, max_value=2**31 - 1).filter(lambda u: u not in MESSAGE_CLASSES),
    components=st.lists(
        st.tuples(st.integers(min_value=1, max_value=2**31 - 1), st.just(b"\x48\x07")), max_size=4
    ).map(tuple),
)


@settings(max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(messages())
def test_any_valid_message_round_trips(msg: Message) -> None:
    payload = encode_message(msg)
    back = decode_message(payload)
    assert back == msg
    assert type(back) is type(msg)
    assert encode_message(back) == payload  # the order came back too
    # The protobuf runtime reads our bytes as the same MessageProto (wire compatibility).
    pb = schema.MessageProto.FromString(payload)
    assert pb.urn == msg.URN
    assert set(pb.components) == {int(c.key) for c in msg.COMPONENTS}
    assert pb.ByteSize() == len(payload)


@settings(max_examples=500, deadline=None)
@given(raw_messages)
def test_unknown_message_urns_decode_raw(msg: RawMessage) -> None:
    back = decode_message(encode_message(msg))
    assert isinstance(back, RawMessage)
    assert back == msg


@settings(max_examples=1000, deadline=None)
@given(messages())
def test_each_component_is_written_exactly_as_the_protobuf_runtime_writes_it(msg: Message) -> None:
    """One map entry at a time (so entry order cannot differ), our bytes equal the runtime's."""
    pb = schema.MessageProto.FromString(encode_message(msg))
    for c in msg.COMPONENTS:
        key = int(c.key)
        value = getattr(msg, c.attr)
        if c.kind is Kind.COMMAND_LIST or (c.kind is Kind.CONFIG and len(value) > 1):
            continue  # nested maps: the runtime chooses its own entry order there
        single = schema.MessageProto(urn=msg.URN)
        single.components[key].CopyFrom(pb.components[key])
        ours = RawMessage(message_urn=msg.URN, components=((key, _component_bytes(c.kind, value, "t", True)),))
        assert encode_message(ours) == single.SerializeToString(deterministic=True), c


def _reject_or_decode(data: bytes) -> None:
    """Bad bytes are refused with a ProtocolError; bytes that decode give a message that re-encodes (no error
    swallowed: a decoded message the codec cannot write back is a bug) and decodes to itself again."""
    try:
        msg = decode_message(data)
    except ProtocolError:
        return
    again = encode_message(msg)
    assert decode_message(again) == msg


@settings(max_examples=3000, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_raise_only_protocol_errors(data: bytes) -> None:
    _reject_or_decode(data)


@settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_truncated_and_corrupted_real_frames_raise_only_protocol_errors(sample_payloads, data) -> None:  # noqa: ANN001
    payload = data.draw(st.sampled_from(sample_payloads))
    how = data.draw(st.sampled_from(["truncate", "flip", "splice"]))
    if how == "truncate":
        cut = data.draw(st.integers(min_value=0, max_value=max(0, len(payload) - 1)))
        broken = payload[:cut]
    elif how == "flip":
        pos = data.draw(st.integers(min_value=0, max_value=len(payload) - 1))
        broken = payload[:pos] + bytes([payload[pos] ^ data.draw(st.integers(1, 255))]) + payload[pos + 1 :]
    else:
        pos = data.draw(st.integers(min_value=0, max_value=len(payload)))
        broken = payload[:pos] + data.draw(st.binary(min_size=1, max_size=8)) + payload[pos:]
    assume(broken != payload)
    _reject_or_decode(broken)
