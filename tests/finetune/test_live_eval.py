"""Live evaluation: plan, resume, summary shape and markdown, against a fake kernel and runner."""

from __future__ import annotations

import json

import numpy as np
import pytest
from finetune_fakes import FakeKernelError, FakeLauncher, FakeRunner

from agent.decision.policy import QPolicy
from agent.decision.qtable import QTable
from agent.decision.strategies import STRATEGY_NAMES
from tools import live_eval as le
from tools.finetune import EpisodeFailed, EpisodeOutcome


class ScriptedPlay:
    """Score = a per-contender base + seed / 100, so means and intervals are known in advance."""

    def __init__(self, fail_first: set[tuple[str, int]] = frozenset(), die_at: int | None = None) -> None:
        self.calls: list[tuple[str, str, int, int]] = []
        self.fail_first = set(fail_first)
        self.die_at = die_at

    def __call__(self, scenario, policy, seed, attempt) -> EpisodeOutcome:
        name = "qtable" if isinstance(policy, QPolicy) else policy.name
        self.calls.append((scenario.name, name, seed, attempt))
        if self.die_at is not None and len(self.calls) == self.die_at:
            raise KeyboardInterrupt
        if (name, seed) in self.fail_first and attempt == 1:
            raise EpisodeFailed("kernel died")
        base = {"qtable": 3.0, "adf": 2.0}.get(name, 1.0)
        score = base + seed / 100
        return EpisodeOutcome(score=score, building_term=score / 3, civilian_term=3.0, steps=300,
                              reward_sum=-1.0, extinguish_commands=seed, brigades=2)


@pytest.fixture
def table(tmp_path):
    return QTable.zeros().save(tmp_path / "tuned.npz")


def test_parse_contenders(table):
    cs = le.parse_contenders([f"finetuned={table}", str(table).replace("tuned", "tuned")], "adf,random")
    assert [c.name for c in cs] == ["finetuned", "tuned", "adf", "random"]
    assert [c.name for c in le.parse_contenders([], "all")] == list(STRATEGY_NAMES)
    with pytest.raises(le.LiveEvalError, match="unknown strategy 'nope'"):
        le.parse_contenders([], "adf,nope")
    with pytest.raises(le.LiveEvalError, match="two contenders"):
        le.parse_contenders([f"adf={table}"], "adf")


def test_every_contender_meets_every_scenario_and_seed_and_the_summary_has_the_offline_shape(tmp_path, table):
    scenarios = [le.LiveScenario("test", "test"), le.LiveScenario("sakae-fire-era", "sakae")]
    contenders = le.parse_contenders([f"finetuned={table}"], "adf,extinguish_nearest_to_me")
    play = ScriptedPlay()
    runs = le.run_live_evaluation(scenarios, contenders, [1, 2, 3], play)
    assert len(runs) == 2 * 3 * len(contenders)
    assert {(c[0], c[1], c[2]) for c in play.calls} == {
        (s.name, "qtable" if c.qtable else c.name, seed) for s in scenarios for c in contenders for seed in (1, 2, 3)}
    summary = le.summarise(runs, scenarios, contenders)
    json.dumps(summary)  # plain JSON
    first = summary["results"][0]
    assert {"scenario", "strategy", "mean", "ci95", "n"} <= set(first)
    assert first["scenario"] == "test" and first["strategy"] == "finetuned" and first["n"] == 3
    assert first["mean"] == pytest.approx(3.02)
    lo, hi = first["ci95"]
    assert lo < 3.02 < hi and hi - lo == pytest.approx(2 * 4.303 * 0.01 / np.sqrt(3), rel=1e-3)
    md = le.markdown(summary)
    assert md.splitlines()[0] == "| scenario | " + " | ".join(c.name for c in contenders) + " |"
    assert "**3.020 ± " in md  # the best contender of a scenario is bold


def test_failed_run_is_retried_once_then_stops(tmp_path, table):
    contenders = le.parse_contenders([], "adf")
    play = ScriptedPlay(fail_first={("adf", 2)})
    runs = le.run_live_evaluation([le.LiveScenario("test", "test")], contenders, [1, 2], play)
    assert [c[2:] for c in play.calls] == [(1, 1), (2, 1), (2, 2)]
    assert len(runs) == 2

    class AlwaysFails(ScriptedPlay):
        def __call__(self, *a):
            raise EpisodeFailed("no fire brigade connected")

    with pytest.raises(le.LiveEvalError, match="failed twice"):
        le.run_live_evaluation([le.LiveScenario("test", "test")], contenders, [1], AlwaysFails())


