"""Read the kernel's game log (`kernel.logname` ending in .xz) and recompute the legacy score's terms.

The kernel logs only the total score. Its game log holds the whole world at the start and every step's
changes, so replaying it gives the building ratio B and the civilians' HP at each step, from which
sim_lite's score functions (the one place the score rule lives) give both terms.

It also holds, per step, the commands the kernel kept (`missed_steps`): a brigade-step with no command
there is one whose command did not reach the kernel within the think time.

Format (rcrs-server `rescuecore2.log.StreamLogWriter`, protobuf v2 log): an LZMA ("alone") stream of
records, each a 4-byte big-endian length and one `LogProto`, whose oneof field 2 holds the initial
entities (`InitialConditionsLogProto.entities`, field 1, repeated `EntityProto`), field 3 a step's
commands (`CommandsLogProto`: time = 1, commands = 2, repeated `MessageProto`, as kept after the kernel's
command filters), field 4 one agent's perception (`PerceptionLogProto`: time = 1, entityID = 2, ...),
field 5 the kernel's config (`ConfigLogProto`: config = 1, a `ConfigProto`) and field 6 a step's
`UpdatesLogProto` (time = 1, changes = 2, a `ChangeSetProto`). Each step t logs the perceptions of t, then
the commands of t, then the updates of t.
"""

from __future__ import annotations

import lzma
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from google.protobuf.message import DecodeError as ProtobufDecodeError

from protocol import decode_changeset, decode_entities, iter_fields, read_varint, schema
from protocol.errors import DecodeError
from protocol.urn import BUILDING_TYPES, ComponentURN, EntityURN, PropertyURN
from sim_lite.score import Score, Scorer, civilian_score
from tools.kernel.errors import KernelRunError

_INITIAL_CONDITIONS = 2
_COMMANDS = 3
_PERCEPTION = 4
_CONFIG = 5
_UPDATE = 6
_AGENT_ID = int(ComponentURN.AGENT_ID)
_TIME = int(ComponentURN.TIME)


@dataclass(frozen=True)
class StepScore:
    time: int
    score: Score
    burning: int  # buildings with fieryness 1-3
    extinguished: int  # buildings with fieryness 4-7 (put out: water-damaged or damaged but not burnt out)
    burnt_out: int


def _decompress(path: Path) -> bytes:
    """As much of the stream as is there: a log cut short by a killed kernel still gives its first steps."""
    dec = lzma.LZMADecompressor(format=lzma.FORMAT_ALONE)
    try:
        return dec.decompress(path.read_bytes())
    except FileNotFoundError:
        raise KernelRunError(f"game log not found: {path}") from None
    except lzma.LZMAError as exc:
        raise KernelRunError(f"{path} is not an rcrs-server .xz game log: {exc}") from None


def records(path: Path) -> Iterator[tuple[int, bytes]]:
    """(LogProto field number, record payload) for each complete record."""
    data = _decompress(path)
    pos = 0
    while pos + 4 <= len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        if pos + 4 + n > len(data):
            return  # truncated last record
        rec = data[pos + 4:pos + 4 + n]
        pos += 4 + n
        try:
            for number, _wt, s, e in iter_fields(rec, 0, len(rec)):
                yield number, rec[s:e]
        except DecodeError as exc:
            raise KernelRunError(f"{path}: malformed log record at byte {pos}: {exc}") from None


@dataclass
class InitialWorld:
    """The game log's initial conditions: every entity, and the scored buildings with their start state."""

    entities: list[Any]
    index: dict[int, int]  # building id -> position in the arrays below
    fieryness: np.ndarray
    scorer: Scorer


