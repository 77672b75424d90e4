"""The kernel client: the only code of the agent that touches sockets.

asyncio, one process, one TCP connection per brigade (what the Java launcher does). Each connection goes
AKConnect → KAConnectOK → AKAcknowledge → (KASense → command)* → Shutdown/EOF (PROTOCOL.md §4). Brigades are
added one after the other until the requested number is reached or the kernel answers KAConnectError
("No more agents"), which is reported in the summary, not raised. How the brigades share what they know is the
team mode (`TEAM_MODES`): ``radio`` (the default, legal in competition) gives each brigade its own `WorldModel`
and an `agent.radio.Radio` that reports its sightings on the kernel's radio; ``shared`` lets the brigades of
this process share one `WorldModel` in memory (for experiments).

A run ends cleanly, with a one-line reason and an exit code (`EXIT_CODES`), on Shutdown, EOF, a reset
socket, a malformed frame, or a kernel that sends nothing for `stall_timeout` seconds. Each frame goes out
in one write (header and payload together: the kernel's reader loses sync on split frames).
"""

from __future__ import annotations

import asyncio
import datetime as _dt
import gc
import logging
import signal
import threading
import time as _time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agent.brigade import Brigade, Rest, to_message
from agent.decision.reward import step_reward
from agent.radio import Radio
from agent.team import TEAM_MODES
from agent.world import WorldModel
from protocol import messages as m
from protocol.errors import ProtocolError
from protocol.framing import FrameDecoder, encode_frame
from protocol.urn import EntityURN

log = logging.getLogger(__name__)

AGENT_NAME = "firebrigade.agent"
PROTOCOL_VERSION = 2
READ_CHUNK = 1 << 16
PROGRESS_EVERY = 50  # steps between progress lines (on_event)

#: End reasons and the exit code each maps to (the CLI returns the worst one).
EXIT_CODES: dict[str, int] = {
    "shutdown": 0,  # the kernel's Shutdown: the normal end
    "eof": 0,  # the kernel closed the socket; PROTOCOL §4.8 says treat as shutdown
    "refused": 3,  # no brigade got an entity ("No more agents" on the first try)
    "reset": 4,  # connection reset / broken pipe
    "stalled": 5,  # no frame within the stall timeout
    "protocol-error": 6,  # a malformed frame or message from the kernel
    "connect-failed": 7,  # nobody listening / handshake never completed
    "agent-error": 8,  # a bug in this agent ended a brigade (logged with its traceback)
    "decision-error": 9,  # the decision code raised on some steps (those steps rested; logged): not a clean run
}


@dataclass
class BrigadeResult:
    request_id: int
    agent_id: int | None = None
    end_reason: str = ""
    detail: str = ""
    steps: int = 0
    last_time: int = 0
    commands: dict[str, int] = field(default_factory=dict)
    water_sent: int = 0
    targets: list[int] = field(default_factory=list)
    decision_errors: int = 0
    late_steps: list[int] = field(default_factory=list)  # steps whose command went out after the think time
    trace: str | None = None
    radio: dict[str, int] | None = None  # the brigade's radio figures (team radio)

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass
class RunSummary:
    """What a run did. `reason` is one line; `exit_code` the worst of the brigades' ends."""

    brigades: list[BrigadeResult]
    refused: str | None  # the KAConnectError reason that stopped adding brigades, if any
    reason: str
    exit_code: int
    steps: int  # distinct timesteps answered by the team
    extinguish_sent: int
    reward_sum: float  # paper reward (agent.decision.reward) summed over the team's views, one per step
    seconds: float
    world: WorldModel | None = field(default=None, repr=False, compare=False)  # the team's final world
    timing: dict[str, float] = field(default_factory=dict)  # `_Team.timing`: the team's answer times

    @property
    def connected(self) -> int:
        return sum(1 for b in self.brigades if b.agent_id is not None)

    @property
    def late_brigade_steps(self) -> int:
        return sum(len(b.late_steps) for b in self.brigades)

    @property
    def decision_errors(self) -> int:
        """Steps on which a brigade's decision code raised (the brigade rested instead)."""
        return sum(b.decision_errors for b in self.brigades)

    def to_json(self) -> dict:
        return {
            "connected": self.connected, "refused": self.refused, "reason": self.reason,
            "exit_code": self.exit_code, "steps": self.steps, "extinguish_sent": self.extinguish_sent,
            "late_brigade_steps": self.late_brigade_steps,
            "decision_errors": self.decision_errors,
            "reward_sum": self.reward_sum, "seconds": round(self.seconds, 3), "timing": self.timing,
            "brigades": [b.to_json() for b in self.brigades],
        }


