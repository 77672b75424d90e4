"""`firebrigade evaluate`: seed Table 1 offline — a Q-table against the fixed strategies in sim_lite.

Every strategy plays the same cases (scenario, seed): the paper's two test scenarios (3 fires, 2 near the
civilian and 1 far; 4 fires, 3 near and 1 far) on one fixed generated city (`paper-*`), on a new held-out
generated city per seed (`heldout-*`), and on the real maps (`test-*`, `sakae-*`, and `<dir>-*` for every
`--map DIR`). Prints the mean legacy score with its 95% t-interval as a markdown table, then the paired
margins of the table over every strategy; `--json` prints exactly one object
``{"results": [{"scenario", "strategy", "mean", "ci95": [lo, hi], "n"}, ...]}``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from agent.decision.strategies import STRATEGY_NAMES
from sim_lite.gml import MapError
from tools import datapaths, evaluation, executor
from tools.cli import UsageError, interruptible, load_qtable
from tools.progress import StatusLine
from tools.training import TRAINING_WORLD, TrainingWorld


def default_qtable() -> Path:
    import qtables

    return Path(qtables.__file__).resolve().parent / "pretrained.npz"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--qtable", type=Path, help="Q-table to evaluate (default: the shipped qtables/pretrained.npz)")
    p.add_argument("--no-qtable", action="store_true", help="evaluate the fixed strategies only")
    p.add_argument("--scenarios", nargs="+", metavar="NAME",
                   help=f"scenarios (default: {' '.join(evaluation.DEFAULT_SCENARIOS)})")
    p.add_argument("--strategies", nargs="+", metavar="NAME",
                   help=f"strategies besides qtable (default: all of {', '.join(STRATEGY_NAMES)})")
    p.add_argument("--seeds", type=int, default=10, help="cases (seeds) per scenario (default 10)")
    p.add_argument("--first-seed", type=int, default=0,
                   help="index of the first case (default 0); cases are numbered per scenario, disjoint sets "
                        "of indices give disjoint held-out cities")
    p.add_argument("--map", action="append", default=[], metavar="DIR",
                   help="also evaluate on this RCRS map directory or map name (scenarios <name>-3fires, -4fires); repeatable")
    p.add_argument("--maps", type=Path, help="folder holding test/ and sakae/ (default: the maps the package ships)")
    p.add_argument("--brigades", type=int, default=2, help="fire brigades per case (default 2)")
    p.add_argument("--png-dir", type=Path, metavar="DIR",
                   help="end-of-run city pictures per scenario and strategy (first seed), and score bars")
    p.add_argument("--json", action="store_true", help='print one JSON object {"results": [...]}')
    p.add_argument("--out", type=Path, metavar="FILE",
                   help="also write that JSON object to FILE (atomically, when every case is done)")
    p.add_argument("--checkpoint", type=Path, metavar="FILE",
                   help="journal of finished cases, kept until the run completes (default OUT.checkpoint.jsonl, "
                        "or ./evaluate.checkpoint.jsonl without --out)")
    p.add_argument("--resume", action="store_true",
                   help="continue an interrupted run from its checkpoint journal (same options as that run)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.add_argument("--benchmark", metavar="NAME",
                   help="evaluate on a benchmark instead (contested: the contested benchmark's families); "
                        "see `firebrigade evaluate --benchmark contested --help` for its options")
    p.add_argument("--live", action="store_true",
                   help="evaluate on a real fire-era rcrs-server kernel instead (seed Table 2); "
                        "see `firebrigade evaluate --live --help` for its options")
    from sim_lite.perception import PERCEPTION_MODES
    from sim_lite.world_profile import PROFILE_NAMES

    g = p.add_argument_group("world (default: the one the table was trained in, else "
                             f"{TRAINING_WORLD.profile}/{TRAINING_WORLD.perception})")
    g.add_argument("--profile", choices=PROFILE_NAMES, help="world profile (sim_lite/world_profile.py)")
    g.add_argument("--perception", choices=PERCEPTION_MODES, help="los (the kernel's line of sight) or omniscient")
    executor.add_executor_arguments(p, what="cases")


def world_for(args: argparse.Namespace, table) -> TrainingWorld:  # noqa: ANN001 - a QTable or None
    """The world to evaluate in: the flags given, the rest from the table's training world (or the default)."""
    base = (TrainingWorld.of_table(table) if table is not None else None) or TRAINING_WORLD
    return TrainingWorld(args.profile or base.profile, args.perception or base.perception, base.ignitions)


