"""Live evaluation (seed §5.2, Table 2): tables and fixed strategies on the real kernel, same scenarios and seeds.

Every contender — a Q-table played greedily (the fine-tuned one, the pretrained one) or a fixed strategy
(`agent.decision.strategies`, the ADF-style heuristic included) — plays every scenario once per seed, each
run on a fresh fire-era kernel. The seed sets the kernel's ``random.seed`` when the launcher can pass it and
seeds the agent's Generator (only the ``random`` strategy draws from it), so run k of every contender meets
the same kernel randomness.

Each finished run is appended to a JSONL file at once, so an interrupted evaluation resumes where it stopped
(`resume=True` skips the runs already recorded). The summary has the shape of the offline evaluation:
``{"results": [{"scenario", "strategy", "mean", "ci95", "n"}]}`` (``ci95`` = [low, high], Student t), plus
the individual ``runs``.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from agent.atomic import atomic_write
from agent.decision.policy import QPolicy
from agent.decision.qtable import QTable, QTableError
from agent.decision.strategies import STRATEGY_NAMES, make_strategy
from sim_lite.world_profile import check_played_in
from tools.evaluation import mean_ci95, paired_difference
from tools.finetune import EpisodeFailed, EpisodeOutcome, Progress

log = logging.getLogger(__name__)


class LiveEvalError(Exception):
    """Bad input (unknown strategy, unreadable table, inconsistent runs file): one clear message."""


@dataclass(frozen=True)
class LiveScenario:
    name: str  # the label in the table, e.g. "test" or "sakae-fire-era"
    map: str  # map name or directory, as the kernel launcher takes it
    scenario: str | None = None  # scenario file; None: the fire-era profile's own for the map


@dataclass(frozen=True)
class Contender:
    """A Q-table (played greedily, nothing learnt) or a fixed strategy by name."""

    name: str
    qtable: str | None = None

    def policy(self, rng: np.random.Generator, tables: dict[str, QTable]) -> Any:
        if self.qtable is not None:
            # A fresh copy per run: a greedy QPolicy changes nothing, but no run may see another's state.
            return QPolicy(tables[self.qtable].copy())
        return make_strategy(self.name, rng)


def parse_contenders(tables: Sequence[str], strategies: str) -> list[Contender]:
    """``--qtable NAME=FILE`` (or FILE, named by its stem) entries, then ``--strategies all|a,b,…``."""
    out: list[Contender] = []
    for spec in tables:
        name, sep, path = spec.partition("=")
        if not sep:
            name, path = Path(spec).stem, spec
        if not name or not path:
            raise LiveEvalError(f"--qtable {spec!r}: expected NAME=FILE or FILE")
        out.append(Contender(name=name, qtable=str(Path(path).resolve())))
    names = list(STRATEGY_NAMES) if strategies == "all" else [s for s in strategies.split(",") if s]
    for name in names:
        if name not in STRATEGY_NAMES:
            raise LiveEvalError(f"unknown strategy {name!r}; known: {', '.join(STRATEGY_NAMES)}, or 'all'")
        out.append(Contender(name=name))
    seen: set[str] = set()
    for c in out:
        if c.name in seen:
            raise LiveEvalError(f"two contenders are called {c.name!r}; name tables with NAME=FILE")
        seen.add(c.name)
    if not out:
        raise LiveEvalError("nothing to evaluate: give --qtable and/or --strategies")
    return out


def load_tables(contenders: Sequence[Contender]) -> dict[str, QTable]:
    tables: dict[str, QTable] = {}
    for c in contenders:
        if c.qtable is not None and c.qtable not in tables:
            try:
                tables[c.qtable] = QTable.load(c.qtable)
            except QTableError as exc:
                raise LiveEvalError(str(exc)) from None
            check_played_in(tables[c.qtable].world_profile, "fire-era", f"Q-table {c.qtable}")
    return tables


@dataclass(frozen=True)
class LiveRun:
    """One finished run: a JSONL line of the runs file."""

    scenario: str
    strategy: str
    seed: int
    score: float
    building_term: float
    civilian_term: float
    steps: int
    extinguish_commands: int
    brigades: int
    wall_s: float

    @property
    def key(self) -> tuple[str, str, int]:
        return (self.scenario, self.strategy, self.seed)


#: Plays one run: (scenario, policy, seed, attempt) -> outcome; raises `EpisodeFailed`.
PlayRun = Callable[[LiveScenario, Any, int, int], EpisodeOutcome]


def read_runs(path: Path) -> list[LiveRun]:
    """The runs recorded so far; a torn last line (a crash while appending) is dropped and reported."""
    if not path.exists():
        return []
    runs: list[LiveRun] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        try:
            runs.append(LiveRun(**json.loads(line)))
        except (json.JSONDecodeError, TypeError) as exc:
            if number == len(lines):
                log.warning("%s: dropping a torn last line (%s)", path, exc)
                continue
            raise LiveEvalError(f"{path} line {number}: not a live-evaluation run ({exc})") from None
    return runs


def _append_run(path: Path, run: LiveRun) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as fh:
        fh.write(json.dumps(asdict(run), allow_nan=True) + "\n")
        fh.flush()
        os.fsync(fh.fileno())


def play_run(play: PlayRun, sc: LiveScenario, c: Contender, seed: int, tables: dict[str, QTable],
             fresh_netns: bool = False, clock: Callable[[], float] = time.monotonic) -> LiveRun:
    """One run of contender `c` on `sc` with `seed`, retried once: the unit of work of a live evaluation,
    wherever it runs. With `fresh_netns` (a worker of a parallel run) this process first enters a new
    loopback-only network namespace of its own, so the kernels of runs going on at once never share ports."""
    if fresh_netns:
        from tools.kernel.netns import enter_loopback_namespace

        enter_loopback_namespace(fresh=True)
    errors = []
    t0 = clock()
    for attempt in (1, 2):
        policy = c.policy(np.random.default_rng(seed), tables)
        try:
            outcome = play(sc, policy, int(seed), attempt)
            break
        except EpisodeFailed as exc:
            errors.append(str(exc))
            log.warning("%s/%s/seed %s attempt %d failed: %s", sc.name, c.name, seed, attempt, exc)
    else:
        raise LiveEvalError(f"{sc.name}/{c.name}/seed {seed} failed twice: {'; '.join(errors)} "
                            "(finished runs are kept; rerun with --resume)")
    return LiveRun(scenario=sc.name, strategy=c.name, seed=int(seed), score=outcome.score,
                   building_term=outcome.building_term, civilian_term=outcome.civilian_term,
                   steps=outcome.steps, extinguish_commands=outcome.extinguish_commands,
                   brigades=outcome.brigades, wall_s=clock() - t0)


def run_live_evaluation(
    scenarios: Sequence[LiveScenario],
    contenders: Sequence[Contender],
    seeds: Sequence[int],
    play: PlayRun,
    *,
    runs_file: Path | None = None,
    resume: bool = False,
    progress: Progress | None = None,
    executor: Any = None,
) -> list[LiveRun]:
    """Every (scenario, seed, contender) once — seed-major, so a partial result covers all contenders — on
    `executor` (`tools.executor`; default serial). Each finished run is appended to `runs_file` as it ends,
    in whatever order runs end; the result is in plan order. A run that fails twice (or whose worker dies)
    stops the evaluation after the runs in flight: `LiveEvalError`, the finished runs kept for ``--resume``."""
    from tools.executor import SerialExecutor, Task, TaskFailed, failures, unfinished

    executor = executor or SerialExecutor()
    parallel = executor.name != "serial"
    tables = load_tables(contenders)
    done: dict[tuple[str, str, int], LiveRun] = {}
    if runs_file is not None:
        if resume:
            kept = read_runs(runs_file)
            done = {r.key: r for r in kept}
            # Rewrite without a torn last line, so runs appended now start on a clean line.
            atomic_write(runs_file, "".join(json.dumps(asdict(r)) + "\n" for r in kept))
        elif runs_file.exists() and runs_file.stat().st_size:
            raise LiveEvalError(f"{runs_file} exists; pass --resume to continue it or choose another file")
    plan = [(sc, seed, c) for sc in scenarios for seed in seeds for c in contenders]
    todo = [(sc, seed, c) for sc, seed, c in plan if (sc.name, c.name, int(seed)) not in done]
    tasks = [Task(f"{sc.name}/{c.name}/seed {seed}", play_run,
                  (play, sc, c, int(seed), {k: v for k, v in tables.items() if k == c.qtable},
                   parallel and bool(getattr(play, "netns", False))),
                  isolate=parallel)
             for sc, seed, c in todo]
    total, walls = len(plan), []
    status = getattr(executor, "progress", None)
    if status is not None:
        status.skipped = total - len(todo)  # recorded by an earlier run: done, and no time spent now

    def finished(_i: int, _task: Task, run: Any) -> None:
        if isinstance(run, TaskFailed):
            if progress is not None:
                progress.note(f"run {_task.key} failed: {run.reason}")
            return
        if runs_file is not None:
            _append_run(runs_file, run)
        done[run.key] = run
        walls.append(run.wall_s)
        if progress is not None:
            k = len(done)
            eta = progress.eta([w / executor.workers for w in walls], total - k)  # resumed runs took no time
            progress.note(f"run {k:>3}/{total} {progress.bar(k)} {run.scenario:<16} {run.strategy:<22} "
                          f"seed {run.seed:<3} score {run.score:7.3f} (buildings {run.building_term:.3f})  "
                          f"{run.wall_s:5.1f} s  ETA {eta}")

    results = executor.run(tasks, finished, stop_on_failure=True)
    failed = failures(results)
    if failed:
        first = next((f for f in failed if not f.lost), failed[0])
        reason = first.reason.removeprefix("LiveEvalError: ")
        if not reason.startswith(first.key):
            reason = f"{first.key}: {reason}"
        lost = sum(f.lost for f in failed)
        more = f"; {len(failed)} runs failed" if len(failed) > 1 else ""
        more += f" ({lost} lost with their worker)" if lost and len(failed) > 1 else ""
        unrun = unfinished(results) - len(failed)
        left = f"; {unrun} runs not started" if unrun else ""
        kept = "; finished runs are kept, rerun with --resume" if "--resume" not in reason else ""
        raise LiveEvalError(f"{reason}{more}{left}{kept}") from first.exception
    return [done[(sc.name, c.name, int(seed))] for sc, seed, c in plan]


def summarise(runs: Sequence[LiveRun], scenarios: Sequence[LiveScenario] | None = None,
              contenders: Sequence[Contender] | None = None) -> dict:
    """The offline evaluation's JSON shape, in scenario then contender order, plus the runs themselves."""
    sc_order = [s.name for s in scenarios] if scenarios else list(dict.fromkeys(r.scenario for r in runs))
    c_order = [c.name for c in contenders] if contenders else list(dict.fromkeys(r.strategy for r in runs))
    results = []
    for sc in sc_order:
        for name in c_order:
            mine = [r for r in runs if r.scenario == sc and r.strategy == name]
            if not mine:
                continue
            s = mean_ci95([r.score for r in mine])
            b = mean_ci95([r.building_term for r in mine])
            results.append({"scenario": sc, "strategy": name, **s.to_json(),
                            "building_term": b.mean,
                            "extinguish_commands": float(np.mean([r.extinguish_commands for r in mine]))})
    return {"world": "rcrs-server (live kernel, fire-era profile)", "results": results,
            "paired": paired(runs, sc_order, c_order), "runs": [asdict(r) for r in runs]}


