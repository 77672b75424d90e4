"""Fine-tuning with N kernels at once against one table (`firebrigade finetune --kernels N`), reproducibly.

Sequential fine-tuning (`tools.finetune.run_finetune`, the default) plays one episode after another, each
from the table the previous one left. With N kernels, episodes are played in rounds of N: every episode of
a round starts from the same committed table (a snapshot) and learns online in its own copy, exactly as a
sequential episode would from that table, while it records every SARSA update it makes (state, action,
reward, next state and action). When the round is done, the recorded updates are applied to the one table
**in episode order** — episode k's updates after those of episodes 1 … k − 1, each update's TD target read
from the table as it is then — and each episode is committed as in a sequential run (table, state file,
CSV row). So the table depends only on what the episodes saw, never on which kernel finished first.

Reproducible from the seed: episode e explores with its own Generator seeded ``[seed, e]`` and uses
ε = ε₀ · decay^(e − 1), its kernel gets seed ``base + e`` (as sequential fine-tuning), and a retry replays
the same snapshot and Generator. With ``kernels=1`` this is a sequential run with these per-episode seeds,
the reference a run with N kernels is compared with (`compare_tables`): what the stale snapshot changes.

A round that is interrupted commits nothing of its own; a resumed run starts its next round at the first
uncommitted episode (so a resumed run's round boundaries may differ from an uninterrupted one's).
"""

from __future__ import annotations

import io
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agent.decision.qtable import QTable
from agent.decision.sarsa import Sarsa
from tools import finetune as ft

Update = tuple[int, int, float, int | None, int | None, bool]  # (s, a, r, s', a', terminal)


class RecordingSarsa(Sarsa):
    """SARSA that also records every update it applies, so they can be replayed onto another table."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.recorded: list[Update] = []

    def update(self, s: int, a: int, r: float, s_next: int | None, a_next: int | None,
               terminal: bool = False) -> float:
        self.recorded.append((int(s), int(a), float(r), None if s_next is None else int(s_next),
                              None if a_next is None else int(a_next), bool(terminal)))
        return super().update(s, a, r, s_next, a_next, terminal)


def replay(table: QTable, updates: Sequence[Update]) -> None:
    """Apply recorded updates to `table` in order (eq. 1 with the table's α and γ; ε is left alone)."""
    schedule = table.epsilon
    learner = Sarsa(table, table.alpha, table.gamma, 0.0, None, 0.0, schedule.decay)
    table.epsilon = schedule  # the constructor writes a schedule of its own: keep the run's
    for s, a, r, s_next, a_next, terminal in updates:
        learner.update(s, a, r, s_next, a_next, terminal)


def episode_rng(seed: int, episode: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), int(episode)])


def epsilon_of(first: float, decay: float, floor: float, episode: int) -> float:
    """ε of episode `episode` (1-based) of a run whose first episode used `first`."""
    eps = float(first)
    for _ in range(episode - 1):
        eps = max(floor, eps * decay)
    return eps


@dataclass
class PlayedEpisode:
    episode: int
    outcome: ft.EpisodeOutcome
    updates: list[Update]
    attempts: int
    wall_s: float
    failures: list[str]


def play_recorded(play: ft.PlayEpisode, episode: int, snapshot: QTable, epsilon: float, seed: int,
                  fresh_netns: bool = False) -> PlayedEpisode:
    """One episode from `snapshot` (a copy learns online), its updates recorded; retried once from the same
    snapshot and Generator. The unit of work of parallel fine-tuning, wherever it runs."""
    if fresh_netns:
        from tools.kernel.netns import enter_loopback_namespace

        enter_loopback_namespace(fresh=True)
    failures: list[str] = []
    t0 = time.monotonic()
    for attempt in (1, 2):
        table = snapshot.copy()
        s = table.epsilon
        learner = RecordingSarsa(table, table.alpha, table.gamma, epsilon, episode_rng(seed, episode), s.floor,
                                 s.decay)
        try:
            outcome = play(episode=episode, attempt=attempt, learner=learner)
        except ft.EpisodeFailed as exc:
            failures.append(f"episode {episode} attempt {attempt}: {exc or type(exc).__name__}")
            continue
        return PlayedEpisode(episode, outcome, learner.recorded, attempt, time.monotonic() - t0, failures)
    raise ft.FinetuneStopped(f"episode {episode} failed twice ({'; '.join(failures)})")


