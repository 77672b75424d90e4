"""A replay kernel: serves the kernel side of a recorded fire-brigade trace and checks the agent's answers.

It listens on 127.0.0.1 and plays the recorded run to the first agent that connects: KAConnectOK (with the
agent's own request id) or KAConnectError, then every KASense, then Shutdown. It checks what comes back:

- handshake order: AKConnect first (version 2, fire brigade requested), AKAcknowledge echoing the request id
  and the agent id, nothing else before it;
- from ``kernel.agents.ignoreuntil`` on, exactly one action per step, stamped with that step's time, from our
  agent id; nothing at all before ``ignoreuntil`` (the kernel would discard it);
- every component present and decodable; an extinguish targets a Building-family entity of the world, within
  ``max-distance`` of the agent's recorded position, with 0 < water <= min(max-sum, recorded tank); a move's
  path is a chain of connected areas starting at (or next to) the agent's recorded position;
- after Shutdown the agent closes the connection.

Each deviation is reported with its step. The replay does not wait out the think time: the next KASense goes
out as soon as the step's action arrived (steps before ``ignoreuntil`` are served back to back), so a 300-step
trace replays in well under a second. Later connections get KAConnectError("No more agents"), as a real
kernel with one free slot would answer.
"""

from __future__ import annotations

import asyncio
import dataclasses
import logging
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agent.decision import rules
from agent.fireview import FireConfig
from protocol import messages as m
from protocol.errors import ProtocolError
from protocol.framing import FrameDecoder, encode_frame, split_frame
from protocol.urn import AREA_TYPES, BUILDING_TYPES, HUMAN_TYPES, EntityURN, PropertyURN

log = logging.getLogger(__name__)

P = PropertyURN
NO_MORE_AGENTS = "No more agents"
#: Actions a fire brigade may sensibly send (Rescue: FBs are the only rescuers in this server, §5.4).
FIRE_BRIGADE_ACTIONS = (m.AKRest, m.AKMove, m.AKExtinguish, m.AKRescue)
COMMUNICATION = (m.AKSubscribe, m.AKSpeak)


class ReplayError(Exception):
    """The trace cannot be replayed (not a fire-brigade kernel side, unreadable, ...)."""


# ------------------------------------------------------------------------------------------- the trace


def load_frames(path: str | Path) -> list[tuple[str, bytes]]:
    """(direction, frame bytes) of every complete frame in an rcrs-trace/1 file."""
    from protocol import trace

    try:
        return [(f.dir, f.data) for f in trace.read_trace(path).frames]
    except ProtocolError as exc:
        raise ReplayError(f"{path}: {exc}") from None


@dataclass
class RecordedRun:
    """The kernel side of one recorded connection."""

    name: str
    reply: m.KAConnectOK | m.KAConnectError
    senses: list[tuple[int, bytes]]  # (time, frame bytes as recorded)
    sense_changes: list[m.KASense]
    shutdown: bool

    @staticmethod
    def from_frames(name: str, frames: Iterable[tuple[str, bytes]]) -> RecordedRun:
        reply = None
        senses: list[tuple[int, bytes]] = []
        decoded: list[m.KASense] = []
        shutdown = False
        for direction, frame in frames:
            if direction != "to_agent":
                continue
            try:
                msg = m.decode_message(split_frame(frame))
            except ProtocolError as exc:
                raise ReplayError(f"{name}: undecodable kernel frame: {exc}") from None
            if isinstance(msg, (m.KAConnectOK, m.KAConnectError)) and reply is None:
                reply = msg
            elif isinstance(msg, m.KASense):
                senses.append((int(msg.time), frame))
                decoded.append(msg)
            elif isinstance(msg, m.Shutdown):
                shutdown = True
        if reply is None:
            raise ReplayError(f"{name}: no KAConnectOK or KAConnectError from the kernel in the trace")
        if isinstance(reply, m.KAConnectOK):
            if not any(e.id == reply.agent_id and e.urn == EntityURN.FIRE_BRIGADE for e in reply.entities):
                raise ReplayError(f"{name}: the recorded agent {reply.agent_id} is not a fire brigade")
        return RecordedRun(name, reply, senses, decoded, shutdown)

    @staticmethod
    def load(path: str | Path) -> RecordedRun:
        return RecordedRun.from_frames(Path(path).name, load_frames(path))


