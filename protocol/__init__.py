"""Sans-IO codec for the RCRS kernel protocol (rcrs-server 2.x, protobuf transport; PROTOCOL.md).

No sockets, no clock, no global state: bytes ⇄ frames ⇄ typed immutable messages ⇄ entities/change
sets. Supported protobuf runtime: **5.26 – 7.x** (the message classes are built at runtime from
``rcrs.proto``; tested on 5.26.1, 6.33.6 and 7.37.0 with the upb backend, and 7.37.0 with the pure-Python
one). Only stdlib + protobuf are imported.

Public API (all importable from ``protocol``):

Framing (`protocol.framing`)
  FrameDecoder(max_frame_size=64 MiB)  ``feed(chunk) -> list[bytes]`` payloads; ``buffered``; ``eof()``
                                       raises FrameError inside a frame; ``pending()`` unfinished bytes
  encode_frame(payload) -> bytes       4-byte big-endian length + payload
  split_frame(frame) -> bytes          payload of one complete prefixed frame (checks the prefix)
  Connection(max_frame_size)           h11-style: ``receive_data(chunk)``, ``next_message() -> Message|None``,
                                       ``receive_eof()``, ``send(msg) -> bytes`` (framed)

Messages (`protocol.messages`) — frozen dataclasses; ``msg.encode()`` payload, ``msg.frame()`` framed
  decode_message(payload) -> Message   unknown URN -> RawMessage; malformed -> DecodeError
  encode_message(msg, keep_order=True) payload bytes; decoded messages re-encode byte-identically
  Message                              base: ``urn``, ``order`` (wire order, not compared), ``extra``
  Command(Message)                     base of commands: ``agent_id``, ``time``
  AKConnect(request_id, name, requested_entity_types, version=2)
  KAConnectOK(request_id, agent_id, entities: tuple[Entity], config: Config)
  KAConnectError(request_id, reason)
  AKAcknowledge(request_id, agent_id)
  KASense(agent_id, time, updates: ChangeSet, hearing: tuple[Message])   heard AKSpeak messages
  Shutdown()
  AKRest(agent_id, time)               AKMove(agent_id, time, path, destination_x=-1, destination_y=-1)
  AKExtinguish(agent_id, time, target, water)        AKRescue / AKClear / AKLoad(agent_id, time, target)
  AKUnload(agent_id, time)             AKClearArea(agent_id, time, destination_x, destination_y)
  AKSubscribe(agent_id, time, channels)              AKSpeak / AKTell(agent_id, time, channel, message: bytes)
  AKSay(agent_id, time, message)       RawMessage(message_urn, components: tuple[(key, bytes)])
  ACTION_COMMANDS                      the command classes the kernel counts as the step's one action
  MESSAGE_CLASSES                      message URN -> class

Entities (`protocol.entities`)
  Entity(urn, id, properties)          NamedTuple; ``get(urn) -> Property|None``, ``value(urn, default)``
  EntityChange(urn, id, properties)    NamedTuple, same accessors; one entity of a KASense change set
  ChangeSet(changes, deletes)          frozen dataclass; tuples of EntityChange / entity ids
  Property(urn, defined, value)        NamedTuple; value: int | bool | tuple[int,...] (ids, flat x,y) |
                                       tuple[Edge,...] | float | bytes | Point | None (nothing on the wire)
  Edge(start_x, start_y, end_x, end_y, neighbour)    NamedTuple, mm; neighbour 0 = wall; ``passable``
  Point(x, y)                          NamedTuple (schema only; no standard property uses it)
  Config(mapping)                      read-only str->str mapping in wire order; ``get_int/get_float/
                                       get_bool/get_str(key, default=...)`` raise ConfigError naming the key

URNs (`protocol.urn`) — IntEnums, equal to the plain ints on the wire
  MessageURN, EntityURN, PropertyURN, ComponentURN, PropertyType
  PROPERTY_TYPES                       PropertyURN -> PropertyType (int, bool, entity ref, ref list, int array, edges)
  ENTITY_PROPERTIES                    EntityURN -> frozenset of its PropertyURNs (merge skips others)
  BUILDING_TYPES                       entity types that are valid AKExtinguish targets

Errors (`protocol.errors`) — everything malformed raises a ProtocolError naming what was at fault
  ProtocolError > FrameError, MessageError > (DecodeError, EncodeError), ConfigError (also a KeyError),
  TraceError

Traces (`protocol.trace`) — the ``rcrs-trace/1`` format (protocol/data/traces/README.md)
  read_trace(path, recover=False) -> Trace(header, frames, partial)   iter_trace(path) -> frames lazily
  TraceFrame(seq, t, dir, data)        data = exact frame bytes incl. length prefix; ``payload``
  TraceWriter(path, map=..., client=..., kernel=..., recorded=ISO-time)   ``write_frame(dir, data, t)``,
                                       ``write_partial(dir, data)``, ``close()``; context manager; writes
                                       ``<path>.part`` (flushed per frame) and renames it on close
  TO_KERNEL, TO_AGENT                  the two ``dir`` values
  tracecheck.check_trace(path) -> TraceCheck   decode + re-encode + compare every frame (``trace check``)

Schema (`protocol.schema`): the protobuf classes (MessageProto, ChangeSetProto, …) built from rcrs.proto.

Decoded ``urn`` fields (Entity, EntityChange, Property) are plain ints; they compare equal to the enum
members. Tuples, never lists, everywhere in decoded values (so messages compare by value).
"""

