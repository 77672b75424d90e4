"""`firebrigade kernel`: run a fire-era rcrs-server kernel headless; `firebrigade kernel-scenario`: make scenarios."""

from __future__ import annotations

import argparse
import json
import os
import shlex
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np

from sim_lite.world_profile import KERNEL_PROFILES
from tools.cli import UsageError, port_number

KERNEL_HELP = ("Start an rcrs-server kernel (fire-era profile) headless with all simulators and the sample "
               "civilians, print the agent port, follow the run and report the legacy score.")
SCENARIO_HELP = "Generate a fire scenario (only fire brigade and civilian slots) from a real RCRS map."


def _add_kernel_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rcrs-home", default=os.environ.get("RCRS_HOME"),
                   help="built rcrs-server checkout (jars/ and lib/); default $RCRS_HOME")
    p.add_argument("--map", required=True, help="map name under RCRS_HOME/maps or of a shipped map (test, sakae, sakae-fire-era), or a map directory (map/ + config/)")
    p.add_argument("--scenario", help="scenario.xml to run (default: our shipped fire scenario for the map)")
    p.add_argument("--profile", choices=KERNEL_PROFILES, default="fire-era",
                   help="world profile (the one FireEnv(profile=...) reads): fire-era: legacy score, ignitions, "
                        "fast steps (default); head: the map's config as shipped")
    p.add_argument("--think-time", type=int, metavar="MS", help="longest agent think time per step (ms)")
    p.add_argument("--port", type=port_number, help="agent port (default: a free even port with port+1 free)")
    p.add_argument("--timesteps", type=int, default=300, help="steps to run (default 300)")
    p.add_argument("--run-dir", help="where config, scenario and logs go (default: a new temporary directory)")
    p.add_argument("--seed", type=int, help="the kernel's random.seed (ignitions, GIS floors/codes)")
    p.add_argument("--ignition-lambda", type=float, help="random ignitions per step (Poisson mean)")
    p.add_argument("--connect-time", type=int, metavar="MS",
                   help="the kernel starts after this long even if brigade slots are empty")
    p.add_argument("--netns", action="store_true",
                   help="run everything in a loopback-only network namespace (Linux; then use --then for the agent)")
    p.add_argument("--then", metavar="COMMAND",
                   help="run COMMAND once the kernel is ready ({port} and $FIREBRIGADE_KERNEL_PORT give the port); "
                        "it runs inside the namespace with --netns")
    p.add_argument("--timeout", type=float, help="give up if the run has not ended after this many seconds")
    p.add_argument("--json", action="store_true", help="print the result as one JSON object on stdout")


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _run_kernel(args: argparse.Namespace) -> int:
    from tools.kernel import KernelError, launch
    from tools.kernel.launcher import write_result

    if not args.rcrs_home:
        raise UsageError("--rcrs-home not given and RCRS_HOME not set")
    info = sys.stderr if args.json else sys.stdout

    def say(msg: str) -> None:
        print(msg, file=info, flush=True)

    if not args.netns:
        say("note: the rcrs kernel listens on ALL network interfaces (and on port+1); "
            "use --netns to keep it on a private loopback")
    agent: subprocess.Popen | None = None
    handle = None
    # SIGTERM is handled like Ctrl-C: stop everything we started, then report.
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        handle = launch(args.rcrs_home, args.map, scenario=args.scenario, profile=args.profile,
                        think_time_ms=args.think_time, port=args.port, timesteps=args.timesteps,
                        run_dir=args.run_dir, netns=args.netns, seed=args.seed,
                        ignition_lambda=args.ignition_lambda, connect_time_ms=args.connect_time,
                        progress=lambda m: say(f"  {m}"))
        say(f"kernel ready: agent port {handle.port} on {handle.host}; waiting for {handle.brigades} fire brigades "
            f"(run dir {handle.plan.run_dir})")
        if args.then:
            env = {**os.environ, "FIREBRIGADE_KERNEL_PORT": str(handle.port), "FIREBRIGADE_KERNEL_HOST": handle.host,
                   "FIREBRIGADE_KERNEL_BRIGADES": str(handle.brigades)}
            command = args.then.replace("{port}", str(handle.port))
            # With --json our stdout carries only the result: the agent's output goes to stderr then.
            agent = subprocess.Popen(command, shell=True, env=env, start_new_session=True,
                                     stdout=sys.stderr if args.json else None)
            say(f"  running: {command}")
        total = args.timesteps

        def step(n: int, score: float | None) -> None:
            if n == total or n % 10 == 0:
                say(f"  step {n}/{total}" + (f"  score {score:.4f}" if score is not None else ""))

        result = handle.wait(args.timeout, progress=step, watch=agent)
    except KeyboardInterrupt:
        if handle is not None:
            handle.stop()
        say("interrupted: every kernel process stopped")
        return 130
    except KernelError as exc:
        print(f"firebrigade kernel: error: {exc}", file=sys.stderr)
        return 1
    finally:
        if agent is not None and agent.poll() is None:
            try:
                os.killpg(agent.pid, signal.SIGTERM)
                agent.wait(timeout=10)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                os.killpg(agent.pid, signal.SIGKILL)
    write_result(result, Path(result.run_dir) / "result.json")
    if args.json:
        print(json.dumps(result.to_json()))
    else:
        def fmt(v: float | None) -> str:
            return "n/a" if v is None else f"{v:.4f}"
        say(f"run ended after {result.steps}/{result.timesteps} steps in {result.wall_time_s:.1f} s "
            f"(start-up {result.startup_s:.1f} s)")
        say(f"final score {fmt(result.score)}; legacy score {fmt(result.legacy_score)} = civilian term "
            f"{fmt(result.civilian_term)} (alive {result.civilians_alive}/{result.civilians}, health "
            f"{fmt(result.civilian_health)}) x building term {fmt(result.building_term)} (B = {fmt(result.building_damage)})")
        say(f"buildings at the end: {result.buildings_burning} burning, {result.buildings_extinguished} put out, "
            f"{result.buildings_burnt_out} burnt out")
        if result.brigade_steps is not None:
            say(f"missed brigade-steps (no command reached the kernel in its think time): "
                f"{result.missed_brigade_steps} of {result.brigade_steps} ({100 * (result.missed_fraction or 0):.2f} %)"
                + "".join(f"; brigade {b}: {len(v)}" for b, v in result.missed_by_brigade.items() if v))
        say(f"logs: {Path(result.kernel_log).parent}")
    return 0


