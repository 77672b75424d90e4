"""Splitting the score into its terms by replaying the kernel's game log."""

from __future__ import annotations

import json
import lzma
import math
from pathlib import Path

import pytest

from protocol._values import changeset_body, entity_bytes
from protocol._wire import length_delimited, varint
from protocol.entities import ChangeSet, Entity, EntityChange, Property
from protocol.urn import EntityURN, PropertyURN
from tools.kernel.errors import KernelRunError
from tools.kernel.gamelog import missed_steps, replay_scores

DATA = Path(__file__).parent / "data"


def test_replay_of_a_real_run_matches_the_kernels_score_every_step():
    """tests/kernel/data: a 300-step fire-era test-map run of rcrs-server and the scores its kernel logged."""
    kernel = json.loads((DATA / "test-fire-era-300.scores.json").read_text())["scores"]
    replayed = replay_scores(DATA / "test-fire-era-300.log.xz")
    assert [s.time for s in replayed] == list(range(1, 301))
    assert max(abs(s.score.legacy - k) for s, k in zip(replayed, kernel, strict=True)) < 1e-9
    last = replayed[-1]
    assert last.score.n_civilians == 5
    assert last.score.civilian_term * last.score.building_term == pytest.approx(kernel[-1])
    assert last.burnt_out > 0 and last.score.buildings < replayed[0].score.buildings  # fires did burn
    assert last.burning + last.extinguished + last.burnt_out <= 37


def _record(field: int, body: bytes) -> bytes:
    proto = length_delimited(varint(field << 3 | 2), body)
    return len(proto).to_bytes(4, "big") + proto


def _building(i: int, area: int, fieryness: int, importance: int = 1) -> Entity:
    return Entity(EntityURN.BUILDING, i, (Property.of(PropertyURN.BUILDING_AREA_TOTAL, area),
                                          Property.of(PropertyURN.FIERYNESS, fieryness),
                                          Property.of(PropertyURN.IMPORTANCE, importance)))


def _log(tmp_path: Path, updates: list[ChangeSet]) -> Path:
    world = (_building(1, 100, 0), _building(2, 300, 0, importance=2),
             Entity(EntityURN.CIVILIAN, 9, (Property.of(PropertyURN.HP, 10000),)),
             Entity(EntityURN.CIVILIAN, 8, (Property.of(PropertyURN.HP, 10000),)))
    data = _record(1, b"")  # start
    data += _record(2, b"".join(length_delimited(b"\x0a", entity_bytes(e)) for e in world))
    for t, cs in enumerate(updates, 1):
        data += _record(6, b"\x08" + varint(t) + length_delimited(b"\x12", changeset_body(cs)))
    path = tmp_path / "rescue.log.xz"
    path.write_bytes(lzma.compress(data, format=lzma.FORMAT_ALONE))
    return path


def test_terms_follow_fieryness_and_hp_changes(tmp_path):
    burn = ChangeSet((EntityChange(EntityURN.BUILDING, 2, (Property.of(PropertyURN.FIERYNESS, 3),)),))
    hurt = ChangeSet((EntityChange(EntityURN.CIVILIAN, 9, (Property.of(PropertyURN.HP, 0),)),
                      EntityChange(EntityURN.BUILDING, 2, (Property.of(PropertyURN.FIERYNESS, 8),)),
                      EntityChange(EntityURN.BUILDING, 1, (Property.of(PropertyURN.FIERYNESS, 4),))))
    steps = replay_scores(_log(tmp_path, [ChangeSet(), burn, hurt]))
    assert [s.time for s in steps] == [1, 2, 3]
    assert steps[0].score.legacy == pytest.approx(3.0)  # 2 alive + health 1, every building intact
    # Step 2: the 600-weight building is an inferno (factor 0): B = 100 / 700.
    assert steps[1].score.buildings == pytest.approx(100 / 700) and steps[1].burning == 1
    # Step 3: one civilian dead (A = 1, H = 0.5); building 1 water-damaged (0.9), building 2 burnt out.
    s = steps[2]
    assert s.score.alive == 1 and s.score.health == pytest.approx(0.5)
    assert s.score.buildings == pytest.approx(0.9 * 100 / 700)
    assert s.score.legacy == pytest.approx(1.5 * math.sqrt(0.9 * 100 / 700))
    assert (s.burning, s.extinguished, s.burnt_out) == (0, 1, 1)