class _End(Exception):
    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason
        self.detail = detail


class _ArrivalProtocol(asyncio.StreamReaderProtocol):
    """A stream protocol that notes when each chunk of bytes arrived (the event loop hands them over as soon
    as it is free, which is well before a brigade task busy behind its mates gets to read them)."""

    def __init__(self, reader: asyncio.StreamReader) -> None:
        super().__init__(reader)
        self.received = 0
        self.arrivals: deque[tuple[int, float]] = deque()  # (stream offset after the chunk, perf_counter)

    def data_received(self, data: bytes) -> None:
        self.received += len(data)
        self.arrivals.append((self.received, _time.perf_counter()))
        super().data_received(data)


async def _open(host: str, port: int) -> tuple[asyncio.StreamReader, asyncio.StreamWriter]:
    """`asyncio.open_connection` with an `_ArrivalProtocol`."""
    loop = asyncio.get_running_loop()
    reader = asyncio.StreamReader(limit=2**16, loop=loop)
    transport, protocol = await loop.create_connection(lambda: _ArrivalProtocol(reader), host, port)
    return reader, asyncio.StreamWriter(transport, protocol, reader, loop)


class _Connection:
    """Framed message I/O over one asyncio stream pair, with optional trace recording."""

    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter, recorder: Any = None):
        self.reader = reader
        self.writer = writer
        self.decoder = FrameDecoder()
        self.pending: list[tuple[bytes, float]] = []  # (payload, when its last byte arrived)
        self.recorder = recorder
        self.closed = False
        protocol = writer.transport.get_protocol() if hasattr(writer, "transport") else None
        self._arrivals = getattr(protocol, "arrivals", None)
        self._frame_end = 0  # stream offset after the last frame decoded
        self.arrived = 0.0  # when the last message `receive` returned had arrived

    def _arrival_of(self, frame_end: int, read_at: float) -> float:
        arrivals = self._arrivals
        if not arrivals:
            return read_at
        while len(arrivals) > 1 and arrivals[0][0] < frame_end:
            arrivals.popleft()
        return min(arrivals[0][1], read_at)

    async def send(self, message: Any) -> None:
        frame = encode_frame(m.encode_message(message))
        if self.recorder is not None:
            self.recorder.write_frame("to_kernel", frame)
        try:
            self.writer.write(frame)  # header and payload in one write
            await self.writer.drain()
        except (ConnectionError, OSError) as exc:
            raise _End("reset", f"send failed: {exc}") from None

    async def receive(self, timeout: float) -> Any:
        """The next decoded message; raises `_End` on EOF, reset, stall or a malformed frame."""
        while not self.pending:
            try:
                # asyncio.timeout, not wait_for: on 3.11 wait_for can swallow a cancellation that arrives
                # as data does, and a flooded brigade would then never stop.
                async with asyncio.timeout(timeout):
                    chunk = await self.reader.read(READ_CHUNK)
            except TimeoutError:
                raise _End("stalled", f"no frame from the kernel for {timeout:g} s") from None
            except (ConnectionError, OSError) as exc:
                raise _End("reset", f"connection lost: {exc}") from None
            if not chunk:
                try:
                    self.decoder.eof()
                except ProtocolError as exc:
                    raise _End("protocol-error", str(exc)) from None
                raise _End("eof", "the kernel closed the connection")
            read_at = _time.perf_counter()
            try:
                payloads = self.decoder.feed(chunk)
            except ProtocolError as exc:
                raise _End("protocol-error", str(exc)) from None
            for payload in payloads:
                self._frame_end += len(payload) + 4  # the 4-byte length prefix
                self.pending.append((payload, self._arrival_of(self._frame_end, read_at)))
        payload, self.arrived = self.pending.pop(0)
        if self.recorder is not None:
            self.recorder.write_frame("to_agent", encode_frame(payload))
        try:
            return m.decode_message(payload)
        except ProtocolError as exc:
            raise _End("protocol-error", str(exc)) from None

    async def close(self) -> None:
        """Close the socket and the recording; safe to call twice and under cancellation."""
        if self.closed:
            return
        self.closed = True
        self.writer.close()  # schedules the transport's close even if the wait below is cancelled
        try:
            if self.recorder is not None:
                self.recorder.close()
        finally:
            try:
                await self.writer.wait_closed()
            except (ConnectionError, OSError):
                pass


