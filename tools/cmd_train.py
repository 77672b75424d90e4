"""`firebrigade train`: the seed's lesson-by-lesson training in sim_lite, one CSV row per episode.

Reads top to bottom like a training script: flags (every hyper-parameter; defaults are the shipped table's
recipe, `training.RECIPE`, and `--paper-defaults` gives the paper's values, `training.PAPER`), the curriculum
loop with a progress line on stderr, then the outputs — the Q-table with its provenance, the per-episode CSV,
learning-curve PNGs and a summary. The table and the CSV are written only when the curriculum completes;
after every lesson the table so far goes to its own checkpoint file (`tools.train_checkpoint`), which
`--resume` continues from, so an interrupted run loses at most the lesson in flight and never leaves a
partial table under `--out`.
"""

from __future__ import annotations

import argparse
import json
import sys
from contextlib import ExitStack
from dataclasses import replace
from pathlib import Path

from agent.atomic import atomic_path
from agent.decision.qtable import QTable
from agent.decision.reward import READINGS
from tools import training
from tools.cli import UsageError, interruptible, load_qtable
from tools.progress import StatusLine

DEFAULT_OUT = "qtable-trained.npz"


LEARNING_RATES = ("alpha", "gamma", "epsilon_start", "epsilon_decay", "lesson_epsilon")


def _default_help(name: str) -> str:
    ours, paper = getattr(training.RECIPE, name), getattr(training.PAPER, name)
    return f"default {ours}" + (f"; the paper's {paper}, with --paper-defaults" if ours != paper else "")


def add_learning_arguments(p: argparse.ArgumentParser, *, epsilon_start_help: str = "ε of lesson 1's first episode",
                           lesson_epsilon_help: str = "ε at the start of every later lesson") -> argparse._ArgumentGroup:
    """The SARSA rates (read back by `hyper_from`), shared by `train`, `bench train` and `experiment`.
    A rate not given is the shipped table's recipe (`training.RECIPE`), or with --paper-defaults the paper's."""
    g = p.add_argument_group("learning (defaults: the shipped table's recipe)")
    g.add_argument("--paper-defaults", action="store_true",
                   help="default every rate to the paper's value (seed §5.1: α 0.7, γ 0.5, ε 1.0 × 0.9 per "
                        "episode) instead of the shipped table's recipe (the same with γ 0.99)")
    g.add_argument("--alpha", type=float, help=f"learning rate α ({_default_help('alpha')})")
    g.add_argument("--gamma", type=float, help=f"discount γ ({_default_help('gamma')})")
    g.add_argument("--epsilon-start", type=float, help=f"{epsilon_start_help} ({_default_help('epsilon_start')})")
    g.add_argument("--epsilon-decay", type=float,
                   help=f"ε ← ε·decay after every episode ({_default_help('epsilon_decay')})")
    g.add_argument("--lesson-epsilon", type=float,
                   help=f"{lesson_epsilon_help} ({_default_help('lesson_epsilon')})")
    return g


def add_training_flags(p: argparse.ArgumentParser) -> None:
    """Hyper-parameters and the convergence rule, shared by `train` and `bench train`."""
    h, c = training.RECIPE, training.Convergence()
    g = add_learning_arguments(p)
    g.add_argument("--reward", choices=sorted(READINGS), default=h.reward,
                   help=f"reading of the seed's reward (agent/decision/reward.py; default {h.reward})")
    g.add_argument("--average-early", action=argparse.BooleanOptionalAction, default=h.average_early,
                   help="step max(α, 1/n) on an entry's n-th update instead of a constant α "
                        f"(agent/decision/sarsa.py; default {h.average_early})")
    g.add_argument("--validate", action="store_true",
                   help="keep each lesson's table with the best greedy score on its own scenarios")
    g = p.add_argument_group("convergence")
    g.add_argument("--window", type=int, default=c.window,
                   help=f"episodes in the score moving average (default {c.window})")
    g.add_argument("--patience", type=int, default=c.patience,
                   help=f"episodes the average must stay in the band (default {c.patience})")
    g.add_argument("--band", type=float, default=c.band,
                   help=f"relative band of the moving average (default {c.band})")
    g.add_argument("--max-episodes", type=int, default=c.max_episodes,
                   help=f"episodes per lesson at most (default {c.max_episodes})")