def _add_scenario_arguments(p: argparse.ArgumentParser) -> None:
    from tools.kernel.scenario import FireScenarioSpec

    d = FireScenarioSpec()
    p.add_argument("--map", required=True, help="map directory (map/map.gml + config/) or map/map.gml itself")
    p.add_argument("-o", "--output", required=True, help="scenario.xml to write")
    p.add_argument("--seed", type=int, default=0, help="seed of the generator (default 0)")
    for name in ("fires", "fire_brigades", "civilians", "refuges", "hydrants", "gas_stations"):
        flag = "--" + name.replace("_", "-")
        p.add_argument(flag, type=int, help=f"how many (default: per map; {getattr(d, name)} for unknown maps)")
    p.add_argument("--json", action="store_true", help="print the scenario as JSON")


def _run_scenario(args: argparse.Namespace) -> int:
    from dataclasses import asdict, replace

    from sim_lite.gml import MapError, resolve_map_files
    from tools.datapaths import DataNotFoundError, find_map
    from tools.kernel import KernelError
    from tools.kernel.gmlmap import read_map_areas
    from tools.kernel.scenario import check_scenario, generate_fire_scenario, write_scenario
    from tools.kernel.scenarios import spec_for

    path = Path(args.map)
    if path.suffix == ".gml":
        gml = path
    else:  # a map directory or a map name (the shipped maps hold map.gml.xz)
        try:
            gml, _ = resolve_map_files(find_map(args.map))
        except (DataNotFoundError, MapError) as exc:
            raise UsageError(f"--map: {exc}") from None
    name = (gml.parent.parent if gml.parent.name == "map" else gml.parent).name
    try:
        areas = read_map_areas(gml)
        spec = spec_for(name, areas)
        overrides = {k: getattr(args, k) for k in ("fires", "fire_brigades", "civilians", "refuges", "hydrants",
                                                   "gas_stations") if getattr(args, k) is not None}
        spec = replace(spec, **overrides)
        scen = generate_fire_scenario(areas, spec, np.random.default_rng(args.seed))
        check_scenario(scen, areas)
        comment = (f"generated by firebrigade kernel-scenario: map={name} seed={args.seed} "
                   + " ".join(f"{k}={v}" for k, v in asdict(spec).items()))
        write_scenario(scen, Path(args.output), comment=comment)
    except KernelError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps({"map": name, "seed": args.seed, "spec": asdict(spec), "scenario": asdict(scen)}))
    else:
        print(f"wrote {args.output}: {len(scen.fires)} fires, {len(scen.fire_brigades)} fire brigades, "
              f"{len(scen.civilians)} civilians, {len(scen.refuges)} refuges, {len(scen.hydrants)} hydrants, "
              f"{len(scen.gas_stations)} gas stations  ({shlex.quote(comment)})")
    return 0