class _Team:
    """State shared by the brigades of one run: the team order, the policy, the reward, and with the shared
    team mode the one world (with the radio mode `world` is the first brigade's, for the summary)."""

    def __init__(self, policy: Any, say: Callable[[str], None], mode: str = "radio") -> None:
        if mode not in TEAM_MODES:
            raise ValueError(f"team mode must be one of {', '.join(TEAM_MODES)}, got {mode!r}")
        self.policy = policy
        self.say = say
        self.mode = mode
        self.world: WorldModel | None = None
        self.team: list[int] = []
        self.rewarded_times: set[int] = set()
        self.reward_sum = 0.0
        self.times: set[int] = set()
        self.last_sense: dict[int, float] = {}  # step -> when the team read its last KASense of that step
        self.first_sense: dict[int, float] = {}  # step -> when its first KASense of that step arrived
        self.answered: dict[tuple[int, int], float] = {}  # (brigade, step) -> when its command went out

    def sensed(self, time: int, arrived: float) -> None:
        """Note a KASense of step `time` that arrived at `arrived`. The kernel's think time runs from when it
        has queued every KASense of the step (PROTOCOL.md §4.3): the team's last one is the nearest we see."""
        self.last_sense[time] = max(arrived, self.last_sense.get(time, arrived))
        self.first_sense[time] = min(arrived, self.first_sense.get(time, arrived))

    def timing(self) -> dict[str, float]:
        """Per step, in ms: how far apart the team's KASense arrived (`spread`), and when its last command went
        out after the first KASense (`span`); median, 99th percentile and worst over the steps. A span near
        the think time means the team's own work, a wide spread means the kernel delivered late."""
        last_sent: dict[int, float] = {}
        for (_b, t), sent in self.answered.items():
            last_sent[t] = max(sent, last_sent.get(t, sent))
        spread, span = [], []
        for t, first in self.first_sense.items():
            spread.append((self.last_sense[t] - first) * 1000.0)
            if t in last_sent:
                span.append((last_sent[t] - first) * 1000.0)
        out: dict[str, float] = {}
        for name, values in (("spread", spread), ("span", span)):
            if values:
                v = np.asarray(values)
                out.update({f"{name}_p50_ms": round(float(np.median(v)), 1),
                            f"{name}_p99_ms": round(float(np.percentile(v, 99)), 1),
                            f"{name}_max_ms": round(float(v.max()), 1)})
        return out

    def late_steps(self, brigade: int, think_time_ms: int) -> list[int]:
        """Steps whose command from `brigade` went out more than the think time after the step's last KASense."""
        return sorted(t for (b, t), sent in self.answered.items()
                      if b == brigade and is_late((sent - self.last_sense[t]) * 1000.0, think_time_ms))

    def join(self, ok: Any) -> tuple[WorldModel, list[int]]:
        """The new brigade's world and the team order its tactics use."""
        if self.mode == "radio":
            world = WorldModel.from_connect_ok(ok)
            if self.world is None:
                self.world = world
            self.team.append(int(ok.agent_id))
            # It knows its mates only as the fire brigades of its own connect-time world.
            return world, world.fire_brigade_ids()
        if self.world is None:
            self.world = WorldModel.from_connect_ok(ok)
        else:
            self.world.add_agent(ok)
        self.team.append(int(ok.agent_id))
        return self.world, self.team

    def account(self, time: int, world: WorldModel | None = None) -> None:
        """Add the paper reward of the team's view once per timestep (the first brigade to act, its world)."""
        self.times.add(time)
        world = world if world is not None else self.world
        if time in self.rewarded_times or world is None:
            return
        self.rewarded_times.add(time)
        self.reward_sum += step_reward(world.to_fireview(self.team)).total
        if time % PROGRESS_EVERY == 0:
            self.say(f"step {time}: {len(self.team)} brigade(s), reward so far {self.reward_sum:g}")


