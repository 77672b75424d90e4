"""The fine-tuning loop against a fake episode: commits, resume after crashes anywhere, atomic saves, retry-once.

The fake episode learns deterministically from the loop's RNG (it adds random numbers to the table, as SARSA
would change it) and reports a score drawn from the same RNG, so an interrupted-and-resumed run must end with
exactly the table, CSV and RNG state of an uninterrupted run with the same seed.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from agent.decision.qtable import QTable
from agent.decision.sarsa import Sarsa
from tools import finetune as ft


class Crash(BaseException):
    """A simulated process death (not an `Exception`, so nothing in the loop may catch it)."""


class FakeEpisode:
    def __init__(self, fail: dict[tuple[int, int], str] | None = None, crash_at: int | None = None) -> None:
        self.fail = fail or {}
        self.crash_at = crash_at
        self.calls: list[tuple[int, int, float]] = []

    def __call__(self, *, episode: int, attempt: int, learner: Sarsa) -> ft.EpisodeOutcome:
        self.calls.append((episode, attempt, learner.epsilon))
        noise = learner.rng.random(learner.q.values.shape)
        learner.q.values += noise  # learning happens in place, before any failure
        if (episode, attempt) in self.fail:
            raise ft.EpisodeFailed(self.fail[(episode, attempt)])
        if episode == self.crash_at:
            raise Crash()
        score = float(learner.rng.random())
        return ft.EpisodeOutcome(score=score, building_term=score / 2, civilian_term=2.0, steps=300,
                                 reward_sum=-float(noise.sum()), extinguish_commands=episode * 10, brigades=2)


@pytest.fixture
def start_table(tmp_path: Path) -> Path:
    table = QTable.zeros()
    table.epsilon.initial = table.epsilon.current = 0.5
    return table.save(tmp_path / "pretrained.npz")


def _request(tmp_path: Path, start_table: Path, episodes: int, *, resume: bool = False,
             out: str = "ft.npz", seed: int = 7) -> ft.FinetuneRequest:
    settings = ft.settings_for(map="test", scenario=None, brigades="all", seed=seed, think_time_ms=None,
                               timesteps=None, qtable_in=start_table)
    return ft.FinetuneRequest(out=tmp_path / out, episodes=episodes, settings=settings, resume=resume)


def _csv_scores(path: Path) -> list[tuple[int, float]]:
    return [(int(r["episode"]), float(r["score"])) for r in ft.read_csv_rows(path)]


def _reference(tmp_path: Path, start_table: Path, episodes: int) -> ft.FinetuneResult:
    return ft.run_finetune(_request(tmp_path, start_table, episodes, out="reference.npz"), FakeEpisode())


def test_episode_loop_commits_table_state_and_csv(tmp_path, start_table):
    play = FakeEpisode()
    result = ft.run_finetune(_request(tmp_path, start_table, 4), play)
    out = tmp_path / "ft.npz"
    assert [c[:2] for c in play.calls] == [(1, 1), (2, 1), (3, 1), (4, 1)]
    # ε decays by the table's factor once per episode, starting from the input table's schedule.
    assert [c[2] for c in play.calls] == pytest.approx([0.5, 0.45, 0.405, 0.3645])
    table = QTable.load(out)
    assert table.epsilon.current == pytest.approx(0.5 * 0.9**4)
    assert table.provenance["finetune"]["episodes"] == 4
    assert table.provenance["finetune"]["from_table"] == "pretrained.npz"
    assert "/" not in table.provenance["finetune"]["map"]
    # Fine-tuned in the kernel's fire-era world, recorded once (not nested per episode); the start table
    # recorded none.
    assert table.world_profile == "fire-era"
    assert table.provenance["world"] == {"profile": "fire-era", "perception": "los", "ignitions": "profile",
                                         "simulator": "rcrs-server"}
    assert float(table.values.sum()) > 0  # the episodes' learning reached the saved table
    state = ft.load_state(ft.state_path_for(out))
    assert state.episodes_done == 4 and state.table_sha256 == ft.sha256_of(out)
    rows = ft.read_csv_rows(result.csv_path)
    assert [int(r["episode"]) for r in rows] == [1, 2, 3, 4]
    assert [int(r["extinguish_commands"]) for r in rows] == [10, 20, 30, 40]
    assert tuple(rows[0]) == ft.CSV_FIELDS
    assert not ft.pending_path_for(out).exists()


def test_refuses_to_overwrite_or_to_resume_nothing(tmp_path, start_table):
    ft.run_finetune(_request(tmp_path, start_table, 1), FakeEpisode())
    with pytest.raises(ft.FinetuneError, match="--resume"):
        ft.run_finetune(_request(tmp_path, start_table, 2), FakeEpisode())
    with pytest.raises(ft.FinetuneError, match="nothing to resume"):
        ft.run_finetune(_request(tmp_path, start_table, 2, resume=True, out="other.npz"), FakeEpisode())


def test_resume_with_changed_settings_is_refused(tmp_path, start_table):
    ft.run_finetune(_request(tmp_path, start_table, 1), FakeEpisode())
    with pytest.raises(ft.FinetuneError, match="seed"):
        ft.run_finetune(_request(tmp_path, start_table, 2, resume=True, seed=8), FakeEpisode())


@pytest.mark.parametrize("crash_at", [1, 3])
def test_resume_after_crash_mid_episode_matches_an_uninterrupted_run(tmp_path, start_table, crash_at):
    reference = _reference(tmp_path, start_table, 5)
    with pytest.raises(Crash):
        ft.run_finetune(_request(tmp_path, start_table, 5), FakeEpisode(crash_at=crash_at))
    out = tmp_path / "ft.npz"
    assert ft.load_state(ft.state_path_for(out)).episodes_done == crash_at - 1
    play = FakeEpisode()
    result = ft.run_finetune(_request(tmp_path, start_table, 5, resume=True), play)
    assert [c[0] for c in play.calls] == list(range(crash_at, 6))  # no episode lost, none played twice
    np.testing.assert_array_equal(QTable.load(out).values, QTable.load(reference.out).values)
    assert _csv_scores(result.csv_path) == _csv_scores(reference.csv_path)
    assert result.state.rng_state == reference.state.rng_state


def test_resume_can_extend_the_target(tmp_path, start_table):
    reference = _reference(tmp_path, start_table, 4)
    ft.run_finetune(_request(tmp_path, start_table, 2), FakeEpisode())
    result = ft.run_finetune(_request(tmp_path, start_table, 4, resume=True), FakeEpisode())
    assert result.newly_done == 2
    np.testing.assert_array_equal(QTable.load(result.out).values, QTable.load(reference.out).values)


# Each step of a commit: (object, attribute) performing it, which of its calls belong to a commit, and
# the call number that is the third episode's commit (the state file is also written once when a run opens).
COMMIT_STEPS = {
    "table": ((QTable, "save"), lambda out, args: Path(args[1]) == ft.pending_path_for(out), 3),
    "state": ((ft, "save_state"), lambda out, args: Path(args[0]) == ft.state_path_for(out), 4),
    "rename": ((ft.os, "replace"), lambda out, args: Path(args[1]) == out, 3),
    "csv": ((ft, "append_csv_row"), lambda out, args: True, 3),
}


@pytest.mark.parametrize("step", list(COMMIT_STEPS))
def test_crash_inside_a_commit_loses_and_duplicates_nothing(tmp_path, start_table, monkeypatch, step):
    reference = _reference(tmp_path, start_table, 4)
    out = tmp_path / "ft.npz"
    (owner, name), belongs, kill_at = COMMIT_STEPS[step]
    real = getattr(owner, name)
    seen = {"n": 0}

    def killer(*args, **kwargs):
        if belongs(out, args):
            seen["n"] += 1
            if seen["n"] == kill_at:
                raise Crash()  # the process dies just before this step of episode 3's commit
        return real(*args, **kwargs)

    monkeypatch.setattr(owner, name, killer)
    with pytest.raises(Crash):
        ft.run_finetune(_request(tmp_path, start_table, 4), FakeEpisode())
    monkeypatch.undo()

    committed = ft.load_state(ft.state_path_for(out)).episodes_done
    assert committed == (2 if step in ("table", "state") else 3)
    play = FakeEpisode()
    result = ft.run_finetune(_request(tmp_path, start_table, 4, resume=True), play)
    assert [c[0] for c in play.calls] == list(range(committed + 1, 5))
    np.testing.assert_array_equal(QTable.load(out).values, QTable.load(reference.out).values)
    assert _csv_scores(result.csv_path) == _csv_scores(reference.csv_path)
    assert not ft.pending_path_for(out).exists()


def test_crash_while_writing_the_table_leaves_the_old_one_intact(tmp_path, start_table, monkeypatch):
    ft.run_finetune(_request(tmp_path, start_table, 2), FakeEpisode())
    out = tmp_path / "ft.npz"
    before = QTable.load(out).values.copy()
    before_bytes = out.read_bytes()

    real_fsync = os.fsync

    pending_temp = "." + ft.pending_path_for(out).name + "."
    died = []

    def dying_fsync(fd):
        # QTable.save fsyncs its temp file after writing it: die there, with the bytes half-persisted.
        if any(n.startswith(pending_temp) for n in os.listdir(tmp_path)):
            died.append(True)
            raise Crash()
        return real_fsync(fd)

    monkeypatch.setattr(os, "fsync", dying_fsync)
    with pytest.raises(Crash):
        ft.run_finetune(_request(tmp_path, start_table, 3, resume=True), FakeEpisode())
    monkeypatch.undo()
    assert died  # the crash happened inside the table's save, not elsewhere
    assert out.read_bytes() == before_bytes
    np.testing.assert_array_equal(QTable.load(out).values, before)
    result = ft.run_finetune(_request(tmp_path, start_table, 3, resume=True), FakeEpisode())
    assert result.state.episodes_done == 3


def test_a_table_changed_behind_the_runs_back_is_refused(tmp_path, start_table):
    ft.run_finetune(_request(tmp_path, start_table, 1), FakeEpisode())
    out = tmp_path / "ft.npz"
    table = QTable.load(out)
    table.values[0, 0] += 1.0
    table.save(out)
    with pytest.raises(ft.FinetuneError, match="changed outside this run"):
        ft.run_finetune(_request(tmp_path, start_table, 2, resume=True), FakeEpisode())


def test_a_damaged_state_file_is_one_clear_error(tmp_path, start_table):
    ft.run_finetune(_request(tmp_path, start_table, 1), FakeEpisode())
    state = ft.state_path_for(tmp_path / "ft.npz")
    state.write_text(state.read_text()[:40])
    with pytest.raises(ft.FinetuneError, match="not valid JSON"):
        ft.run_finetune(_request(tmp_path, start_table, 2, resume=True), FakeEpisode())


def test_failed_episode_is_retried_once_from_the_last_commit(tmp_path, start_table):
    reference = _reference(tmp_path, start_table, 3)
    play = FakeEpisode(fail={(2, 1): "kernel died"})
    result = ft.run_finetune(_request(tmp_path, start_table, 3), play)
    assert [c[:2] for c in play.calls] == [(1, 1), (2, 1), (2, 2), (3, 1)]
    assert play.calls[1][2] == play.calls[2][2]  # the retry explores with the same ε
    # The failed attempt's learning was discarded: the result equals a run without the failure.
    np.testing.assert_array_equal(QTable.load(result.out).values, QTable.load(reference.out).values)
    assert [r.attempts for r in result.state.rows] == [1, 2, 1]
    assert result.state.failures == ["episode 2 attempt 1: kernel died"]


def test_second_failure_stops_the_run_and_resume_continues(tmp_path, start_table):
    reference = _reference(tmp_path, start_table, 3)
    play = FakeEpisode(fail={(2, 1): "no fire brigade connected", (2, 2): "kernel died"})
    with pytest.raises(ft.FinetuneStopped, match="episode 2 failed twice.*no fire brigade.*kernel died"):
        ft.run_finetune(_request(tmp_path, start_table, 3), play)
    out = tmp_path / "ft.npz"
    state = ft.load_state(ft.state_path_for(out))
    assert state.episodes_done == 1 and len(state.failures) == 2
    result = ft.run_finetune(_request(tmp_path, start_table, 3, resume=True), FakeEpisode())
    np.testing.assert_array_equal(QTable.load(out).values, QTable.load(reference.out).values)
    assert [int(r["episode"]) for r in ft.read_csv_rows(result.csv_path)] == [1, 2, 3]


def test_progress_lines_carry_bar_and_eta():
    import io

    stream = io.StringIO()
    progress = ft.Progress(4, stream=stream)
    rows = []
    for k in (1, 2):
        row = ft.EpisodeRow(episode=k, score=1.5, building_term=0.5, civilian_term=1.0, reward_sum=-10,
                            epsilon=0.1, steps=300, wall_s=60.0, extinguish_commands=5, brigades=2, attempts=1)
        rows.append(row)
        progress.done(row, rows)
    lines = stream.getvalue().splitlines()
    assert "episode   2/4 [" + "#" * 12 + "-" * 12 + "]" in lines[1]
    assert lines[1].endswith("ETA 2m00s")


def test_compare_tables_counts_live_updates_and_greedy_flips():
    before = QTable.zeros()
    before.values[3] = [1.0, 0.0, 0.0, 0.0]
    before.values[4] = [0.0, 2.0, 0.0, 0.0]
    after = before.copy()
    after.values[3] = [1.0, 0.0, 5.0, 0.0]  # known state, greedy flips 0 -> 2
    after.values[4, 0] = 1.0  # known state, greedy stays 1
    after.values[9, 1] = -1.0  # a state training never saw
    change = ft.compare_tables(before, after)
    assert change["states_known_before"] == 2
    assert change["states_updated_live"] == 3
    assert change["updated_and_known_before"] == 2 and change["updated_new"] == 1
    assert change["greedy_action_changed"] == 1
    assert change["mean_abs_change"] == pytest.approx((5 + 1 + 1) / 3)