BENCH_HELP = ("Time a short episode of our brigades on the fire-era profile and on the stock (head) profile, "
              "side by side on this machine, and report the ratio.")


def _add_bench_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--rcrs-home", default=os.environ.get("RCRS_HOME"), help="built rcrs-server checkout")
    p.add_argument("--map", default="test", help="map name or directory (default test)")
    p.add_argument("--steps", type=int, default=50, help="steps per episode (default 50)")
    p.add_argument("--strategy", default="extinguish_nearest_to_me", help="fixed strategy of our brigades")
    p.add_argument("--profiles", default="fire-era,head", help="profiles to time, in order (default fire-era,head)")
    p.add_argument("--no-netns", action="store_true", help="do not use a loopback-only network namespace")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")


def _run_bench(args: argparse.Namespace) -> int:
    from agent.client import run_brigades_sync
    from agent.decision.strategies import STRATEGY_NAMES, make_strategy
    from tools.kernel import KernelError, launch
    from tools.kernel.netns import enter_loopback_namespace

    if not args.rcrs_home:
        raise UsageError("--rcrs-home not given and RCRS_HOME not set")
    if args.strategy not in STRATEGY_NAMES:
        raise UsageError(f"unknown strategy {args.strategy!r}; known: {', '.join(STRATEGY_NAMES)}")
    profiles = [p.strip() for p in args.profiles.split(",") if p.strip()]
    info = sys.stderr if args.json else sys.stdout
    rows = []
    try:
        if not args.no_netns:
            enter_loopback_namespace()
        for i, profile in enumerate(profiles, 1):
            print(f"[{i}/{len(profiles)}] {profile}: {args.steps} steps on {args.map} ...", file=info, flush=True)
            with launch(args.rcrs_home, args.map, profile=profile, timesteps=args.steps) as kernel:
                policy = make_strategy(args.strategy, rng=np.random.default_rng(0))
                summary = run_brigades_sync(kernel.host, kernel.port, kernel.brigades, policy)
                r = kernel.wait(timeout=3600, terms=False)
            rows.append({"profile": profile, "steps": r.steps, "startup_s": round(r.startup_s, 2),
                         "steps_s": round(r.steps_s, 2), "s_per_step": round(r.steps_s / max(1, r.steps), 4),
                         "brigades": summary.connected, "extinguish_sent": summary.extinguish_sent,
                         "score": r.score})
    except KernelError as exc:
        print(f"firebrigade bench kernel: error: {exc}", file=sys.stderr)
        return 1
    base = rows[-1]["s_per_step"] if rows else 0.0
    for row in rows:
        row["step_time_vs_last"] = round(row["s_per_step"] / base, 3) if base else None
    if args.json:
        print(json.dumps({"map": args.map, "steps": args.steps, "runs": rows}))
    else:
        for row in rows:
            print(f"{row['profile']:>9}: start-up {row['startup_s']:6.1f} s, {row['s_per_step'] * 1000:7.1f} ms/step "
                  f"({row['step_time_vs_last']:.3f} x {rows[-1]['profile']}), {row['brigades']} brigades, "
                  f"{row['extinguish_sent']} extinguish commands, score {row['score']}")
    return 0


def register(cli) -> None:
    cli.command("kernel", help=KERNEL_HELP, add_arguments=_add_kernel_arguments, run=_run_kernel)
    cli.command("kernel-scenario", help=SCENARIO_HELP, add_arguments=_add_scenario_arguments, run=_run_scenario)
    cli.command("bench kernel", help=BENCH_HELP, add_arguments=_add_bench_arguments, run=_run_bench)
