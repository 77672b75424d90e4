"""`firebrigade finetune`: fine-tune a pretrained Q-table on the real kernel (seed §5.2), resumable."""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from pathlib import Path

from tools import finetune as ft
from tools.cli import UsageError, add_max_missed_argument, brigade_count
from tools.plots import PlotUnavailable
from tools.training import Hyperparameters

LESSON_EPSILON = Hyperparameters().lesson_epsilon
EPSILON_DECAY = Hyperparameters().epsilon_decay

HELP = "fine-tune a Q-table for N episodes against a fire-era rcrs-server kernel (resumable)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rcrs-home", type=Path, default=os.environ.get("RCRS_HOME"),
                   help="a built rcrs-server checkout (jars/ and lib/); default $RCRS_HOME")
    p.add_argument("--map", help="map name (test, sakae, …) or map directory")
    p.add_argument("--scenario", type=Path, help="scenario file (default: the fire-era profile's for the map)")
    p.add_argument("--episodes", type=int, default=50, help="episodes to reach in total (default 50, seed §5.2)")
    p.add_argument("--qtable", type=Path, help="the starting (pretrained) table")
    p.add_argument("--out", type=Path, required=True, help="the fine-tuned table (state and CSV go beside it)")
    p.add_argument("--brigades", type=brigade_count, default="all",
                   help="number of fire brigades to connect, or 'all' (default)")
    p.add_argument("--team", choices=("radio", "shared"), default="radio",
                   help="as `connect --team`: radio (default), each brigade its own world and the kernel's radio; "
                        "shared, one world in memory for the brigades of the process")
    p.add_argument("--seed", type=int, default=0, help="seed of the exploration RNG (default 0)")
    p.add_argument("--resume", action="store_true",
                   help="continue the interrupted run recorded beside --out (other options may be omitted)")
    p.add_argument("--think-time", type=int, dest="think_time_ms", metavar="MS",
                   help="kernel think time per step in ms (default: the profile's)")
    p.add_argument("--timesteps", type=int, help="steps per episode (default: the profile's)")
    p.add_argument("--epsilon", default=str(LESSON_EPSILON), metavar="E|table",
                   help=f"ε of the first episode, then ×{EPSILON_DECAY} per episode (seed §5.1). Default "
                        f"{LESSON_EPSILON}: the live kernel is one more lesson, and training restarts ε there at "
                        "each lesson; 'table' continues the input table's own schedule (often ≈ 0 after "
                        "training, i.e. greedy fine-tuning)")
    p.add_argument("--csv", type=Path, help="per-episode CSV (default OUT.csv)")
    p.add_argument("--plot", type=Path, help="learning-curve PNG written at the end (default OUT.png)")
    p.add_argument("--run-dir", type=Path, help="kernel logs, one folder per episode (default OUT.runs/)")
    p.add_argument("--stall-timeout", type=float, default=60.0,
                   help="seconds without a kernel message before an episode counts as failed (default 60)")
    p.add_argument("--netns", action="store_true",
                   help="run kernel and brigades in a loopback-only network namespace (Linux; the kernel "
                        "otherwise listens on every interface)")
    add_max_missed_argument(p)
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout at the end")
    g = p.add_argument_group("several kernels at once (tools/finetune_parallel.py)")
    g.add_argument("--kernels", type=int, default=1, metavar="N",
                   help="play rounds of N episodes at once against one table, their updates applied in "
                        "episode order (reproducible from --seed); needs --netns. Default 1: sequential")
    g.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                   help="with --kernels: play them on Ray (a local instance, or the cluster at ADDRESS)")


def _epsilon(text: str) -> float | None:
    if text == "table":
        return None
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f"--epsilon must be a number in [0, 1] or 'table', got {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise UsageError(f"--epsilon must lie in [0, 1], got {text}")
    return value


def _terminate_as_interrupt(signum, frame) -> None:  # noqa: ARG001 - signal handler signature
    raise KeyboardInterrupt


