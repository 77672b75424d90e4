"""The live episode (kernel + brigades + learning) and the whole loop, with a fake launcher and runner."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from finetune_fakes import FakeKernelError, FakeLauncher, FakeRunner

from agent.decision.qtable import QTable
from agent.decision.sarsa import Sarsa
from tools import finetune as ft


def _episode(tmp_path: Path, launcher: FakeLauncher, runner: FakeRunner, **kw) -> ft.LiveEpisode:
    return ft.LiveEpisode(rcrs_home=tmp_path / "rcrs", map="test", run_root=tmp_path / "runs", launch=launcher,
                          run_brigades=runner, failures=(FakeKernelError,), **kw)


def _learner(epsilon: float = 0.3) -> Sarsa:
    return Sarsa(QTable.zeros(), epsilon=epsilon, rng=np.random.default_rng(1))


def test_live_episode_learns_and_reports_the_kernel_score(tmp_path):
    launcher, runner = FakeLauncher(scores=[2.5]), FakeRunner()
    learner = _learner()
    outcome = _episode(tmp_path, launcher, runner, think_time_ms=50, timesteps=5)(
        episode=3, attempt=1, learner=learner)
    assert outcome.score == 2.5 and outcome.building_term == 1.25 and outcome.civilian_term == 2.0
    assert outcome.brigades == 2 and outcome.steps == 5
    assert outcome.extinguish_commands > 0
    assert outcome.reward_sum < 0  # the fire costs reward at every step
    assert np.count_nonzero(learner.q.values) > 0  # SARSA updated the shared table during the run
    call = launcher.calls[0]
    assert call["profile"] == "fire-era" and call["think_time_ms"] == 50 and call["timesteps"] == 5
    assert call["run_dir"] == tmp_path / "runs" / "episode-003"
    assert runner.calls[0]["port"] == launcher.kernels[0].port and runner.calls[0]["host"] == "127.0.0.1"
    assert runner.calls[0]["brigades"] == "all"
    assert launcher.kernels[0].stopped


@pytest.mark.parametrize("case, match", [
    ("launch", "FakeKernelError: java missing"),
    ("wait", "FakeKernelError: kernel died"),
    ("refused", "no brigade connected"),
    ("stalled", "brigades ended badly.*stalled"),
    ("no score", "no final score"),
])
def test_live_episode_failures_become_episode_failed(tmp_path, case, match):
    launcher, runner = FakeLauncher(), FakeRunner()
    if case == "launch":
        launcher.launch_errors[1] = FakeKernelError("java missing")
    elif case == "wait":
        launcher.wait_errors[1] = FakeKernelError("kernel died")
    elif case == "refused":
        runner.summaries[1] = {"brigades": [], "reason": "no brigade connected: kernel refused", "exit_code": 3}
    elif case == "stalled":
        runner.summaries[1] = {"reason": "2 brigade(s): stalled (no frame for 60 s)", "exit_code": 5}
    else:
        launcher.scores = [float("nan")]
    with pytest.raises(ft.EpisodeFailed, match=match):
        _episode(tmp_path, launcher, runner)(episode=1, attempt=2, learner=_learner())
    assert all(k.stopped for k in launcher.kernels)  # no kernel is left running
    if launcher.calls:
        assert launcher.calls[0]["run_dir"].name == "episode-001-try2"


def test_finetune_over_fake_kernel_retries_a_failed_launch_and_resumes(tmp_path):
    table = QTable.zeros()
    table.epsilon.initial = table.epsilon.current = 0.4
    start = table.save(tmp_path / "pre.npz")
    settings = ft.settings_for(map="test", scenario=None, brigades="all", seed=3, think_time_ms=None,
                               timesteps=None, qtable_in=start)
    out = tmp_path / "out" / "ft.npz"
    launcher = FakeLauncher(launch_errors={2: FakeKernelError("port in use")})
    play = _episode(tmp_path, launcher, FakeRunner())
    result = ft.run_finetune(ft.FinetuneRequest(out=out, episodes=3, settings=settings), play)
    assert [r.attempts for r in result.state.rows] == [1, 2, 1]
    assert [r.score for r in result.state.rows] == pytest.approx([1.1, 1.3, 1.4])  # launch 2 failed
    assert result.state.failures == ["episode 2 attempt 1: FakeKernelError: port in use"]
    assert [int(r["extinguish_commands"]) > 0 for r in ft.read_csv_rows(result.csv_path)] == [True] * 3
    learnt = QTable.load(out)
    assert np.count_nonzero(learnt.values) > 0
    assert learnt.epsilon.current == pytest.approx(0.4 * 0.9**3)  # one decay per episode, not per end_episode
    more = ft.run_finetune(ft.FinetuneRequest(out=out, episodes=4, settings=settings, resume=True),
                           _episode(tmp_path, FakeLauncher(), FakeRunner()))
    assert more.newly_done == 1 and more.state.rows[-1].episode == 4


def test_a_score_without_its_terms_is_kept_as_nan_and_survives_resume(tmp_path):
    start = QTable.zeros().save(tmp_path / "pre.npz")
    settings = ft.settings_for(map="test", scenario=None, brigades="all", seed=0, think_time_ms=None,
                               timesteps=None, qtable_in=start)
    out = tmp_path / "ft.npz"

    class NoTerms(FakeLauncher):
        def __call__(self, *a, **kw):
            kernel = super().__call__(*a, **kw)
            kernel.result.building_term = kernel.result.civilian_term = None  # the log extractor failed
            return kernel

    ft.run_finetune(ft.FinetuneRequest(out=out, episodes=1, settings=settings),
                    _episode(tmp_path, NoTerms(), FakeRunner()))
    rows = ft.read_csv_rows(tmp_path / "ft.npz.csv")
    assert rows[0]["building_term"] == "nan" and float(rows[0]["score"]) == pytest.approx(1.1)
    assert '"building_term": null' in ft.state_path_for(out).read_text()
    result = ft.run_finetune(ft.FinetuneRequest(out=out, episodes=2, settings=settings, resume=True),
                             _episode(tmp_path, FakeLauncher(), FakeRunner()))
    assert np.isnan(result.state.rows[0].building_term) and result.state.rows[1].building_term == 0.55


def test_an_episode_missing_the_think_time_too_often_fails_and_is_retried(tmp_path):
    """Kernel's count: 2 of 200 brigade-steps missed (1 %) is valid, 3 (1.5 %) is not: retried, and the
    CSV carries the counts of the episode that did count."""
    start = QTable.zeros().save(tmp_path / "pre.npz")
    settings = ft.settings_for(map="test", scenario=None, brigades="all", seed=3, think_time_ms=None,
                               timesteps=None, qtable_in=start)
    launcher = FakeLauncher(missed={1: {"900": [5, 6], "901": [9]}, 2: {"900": [7], "901": [8]}})
    result = ft.run_finetune(ft.FinetuneRequest(out=tmp_path / "ft.npz", episodes=1, settings=settings),
                             _episode(tmp_path, launcher, FakeRunner()))
    (row,) = result.state.rows
    assert row.attempts == 2 and len(launcher.calls) == 2
    assert "3 of 200 brigade-steps (1.5 %) had no command reach the kernel in its think time" in result.state.failures[0]
    (csv_row,) = ft.read_csv_rows(result.csv_path)
    assert (csv_row["brigade_steps"], csv_row["missed_brigade_steps"]) == ("200", "2")
    assert csv_row["missed_by_brigade"] == "900:1 901:1"
    with pytest.raises(ft.EpisodeFailed, match="limit 0 %"):
        _episode(tmp_path, FakeLauncher(missed={1: {"900": [5]}}), FakeRunner(),
                 max_missed_fraction=0.0)(episode=1, attempt=1, learner=_learner())


def _with_decision_errors(runner: FakeRunner, call: int) -> None:
    """Run number `call` ends normally, but one brigade's decision code raised on 3 steps (it rested)."""
    from agent.client import BrigadeResult

    runner.summaries[call] = {"brigades": [
        BrigadeResult(request_id=1, agent_id=900, end_reason="shutdown", steps=5, decision_errors=3),
        BrigadeResult(request_id=2, agent_id=901, end_reason="shutdown", steps=5)]}


