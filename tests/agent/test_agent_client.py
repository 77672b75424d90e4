"""The client ends cleanly on EOF, reset, stall, garbage and refusal, with a reason and an exit code."""

from __future__ import annotations

import asyncio
import socket
import struct

import fb_worlds as worlds

from agent.client import EXIT_CODES, run_brigades
from agent.decision.strategies import make_strategy
from protocol import messages as m
from protocol.entities import ChangeSet
from protocol.framing import FrameDecoder, encode_frame


def frame(msg) -> bytes:
    return encode_frame(m.encode_message(msg))


async def fake_kernel(script):
    """Serve `script(reader, writer, connect)` to each connection; `connect` is the decoded AKConnect."""

    async def handle(reader, writer):
        dec = FrameDecoder()
        first = []
        while not first:
            data = await reader.read(1 << 16)
            if not data:
                return
            first = dec.feed(data)
        try:
            await script(reader, writer, m.decode_message(first[0]))
        finally:
            writer.close()

    server = await asyncio.start_server(handle, "127.0.0.1", 0)
    return server, server.sockets[0].getsockname()[1]


def ok_for(connect) -> m.KAConnectOK:
    return m.KAConnectOK(request_id=connect.request_id, agent_id=worlds.BRIGADE,
                         entities=tuple(worlds.strip_entities()), config=worlds.config())


def sense(t: int) -> m.KASense:
    return m.KASense(agent_id=worlds.BRIGADE, time=t, updates=ChangeSet())


async def run_against(script, **kwargs):
    server, port = await fake_kernel(script)
    async with server:
        kwargs.setdefault("stall_timeout", 2.0)
        kwargs.setdefault("connect_timeout", 2.0)
        return await run_brigades("127.0.0.1", port, 1, make_strategy("extinguish_nearest_to_me"), **kwargs)


def test_eof_mid_run_ends_cleanly():
    async def script(reader, writer, connect):
        writer.write(frame(ok_for(connect)))
        await reader.read(1 << 16)  # the acknowledge
        for t in (1, 2, 3):
            writer.write(frame(sense(t)))
        await writer.drain()
        await reader.read(1 << 16)  # the step-3 command
        # then close without Shutdown

    s = asyncio.run(run_against(script))
    assert s.brigades[0].end_reason == "eof" and s.exit_code == EXIT_CODES["eof"] == 0
    assert s.brigades[0].steps == 1 and s.brigades[0].commands == {"Move": 1}  # no fire known: search
    assert "eof" in s.reason


def test_reset_socket_ends_with_reset():
    async def script(reader, writer, connect):
        writer.write(frame(ok_for(connect)))
        writer.write(frame(sense(1)))
        await writer.drain()
        await reader.read(1 << 16)
        sock = writer.get_extra_info("socket")
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        writer.transport.abort()  # RST instead of FIN

    s = asyncio.run(run_against(script))
    assert s.brigades[0].end_reason in ("reset", "eof")  # an RST can race the FIN on loopback
    assert s.exit_code == EXIT_CODES[s.brigades[0].end_reason]


def test_stalled_kernel_ends_with_stalled():
    async def script(reader, writer, connect):
        writer.write(frame(ok_for(connect)))
        writer.write(frame(sense(1)))
        await writer.drain()
        await asyncio.sleep(3)  # the test's stall (a fake kernel being slow, not synchronisation)

    s = asyncio.run(run_against(script, stall_timeout=0.3))
    assert s.brigades[0].end_reason == "stalled" and s.exit_code == EXIT_CODES["stalled"]
    assert "0.3" in s.reason


def test_no_first_sense_is_a_stall_too():
    async def script(reader, writer, connect):
        writer.write(frame(ok_for(connect)))
        await writer.drain()
        await asyncio.sleep(3)

    s = asyncio.run(run_against(script, first_sense_timeout=0.3))
    assert s.brigades[0].end_reason == "stalled"


def test_garbage_frame_is_a_protocol_error():
    async def script(reader, writer, connect):
        writer.write(frame(ok_for(connect)))
        writer.write(encode_frame(b"\xff\xff\xff"))
        await writer.drain()
        await asyncio.sleep(1)

    s = asyncio.run(run_against(script))
    assert s.brigades[0].end_reason == "protocol-error" and s.exit_code == EXIT_CODES["protocol-error"]