def run(args: argparse.Namespace) -> int:
    out: Path = args.out.resolve()
    if args.episodes <= 0:
        raise UsageError(f"--episodes must be positive, got {args.episodes}")
    epsilon = _epsilon(args.epsilon)
    brigades = args.brigades

    settings = None
    try:
        if args.map is not None or args.qtable is not None or not args.resume:
            if args.map is None or args.qtable is None:
                raise UsageError("--map and --qtable are required (with --resume they may both be omitted)")
            settings = ft.settings_for(
                map=args.map, scenario=str(args.scenario.resolve()) if args.scenario else None,
                brigades=str(brigades), seed=args.seed, think_time_ms=args.think_time_ms,
                timesteps=args.timesteps, qtable_in=args.qtable, team=args.team,
            )
        if args.resume:
            recorded = ft.load_state(ft.state_path_for(out)).settings
        else:
            recorded = settings
    except ft.FinetuneError as exc:
        raise UsageError(str(exc)) from None

    if args.rcrs_home is None:
        raise UsageError("--rcrs-home (or $RCRS_HOME) must name a built rcrs-server checkout")
    rcrs_home = Path(args.rcrs_home).resolve()
    if not rcrs_home.is_dir():
        raise UsageError(f"--rcrs-home {rcrs_home}: no such directory")

    play = ft.LiveEpisode(
        rcrs_home=rcrs_home,
        map=recorded.map,
        run_root=(args.run_dir or out.with_name(out.name + ".runs")).resolve(),
        scenario=Path(recorded.scenario) if recorded.scenario else None,
        brigades="all" if recorded.brigades == "all" else int(recorded.brigades),
        team=recorded.team,
        think_time_ms=recorded.think_time_ms,
        timesteps=recorded.timesteps,
        stall_timeout=args.stall_timeout,
        kernel_seed_base=ft.finetune_kernel_seed_base(recorded.seed),
        netns=args.netns,
        max_missed_fraction=args.max_missed,
    )
    request = ft.FinetuneRequest(out=out, episodes=args.episodes, settings=settings, csv_path=args.csv,
                                 resume=args.resume, epsilon=None if args.resume else epsilon)
    progress = ft.Progress(args.episodes)
    if args.kernels < 1:
        raise UsageError(f"--kernels must be ≥ 1, got {args.kernels}")
    if args.kernels > 1 and not args.netns:
        raise UsageError("--kernels N needs --netns: each kernel in its own loopback-only namespace")
    pool = None
    if args.kernels > 1:
        from tools import executor as ex

        try:
            pool = (ex.RayExecutor(args.ray or None, args.kernels) if args.ray is not None
                    else ex.ProcessPool(args.kernels))
        except ex.ExecutorError as exc:
            raise UsageError(str(exc)) from None
    previous = signal.signal(signal.SIGTERM, _terminate_as_interrupt)
    try:
        if pool is None:
            result = ft.run_finetune(request, play, progress=progress)
        else:
            from tools.finetune_parallel import run_finetune_parallel

            result = run_finetune_parallel(request, play, pool, kernels=args.kernels, progress=progress,
                                           isolate=pool.name == "ray")
    except ft.FinetuneError as exc:
        raise UsageError(str(exc)) from None
    except ft.FinetuneStopped as exc:
        print(f"firebrigade finetune: stopped: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        done = _committed(out)
        print(f"firebrigade finetune: interrupted; {done} episodes committed in {out}; "
              "continue with --resume", file=sys.stderr)
        return 130
    finally:
        if pool is not None:
            pool.close()
        signal.signal(signal.SIGTERM, previous)

    rows = result.state.rows
    print(f"finetune: {ft.summary_line(rows)}", file=sys.stderr)
    print(f"finetune: table {out}; CSV {result.csv_path}", file=sys.stderr)
    try:
        change = ft.compare_tables(ft.QTable.load(recorded.qtable_in), ft.QTable.load(out))
        print(f"finetune: {change['states_updated_live']} states updated live "
              f"({change['updated_and_known_before']} known from the input table, {change['updated_new']} new); "
              f"greedy action changed in {change['greedy_action_changed']}", file=sys.stderr)
    except ft.QTableError as exc:  # the input table went away meanwhile: the comparison is optional
        change = None
        print(f"finetune: no comparison with the input table ({exc})", file=sys.stderr)
    plot = (args.plot or out.with_name(out.name + ".png"))
    try:
        ft.learning_curve_png(plot, rows, title=f"fine-tuning on {Path(recorded.map).name} (live kernel)")
        print(f"finetune: learning curve {plot}", file=sys.stderr)
    except (PlotUnavailable, OSError, ValueError) as exc:  # the plot is optional
        print(f"finetune: no learning-curve plot ({exc})", file=sys.stderr)
    if args.json:
        print(json.dumps({"out": str(out), "csv": str(result.csv_path),
                          "episodes_done": result.state.episodes_done,
                          "newly_done": result.newly_done,
                          "rows": [r.to_json() for r in rows],
                          "failures": result.state.failures, "table_change": change}, indent=1))
    return 0


def _committed(out: Path) -> int:
    try:
        return ft.load_state(ft.state_path_for(out)).episodes_done
    except ft.FinetuneError:
        return 0


def register(cli) -> None:
    cli.command("finetune", help=HELP, add_arguments=add_arguments, run=run)