def run(args: argparse.Namespace) -> int:
    if args.seeds < 1 or args.first_seed < 0:
        raise UsageError("--seeds must be ≥ 1 and --first-seed ≥ 0")
    if args.brigades < 1:
        raise UsageError("--brigades must be ≥ 1")
    try:
        args.map = [datapaths.find_map(d) for d in args.map]
    except datapaths.DataNotFoundError as exc:
        raise UsageError(f"--map: {exc}") from None
    table = None
    if not args.no_qtable:
        table = load_qtable(args.qtable or default_qtable())
    world = world_for(args, table)
    if table is not None:
        from sim_lite.world_profile import check_played_in

        check_played_in(table.world_profile, world.profile, f"Q-table {args.qtable or default_qtable()}")
    scenarios = list(args.scenarios) if args.scenarios else list(evaluation.DEFAULT_SCENARIOS)
    scenarios += [f"{d.name}-{layout}" for d in args.map for layout in evaluation.LAYOUTS
                  if f"{d.name}-{layout}" not in scenarios]
    known = evaluation.scenario_families(args.maps, args.map)
    for sc in scenarios:
        if sc not in known:
            raise UsageError(f"unknown scenario {sc!r}; known: {', '.join(known)}")
    names = list(args.strategies) if args.strategies else list(STRATEGY_NAMES)
    for n in names:
        if n not in STRATEGY_NAMES and n != evaluation.QTABLE:
            raise UsageError(f"unknown strategy {n!r}; known: {', '.join(STRATEGY_NAMES)}")
    if table is not None and evaluation.QTABLE not in names:
        names.insert(0, evaluation.QTABLE)
    if table is None and evaluation.QTABLE in names:
        names.remove(evaluation.QTABLE)

    total = len(scenarios) * args.seeds
    status = StatusLine(not args.quiet)
    journal = _journal(args, table, scenarios, names, world)
    progress = executor.TaskProgress("evaluate", total, status)
    progress.skipped = len(journal.units)  # finished by an earlier run: resumed, not played again

    def on_case(case: evaluation.CaseRef, outcomes: list) -> None:
        key = _case_key(case)
        if key not in journal.units:
            journal.add(key, [{"strategy": o.strategy, "seed": o.seed, "score": o.score} for o in outcomes])
        top = max(o.score for o in outcomes)
        leaders = [o.strategy for o in outcomes if o.score == top]
        best = (f"all {len(leaders)} strategies tie at {top:.3f}" if len(leaders) == len(outcomes)
                else f"best {', '.join(leaders)} {top:.3f}")
        status.show(f"evaluate {case.scenario} seed {case.seed}: {best}", force=True)

    def finished(case: evaluation.CaseRef) -> list | None:
        rows = journal.units.get(_case_key(case))
        if rows is None:
            return None
        return [evaluation.Outcome(case.scenario, r["strategy"], int(r["seed"]), float(r["score"]), None)
                for r in rows]

    pictures: list[Path] = []
    pool = None
    try:
        pool = executor.executor_from(args, progress)
        ev = evaluation.evaluate(table, scenarios, seeds=args.seeds, strategies=names, maps_dir=args.maps,
                                 extra_maps=args.map, n_brigades=args.brigades, first_seed=args.first_seed,
                                 on_case=on_case, png_dir=args.png_dir, executor=pool, finished=finished,
                                 world=world)
    except (MapError, FileNotFoundError, ValueError, executor.ExecutorError, executor.TaskError) as exc:
        journal.close(complete=False)
        raise UsageError(str(exc)) from None
    except KeyboardInterrupt:
        status.end()
        kept = journal.interrupted(f"{len(journal.units)} finished cases are", "no case had finished")
        print(f"firebrigade: interrupted ({kept})", file=sys.stderr)
        return 130
    finally:
        if pool is not None:
            pool.close()
        progress.end()
    if args.out is not None:
        from agent.atomic import atomic_write

        atomic_write(args.out, json.dumps(ev.results_json()) + "\n")
    journal.close(complete=True)
    if args.png_dir is not None:
        from tools import plots

        pictures += [args.png_dir / f"{sc}-{st}.png" for sc in scenarios for st in names]
        for sc in scenarios:
            rows = [(st, *_ci(ev.summary(sc, st))) for st in names]
            pictures.append(plots.score_bars(args.png_dir / f"{sc}-scores.png", sc, rows))
    if args.json:
        print(json.dumps(ev.results_json()))
        return 0
    print(f"legacy score (A + H)·√B at the last step, mean [95% t-interval] over {args.seeds} seeds, in the "
          f"{world.profile} world ({world.perception})")
    print()
    print(ev.markdown())
    margins = ev.margins_markdown()
    if margins:
        print()
        print("paired margin of the Q-table over each strategy (same cases), mean [95% t-interval]")
        print()
        print(margins)
    for p in pictures:
        print(f"png: {p}")
    return 0


def _case_key(case: evaluation.CaseRef) -> str:
    return f"{case.scenario}/{case.index}"


def _journal(args: argparse.Namespace, table, scenarios: list[str], names: list[str],  # noqa: ANN001
             world: TrainingWorld):
    """The run's checkpoint journal (`tools.journal`): resumed with --resume, else a fresh one."""
    import hashlib

    from tools.journal import Journal, JournalError

    path = args.checkpoint or (args.out.with_name(args.out.name + ".checkpoint.jsonl") if args.out
                               else Path("evaluate.checkpoint.jsonl"))
    settings = {"qtable": None if table is None else hashlib.sha256(table.values.tobytes()).hexdigest()[:16],
                "scenarios": scenarios, "strategies": names, "seeds": args.seeds, "first_seed": args.first_seed,
                "brigades": args.brigades, "maps": str(args.maps) if args.maps else None,
                "map": [str(d) for d in args.map], "world": world.to_json()}
    if not args.resume:
        return Journal(path, settings)
    try:
        return Journal.resume(path, settings)
    except JournalError as exc:
        raise UsageError(str(exc)) from None


def _ci(s: evaluation.Summary) -> tuple[float, float, float]:
    return s.mean, s.lo, s.hi


def register(cli) -> None:
    cli.command("evaluate", help="seed Table 1 in sim_lite: a Q-table against the fixed strategies",
                add_arguments=add_arguments, run=interruptible(run))