class _Recorder:
    """Writes one connection as an rcrs-trace/1 file (atomically, on close)."""

    def __init__(self, path: Path, kernel: str) -> None:
        from protocol import trace

        self.path = path
        self._t0 = _time.monotonic()
        recorded = _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%dT%H:%M:%SZ")
        self._writer = trace.TraceWriter(path, map="unknown", client=f"{AGENT_NAME} (python)",
                                         kernel=kernel, recorded=recorded)

    def write_frame(self, direction: str, frame: bytes) -> None:
        self._writer.write_frame(direction, frame, _time.monotonic() - self._t0)

    def close(self) -> None:
        self._writer.close()


def is_late(answered_ms: float, think_time_ms: int) -> bool:
    """A command sent this long after the step's first KASense misses the kernel's think window."""
    return answered_ms > think_time_ms


async def _handshake(conn: _Connection, request_id: int, timeout: float) -> Any:
    await conn.send(m.AKConnect(request_id=request_id, version=PROTOCOL_VERSION, name=AGENT_NAME,
                                requested_entity_types=(int(EntityURN.FIRE_BRIGADE),)))
    while True:
        reply = await conn.receive(timeout)
        if isinstance(reply, (m.KAConnectOK, m.KAConnectError)) and reply.request_id == request_id:
            return reply
        log.warning("request %d: ignoring %s before the connect reply", request_id, type(reply).__name__)


async def _sense_loop(conn: _Connection, brigade: Brigade, team: _Team, result: BrigadeResult,
                      first_timeout: float, stall_timeout: float, radio: Radio | None = None) -> None:
    world = brigade.world
    timeout = first_timeout
    while True:
        msg = await conn.receive(timeout)
        timeout = stall_timeout
        if isinstance(msg, m.KASense):
            if msg.agent_id != brigade.id:
                log.warning("brigade %d: KASense for agent %d ignored", brigade.id, msg.agent_id)
                continue
            team.sensed(int(msg.time), conn.arrived)
            world.merge_sense(msg)
            if radio is not None:
                radio.hear(msg)
            result.last_time = t = int(msg.time)
            started = _time.perf_counter()
            try:
                action = brigade.decide(t)
            except Exception:  # a decision bug must not drop the brigade: rest this step, keep playing
                log.exception("brigade %d: decision failed at step %d; resting", brigade.id, t)
                result.decision_errors += 1
                action = Rest("decision failed") if t >= world.config.ignore_until else None
            spent = _time.perf_counter() - started
            if action is not None:
                await conn.send(to_message(action, brigade.id, t))
                team.account(t, world)
                team.answered[(brigade.id, t)] = _time.perf_counter()
            if radio is not None:
                # After the action, whose think-time deadline matters most; the kernel's collector polls every
                # 100 ms once all have acted, and the think time bounds it, so talk sent now still counts.
                for command in radio.commands(t, msg, getattr(brigade, "search_target", None),
                                              getattr(brigade, "target", None), getattr(brigade, "mode", None)):
                    await conn.send(command)
            if spent * 1000.0 > world.config.think_time_ms / 2:
                log.info("brigade %d: step %d took %.0f ms of the %d ms think time", brigade.id, t, spent * 1000.0,
                         world.config.think_time_ms)
        elif isinstance(msg, m.Shutdown):
            raise _End("shutdown", f"kernel shutdown after step {result.last_time}")
        else:
            log.info("brigade %d: ignoring %s", brigade.id, type(msg).__name__)