class _WorldFacts:
    """The few facts of the recorded world the checks need, derived independently of agent/world."""

    def __init__(self, ok: m.KAConnectOK) -> None:
        self.types: dict[int, int] = {}
        self.xy: dict[int, tuple[int, int]] = {}
        self.neighbours: dict[int, frozenset[int]] = {}
        for e in ok.entities:
            self.types[e.id] = e.urn
            x, y = e.value(P.X), e.value(P.Y)
            if x is not None and y is not None:
                self.xy[e.id] = (x, y)
            if e.urn in AREA_TYPES:
                edges = e.value(P.EDGES) or ()
                self.neighbours[e.id] = frozenset(ed.neighbour for ed in edges if ed.neighbour != 0)
        cfg = ok.config
        self.ignore_until = cfg.get_int("kernel.agents.ignoreuntil")
        self.think_time = cfg.get_int("kernel.agents.think-time") / 1000.0
        self.fire = FireConfig(max_distance=cfg.get_int("fire.extinguish.max-distance"),
                               max_water_per_step=cfg.get_int("fire.extinguish.max-sum"))
        self.agent = ok.agent_id
        me = next(e for e in ok.entities if e.id == ok.agent_id)
        self.position = me.value(P.POSITION)
        self.agent_xy = (me.value(P.X), me.value(P.Y))
        self.water = me.value(P.WATER_QUANTITY)

    def see(self, sense: m.KASense) -> None:
        """Track the agent's own recorded position and water (what our agent also sees)."""
        for c in sense.updates.changes:
            if c.id == self.agent:
                for p in c.properties:
                    if p.urn == P.POSITION:
                        self.position = p.value if p.defined else None
                    elif p.urn == P.X:
                        self.agent_xy = (p.value if p.defined else None, self.agent_xy[1])
                    elif p.urn == P.Y:
                        self.agent_xy = (self.agent_xy[0], p.value if p.defined else None)
                    elif p.urn == P.WATER_QUANTITY:
                        self.water = p.value if p.defined else None
            elif c.id not in self.types:
                self.types[c.id] = c.urn


# ------------------------------------------------------------------------------------------- report


@dataclass(frozen=True)
class Deviation:
    step: int | None  # None: the handshake or after the run
    kind: str
    detail: str

    def __str__(self) -> str:
        where = "handshake" if self.step is None else f"step {self.step}"
        return f"{where}: {self.kind}: {self.detail}"


@dataclass
class ReplayReport:
    trace: str
    outcome: str = "no-agent"  # completed | refused | agent-left | no-agent
    agent_id: int | None = None
    request_id: int | None = None
    steps_served: int = 0
    commands: Counter = field(default_factory=Counter)
    deviations: list[Deviation] = field(default_factory=list)
    extra_connections: int = 0

    @property
    def ok(self) -> bool:
        return not self.deviations

    def add(self, step: int | None, kind: str, detail: str) -> None:
        self.deviations.append(Deviation(step, kind, detail))

    def to_json(self) -> dict:
        return {
            "trace": self.trace, "outcome": self.outcome, "ok": self.ok, "agent_id": self.agent_id,
            "request_id": self.request_id, "steps_served": self.steps_served, "commands": dict(self.commands),
            "extra_connections": self.extra_connections,
            "deviations": [dataclasses.asdict(d) for d in self.deviations],
        }


# ------------------------------------------------------------------------------------------- kernel


_EOF = object()


