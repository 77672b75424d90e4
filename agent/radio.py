"""Fire reports over the kernel's radio: a team whose brigades share only what they say (PROTOCOL.md §4.7).

In a competition each agent knows only what it perceives and what it hears. With ``--team radio`` every
brigade keeps its own `WorldModel` and, each step from ``kernel.agents.ignoreuntil`` on, says on one radio
channel what it has just seen; its mates fold that into their own models. The kernel routes an AKSpeak of
step t to the channel's subscribers in their KASense of t+1 (the sender hears itself too), drops messages
once the channel's per-step ``bandwidth`` is used up, and its noise drops messages ("failure") or empties
them ("dropout"). So:

- one channel for the whole team: the radio channel with the largest bandwidth (lowest index on ties), the
  same choice in every brigade since they all read the same config;
- every brigade keeps to ``bandwidth / team size`` bytes per step, so the team never overruns the channel;
- a report says what the sender perceived *this* step, burning buildings first, then buildings whose state
  changed (each change is repeated for `REPEAT_CHANGES` steps, since any one message may be lost), then the
  other buildings it sees (so mates need not search them), as long as the budget lasts;
- a heard sighting replaces what the hearer knows only if it is newer (`WorldModel.merge_report`);
- the subscription is re-sent until the brigade hears its channel (a subscription that arrived late is
  lost without notice), and again whenever the channel has been silent for `RESUBSCRIBE_AFTER` steps.

The payload (`encode_report` / `decode_report`) is a compact varint record built with the protocol's wire
helpers:

    version (1 byte, `VERSION`)
    position area id, x / 100, y / 100 (mm / 100 = 10 cm), water, search-target building, fire target,
        mode (the tactics' `Status.mode`, an index into `MODES`) (varints; 0 = none or unknown)
    number of building entries (varint), then per entry, sorted by id:
        id − previous id (varint; the first one absolute), a byte ``fieryness | 0x10 if a temperature
        follows``, and the temperature (varint) if flagged
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

from protocol import messages as m
from protocol._wire import read_varint, varint
from protocol.errors import DecodeError
from protocol.urn import BUILDING_TYPES, EntityURN, PropertyURN

log = logging.getLogger(__name__)

VERSION = 2
#: What a brigade says it is doing (`agent.tactics.Status.mode`), by its index on the wire; 0: not said.
#: Mates divide fires, stagger refills and keep a lookout by these, as the brigades of a shared team do.
MODES = ("", "fight", "approach", "verify", "patrol", "refill", "rest", "wet")
_MODE_CODE = {name: i for i, name in enumerate(MODES) if name}
#: Steps a changed building state is repeated in our reports (a message may be dropped or emptied).
REPEAT_CHANGES = 3
#: Steps of silence on our channel after which we subscribe again.
RESUBSCRIBE_AFTER = 20
_HAS_TEMPERATURE = 0x10
_FIERYNESS_MASK = 0x0F
_BUILDINGS = frozenset(int(t) for t in BUILDING_TYPES)
_FIERYNESS, _TEMPERATURE = int(PropertyURN.FIERYNESS), int(PropertyURN.TEMPERATURE)
_FIRE_BRIGADE = int(EntityURN.FIRE_BRIGADE)


class RadioError(DecodeError):
    """A radio payload that is not one of our fire reports (malformed, truncated, another version)."""


# ------------------------------------------------------------------------------------------- payload


@dataclass(frozen=True)
class Sighting:
    building: int
    fieryness: int
    temperature: int | None = None


@dataclass(frozen=True)
class FireReport:
    """What one brigade says in one step: where it is, its tank, its intentions, what it sees."""

    position: int = 0
    x: int = 0  # mm, rounded to 10 cm on the wire
    y: int = 0
    water: int = 0
    search: int = 0  # building it walks toward to look at, 0 none
    target: int = 0  # building it fights, 0 none
    sightings: tuple[Sighting, ...] = ()
    mode: str = ""  # one of `MODES`: fight, approach, verify, patrol, refill, rest, wet ("" not said)


def _header(r: FireReport) -> bytes:
    return b"".join((bytes((VERSION,)), varint(max(0, r.position)), varint(max(0, r.x) // 100),
                     varint(max(0, r.y) // 100), varint(max(0, r.water)), varint(max(0, r.search)),
                     varint(max(0, r.target)), varint(_MODE_CODE.get(r.mode, 0))))


def _varint_len(v: int) -> int:
    return max(1, (int(v).bit_length() + 6) // 7)


def _entry(previous: int, s: Sighting) -> bytes:
    flag = int(s.fieryness) & _FIERYNESS_MASK
    if s.temperature is not None and s.temperature > 0:
        return varint(s.building - previous) + bytes((flag | _HAS_TEMPERATURE,)) + varint(int(s.temperature))
    return varint(s.building - previous) + bytes((flag,))


def encode_report(report: FireReport) -> bytes:
    """The wire bytes of `report` (sightings written in id order; negative values are not representable)."""
    sightings = sorted(report.sightings, key=lambda s: s.building)
    out = [_header(report), varint(len(sightings))]
    previous = 0
    for s in sightings:
        if s.building < previous or s.building <= 0:
            raise ValueError(f"building ids must be positive and distinct, got {s.building}")
        out.append(_entry(previous, s))
        previous = s.building
    return b"".join(out)


def decode_report(data: bytes) -> FireReport:
    """The report in `data`; raises `RadioError` for anything else (a mate's truncated or foreign bytes)."""
    buf = bytes(data)
    end = len(buf)
    if end == 0 or buf[0] != VERSION:
        raise RadioError(f"not a version-{VERSION} fire report ({end} bytes)")
    try:
        pos = 1
        fields = []
        for _ in range(7):
            v, pos = read_varint(buf, pos, end)
            fields.append(v)
        count, pos = read_varint(buf, pos, end)
        if count > end:  # every entry takes at least 2 bytes: a count beyond the size is garbage
            raise RadioError(f"report claims {count} sightings in {end} bytes")
        sightings = []
        building = 0
        for _ in range(count):
            delta, pos = read_varint(buf, pos, end)
            if pos >= end:
                raise RadioError("sighting truncated")
            flag = buf[pos]
            pos += 1
            temperature = None
            if flag & _HAS_TEMPERATURE:
                temperature, pos = read_varint(buf, pos, end)
            building += delta
            sightings.append(Sighting(building, flag & _FIERYNESS_MASK, temperature))
    except DecodeError as exc:
        raise RadioError(f"fire report: {exc}") from None
    if pos != end:
        raise RadioError(f"{end - pos} bytes after the fire report")
    position, x, y, water, search, target, mode = fields
    if mode >= len(MODES):
        raise RadioError(f"fire report: unknown mode {mode}")
    return FireReport(position=position, x=x * 100, y=y * 100, water=water, search=search, target=target,
                      mode=MODES[mode], sightings=tuple(sightings))


# ------------------------------------------------------------------------------------------- channel


@dataclass(frozen=True)
class Channel:
    index: int
    bandwidth: int  # bytes per step, all senders together


def team_channel(config: Mapping[str, str]) -> Channel | None:
    """The radio channel the whole team uses, from the agent config; None if the map has no radio for us."""

    def integer(key: str, default: int = 0) -> int:
        try:
            return int(str(config.get(key, default)).strip())
        except ValueError:
            return default

    if integer("comms.channels.max.platoon", 0) < 1:
        return None
    best: Channel | None = None
    for i in range(integer("comms.channels.count", 0)):
        if str(config.get(f"comms.channels.{i}.type", "")).strip() != "radio":
            continue
        c = Channel(i, integer(f"comms.channels.{i}.bandwidth", 0))
        if c.bandwidth > 0 and (best is None or c.bandwidth > best.bandwidth):
            best = c
    return best


# ------------------------------------------------------------------------------------------- radio


@dataclass
class RadioStats:
    sent: int = 0
    bytes_sent: int = 0
    heard: int = 0  # reports of mates folded in
    empty: int = 0  # emptied by the channel's noise
    malformed: int = 0
    sightings_applied: int = 0

    def to_json(self) -> dict[str, int]:
        return dict(self.__dict__)


class Radio:
    """One brigade's radio link: the commands to send each step, and what it heard folded into its world."""

    def __init__(self, agent_id: int, world: Any, channel: Channel, team_size: int) -> None:
        self.id = int(agent_id)
        self.world = world
        self.channel = channel
        self.budget = max(8, channel.bandwidth // max(1, team_size))
        self.stats = RadioStats()
        self._subscribed_heard = False
        self._last_heard = -1
        self._last_subscribe = -1
        self._told: dict[int, int] = {}  # building -> fieryness we last reported
        self._repeat: dict[int, int] = {}  # building -> steps its change is still repeated
        self._quiet_turn: dict[int, int] = {}  # building -> step we last reported it while quiet
        #: mate id -> (step, its report): the newest report of each mate (its targets, for the tactics)
        self.mates: dict[int, tuple[int, FireReport]] = {}

    @staticmethod
    def for_world(agent_id: int, world: Any) -> Radio | None:
        """A radio for a brigade of `world`'s team, or None when the kernel config offers no radio channel."""
        channel = team_channel(world.config.raw)
        if channel is None:
            return None
        return Radio(agent_id, world, channel, len(world.fire_brigade_ids()))

    # ----- hearing

    def hear(self, sense: Any) -> int:
        """Fold the mates' reports in this KASense's hearing into our world; returns the sightings applied."""
        applied = 0
        in_view = {c.id for c in sense.updates.changes if c.urn == _FIRE_BRIGADE}
        for msg in sense.hearing:
            if not isinstance(msg, m.AKSpeak) or msg.channel != self.channel.index:
                continue  # voice chatter of civilians, other channels
            self._last_heard = int(sense.time)
            self._subscribed_heard = True
            if msg.agent_id == self.id:
                continue
            if not msg.message:
                self.stats.empty += 1
                continue
            try:
                report = decode_report(msg.message)
            except RadioError as exc:
                self.stats.malformed += 1
                log.debug("brigade %d: unreadable radio message from %d: %s", self.id, msg.agent_id, exc)
                continue
            self.stats.heard += 1
            applied += self._apply(int(msg.agent_id), int(msg.time), report, msg.agent_id in in_view)
        self.stats.sightings_applied += applied
        return applied

    def _apply(self, mate: int, time: int, report: FireReport, seen_now: bool) -> int:
        w = self.world
        previous = self.mates.get(mate)
        if previous is not None and previous[0] > time:
            return 0  # an older report arriving late: keep the newer one
        self.mates[mate] = (time, report)
        P = PropertyURN
        props: list[tuple[int, bool, Any]] = [(int(P.WATER_QUANTITY), True, report.water)]
        if report.position and not seen_now:  # our own eyes are newer than its report of last step
            props += [(int(P.POSITION), True, report.position), (int(P.X), True, report.x),
                      (int(P.Y), True, report.y)]
        w.merge_change(mate, _FIRE_BRIGADE, props)
        if report.search:
            w.search_claims[mate] = report.search
        else:
            w.search_claims.pop(mate, None)
        if report.target:
            w.fire_claims[mate] = report.target
        else:
            w.fire_claims.pop(mate, None)
        if report.mode:
            w.mode_claims[mate] = report.mode
        else:
            w.mode_claims.pop(mate, None)
        return sum(w.merge_report(s.building, s.fieryness, s.temperature, time) for s in report.sightings)

    # ----- speaking

    def commands(self, time: int, sense: Any, search: int | None, target: int | None,
                 mode: str | None = None) -> list[Any]:
        """The subscription (while needed) and this step's report, to send after the step's action."""
        if time < self.world.config.ignore_until:
            return []
        out: list[Any] = []
        silent = self._last_heard < 0 or time - self._last_heard > RESUBSCRIBE_AFTER
        if not self._subscribed_heard or (silent and time - self._last_subscribe > RESUBSCRIBE_AFTER):
            out.append(m.AKSubscribe(agent_id=self.id, time=time, channels=(self.channel.index,)))
            self._last_subscribe = time
            if silent:
                self._subscribed_heard = False
        payload = self.report_bytes(time, sense, search, target, mode)
        out.append(m.AKSpeak(agent_id=self.id, time=time, channel=self.channel.index, message=payload))
        self.stats.sent += 1
        self.stats.bytes_sent += len(payload)
        return out

    def _seen(self, sense: Any) -> dict[int, tuple[int, int | None]]:
        seen: dict[int, tuple[int, int | None]] = {}
        for c in sense.updates.changes:
            if c.urn not in _BUILDINGS:
                continue
            f = t = None
            for p in c.properties:
                if p.urn == _FIERYNESS and p.defined:
                    f = int(p.value)
                elif p.urn == _TEMPERATURE and p.defined:
                    t = int(p.value)
            if f is not None:
                seen[int(c.id)] = (f, t)
        return seen

    def report_bytes(self, time: int, sense: Any, search: int | None, target: int | None,
                     mode: str | None = None) -> bytes:
        """Our report for this step, cut to the per-brigade budget (most important sightings first)."""
        w = self.world
        me = w.entity(self.id)
        g = (lambda _p, d=None: d) if me is None else me.get
        P = PropertyURN
        head = FireReport(position=int(g(P.POSITION, 0) or 0), x=int(g(P.X, 0) or 0), y=int(g(P.Y, 0) or 0),
                          water=int(g(P.WATER_QUANTITY, 0) or 0), search=int(search or 0), target=int(target or 0),
                          mode=mode or "")
        seen = self._seen(sense)
        for b, (f, _t) in seen.items():
            if self._told.get(b) != f:
                self._repeat[b] = REPEAT_CHANGES
        burning = [b for b, (f, _t) in seen.items() if 1 <= f <= 3]
        changed = [b for b in seen if b in self._repeat and not 1 <= seen[b][0] <= 3]
        quiet = sorted((b for b in seen if b not in self._repeat and not 1 <= seen[b][0] <= 3),
                       key=lambda b: (self._quiet_turn.get(b, -1), b))
        # Hottest fires first when even they do not all fit.
        burning.sort(key=lambda b: (-(seen[b][1] or 0), b))
        header = _header(head)
        size = len(header) + 2  # the count's varint: 2 bytes covers any budget we use
        chosen: list[Sighting] = []
        for b in (*burning, *changed, *quiet):
            f, t = seen[b]
            # An absolute id costs at least its delta: an upper bound of the entry's size.
            cost = _varint_len(b) + 1 + (_varint_len(t) if t else 0)
            if size + cost > self.budget:
                continue
            size += cost
            chosen.append(Sighting(b, f, t))
        for s in chosen:
            self._told[s.building] = s.fieryness
            left = self._repeat.get(s.building)
            if left is not None:
                if left <= 1:
                    del self._repeat[s.building]
                else:
                    self._repeat[s.building] = left - 1
            if not 1 <= s.fieryness <= 3:
                self._quiet_turn[s.building] = time
        chosen.sort(key=lambda s: s.building)
        out = [header, varint(len(chosen))]
        previous = 0
        for s in chosen:
            out.append(_entry(previous, s))
            previous = s.building
        return b"".join(out)


def heard_reports(hearing: Iterable[Any], channel: int) -> list[tuple[int, int, FireReport]]:
    """(sender, send time, report) of every readable fire report on `channel` in a KASense's hearing."""
    out = []
    for msg in hearing:
        if isinstance(msg, m.AKSpeak) and msg.channel == channel and msg.message:
            try:
                out.append((int(msg.agent_id), int(msg.time), decode_report(msg.message)))
            except RadioError:
                continue
    return out