def paired(runs: Sequence[LiveRun], scenarios: Sequence[str], names: Sequence[str]) -> list[dict]:
    """Each contender minus the first one (the reference), seed by seed: the kernel's randomness (which
    ignitions, which civilians a collapse buries) is shared by a seed, so the paired difference shows what
    the contender changed with much less noise than two separate means. Score and building term √B."""
    if not names:
        return []
    reference = names[0]
    out = []
    for sc in scenarios:
        ref = {r.seed: r for r in runs if r.scenario == sc and r.strategy == reference}
        for name in names[1:]:
            mine = {r.seed: r for r in runs if r.scenario == sc and r.strategy == name}
            seeds = sorted(set(ref) & set(mine))
            if not seeds:
                continue
            d = paired_difference([mine[k].score for k in seeds], [ref[k].score for k in seeds])
            db = paired_difference([mine[k].building_term for k in seeds], [ref[k].building_term for k in seeds])
            out.append({"scenario": sc, "strategy": name, "reference": reference, **d.to_json(),
                        "building_term": {"mean": db.mean, "ci95": [db.lo, db.hi]}})
    return out


def markdown(summary: dict) -> str:
    """Seed Table 2's layout: one row per scenario, one column per contender, "mean ± half-width"."""
    results = summary["results"]
    scenarios = list(dict.fromkeys(r["scenario"] for r in results))
    names = list(dict.fromkeys(r["strategy"] for r in results))
    cell = {(r["scenario"], r["strategy"]): r for r in results}
    lines = ["| scenario | " + " | ".join(names) + " |", "|---|" + "---|" * len(names)]
    for sc in scenarios:
        row = [sc]
        best = max((cell[(sc, n)]["mean"] for n in names if (sc, n) in cell), default=None)
        for n in names:
            r = cell.get((sc, n))
            if r is None:
                row.append("—")
                continue
            lo, hi = r["ci95"]
            text = f"{r['mean']:.3f} ± {(hi - lo) / 2:.3f} (n={r['n']})"
            row.append(f"**{text}**" if r["mean"] == best else text)
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines.append("Legacy score (A + H)·√B of the kernel's last step; ± is the half-width of the 95% t-interval.")
    building = [f"{sc}: " + ", ".join(f"{n} {cell[(sc, n)]['building_term']:.3f}" for n in names if (sc, n) in cell)
                for sc in scenarios]
    lines.append("Building term √B (what fire-fighting moves on today's server), mean: " + "; ".join(building))
    pairs = summary.get("paired") or []
    if pairs:
        lines += ["", f"Paired by seed, minus {pairs[0]['reference']}:", "",
                  "| scenario | contender | Δ score | Δ √B | n |", "|---|---|---|---|---|"]
        for d in pairs:
            lo, hi = d["ci95"]
            blo, bhi = d["building_term"]["ci95"]
            lines.append(f"| {d['scenario']} | {d['strategy']} | {d['mean']:+.3f} [{lo:+.3f}, {hi:+.3f}] | "
                         f"{d['building_term']['mean']:+.3f} [{blo:+.3f}, {bhi:+.3f}] | {d['n']} |")
    return "\n".join(lines) + "\n"


