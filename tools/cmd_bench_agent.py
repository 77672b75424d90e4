"""`firebrigade bench agent`: the live agent's per-step cost and world-build time, beside the bare parse."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from tools.cli import UsageError

#: Targets of issue 5: p50 per step on the test-map trace, and the Sakae world build (decoded message → world).
STEP_P50_TARGET_MS = 0.3
SAKAE_BUILD_TARGET_MS = 30.0
#: Issue 17: 12 brigades in one process must answer a Sakae step well inside the 60 ms think time.
TEAM_STEP_P99_TARGET_MS = 30.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--traces", type=Path, default=None,
                   help="folder of rcrs-trace/1 files (default: the recorded traces the package ships)")
    p.add_argument("--maps", type=Path, default=None,
                   help="folder holding sakae/ and sakae-fire-era/ (default: the shipped maps)")
    p.add_argument("--passes", type=int, default=5, help="passes over each trace (default 5)")
    p.add_argument("--strategy", default="extinguish_nearest_to_me", help="target strategy to decide with")
    p.add_argument("--no-sakae", action="store_true", help="skip the synthesised Sakae world")
    p.add_argument("--team-trace", type=Path, default=None,
                   help="a recorded team (connect --record DIR) to replay step by step in one world "
                        "(default: the shipped Sakae fire-era team of 12)")
    p.add_argument("--team-steps", type=int, metavar="N", help="replay only the team's first N steps (default all)")
    p.add_argument("--json", action="store_true", help="print the figures as JSON")


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from agent.decision.strategies import STRATEGY_NAMES, make_strategy
    from tools import agent_bench as ab
    from tools import datapaths

    if args.traces is None:
        args.traces = datapaths.traces_dir()
    if args.team_trace is None:
        args.team_trace = datapaths.team_trace_dir()
    if args.strategy not in STRATEGY_NAMES or args.strategy == "random":
        raise UsageError(f"strategy must be one of {', '.join(n for n in STRATEGY_NAMES if n != 'random')}")
    if not args.traces.is_dir():
        raise UsageError(f"no trace folder {args.traces}")
    traces = sorted(args.traces.glob("*-firebrigade-*.jsonl.gz"))
    if not traces:
        raise UsageError(f"no *-firebrigade-*.jsonl.gz traces in {args.traces}")
    say = (lambda msg: print(msg, file=sys.stderr)) if not args.json else (lambda msg: None)

    steps, builds = [], []
    for i, path in enumerate(traces, 1):
        say(f"[{i}/{len(traces)}] {path.name}")
        t = ab.time_steps(path, lambda: make_strategy(args.strategy), passes=max(1, args.passes))
        if t is not None:
            steps.append(t)
            ok_payload, _ = ab._kernel_payloads(path)
            builds.append(ab.time_world_build(path.name.split("-")[0] + " (trace)", ok_payload))
    if not args.no_sakae:
        maps = args.maps if args.maps is not None else datapaths.shipped_maps_dir()
        sakae = maps / "sakae"
        scenario = maps / "sakae-fire-era" / "map" / "scenario.xml"
        if not datapaths.is_map_dir(sakae):
            raise UsageError(f"no Sakae map at {sakae} (or pass --no-sakae)")
        say("synthesising a Sakae KAConnectOK from the GML map")
        payload = ab.synthesise_connect_ok(sakae, scenario if scenario.is_file() else None)
        builds.append(ab.time_world_build("sakae (synthesised)", payload))
        paths = ab.time_team_paths("sakae (synthesised)", payload, np.random.default_rng(0))
    else:
        paths = None

    team = None
    if args.team_trace is not None:
        if not ab.team_traces(args.team_trace):
            raise UsageError(f"no firebrigade-N.jsonl.gz traces in {args.team_trace}")
        say(f"replaying the team in {args.team_trace.name}")
        team = ab.time_team_steps(args.team_trace, lambda: make_strategy(args.strategy), max_steps=args.team_steps)

    test_step = next((s for s in steps if s.trace.startswith("test-")), steps[0] if steps else None)
    sakae_build = next((b for b in builds if b.map.startswith("sakae")), None)
    verdict = {
        "step_p50_target_ms": STEP_P50_TARGET_MS,
        "step_p50_ok": bool(test_step and test_step.p50_ms <= STEP_P50_TARGET_MS),
        "sakae_build_target_ms": SAKAE_BUILD_TARGET_MS,
        # CPU time: on a loaded machine the wall time of a 20 ms job mostly measures the other processes.
        "sakae_build_ok": bool(sakae_build and sakae_build.build_cpu_ms <= SAKAE_BUILD_TARGET_MS),
        "team_step_p99_target_ms": TEAM_STEP_P99_TARGET_MS,
        "team_step_p99_ok": bool(team and team.p99_ms <= TEAM_STEP_P99_TARGET_MS),
    }
    if args.json:
        print(json.dumps({"steps": [s.to_json() for s in steps], "world_builds": [b.to_json() for b in builds],
                          "team_paths": paths.to_json() if paths else None,
                          "team_steps": team.to_json() if team else None, **verdict}, indent=2))
        return 0
    print("per step (decode KASense + merge + FireView + decide + encode), ms:")
    print(f"  {'trace':34} {'steps':>5} {'p50':>7} {'p95':>7} {'parse p50':>9} {'ratio':>6} {'radio p50':>9} "
          f"{'cold p50':>8}")
    for s in steps:
        radio = "-" if s.radio_p50_ms is None else f"{s.radio_p50_ms:.3f}"
        cold = "-" if s.cold_p50_ms is None else f"{s.cold_p50_ms:.3f}"
        print(f"  {s.trace:34} {s.steps:5d} {s.p50_ms:7.3f} {s.p95_ms:7.3f} {s.bare_p50_ms:9.4f} {s.ratio_p50:6.1f} "
              f"{radio:>9} {cold:>8}")
    print("  (cold: the same step with every entity change decoded afresh, as the first step of a game)")
    print("world from KAConnectOK, ms (best of 5; wall clock, and CPU time of the thread):")
    print(f"  {'map':22} {'bytes':>8} {'entities':>8} {'decode':>7} {'build':>7} {'total':>7} {'bare parse':>10} "
          f"{'decode cpu':>10} {'build cpu':>9}")
    for b in builds:
        print(f"  {b.map:22} {b.payload_bytes:8d} {b.entities:8d} {b.decode_ms:7.2f} {b.build_ms:7.2f} "
              f"{b.total_ms:7.2f} {b.bare_parse_ms:10.2f} {b.decode_cpu_ms:10.2f} {b.build_cpu_ms:9.2f}")
    if paths is not None:
        print(f"paths on {paths.map}: {paths.brigades} brigades towards one fire: first {paths.first_ms:.2f} ms "
              f"(builds the tree), then p50 {paths.later_p50_ms:.3f} ms, p95 {paths.later_p95_ms:.3f} ms")
    if team is not None:
        print(f"team step on {team.trace}: {team.brigades} brigades, {team.steps} steps, CPU ms p50 {team.p50_ms:.2f} "
              f"p95 {team.p95_ms:.2f} p99 {team.p99_ms:.2f} max {team.max_ms:.2f} (wall p99 {team.wall_p99_ms:.2f}); "
              f"bare parse p99 {team.bare_p99_ms:.3f} ms, ratio {team.ratio_p99:.0f}")
    print(f"targets: step p50 <= {STEP_P50_TARGET_MS} ms: {'met' if verdict['step_p50_ok'] else 'MISSED'}; "
          f"Sakae world build <= {SAKAE_BUILD_TARGET_MS} ms (CPU): {'met' if verdict['sakae_build_ok'] else 'MISSED'}; "
          f"Sakae team step p99 <= {TEAM_STEP_P99_TARGET_MS} ms (CPU): "
          f"{'met' if verdict['team_step_p99_ok'] else 'MISSED'}")
    return 0


def register(cli) -> None:  # noqa: ANN001 - tools.cli.CommandLine
    cli.command("bench agent", help="per-step cost of the live agent and its world-build time",
                add_arguments=add_arguments, run=run)
