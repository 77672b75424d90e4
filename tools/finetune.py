"""Fine-tuning a pretrained Q-table against the real kernel (seed §5.2: 50 episodes on the real server).

One episode: start a fire-era kernel, connect the brigades with SARSA learning on (one shared table and
learner), play the run to its end, read the kernel's final score. After each completed episode the run
*commits*: the table, the state file and one CSV row. The loop is written so that an interrupted run (Ctrl-C,
a crash, the machine going down) loses at most the episode in flight and never counts one twice.

Files beside ``OUT`` (the fine-tuned table):

- ``OUT`` — the table after the last committed episode (a `QTable` ``.npz``).
- ``OUT.state.json`` — the commit record: episodes done, ε for the next episode, the RNG state, every CSV row
  so far, the run's settings and the SHA-256 of the table that goes with it.
- ``OUT.pending.npz`` — exists only between two steps of a commit (see `_commit`).
- the CSV (``--csv``, default ``OUT.csv``) — one row per committed episode, appended; rewritten from the
  state file on resume, so a row written by a crashed commit can never survive twice.

Commit order (the state file is the single commit point):

1. write the new table to ``OUT.pending.npz`` (atomically);
2. write the state file (atomically) naming the pending table's hash — the episode now counts;
3. rename ``OUT.pending.npz`` over ``OUT``;
4. append the CSV row.

On resume, a pending table whose hash the state names is finished (step 3 again); a pending table the state
does not name belongs to an episode that never committed and is thrown away; ``OUT`` must match the hash.

A failed episode (the kernel does not start or dies, no brigade connects, the run ends without a score) is
retried once from the table and RNG state of the last commit. A second failure stops the run with a message
naming both failures (`FinetuneStopped`); the committed state is intact and ``--resume`` continues. We stop
rather than skip: two failures in a row nearly always mean the set-up is broken (a port, a missing jar, a
full disk), and skipping would quietly burn the remaining episodes without learning anything.
"""

from __future__ import annotations

import csv
import hashlib
import inspect
import io
import json
import logging
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Protocol, TextIO

import numpy as np

from agent.atomic import atomic_write, replace_durably
from agent.decision.policy import QPolicy
from agent.decision.qtable import QTable, QTableError
from agent.decision.sarsa import Sarsa
from sim_lite.world_profile import check_played_in
from tools.executor import format_duration

log = logging.getLogger(__name__)

STATE_FORMAT = "firebrigade-finetune-state"
STATE_VERSION = 1
FINETUNE_KERNEL_SEEDS = 100_000  # fine-tuning episodes never replay an evaluation seed (1..N)
#: An episode whose brigades missed the think time in more than this share of brigade-steps (kernel's count)
#: is not a valid episode: it fails (and is retried) instead of being learnt from or counted.
MAX_MISSED_FRACTION = 0.01


# --------------------------------------------------------------------------------------------------------------
# What one episode produces, and the CSV row it becomes


@dataclass(frozen=True)
class EpisodeOutcome:
    """What a played episode reports back to the loop."""

    score: float
    building_term: float
    civilian_term: float
    steps: int
    reward_sum: float
    extinguish_commands: int
    brigades: int
    # The kernel's count (KernelResult): brigade-steps, those with no command in time, and per brigade id.
    brigade_steps: int = 0
    missed_brigade_steps: int = 0
    missed_by_brigade: dict[str, int] = field(default_factory=dict)


def missed_text(by_brigade: dict[str, int]) -> str:
    """Per-brigade missed steps as one CSV cell: ``id:n`` pairs joined by spaces (brigades with none too)."""
    return " ".join(f"{b}:{n}" for b, n in sorted(by_brigade.items(), key=lambda kv: int(kv[0])))


@dataclass(frozen=True)
class EpisodeRow:
    """One CSV row: a committed episode."""

    episode: int  # 1-based
    score: float
    building_term: float
    civilian_term: float
    reward_sum: float
    epsilon: float  # ε used during this episode
    steps: int
    wall_s: float
    extinguish_commands: int
    brigades: int
    attempts: int  # 1, or 2 when the first try failed
    brigade_steps: int = 0  # the kernel's count of brigade-steps, and those whose command missed the think time
    missed_brigade_steps: int = 0
    missed_by_brigade: str = ""  # `missed_text`: "id:n id:n ..."

    def to_json(self) -> dict:
        """JSON has no NaN: a term the kernel could not give is stored as null."""
        return {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in asdict(self).items()}

    @staticmethod
    def from_json(data: dict) -> EpisodeRow:
        kinds = {f.name: f.type for f in fields(EpisodeRow)}
        missing = {"brigade_steps": 0, "missed_brigade_steps": 0, "missed_by_brigade": ""}  # older state files
        data = {**missing, **data}
        return EpisodeRow(**{k: (int(data[k]) if kinds[k] == "int" else str(data[k]) if kinds[k] == "str"
                                 else float("nan") if data[k] is None else float(data[k])) for k in kinds})


