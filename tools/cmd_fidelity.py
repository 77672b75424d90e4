"""`firebrigade fidelity episodes`: the same scenario and strategy K times in sim_lite and on the real kernel.

Prints, per checkpoint step, sim_lite's 10–90 % range of √B, buildings burnt out, buildings on fire,
extinguish commands and water used beside the kernel's values, and which kernel values fall inside
(`tools.fidelity`). Kernel values come from live runs (`--rcrs-home`, one fresh kernel per seed of
`--kernel-seeds`; wrap the command in `flock` so one kernel runs at a time on a shared machine) or from a
previous run's `--json` output (`--kernel-results FILE`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from agent.atomic import atomic_write
from agent.team import TEAM_MODES
from sim_lite.perception import PERCEPTION_MODES
from sim_lite.world_profile import KERNEL_PROFILES
from tools import fidelity as fd
from tools.cli import UsageError, load_qtable

HELP = "episode fidelity: sim_lite's seed range against the real kernel's runs, per checkpoint step"


def _seed_list(text: str) -> list[int]:
    out: list[int] = []
    for part in text.replace(" ", "").split(","):
        if not part:
            continue
        lo, _, hi = part.partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected seeds like 1-5 or 1,3,7, got {text!r}") from None
        if a > b or a < 0:
            raise argparse.ArgumentTypeError(f"bad seed range {part!r}")
        out.extend(range(a, b + 1))
    if not out:
        raise argparse.ArgumentTypeError("no kernel seeds given")
    return out


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--map", required=True, metavar="DIR|NAME",
                   help="an RCRS map directory, or a map name (under --rcrs-home's maps/, else the shared maps)")
    p.add_argument("--scenario", type=Path, help="scenario file (default: the kernel launcher's for the map)")
    p.add_argument("--profile", default="fire-era", choices=KERNEL_PROFILES,
                   help="world profile both worlds play (default fire-era)")
    who = p.add_mutually_exclusive_group(required=True)
    who.add_argument("--strategy", help="fixed strategy (extinguish_easiest, ..., adf), or rest: no fire-fighting "
                                        "in either world, which compares the fire models alone")
    who.add_argument("--qtable", type=Path, help="Q-table played greedily")
    p.add_argument("--seeds", type=int, default=20, help="sim_lite episodes, seeds 0..K-1 (default 20)")
    p.add_argument("--steps", type=int, default=300, help="steps per episode (default 300)")
    p.add_argument("--rcrs-home", type=Path, help="a built rcrs-server checkout: play the kernel runs live")
    p.add_argument("--kernel-seeds", type=_seed_list, default=list(range(1, 6)),
                   help="kernel random.seed of the live runs (default 1-5)")
    p.add_argument("--kernel-results", type=Path, metavar="FILE",
                   help="without --rcrs-home: the kernel runs of an earlier run's --json output")
    p.add_argument("--repeats", type=int, default=1, metavar="R",
                   help="with --rcrs-home: play each kernel seed R times (default 1), to show the kernel's own "
                        "noise (within-seed spread) beside the spread between seeds")
    p.add_argument("--run-dir", type=Path, help="with --rcrs-home: kernel run folders (default: a temp folder)")
    p.add_argument("--netns", action="store_true", help="run kernels in a loopback-only network namespace")
    p.add_argument("--team", choices=TEAM_MODES, default="shared",
                   help="the team in both worlds: 'shared' (default) plays one belief and one blackboard for all "
                        "brigades; 'radio' gives each brigade its own and the radio (sim_lite's loses reports to the noise of the "
                        "map's comms.cfg, as the kernel's channel does)")
    p.add_argument("--perception", choices=PERCEPTION_MODES, default="los",
                   help="sim_lite's brigades see by line of sight (default) or see everything")
    built = p.add_mutually_exclusive_group()
    built.add_argument("--fixed-buildings", action="store_true",
                       help="keep the GML's floors and building codes (default: draw them per seed as the kernel's "
                            "GIS does when the map's gis.cfg asks for it)")
    built.add_argument("--kernel-buildings", action="store_true",
                       help="sim_lite seed i plays the floors and building codes kernel run i mod n drew (from its "
                            "game log, or saved in --kernel-results): both worlds play the same buildings")
    p.add_argument("--kernel-ignitions", action="store_true",
                   help="sim_lite seed i replays the random ignitions of kernel run i mod n (from its game log, "
                        "or saved in --kernel-results) instead of drawing them; with --kernel-buildings both worlds "
                        "play the same city and the same random fires")
    p.add_argument("--kernel-burn-noise", action="store_true",
                   help="sim_lite seed i burns with the noise stream of kernel run i mod n's random.seed (the "
                        "kernel's fire simulator hands every building the same one), instead of its own draws")
    p.add_argument("--kernel-world", action="store_true",
                   help="all three of --kernel-buildings, --kernel-ignitions and --kernel-burn-noise: sim_lite plays "
                        "each kernel seed's own world, so that only the fights differ")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--json-file", type=Path, metavar="FILE", help="also write that JSON object to FILE")


def _map_dir(arg: str, rcrs_home: Path | None) -> Path:
    from sim_lite.gml import MapError, resolve_map_files
    from tools.evaluation import default_maps_dir

    path = Path(arg).expanduser()
    if path.is_dir():
        return path.resolve()
    for base in ([rcrs_home / "maps"] if rcrs_home else []) + [default_maps_dir()]:
        try:
            resolve_map_files(base / arg)
        except MapError:
            continue
        return (base / arg).resolve()
    raise UsageError(f"--map {arg}: no such map directory or map name")


def _player(args: argparse.Namespace):
    from agent.decision.policy import QPolicy
    from agent.decision.strategies import make_strategy

    if args.qtable is not None:
        table = load_qtable(args.qtable, profile=args.profile)
        return lambda seed: QPolicy(table.copy())
    import numpy as np

    try:  # a bad name fails now, before any kernel runs (make_strategy knows the names)
        make_strategy(args.strategy, rng=np.random.default_rng(0))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return lambda seed: make_strategy(args.strategy, rng=np.random.default_rng(seed))


def kernel_plan(seeds: list[int], repeats: int) -> list[tuple[int, int]]:
    """(seed, repeat) of every kernel run: seed by seed, each `repeats` times."""
    return [(seed, r) for seed in seeds for r in range(1, repeats + 1)]


def _live_runs(args: argparse.Namespace, map_dir: Path, scenario: Path | None, player,
               say) -> list[tuple[fd.Series, fd.KernelBuildings, fd.KernelIgnitions]]:
    import tempfile

    from agent import client
    from tools import kernel

    root = args.run_dir.resolve() if args.run_dir else Path(tempfile.mkdtemp(prefix="firebrigade-fidelity-"))
    out = []
    plan = kernel_plan(args.kernel_seeds, args.repeats)
    for k, (seed, rep) in enumerate(plan, 1):
        name = f"seed{seed}" + (f"-repeat{rep}" if args.repeats > 1 else "")
        for attempt in (1, 2):  # a run the brigades lost (a reset under load) is played once more
            run_dir = root / (name if attempt == 1 else f"{name}-try{attempt}")
            say(f"kernel run {k}/{len(plan)} (random.seed {seed}), logs in {run_dir} ...")
            try:
                with kernel.launch(args.rcrs_home, str(map_dir), scenario=scenario, profile=args.profile,
                                   timesteps=args.steps, run_dir=run_dir, netns=args.netns, seed=seed) as handle:
                    summary = client.run_brigades_sync("127.0.0.1", handle.port, "all", player(seed),
                                                       team_mode=args.team)
                    ok = summary.connected > 0 and summary.exit_code == 0
                    result = handle.wait(timeout=1800.0) if ok else None
            except kernel.KernelError as exc:
                raise UsageError(f"kernel seed {seed}: {str(exc).splitlines()[0]}") from None
            if result is not None:
                out.append(fd.kernel_run(Path(result.game_log)))
                break
            say(f"kernel seed {seed}: the brigades did not play the run to its end ({summary.reason})")
        else:
            raise UsageError(f"kernel seed {seed}: two failed runs; see {root}")
    return out


def _table(report: dict) -> str:
    lines = [f"fidelity: {report['map']} / {report['scenario']}, profile {report['profile']}, "
             f"{report['player']}; sim_lite seeds 0-{len(report['sim']['final']['sqrt_b']) - 1} "
             f"({report['perception']}), kernel seeds {report['kernel']['seeds'] or 'none'} "
             f"({report.get('kernel_team', 'radio')} team)",
             f"sim_lite's buildings: {report.get('buildings', 'drawn per seed')}; "
             f"its fires: {report.get('ignitions', 'random ignitions drawn at the profile rate')}; "
             f"burn noise: {report.get('burn_noise', 'its own draws')}",
             "sim_lite range is its 10-90 % quantiles; kernel values marked * lie outside it", ""]
    head = "| step | " + " | ".join(fd.METRICS) + " |"
    lines += [head, "|---|" + "---|" * len(fd.METRICS)]
    for row in report["checkpoints"]:
        cells = []
        for m in fd.METRICS:
            r = row[m]
            lo, hi = r["sim_range"]
            fmt = "{:.3f}" if m == "sqrt_b" else "{:.0f}"
            kv = " ".join(fmt.format(v) + ("" if ok else "*") for v, ok in zip(r["kernel"], r["inside"], strict=True))
            cells.append(f"{fmt.format(lo)}–{fmt.format(hi)}" + (f" / {kv}" if kv else ""))
        lines.append(f"| {row['step']} | " + " | ".join(cells) + " |")
    fin = report.get("final_inside")
    if fin:
        lines += ["", f"final √B and burnt-out both inside sim_lite's range in {fin['count']} of {fin['of']} kernel "
                      f"runs; mean final √B kernel − sim_lite = {fin['mean_sqrt_b_difference']:+.3f}"]
        for row in report.get("by_kernel_seed", ()):
            lo, hi = row["sim_range"]
            kv = " ".join(f"{b:.3f}" + ("" if ok else "*") for b, ok in zip(row["kernel_sqrt_b"], row["inside"],
                                                                           strict=True))
            lines.append(f"kernel seed {row['seed']}'s world: kernel √B {kv}; its {row['sim_seeds']} sim_lite seeds "
                         f"{row['sim_mean']:.3f} ({lo:.3f}–{hi:.3f}); kernel − sim_lite "
                         f"{row['mean_sqrt_b_difference']:+.3f}")
        if "same_world" in fin:
            lines.append(f"against the sim_lite seeds of their own world: {fin['same_world']['count']} of "
                         f"{fin['same_world']['of']} kernel runs inside")
        spread = report["kernel"].get("sqrt_b_spread") or {}
        within, between = spread.get("within_seed_sd"), spread.get("between_seed_sd")
        if within is not None:
            lines.append(f"kernel final √B: SD {within:.3f} within a seed (repeats)"
                         + (f", {between:.3f} between seeds" if between is not None else ""))
    return "\n".join(lines) + "\n"


def run(args: argparse.Namespace) -> int:
    if args.seeds < 1 or args.steps < 1:
        raise UsageError("--seeds and --steps must be at least 1")
    if args.repeats < 1:
        raise UsageError("--repeats must be at least 1")
    if args.repeats > 1 and args.rcrs_home is None:
        raise UsageError("--repeats plays the kernel runs again: it needs --rcrs-home")
    if args.rcrs_home is not None and args.kernel_results is not None:
        raise UsageError("give --rcrs-home (live kernel runs) or --kernel-results FILE, not both")
    rcrs_home = Path(args.rcrs_home).resolve() if args.rcrs_home else None
    if rcrs_home is not None and not rcrs_home.is_dir():
        raise UsageError(f"--rcrs-home {rcrs_home}: no such directory")
    map_dir = _map_dir(args.map, rcrs_home)
    player = _player(args)

    def say(msg: str) -> None:
        print(msg, file=sys.stderr, flush=True)

    if args.kernel_world:
        if args.fixed_buildings:
            raise UsageError("--kernel-world plays the kernel runs' buildings: it cannot keep the GML's "
                             "(--fixed-buildings)")
        args.kernel_buildings = args.kernel_ignitions = args.kernel_burn_noise = True
    for flag, on, what in (("--kernel-buildings", args.kernel_buildings, "buildings"),
                           ("--kernel-ignitions", args.kernel_ignitions, "random ignitions"),
                           ("--kernel-burn-noise", args.kernel_burn_noise, "burn noise")):
        if on and rcrs_home is None and args.kernel_results is None:
            raise UsageError(f"{flag} plays the kernel runs' {what}: give --rcrs-home or --kernel-results")

    kernel_runs: list[fd.Series] = []
    kernel_seeds: list[int] = []
    buildings: list[fd.KernelBuildings] | None = None
    ignitions: list[fd.KernelIgnitions] | None = None
    if args.kernel_results is not None:
        try:
            data = json.loads(args.kernel_results.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise UsageError(f"--kernel-results {args.kernel_results}: cannot read ({exc})") from None
        try:
            kernel_runs, kernel_seeds = fd.kernel_runs_from_json(data, str(args.kernel_results))
            buildings = fd.kernel_buildings_from_json(data, str(args.kernel_results))
            ignitions = fd.kernel_ignitions_from_json(data, str(args.kernel_results))
        except fd.FidelityError as exc:
            raise UsageError(str(exc)) from None
        for flag, on, saved, what in (("--kernel-buildings", args.kernel_buildings, buildings, "buildings"),
                                      ("--kernel-ignitions", args.kernel_ignitions, ignitions, "ignitions")):
            if on and not saved:
                raise UsageError(f"--kernel-results {args.kernel_results} holds no kernel {what} for {flag} (saved "
                                 "by an older version, or no kernel runs): play the kernel runs again with --rcrs-home")
        if args.kernel_burn_noise and not kernel_seeds:
            raise UsageError(f"--kernel-results {args.kernel_results} holds no kernel runs: --kernel-burn-noise "
                             "needs their seeds")

    with fd.temp_workdir() as work:
        try:
            scenario = fd.kernel_scenario_file(map_dir, args.scenario, Path(work))
            if rcrs_home is not None:  # a map sim_lite cannot play fails now, not after the kernel runs
                fd.sim_env(map_dir, scenario, args.profile, args.steps, perception=args.perception, team=args.team)
        except fd.FidelityError as exc:
            raise UsageError(str(exc)) from None
        if rcrs_home is not None:
            args.rcrs_home = rcrs_home
            played = _live_runs(args, map_dir, scenario, player, say)
            kernel_runs = [s for s, _, _ in played]
            buildings, ignitions = [b for _, b, _ in played], [i for _, _, i in played]
            kernel_seeds = [seed for seed, _ in kernel_plan(args.kernel_seeds, args.repeats)]
        try:
            sim_runs = []
            for seed in range(args.seeds):
                if not args.json and seed % 5 == 0:
                    say(f"sim_lite episode {seed + 1}/{args.seeds} ...")
                run = seed % len(kernel_seeds) if kernel_seeds else None  # the kernel run whose world it plays
                env = fd.sim_env(map_dir, scenario, args.profile, args.steps, perception=args.perception,
                                 gis_seed=None if args.fixed_buildings else seed, team=args.team,
                                 buildings=buildings[run] if args.kernel_buildings else None,
                                 ignitions=ignitions[run] if args.kernel_ignitions else None,
                                 kernel_noise_seed=kernel_seeds[run] if args.kernel_burn_noise else None)
                sim_runs.append(fd.sim_series(env, player, seed))
        except fd.FidelityError as exc:
            raise UsageError(str(exc)) from None

    meta = {"map": map_dir.name, "scenario": args.scenario.name if args.scenario else "the launcher's default",
            "profile": args.profile, "player": f"qtable {args.qtable.name}" if args.qtable else args.strategy,
            "perception": args.perception, "steps": args.steps, "kernel_team": args.team,
            "buildings": "the GML's" if args.fixed_buildings else
            "the kernel runs' (sim_lite seed i: kernel run i mod n)" if args.kernel_buildings else
            "drawn per seed as the kernel's GIS does",
            "ignitions": "the kernel runs' random ignitions (sim_lite seed i: kernel run i mod n)"
            if args.kernel_ignitions else "random ignitions drawn at the profile's rate",
            "burn_noise": "the kernel's stream of each run's random.seed (sim_lite seed i: kernel run i mod n)"
            if args.kernel_burn_noise else "sim_lite's own draws"}
    # Which kernel seed's world each sim_lite seed played (its buildings, fires or burn noise), if any.
    same_world = args.kernel_buildings or args.kernel_ignitions or args.kernel_burn_noise
    sim_worlds = [kernel_seeds[j % len(kernel_seeds)] for j in range(args.seeds)] if same_world else None
    report = fd.report_json(sim_runs, kernel_runs, args.steps, meta, kernel_seeds, buildings, ignitions, sim_worlds)
    text = json.dumps(report, sort_keys=True)
    if args.json_file is not None:
        atomic_write(args.json_file, text + "\n")
    print(text if args.json else _table(report), end="\n" if args.json else "")
    return 0


def register(cli) -> None:  # noqa: ANN001 - tools.cli.CommandLine
    cli.command("fidelity episodes", help=HELP, add_arguments=add_arguments, run=run)
