"""The radio team: the fire-report payload, its trip through AKSpeak / KASense frames, and what mates learn."""

from __future__ import annotations

import fb_worlds as worlds
import pytest
from hypothesis import given
from hypothesis import strategies as st

from agent.brigade import Brigade
from agent.decision.strategies import make_strategy
from agent.radio import (
    MODES,
    REPEAT_CHANGES,
    RESUBSCRIBE_AFTER,
    VERSION,
    Channel,
    FireReport,
    Radio,
    RadioError,
    Sighting,
    decode_report,
    encode_report,
    heard_reports,
    team_channel,
)
from agent.world import WorldModel
from protocol import messages as m
from protocol.entities import ChangeSet, EntityChange, Property
from protocol.trace import TO_AGENT, TO_KERNEL, TraceWriter
from protocol.tracecheck import check_trace
from protocol.urn import EntityURN as E
from protocol.urn import PropertyURN as P

TEST_COMMS = {  # maps/test config/comms.cfg as the kernel passes it in the agent config
    "comms.channels.count": "4", "comms.channels.max.platoon": "1", "comms.channels.max.centre": "2",
    "comms.channels.0.type": "voice", "comms.channels.0.range": "30000", "comms.channels.0.messages.size": "256",
    "comms.channels.0.messages.max": "1",
    **{f"comms.channels.{i}.type": "radio" for i in (1, 2, 3)},
    **{f"comms.channels.{i}.bandwidth": "1024" for i in (1, 2, 3)},
}

ids = st.integers(min_value=1, max_value=2**31 - 1)
sightings = st.lists(st.tuples(ids, st.integers(0, 8), st.none() | st.integers(1, 10**6)),
                     unique_by=lambda s: s[0], max_size=40)


@given(position=st.integers(0, 2**31 - 1), x=st.integers(0, 10**9), y=st.integers(0, 10**9),
       water=st.integers(0, 10**6), search=st.integers(0, 2**31 - 1), target=st.integers(0, 2**31 - 1),
       seen=sightings, mode=st.sampled_from(MODES))
