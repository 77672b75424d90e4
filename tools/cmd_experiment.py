"""`firebrigade experiment expert-vs-newbie`: seed Table 3 and Figs 9–10 in sim_lite."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from tools import executor as ex
from tools import experiment_checkpoint, experiments
from tools.cli import UsageError, interruptible, load_qtable
from tools.cmd_train import add_learning_arguments, hyper_from
from tools.progress import StatusLine


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, default=0, help="seed of the expert's curriculum and the maps (default 0)")
    p.add_argument("--seeds", type=int, default=1,
                   help="run seeds --seed … --seed + N − 1 (each its own expert and maps) and summarise (default 1)")
    p.add_argument("--expert", type=Path, help="use this table as the expert instead of training lessons 1–5")
    p.add_argument("--episodes", type=int, default=experiments.BUDGET,
                   help=f"training episodes per learner and map (default {experiments.BUDGET})")
    p.add_argument("--plot", type=Path, metavar="DIR", help="learning curves of expert and newbie per map (PNGs)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--out", type=Path, metavar="FILE",
                   help="also write that JSON object to FILE (atomically, when every seed is done)")
    p.add_argument("--checkpoint", type=Path, metavar="FILE",
                   help="journal of finished seeds, kept until the run completes (default OUT.checkpoint.jsonl, "
                        "or ./experiment.checkpoint.jsonl without --out)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run from its checkpoint journal (same options as that run)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    add_learning_arguments(p, epsilon_start_help="newbie's first ε", lesson_epsilon_help="expert's first ε")
    ex.add_executor_arguments(p, what="the seeds of --seeds")


def run_seed(seed: int, expert, hyper, rule, on_episode=None) -> experiments.ExperimentResult:  # noqa: ANN001
    """One seed of the experiment: the unit of work (`on_episode` only when it runs in this process)."""
    return experiments.expert_vs_newbie(seed, expert=expert, hyper=hyper, rule=rule, on_episode=on_episode)


def run(args: argparse.Namespace) -> int:
    hyper = hyper_from(args)
    if args.episodes < experiments.WINDOW:
        raise UsageError(f"--episodes must be ≥ {experiments.WINDOW}")
    if args.seeds < 1:
        raise UsageError("--seeds must be ≥ 1")
    expert = load_qtable(args.expert) if args.expert is not None else None
    rule = dataclasses.replace(experiments.EXPERIMENT_RULE, max_episodes=args.episodes)

    seeds = list(range(args.seed, args.seed + args.seeds))
    status = StatusLine(not args.quiet)
    journal = _journal(args, hyper, expert)
    progress = ex.TaskProgress("experiment", len(seeds), status)
    progress.skipped = sum(str(seed) in journal.units for seed in seeds)
    pool = None
    try:
        pool = ex.executor_from(args, progress)
        serial = pool.name == "serial"
        tasks = []
        for seed in seeds:
            if str(seed) in journal.units:
                continue
            def on_episode(level: str, who: str, rec, seed=seed) -> None:
                status.show(f"seed {seed} {level:6s} {who:20s} episode {rec.episode:4d} ε={rec.epsilon:.3f} "
                            f"score={rec.score:.3f}")

            tasks.append(ex.Task(str(seed), run_seed,
                                 (seed, expert, hyper, rule, on_episode if serial else None)))

        def finished(_i: int, task: ex.Task, result) -> None:  # noqa: ANN001 - the executor's callback
            if isinstance(result, experiments.ExperimentResult):
                journal.add(task.key, experiment_checkpoint.to_json(result))

        fresh = dict(zip((t.key for t in tasks),
                         ex.results_or_raise(pool.run(tasks, finished, stop_on_failure=True)), strict=True))
        results = [fresh[str(seed)] if str(seed) in fresh
                   else experiment_checkpoint.from_json(journal.units[str(seed)]) for seed in seeds]
    except (ex.ExecutorError, ex.TaskError) as exc:
        journal.close(complete=False)
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:
        status.end()
        kept = journal.interrupted(f"seeds {', '.join(sorted(journal.units, key=int))} are finished",
                                   "no seed had finished")
        print(f"firebrigade: interrupted ({kept})", file=sys.stderr)
        return 130
    finally:
        if pool is not None:
            pool.close()
        progress.end()
    result = results[0]
    summaries = experiments.summarise(results) if len(results) > 1 else []
    pngs = []
    if args.plot is not None:
        from tools import plots

        for lv in result.levels:
            series = {r.learner: [e.score for e in r.result.episodes] for r in lv.runs}
            conv = {r.learner: r.converged_at for r in lv.runs}
            greedy = {r.learner: r.checkpoints for r in lv.runs}
            pngs.append(plots.learning_curve(args.plot / f"expert-vs-newbie-{lv.level.name}.png", series,
                                             title=f"expert vs newbie, {lv.level.name} map (lesson-6 conditions, "
                                                   f"seed {result.seed})",
                                             converged=conv, checkpoints=greedy))
    if summaries:
        payload = {"seeds": [r.to_json() for r in results], "summary": [x.to_json() for x in summaries],
                   "plots": [str(p) for p in pngs]}
    else:
        payload = result.to_json() | {"plots": [str(p) for p in pngs]}
    if args.out is not None:
        from agent.atomic import atomic_write

        atomic_write(args.out, json.dumps(payload) + "\n")
    journal.close(complete=True)
    if args.json:
        print(json.dumps(payload))
        return 0
    print(f"expert (lessons 1-5 table) vs newbie (zero table) on lesson-6 conditions, {result.budget} episodes "
          f"each; every {experiments.CHECK_EVERY} episodes the greedy table plays {experiments.CHECK_EPISODES} fixed "
          f"validation episodes; score = mean greedy score of the last {experiments.FINAL_CHECKPOINTS} checkpoints; "
          f"convergence = first checkpoint from which the greedy score stays within {experiments.BAND:.0%} of the "
          "best final score on that map")
    print()
    if summaries:
        print(f"over seeds {seeds[0]}–{seeds[-1]} (episode of convergence per seed, in seed order; median in "
              "brackets, a learner that never converged counting as more than the budget):")
        print()
        print(experiments.summary_markdown(summaries, result.budget))
    else:
        print(result.markdown())
    for p in pngs:
        print(f"plot: {p}")
    return 0


def _journal(args: argparse.Namespace, hyper, expert):  # noqa: ANN001
    """The run's checkpoint journal (`tools.journal`): resumed with --resume, else a fresh one."""
    import hashlib

    from tools.journal import Journal, JournalError

    path = args.checkpoint or (args.out.with_name(args.out.name + ".checkpoint.jsonl") if args.out
                               else Path("experiment.checkpoint.jsonl"))
    settings = {"hyperparameters": hyper.to_json(), "episodes": args.episodes,
                "expert": None if expert is None else hashlib.sha256(expert.values.tobytes()).hexdigest()[:16]}
    if not args.resume:
        return Journal(path, settings)
    try:
        return Journal.resume(path, settings)
    except JournalError as exc:
        raise UsageError(str(exc)) from None


def register(cli) -> None:
    cli.command("experiment expert-vs-newbie",
                help="seed Table 3: episodes to convergence of a lessons 1-5 table vs a zero table",
                add_arguments=add_arguments, run=interruptible(run))