async def run_brigades(
    host: str,
    port: int,
    brigades: int | str,
    policy: Any,
    *,
    record_dir: str | Path | None = None,
    stall_timeout: float = 60.0,
    connect_timeout: float = 10.0,
    first_sense_timeout: float | None = None,
    on_event: Callable[[str], None] | None = None,
    team_mode: str = "radio",
) -> RunSummary:
    """Connect up to `brigades` fire brigades (an int, or "all" for every free slot) and play the run.

    `policy` is anything with ``choose(view, me) -> building index | None`` (a strategy or a `QPolicy`); if
    it has ``end_episode(final_view)`` that is called once at the end with the team's last view.
    `first_sense_timeout` bounds the wait for step 1 (default: the kernel's connect-time + 10 s, since the
    kernel starts only once every agent connected); `stall_timeout` every later wait. `team_mode` is one of
    `TEAM_MODES`.
    """
    limit = None if brigades == "all" else int(brigades)
    if limit is not None and limit < 1:
        raise ValueError("brigades must be >= 1 or 'all'")
    started = _time.monotonic()
    say = on_event or (lambda _msg: None)
    team = _Team(policy, say, team_mode)
    results: list[BrigadeResult] = []
    tasks: list[asyncio.Task] = []
    record_path = Path(record_dir) if record_dir is not None else None
    if record_path is not None:
        record_path.mkdir(parents=True, exist_ok=True)

    async def play(conn: _Connection, brigade: Brigade, result: BrigadeResult, radio: Radio | None) -> None:
        cfg = brigade.world.config
        # Before the first step the kernel may wait for every agent to connect (connect-time).
        first = first_sense_timeout
        if first is None:
            first = max(stall_timeout, cfg.connect_time_ms / 1000.0 + 10.0)
        try:
            await _sense_loop(conn, brigade, team, result, first, stall_timeout, radio)
        except _End as end:
            result.end_reason, result.detail = end.reason, end.detail
        except Exception as exc:  # a bug of ours: end this brigade with a reason, not the whole run
            log.exception("brigade %d failed", brigade.id)
            result.end_reason, result.detail = "agent-error", f"{type(exc).__name__}: {exc}"
        finally:
            s = brigade.stats
            result.steps, result.commands = s.steps, dict(s.commands)
            result.water_sent, result.targets = s.water_sent, sorted(s.targets)
            if radio is not None:
                result.radio = radio.stats.to_json()
            await conn.close()

    conns: list[_Connection] = []
    try:
        refused = await _connect_all(host, port, limit, team, policy, results, tasks, conns, record_path,
                                     connect_timeout, stall_timeout, play, say)
        # The world is built: keep the collector off it. A full collection over a Sakae world takes tens of
        # ms, a whole think time; frozen objects are skipped (and still freed when nothing refers to them).
        gc.collect()
        gc.freeze()
        if tasks:
            await asyncio.gather(*tasks)
    finally:
        gc.unfreeze()
        # Cancelled or interrupted (SIGTERM/Ctrl-C raise KeyboardInterrupt anywhere): end every brigade task
        # and close every socket while the loop still runs, so nothing is left pending when it closes.
        await _shut_down(tasks, conns)
    if team.world is not None:
        end_episode = getattr(policy, "end_episode", None)
        if callable(end_episode):
            end_episode(team.world.to_fireview(team.team))
    return _summarise(results, refused, team, _time.monotonic() - started)


async def _shut_down(tasks: list[asyncio.Task], conns: list[_Connection]) -> None:
    pending = [t for t in tasks if not t.done()]
    for t in pending:
        t.cancel()
    if pending:
        await asyncio.gather(*pending, return_exceptions=True)
    for conn in conns:
        await conn.close()


