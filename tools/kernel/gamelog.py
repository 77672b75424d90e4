"""Read the kernel's game log (`kernel.logname` ending in .xz) and recompute the legacy score's terms.

The kernel logs only the total score. Its game log holds the whole world at the start and every step's
changes, so replaying it gives the building ratio B and the civilians' HP at each step, from which
sim_lite's score functions (the one place the score rule lives) give both terms.

Format (rcrs-server `rescuecore2.log.StreamLogWriter`, protobuf v2 log): an LZMA ("alone") stream of
records, each a 4-byte big-endian length and one `LogProto`, whose oneof field 2 holds the initial
entities (`InitialConditionsLogProto.entities`, field 1, repeated `EntityProto`) and field 6 a step's
`UpdatesLogProto` (time = 1, changes = 2, a `ChangeSetProto`).
"""

from __future__ import annotations

import lzma
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from protocol import decode_changeset, decode_entities, iter_fields, read_varint, schema
from protocol.errors import DecodeError
from protocol.urn import BUILDING_TYPES, EntityURN, PropertyURN
from sim_lite.score import Score, Scorer, civilian_score
from tools.kernel.errors import KernelRunError

_INITIAL_CONDITIONS = 2
_UPDATE = 6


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


def replay_scores(path: Path) -> list[StepScore]:
    """The legacy score and its terms after every step of the logged run."""
    fieryness: np.ndarray | None = None
    index: dict[int, int] = {}
    hp: dict[int, int] = {}
    scorer: Scorer | None = None
    out: list[StepScore] = []
    for number, payload in records(path):
        if number == _INITIAL_CONDITIONS:
            protos = [schema.EntityProto.FromString(payload[s:e])
                      for f, _wt, s, e in iter_fields(payload, 0, len(payload)) if f == 1]
            entities = decode_entities(protos)
            buildings = [e for e in entities if e.urn in BUILDING_TYPES
                         and e.value(PropertyURN.BUILDING_AREA_TOTAL) is not None]
            index = {b.id: i for i, b in enumerate(buildings)}
            fieryness = np.array([int(b.value(PropertyURN.FIERYNESS, 0)) for b in buildings], dtype=np.int64)
            area = np.array([int(b.value(PropertyURN.BUILDING_AREA_TOTAL)) for b in buildings], dtype=np.float64)
            importance = np.array([int(b.value(PropertyURN.IMPORTANCE, 1)) for b in buildings], dtype=np.float64)
            scorer = Scorer(area, importance)
            hp = {e.id: int(e.value(PropertyURN.HP, 10000)) for e in entities if e.urn == EntityURN.CIVILIAN}
        elif number == _UPDATE and fieryness is not None and scorer is not None:
            time, changes = 0, None
            for f, _wt, s, e in iter_fields(payload, 0, len(payload)):
                if f == 1:
                    time = read_varint(payload, s, e)[0]
                elif f == 2:
                    changes = decode_changeset(schema.ChangeSetProto.FromString(payload[s:e]))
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
