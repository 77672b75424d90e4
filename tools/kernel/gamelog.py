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
