"""Numeric URNs of the RCRS protocol (PROTOCOL.md §3) and the value type of every standard property.

Only the numbers travel on the wire. Every enum is an `IntEnum`, so a member compares equal to the plain
int the decoder produced and can be passed wherever an int is expected.
"""

from __future__ import annotations

from enum import Enum, IntEnum


class MessageURN(IntEnum):
    """Control messages (0x0100 | i, §3.5) and standard agent commands (0x1300 | i, §2.4)."""

    KG_CONNECT = 257
    KG_ACKNOWLEDGE = 258
    GK_CONNECT_OK = 259
    GK_CONNECT_ERROR = 260
    SK_CONNECT = 261
    SK_ACKNOWLEDGE = 262
    SK_UPDATE = 263
    KS_CONNECT_OK = 264
    KS_CONNECT_ERROR = 265
    KS_UPDATE = 266
    KS_COMMANDS = 267
    KS_AFTERSHOCKS_INFO = 268
    VK_CONNECT = 269
    VK_ACKNOWLEDGE = 270
    KV_CONNECT_OK = 271
    KV_CONNECT_ERROR = 272
    KV_TIMESTEP = 273
    AK_CONNECT = 274
    AK_ACKNOWLEDGE = 275
    KA_CONNECT_OK = 276
    KA_CONNECT_ERROR = 277
    KA_SENSE = 278
    SHUTDOWN = 279
    ENTITY_ID_REQUEST = 280
    ENTITY_ID_RESPONSE = 281
    AK_REST = 4865
    AK_MOVE = 4866
    AK_LOAD = 4867
    AK_UNLOAD = 4868
    AK_SAY = 4869
    AK_TELL = 4870
    AK_EXTINGUISH = 4871
    AK_RESCUE = 4872
    AK_CLEAR = 4873
    AK_CLEAR_AREA = 4874
    AK_SUBSCRIBE = 4875
    AK_SPEAK = 4876


class EntityURN(IntEnum):
    """Standard entity types (0x1100 | i, §3.1)."""

    WORLD = 4353
    ROAD = 4354
    BLOCKADE = 4355
    BUILDING = 4356
    REFUGE = 4357
    HYDRANT = 4358
    GAS_STATION = 4359
    FIRE_STATION = 4360
    AMBULANCE_CENTRE = 4361
    POLICE_OFFICE = 4362
    CIVILIAN = 4363
    FIRE_BRIGADE = 4364
    AMBULANCE_TEAM = 4365
    POLICE_FORCE = 4366


class PropertyURN(IntEnum):
    """Standard properties (0x1200 | i, §3.2)."""

    START_TIME = 4609
    LONGITUDE = 4610
    LATITUDE = 4611
    WIND_FORCE = 4612
    WIND_DIRECTION = 4613
    X = 4614
    Y = 4615
    BLOCKADES = 4616
    REPAIR_COST = 4617
    FLOORS = 4618
    BUILDING_ATTRIBUTES = 4619
    IGNITION = 4620
    FIERYNESS = 4621
    BROKENNESS = 4622
    BUILDING_CODE = 4623
    BUILDING_AREA_GROUND = 4624
    BUILDING_AREA_TOTAL = 4625
    APEXES = 4626
    EDGES = 4627
    POSITION = 4628
    DIRECTION = 4629
    POSITION_HISTORY = 4630
    STAMINA = 4631
    HP = 4632
    DAMAGE = 4633
    BURIEDNESS = 4634
    TRAVEL_DISTANCE = 4635
    WATER_QUANTITY = 4636
    TEMPERATURE = 4637
    IMPORTANCE = 4638
    CAPACITY = 4639
    BED_CAPACITY = 4640
    OCCUPIED_BEDS = 4641
    REFILL_CAPACITY = 4642
    WAITING_LIST_SIZE = 4643


class ComponentURN(IntEnum):
    """Message component keys: control components (0x0200 | i, §3.6), command components (0x1400 | i, §3.4)."""

    REQUEST_ID = 513
    AGENT_ID = 514
    VERSION = 515
    NAME = 516
    REQUESTED_ENTITY_TYPES = 517
    SIMULATOR_ID = 518
    REQUEST_NUMBER = 519
    NUMBER_OF_IDS = 520
    NEW_ENTITY_IDS = 521
    REASON = 522
    ENTITIES = 523
    VIEWER_ID = 524
    AGENT_CONFIG = 525
    TIME = 526
    UPDATES = 527
    HEARING = 528
    INTENSITIES = 529
    TIMES = 530
    ID = 531
    COMMANDS = 532
    SIMULATOR_CONFIG = 533
    CHANGES = 534
    TARGET = 5121
    DESTINATION_X = 5122
    DESTINATION_Y = 5123
    WATER = 5124
    PATH = 5125
    MESSAGE = 5126
    CHANNEL = 5127
    CHANNELS = 5128


