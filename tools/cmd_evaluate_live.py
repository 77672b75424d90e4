"""`firebrigade evaluate --live` (also `evaluate-live`): Q-tables and fixed strategies on the real kernel (seed Table 2)."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
from pathlib import Path

from agent.atomic import atomic_write
from tools import executor
from tools import live_eval as le
from tools.cli import UsageError, brigade_count
from tools.finetune import Progress
from tools.kernel.checkout import NodeHomes
from tools.kernel.errors import KernelError
from tools.progress import StatusLine

HELP = "evaluate Q-tables and fixed strategies on a fire-era rcrs-server kernel (seed Table 2)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rcrs-home", action="append", metavar="[NODE=]PATH",
                   help="a built rcrs-server checkout (jars/ and lib/); default $RCRS_HOME. With --ray, "
                        "NODE=PATH names the checkout of one node (host name or IP; repeatable), PATH alone "
                        "that of every node; a node with neither uses its own $RCRS_HOME")
    p.add_argument("--map", action="append", dest="maps", metavar="NAME|DIR",
                   help="a map to evaluate on (repeatable; default: test)")
    p.add_argument("--scenario", action="append", dest="scenarios", metavar="FILE",
                   help="scenario file for the --map in the same position (default: the profile's)")
    p.add_argument("--qtable", action="append", default=[], metavar="NAME=FILE",
                   help="a table to play greedily, e.g. finetuned=ft.npz (repeatable)")
    p.add_argument("--strategies", default="all",
                   help="fixed strategies: 'all' (default), 'none', or a comma list of "
                        + ", ".join(le.STRATEGY_NAMES))
    p.add_argument("--seeds", type=int, default=3, help="runs per (map, contender): seeds 1..N (default 3)")
    p.add_argument("--brigades", type=brigade_count, default="all", help="fire brigades to connect, or 'all' (default)")
    p.add_argument("--think-time", type=int, dest="think_time_ms", metavar="MS",
                   help="kernel think time per step in ms (default: the profile's)")
    p.add_argument("--timesteps", type=int, help="steps per run (default: the profile's)")
    p.add_argument("--runs", type=Path, help="JSONL of finished runs, appended as they end (enables --resume)")
    p.add_argument("--resume", action="store_true", help="skip the runs already in --runs")
    p.add_argument("--run-dir", type=Path, help="kernel logs, one folder per run (default: a temp folder)")
    p.add_argument("--json", action="store_true",
                   help='print one JSON object {"results": [{"scenario", "strategy", "mean", "ci95", "n"}, ...], '
                        '"paired": [...], "runs": [...]} instead of the markdown table (as offline evaluate)')
    p.add_argument("--json-file", type=Path, metavar="FILE", help="also write that JSON object to FILE")
    p.add_argument("--markdown", type=Path, metavar="FILE", help="also write the markdown table to FILE")
    p.add_argument("--netns", action="store_true",
                   help="run kernels and brigades in a loopback-only network namespace (Linux)")
    p.add_argument("--stall-timeout", type=float, default=60.0, help="seconds of kernel silence = failed run")
    executor.add_executor_arguments(p, what="kernel runs (each its own kernel; use with --netns)")


def _terminate_as_interrupt(signum, frame) -> None:  # noqa: ARG001
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    homes = NodeHomes.parse(args.rcrs_home, os.environ.get("RCRS_HOME"))
    if args.ray is None:
        if homes.default is None:
            raise UsageError("--rcrs-home (or $RCRS_HOME) must name a built rcrs-server checkout")
        rcrs_home = Path(homes.default).resolve()
        if not rcrs_home.is_dir():
            raise UsageError(f"--rcrs-home {rcrs_home}: no such directory")
    else:
        rcrs_home = Path(homes.default or ".")  # each node finds its own (NodeHomes), checked below
    if (args.workers > 1 or args.ray is not None) and not args.netns:
        raise UsageError("runs at once need --netns: each kernel in its own loopback-only namespace, "
                         "so their ports never collide")
    if args.seeds <= 0:
        raise UsageError(f"--seeds must be positive, got {args.seeds}")
    if args.resume and args.runs is None:
        raise UsageError("--resume needs --runs FILE (the runs recorded so far)")
    maps = args.maps or ["test"]
    scenarios = args.scenarios or []
    if scenarios and len(scenarios) != len(maps):
        raise UsageError(f"{len(scenarios)} --scenario for {len(maps)} --map: give one per map, or none")
    cases = [le.LiveScenario(name=Path(m).name if not scenarios else f"{Path(m).name}/{Path(s).stem}",
                             map=m, scenario=str(Path(s).resolve()) if scenarios else None)
             for m, s in zip(maps, scenarios or [None] * len(maps), strict=True)]
    if len({c.name for c in cases}) != len(cases):
        raise UsageError("the same map/scenario is given twice")
    brigades: int | str = args.brigades
    try:
        contenders = le.parse_contenders(args.qtable, "" if args.strategies == "none" else args.strategies)
    except le.LiveEvalError as exc:
        raise UsageError(str(exc)) from None

    run_root = args.run_dir.resolve() if args.run_dir else Path(tempfile.mkdtemp(prefix="firebrigade-live-"))
    play = le.LivePlay(rcrs_home=rcrs_home, run_root=run_root, brigades=brigades,
                       think_time_ms=args.think_time_ms, timesteps=args.timesteps,
                       stall_timeout=args.stall_timeout, netns=args.netns)
    seeds = list(range(1, args.seeds + 1))
    total = len(cases) * len(contenders) * len(seeds)
    try:
        status = executor.TaskProgress("evaluate-live", total, StatusLine(True))
        pool = executor.executor_from(args, status, cpus_per_task=1.0)
    except executor.ExecutorError as exc:
        raise UsageError(str(exc)) from None
    if isinstance(pool, executor.RayExecutor):
        play.homes = homes
        missing = [f"node {node}: {result.reason.split(': ', 1)[-1]}"
                   for node, result in pool.on_every_node(check_node, homes)
                   if isinstance(result, executor.TaskFailed)]
        if missing:
            pool.close()
            for line in missing:
                print(f"firebrigade evaluate-live: {line}", file=sys.stderr)
            return 2
    print(f"evaluate-live: {len(cases)} scenario(s) × {len(contenders)} contender(s) × {len(seeds)} seed(s) "
          f"= {total} kernel runs; kernel logs in {run_root}", file=sys.stderr)
    previous = signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    try:
        runs = le.run_live_evaluation(cases, contenders, seeds, play, runs_file=args.runs, resume=args.resume,
                                      progress=Progress(total), executor=pool)
    except le.LiveEvalError as exc:
        print(f"firebrigade evaluate-live: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        kept = f"; finished runs are in {args.runs} (continue with --resume)" if args.runs else ""
        print(f"firebrigade evaluate-live: interrupted{kept}", file=sys.stderr)
        return 130
    finally:
        pool.close()
        status.end()
        signal.signal(signal.SIGTERM, previous)

    summary = le.summarise(runs, cases, contenders)
    table = le.markdown(summary)
    if args.json:
        print(json.dumps(summary))
    else:
        print(table, end="")
    if args.markdown is not None:
        atomic_write(args.markdown, table)
    if args.json_file is not None:
        atomic_write(args.json_file, json.dumps(summary, indent=1) + "\n")
    return 0


def check_node(homes: NodeHomes) -> str:
    """Run on every node of a Ray cluster before any kernel: its checkout, or a KernelError naming the fault."""
    try:
        return homes.check_here()
    except KernelError as exc:
        raise le.LiveEvalError(str(exc)) from None


def register(cli) -> None:
    cli.command("evaluate-live", help=HELP, add_arguments=add_arguments, run=run)
    cli.flag_alias("evaluate", "--live", "evaluate-live")
