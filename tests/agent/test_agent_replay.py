"""The agent against the replay kernel: every recorded fire-brigade trace, and a deliberately bad agent."""

from __future__ import annotations

import asyncio
import subprocess
import sys

import numpy as np
import pytest

from agent.client import run_brigades
from agent.decision.policy import QPolicy
from agent.decision.qtable import QTable
from agent.decision.sarsa import Sarsa
from agent.decision.strategies import make_strategy
from protocol import messages as m
from protocol.framing import FrameDecoder, encode_frame
from protocol.trace import read_trace
from tools.replay import RecordedRun, ReplayKernel


async def play(path, policy=None, *, brigades="all", record_dir=None, think_time=5.0):
    kernel = ReplayKernel(RecordedRun.load(path), think_time=think_time, idle_timeout=5.0)
    async with kernel:
        summary = await run_brigades("127.0.0.1", kernel.port, brigades,
                                     policy or make_strategy("extinguish_nearest_to_me"),
                                     record_dir=record_dir, stall_timeout=10.0)
        report = await kernel.wait(10.0)
    return summary, report


def test_every_recorded_fire_brigade_trace_replays_without_deviation(brigade_traces):
    for path in brigade_traces:
        summary, report = asyncio.run(play(path))
        assert report.deviations == [], (path.name, [str(d) for d in report.deviations])
        if path.name.endswith("-2.jsonl.gz"):  # the kernel refused this connection
            assert report.outcome == "refused"
            assert summary.connected == 0 and summary.refused == "No more agents"
            assert summary.exit_code == 3 and "no brigade connected" in summary.reason
        else:
            assert report.outcome == "completed" and report.steps_served == 300
            actions = {k: v for k, v in report.commands.items() if k not in ("AKSpeak", "AKSubscribe")}
            assert sum(actions.values()) == 298  # one action for each of steps 3..300
            assert report.commands["AKSpeak"] == 298 and report.commands["AKSubscribe"] >= 1  # the radio team
            assert summary.exit_code == 0 and summary.connected == 1 and summary.steps == 298
            assert summary.brigades[0].end_reason == "shutdown"
            assert summary.refused == "No more agents"  # `all` asked for a second slot
            assert report.extra_connections == 1


def test_testfire_trace_extinguishes_building_905_then_goes_to_refill(traces_dir):
    summary, report = asyncio.run(play(traces_dir / "testfire-firebrigade-1.jsonl.gz", brigades=1))
    assert report.ok and report.extra_connections == 0
    assert report.commands["AKExtinguish"] == 5  # 15000 water in 3000 shots
    b = summary.brigades[0]
    assert b.targets == [905] and b.water_sent == 15000
    assert summary.extinguish_sent == 5 and summary.reward_sum < 0  # fiery steps cost reward


def test_recording_writes_a_trace_that_replays_the_same(traces_dir, tmp_path):
    summary, report = asyncio.run(play(traces_dir / "testfire-firebrigade-1.jsonl.gz", brigades=1,
                                       record_dir=tmp_path))
    rec = read_trace(summary.brigades[0].trace)
    kinds = [type(m.decode_message(f.payload)).__name__ for f in rec.frames]
    assert kinds[:3] == ["AKConnect", "KAConnectOK", "AKAcknowledge"] and kinds[-1] == "Shutdown"
    assert kinds.count("KASense") == 300
    again, report2 = asyncio.run(play(summary.brigades[0].trace, brigades=1))
    assert report2.ok and report2.commands == report.commands


def test_learning_hook_updates_the_table_and_ends_the_episode(traces_dir):
    table = QTable.zeros()
    learner = Sarsa(table, epsilon=0.5, rng=np.random.default_rng(1))
    policy = QPolicy(table, learner=learner)
    summary, report = asyncio.run(play(traces_dir / "testfire-firebrigade-1.jsonl.gz", policy))
    assert report.ok
    assert learner.episodes == 1 and learner.updates > 0
    assert np.any(table.values != 0.0)
    assert summary.reward_sum < 0


# ---- a bad agent: the replay must report each deviation with its step