async def _connect_all(host: str, port: int, limit: int | None, team: _Team, policy: Any,
                       results: list[BrigadeResult], tasks: list[asyncio.Task], conns: list[_Connection],
                       record_path: Path | None, connect_timeout: float, stall_timeout: float,
                       play: Callable[..., Any], say: Callable[[str], None]) -> str | None:
    """Connect brigades until `limit` or the kernel refuses; each connected one plays in its own task.

    Returns the kernel's reason if it refused a connection (KAConnectError), else None.
    """
    refused: str | None = None
    request_id = 0
    while limit is None or request_id < limit:
        request_id += 1
        result = BrigadeResult(request_id=request_id)
        try:
            async with asyncio.timeout(connect_timeout):
                reader, writer = await _open(host, port)
        except (TimeoutError, OSError) as exc:
            result.end_reason, result.detail = "connect-failed", f"cannot connect to {host}:{port}: {exc}"
            results.append(result)
            break
        recorder = None
        if record_path is not None:
            result.trace = str(record_path / f"firebrigade-{request_id}.jsonl.gz")
            recorder = _Recorder(Path(result.trace), kernel=f"{host}:{port}")
        conn = _Connection(reader, writer, recorder)
        conns.append(conn)
        try:
            reply = await _handshake(conn, request_id, connect_timeout if not tasks else stall_timeout)
        except _End as end:
            result.end_reason = "connect-failed" if end.reason in ("stalled", "eof") else end.reason
            result.detail = f"handshake: {end.detail}"
            await conn.close()
            results.append(result)
            break
        if isinstance(reply, m.KAConnectError):
            refused = reply.reason
            result.end_reason, result.detail = "refused", f"kernel refused: {reply.reason}"
            say(f"request {request_id}: kernel refused ({reply.reason}); {len(tasks)} brigade(s) connected")
            await conn.close()
            results.append(result)
            break
        try:
            world, order = team.join(reply)
        except (ProtocolError, ValueError, KeyError, TypeError) as exc:  # a world we cannot build from it
            result.end_reason, result.detail = "protocol-error", f"KAConnectOK: {exc}"
            await conn.close()
            results.append(result)
            break
        result.agent_id = int(reply.agent_id)
        await conn.send(m.AKAcknowledge(request_id=request_id, agent_id=result.agent_id))
        say(f"request {request_id}: brigade {result.agent_id} connected")
        radio = Radio.for_world(result.agent_id, world) if team.mode == "radio" else None
        brigade = Brigade(result.agent_id, world, policy, order, heard_late=radio is not None)
        if team.mode == "radio" and radio is None:
            say(f"brigade {result.agent_id}: the kernel config offers no radio channel; it plays on its own")
        results.append(result)
        tasks.append(asyncio.create_task(play(conn, brigade, result, radio)))
    return refused


def _summarise(results: list[BrigadeResult], refused: str | None, team: _Team, seconds: float) -> RunSummary:
    played = [r for r in results if r.agent_id is not None]
    if team.world is not None:  # every step is over now: each step's last KASense is known
        think = team.world.config.think_time_ms
        for r in played:
            r.late_steps = team.late_steps(int(r.agent_id), think)
        late = sum(len(r.late_steps) for r in played)
        if late:
            log.warning("%d brigade-step(s) answered later than the %d ms think time", late, think)
    if played:
        worst = max(played, key=lambda r: EXIT_CODES.get(r.end_reason, 1))
        code = EXIT_CODES.get(worst.end_reason, 1)
        reason = f"{len(played)} brigade(s): {worst.end_reason} ({worst.detail})"
        if refused is not None:
            reason += f"; kernel refused more: {refused}"
    elif results:
        last = results[-1]
        code = EXIT_CODES.get(last.end_reason, 1)
        reason = f"no brigade connected: {last.detail}"
    else:
        code, reason = 1, "nothing attempted"
    errors = sum(r.decision_errors for r in results)
    if errors:  # the run went on, but it is not the policy's play: say so and do not exit 0
        hit = sum(1 for r in results if r.decision_errors)
        reason += f"; {errors} decision error(s) in {hit} brigade(s), those steps rested (see the log)"
        code = max(code, EXIT_CODES["decision-error"])
    return RunSummary(
        brigades=results, refused=refused, reason=reason, exit_code=code, steps=len(team.times),
        extinguish_sent=sum(r.commands.get("Extinguish", 0) for r in results),
        reward_sum=team.reward_sum, seconds=seconds, world=team.world, timing=team.timing(),
    )


