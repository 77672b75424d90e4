"""Stopping a run (SIGTERM turned into KeyboardInterrupt, or cancelling the task) ends it cleanly: every brigade
task finished, every socket closed, no asyncio complaints."""

from __future__ import annotations

import asyncio
import signal
import sys

import fb_worlds as worlds

from agent.client import run_brigades
from agent.decision.strategies import make_strategy
from protocol import messages as m
from protocol.entities import ChangeSet
from protocol.framing import FrameDecoder, encode_frame

AGENT = """
import signal, sys
from agent.client import run_brigades_sync
from agent.decision.strategies import make_strategy

def interrupt(signum, frame):
    raise KeyboardInterrupt

signal.signal(signal.SIGTERM, interrupt)
try:
    run_brigades_sync("127.0.0.1", int(sys.argv[1]), "all", make_strategy("extinguish_nearest_to_me"),
                      stall_timeout=30)
except KeyboardInterrupt:
    print("interrupted")
"""
NOISE = ("Task was destroyed", "Event loop is closed", "unclosed", "never retrieved", "Traceback")
SLOTS = 2


class FloodingKernel:
    """Accepts SLOTS brigades, then sends each a KASense every millisecond; refuses any further one."""

    def __init__(self) -> None:
        self.commands = 0
        self.closed_by_agent = 0
        self.connections = 0
        self.pumps: list[asyncio.Task] = []

    async def handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        dec = FrameDecoder()

        def send(msg) -> None:
            writer.write(encode_frame(m.encode_message(msg)))

        async def pump(agent_id: int) -> None:
            t = 0
            while True:
                t += 1
                send(m.KASense(agent_id=agent_id, time=t, updates=ChangeSet()))
                await writer.drain()
                await asyncio.sleep(0.001)

        try:
            while data := await reader.read(1 << 16):
                for payload in dec.feed(data):
                    msg = m.decode_message(payload)
                    if isinstance(msg, m.AKConnect):
                        self.connections += 1
                        if self.connections > SLOTS:
                            send(m.KAConnectError(request_id=msg.request_id, reason="No more agents"))
                        else:
                            send(m.KAConnectOK(request_id=msg.request_id, agent_id=worlds.BRIGADE + msg.request_id,
                                               entities=tuple(worlds.strip_entities()), config=worlds.config()))
                    elif isinstance(msg, m.AKAcknowledge):
                        self.pumps.append(asyncio.create_task(pump(msg.agent_id)))
                    else:
                        self.commands += 1
                await writer.drain()
            self.closed_by_agent += 1
        except ConnectionError:
            self.closed_by_agent += 1
        finally:
            writer.close()

    def stop_pumps(self) -> None:
        for p in self.pumps:
            p.cancel()


def test_sigterm_stops_the_brigades_without_asyncio_noise():
    async def go():
        kernel = FloodingKernel()
        server = await asyncio.start_server(kernel.handle, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        async with server:
            agent = await asyncio.create_subprocess_exec(
                sys.executable, "-X", "dev", "-c", AGENT, str(port),
                stdout=asyncio.subprocess.PIPE, stderr=asyncio.subprocess.PIPE)
            for _ in range(400):  # both brigades playing, a few hundred commands answered
                if kernel.commands >= 200 and len(kernel.pumps) == SLOTS:
                    break
                await asyncio.sleep(0.025)
            agent.send_signal(signal.SIGTERM)
            out, err = await asyncio.wait_for(agent.communicate(), 30)
            kernel.stop_pumps()
            await asyncio.sleep(0.05)
        return kernel, agent.returncode, out.decode(), err.decode()

    kernel, rc, out, err = asyncio.run(go())
    assert kernel.commands >= 200 and kernel.connections == SLOTS + 1
    assert rc == 0 and out.strip() == "interrupted", err
    assert not [n for n in NOISE if n in err], err
    assert kernel.closed_by_agent == SLOTS + 1  # the refused socket too


def test_cancelling_the_run_leaves_no_task_and_no_open_socket():
    async def go():
        kernel = FloodingKernel()
        server = await asyncio.start_server(kernel.handle, "127.0.0.1", 0)
        port = server.sockets[0].getsockname()[1]
        async with server:
            run = asyncio.create_task(run_brigades("127.0.0.1", port, SLOTS,
                                                   make_strategy("extinguish_nearest_to_me"), stall_timeout=30))
            while kernel.commands < 50:
                await asyncio.sleep(0.01)
            run.cancel()
            try:
                await run
                cancelled = False
            except asyncio.CancelledError:
                cancelled = True
            left = {t for t in asyncio.all_tasks() if t is not asyncio.current_task()} - set(kernel.pumps)
            left = {t for t in left if not t.done()}
            await asyncio.sleep(0.05)  # the kernel side notices the closed sockets
            closed = kernel.closed_by_agent
            kernel.stop_pumps()
        return cancelled, left, closed

    cancelled, left, closed = asyncio.run(go())
    assert cancelled
    # No brigade task survives the cancel (the kernel's own connection handlers may still be finishing).
    assert not [t for t in left if "play" in repr(t.get_coro())], left
    assert closed == SLOTS