def initial_world(payload: bytes) -> InitialWorld:
    """Decode an initial-conditions record: the buildings the score counts (those with a total area)."""
    protos = [schema.EntityProto.FromString(payload[s:e])
              for f, _wt, s, e in iter_fields(payload, 0, len(payload)) if f == 1]
    entities = decode_entities(protos)
    buildings = [e for e in entities if e.urn in BUILDING_TYPES
                 and e.value(PropertyURN.BUILDING_AREA_TOTAL) is not None]
    area = np.array([int(b.value(PropertyURN.BUILDING_AREA_TOTAL)) for b in buildings], dtype=np.float64)
    importance = np.array([int(b.value(PropertyURN.IMPORTANCE, 1)) for b in buildings], dtype=np.float64)
    return InitialWorld(entities, {b.id: i for i, b in enumerate(buildings)},
                        np.array([int(b.value(PropertyURN.FIERYNESS, 0)) for b in buildings], dtype=np.int64),
                        Scorer(area, importance))


def update_record(payload: bytes) -> tuple[int, Any]:
    """An update record's step and its change set (None when the record holds none)."""
    time, changes = 0, None
    for f, _wt, s, e in iter_fields(payload, 0, len(payload)):
        if f == 1:
            time = read_varint(payload, s, e)[0]
        elif f == 2:
            changes = decode_changeset(schema.ChangeSetProto.FromString(payload[s:e]))
    return time, changes


def replay_scores(path: Path) -> list[StepScore]:
    """The legacy score and its terms after every step of the logged run."""
    fieryness: np.ndarray | None = None
    index: dict[int, int] = {}
    hp: dict[int, int] = {}
    scorer: Scorer | None = None
    out: list[StepScore] = []
    for number, payload in records(path):
        if number == _INITIAL_CONDITIONS:
            world = initial_world(payload)
            index, fieryness, scorer = world.index, world.fieryness, world.scorer
            hp = {e.id: int(e.value(PropertyURN.HP, 10000)) for e in world.entities if e.urn == EntityURN.CIVILIAN}
        elif number == _UPDATE and fieryness is not None and scorer is not None:
            time, changes = update_record(payload)
            if changes is not None:
                for c in changes.changes:
                    if c.id in index:
                        v = c.value(PropertyURN.FIERYNESS)
                        if v is not None:
                            fieryness[index[c.id]] = int(v)
                    elif c.urn == EntityURN.CIVILIAN:
                        v = c.value(PropertyURN.HP)
                        if v is not None:
                            hp[c.id] = int(v)
            score = civilian_score(np.array(list(hp.values()), dtype=np.int64), scorer.building_ratio(fieryness))
            out.append(StepScore(int(time), score, int(np.count_nonzero((fieryness >= 1) & (fieryness <= 3))),
                                 int(np.count_nonzero((fieryness >= 4) & (fieryness <= 7))),
                                 int(np.count_nonzero(fieryness == 8))))
    if fieryness is None:
        raise KernelRunError(f"{path} holds no initial world (not a complete rcrs-server game log?)")
    return out


# --------------------------------------------------------------------------------------------- missed steps


@dataclass(frozen=True)
class MissedSteps:
    """Which brigade-steps had no command in the kernel's command log.

    A brigade-step (brigade b, step t) counts when the kernel perceived for b at t (b was connected), t is at
    or after ``kernel.agents.ignoreuntil`` (earlier commands are all dropped) and b was neither dead nor buried
    (the kernel drops those brigades' actions by rule, not by lateness). It is missed when the commands the
    kernel kept for t hold none from b: the command arrived after the think time, or never.
    """

    think_time_ms: int | None
    ignore_until: int
    brigade_steps: int
    missed: dict[int, list[int]]  # brigade id -> the steps it missed (every counted brigade has an entry)
    steps_by_brigade: dict[int, int]  # brigade id -> its counted brigade-steps

    @property
    def total(self) -> int:
        return sum(len(v) for v in self.missed.values())

    @property
    def fraction(self) -> float:
        return self.total / self.brigade_steps if self.brigade_steps else 0.0

    def to_json(self) -> dict:
        return {"think_time_ms": self.think_time_ms, "ignore_until": self.ignore_until,
                "brigade_steps": self.brigade_steps, "missed": self.total,
                "per_brigade": {str(b): {"steps": self.steps_by_brigade[b], "missed": len(v), "missed_at": v}
                                for b, v in sorted(self.missed.items())}}