def lessons_from(args: argparse.Namespace) -> list[int]:
    """`--lessons` of `train` and `bench train` as lesson numbers; a bad range is a UsageError."""
    try:
        return training.parse_lessons(args.lessons)
    except ValueError as exc:
        raise UsageError(f"--lessons: {exc}") from None


def hyper_from(args: argparse.Namespace) -> training.Hyperparameters:
    base = training.PAPER if getattr(args, "paper_defaults", False) else training.RECIPE
    rates = {}
    for name in LEARNING_RATES:
        v = getattr(args, name, None)
        v = getattr(base, name) if v is None else v
        if not 0.0 <= v <= 1.0:
            raise UsageError(f"--{name.replace('_', '-')} must lie in [0, 1], got {v}")
        rates[name] = v
    return replace(base, **rates, validate=getattr(args, "validate", False),
                   reward=getattr(args, "reward", base.reward),
                   average_early=getattr(args, "average_early", False))


def rule_from(args: argparse.Namespace) -> training.Convergence:
    if args.window < 1 or args.patience < 0 or args.max_episodes < 1 or args.band < 0:
        raise UsageError("--window and --max-episodes must be ≥ 1, --patience and --band ≥ 0")
    return training.Convergence(window=args.window, patience=args.patience, band=args.band,
                                max_episodes=args.max_episodes)


def add_world_arguments(p: argparse.ArgumentParser) -> None:
    """The sim_lite world a curriculum trains in (`training.TrainingWorld`), read back by `world_from`."""
    from sim_lite.perception import PERCEPTION_MODES
    from sim_lite.world_profile import PROFILE_NAMES

    w = training.RECIPE_WORLD
    g = p.add_argument_group("world (defaults: the shipped table's, the kernel's fire-era world)")
    g.add_argument("--profile", choices=PROFILE_NAMES, default=w.profile,
                   help="world profile, the same named world as `kernel --profile` and FireEnv(profile=...) "
                        f"(sim_lite/world_profile.py; default {w.profile}; paper: fire hurts civilians)")
    g.add_argument("--perception", choices=PERCEPTION_MODES, default=w.perception,
                   help=f"what a brigade sees: los, the kernel's line of sight, or omniscient (default {w.perception})")
    g.add_argument("--ignitions", choices=("staged", "profile"), default=w.ignitions,
                   help="staged: the lessons' own fires only (the curriculum's shape); profile: the profile's "
                        f"random ignitions too (default {w.ignitions})")


def world_from(args: argparse.Namespace) -> training.TrainingWorld:
    w = training.RECIPE_WORLD
    return training.TrainingWorld(getattr(args, "profile", w.profile), getattr(args, "perception", w.perception),
                                  getattr(args, "ignitions", w.ignitions))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--lessons", default="1-6", help="lessons to train, e.g. 1-6, 1-5, 6 or 1,3,5 (default 1-6)")
    p.add_argument("--seed", type=int, default=0, help="training seed: maps, placements, exploration (default 0)")
    p.add_argument("--seeds", metavar="A-B",
                   help="train one table per seed of A-B (or A,B,C) instead, written as OUT-seedN (and "
                        "CSV-seedN), and print a summary over seeds; see --workers and --ray")
    p.add_argument("--init", type=Path, help="start from this Q-table instead of a zero table")
    p.add_argument("--out", type=Path, default=Path(DEFAULT_OUT),
                   help=f"Q-table to write when the curriculum completes (default ./{DEFAULT_OUT}); after every "
                        "lesson the table so far goes to OUT's checkpoint file, NAME.checkpoint.npz")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run from OUT's checkpoint file (same options as that run)")
    p.add_argument("--csv", type=Path, help="write one row per episode to this CSV file")
    p.add_argument("--plot", type=Path, metavar="DIR", help="write learning-curve PNGs into DIR")
    p.add_argument("--json", action="store_true", help="print one JSON summary object instead of the table")
    p.add_argument("--quiet", action="store_true", help="no progress line on stderr")
    p.add_argument("--check", action="store_true",
                   help="record a small re-evaluation (scenarios, seeds, results) in the table's provenance, "
                        "which tests replay to prove the table still plays the same")
    add_training_flags(p)
    add_world_arguments(p)
    from tools.executor import add_executor_arguments

    add_executor_arguments(p, what="the seeds of --seeds")