#: Seconds `run_brigades_sync` gives a run to wind down after a KeyboardInterrupt it did not see coming.
_STOP_GRACE_S = 5.0
_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def run_brigades_sync(host: str, port: int, brigades: int | str, policy: Any, **kwargs: Any) -> RunSummary:
    """`run_brigades` for callers without an event loop.

    Callers turn SIGTERM (and SIGINT) into KeyboardInterrupt. Raised wherever the main thread happens to be,
    that would land inside asyncio's own callbacks and leave tasks pending and transports open when the loop
    closes. So while the run plays, a signal whose handler is a Python function (one that raises) instead
    cancels the run, which ends every brigade task and closes every socket (see `run_brigades`); then the
    caller's handler is back in place and KeyboardInterrupt is raised, as the caller expects.
    """
    loop = asyncio.new_event_loop()
    main = loop.create_task(run_brigades(host, port, brigades, policy, **kwargs))
    stopped_by: list[int] = []

    def stop(signum: int) -> None:
        if not stopped_by:  # a second signal must not cancel the clean-up itself
            log.info("signal %d: stopping the brigades", signum)
            main.cancel()
        stopped_by.append(signum)

    previous = _take_over_signals(loop, stop)
    try:
        try:
            summary = loop.run_until_complete(main)
        except asyncio.CancelledError:
            if not stopped_by:
                raise
        except KeyboardInterrupt:  # raised before our handlers were in place, or from another thread's loop
            main.cancel()
            loop.run_until_complete(asyncio.wait([main], timeout=_STOP_GRACE_S))
            raise
    finally:
        _give_back_signals(loop, previous)
        _close_loop(loop)
    if stopped_by:
        raise KeyboardInterrupt(f"signal {stopped_by[0]}")
    return summary


def _take_over_signals(loop: asyncio.AbstractEventLoop, stop: Callable[[int], None]) -> dict[int, Any]:
    """Route the stop signals that currently raise (a Python handler) to `stop`; returns the old handlers."""
    if threading.current_thread() is not threading.main_thread():
        return {}
    taken: dict[int, Any] = {}
    for sig in _STOP_SIGNALS:
        old = signal.getsignal(sig)
        if not callable(old):  # SIG_DFL / SIG_IGN / None: the caller did not ask for an exception
            continue
        try:
            loop.add_signal_handler(sig, stop, int(sig))
        except (NotImplementedError, RuntimeError, ValueError):
            continue
        taken[int(sig)] = old
    return taken


def _give_back_signals(loop: asyncio.AbstractEventLoop, previous: dict[int, Any]) -> None:
    for sig, old in previous.items():
        loop.remove_signal_handler(sig)
        signal.signal(sig, old)


def _close_loop(loop: asyncio.AbstractEventLoop) -> None:
    """Finish whatever tasks are left (none, normally), then close the loop."""
    try:
        left = [t for t in asyncio.all_tasks(loop) if not t.done()]
        for t in left:
            t.cancel()
        if left:
            loop.run_until_complete(asyncio.gather(*left, return_exceptions=True))
        loop.run_until_complete(loop.shutdown_asyncgens())
        loop.run_until_complete(loop.shutdown_default_executor())
    except KeyboardInterrupt:
        log.warning("interrupted again while closing the event loop")
    finally:
        loop.close()