async def bad_agent(port: int, plan: dict, *, ack_agent: int | None = None, stop_after: int | None = None):
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    dec = FrameDecoder()

    def send(msg):
        writer.write(encode_frame(m.encode_message(msg)))

    send(m.AKConnect(request_id=41, name="bad", requested_entity_types=(4364,)))
    agent = None
    while True:
        data = await reader.read(1 << 16)
        if not data:
            break
        for payload in dec.feed(data):
            msg = m.decode_message(payload)
            if isinstance(msg, m.KAConnectOK):
                agent = msg.agent_id
                send(m.AKAcknowledge(request_id=41, agent_id=ack_agent or agent))
            elif isinstance(msg, m.KASense):
                if stop_after is not None and msg.time > stop_after:
                    writer.close()
                    return
                for cmd in plan.get(msg.time, [m.AKRest(agent_id=agent, time=msg.time)] if msg.time >= 3 else []):
                    send(cmd(agent, msg.time) if callable(cmd) else cmd)
            elif isinstance(msg, m.Shutdown):
                writer.close()
                return
        await writer.drain()


def test_replay_reports_each_deviation_of_a_bad_agent(traces_dir):
    path = traces_dir / "testfire-firebrigade-1.jsonl.gz"
    plan = {
        1: [lambda a, t: m.AKRest(agent_id=a, time=t)],  # before ignoreuntil
        3: [lambda a, t: m.AKExtinguish(agent_id=a, time=t, target=256, water=3000)],  # a road
        4: [lambda a, t: m.AKMove(agent_id=a, time=t, path=(256, 298))],  # not adjacent
        5: [lambda a, t: m.AKExtinguish(agent_id=a, time=t, target=905, water=5000)],  # > max-sum
        6: [lambda a, t: m.AKRest(agent_id=a, time=t), lambda a, t: m.AKRest(agent_id=a, time=t)],  # two
        8: [lambda a, t: m.AKRest(agent_id=a, time=t + 1), lambda a, t: m.AKRest(agent_id=a, time=t)],
        9: [lambda a, t: m.AKExtinguish(agent_id=a, time=t, target=905, water=3000)],  # tank is empty now
        10: [lambda a, t: m.AKRest(agent_id=a + 1, time=t)],
    }

    async def go():
        kernel = ReplayKernel(RecordedRun.load(path), think_time=2.0, idle_timeout=2.0)
        async with kernel:
            await bad_agent(kernel.port, plan, ack_agent=5)
            return await kernel.wait(5.0)

    report = asyncio.run(go())
    found = {(d.step, d.kind) for d in report.deviations}
    assert (None, "handshake") in found  # wrong agent id in AKAcknowledge
    assert (1, "before-ignoreuntil") in found
    assert (3, "extinguish-target") in found
    assert (4, "move-path") in found
    assert (5, "extinguish-water") in found
    assert (6, "extra-action") in found
    assert (8, "wrong-time") in found
    assert (9, "extinguish-water") in found
    assert (10, "agent-id") in found
    assert report.outcome == "completed"
    assert not any(d.step in (7, 11, 12) for d in report.deviations)


def test_replay_reports_a_silent_agent_and_one_that_leaves(traces_dir):
    path = traces_dir / "test-firebrigade-1.jsonl.gz"

    async def go():
        kernel = ReplayKernel(RecordedRun.load(path), think_time=0.2, idle_timeout=2.0)
        async with kernel:
            await bad_agent(kernel.port, {3: []}, stop_after=4)
            return await kernel.wait(5.0)

    report = asyncio.run(go())
    kinds = [(d.step, d.kind) for d in report.deviations]
    assert (3, "missing-action") in kinds
    assert report.outcome == "agent-left" and (5, "connection") in kinds


@pytest.mark.slow
def test_replay_and_connect_commands_end_to_end(traces_dir):
    import json

    trace = traces_dir / "testfire-firebrigade-1.jsonl.gz"
    kernel = subprocess.Popen([sys.executable, "-m", "tools.cli", "trace", "replay", str(trace), "--port", "0",
                               "--json", "--accept-timeout", "60"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = kernel.stderr.readline()  # "replay kernel for ... listening on 127.0.0.1:PORT"
        port = int(line.rsplit(":", 1)[1])
        agent = subprocess.run([sys.executable, "-m", "tools.cli", "connect", "--port", str(port),
                                "--brigades", "1", "--json", "--stall-timeout", "10"],
                               capture_output=True, text=True, timeout=60)
        out, _ = kernel.communicate(timeout=60)
    finally:
        if kernel.poll() is None:
            kernel.kill()
    assert agent.returncode == 0, agent.stderr
    summary = json.loads(agent.stdout)
    assert summary["connected"] == 1 and summary["steps"] == 298 and summary["extinguish_sent"] == 5
    report = json.loads(out)
    assert kernel.returncode == 0 and report["ok"] and report["outcome"] == "completed"