def run_finetune_parallel(req: ft.FinetuneRequest, play: ft.PlayEpisode, executor: Any, *, kernels: int,
                          progress: ft.Progress | None = None, isolate: bool = False,
                          clock: Callable[[], float] = time.monotonic) -> ft.FinetuneResult:
    """Rounds of `kernels` episodes on `executor` until `req.episodes` are committed (module docstring)."""
    from tools.executor import Task, TaskFailed

    if kernels < 1:
        raise ft.FinetuneError(f"--kernels must be ≥ 1, got {kernels}")
    state, table = ft._open_run(req)
    out = req.out
    progress = progress or ft.Progress(req.episodes, stream=io.StringIO())
    if state.episodes_done:
        progress.note(f"resuming after episode {state.episodes_done} of {state.episodes_target}")
    start_done = state.episodes_done
    seed = state.settings.seed
    first_eps = state.rows[0].epsilon if state.rows else state.epsilon
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = state.rng_state  # unused here (episodes have their own), kept in the state file
    while state.episodes_done < state.episodes_target:
        first = state.episodes_done + 1
        episodes = range(first, min(first + kernels, state.episodes_target + 1))
        s = table.epsilon
        snapshot = table.copy()
        tasks = [Task(f"episode {e}", play_recorded,
                      (play, e, snapshot, epsilon_of(first_eps, s.decay, s.floor, e), seed, isolate),
                      isolate=isolate) for e in episodes]
        for e in episodes:
            progress.started(e, 1)
        results = executor.run(tasks, stop_on_failure=True)
        for r in results:
            for f in getattr(r, "failures", []):
                state.failures.append(f)
                progress.note(f)
        failed = next((r for r in results if not isinstance(r, PlayedEpisode)), None)
        if failed is not None:
            ft.save_state(ft.state_path_for(out), state)
            reason = failed.reason if isinstance(failed, TaskFailed) else "not started"
            raise ft.FinetuneStopped(f"{failed.key}: {reason}; {state.episodes_done} episodes are committed in "
                                     f"{out}; fix the cause and rerun with --resume")
        for played in results:  # in episode order, whatever order they finished in
            replay(table, played.updates)
            eps = epsilon_of(first_eps, s.decay, s.floor, played.episode)
            o = played.outcome
            row = ft.EpisodeRow(episode=played.episode, score=o.score, building_term=o.building_term,
                                civilian_term=o.civilian_term, reward_sum=o.reward_sum, epsilon=eps, steps=o.steps,
                                wall_s=played.wall_s, extinguish_commands=o.extinguish_commands,
                                brigades=o.brigades, attempts=played.attempts)
            next_eps = max(s.floor, eps * s.decay)
            table.epsilon.current = next_eps
            ft._stamp_provenance(table, state, played.episode)
            table.provenance["finetune"]["kernels_at_once"] = kernels
            state = ft._commit(out, state, table, row, rng, next_eps)
            progress.done(row, state.rows)
    return ft.FinetuneResult(state=state, out=out, csv_path=Path(state.csv_path),
                             newly_done=state.episodes_done - start_done)


def compare_tables(a: QTable, b: QTable) -> dict:
    """How two fine-tuned tables differ: entries and states that differ, greedy actions that differ."""
    diff = a.values != b.values
    return {"entries_differing": int(diff.sum()), "states_differing": int(diff.any(axis=1).sum()),
            "greedy_action_differs": int((a.greedy_actions() != b.greedy_actions()).sum()),
            "max_abs_difference": float(np.abs(a.values - b.values).max())}


@dataclass
class SimLiteEpisode:
    """`PlayEpisode` in sim_lite instead of a kernel: episode e plays evaluation case e of `scenario` (by
    default the real test map under its own config). An offline stand-in to measure what rounds of N
    episodes change in the table (`bench parallel --finetune`), without Java."""

    scenario: str = "test-3fires"

    def __call__(self, *, episode: int, attempt: int, learner: Sarsa) -> ft.EpisodeOutcome:
        from agent.decision.policy import QPolicy
        from sim_lite.env import run_episode
        from tools import evaluation
        from tools.training import make_env

        case = evaluation.make_cases(evaluation.scenario_families()[self.scenario], 1, 2, episode)[0]
        case.city.scenario = case.placement
        env = make_env(case.city, n_brigades=len(case.placement.fire_brigades), fire_config=case.fire_config,
                       steps=case.steps)
        policy = QPolicy(learner.q, learner=learner)
        result = run_episode(env, policy, case.seed)
        s = result.score
        return ft.EpisodeOutcome(score=float(result.legacy), building_term=float(s["building_term"]),
                                 civilian_term=float(s["civilian_term"]), steps=int(result.steps),
                                 reward_sum=float(result.reward_sum), extinguish_commands=int(result.extinguish_accepted),
                                 brigades=len(case.placement.fire_brigades))