def test_interrupted_evaluation_resumes_without_repeating_runs(tmp_path, table):
    runs_file = tmp_path / "runs.jsonl"
    scenarios = [le.LiveScenario("test", "test")]
    contenders = le.parse_contenders([f"finetuned={table}"], "adf")
    with pytest.raises(KeyboardInterrupt):
        le.run_live_evaluation(scenarios, contenders, [1, 2], ScriptedPlay(die_at=3), runs_file=runs_file)
    assert len(le.read_runs(runs_file)) == 2
    with runs_file.open("a") as fh:
        fh.write('{"scenario": "test", "strat')  # a line torn by the crash
    with pytest.raises(le.LiveEvalError, match="--resume"):
        le.run_live_evaluation(scenarios, contenders, [1, 2], ScriptedPlay(), runs_file=runs_file)
    play = ScriptedPlay()
    runs = le.run_live_evaluation(scenarios, contenders, [1, 2], play, runs_file=runs_file, resume=True)
    assert len(play.calls) == 2 and len(runs) == 4
    assert len(le.read_runs(runs_file)) == 4
    assert sorted(r.key for r in runs) == sorted({r.key for r in runs})


def test_live_play_uses_a_fresh_kernel_per_run_and_a_greedy_table(tmp_path, table):
    launcher, runner = FakeLauncher(), FakeRunner()
    play = le.LivePlay(rcrs_home=tmp_path, run_root=tmp_path / "runs", launch=launcher, run_brigades=runner,
                       failures=(FakeKernelError,))
    contenders = le.parse_contenders([f"finetuned={table}"], "adf")
    runs = le.run_live_evaluation([le.LiveScenario("test", "test")], contenders, [1, 2], play)
    assert len(launcher.calls) == 4 and all(k.stopped for k in launcher.kernels)
    assert [c.get("seed") for c in launcher.calls] == [1, 1, 2, 2]
    assert [r.score for r in runs] == pytest.approx([1.1, 1.2, 1.3, 1.4])
    greedy = runner.calls[0]["policy"]
    assert isinstance(greedy, QPolicy) and greedy.learner is None
    np.testing.assert_array_equal(QTable.load(table).values, 0.0)  # evaluation never changes a table


def test_paired_differences_remove_the_shared_seed_noise(tmp_path, table):
    contenders = le.parse_contenders([f"finetuned={table}"], "adf")
    runs = le.run_live_evaluation([le.LiveScenario("test", "test")], contenders, [1, 2, 5], ScriptedPlay())
    summary = le.summarise(runs, [le.LiveScenario("test", "test")], contenders)
    (pair,) = summary["paired"]
    # adf scores 2 + seed/100 and the table 3 + seed/100: the seed part cancels exactly.
    assert pair["strategy"] == "adf" and pair["reference"] == "finetuned" and pair["n"] == 3
    assert pair["mean"] == pytest.approx(-1.0) and pair["ci95"] == pytest.approx([-1.0, -1.0])
    assert pair["building_term"]["mean"] == pytest.approx(-1 / 3)
    md = le.markdown(summary)
    assert "| test | adf | -1.000 [-1.000, -1.000] | -0.333 [-0.333, -0.333] | 3 |" in md


class KillsItsWorker(ScriptedPlay):
    """Plays like ScriptedPlay, but the worker running (adf, seed 2) dies on the spot the first time (a
    marker file remembers it across processes)."""

    def __init__(self, marker) -> None:
        super().__init__()
        self.marker = marker

    def __call__(self, scenario, policy, seed, attempt) -> EpisodeOutcome:
        import os
        import signal

        if getattr(policy, "name", "") == "adf" and seed == 2 and not self.marker.exists():
            self.marker.write_text("killed")
            os.kill(os.getpid(), signal.SIGKILL)
        return super().__call__(scenario, policy, seed, attempt)


def test_a_killed_worker_loses_only_its_run_and_resume_finishes_the_set(tmp_path, table):
    from tools.executor import ProcessPool

    scenarios = [le.LiveScenario("test", "test")]
    contenders = le.parse_contenders([f"finetuned={table}"], "adf,random")
    serial = le.run_live_evaluation(scenarios, contenders, [1, 2, 3], ScriptedPlay())
    runs_file = tmp_path / "runs.jsonl"
    pool = ProcessPool(2)
    try:
        with pytest.raises(le.LiveEvalError, match=r"test/adf/seed 2: worker \d+ \(pid \d+\) died .*--resume"):
            le.run_live_evaluation(scenarios, contenders, [1, 2, 3], KillsItsWorker(tmp_path / "marker"),
                                   runs_file=runs_file, executor=pool)
        recorded = le.read_runs(runs_file)
        assert sorted(r.key for r in recorded) == sorted(r.key for r in serial if r.key != ("test", "adf", 2))
        play = KillsItsWorker(tmp_path / "marker")
        resumed = le.run_live_evaluation(scenarios, contenders, [1, 2, 3], play, runs_file=runs_file,
                                         resume=True, executor=pool)
    finally:
        pool.close()
    assert [(r.key, r.score) for r in resumed] == [(r.key, r.score) for r in serial]  # plan order, same runs
    assert len(le.read_runs(runs_file)) == len(serial)