from ._values import decode_changeset, decode_entities
from ._wire import iter_fields, read_varint
from .connection import Connection
from .entities import ChangeSet, Config, Edge, Entity, EntityChange, Point, Property
from .errors import ConfigError, DecodeError, EncodeError, FrameError, MessageError, ProtocolError, TraceError
from .framing import DEFAULT_MAX_FRAME_SIZE, FrameDecoder, encode_frame, split_frame
from .messages import (
    ACTION_COMMANDS,
    MESSAGE_CLASSES,
    AKAcknowledge,
    AKClear,
    AKClearArea,
    AKConnect,
    AKExtinguish,
    AKLoad,
    AKMove,
    AKRescue,
    AKRest,
    AKSay,
    AKSpeak,
    AKSubscribe,
    AKTell,
    AKUnload,
    Command,
    KAConnectError,
    KAConnectOK,
    KASense,
    Message,
    RawMessage,
    Shutdown,
    decode_message,
    encode_message,
)
from .trace import (
    TO_AGENT,
    TO_KERNEL,
    PartialFrame,
    Trace,
    TraceFrame,
    TraceHeader,
    TraceReader,
    TraceWriter,
    iter_trace,
    read_trace,
)
from .urn import (
    BUILDING_TYPES,
    ENTITY_PROPERTIES,
    PROPERTY_TYPES,
    ComponentURN,
    EntityURN,
    MessageURN,
    PropertyType,
    PropertyURN,
)

__all__ = [
    "ACTION_COMMANDS", "AKAcknowledge", "AKClear", "AKClearArea", "AKConnect", "AKExtinguish", "AKLoad",
    "AKMove", "AKRescue", "AKRest", "AKSay", "AKSpeak", "AKSubscribe", "AKTell", "AKUnload",
    "BUILDING_TYPES", "ChangeSet", "Command", "ComponentURN", "Config", "ConfigError", "Connection",
    "DEFAULT_MAX_FRAME_SIZE", "DecodeError", "ENTITY_PROPERTIES", "Edge", "EncodeError", "Entity",
    "EntityChange", "EntityURN", "FrameDecoder", "FrameError", "KAConnectError", "KAConnectOK", "KASense",
    "MESSAGE_CLASSES", "Message", "MessageError", "MessageURN", "PROPERTY_TYPES", "Point", "Property",
    "PropertyType", "PropertyURN", "ProtocolError", "RawMessage", "Shutdown", "TraceError", "decode_message",
    "encode_frame", "encode_message", "split_frame",
    "PartialFrame", "TO_AGENT", "TO_KERNEL", "Trace", "TraceFrame", "TraceHeader", "TraceReader", "TraceWriter",
    "iter_trace", "read_trace",
    # Wire-level pieces for other RCRS protobuf files (the kernel's game log, tools/kernel/gamelog.py).
    "decode_changeset", "decode_entities", "iter_fields", "read_varint",
]