def _config(payload: bytes) -> dict[str, str]:
    for f, _wt, s, e in iter_fields(payload, 0, len(payload)):
        if f == 1:
            return dict(schema.ConfigProto.FromString(payload[s:e]).data)
    return {}


def _time_and(payload: bytes, second: int) -> tuple[int, list[tuple[int, int]]]:
    """(field 1 as a varint, spans of every `second` field)."""
    time, spans = 0, []
    for f, _wt, s, e in iter_fields(payload, 0, len(payload)):
        if f == 1:
            time = read_varint(payload, s, e)[0]
        elif f == second:
            spans.append((s, e))
    return int(time), spans


def missed_steps(path: Path) -> MissedSteps:
    """Count, per brigade, the steps whose command did not reach the kernel in time (see `MissedSteps`)."""
    try:
        return _missed_steps(path)
    except (ProtobufDecodeError, DecodeError) as exc:
        raise KernelRunError(f"{path}: malformed log record: {exc}") from None


def _missed_steps(path: Path) -> MissedSteps:
    config: dict[str, str] = {}
    brigades: set[int] = set()
    excused: set[int] = set()  # brigades dead or buried in the world the kernel filters against
    perceived: set[int] = set()  # brigades perceived at the current step
    missed: dict[int, list[int]] = {}
    counted: dict[int, int] = {}
    hp: dict[int, int] = {}
    buried: dict[int, int] = {}
    seen_world = False
    for number, payload in records(path):
        if number == _CONFIG:
            config = _config(payload)
        elif number == _INITIAL_CONDITIONS:
            seen_world = True
            protos = [schema.EntityProto.FromString(payload[s:e])
                      for f, _wt, s, e in iter_fields(payload, 0, len(payload)) if f == 1]
            for ent in decode_entities(protos):
                if ent.urn == EntityURN.FIRE_BRIGADE:
                    brigades.add(ent.id)
                    hp[ent.id] = int(ent.value(PropertyURN.HP, 10000))
                    buried[ent.id] = int(ent.value(PropertyURN.BURIEDNESS, 0))
            excused = {b for b in brigades if hp[b] <= 0 or buried[b] > 0}
        elif number == _PERCEPTION:
            time, _ = _time_and(payload, 0)
            agent = next((read_varint(payload, s, e)[0] for f, _wt, s, e in iter_fields(payload, 0, len(payload))
                          if f == 2), None)
            if agent in brigades:
                perceived.add(int(agent))
        elif number == _COMMANDS:
            time, spans = _time_and(payload, 2)
            senders = set()
            for s, e in spans:  # only who sent it and for which step (the kernel kept only Time == t)
                components = schema.MessageProto.FromString(payload[s:e]).components
                agent, stamp = components.get(_AGENT_ID), components.get(_TIME)
                if agent is not None and stamp is not None and stamp.intValue == time:
                    senders.add(int(agent.entityID))
            ignore_until = int(config.get("kernel.agents.ignoreuntil", "0") or 0)
            if time >= ignore_until:
                for b in sorted(perceived - excused):
                    counted[b] = counted.get(b, 0) + 1
                    mine = missed.setdefault(b, [])
                    if b not in senders:
                        mine.append(time)
            perceived = set()
        elif number == _UPDATE:
            _, spans = _time_and(payload, 2)
            for s, e in spans:
                for c in schema.ChangeSetProto.FromString(payload[s:e]).changes:
                    if c.entityID not in brigades:
                        continue
                    for p in c.properties:  # HP and buriedness are plain ints (intValue)
                        if p.urn == PropertyURN.HP and p.defined:
                            hp[c.entityID] = int(p.intValue)
                        elif p.urn == PropertyURN.BURIEDNESS and p.defined:
                            buried[c.entityID] = int(p.intValue)
            excused = {b for b in brigades if hp[b] <= 0 or buried[b] > 0}
    if not seen_world:
        raise KernelRunError(f"{path} holds no initial world (not a complete rcrs-server game log?)")
    think = config.get("kernel.agents.think-time")
    return MissedSteps(think_time_ms=int(think) if think and think.isdigit() else None,
                       ignore_until=int(config.get("kernel.agents.ignoreuntil", "0") or 0),
                       brigade_steps=sum(counted.values()), missed=missed, steps_by_brigade=counted)