class _Peer:
    """Frames in from one agent connection, decoded on a reader task into a queue."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        self.reader, self.writer = reader, writer
        self.queue: asyncio.Queue = asyncio.Queue()
        self.task = asyncio.create_task(self._read())

    async def _read(self) -> None:
        dec = FrameDecoder()
        try:
            while True:
                chunk = await self.reader.read(1 << 16)
                if not chunk:
                    dec.eof()
                    break
                for payload in dec.feed(chunk):
                    try:
                        self.queue.put_nowait(m.decode_message(payload))
                    except ProtocolError as exc:
                        self.queue.put_nowait(exc)
        except ProtocolError as exc:
            self.queue.put_nowait(exc)
        except (ConnectionError, OSError):
            pass
        self.queue.put_nowait(_EOF)

    async def next(self, timeout: float) -> Any:
        """The next message, a ProtocolError, `_EOF`, or None on timeout."""
        try:
            return await asyncio.wait_for(self.queue.get(), timeout)
        except TimeoutError:
            return None

    async def send(self, frame: bytes) -> bool:
        try:
            self.writer.write(frame)
            await self.writer.drain()
            return True
        except (ConnectionError, OSError):
            return False

    async def close(self) -> None:
        self.task.cancel()
        try:
            self.writer.close()
            await self.writer.wait_closed()
        except (ConnectionError, OSError):
            pass


class ReplayKernel:
    """Serve one recorded run on 127.0.0.1. ``port = await start()``, then ``report = await wait()``.

    `think_time` (s) is how long to wait for a step's action before reporting it missing (default: the
    recorded kernel's think time); `idle_timeout` bounds the wait for the agent's handshake and its close.
    """

    def __init__(self, run: RecordedRun, *, port: int = 0, think_time: float | None = None,
                 idle_timeout: float = 10.0) -> None:
        self.run = run
        self.requested_port = port
        self.think_time = think_time
        self.idle_timeout = idle_timeout
        self.report = ReplayReport(trace=run.name)
        self._server: asyncio.base_events.Server | None = None
        self._session_started = False
        self._done: asyncio.Future | None = None
        self.port: int | None = None

    async def start(self) -> int:
        self._done = asyncio.get_running_loop().create_future()
        self._server = await asyncio.start_server(self._handle, "127.0.0.1", self.requested_port)
        self.port = int(self._server.sockets[0].getsockname()[1])
        return self.port

    async def wait(self, timeout: float | None = None) -> ReplayReport:
        """The report, once the first agent's session ended."""
        assert self._done is not None, "start() first"
        await asyncio.wait_for(asyncio.shield(self._done), timeout)
        return self.report

    async def stop(self) -> None:
        if self._server is not None:
            self._server.close()
            await self._server.wait_closed()
            self._server = None

    async def __aenter__(self) -> ReplayKernel:
        await self.start()
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.stop()

    async def _handle(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        peer = _Peer(reader, writer)
        try:
            if self._session_started:
                await self._refuse_extra(peer)
                return
            self._session_started = True
            try:
                await self._session(peer)
            except Exception as exc:  # a bug in the checks must not hang the caller
                log.exception("replay session failed")
                self.report.add(None, "replay-error", f"{type(exc).__name__}: {exc}")
            finally:
                if self._done is not None and not self._done.done():
                    self._done.set_result(self.report)
        finally:
            await peer.close()

    async def _refuse_extra(self, peer: _Peer) -> None:
        self.report.extra_connections += 1
        while True:
            msg = await peer.next(self.idle_timeout)
            if not isinstance(msg, m.AKConnect):
                return
            err = m.KAConnectError(request_id=msg.request_id, reason=NO_MORE_AGENTS)
            if not await peer.send(encode_frame(m.encode_message(err))):
                return

    # ----- one agent session

    async def _session(self, peer: _Peer) -> None:
        rep = self.report
        first = await peer.next(self.idle_timeout)
        if not isinstance(first, m.AKConnect):
            rep.add(None, "handshake", f"expected AKConnect first, got {_describe(first)}")
            return
        rep.request_id = first.request_id
        if first.version != 2:
            rep.add(None, "handshake", f"AKConnect version {first.version}, the kernel protocol is 2")
        if EntityURN.FIRE_BRIGADE not in first.requested_entity_types:
            rep.add(None, "handshake", f"AKConnect requests {list(first.requested_entity_types)}, no fire brigade")
        reply = dataclasses.replace(self.run.reply, request_id=first.request_id)
        await peer.send(encode_frame(m.encode_message(reply)))
        if isinstance(reply, m.KAConnectError):
            rep.outcome = "refused"
            await self._expect_close(peer, None)
            return

        facts = _WorldFacts(reply)
        rep.agent_id = reply.agent_id
        ack = await peer.next(self.idle_timeout)
        if not isinstance(ack, m.AKAcknowledge):
            rep.add(None, "handshake", f"expected AKAcknowledge, got {_describe(ack)}")
            if ack is _EOF or ack is None:
                rep.outcome = "agent-left"
                return
        else:
            if ack.request_id != first.request_id:
                rep.add(None, "handshake", f"AKAcknowledge request id {ack.request_id}, expected {first.request_id}")
            if ack.agent_id != reply.agent_id:
                rep.add(None, "handshake", f"AKAcknowledge agent id {ack.agent_id}, expected {reply.agent_id}")

        think = self.think_time if self.think_time is not None else facts.think_time
        actions: Counter = Counter()  # step -> actions seen
        step = 0
        for (time, frame), sense in zip(self.run.senses, self.run.sense_changes, strict=True):
            step = time
            facts.see(sense)
            if not await peer.send(frame):
                rep.outcome = "agent-left"
                rep.add(step, "connection", "the agent closed the connection mid-run")
                return
            rep.steps_served += 1
            if time < facts.ignore_until:
                continue  # the agent should stay silent; anything it sends is checked as it arrives
            while actions[time] == 0:
                msg = await peer.next(think)
                if msg is None:
                    rep.add(time, "missing-action", f"no action for step {time} within {think:g} s")
                    break
                if msg is _EOF:
                    rep.outcome = "agent-left"
                    rep.add(time, "connection", "the agent closed the connection mid-run")
                    return
                self._check(msg, time, facts, actions)
        if self.run.shutdown:
            await peer.send(encode_frame(m.encode_message(m.Shutdown())))
        rep.outcome = "completed"
        await self._expect_close(peer, (step, facts, actions))

    async def _expect_close(self, peer: _Peer, state: tuple | None) -> None:
        while True:
            msg = await peer.next(self.idle_timeout)
            if msg is _EOF:
                return
            if msg is None:
                self.report.add(None, "connection", f"the agent did not close the connection within "
                                f"{self.idle_timeout:g} s after the kernel's last message")
                return
            if state is None:
                self.report.add(None, "after-refusal", f"agent sent {_describe(msg)} after KAConnectError")
            else:
                step, facts, actions = state
                self._check(msg, step + 1, facts, actions)

    # ----- checks of one incoming frame during step `step`

    def _check(self, msg: Any, step: int, f: _WorldFacts, actions: Counter) -> None:
        rep = self.report
        if isinstance(msg, ProtocolError):
            rep.add(step, "malformed", str(msg))
            return
        if isinstance(msg, m.RawMessage):
            rep.add(step, "unknown-message", f"message urn {msg.message_urn}")
            return
        if not isinstance(msg, m.Command):
            rep.add(step, "unexpected", f"{type(msg).__name__} during the run")
            return
        kind = type(msg).__name__
        rep.commands[kind] += 1
        if msg.agent_id != f.agent:
            rep.add(step, "agent-id", f"{kind} from agent {msg.agent_id}, we are {f.agent}")
        t = msg.time
        if t < f.ignore_until:
            rep.add(t, "before-ignoreuntil", f"{kind} at time {t} < kernel.agents.ignoreuntil {f.ignore_until}")
            return
        is_action = isinstance(msg, FIRE_BRIGADE_ACTIONS)
        # Talk right after the action of its step would reach a real kernel within the step's think time;
        # only this replay has already served the next step by then.
        after_action = isinstance(msg, COMMUNICATION) and t == step - 1 and actions[t] >= 1
        if t != step and not (is_action and t < step and actions[t] >= 1) and not after_action:
            rep.add(step, "wrong-time", f"{kind} stamped {t} while step {step} is running")
        if isinstance(msg, COMMUNICATION):
            return
        if not is_action:
            rep.add(t, "not-fire-brigade", f"{kind} is not a fire-brigade action")
            return
        actions[t] += 1
        if actions[t] > 1:
            rep.add(t, "extra-action", f"{kind} is action #{actions[t]} of step {t}; the kernel keeps the first")
        if isinstance(msg, m.AKExtinguish):
            self._check_extinguish(msg, t, f)
        elif isinstance(msg, m.AKMove):
            self._check_move(msg, t, f)
        elif isinstance(msg, m.AKRescue):
            if f.types.get(msg.target) not in HUMAN_TYPES:
                rep.add(t, "rescue-target", f"rescue target {msg.target} is not a known human")

    def _check_extinguish(self, msg: m.AKExtinguish, t: int, f: _WorldFacts) -> None:
        rep = self.report
        if f.types.get(msg.target) not in BUILDING_TYPES:
            rep.add(t, "extinguish-target", f"target {msg.target} is not a building of the world")
            return
        if msg.water <= 0:
            rep.add(t, "extinguish-water", f"water {msg.water} <= 0")
        if msg.water > f.fire.max_water_per_step:
            rep.add(t, "extinguish-water",
                    f"water {msg.water} > fire.extinguish.max-sum {f.fire.max_water_per_step}")
        if f.water is not None and msg.water > f.water:
            rep.add(t, "extinguish-water", f"water {msg.water} > the {f.water} in the tank")
        bxy = f.xy.get(msg.target)
        ax, ay = f.agent_xy
        if bxy is not None and ax is not None and ay is not None and not rules.in_range((ax, ay), bxy, f.fire):
            d = math.hypot(bxy[0] - ax, bxy[1] - ay)
            rep.add(t, "extinguish-range", f"target {msg.target} is {d:.0f} mm away > {f.fire.max_distance}")

    def _check_move(self, msg: m.AKMove, t: int, f: _WorldFacts) -> None:
        rep = self.report
        path = list(msg.path)
        dest = (msg.destination_x, msg.destination_y)
        if (dest[0] == -1) != (dest[1] == -1):
            rep.add(t, "move-destination", f"destination {dest}: both or neither must be -1")
        if not path:
            rep.add(t, "move-path", "empty path")
            return
        bad = [a for a in path if a not in f.neighbours]
        if bad:
            rep.add(t, "move-path", f"path holds non-areas {bad[:5]}")
            return
        start = path[0]
        if f.position is not None and start != f.position and start not in f.neighbours.get(f.position, ()):
            rep.add(t, "move-path", f"path starts at {start}, not at or next to the agent's area {f.position}")
        for a, b in zip(path, path[1:], strict=False):
            if b not in f.neighbours[a]:
                rep.add(t, "move-path", f"areas {a} -> {b} share no passable edge")
                return


def _describe(msg: Any) -> str:
    if msg is None:
        return "nothing (timeout)"
    if msg is _EOF:
        return "end of stream"
    if isinstance(msg, Exception):
        return f"a malformed frame ({msg})"
    return type(msg).__name__


async def replay(path: str | Path, *, port: int = 0, think_time: float | None = None,
                 idle_timeout: float = 10.0, on_listen: Any = None, timeout: float | None = None) -> ReplayReport:
    """Serve `path` until one agent session ended; `on_listen(port)` is called once listening."""
    kernel = ReplayKernel(RecordedRun.load(path), port=port, think_time=think_time, idle_timeout=idle_timeout)
    async with kernel:
        if on_listen is not None:
            on_listen(kernel.port)
        return await kernel.wait(timeout)