def test_payload_round_trips(position, x, y, water, search, target, seen, mode):
    report = FireReport(position, x, y, water, search, target, tuple(Sighting(*s) for s in seen), mode)
    back = decode_report(encode_report(report))
    assert (back.position, back.water, back.search, back.target, back.mode) == (position, water, search, target,
                                                                                 mode)
    assert (back.x, back.y) == (x // 100 * 100, y // 100 * 100)  # 10 cm on the wire
    assert back.sightings == tuple(sorted(report.sightings, key=lambda s: s.building))


def test_payload_is_compact():
    report = FireReport(274, 125920, 89000, 15000, 0, 905,
                        (Sighting(905, 2, 612), Sighting(906, 0), Sighting(950, 5)), "fight")
    data = encode_report(report)
    assert data[0] == VERSION
    # header 1 + 2 + 2 + 2 + 2 + 1 + 2 + 1, count 1, entries (2 + 1 + 2) + (1 + 1) + (1 + 1): 23 bytes
    assert len(data) == 13 + 1 + 9


@pytest.mark.parametrize("data", [b"", b"\x02", bytes((VERSION,)) + b"\x80", bytes((VERSION, 0, 0, 0, 0, 0, 0, 5, 1)),
                                  encode_report(FireReport(sightings=(Sighting(5, 1),))) + b"\x00",
                                  bytes((VERSION, 0, 0, 0, 0, 0, 0, 0, 100)),
                                  bytes((VERSION, 0, 0, 0, 0, 0, 0, len(MODES), 0)),  # no such mode
                                  encode_report(FireReport(sightings=(Sighting(5, 1, 300),)))[:-1]])
def test_malformed_payloads_are_refused(data):
    with pytest.raises(RadioError):
        decode_report(data)


def test_reports_round_trip_through_speak_and_hearing_frames(tmp_path):
    """AKSpeak out, KASense hearing back in, written as a trace: every frame re-encodes byte for byte."""
    report = FireReport(1, 5000, 5000, 12000, 106, 101, (Sighting(101, 3, 845), Sighting(106, 0)))
    speak = m.AKSpeak(agent_id=worlds.OTHER_BRIGADE, time=7, channel=1, message=encode_report(report))
    sense = m.KASense(agent_id=worlds.BRIGADE, time=8, updates=ChangeSet(),
                      hearing=(speak, m.AKSpeak(agent_id=5, time=7, channel=0, message=b"Help!"),
                               m.AKSpeak(agent_id=6, time=7, channel=1, message=b"")))
    path = tmp_path / "radio.jsonl.gz"
    with TraceWriter(path, map="strip", client="test", kernel="test", recorded="2026-12-17T00:00:00Z") as w:
        w.write_frame(TO_KERNEL, speak.frame(), 0.0)
        w.write_frame(TO_AGENT, sense.frame(), 0.1)
    check = check_trace(path)
    assert check.ok and check.byte_identical == check.frames == 2
    decoded = m.decode_message(sense.encode())
    assert heard_reports(decoded.hearing, 1) == [(worlds.OTHER_BRIGADE, 7, report)]  # voice and empties skipped


def test_team_channel_from_the_comms_config():
    assert team_channel(TEST_COMMS) == Channel(1, 1024)
    assert team_channel({**TEST_COMMS, "comms.channels.3.bandwidth": "4096"}) == Channel(3, 4096)
    assert team_channel({**TEST_COMMS, "comms.channels.max.platoon": "0"}) is None
    assert team_channel({k: v for k, v in TEST_COMMS.items() if ".type" not in k or ".0." in k}) is None


# ------------------------------------------------------------------------------------------- two brigades


def _world(me: int) -> WorldModel:
    ents = worlds.strip_entities()
    ents.append(worlds.brigade(worlds.OTHER_BRIGADE, 6, (55000, 5000), 15000))
    w = WorldModel.from_entities(ents, worlds.config(**TEST_COMMS))
    return w


def _sense(agent: int, time: int, buildings: dict[int, tuple[int, int]], hearing=(), humans=()) -> m.KASense:
    changes = [EntityChange(E.BUILDING, b, (Property.of(P.FIERYNESS, f), Property.of(P.TEMPERATURE, t)))
               for b, (f, t) in buildings.items()]
    changes += [EntityChange(E.FIRE_BRIGADE, h, (Property.of(P.POSITION, 2),)) for h in humans]
    return m.KASense(agent_id=agent, time=time, updates=ChangeSet(tuple(changes)), hearing=tuple(hearing))


def test_a_mate_learns_a_fire_it_cannot_see():
    wa, wb = _world(worlds.BRIGADE), _world(worlds.OTHER_BRIGADE)
    ra, rb = Radio.for_world(worlds.BRIGADE, wa), Radio.for_world(worlds.OTHER_BRIGADE, wb)
    assert ra.channel == Channel(1, 1024) and ra.budget == 512  # two brigades share the channel
    sense = _sense(worlds.BRIGADE, 5, {101: (2, 400)})
    wa.merge_sense(sense)
    out = ra.commands(5, sense, search=None, target=101)
    assert [type(c) for c in out] == [m.AKSubscribe, m.AKSpeak] and out[0].channels == (1,)
    # Heard by B in its KASense of step 6, after its own perception (which does not show 101).
    heard = _sense(worlds.OTHER_BRIGADE, 6, {106: (0, 0)}, hearing=[out[1]])
    wb.merge_sense(heard)
    assert rb.hear(heard) == 1
    i = wb.static.index_of[101]
    assert (wb.fieryness[i], wb.temperature[i], wb.last_seen[i]) == (2, 400.0, 5)
    assert wb.water_of(worlds.BRIGADE) == 15000 and wb.position_of(worlds.BRIGADE) == 1
    assert rb.mates[worlds.BRIGADE][1].target == 101
    assert wb.fire_claims == {worlds.BRIGADE: 101}  # the tactics divide fires by what mates say they fight
    # An older report never overwrites what B saw itself later.
    own = _sense(worlds.OTHER_BRIGADE, 7, {101: (5, 80)})
    wb.merge_sense(own)
    assert rb.hear(_sense(worlds.OTHER_BRIGADE, 7, {}, hearing=[out[1]])) == 0
    assert wb.fieryness[i] == 5 and wb.last_seen[i] == 7


def test_search_claims_and_positions_come_over_the_radio():
    wa, wb = _world(worlds.BRIGADE), _world(worlds.OTHER_BRIGADE)
    ra, rb = Radio.for_world(worlds.BRIGADE, wa), Radio.for_world(worlds.OTHER_BRIGADE, wb)
    s = _sense(worlds.BRIGADE, 4, {})
    speak = ra.commands(4, s, search=106, target=None)[-1]
    rb.hear(_sense(worlds.OTHER_BRIGADE, 5, {}, hearing=[speak]))
    assert wb.search_claims == {worlds.BRIGADE: 106}
    # B sees A itself (on road 2) in the step it hears A's report of last step (road 1): its own eyes win.
    speak = ra.commands(5, _sense(worlds.BRIGADE, 5, {}), search=None, target=None)[-1]
    own = _sense(worlds.OTHER_BRIGADE, 6, {}, hearing=[speak], humans=[worlds.BRIGADE])
    wb.merge_sense(own)
    rb.hear(own)
    assert worlds.BRIGADE not in wb.search_claims  # A stopped searching
    assert worlds.BRIGADE not in wb.fire_claims  # ... and fights nothing
    assert wb.position_of(worlds.BRIGADE) == 2
    # Not in view: the report moves A back where it says it is.
    rb.hear(_sense(worlds.OTHER_BRIGADE, 7, {}, hearing=[speak]))
    assert wb.position_of(worlds.BRIGADE) == 1 and wb.xy_of(worlds.BRIGADE) == (5000.0, 5000.0)


def test_a_mates_mode_comes_over_the_radio_onto_the_board():
    """Mates divide fires, stagger refills and keep a lookout by what each says it does."""
    wa, wb = _world(worlds.BRIGADE), _world(worlds.OTHER_BRIGADE)
    ra, rb = Radio.for_world(worlds.BRIGADE, wa), Radio.for_world(worlds.OTHER_BRIGADE, wb)
    team = [worlds.BRIGADE, worlds.OTHER_BRIGADE]
    listener = Brigade(worlds.OTHER_BRIGADE, wb, make_strategy("extinguish_nearest_to_me"), team=team)
    for t, mode in ((4, "refill"), (5, "patrol")):
        speak = ra.commands(t, _sense(worlds.BRIGADE, t, {}), search=None, target=None, mode=mode)[-1]
        rb.hear(_sense(worlds.OTHER_BRIGADE, t + 1, {}, hearing=[speak]))
        assert wb.mode_claims == {worlds.BRIGADE: mode}
        assert listener._board(t + 1).status[worlds.BRIGADE].mode == mode
    speak = ra.commands(6, _sense(worlds.BRIGADE, 6, {}), search=None, target=None)[-1]  # says nothing
    rb.hear(_sense(worlds.OTHER_BRIGADE, 7, {}, hearing=[speak]))
    assert wb.mode_claims == {}


def test_report_keeps_to_the_budget_fires_first_and_repeats_changes():
    w = _world(worlds.BRIGADE)
    r = Radio(worlds.BRIGADE, w, Channel(1, 1024), team_size=64)  # 16 bytes each
    seen = {101: (0, 0), 106: (3, 900), 200: (0, 0), 300: (1, 100)}
    sense = _sense(worlds.BRIGADE, 3, seen)
    w.merge_sense(sense)
    data = r.report_bytes(3, sense, None, None)
    assert len(data) <= r.budget
    got = decode_report(data).sightings
    assert [s.building for s in got][:1] and {s.building for s in got} >= {106}  # the hottest fire first
    # A building that went out is repeated REPEAT_CHANGES times, then only when there is room.
    r = Radio(worlds.BRIGADE, w, Channel(1, 1024), team_size=1)
    for t in range(3, 3 + REPEAT_CHANGES + 2):
        r.report_bytes(t, _sense(worlds.BRIGADE, t, {101: (2, 300)}), None, None)
    changed = [decode_report(r.report_bytes(t, _sense(worlds.BRIGADE, t, {101: (5, 50)}), None, None))
               for t in range(10, 10 + REPEAT_CHANGES)]
    assert all(rep.sightings == (Sighting(101, 5, 50),) for rep in changed)
    assert 101 not in r._repeat


def test_subscription_is_resent_until_the_channel_is_heard():
    w = _world(worlds.BRIGADE)
    r = Radio.for_world(worlds.BRIGADE, w)
    assert r.commands(2, _sense(worlds.BRIGADE, 2, {}), None, None) == []  # before ignoreuntil: nothing
    first = r.commands(3, _sense(worlds.BRIGADE, 3, {}), None, None)
    again = r.commands(4, _sense(worlds.BRIGADE, 4, {}), None, None)
    assert isinstance(first[0], m.AKSubscribe) and isinstance(again[0], m.AKSubscribe)
    r.hear(_sense(worlds.BRIGADE, 5, {}, hearing=[first[-1]]))  # we hear ourselves: subscribed
    assert [type(c) for c in r.commands(5, _sense(worlds.BRIGADE, 5, {}), None, None)] == [m.AKSpeak]
    t = 5 + RESUBSCRIBE_AFTER + 2  # then silence for longer than RESUBSCRIBE_AFTER
    assert isinstance(r.commands(t, _sense(worlds.BRIGADE, t, {}), None, None)[0], m.AKSubscribe)


# ------------------------------------------------------------------------------------------- through the client


def _two_brigade_run(cfg, team_mode: str, talks: bool) -> dict[int, list]:
    """Brigade 900 sees building 106 burning at step 3; 901 (next to 106) sees nothing. At step 4 each hears
    what both said at step 3, as the kernel would route it. Returns each brigade's commands of step 4."""
    import asyncio

    from agent.client import run_brigades
    from agent.decision.strategies import make_strategy
    from protocol.framing import FrameDecoder, encode_frame

    ents = tuple(worlds.strip_entities()) + (worlds.brigade(worlds.OTHER_BRIGADE, 6, (55000, 5000), 15000),)
    free = [worlds.BRIGADE, worlds.OTHER_BRIGADE]
    said: dict[int, list] = {}
    got: dict[int, list] = {}

    async def main() -> None:
        step3 = asyncio.Event()

        async def handle(reader, writer):
            dec = FrameDecoder()
            pending: list = []

            async def receive():
                while not pending:
                    data = await reader.read(1 << 16)
                    if not data:
                        raise EOFError
                    pending.extend(m.decode_message(p) for p in dec.feed(data))
                return pending.pop(0)

            async def commands_of(t):
                """The step's commands up to its action, and its report (sent after the action) if any."""
                out = []
                while not any(isinstance(c, m.ACTION_COMMANDS) and c.time == t for c in out) or \
                        (talks and not any(isinstance(c, m.AKSpeak) and c.time == t for c in out)):
                    out.append(await receive())
                return out

            try:
                connect = await receive()
                me = free.pop(0)
                writer.write(encode_frame(m.KAConnectOK(request_id=connect.request_id, agent_id=me,
                                                        entities=ents, config=cfg).encode()))
                await receive()  # AKAcknowledge
                fire = (EntityChange(E.BUILDING, 106, (Property.of(P.FIERYNESS, 2),
                                                       Property.of(P.TEMPERATURE, 500))),)
                updates = ChangeSet(fire if me == worlds.BRIGADE else ())
                writer.write(encode_frame(m.KASense(agent_id=me, time=3, updates=updates).encode()))
                said[me] = [c for c in await commands_of(3) if isinstance(c, m.AKSpeak)]
                if len(said) == 2:
                    step3.set()
                await step3.wait()
                hearing = tuple(s for v in said.values() for s in v)
                writer.write(encode_frame(m.KASense(agent_id=me, time=4, updates=ChangeSet(),
                                                    hearing=hearing).encode()))
                got[me] = await commands_of(4)
                writer.write(encode_frame(m.Shutdown().encode()))
                await writer.drain()
            finally:
                writer.close()

        server = await asyncio.start_server(handle, "127.0.0.1", 0)
        async with server:
            await run_brigades("127.0.0.1", server.sockets[0].getsockname()[1], 2,
                               make_strategy("extinguish_nearest_to_me"), stall_timeout=5.0, team_mode=team_mode)

    asyncio.run(main())
    return got


def test_radio_team_sends_a_mate_to_a_fire_it_cannot_see():
    got = _two_brigade_run(worlds.config(**TEST_COMMS), "radio", talks=True)
    (action,) = [c for c in got[worlds.OTHER_BRIGADE] if isinstance(c, m.ACTION_COMMANDS)]
    assert isinstance(action, m.AKExtinguish) and action.target == 106  # heard, and 106 is within its reach
    speak = [c for c in got[worlds.OTHER_BRIGADE] if isinstance(c, m.AKSpeak)]
    assert len(speak) == 1 and speak[0].channel == 1 and speak[0].time == 4


def test_without_a_radio_channel_the_mate_never_learns_of_the_fire():
    got = _two_brigade_run(worlds.config(), "radio", talks=False)
    assert not any(isinstance(c, (m.AKSpeak, m.AKExtinguish)) for c in got[worlds.OTHER_BRIGADE])


def test_shared_team_knows_it_through_the_common_world():
    got = _two_brigade_run(worlds.config(), "shared", talks=False)
    action = got[worlds.OTHER_BRIGADE][-1]
    assert isinstance(action, m.AKExtinguish) and action.target == 106
