"""Fine-tuning through the real agent client against the replay kernel (tools/replay.py): real sockets, real
protocol, a learning QPolicy — only the kernel is a recording. Each "launch" serves the recorded fire run of
the test map on 127.0.0.1; the kernel result's score is a stand-in (the replay cannot compute one)."""

from __future__ import annotations

import asyncio
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from agent.decision.qtable import QTable
from tools import finetune as ft
from tools.replay import RecordedRun, ReplayKernel, ReplayReport

TRACE = "testfire-firebrigade-1.jsonl.gz"


@dataclass
class ReplayResult:
    score: float
    building_term: float
    civilian_term: float
    steps: int


class ReplayFailed(Exception):
    pass


class ReplayHandle:
    """A kernel handle serving a recorded run from a thread of its own."""

    def __init__(self, run: RecordedRun) -> None:
        self._kernel = ReplayKernel(run, idle_timeout=10.0)
        self._ready = threading.Event()
        self._report: ReplayReport | None = None
        self._thread = threading.Thread(target=lambda: asyncio.run(self._serve()), daemon=True)
        self._thread.start()
        if not self._ready.wait(10):
            raise ReplayFailed("replay kernel did not start")
        self.port = self._kernel.port

    async def _serve(self) -> None:
        async with self._kernel:
            self._ready.set()
            self._report = await self._kernel.wait(60)

    def wait(self, timeout: float | None = None) -> ReplayResult:
        self._thread.join(60)
        report = self._report
        if report is None or not report.ok:
            raise ReplayFailed(f"replay reported deviations: {report.to_json() if report else 'no report'}")
        return ReplayResult(score=1.0, building_term=0.5, civilian_term=1.0, steps=report.steps_served)

    def stop(self) -> None:
        self._thread.join(60)

    def __enter__(self) -> ReplayHandle:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def test_two_episodes_over_the_replay_kernel(tmp_path, traces_dir: Path):
    run = RecordedRun.load(traces_dir / TRACE)
    launches: list[dict] = []

    def launch(rcrs_home, map, **kwargs):
        launches.append(kwargs)
        return ReplayHandle(run)

    start = QTable.zeros()
    start.epsilon.initial = start.epsilon.current = 0.2
    pre = start.save(tmp_path / "pre.npz")
    settings = ft.settings_for(map="test", scenario=None, brigades="all", seed=5, think_time_ms=None,
                               timesteps=None, qtable_in=pre)
    play = ft.LiveEpisode(rcrs_home=tmp_path, map="test", run_root=tmp_path / "runs", launch=launch,
                          failures=(ReplayFailed,), stall_timeout=10.0)
    out = tmp_path / "ft.npz"
    result = ft.run_finetune(ft.FinetuneRequest(out=out, episodes=2, settings=settings), play)

    assert len(launches) == 2 and [r.attempts for r in result.state.rows] == [1, 1]
    rows = result.state.rows
    assert all(r.brigades == 1 for r in rows)  # the replay has one slot and refuses the rest
    assert all(r.steps > 200 for r in rows)
    assert all(r.reward_sum < 0 for r in rows)  # the recorded fire costs reward
    assert sum(r.extinguish_commands for r in rows) > 0
    learnt = QTable.load(out)
    assert np.count_nonzero(learnt.values) > 0  # SARSA updates on the live path reached the saved table
    assert learnt.epsilon.current == pytest.approx(0.2 * 0.81)
