"""Fine-tuning with several kernels at once: updates applied in episode order, whatever order the episodes
finish in, so the table is reproducible from the seed (fake kernel and runner; no Java)."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from finetune_fakes import FakeKernelError, FakeLauncher, FakeRunner

from agent.decision.qtable import QTable
from tools import executor as ex
from tools import finetune as ft
from tools import finetune_parallel as fp


@dataclass
class SlowFirstLauncher(FakeLauncher):
    """Episode 1's kernel takes longest, so in a pool episode 2 finishes first."""

    def __call__(self, rcrs_home, map, **kwargs):
        if str(kwargs.get("run_dir", "")).endswith("episode-001"):
            time.sleep(0.5)
        return super().__call__(rcrs_home, map, **kwargs)


def start_table(tmp_path) -> str:
    t = QTable.zeros()
    t.epsilon.current = 0.5
    return t.save(tmp_path / "pre.npz")


def finetune(tmp_path, name: str, executor, kernels: int) -> tuple[QTable, list[ft.EpisodeRow]]:
    out = tmp_path / f"{name}.npz"
    settings = ft.settings_for(map="test", scenario=None, brigades="all", seed=7, think_time_ms=None,
                               timesteps=None, qtable_in=start_table(tmp_path))
    play = ft.LiveEpisode(rcrs_home=tmp_path, map="test", run_root=tmp_path / f"{name}-runs",
                          launch=SlowFirstLauncher(), run_brigades=FakeRunner(), failures=(FakeKernelError,),
                          kernel_seed_base=ft.finetune_kernel_seed_base(7))
    req = ft.FinetuneRequest(out=out, episodes=4, settings=settings)
    result = fp.run_finetune_parallel(req, play, executor, kernels=kernels)
    return QTable.load(out), result.state.rows


def without_wall(rows):
    # Not the score: the fake kernel scores by how often *its* process launched (each pool worker counts alone).
    return [(r.episode, r.reward_sum, r.epsilon, r.steps, r.extinguish_commands) for r in rows]


def test_updates_apply_in_episode_order_whatever_order_episodes_finish(tmp_path):
    serial_table, serial_rows = finetune(tmp_path, "serial", ex.SerialExecutor(), kernels=2)
    pool = ex.ProcessPool(2)
    try:
        seen: list[int] = []
        original = pool.run

        def run(tasks, on_done=None, **kw):
            return original(tasks, lambda i, t, r: seen.append(i), **kw)

        pool.run = run
        pool_table, pool_rows = finetune(tmp_path, "pool", pool, kernels=2)
    finally:
        pool.close()
    assert seen[:2] == [1, 0], "episode 2 finished before episode 1"
    np.testing.assert_array_equal(pool_table.values, serial_table.values)
    np.testing.assert_array_equal(pool_table.visits, serial_table.visits)
    assert without_wall(pool_rows) == without_wall(serial_rows)
    assert [r.epsilon for r in serial_rows] == [0.5, 0.45, 0.405, 0.5 * 0.9**3]
    assert pool_table.provenance["finetune"]["kernels_at_once"] == 2
    assert pool_table.visits.sum() > 0


def test_one_episode_replayed_onto_its_snapshot_is_the_table_it_learnt_online(tmp_path):
    snapshot = QTable.load(start_table(tmp_path))
    play = ft.LiveEpisode(rcrs_home=tmp_path, map="test", run_root=tmp_path / "runs", launch=FakeLauncher(),
                          run_brigades=FakeRunner(), failures=(FakeKernelError,))
    copy = snapshot.copy()
    learner = fp.RecordingSarsa(copy, copy.alpha, copy.gamma, 0.5, fp.episode_rng(7, 1))
    play(episode=1, attempt=1, learner=learner)
    assert learner.recorded, "the fake episode made SARSA updates"
    fp.replay(snapshot, learner.recorded)
    np.testing.assert_array_equal(snapshot.values, copy.values)
    np.testing.assert_array_equal(snapshot.visits, copy.visits)
    assert snapshot.epsilon.current == 0.5, "replaying updates leaves the run's ε schedule alone"


def test_a_round_with_a_failed_episode_commits_nothing_and_resume_continues(tmp_path):
    out = tmp_path / "ft.npz"
    settings = ft.settings_for(map="test", scenario=None, brigades="all", seed=7, think_time_ms=None,
                               timesteps=None, qtable_in=start_table(tmp_path))
    # Launch calls 3 and 4 (episode 3, both attempts) fail: round 1 commits, round 2 stops.
    launcher = FakeLauncher(launch_errors={3: FakeKernelError("no kernel"), 4: FakeKernelError("no kernel")})
    play = ft.LiveEpisode(rcrs_home=tmp_path, map="test", run_root=tmp_path / "runs", launch=launcher,
                          run_brigades=FakeRunner(), failures=(FakeKernelError,))
    req = ft.FinetuneRequest(out=out, episodes=4, settings=settings)
    try:
        fp.run_finetune_parallel(req, play, ex.SerialExecutor(), kernels=2)
    except ft.FinetuneStopped as exc:
        assert "episode 3 failed twice" in str(exc) and "--resume" in str(exc)
    else:
        raise AssertionError("the run should have stopped")
    assert ft.load_state(ft.state_path_for(out)).episodes_done == 2
    play.launch = FakeLauncher()
    done = fp.run_finetune_parallel(ft.FinetuneRequest(out=out, episodes=4, settings=None, resume=True), play,
                                    ex.SerialExecutor(), kernels=2)
    assert done.state.episodes_done == 4 and done.newly_done == 2


def test_finetune_cli_with_two_kernels_needs_netns_and_commits_every_episode(tmp_path, monkeypatch, capsys):
    import json

    from agent import client
    from tools import cli, kernel

    # The fakes stand in for the launcher and the client (the episode object itself travels to the workers).
    monkeypatch.setattr(kernel, "launch", FakeLauncher())
    monkeypatch.setattr(client, "run_brigades_sync", FakeRunner())
    out = tmp_path / "ft.npz"
    base = ["finetune", "--rcrs-home", str(tmp_path), "--out", str(out), "--map", "test",
            "--qtable", str(start_table(tmp_path)), "--episodes", "3", "--kernels", "2"]
    assert cli.main(base) == 2
    assert "--netns" in capsys.readouterr().err
    assert cli.main([*base, "--netns", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [r["episode"] for r in summary["rows"]] == [1, 2, 3]
    assert QTable.load(out).provenance["finetune"]["kernels_at_once"] == 2