CSV_FIELDS = tuple(f.name for f in fields(EpisodeRow))


def _csv_values(row: EpisodeRow) -> list[str]:
    out = []
    for name in CSV_FIELDS:
        v = getattr(row, name)
        out.append(str(v) if isinstance(v, (int, str)) else f"{v:.6g}")
    return out


class EpisodeFailed(Exception):
    """An episode that did not reach a final score: the kernel or the agent failed. Retried once."""


class FinetuneStopped(Exception):
    """The run stopped before its target (an episode failed twice); the committed state is intact."""


class PlayEpisode(Protocol):
    """Plays one episode with `learner` (which updates `learner.q` in place); raises `EpisodeFailed`."""

    def __call__(self, *, episode: int, attempt: int, learner: Sarsa) -> EpisodeOutcome: ...


# --------------------------------------------------------------------------------------------------------------
# Settings and the state file


@dataclass(frozen=True)
class RunSettings:
    """What defines a fine-tuning run; a resume must not change any of these (episodes may grow)."""

    map: str
    scenario: str | None
    brigades: str  # "all" or a count, as text
    seed: int
    think_time_ms: int | None
    timesteps: int | None
    qtable_in: str  # absolute path of the starting table
    qtable_in_sha256: str
    team: str = "radio"  # `agent.team.TEAM_MODES` (state files from before the option played radio)

    def differences(self, other: RunSettings) -> list[str]:
        return [f"{k}: state has {v!r}, now {getattr(other, k)!r}"
                for k, v in asdict(self).items() if getattr(other, k) != v]


