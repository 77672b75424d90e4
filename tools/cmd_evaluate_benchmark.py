"""`firebrigade evaluate --benchmark contested` (also `evaluate-benchmark contested`): a Q-table against the
fixed strategies on the contested-city benchmark (`sim_lite.benchmarks`), held-out cases.

Every strategy plays the same cases; prints the mean legacy score and √B with 95% t-intervals, then the paired
margins of the table over every strategy. `--json` prints one object
``{"results": [{"scenario", "strategy", "mean", "ci95", "n", "sqrt_b"}], "margins": [{"scenario", "over",
"mean", "ci95": [lo, hi], "n", "sqrt_b"}]}`` (mean/ci95 are legacy score; `sqrt_b` holds the same for √B).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agent.decision.strategies import STRATEGY_NAMES
from sim_lite import benchmarks
from sim_lite.gml import MapError
from tools import contested
from tools.cli import UsageError, load_qtable
from tools.evaluation import QTABLE, default_maps_dir
from tools.progress import StatusLine

HELP = "the contested-city benchmark in sim_lite: a Q-table against the fixed strategies"


def default_qtable() -> Path:
    import qtables

    return Path(qtables.__file__).resolve().parent / "pretrained.npz"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("benchmark", choices=contested.BENCHMARKS, help="benchmark name")
    p.add_argument("--qtable", type=Path, help="Q-table to evaluate (default: the shipped qtables/pretrained.npz)")
    p.add_argument("--no-qtable", action="store_true", help="evaluate the fixed strategies only")
    p.add_argument("--families", nargs="+", metavar="NAME", default=list(benchmarks.FAMILIES),
                   help=f"benchmark families (default: all of {', '.join(benchmarks.FAMILIES)}; "
                        f"retired ones by name: {', '.join(benchmarks.RETIRED)})")
    p.add_argument("--strategies", nargs="+", metavar="NAME",
                   help=f"strategies besides qtable (default: all of {', '.join(STRATEGY_NAMES)})")
    p.add_argument("--seeds", type=int, default=10, help="held-out cases per family (default 10)")
    p.add_argument("--first-seed", type=int, default=0, help="index of the first held-out case (default 0)")
    p.add_argument("--split", choices=("heldout", "tuning"), default="heldout",
                   help="case split (default heldout; tuning is for choosing tables and calibrating)")
    p.add_argument("--profile", choices=tuple(benchmarks.PROFILE_LAMBDA), default=benchmarks.DEFAULT_PROFILE,
                   help="world profile: civilian model and random-ignition rate (default: the benchmark's, fire hurts civilians)")
    p.add_argument("--perception", choices=("omniscient", "los"), default=benchmarks.DEFAULT_PERCEPTION,
                   help="what the brigades see: the whole world (default; the README's figures) or line of sight")
    p.add_argument("--maps", type=Path, help="folder holding test/ and sakae/ (default: the maps the package ships)")
    p.add_argument("--json", action="store_true", help='print one JSON object {"results": [...], "margins": [...]}')
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def run(args: argparse.Namespace) -> int:
    if args.seeds < 1 or args.first_seed < 0:
        raise UsageError("--seeds must be ≥ 1 and --first-seed ≥ 0")
    for f in args.families:
        if f not in benchmarks.ALL_FAMILIES:
            raise UsageError(f"unknown family {f!r}; known: {', '.join(benchmarks.ALL_FAMILIES)}")
    names = list(args.strategies) if args.strategies else list(STRATEGY_NAMES)
    for n in names:
        if n not in STRATEGY_NAMES and n != QTABLE:
            raise UsageError(f"unknown strategy {n!r}; known: {', '.join(STRATEGY_NAMES)}")
    table = None if args.no_qtable else load_qtable(args.qtable or default_qtable())
    names = [n for n in names if n != QTABLE]
    if table is not None:
        names.insert(0, QTABLE)
    total = len(args.families) * args.seeds
    done = [0]
    status = StatusLine(not args.quiet)

    def on_case(case: benchmarks.ContestedCase, scores: dict[str, float]) -> None:
        done[0] += 1
        best = max(scores, key=scores.get)
        status.show(f"contested [{done[0]:4d}/{total}] {case.family} case {case.index}: best {best} "
                    f"{scores[best]:.3f}", force=done[0] == total)

    try:
        ev = contested.evaluate(table, args.families, cases=args.seeds, first_seed=args.first_seed,
                                split=args.split, strategies=names, maps_dir=args.maps or default_maps_dir(),
                                profile=args.profile, perception=args.perception, on_case=on_case)
    except (MapError, FileNotFoundError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    finally:
        status.end()
    if args.json:
        print(json.dumps(ev.to_json()))
        return 0
    print(f"contested benchmark ({args.split} cases {args.first_seed}–{args.first_seed + args.seeds - 1}, "
          f"profile {args.profile}): legacy score (A + H)·√B and √B at the last step, mean [95% t-interval]")
    print()
    print(ev.markdown())
    return 0


def register(cli) -> None:
    cli.command("evaluate-benchmark", help=HELP, add_arguments=add_arguments, run=run)
    cli.flag_alias("evaluate", "--benchmark", "evaluate-benchmark")
