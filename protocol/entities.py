"""World data as it travels in KAConnectOK and KASense: entities, typed properties, change sets, config.

Values are decoded into Python values (PROTOCOL.md §2.6): int, bool, entity id (int), tuples of ints
(id lists and flat x,y arrays), tuples of `Edge`, and — defined by the schema though no standard property
uses them — float, bytes, `Point` and int matrices. A property with ``defined=False`` means "now unknown";
its ``value`` is None unless the wire carried one anyway.

`Property`, `Edge`, `Point`, `Entity` and `EntityChange` are NamedTuples (immutable, and about four
times cheaper to build than frozen dataclasses: a KAConnectOK holds thousands of them); `ChangeSet` is
a frozen dataclass; `Config` is a read-only mapping of the agent config with typed accessors.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import NamedTuple

from .errors import ConfigError
from .urn import PROPERTY_TYPES, PropertyType, PropertyURN


class Edge(NamedTuple):
    """One outline segment of an area, mm. ``neighbour`` is the area across it, 0 for a wall."""

    start_x: int
    start_y: int
    end_x: int
    end_y: int
    neighbour: int = 0

    @property
    def passable(self) -> bool:
        return self.neighbour != 0


class Point(NamedTuple):
    """A Point2DProto value (defined by the schema, used by no standard property)."""

    x: float
    y: float


PropertyValue = int | bool | float | bytes | tuple[int, ...] | tuple[Edge, ...] | tuple[tuple[int, ...], ...] | Point


class Property(NamedTuple):
    """One property of an entity: its URN, the defined flag and the typed value (None if none on the wire)."""

    urn: int
    defined: bool
    value: PropertyValue | None = None

    @classmethod
    def of(cls, urn: int, value: PropertyValue) -> Property:
        """A defined property."""
        return cls(urn, True, value)

    @classmethod
    def undefined(cls, urn: int) -> Property:
        """A property now unknown (``defined=False``, no value)."""
        return cls(urn, False, None)


def _find(properties: tuple[Property, ...], urn: int) -> Property | None:
    for p in properties:
        if p.urn == urn:
            return p
    return None


# Shared by Entity and EntityChange (NamedTuples cannot share a base class with methods).
def _get(self, urn: int) -> Property | None:
    """The property with this URN, or None if the entity does not carry it."""
    return _find(self.properties, urn)


def _value(self, urn: int, default: PropertyValue | None = None) -> PropertyValue | None:
    """The value of a defined property, else `default`."""
    p = _find(self.properties, urn)
    return p.value if p is not None and p.defined else default


class Entity(NamedTuple):
    """An entity of the initial world (KAConnectOK): type URN, id, properties in wire order."""

    urn: int
    id: int
    properties: tuple[Property, ...] = ()

    get = _get
    value = _value


class EntityChange(NamedTuple):
    """What changed about one entity this step (one ChangeSetProto.EntityChangeProto)."""

    urn: int
    id: int
    properties: tuple[Property, ...] = ()

    get = _get
    value = _value


@dataclass(frozen=True, slots=True)
class ChangeSet:
    """KASense Updates: the entities perceived this step and the ids deleted (in practice none)."""

    changes: tuple[EntityChange, ...] = ()
    deletes: tuple[int, ...] = ()


_MISSING = object()
_TRUE = frozenset(("true", "yes", "y", "t", "1", "on"))
_FALSE = frozenset(("false", "no", "n", "f", "0", "off"))


class Config(Mapping[str, str]):
    """The agent config (string → string, in the order the kernel sent it) with typed accessors.

    ``get_int("fire.tank.maximum")`` returns 15000 from ``"15000"``; a missing key or a value that does
    not parse raises `ConfigError` naming the key (unless a default is given for a missing key).
    """

    __slots__ = ("_data",)

    def __init__(self, data: Mapping[str, str] | None = None) -> None:
        items = dict(data or {})
        for k, v in items.items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise TypeError(f"config entries must be str -> str, got {k!r}: {v!r}")
        object.__setattr__(self, "_data", items)

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError("Config is read-only")

    def __getitem__(self, key: str) -> str:
        return self._data[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        return f"Config({len(self._data)} keys)"

    def __reduce__(self):  # noqa: ANN204 - pickling support
        return (Config, (self._data,))

    def _raw(self, key: str, default: object, kind: str) -> object:
        try:
            return self._data[key]
        except KeyError:
            if default is not _MISSING:
                return default
            raise ConfigError(f"config key {key!r} is missing (wanted {kind})") from None

    def get_str(self, key: str, default: str | object = _MISSING) -> str:
        return self._raw(key, default, "a string")  # type: ignore[return-value]

    def get_int(self, key: str, default: int | object = _MISSING) -> int:
        raw = self._raw(key, default, "an int")
        if not isinstance(raw, str):
            return raw  # type: ignore[return-value]  # the default
        try:
            return int(raw.strip())
        except ValueError:
            raise ConfigError(f"config key {key!r}: {raw!r} is not an int") from None

    def get_float(self, key: str, default: float | object = _MISSING) -> float:
        raw = self._raw(key, default, "a number")
        if not isinstance(raw, str):
            return raw  # type: ignore[return-value]
        try:
            return float(raw.strip())
        except ValueError:
            raise ConfigError(f"config key {key!r}: {raw!r} is not a number") from None

    def get_bool(self, key: str, default: bool | object = _MISSING) -> bool:
        raw = self._raw(key, default, "a boolean")
        if not isinstance(raw, str):
            return raw  # type: ignore[return-value]
        word = raw.strip().lower()
        if word in _TRUE:
            return True
        if word in _FALSE:
            return False
        raise ConfigError(f"config key {key!r}: {raw!r} is not a boolean")


def property_type(urn: int) -> PropertyType | None:
    """The value type of a standard property, None for an unknown URN."""
    return PROPERTY_TYPES.get(urn)  # type: ignore[call-overload]


__all__ = [
    "ChangeSet", "Config", "Edge", "Entity", "EntityChange", "Point", "Property", "PropertyURN",
    "PropertyValue", "property_type",
]