@dataclass
class FinetuneState:
    settings: RunSettings
    episodes_target: int
    csv_path: str
    episodes_done: int = 0
    epsilon: float = 0.0  # ε for the next episode
    rng_state: dict = field(default_factory=dict)
    table_sha256: str | None = None  # hash of OUT after the last commit; None before the first
    rows: list[EpisodeRow] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)  # every failed attempt, for the record

    def to_json(self) -> dict:
        return {
            "format": STATE_FORMAT,
            "format_version": STATE_VERSION,
            "settings": asdict(self.settings),
            "episodes_target": self.episodes_target,
            "csv_path": self.csv_path,
            "episodes_done": self.episodes_done,
            "epsilon": self.epsilon,
            "rng_state": self.rng_state,
            "table_sha256": self.table_sha256,
            "rows": [r.to_json() for r in self.rows],
            "failures": self.failures,
        }

    @staticmethod
    def from_json(data: dict, source: Path) -> FinetuneState:
        def fail(what: str) -> FinetuneError:
            return FinetuneError(f"fine-tuning state {source}: {what}")

        if not isinstance(data, dict) or data.get("format") != STATE_FORMAT:
            raise fail("not a firebrigade fine-tuning state file")
        if data.get("format_version") != STATE_VERSION:
            raise fail(f"unknown format version {data.get('format_version')!r}")
        try:
            state = FinetuneState(
                settings=RunSettings(**data["settings"]),
                episodes_target=int(data["episodes_target"]),
                csv_path=str(data["csv_path"]),
                episodes_done=int(data["episodes_done"]),
                epsilon=float(data["epsilon"]),
                rng_state=dict(data["rng_state"]),
                table_sha256=data["table_sha256"],
                rows=[EpisodeRow.from_json(r) for r in data["rows"]],
                failures=[str(x) for x in data.get("failures", [])],
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise fail(f"bad content ({type(exc).__name__}: {exc})") from None
        if len(state.rows) != state.episodes_done or [r.episode for r in state.rows] != list(
                range(1, state.episodes_done + 1)):
            raise fail(f"{len(state.rows)} rows recorded for {state.episodes_done} episodes done")
        return state


class FinetuneError(Exception):
    """Bad input or inconsistent files: one clear message, nothing changed on disk."""


def state_path_for(out: Path) -> Path:
    return out.with_name(out.name + ".state.json")


def pending_path_for(out: Path) -> Path:
    return out.with_name(out.name + ".pending.npz")


def default_csv_for(out: Path) -> Path:
    return out.with_name(out.name + ".csv")


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_state(path: Path, state: FinetuneState) -> None:
    atomic_write(path, json.dumps(state.to_json(), indent=1, sort_keys=True, allow_nan=False) + "\n")


def load_state(path: Path) -> FinetuneState:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FinetuneError(f"no fine-tuning state at {path} (nothing to resume)") from None
    except OSError as exc:
        raise FinetuneError(f"fine-tuning state {path}: {exc.strerror}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FinetuneError(f"fine-tuning state {path}: not valid JSON ({exc})") from None
    return FinetuneState.from_json(data, path)


def csv_text(rows: Sequence[EpisodeRow]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIELDS)
    for r in rows:
        w.writerow(_csv_values(r))
    return buf.getvalue()


def append_csv_row(path: Path, row: EpisodeRow) -> None:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow(_csv_values(row))
    with open(path, "a", encoding="utf-8", newline="") as fh:
        fh.write(buf.getvalue())
        fh.flush()
        os.fsync(fh.fileno())


def read_csv_rows(path: Path) -> list[dict[str, str]]:
    with open(path, encoding="utf-8", newline="") as fh:
        return list(csv.DictReader(fh))


# --------------------------------------------------------------------------------------------------------------
# Progress on stderr


class Progress:
    """One line per episode with a bar and an ETA; on a terminal also a live line while an episode runs."""

    def __init__(self, total: int, stream: TextIO | None = None, clock: Callable[[], float] = time.monotonic,
                 width: int = 24) -> None:
        self.total = total
        self.stream = stream if stream is not None else sys.stderr
        self.clock = clock
        self.width = width
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())

    def bar(self, done: int) -> str:
        filled = int(round(self.width * done / max(1, self.total)))
        return "[" + "#" * filled + "-" * (self.width - filled) + "]"

    @staticmethod
    def eta(walls: Sequence[float], remaining: int) -> str:
        """Time left for `remaining` items at the mean wall time of the last ten measured ones."""
        if not walls or remaining <= 0:
            return "--" if remaining > 0 else "0s"
        return format_duration(remaining * float(np.mean(walls[-10:])))

    def started(self, episode: int, attempt: int) -> None:
        if self.tty:
            again = " (retry)" if attempt > 1 else ""
            self.stream.write(f"\repisode {episode}/{self.total}{again} running …\x1b[K")
            self.stream.flush()

    def failed(self, episode: int, attempt: int, reason: str) -> None:
        self._line(f"episode {episode}/{self.total} attempt {attempt} failed: {reason}")

    def done(self, row: EpisodeRow, rows: Sequence[EpisodeRow]) -> None:
        remaining = self.total - row.episode
        self._line(
            f"episode {row.episode:>3}/{self.total} {self.bar(row.episode)} score {row.score:7.3f} "
            f"(buildings {row.building_term:.3f}, civilians {row.civilian_term:.3f})  reward {row.reward_sum:9.1f}  "
            f"ε {row.epsilon:.3f}  steps {row.steps}  extinguish {row.extinguish_commands}  "
            f"{row.wall_s:5.1f} s  ETA {self.eta([r.wall_s for r in rows], remaining)}"
        )

    def note(self, text: str) -> None:
        self._line(text)

    def _line(self, text: str) -> None:
        prefix = "\r\x1b[K" if self.tty else ""
        self.stream.write(prefix + text + "\n")
        self.stream.flush()


# --------------------------------------------------------------------------------------------------------------
# The loop


@dataclass(frozen=True)
class FinetuneRequest:
    out: Path
    episodes: int
    settings: RunSettings | None  # None: take them from the state file (resume only)
    csv_path: Path | None = None
    resume: bool = False
    epsilon: float | None = None  # restart ε here; None: continue the input table's schedule


@dataclass
class FinetuneResult:
    state: FinetuneState
    out: Path
    csv_path: Path
    newly_done: int  # episodes committed by this invocation


def _open_run(req: FinetuneRequest) -> tuple[FinetuneState, QTable]:
    """Start a new run or reopen an interrupted one; repair a half-done commit. Returns state and table."""
    out = req.out
    state_path, pending = state_path_for(out), pending_path_for(out)
    if not req.resume:
        if state_path.exists():
            raise FinetuneError(f"{out} already has a fine-tuning state ({state_path.name}); "
                                "pass --resume to continue it, or choose another --out")
        if out.exists():
            raise FinetuneError(f"{out} exists; choose another --out (fine-tuning never overwrites a table)")
        if req.settings is None:
            raise FinetuneError("a new fine-tuning run needs --map and --qtable")
        table = _load_table(Path(req.settings.qtable_in))
        check_played_in(table.world_profile, "fire-era", f"Q-table {req.settings.qtable_in}")
        if req.epsilon is not None:
            table.epsilon.current = float(req.epsilon)
        csv_path = (req.csv_path or default_csv_for(out)).resolve()
        rng = np.random.default_rng(req.settings.seed)
        state = FinetuneState(settings=req.settings, episodes_target=req.episodes, csv_path=str(csv_path),
                              epsilon=float(table.epsilon.current), rng_state=rng.bit_generator.state)
        pending.unlink(missing_ok=True)
        atomic_write(csv_path, csv_text([]))
        save_state(state_path, state)
        return state, table

    state = load_state(state_path)
    if req.settings is not None:
        diff = state.settings.differences(req.settings)
        if diff:
            raise FinetuneError(f"--resume with different settings than the run in {state_path.name}: "
                                + "; ".join(diff))
    if req.csv_path is not None and req.csv_path.resolve() != Path(state.csv_path):
        raise FinetuneError(f"--csv {req.csv_path} differs from the run's CSV {state.csv_path}")
    if req.epsilon is not None:
        raise FinetuneError("--epsilon only applies to a new run; a resumed run continues its own schedule")
    state.episodes_target = req.episodes

    if state.table_sha256 is None:
        pending.unlink(missing_ok=True)  # an episode-1 commit that never reached its commit point
        start = Path(state.settings.qtable_in)
        if not start.is_file() or sha256_of(start) != state.settings.qtable_in_sha256:
            raise FinetuneError(f"the starting table {start} is missing or changed since the run began")
        table = _load_table(start)
        table.epsilon.current = state.epsilon
    else:
        if pending.exists() and sha256_of(pending) == state.table_sha256:
            log.info("finishing an interrupted commit: %s -> %s", pending.name, out.name)
            replace_durably(pending, out)
        else:
            pending.unlink(missing_ok=True)
        if not out.exists():
            raise FinetuneError(f"{out} is missing but {state_path.name} records "
                                f"{state.episodes_done} committed episodes")
        if sha256_of(out) != state.table_sha256:
            raise FinetuneError(f"{out} does not match {state_path.name} (its hash differs): the table was "
                                "changed outside this run; refusing to resume")
        table = _load_table(out)
    # The CSV is derived data: rebuild it from the commit record so it matches exactly.
    atomic_write(Path(state.csv_path), csv_text(state.rows))
    return state, table


def _load_table(path: Path) -> QTable:
    try:
        return QTable.load(path)
    except QTableError as exc:
        raise FinetuneError(str(exc)) from None


def _commit(out: Path, state: FinetuneState, table: QTable, row: EpisodeRow, rng: np.random.Generator,
            next_epsilon: float) -> FinetuneState:
    pending = pending_path_for(out)
    table.save(pending)
    new = FinetuneState(
        settings=state.settings,
        episodes_target=state.episodes_target,
        csv_path=state.csv_path,
        episodes_done=row.episode,
        epsilon=next_epsilon,
        rng_state=rng.bit_generator.state,
        table_sha256=sha256_of(pending),
        rows=[*state.rows, row],
        failures=state.failures,
    )
    save_state(state_path_for(out), new)  # the commit point
    replace_durably(pending, out)
    append_csv_row(Path(state.csv_path), row)
    return new


def _stamp_provenance(table: QTable, state: FinetuneState, episodes_done: int) -> None:
    """Say in the table how it was fine-tuned; names only, never a path of this machine."""
    s = state.settings
    table.record_world("fire-era", perception="los", ignitions="profile", simulator="rcrs-server")
    table.provenance["finetune"] = {
        "world": "rcrs-server (live kernel, fire-era profile)",
        "map": Path(s.map).name,
        "scenario": Path(s.scenario).name if s.scenario else None,
        "brigades": s.brigades,
        "team": s.team,
        "seed": s.seed,
        "episodes": episodes_done,
        "from_table": Path(s.qtable_in).name,
        "from_table_sha256": s.qtable_in_sha256,
    }


def run_finetune(req: FinetuneRequest, play: PlayEpisode, *, progress: Progress | None = None,
                 clock: Callable[[], float] = time.monotonic) -> FinetuneResult:
    """Play episodes until `req.episodes` are committed. Raises `FinetuneStopped` after a double failure."""
    state, table = _open_run(req)
    out = req.out
    progress = progress or Progress(req.episodes, stream=io.StringIO())
    if state.episodes_done:
        progress.note(f"resuming after episode {state.episodes_done} of {state.episodes_target} "
                      f"(ε {state.epsilon:.4f})")
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = state.rng_state
    start_done = state.episodes_done

    while state.episodes_done < state.episodes_target:
        episode = state.episodes_done + 1
        errors: list[str] = []
        outcome = None
        for attempt in (1, 2):
            table.epsilon.current = state.epsilon
            learner = Sarsa.resume(table, rng)
            progress.started(episode, attempt)
            t0 = clock()
            try:
                outcome = play(episode=episode, attempt=attempt, learner=learner)
                break
            except EpisodeFailed as exc:
                reason = str(exc) or type(exc).__name__
                errors.append(f"attempt {attempt}: {reason}")
                state.failures.append(f"episode {episode} attempt {attempt}: {reason}")
                progress.failed(episode, attempt, reason)
                log.warning("episode %d attempt %d failed: %s", episode, attempt, reason)
                # Forget what the failed attempt learnt and drew: restart from the last commit.
                table = _reload_committed(out, state)
                rng.bit_generator.state = state.rng_state
        if outcome is None:
            save_state(state_path_for(out), state)  # record the failures; nothing else changes
            raise FinetuneStopped(
                f"episode {episode} failed twice ({'; '.join(errors)}); {state.episodes_done} episodes are "
                f"committed in {out}; fix the cause and rerun with --resume")
        wall = clock() - t0
        row = EpisodeRow(
            episode=episode, score=outcome.score, building_term=outcome.building_term,
            civilian_term=outcome.civilian_term, reward_sum=outcome.reward_sum, epsilon=state.epsilon,
            steps=outcome.steps, wall_s=wall, extinguish_commands=outcome.extinguish_commands,
            brigades=outcome.brigades, attempts=attempt, brigade_steps=outcome.brigade_steps,
            missed_brigade_steps=outcome.missed_brigade_steps,
            missed_by_brigade=missed_text(outcome.missed_by_brigade),
        )
        # ε of the next episode from the table's schedule, whether or not the world called end_episode
        # (which decays the learner's ε too): one decay per committed episode, never one per attempt.
        schedule = table.epsilon
        next_epsilon = max(schedule.floor, state.epsilon * schedule.decay)
        schedule.current = next_epsilon
        _stamp_provenance(table, state, episode)
        state = _commit(out, state, table, row, rng, next_epsilon)
        progress.done(row, state.rows)

    return FinetuneResult(state=state, out=out, csv_path=Path(state.csv_path),
                          newly_done=state.episodes_done - start_done)


def _reload_committed(out: Path, state: FinetuneState) -> QTable:
    if state.table_sha256 is None:
        table = _load_table(Path(state.settings.qtable_in))
    else:
        table = _load_table(out)
    table.epsilon.current = state.epsilon
    return table


def settings_for(*, map: str, scenario: str | None, brigades: str, seed: int, think_time_ms: int | None,
                 timesteps: int | None, qtable_in: Path, team: str = "radio") -> RunSettings:
    qtable_in = Path(qtable_in).resolve()
    if not qtable_in.is_file():
        raise FinetuneError(f"--qtable {qtable_in}: no such file")
    _load_table(qtable_in)  # a bad table is reported now, before any kernel starts
    return RunSettings(map=map, scenario=scenario, brigades=brigades, seed=seed, think_time_ms=think_time_ms,
                       timesteps=timesteps, qtable_in=str(qtable_in), qtable_in_sha256=sha256_of(qtable_in),
                       team=team)


def learning_curve_png(path: Path, rows: Sequence[EpisodeRow], title: str) -> Path:
    """Score and building term √B per committed episode, with moving averages (tools.plots; matplotlib).

    On today's server fire-fighting moves only √B (fire no longer hurts civilians), so it is drawn too.
    """
    from tools import plots

    series = {"kernel score (A + H)·√B": [r.score for r in rows],
              "building term √B": [r.building_term for r in rows]}
    return plots.learning_curve(path, series, title=title, ylabel="score / term",
                                smooth=max(1, min(5, len(rows))))


def compare_tables(before: QTable, after: QTable) -> dict:
    """What fine-tuning changed: the states it updated, how many of them training had seen, greedy flips.

    A state is "known" to a table when any of its four values is non-zero (a zero table starts all-zero and
    SARSA updates leave a trace; an exactly-zero update is possible but rare). States updated live are those
    whose values differ between the two tables.
    """
    known_before = np.abs(before.values).sum(axis=1) > 0
    delta = after.values - before.values
    updated = (delta != 0).any(axis=1)
    flipped = updated & known_before & (before.greedy_actions() != after.greedy_actions())
    return {
        "states_known_before": int(known_before.sum()),
        "states_updated_live": int(updated.sum()),
        "updated_and_known_before": int((updated & known_before).sum()),
        "updated_new": int((updated & ~known_before).sum()),
        "greedy_action_changed": int(flipped.sum()),
        "mean_abs_change": float(np.abs(delta[delta != 0]).mean()) if updated.any() else 0.0,  # per changed Q
    }


def summary_line(rows: Sequence[EpisodeRow]) -> str:
    if not rows:
        return "no episodes committed"
    scores = np.array([r.score for r in rows])
    k = max(1, min(10, len(rows) // 2)) if len(rows) > 1 else 1
    first, last = scores[:k].mean(), scores[-k:].mean()
    wall = np.array([r.wall_s for r in rows])
    return (f"{len(rows)} episodes; mean score first {k}: {first:.3f}, last {k}: {last:.3f}; "
            f"best {scores.max():.3f} (episode {int(np.argmax(scores)) + 1}); "
            f"wall {format_duration(float(wall.sum()))} ({wall.mean():.1f} s/episode)")


# --------------------------------------------------------------------------------------------------------------
# The live episode: a fire-era kernel plus our brigades learning on it


@dataclass
class LiveEpisode:
    """`PlayEpisode` against the real kernel: `launch` a fire-era kernel, `run_brigades` on it, read its score.

    `launch` and `run_brigades` default to `tools.kernel.launch` and `agent.client.run_brigades_sync`; tests
    pass fakes. Kernel logs of each attempt go to ``run_root/episode-NNN[-tryN]``. With `netns` the first
    launch moves this thread into a loopback-only network namespace (the kernel binds every interface); the
    brigades connect from the same thread, so they are inside it too.
    """

    rcrs_home: Path
    map: str
    run_root: Path
    scenario: Path | None = None
    brigades: int | str = "all"
    team: str = "radio"  # agent.team.TEAM_MODES: each brigade its own world and the radio, or one shared world
    think_time_ms: int | None = None
    timesteps: int | None = None
    stall_timeout: float = 60.0
    run_timeout: float = 1800.0  # a kernel still running after this long counts as failed
    netns: bool = False
    host: str = "127.0.0.1"
    launch: Callable[..., object] | None = None
    run_brigades: Callable[..., object] | None = None
    # Episode e runs the kernel with random.seed = base + e (when the launcher takes a seed): every episode
    # meets different fire randomness, and a retry meets the same.
    kernel_seed_base: int | None = None
    failures: tuple[type[BaseException], ...] = ()
    max_missed_fraction: float = MAX_MISSED_FRACTION

    def __post_init__(self) -> None:
        failures: list[type[BaseException]] = [OSError, TimeoutError, EOFError]
        if self.launch is None:
            from tools import kernel

            self.launch = kernel.launch
            failures.append(kernel.KernelError)
        if self.run_brigades is None:
            from agent import client

            self.run_brigades = client.run_brigades_sync
        self.failures = (*self.failures, *failures)

    def __call__(self, *, episode: int, attempt: int, learner: Sarsa) -> EpisodeOutcome:
        seed = None if self.kernel_seed_base is None else self.kernel_seed_base + episode
        return self.play_policy(QPolicy(learner.q, learner=learner), attempt=attempt,
                                label=f"episode-{episode:03d}", kernel_seed=seed)

    def play_policy(self, policy: object, *, attempt: int = 1, label: str = "run",
                    kernel_seed: int | None = None) -> EpisodeOutcome:
        """One run of `policy` (a learning `QPolicy` or any strategy) on a fresh kernel."""
        run_dir = self.run_root / (label if attempt == 1 else f"{label}-try{attempt}")
        kwargs: dict[str, object] = {"scenario": self.scenario, "profile": "fire-era", "run_dir": run_dir}
        optional = {"think_time_ms": self.think_time_ms, "timesteps": self.timesteps, "seed": kernel_seed,
                    "netns": self.netns or None}
        for name, value in optional.items():
            if value is not None and _accepts(self.launch, name):
                kwargs[name] = value
        try:
            with self.launch(self.rcrs_home, self.map, **kwargs) as kernel:
                team = {"team_mode": self.team} if _accepts(self.run_brigades, "team_mode") else {}
                summary = self.run_brigades(self.host, kernel.port, self.brigades, policy,
                                            stall_timeout=self.stall_timeout, **team)
                if summary.connected > 0 and summary.exit_code == 0:
                    result = kernel.wait(timeout=self.run_timeout)
                else:
                    result = None  # the brigades failed: no point following the kernel to its end
        except self.failures as exc:
            raise EpisodeFailed(f"{type(exc).__name__}: {_first_line(exc)}") from exc
        return outcome_of(summary, result, max_missed_fraction=self.max_missed_fraction)


def _first_line(exc: BaseException) -> str:
    """Kernel errors carry a log tail after their first line; the progress line and the CSV want one line."""
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def _accepts(fn: Callable[..., object], name: str) -> bool:
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    return name in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def finetune_kernel_seed_base(seed: int) -> int:
    """Kernel seeds of fine-tuning episodes: far from the small seeds (1..N) live evaluation uses."""
    return FINETUNE_KERNEL_SEEDS + 1000 * int(seed)


def outcome_of(summary: object, result: object | None, *,
               max_missed_fraction: float = MAX_MISSED_FRACTION) -> EpisodeOutcome:
    """Check that a run really happened, validly, and collect its figures; `EpisodeFailed` otherwise.

    `summary` is the brigades' `agent.client.RunSummary`, `result` the kernel's `KernelResult`. A run whose
    brigades missed the think time in more than `max_missed_fraction` of brigade-steps (the kernel's count)
    is not valid: its score says how the agent fares when it is too slow, not what it decides.
    """
    if summary.connected <= 0:
        raise EpisodeFailed(summary.reason)
    errors = int(getattr(summary, "decision_errors", 0) or 0)
    if errors:  # a brigade rested where its policy raised: not an episode of this policy, and no SARSA update
        raise EpisodeFailed(f"{errors} decision error(s) in the brigades' policy")
    if summary.exit_code != 0:  # stalled, reset, protocol error: the run did not end with the kernel's end
        raise EpisodeFailed(f"brigades ended badly: {summary.reason}")
    score = None if result is None else result.score
    if score is None or not np.isfinite(float(score)):
        raise EpisodeFailed("the kernel reported no final score")
    brigade_steps = int(getattr(result, "brigade_steps", None) or 0)
    missed = int(getattr(result, "missed_brigade_steps", None) or 0)
    by_brigade = {str(b): len(v) for b, v in (getattr(result, "missed_by_brigade", None) or {}).items()}
    if brigade_steps and missed > max_missed_fraction * brigade_steps:
        raise EpisodeFailed(f"{missed} of {brigade_steps} brigade-steps ({100 * missed / brigade_steps:.1f} %) had "
                            f"no command reach the kernel in its think time (limit {100 * max_missed_fraction:g} %)")
    return EpisodeOutcome(
        score=float(score),
        building_term=_number(result.building_term),
        civilian_term=_number(result.civilian_term),
        steps=int(result.steps or summary.steps),
        reward_sum=float(summary.reward_sum),
        extinguish_commands=int(summary.extinguish_sent),
        brigades=int(summary.connected),
        brigade_steps=brigade_steps,
        missed_brigade_steps=missed,
        missed_by_brigade=by_brigade,
    )


def _number(value: float | None) -> float:
    """A score term, NaN when the kernel could not split the score (the CSV then shows "nan")."""
    return float("nan") if value is None else float(value)