@dataclass
class LivePlay:
    """`PlayRun` on the real kernel: one fresh fire-era kernel per run, brigades playing `policy`."""

    rcrs_home: Path
    run_root: Path
    brigades: int | str = "all"
    think_time_ms: int | None = None
    timesteps: int | None = None
    stall_timeout: float = 60.0
    netns: bool = False
    launch: Callable[..., object] | None = None
    run_brigades: Callable[..., object] | None = None
    failures: tuple[type[BaseException], ...] = ()  # extra exceptions that mean "this run failed"
    homes: Any = None  # tools.kernel.checkout.NodeHomes: on a cluster each node finds its own checkout

    def __call__(self, scenario: LiveScenario, policy: Any, seed: int, attempt: int) -> EpisodeOutcome:
        from tools.finetune import LiveEpisode

        name = getattr(policy, "name", "policy")
        episode = LiveEpisode(
            rcrs_home=self.homes.here() if self.homes is not None else self.rcrs_home, map=scenario.map,
            run_root=self.run_root / scenario.name / f"{name}-seed{seed}",
            scenario=Path(scenario.scenario) if scenario.scenario else None, brigades=self.brigades,
            think_time_ms=self.think_time_ms, timesteps=self.timesteps, stall_timeout=self.stall_timeout,
            netns=self.netns,
            launch=self.launch, run_brigades=self.run_brigades, failures=self.failures,
        )
        return episode.play_policy(policy, attempt=attempt, kernel_seed=seed)
