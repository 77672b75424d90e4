"""`firebrigade bench parallel`: serial vs ``--workers N`` throughput, measured side by side in one run.

Offline (always): the same evaluation cases (held-out cities and the test map, the shipped table and the
fixed strategies) once on the serial executor, once on a pool of N workers; what the cases share (maps) is
built before either is timed. The two results must be equal, bit for bit, or the bench fails. Target: ≥ 1.7×
at 2 workers.

Live (``--live``): the same kernel runs (test map, ``adf``, seeds 1 … K, each kernel in its own loopback-only
namespace) one after another, then N at once. Hold the machine's kernel lock around the whole command so no
other kernel runs meanwhile (``flock LOCK firebrigade bench parallel --live ...``).

The load average before and after is printed: on a shared machine other processes take cores too, and
Linux shares the CPU between sessions (autogroup), so under load two workers of one session get about one
session's share; ``--own-sessions`` starts each worker in its own session to measure the pool itself.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from tools import evaluation
from tools import executor as ex
from tools.cli import UsageError, load_qtable

TARGET_RATIO = 1.7
SCENARIOS = ("heldout-3fires", "heldout-4fires", "test-3fires", "test-4fires")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--workers", type=int, default=2, help="workers of the parallel run (default 2)")
    p.add_argument("--seeds", type=int, default=20,
                   help="cases per scenario offline (default 20: enough work that starting the pool does not dominate)")
    p.add_argument("--live", action="store_true", help="also time live test-map kernel runs")
    p.add_argument("--runs", type=int, default=2, help="live kernel runs per side (default 2)")
    p.add_argument("--rcrs-home", type=Path, default=os.environ.get("RCRS_HOME"),
                   help="a built rcrs-server checkout for --live (default $RCRS_HOME)")
    p.add_argument("--map", default="test", help="map of the live runs (default test)")
    p.add_argument("--finetune", action="store_true",
                   help="also measure how much N episodes at once change a fine-tuned table (sim_lite episodes "
                        "on the test map standing in for kernels)")
    p.add_argument("--episodes", type=int, default=24, help="fine-tuning episodes for --finetune (default 24)")
    p.add_argument("--own-sessions", action="store_true",
                   help="start each pool worker in a session of its own: Linux shares the CPU between sessions "
                        "(autogroup), so on a machine busy with other sessions this measures the pool itself "
                        "rather than this session's share")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def _load() -> list[float]:
    return [round(x, 2) for x in os.getloadavg()]


def _side(name: str, units: int, seconds: float, cpu: float) -> dict:
    return {"executor": name, "units": units, "wall_s": round(seconds, 3), "cpu_s": round(cpu, 3),
            "per_minute": round(60.0 * units / seconds, 2) if seconds > 0 else None}


def _cpu() -> float:
    """CPU seconds of this process and of its finished children (the pool's workers, once joined)."""
    import resource

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def bench_offline(workers: int, seeds: int, own_sessions: bool = False) -> dict:
    from tools.cmd_evaluate import default_qtable

    table = load_qtable(default_qtable())
    families = evaluation.scenario_families()
    evaluation.prepare([families[s] for s in SCENARIOS])

    def run(executor) -> tuple[evaluation.Evaluation, float, float]:
        t0, c0 = time.perf_counter(), _cpu()
        try:
            ev = evaluation.evaluate(table, SCENARIOS, seeds=seeds, executor=executor)
        finally:
            executor.close()
        return ev, time.perf_counter() - t0, _cpu() - c0

    serial, serial_s, serial_cpu = run(ex.SerialExecutor())
    pool, pool_s, pool_cpu = run(ex.ProcessPool(workers, own_session=own_sessions))
    same = [(o.scenario, o.strategy, o.seed, o.score) for o in serial.outcomes] == \
        [(o.scenario, o.strategy, o.seed, o.score) for o in pool.outcomes]
    cases = len(SCENARIOS) * seeds
    return {"what": f"offline evaluation: {cases} cases × {len(serial.strategies)} strategies",
            "serial": _side("serial", cases, serial_s, serial_cpu),
            "parallel": _side(f"pool of {workers}" + (" (own sessions)" if own_sessions else ""), cases, pool_s,
                              pool_cpu),
            "speedup": round(serial_s / pool_s, 3), "target": TARGET_RATIO, "equal_results": same}


def bench_live(workers: int, runs: int, rcrs_home: Path, map_name: str, own_sessions: bool = False) -> dict:
    from tools import live_eval as le

    root = Path(tempfile.mkdtemp(prefix="firebrigade-bench-parallel-"))
    scenario = [le.LiveScenario(map_name, map_name)]
    contenders = le.parse_contenders([], "adf")
    seeds = list(range(1, runs + 1))

    def run(name: str, executor) -> tuple[list, float, float]:
        play = le.LivePlay(rcrs_home=rcrs_home, run_root=root / name, netns=True)
        t0, c0 = time.perf_counter(), _cpu()
        try:
            got = le.run_live_evaluation(scenario, contenders, seeds, play, executor=executor)
        finally:
            executor.close()
        return got, time.perf_counter() - t0, _cpu() - c0

    serial, serial_s, serial_cpu = run("serial", ex.SerialExecutor())
    pool, pool_s, pool_cpu = run("pool", ex.ProcessPool(workers, own_session=own_sessions))
    return {"what": f"live {map_name} kernel runs (adf, seeds {seeds[0]}-{seeds[-1]})",
            "serial": _side("serial", runs, serial_s, serial_cpu),
            "parallel": _side(f"pool of {workers}", runs, pool_s, pool_cpu),
            "speedup": round(serial_s / pool_s, 3),
            "scores_serial": [r.score for r in serial], "scores_parallel": [r.score for r in pool],
            "building_term_serial": [r.building_term for r in serial],
            "building_term_parallel": [r.building_term for r in pool],
            "run_wall_s_serial": [round(r.wall_s, 1) for r in serial],
            "run_wall_s_parallel": [round(r.wall_s, 1) for r in pool], "run_dir": str(root)}


def bench_finetune(episodes: int, kernels: tuple[int, ...] = (1, 2, 4)) -> dict:
    """Tables fine-tuned from the shipped one with 1, 2, 4 episodes at once (same seed), and with 1 at
    another seed (how much two honest sequential runs differ anyway); each table's greedy score on held-out
    test-map cases."""
    from tools import finetune as ft
    from tools import finetune_parallel as fp
    from tools.cmd_evaluate import default_qtable

    root = Path(tempfile.mkdtemp(prefix="firebrigade-bench-finetune-"))
    start = default_qtable()

    def tune(n: int, seed: int):
        out = root / f"k{n}-s{seed}.npz"
        settings = ft.settings_for(map="test", scenario=None, brigades="2", seed=seed, think_time_ms=None,
                                   timesteps=None, qtable_in=start)
        req = ft.FinetuneRequest(out=out, episodes=episodes, settings=settings, epsilon=0.5)
        fp.run_finetune_parallel(req, fp.SimLiteEpisode(), ex.SerialExecutor(), kernels=n)
        return ft.QTable.load(out)

    def greedy(table) -> float:
        ev = evaluation.evaluate(table, ["test-3fires", "test-4fires"], seeds=8, first_seed=5000,
                                 strategies=["qtable"])
        return round(float(sum(o.score for o in ev.outcomes) / len(ev.outcomes)), 4)

    reference = tune(1, 0)
    rows = [{"kernels": 1, "seed": 0, "vs": "itself", **fp.compare_tables(reference, reference),
             "greedy_score": greedy(reference)}]
    for n in kernels[1:]:
        t = tune(n, 0)
        rows.append({"kernels": n, "seed": 0, "vs": "kernels 1, seed 0", **fp.compare_tables(reference, t),
                     "greedy_score": greedy(t)})
    other = tune(1, 1)
    rows.append({"kernels": 1, "seed": 1, "vs": "kernels 1, seed 0", **fp.compare_tables(reference, other),
                 "greedy_score": greedy(other)})
    return {"episodes": episodes, "start": start.name, "epsilon": 0.5, "rows": rows,
            "greedy_score_start": greedy(ft.QTable.load(start))}


def run(args: argparse.Namespace) -> int:
    if args.workers < 2 or args.seeds < 1 or args.runs < 1:
        raise UsageError("--workers must be ≥ 2, --seeds and --runs ≥ 1")
    if args.live and args.rcrs_home is None:
        raise UsageError("--live needs --rcrs-home (or $RCRS_HOME): a built rcrs-server checkout")
    out: dict = {"cpus": os.cpu_count(), "load_before": _load(), "benches": []}
    out["benches"].append(bench_offline(args.workers, args.seeds, args.own_sessions))
    if args.live:
        try:
            out["benches"].append(bench_live(args.workers, args.runs, Path(args.rcrs_home).resolve(), args.map,
                                             args.own_sessions))
        except Exception as exc:  # a kernel that will not run: say so, keep the offline figures
            from tools.live_eval import LiveEvalError

            if not isinstance(exc, LiveEvalError):
                raise
            out["live_error"] = str(exc)
    if args.finetune:
        out["finetune"] = bench_finetune(args.episodes)
    out["load_after"] = _load()
    if args.json:
        print(json.dumps(out))
    else:
        print(f"bench parallel: {out['cpus']} CPUs, load average before {out['load_before']}, "
              f"after {out['load_after']} (1, 5, 15 min)")
        print()
        print("| work | serial: wall (per minute), CPU | parallel: wall (per minute), CPU | speedup (wall) |")
        print("|---|---|---|---|")
        for b in out["benches"]:
            s, p = b["serial"], b["parallel"]
            print(f"| {b['what']} | {s['wall_s']:.1f} s ({s['per_minute']}/min), {s['cpu_s']:.1f} s | "
                  f"{p['executor']}: {p['wall_s']:.1f} s ({p['per_minute']}/min), {p['cpu_s']:.1f} s | "
                  f"{b['speedup']:.2f}× |")
        off = out["benches"][0]
        print()
        print(f"offline: results equal bit for bit: {off['equal_results']}; target ≥ {TARGET_RATIO}×: "
              f"{'met' if off['speedup'] >= TARGET_RATIO else 'MISSED'}")
        if "finetune" in out:
            f = out["finetune"]
            print()
            print(f"fine-tuning {f['episodes']} sim_lite episodes (test map) from {f['start']} at ε {f['epsilon']}; "
                  f"greedy score of the start table on 16 held-out test-map cases: {f['greedy_score_start']}")
            print()
            print("| episodes at once | seed | compared with | entries differing | states differing | greedy "
                  "actions differing | max abs difference | greedy score |")
            print("|---|---|---|---|---|---|---|---|")
            for r in f["rows"]:
                print(f"| {r['kernels']} | {r['seed']} | {r['vs']} | {r['entries_differing']} | "
                      f"{r['states_differing']} | {r['greedy_action_differs']} | {r['max_abs_difference']:.3g} | "
                      f"{r['greedy_score']} |")
        if "live_error" in out:
            print(f"live: not measured ({out['live_error']})")
    return 0 if out["benches"][0]["equal_results"] else 1


def register(cli) -> None:
    cli.command("bench parallel", help="serial vs --workers N throughput (offline evaluation; live with --live)",
                add_arguments=add_arguments, run=run)