def trim_for_missed_steps(src: Path, dst: Path) -> Path:
    """A small copy of a game log holding only what `missed_steps` reads, to keep a run's evidence (test data).

    Kept: the config's think time and ignoreuntil, the fire brigades of the initial world (HP, buriedness),
    each perception's time and agent, each kept command's type, sender and time, and the brigades' HP and
    buriedness updates. Written at the wire level: the project's schema holds the live protocol only.
    """
    from protocol._wire import length_delimited, varint

    keep_config = ("kernel.agents.think-time", "kernel.agents.ignoreuntil")
    vital = (PropertyURN.HP, PropertyURN.BURIEDNESS)
    brigades: set[int] = set()
    out = bytearray()

    def field(number: int, body: bytes) -> bytes:
        return length_delimited(varint(number << 3 | 2), body)

    def only_vital(entity: object) -> None:
        props = [p for p in entity.properties if p.urn in vital]
        del entity.properties[:]
        entity.properties.extend(props)

    for number, payload in records(src):
        parts = list(iter_fields(payload, 0, len(payload)))
        if number == _CONFIG:
            body = b""
            for f, _wt, s, e in parts:
                if f == 1:
                    cfg = schema.ConfigProto.FromString(payload[s:e])
                    for key in [k for k in cfg.data if k not in keep_config]:
                        del cfg.data[key]
                    body += field(1, cfg.SerializeToString())
        elif number == _INITIAL_CONDITIONS:
            body = b""
            for f, _wt, s, e in parts:
                ent = schema.EntityProto.FromString(payload[s:e])
                if f == 1 and ent.urn == EntityURN.FIRE_BRIGADE:
                    brigades.add(ent.entityID)
                    only_vital(ent)
                    body += field(1, ent.SerializeToString())
        elif number == _PERCEPTION:
            body = b"".join(payload[s0:e] for f, _wt, s0, e in _spans_with_tags(payload) if f in (1, 2))
        elif number == _COMMANDS:
            body = b"".join(payload[s0:e] for f, _wt, s0, e in _spans_with_tags(payload) if f == 1)
            for f, _wt, s, e in parts:
                if f == 2:
                    cmd = schema.MessageProto.FromString(payload[s:e])
                    for key in [k for k in cmd.components if k not in (_AGENT_ID, _TIME)]:
                        del cmd.components[key]
                    body += field(2, cmd.SerializeToString())
        elif number == _UPDATE:
            body = b"".join(payload[s0:e] for f, _wt, s0, e in _spans_with_tags(payload) if f == 1)
            for f, _wt, s, e in parts:
                if f == 2:
                    cs = schema.ChangeSetProto.FromString(payload[s:e])
                    kept = [c for c in cs.changes if c.entityID in brigades]
                    for c in kept:
                        only_vital(c)
                    small = schema.ChangeSetProto()
                    small.changes.extend(kept)
                    body += field(2, small.SerializeToString())
        else:
            body = payload
        rec = field(number, body)
        out += len(rec).to_bytes(4, "big") + rec
    dst.write_bytes(lzma.compress(bytes(out), format=lzma.FORMAT_ALONE))
    return dst


def _spans_with_tags(buf: bytes) -> Iterator[tuple[int, int, int, int]]:
    """Like `iter_fields`, but each span starts at the field's tag: the field's bytes as they stand."""
    pos = 0
    for number, wt, _start, e in iter_fields(buf, 0, len(buf)):
        yield number, wt, pos, e
        pos = e

# --------------------------------------------------------------------------------------------- whole game

_COMMAND = 3
_PERCEPTION = 4
_CONFIG = 5
_INFLAMMABLE = frozenset((int(EntityURN.BUILDING), int(EntityURN.GAS_STATION)))
_BURNING = (1, 2, 3)