class Progress:
    """The training status line: lesson, a bar of its episodes, ε and score; a converged lesson keeps its line."""

    def __init__(self, enabled: bool, max_episodes: int) -> None:
        self.status = StatusLine(enabled)
        self.max_episodes = max_episodes
        self.lesson = ""

    def start(self, spec: training.LessonSpec) -> None:
        self.lesson = f"lesson {spec.number} ({spec.name})"

    def episode(self, rec: training.EpisodeRecord) -> None:
        width = 20
        filled = min(width, rec.episode * width // max(1, self.max_episodes))
        bar = "#" * filled + "." * (width - filled)
        line = f"{self.lesson} [{bar}] ep {rec.episode:4d} ε={rec.epsilon:.3f} episode score={rec.score:.3f}"
        if rec.converged:
            self.status.end(line + " converged")
        else:
            self.status.show(line)

    def done(self) -> None:
        self.status.end()


class CsvSink:
    """Per-episode rows streamed to a temp file beside the target, renamed into place only when the
    curriculum completes (`close(complete=True)`): an interrupted run leaves any previous CSV untouched, and
    its finished lessons' rows are in the checkpoint, from which `--resume` writes them again."""

    def __init__(self, path: Path | None, earlier: list[training.EpisodeRecord] = ()) -> None:
        self.path = path
        self.fh = None
        self._stack = ExitStack()  # holds the atomic_path: the rename happens when it closes cleanly
        if path is not None:
            tmp = self._stack.enter_context(atomic_path(path, suffix=".tmp"))
            self.fh = open(tmp, "w", encoding="utf-8", newline="")  # noqa: SIM115 (closed in close())
            self.fh.write(",".join(training.CSV_COLUMNS) + "\n")
            for rec in earlier:
                self.write(rec)

    def write(self, rec: training.EpisodeRecord) -> None:
        if self.fh is not None:
            self.fh.write(training.episodes_csv([rec]).split("\n", 1)[1])
            self.fh.flush()

    def close(self, complete: bool) -> None:
        if self.fh is not None:
            self.fh.close()
            self.fh = None
            if complete:
                self._stack.close()  # fsync + rename into place
            else:  # the temp file is removed, the old CSV stays
                self._stack.__exit__(KeyboardInterrupt, KeyboardInterrupt(), None)


def write_curves(plot_dir: Path, result: training.CurriculumResult) -> list[Path]:
    from tools import plots

    out = [plots.curriculum_curve(plot_dir / "curriculum.png",
                                  [(f"L{r.spec.number}", [e.score for e in r.episodes], r.converged_at)
                                   for r in result.lessons])]
    for r in result.lessons:
        out.append(plots.learning_curve(
            plot_dir / f"lesson{r.spec.number}.png", {f"lesson {r.spec.number}": [e.score for e in r.episodes]},
            title=f"lesson {r.spec.number}: {r.spec.name}", converged={f"lesson {r.spec.number}": r.converged_at}))
    return out


CHECK = {"scenarios": ["heldout-3fires", "heldout-4fires"], "seeds": 3,
         "strategies": ["qtable", "extinguish_nearest_to_civilian", "random"]}


def reevaluation_check(table: QTable, world: training.TrainingWorld) -> dict:
    """The CHECK evaluation of `table` in the world it was trained in (recorded, so a replay plays the same)."""
    from tools import evaluation

    ev = evaluation.evaluate(table, CHECK["scenarios"], seeds=CHECK["seeds"], strategies=CHECK["strategies"],
                             world=world)
    return {**CHECK, "world": world.to_json(), "results": ev.results_json()["results"]}


def run(args: argparse.Namespace) -> int:
    from tools import train_checkpoint as ckpt

    lessons = lessons_from(args)
    hyper, rule, world = hyper_from(args), rule_from(args), world_from(args)
    if args.seeds is not None:
        from tools import sweep

        if args.resume:
            raise UsageError("--resume continues one table's curriculum; a --seeds sweep is re-run whole")
        return sweep.run_sweep(args, lessons, hyper, rule, load_qtable(args.init) if args.init is not None else None,
                               world=world)
    checkpoint = ckpt.checkpoint_path(args.out)
    run_settings = ckpt.settings(args.seed, lessons, hyper, rule, world)
    done: list[training.LessonResult] = []
    if args.resume:
        if args.init is not None:
            raise UsageError("--resume continues from the checkpoint's table; drop --init")
        try:
            resumed = ckpt.load(checkpoint, run_settings)
        except ckpt.CheckpointError as exc:
            raise UsageError(str(exc)) from None
        table, done = resumed.table, resumed.done
    else:
        table = load_qtable(args.init) if args.init is not None else None
    progress = Progress(not args.quiet, rule.max_episodes)
    sink = CsvSink(args.csv, [e for r in done for e in r.episodes])
    saved: list[int] = [r.spec.number for r in done]

    def on_lesson_done(result: training.CurriculumResult) -> None:
        ckpt.save(checkpoint, result, run_settings)  # its own file: --out is written only when all are done
        saved[:] = [r.spec.number for r in result.lessons]

    def on_episode(rec: training.EpisodeRecord) -> None:
        sink.write(rec)
        progress.episode(rec)

    complete = False
    try:
        result = training.train_curriculum(lessons, seed=args.seed, table=table, hyper=hyper, rule=rule,
                                           on_episode=on_episode, on_lesson_start=progress.start,
                                           on_lesson_done=on_lesson_done, done=done, world=world)
        if args.check:
            result.table.provenance["check"] = reevaluation_check(result.table, world)
        result.table.save(args.out)
        complete = True
    except KeyboardInterrupt:
        progress.done()
        if not saved and checkpoint.exists():  # the signal came between the checkpoint's rename and `saved`
            try:
                saved = [r.spec.number for r in ckpt.load(checkpoint, run_settings).done]
            except ckpt.CheckpointError:
                pass
        if saved:
            kept = f"finished lessons {','.join(map(str, saved))} saved in {checkpoint}; continue with the same " \
                   "options and --resume"
        else:
            kept = "no lesson had finished, nothing saved"
        print(f"firebrigade: interrupted; {args.out} not written ({kept})", file=sys.stderr)
        return 130
    finally:
        sink.close(complete)
        progress.done()
    checkpoint.unlink(missing_ok=True)
    pngs = write_curves(args.plot, result) if args.plot is not None else []
    summary = result.to_json() | {"out": str(args.out), "csv": str(args.csv) if args.csv else None,
                                  "plots": [str(p) for p in pngs]}
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"trained lessons {args.lessons} from seed {args.seed} in {result.seconds:.1f} s "
          f"({len(result.episodes)} episodes) in the {world.profile} world ({world.perception}, "
          f"{world.ignitions} fires)")
    print(f"| lesson | name | episodes | converged | mean episode score, last {rule.window} episodes | seconds |")
    print("|---|---|---|---|---|---|")
    for r in result.lessons:
        # A lesson stops when the rule holds, so a converged lesson's episode count is where it converged.
        conv = "yes" if r.converged_at is not None else f"no (stopped at the cap of {rule.max_episodes})"
        print(f"| {r.spec.number} | {r.spec.name} | {len(r.episodes)} | {conv} | {r.final_score:.3f} | "
              f"{r.seconds:.1f} |")
    print(f"Q-table written to {args.out}")
    for p in pngs:
        print(f"plot: {p}")
    return 0


def register(cli) -> None:
    cli.command("train", help="train the Q-table lesson by lesson in sim_lite (seed §4.4)",
                add_arguments=add_arguments, run=interruptible(run))