class PropertyType(Enum):
    """How a standard property's value travels (§2.6) and which Python type it decodes to."""

    INT = "int"  # PropertyProto.intValue -> int
    BOOL = "bool"  # PropertyProto.boolValue -> bool (only IGNITION)
    ENTITY_REF = "entity ref"  # PropertyProto.intValue -> int entity id (only POSITION)
    ENTITY_REF_LIST = "entity ref list"  # PropertyProto.intList -> tuple[int, ...] of ids (only BLOCKADES)
    INT_ARRAY = "int array"  # PropertyProto.intList -> tuple[int, ...], flat x,y pairs for APEXES/POSITION_HISTORY
    EDGE_LIST = "edge list"  # PropertyProto.edgeList -> tuple[Edge, ...] (only EDGES)


_SPECIAL_TYPES = {
    PropertyURN.BLOCKADES: PropertyType.ENTITY_REF_LIST,
    PropertyURN.IGNITION: PropertyType.BOOL,
    PropertyURN.APEXES: PropertyType.INT_ARRAY,
    PropertyURN.EDGES: PropertyType.EDGE_LIST,
    PropertyURN.POSITION: PropertyType.ENTITY_REF,
    PropertyURN.POSITION_HISTORY: PropertyType.INT_ARRAY,
}

#: Value type of every standard property (§3.2); every property not listed as special is a plain int.
PROPERTY_TYPES: dict[PropertyURN, PropertyType] = {
    p: _SPECIAL_TYPES.get(p, PropertyType.INT) for p in PropertyURN
}

_P = PropertyURN
_AREA = (_P.X, _P.Y, _P.EDGES, _P.BLOCKADES)
_BUILDING = _AREA + (
    _P.FLOORS, _P.IGNITION, _P.FIERYNESS, _P.BROKENNESS, _P.BUILDING_CODE, _P.BUILDING_ATTRIBUTES,
    _P.BUILDING_AREA_GROUND, _P.BUILDING_AREA_TOTAL, _P.TEMPERATURE, _P.IMPORTANCE, _P.CAPACITY,
)
_HUMAN = (
    _P.X, _P.Y, _P.POSITION, _P.POSITION_HISTORY, _P.TRAVEL_DISTANCE, _P.DIRECTION, _P.STAMINA, _P.HP,
    _P.DAMAGE, _P.BURIEDNESS,
)

#: The properties each standard entity type has (§3.1); a merge skips properties not listed for the type.
ENTITY_PROPERTIES: dict[EntityURN, frozenset[PropertyURN]] = {
    EntityURN.WORLD: frozenset((_P.START_TIME, _P.LONGITUDE, _P.LATITUDE, _P.WIND_FORCE, _P.WIND_DIRECTION)),
    EntityURN.ROAD: frozenset(_AREA),
    EntityURN.HYDRANT: frozenset(_AREA),
    EntityURN.BLOCKADE: frozenset((_P.X, _P.Y, _P.POSITION, _P.APEXES, _P.REPAIR_COST)),
    EntityURN.BUILDING: frozenset(_BUILDING),
    EntityURN.GAS_STATION: frozenset(_BUILDING),
    EntityURN.FIRE_STATION: frozenset(_BUILDING),
    EntityURN.AMBULANCE_CENTRE: frozenset(_BUILDING),
    EntityURN.POLICE_OFFICE: frozenset(_BUILDING),
    EntityURN.REFUGE: frozenset(
        _BUILDING + (_P.BED_CAPACITY, _P.OCCUPIED_BEDS, _P.REFILL_CAPACITY, _P.WAITING_LIST_SIZE)
    ),
    EntityURN.CIVILIAN: frozenset(_HUMAN),
    EntityURN.FIRE_BRIGADE: frozenset(_HUMAN + (_P.WATER_QUANTITY,)),
    EntityURN.AMBULANCE_TEAM: frozenset(_HUMAN),
    EntityURN.POLICE_FORCE: frozenset(_HUMAN),
}

#: Building-family entity types: the only valid AKExtinguish targets (§5.1).
BUILDING_TYPES: frozenset[EntityURN] = frozenset(
    (EntityURN.BUILDING, EntityURN.REFUGE, EntityURN.GAS_STATION, EntityURN.FIRE_STATION,
     EntityURN.AMBULANCE_CENTRE, EntityURN.POLICE_OFFICE)
)
#: Area entity types: what a move path may hold (roads, hydrants and the Building family).
AREA_TYPES: frozenset[EntityURN] = frozenset((EntityURN.ROAD, EntityURN.HYDRANT, *BUILDING_TYPES))
#: Human entity types: what a rescue or load may target.
HUMAN_TYPES: frozenset[EntityURN] = frozenset(
    (EntityURN.CIVILIAN, EntityURN.FIRE_BRIGADE, EntityURN.AMBULANCE_TEAM, EntityURN.POLICE_FORCE)
)

# Code -> member lookups used by the decoder: a dict get is far cheaper than calling the enum.
MESSAGE_BY_CODE: dict[int, MessageURN] = {m.value: m for m in MessageURN}
ENTITY_BY_CODE: dict[int, EntityURN] = {e.value: e for e in EntityURN}
PROPERTY_BY_CODE: dict[int, PropertyURN] = {p.value: p for p in PropertyURN}
COMPONENT_BY_CODE: dict[int, ComponentURN] = {c.value: c for c in ComponentURN}


def name_of(code: int, table: dict[int, IntEnum]) -> str:
    """`NAME(code)` for a known code, `code` alone otherwise: used in error messages."""
    member = table.get(code)
    return f"{member.name}({code})" if member is not None else str(code)