@dataclass
class GameLog:
    """Everything a game log says about the fire brigades' run, as arrays indexed by step.

    Row t of a per-step array is the true world at the end of step t (row 0: the initial world). The
    perception of step t (`seen[t]`) is what each brigade's KASense of step t held: the world at the end of
    t−1. The commands of step t (`actions[t]`, `speaks[t]`) act on that world. (The log writes, per step,
    the perceptions, then the commands as the kernel kept them, then the updates.)
    """

    config: dict[str, str]
    building_ids: np.ndarray  # int64, sorted
    building_urn: np.ndarray  # int64 entity type codes
    building_xy: np.ndarray  # (n, 2) float, mm
    building_area: np.ndarray  # total floor area, m²
    floors: np.ndarray
    inflammable: np.ndarray  # bool
    outlines: list[np.ndarray]  # each building's apexes (k, 2), mm
    initial_ignition: frozenset[int]  # building ids the scenario sets on fire
    area_xy: dict[int, tuple[float, float]]  # centre of every road and building
    refuge_ids: tuple[int, ...]
    hydrant_ids: tuple[int, ...]
    gas_station_ids: tuple[int, ...]
    brigade_ids: tuple[int, ...]
    fieryness: np.ndarray  # (T+1, n) int64
    temperature: np.ndarray  # (T+1, n) int64
    water: np.ndarray  # (T+1, k) int64, k = brigades
    position: np.ndarray  # (T+1, k) int64 area ids (0: unknown)
    brigade_xy: np.ndarray  # (T+1, k, 2) float
    hp: np.ndarray  # (T+1, k)
    buriedness: np.ndarray  # (T+1, k)
    ignition_flags: list[tuple[int, int]]  # (step of the update that set IGNITION, building id)
    seen: list[dict[int, dict[int, int]]]  # [t][brigade id] -> {building index: perceived fieryness}
    heard: np.ndarray  # (T+1, k) messages each brigade heard in its perception of step t
    hearing: list[dict[int, list[tuple[int, int, int]]]]  # [t][brigade] -> (sender, channel, bytes) heard
    actions: list[dict[int, Any]]  # [t][brigade id] -> the action command the kernel kept
    speaks: list[dict[int, list[Any]]]  # [t][brigade id] -> AKSpeak/AKSay/AKTell/AKSubscribe kept

    @property
    def steps(self) -> int:
        return self.fieryness.shape[0] - 1

    def index_of(self, building_id: int) -> int | None:
        i = int(np.searchsorted(self.building_ids, building_id))
        return i if i < len(self.building_ids) and self.building_ids[i] == building_id else None

    def config_int(self, key: str, default: int) -> int:
        try:
            return int(str(self.config.get(key, default)).strip())
        except ValueError:
            return default


def _time_of(payload: bytes) -> int:
    for f, _wt, s, e in iter_fields(payload, 0, len(payload)):
        if f == 1:
            return read_varint(payload, s, e)[0]
    return 0


