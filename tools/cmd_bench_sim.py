"""`firebrigade bench sim`: how fast sim_lite runs, measured side by side in one run.

Cases (best of ``--repeat`` runs each):

- test map and Sakae, free burn: the fire model's step alone, and the whole env step (0 brigades);
- test map, two brigades (fires at 953 and 940, the `adf` strategy): the whole episode, split into the fire
  model's step, the team's tactics (`agent.tactics` through `sim_lite.team`, without the decision module),
  the decision module's ``choose`` and the rest of the env (command execution, civilians, ignition, score,
  perception, view), with the omniscient view and with line-of-sight perception, interleaved;
- Sakae fire-era scenario (7 fires, 48 brigades, 300 civilians, `adf`): the same split.

`--digest` times nothing: it prints a digest of every step of a fixed set of episodes
(`tools.bench_sim_digest`), to run before and after a speed change: equal digests, no decision changed.

Targets (issue 4): a 300-step Sakae free burn from one ignition (187376) ≤ 0.4 s with the precomputation
cached (the real Java fire core needs ≈ 0.84 s warm), and a 300-step test-map episode with two brigades
≤ 0.1 s (the real kernel needs ≈ 375 s); with perception ≤ 0.2 s (issue 12).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from tools.cli import UsageError

SAKAE_IGNITION = 187376
TEST_FIRES = (953, 940)
JAVA_SAKAE_FREE_BURN_S = 0.84  # real fire core, warm, 300 steps (issue 4)
KERNEL_TEST_EPISODE_S = 375.0  # real kernel, 300-step test-map episode with two brigades (issue 4)
TARGET_SAKAE_S = 0.4
TARGET_TEST_EPISODE_S = 0.1
TARGET_TEST_EPISODE_LOS_S = 0.2  # the same episode with line-of-sight perception (issue 12)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--maps", help="maps folder holding test/, sakae/, sakae-fire-era/ (default: the shipped maps)")
    p.add_argument("--steps", type=int, default=300, help="steps per run (default 300)")
    p.add_argument("--repeat", type=int, default=5, help="runs per case, the best is kept (default 5)")
    p.add_argument("--digest", action="store_true",
                   help="time nothing: print a digest of every step of a fixed set of episodes (compare it before "
                        "and after a speed change: equal digests, no decision changed)")
    p.add_argument("--digest-seeds", type=int, default=6, metavar="N",
                   help="seeds per test-map case of --digest (default 6)")
    p.add_argument("--digest-sakae-steps", type=int, default=60, metavar="N",
                   help="steps of --digest's Sakae episode (default 60; 0 leaves it out)")
    p.add_argument("--digest-sakae-seeds", type=int, default=1, metavar="N",
                   help="Sakae episodes of --digest (seeds 1..N, default 1)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


class _Timed:
    """Wraps a callable and accumulates its wall time."""

    def __init__(self, fn) -> None:
        self.fn = fn
        self.seconds = 0.0
        self.calls = 0

    def __call__(self, *a, **k):
        t = time.perf_counter()
        try:
            return self.fn(*a, **k)
        finally:
            self.seconds += time.perf_counter() - t
            self.calls += 1


def _fire_alone(city, params, fires, steps: int, repeat: int) -> float:
    from sim_lite.fire import FireModel, precompute

    pre = precompute(city, params)
    model = FireModel(city, params, rng=np.random.default_rng(0), precomputed=pre)
    zero = np.zeros(city.n_buildings, dtype=np.int64)
    idx = [city.building_index(b) for b in fires]
    best = float("inf")
    for r in range(repeat):
        model.reset()
        model.rng = np.random.default_rng(r)
        model.ignite(idx)
        t = time.perf_counter()
        for _ in range(steps):
            model.step(zero)
        best = min(best, time.perf_counter() - t)
    return best


def _episode(env, strategy_name: str, steps: int, repeat: int) -> dict[str, float]:
    """Best-of-`repeat` whole episode (first run warms the path tables), split by part."""
    from agent.decision.strategies import make_strategy
    from sim_lite.env import run_episode

    best: dict[str, float] | None = None
    for r in range(repeat + 1):  # one warm-up run: road tables are built once per city, then cached
        strategy = make_strategy(strategy_name)
        choose = _Timed(strategy.choose)
        strategy.choose = choose
        env.reset(seed=r)
        if getattr(env, "sight", None) is not None:
            env.sight.forget_positions()  # no credit for positions the warm-up run already saw from
        fire_step = _Timed(env.fire.step)
        env.fire.step = fire_step
        teams: list[_Timed] = []
        make_team = env.team

        def timed_team(strategy, make_team=make_team, teams=teams):  # noqa: ANN001, ANN202 - the env's own
            team = make_team(strategy)
            team.commands = _Timed(team.commands)
            teams.append(team.commands)
            return team

        env.team = timed_team
        t, cpu = time.perf_counter(), time.process_time()
        res = run_episode(env, strategy, seed=r)
        total = time.perf_counter() - t
        cpu = time.process_time() - cpu  # this process's CPU time: steadier than wall time on a loaded machine
        del env.fire.step, env.team  # back to the class methods
        team_s = sum(c.seconds for c in teams)
        if res.steps != steps:
            raise RuntimeError(f"episode ran {res.steps} steps, expected {steps}")
        parts = {"total_s": total, "cpu_s": cpu, "fire_s": fire_step.seconds, "decision_s": choose.seconds,
                 "tactics_s": team_s - choose.seconds, "env_s": total - fire_step.seconds - team_s,
                 "choose_calls": choose.calls,
                 "extinguish_accepted": res.extinguish_accepted}
        if r and (best is None or total < best["total_s"]):
            best = parts
    assert best is not None
    return best


def _env_free_burn(env, steps: int, repeat: int) -> float:
    best = float("inf")
    for r in range(repeat):
        env.reset(seed=r)
        t = time.perf_counter()
        for _ in range(steps):
            env.step([])
        best = min(best, time.perf_counter() - t)
    return best


def run(args: argparse.Namespace) -> int:
    from sim_lite.env import FireEnv, read_map_config
    from sim_lite.fire import FireParams, precompute
    from sim_lite.gml import MapError, load_map
    from sim_lite.ignition import IgnitionParams

    if args.steps < 1 or args.repeat < 1:
        raise UsageError("--steps and --repeat must be at least 1")
    from tools.datapaths import shipped_maps_dir

    maps = Path(args.maps) if args.maps else shipped_maps_dir()
    steps, repeat = args.steps, args.repeat
    if args.digest:
        return _print_digests(maps, args)

    def say(msg: str) -> None:
        if not args.json:
            print(msg, file=sys.stderr, flush=True)

    try:
        test = load_map(maps / "test")
        sakae = load_map(maps / "sakae")
        sakae_era = load_map(maps / "sakae-fire-era", maps / "sakae-fire-era" / "map" / "scenario.xml") \
            if (maps / "sakae-fire-era" / "map" / "scenario.xml").is_file() else None
    except MapError as exc:
        raise UsageError(str(exc)) from None
    if sakae_era is None:
        sakae_era = dataclasses.replace(sakae, name="sakae-fire-era")
    test_params = FireParams.from_config(maps / "test" / "config")
    sakae_params = FireParams.from_config(maps / "sakae" / "config")
    era_cfg = read_map_config(maps / "sakae-fire-era")
    test_cfg = read_map_config(maps / "test")
    era_params = FireParams.from_config(maps / "sakae-fire-era" / "config")

    say("precomputation (cached on disk after the first run) ...")
    pre_s = {}
    for name, city, params in (("test", test, test_params), ("sakae", sakae, sakae_params)):
        t = time.perf_counter()
        precompute(city, params)
        pre_s[name] = time.perf_counter() - t

    out: dict[str, Any] = {"steps": steps, "repeat": repeat, "precompute_s": pre_s}
    say("free burn: fire model alone and whole env, interleaved ...")
    for name, city, params, fire_id in (("test", test, test_params, TEST_FIRES[0]),
                                        ("sakae", sakae, sakae_params, SAKAE_IGNITION)):
        scen = dataclasses.replace(city.scenario, fires=(fire_id,))
        env = FireEnv(dataclasses.replace(city, scenario=scen), n_brigades=0, params=params, steps=steps,
                      early_termination=False)
        fire_best = env_best = float("inf")
        for _ in range(repeat):  # alternate, so a change of machine load hits both figures alike
            fire_best = min(fire_best, _fire_alone(city, params, (fire_id,), steps, 1))
            env_best = min(env_best, _env_free_burn(env, steps, 1))
        out[f"{name}_fire_free_burn_s"] = fire_best
        out[f"{name}_env_free_burn_s"] = env_best

    say("test map, two brigades, omniscient view and line-of-sight perception, interleaved ...")
    scen = dataclasses.replace(test.scenario, fires=TEST_FIRES)
    envs = {mode: FireEnv(dataclasses.replace(test, scenario=scen), n_brigades=2, params=test_params, steps=steps,
                          early_termination=False, perception=mode, perception_config=test_cfg.perception)
            for mode in ("omniscient", "los")}
    best: dict[str, dict[str, float]] = {}
    totals: dict[str, list[float]] = {mode: [] for mode in envs}
    for _ in range(repeat):  # alternate, so a change of machine load hits both figures alike
        for mode, env in envs.items():
            e = _episode(env, "adf", steps, 1)
            totals[mode].append(e["total_s"])
            if mode not in best or e["total_s"] < best[mode]["total_s"]:
                best[mode] = e
    for mode in envs:  # beside the best run, the median one: what a loaded machine gives most of the time
        best[mode]["total_median_s"] = float(np.median(totals[mode]))
    out["test_episode_2_brigades"] = best["omniscient"]
    out["test_episode_2_brigades_los"] = best["los"]

    say("Sakae fire-era scenario ...")
    env = FireEnv(sakae_era, params=era_params, fire_config=era_cfg.fire_config, steps=steps,
                  ignition=IgnitionParams(random_lambda=era_cfg.random_lambda), early_termination=False,
                  perception_config=era_cfg.perception)
    out["sakae_era_brigades"] = env.n_brigades
    out["sakae_era_episode"] = _episode(env, "adf", steps, max(1, repeat - 2))

    ep = out["test_episode_2_brigades"]
    out["targets"] = {
        "sakae_free_burn_s": out["sakae_fire_free_burn_s"],
        "sakae_free_burn_target_s": TARGET_SAKAE_S,
        "sakae_free_burn_ok": out["sakae_fire_free_burn_s"] <= TARGET_SAKAE_S,
        "sakae_speedup_vs_java": JAVA_SAKAE_FREE_BURN_S / out["sakae_fire_free_burn_s"],
        "test_episode_s": ep["total_s"],
        "test_episode_target_s": TARGET_TEST_EPISODE_S,
        "test_episode_ok": ep["total_s"] <= TARGET_TEST_EPISODE_S,
        "test_episode_speedup_vs_kernel": KERNEL_TEST_EPISODE_S / ep["total_s"],
        "test_episode_los_s": out["test_episode_2_brigades_los"]["total_s"],
        "test_episode_los_target_s": TARGET_TEST_EPISODE_LOS_S,
        "test_episode_los_ok": out["test_episode_2_brigades_los"]["total_s"] <= TARGET_TEST_EPISODE_LOS_S,
        "test_episode_los_vs_omniscient": out["test_episode_2_brigades_los"]["total_s"] / ep["total_s"],
        "test_episode_los_cpu_vs_omniscient": out["test_episode_2_brigades_los"]["cpu_s"] / ep["cpu_s"],
    }
    if args.json:
        print(json.dumps(out, sort_keys=True))
        return 0

    def row(name: str, seconds: float) -> None:
        print(f"  {name:<44} {seconds:8.4f} s  {steps / seconds:10.0f} steps/s  {seconds / steps * 1e3:7.3f} ms/step")

    print(f"sim_lite bench, {steps} steps, best of {repeat}")
    print(f"precomputation: test {pre_s['test']:.3f} s, sakae {pre_s['sakae']:.3f} s (≈0 when cached)")
    print("free burn (one ignition):")
    row("test: fire model step", out["test_fire_free_burn_s"])
    row("test: whole env step", out["test_env_free_burn_s"])
    print(f"  {'':<44} env / fire = {out['test_env_free_burn_s'] / out['test_fire_free_burn_s']:.2f}")
    row("sakae: fire model step", out["sakae_fire_free_burn_s"])
    row("sakae: whole env step", out["sakae_env_free_burn_s"])
    print(f"  {'':<44} env / fire = {out['sakae_env_free_burn_s'] / out['sakae_fire_free_burn_s']:.2f}")
    for title, key in (("test map, 2 brigades, adf, omniscient view:", "test_episode_2_brigades"),
                       ("test map, 2 brigades, adf, line-of-sight perception:", "test_episode_2_brigades_los"),
                       (f"sakae fire-era, {out['sakae_era_brigades']} brigades, adf, line of sight:",
                        "sakae_era_episode")):
        e = out[key]
        print(title)
        row("whole episode", e["total_s"])
        if "total_median_s" in e:
            row("whole episode, median run", e["total_median_s"])
        print(f"    {'CPU time of this process':<42} {e['cpu_s']:8.4f} s")
        for part in ("fire", "env", "tactics", "decision"):
            share = e[f"{part}_s"] / e["total_s"]
            print(f"    {part + ' part':<42} {e[part + '_s']:8.4f} s  ({share:5.1%})")
    t = out["targets"]
    ok = {True: "OK", False: "MISSED"}
    print(f"target: sakae 300-step free burn {t['sakae_free_burn_s']:.3f} s ≤ {TARGET_SAKAE_S} s "
          f"{ok[t['sakae_free_burn_ok']]}; {t['sakae_speedup_vs_java']:.1f}× the Java fire core (0.84 s)")
    print(f"target: test-map 2-brigade episode {t['test_episode_s']:.4f} s ≤ {TARGET_TEST_EPISODE_S} s "
          f"{ok[t['test_episode_ok']]}; {t['test_episode_speedup_vs_kernel']:.0f}× the real kernel (375 s)")
    print(f"target: test-map 2-brigade episode with perception {t['test_episode_los_s']:.4f} s ≤ "
          f"{TARGET_TEST_EPISODE_LOS_S} s {ok[t['test_episode_los_ok']]}; "
          f"{t['test_episode_los_vs_omniscient']:.2f}× the omniscient episode "
          f"(CPU time {t['test_episode_los_cpu_vs_omniscient']:.2f}×)")
    return 0


def _print_digests(maps: Path, args: argparse.Namespace) -> int:
    from sim_lite.gml import MapError
    from tools.bench_sim_digest import episode_digests

    if args.digest_seeds < 1 or args.digest_sakae_steps < 0 or args.digest_sakae_seeds < 1:
        raise UsageError("--digest-seeds and --digest-sakae-seeds must be at least 1 and --digest-sakae-steps at "
                         "least 0")
    try:
        digests = episode_digests(maps, seeds=args.digest_seeds, sakae_steps=args.digest_sakae_steps,
                                  sakae_seeds=args.digest_sakae_seeds)
    except MapError as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps({"digest_seeds": args.digest_seeds, "digests": digests}, sort_keys=True))
        return 0
    for name, digest in digests.items():
        print(f"{digest}  {name}")
    return 0


def register(cli) -> None:  # noqa: ANN001 - tools.cli.CommandLine
    cli.command("bench sim", help="sim_lite speed: fire step vs env step, test map and Sakae, with targets",
                add_arguments=add_arguments, run=run)