def test_an_episode_with_decision_errors_fails_and_is_retried(tmp_path):
    table = QTable.zeros()
    start = table.save(tmp_path / "pre.npz")
    settings = ft.settings_for(map="test", scenario=None, brigades="all", seed=3, think_time_ms=None,
                               timesteps=None, qtable_in=start)
    runner = FakeRunner()
    _with_decision_errors(runner, 1)
    result = ft.run_finetune(ft.FinetuneRequest(out=tmp_path / "ft.npz", episodes=1, settings=settings),
                             _episode(tmp_path, FakeLauncher(), runner))
    assert result.state.failures == ["episode 1 attempt 1: 3 decision error(s) in the brigades' policy"]
    assert [r.attempts for r in result.state.rows] == [2]


def test_live_evaluation_retries_a_run_with_decision_errors(tmp_path):
    from tools import live_eval as le

    path = QTable.zeros().save(tmp_path / "t.npz")
    launcher, runner = FakeLauncher(), FakeRunner()
    _with_decision_errors(runner, 1)
    play = le.LivePlay(rcrs_home=tmp_path, run_root=tmp_path / "runs", launch=launcher, run_brigades=runner,
                       failures=(FakeKernelError,))
    contenders = le.parse_contenders([f"t={path}"], "adf")[:1]
    runs = le.run_live_evaluation([le.LiveScenario("test", "test")], contenders, [1], play)
    assert len(runner.calls) == 2 and len(runs) == 1  # the first run failed on its decision errors


def test_the_team_mode_reaches_the_brigades_and_is_kept_on_resume(tmp_path):
    start = QTable.zeros().save(tmp_path / "pre.npz")
    settings = ft.settings_for(map="test", scenario=None, brigades="all", seed=3, think_time_ms=None,
                               timesteps=None, qtable_in=start, team="shared")
    out = tmp_path / "ft.npz"
    runner = FakeRunner()
    ft.run_finetune(ft.FinetuneRequest(out=out, episodes=1, settings=settings),
                    _episode(tmp_path, FakeLauncher(), runner, team=settings.team))
    assert runner.calls[0]["team_mode"] == "shared"
    assert QTable.load(out).provenance["finetune"]["team"] == "shared"
    recorded = ft.load_state(ft.state_path_for(out)).settings
    assert recorded.team == "shared" and recorded == settings
    assert ft.settings_for(map="test", scenario=None, brigades="all", seed=3, think_time_ms=None, timesteps=None,
                           qtable_in=start).differences(recorded) == ["team: state has 'radio', now 'shared'"]