def test_refusal_and_unanswered_handshake():
    async def refuse(reader, writer, connect):
        writer.write(frame(m.KAConnectError(request_id=connect.request_id, reason="No more agents")))
        await writer.drain()

    s = asyncio.run(run_against(refuse))
    assert s.connected == 0 and s.refused == "No more agents" and s.exit_code == EXIT_CODES["refused"]

    async def mute(reader, writer, connect):
        await asyncio.sleep(2)

    s = asyncio.run(run_against(mute, connect_timeout=0.3))
    assert s.brigades[0].end_reason == "connect-failed" and s.exit_code == EXIT_CODES["connect-failed"]


def test_nobody_listening():
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    s = asyncio.run(run_brigades("127.0.0.1", port, 1, make_strategy("adf"), connect_timeout=1.0))
    assert s.exit_code == EXIT_CODES["connect-failed"] and "cannot connect" in s.reason


def test_handshake_and_commands_on_the_wire():
    seen = []

    async def script(reader, writer, connect):
        seen.append(connect)
        writer.write(frame(ok_for(connect)))
        dec = FrameDecoder()
        await writer.drain()
        for t in (1, 2, 3, 4):
            writer.write(frame(sense(t)))
            await writer.drain()
            if t >= 3:
                while len(seen) < t:  # ack + one command per step from 3
                    data = await reader.read(1 << 16)
                    seen.extend(m.decode_message(p) for p in dec.feed(data))
            elif t == 1:
                while len(seen) < 2:
                    data = await reader.read(1 << 16)
                    seen.extend(m.decode_message(p) for p in dec.feed(data))
        writer.write(frame(m.Shutdown()))
        await writer.drain()

    s = asyncio.run(run_against(script))
    assert s.exit_code == 0 and s.brigades[0].end_reason == "shutdown"
    connect, ack, c3, c4 = seen
    assert connect.version == 2 and connect.requested_entity_types == (4364,)
    assert ack.request_id == connect.request_id and ack.agent_id == worlds.BRIGADE
    assert [type(c).__name__ for c in (c3, c4)] == ["AKMove", "AKMove"]  # no fire known: search
    assert (c3.time, c4.time) == (3, 4) and c3.agent_id == worlds.BRIGADE


def test_a_failing_strategy_rests_instead_of_dropping_the_brigade(traces_dir):
    from tools.replay import RecordedRun, ReplayKernel

    class Broken:
        def choose(self, view, me):
            raise RuntimeError("bug")

    async def go():
        kernel = ReplayKernel(RecordedRun.load(traces_dir / "testfire-firebrigade-1.jsonl.gz"), think_time=5.0)
        async with kernel:
            s = await run_brigades("127.0.0.1", kernel.port, 1, Broken(), stall_timeout=10.0)
            return s, await kernel.wait(10.0)

    s, report = asyncio.run(go())
    assert report.ok and report.commands["AKRest"] > 0
    # The brigade plays on, but the run is not the policy's play: counted, named, and no clean exit.
    assert s.brigades[0].decision_errors > 0 and s.decision_errors == s.brigades[0].decision_errors
    assert s.exit_code == EXIT_CODES["decision-error"] and "decision error" in s.reason


def test_connect_ok_without_fire_config_is_reported():
    async def script(reader, writer, connect):
        ok = ok_for(connect)
        cfg = {k: v for k, v in ok.config.items() if k != "fire.tank.maximum"}
        from protocol.entities import Config

        writer.write(frame(m.KAConnectOK(request_id=ok.request_id, agent_id=ok.agent_id, entities=ok.entities,
                                         config=Config(cfg))))
        await writer.drain()
        await reader.read(1 << 16)

    s = asyncio.run(run_against(script))
    assert s.exit_code == EXIT_CODES["protocol-error"] and "fire.tank.maximum" in s.reason


def test_team_timing_separates_kernel_delivery_from_our_own_work():
    """`timing` measures from a step's first KASense: the spread is the kernel's delivery, the span ours."""
    from agent.client import _Team

    team = _Team(policy=None, say=lambda _m: None, mode="shared")
    for t, arrivals, sent in ((3, (1.000, 1.010), (1.020, 1.030)), (4, (2.000, 2.050), (2.055, 2.090))):
        for a in arrivals:
            team.sensed(t, a)
        for b, s in enumerate(sent):
            team.answered[(b, t)] = s
    tm = team.timing()
    assert tm["spread_max_ms"] == 50.0
    assert tm["span_max_ms"] == 90.0
    assert tm["span_p50_ms"] == 60.0  # median of 30 and 90
    # The late count runs from the last KASense: 2.090 - 2.050 is inside a 60 ms think time.
    assert team.late_steps(1, 60) == []
    assert team.late_steps(1, 30) == [4]