def read_game(path: Path) -> GameLog:
    """Decode a whole game log. Raises `KernelRunError` naming the file for anything that is not one."""
    from protocol import messages as m

    path = Path(path)
    config: dict[str, str] = {}
    entities = None
    step_updates: list[tuple[int, Any]] = []
    perceptions: list[tuple[int, int, bytes]] = []
    commands: list[tuple[int, list[bytes]]] = []
    try:
        for number, payload in records(path):
            if number == _INITIAL_CONDITIONS:
                protos = [schema.EntityProto.FromString(payload[s:e])
                          for f, _wt, s, e in iter_fields(payload, 0, len(payload)) if f == 1]
                entities = decode_entities(protos)
            elif number == _CONFIG:
                for f, _wt, s, e in iter_fields(payload, 0, len(payload)):
                    if f == 1:
                        config = dict(schema.ConfigProto.FromString(payload[s:e]).data)
            elif number == _UPDATE:
                time, changes = 0, None
                for f, _wt, s, e in iter_fields(payload, 0, len(payload)):
                    if f == 1:
                        time = read_varint(payload, s, e)[0]
                    elif f == 2:
                        changes = decode_changeset(schema.ChangeSetProto.FromString(payload[s:e]))
                step_updates.append((int(time), changes))
            elif number == _PERCEPTION:
                time, agent = 0, 0
                for f, _wt, s, e in iter_fields(payload, 0, len(payload)):
                    if f == 1:
                        time = read_varint(payload, s, e)[0]
                    elif f == 2:
                        agent = read_varint(payload, s, e)[0]
                perceptions.append((int(time), int(agent), payload))
            elif number == _COMMAND:
                cmds = [payload[s:e] for f, _wt, s, e in iter_fields(payload, 0, len(payload)) if f == 2]
                commands.append((_time_of(payload), cmds))
    except DecodeError as exc:
        raise KernelRunError(f"{path}: malformed log record: {exc}") from None
    if entities is None:
        raise KernelRunError(f"{path} holds no initial world (not a complete rcrs-server game log?)")
    if not step_updates:
        raise KernelRunError(f"{path} holds no step: the run never started")

    P = PropertyURN
    buildings = sorted((e for e in entities if e.urn in BUILDING_TYPES), key=lambda e: e.id)
    ids = np.array([b.id for b in buildings], dtype=np.int64)
    index = {int(b): i for i, b in enumerate(ids.tolist())}
    brigades = sorted(e.id for e in entities if e.urn == EntityURN.FIRE_BRIGADE)
    bindex = {b: k for k, b in enumerate(brigades)}
    area_xy = {int(e.id): (float(e.value(P.X, 0)), float(e.value(P.Y, 0))) for e in entities
               if e.value(P.EDGES) is not None}
    outlines = [np.array([(ed[0], ed[1]) for ed in (b.value(P.EDGES) or ())], dtype=np.float64).reshape(-1, 2)
                for b in buildings]
    steps = max(t for t, _ in step_updates)
    n, k = len(ids), len(brigades)
    fier = np.zeros((steps + 1, n), dtype=np.int64)
    temp = np.zeros((steps + 1, n), dtype=np.int64)
    water = np.zeros((steps + 1, k), dtype=np.int64)
    pos = np.zeros((steps + 1, k), dtype=np.int64)
    bxy = np.zeros((steps + 1, k, 2), dtype=np.float64)
    hp = np.zeros((steps + 1, k), dtype=np.int64)
    buried = np.zeros((steps + 1, k), dtype=np.int64)
    for i, b in enumerate(buildings):
        fier[0, i] = int(b.value(P.FIERYNESS, 0) or 0)
        temp[0, i] = int(b.value(P.TEMPERATURE, 0) or 0)
    for e in entities:
        j = bindex.get(e.id)
        if j is not None:
            water[0, j] = int(e.value(P.WATER_QUANTITY, 0) or 0)
            pos[0, j] = int(e.value(P.POSITION, 0) or 0)
            bxy[0, j] = (float(e.value(P.X, 0) or 0), float(e.value(P.Y, 0) or 0))
            hp[0, j] = int(e.value(P.HP, 10000) or 0)
            buried[0, j] = int(e.value(P.BURIEDNESS, 0) or 0)
    flags: list[tuple[int, int]] = []
    by_time = dict(step_updates)
    for t in range(1, steps + 1):
        for arr in (fier, temp, water, pos, bxy, hp, buried):
            arr[t] = arr[t - 1]
        changes = by_time.get(t)
        if changes is None:
            continue
        for c in changes.changes:
            i = index.get(c.id)
            if i is not None:
                for p in c.properties:
                    if not p.defined:
                        continue
                    if p.urn == P.FIERYNESS:
                        fier[t, i] = int(p.value)
                    elif p.urn == P.TEMPERATURE:
                        temp[t, i] = int(p.value)
                    elif p.urn == P.IGNITION and p.value:
                        flags.append((t, int(c.id)))
                continue
            j = bindex.get(c.id)
            if j is None:
                continue
            for p in c.properties:
                if not p.defined:
                    continue
                if p.urn == P.WATER_QUANTITY:
                    water[t, j] = int(p.value)
                elif p.urn == P.POSITION:
                    pos[t, j] = int(p.value)
                elif p.urn == P.X:
                    bxy[t, j, 0] = float(p.value)
                elif p.urn == P.Y:
                    bxy[t, j, 1] = float(p.value)
                elif p.urn == P.HP:
                    hp[t, j] = int(p.value)
                elif p.urn == P.BURIEDNESS:
                    buried[t, j] = int(p.value)

    seen: list[dict[int, dict[int, int]]] = [{} for _ in range(steps + 2)]
    heard = np.zeros((steps + 2, k), dtype=np.int64)
    hearing: list[dict[int, list[tuple[int, int, int]]]] = [{} for _ in range(steps + 2)]
    for time, agent, payload in perceptions:
        j = bindex.get(agent)
        if j is None or time > steps + 1:
            continue  # a civilian's perception
        got: dict[int, int] = {}
        for f, _wt, s, e in iter_fields(payload, 0, len(payload)):
            if f == 3:
                cs = decode_changeset(schema.ChangeSetProto.FromString(payload[s:e]))
                for c in cs.changes:
                    i = index.get(c.id)
                    if i is not None:
                        v = c.value(P.FIERYNESS)
                        if v is not None:
                            got[i] = int(v)
            elif f == 4:
                heard[time, j] += 1
                try:
                    said = m.decode_message(payload[s:e])
                except DecodeError:
                    continue
                if isinstance(said, m.AKSpeak):
                    hearing[time].setdefault(agent, []).append((int(said.agent_id), int(said.channel),
                                                                len(said.message)))
        seen[time][agent] = got

    actions: list[dict[int, Any]] = [{} for _ in range(steps + 2)]
    speaks: list[dict[int, list[Any]]] = [{} for _ in range(steps + 2)]
    talk = (m.AKSpeak, m.AKSay, m.AKTell, m.AKSubscribe)
    for time, cmds in commands:
        if time > steps + 1:
            continue
        for raw in cmds:
            try:
                msg = m.decode_message(raw)
            except DecodeError as exc:
                raise KernelRunError(f"{path}: malformed command at step {time}: {exc}") from None
            agent = int(getattr(msg, "agent_id", 0))
            if agent not in bindex:
                continue
            if isinstance(msg, talk):
                speaks[time].setdefault(agent, []).append(msg)
            else:
                actions[time][agent] = msg

    urn = np.array([b.urn for b in buildings], dtype=np.int64)
    return GameLog(
        config=config, building_ids=ids, building_urn=urn,
        building_xy=np.array([area_xy.get(int(b), (0.0, 0.0)) for b in ids.tolist()],
                             dtype=np.float64).reshape(-1, 2),
        building_area=np.array([int(b.value(P.BUILDING_AREA_TOTAL, 0) or 0) for b in buildings],
                               dtype=np.float64) / 1.0,
        floors=np.array([int(b.value(P.FLOORS, 1) or 1) for b in buildings], dtype=np.int64),
        inflammable=np.isin(urn, list(_INFLAMMABLE)),
        outlines=outlines,
        initial_ignition=frozenset(int(b.id) for b in buildings if b.value(P.IGNITION)),
        area_xy=area_xy,
        refuge_ids=tuple(int(b.id) for b in buildings if b.urn == EntityURN.REFUGE),
        hydrant_ids=tuple(sorted(int(e.id) for e in entities if e.urn == EntityURN.HYDRANT)),
        gas_station_ids=tuple(int(b.id) for b in buildings if b.urn == EntityURN.GAS_STATION),
        brigade_ids=tuple(brigades),
        fieryness=fier, temperature=temp, water=water, position=pos, brigade_xy=bxy, hp=hp,
        buriedness=buried, ignition_flags=flags, seen=seen, heard=heard, hearing=hearing, actions=actions,
        speaks=speaks,
    )