def test_a_log_cut_short_still_gives_its_complete_steps(tmp_path):
    path = _log(tmp_path, [ChangeSet()] * 5)
    raw = lzma.decompress(path.read_bytes(), format=lzma.FORMAT_ALONE)
    path.write_bytes(lzma.compress(raw[:-3], format=lzma.FORMAT_ALONE))
    assert [s.time for s in replay_scores(path)] == [1, 2, 3, 4]
    # A kernel killed while writing: the compressed stream itself ends early.
    full = lzma.compress(raw, format=lzma.FORMAT_ALONE)
    path.write_bytes(full[: len(full) - 4])
    assert 1 <= len(replay_scores(path)) <= 5


def test_a_file_that_is_no_game_log_is_named(tmp_path):
    bad = tmp_path / "rescue.log.xz"
    bad.write_bytes(b"not lzma at all")
    with pytest.raises(KernelRunError, match="not an rcrs-server .xz game log"):
        replay_scores(bad)
    with pytest.raises(KernelRunError, match="not found"):
        replay_scores(tmp_path / "missing.log.xz")
    empty = tmp_path / "empty.log.xz"
    empty.write_bytes(lzma.compress(_record(1, b""), format=lzma.FORMAT_ALONE))
    with pytest.raises(KernelRunError, match="no initial world"):
        replay_scores(empty)


# ---------------------------------------------------------------------------------------- missed steps


def test_missed_steps_of_the_recorded_run_come_from_the_kernels_command_log():
    """The recorded test-map run: 4 brigades, think time 60 ms, steps 3-300 count (ignoreuntil 3)."""
    m = missed_steps(DATA / "test-fire-era-300.log.xz")
    assert (m.think_time_ms, m.ignore_until) == (60, 3)
    assert len(m.missed) == 4 and set(m.steps_by_brigade.values()) == {298}
    assert m.brigade_steps == 4 * 298
    # What that log holds: 23 brigade-steps had no command kept; all four brigades missed step 128.
    assert m.total == 23 and sorted(len(v) for v in m.missed.values()) == [2, 2, 8, 11]
    assert sum(128 in v for v in m.missed.values()) == 4
    assert all(3 <= t <= 300 for v in m.missed.values() for t in v)
    j = m.to_json()
    assert j["missed"] == 23 and j["brigade_steps"] == 1192
    assert sum(b["missed"] for b in j["per_brigade"].values()) == 23


def _command(agent: int, time: int) -> bytes:
    from protocol import messages as msg

    return msg.encode_message(msg.AKRest(agent_id=agent, time=time))


def _perception(time: int, agent: int) -> bytes:
    return _record(4, b"\x08" + varint(time) + b"\x10" + varint(agent))


def test_a_brigade_step_without_a_kept_command_is_missed_unless_dead_or_buried(tmp_path):
    def brigade(i: int) -> Entity:
        return Entity(EntityURN.FIRE_BRIGADE, i, (Property.of(PropertyURN.HP, 10000),
                                                  Property.of(PropertyURN.BURIEDNESS, 0)))

    config = length_delimited(b"\x0a", length_delimited(b"\x0a", length_delimited(b"\x0a", b"kernel.agents.ignoreuntil")
                                                         + length_delimited(b"\x12", b"2")))
    data = _record(1, b"") + _record(5, config)
    data += _record(2, b"".join(length_delimited(b"\x0a", entity_bytes(e)) for e in (brigade(7), brigade(8))))
    buried = ChangeSet((EntityChange(EntityURN.FIRE_BRIGADE, 8, (Property.of(PropertyURN.BURIEDNESS, 5),)),))
    # step: (commands kept, the step's updates)
    steps = {1: ([], ChangeSet()), 2: ([(7, 2), (8, 2)], ChangeSet()), 3: ([(8, 3), (7, 2)], buried),
             4: ([(7, 4)], ChangeSet())}
    for t, (commands, updates) in steps.items():
        data += _perception(t, 7) + _perception(t, 8)
        body = b"\x08" + varint(t) + b"".join(length_delimited(b"\x12", _command(a, when)) for a, when in commands)
        data += _record(3, body)
        data += _record(6, b"\x08" + varint(t) + length_delimited(b"\x12", changeset_body(updates)))
    path = tmp_path / "rescue.log.xz"
    path.write_bytes(lzma.compress(data, format=lzma.FORMAT_ALONE))
    m = missed_steps(path)
    assert m.ignore_until == 2
    # Step 1 is before ignoreuntil; at 3 brigade 7's only command carries time 2 (a late one); from step 4
    # brigade 8 is buried (its actions are dropped by rule, not missed).
    assert m.missed == {7: [3], 8: []}
    assert m.steps_by_brigade == {7: 3, 8: 2} and m.brigade_steps == 5 and m.fraction == pytest.approx(0.2)
