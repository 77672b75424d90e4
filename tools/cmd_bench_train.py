"""`firebrigade bench train`: how long the whole curriculum takes to train (target ≤ 60 s on 2 cores).

Measured side by side in one run: the curriculum (lessons 1–6, SARSA, from `--seed`), then the same lessons'
scenarios played once each by the fixed `adf` strategy, episode for episode as many as training used (the
simulator's share of the cost, no learning). Both wall and CPU time are printed: on a shared machine the wall
time includes other processes' load, the CPU time does not.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

from agent.decision.strategies import make_strategy
from tools import training
from tools.cmd_train import (
    add_training_flags,
    add_world_arguments,
    hyper_from,
    lessons_from,
    rule_from,
    world_from,
)

TARGET_SECONDS = 60.0


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    p.add_argument("--lessons", default="1-6", help="lessons (default 1-6)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    add_training_flags(p)  # the same learning flags as `firebrigade train`, so the shipped command is benched
    add_world_arguments(p)  # and the same world (default: the shipped recipe's)


def _timed(fn):
    w, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w, time.process_time() - c


def run(args: argparse.Namespace) -> int:
    lessons = lessons_from(args)
    hyper, rule, world = hyper_from(args), rule_from(args), world_from(args)
    result, wall, cpu = _timed(lambda: training.train_curriculum(lessons, seed=args.seed, hyper=hyper, rule=rule,
                                                                 world=world))
    per_lesson = {r.spec.number: len(r.episodes) for r in result.lessons}

    def replay() -> int:
        played = 0
        for number in lessons:
            maps = [replace(m, world=world) for m in training.build_lesson(training.lesson_spec(number), args.seed)]
            for e in range(per_lesson[number]):
                training.play_episode(maps[e % len(maps)], make_strategy("adf"), e)
                played += 1
        return played

    played, sim_wall, sim_cpu = _timed(replay)
    out = {
        "lessons": lessons,
        "hyperparameters": hyper.to_json(),
        "world": world.to_json(),
        "episodes": len(result.episodes),
        "train_wall_s": round(wall, 3),
        "train_cpu_s": round(cpu, 3),
        "fixed_strategy_wall_s": round(sim_wall, 3),
        "fixed_strategy_cpu_s": round(sim_cpu, 3),
        "learning_overhead_ratio_cpu": round(cpu / sim_cpu, 3) if sim_cpu > 0 else None,
        "target_s": TARGET_SECONDS,
        "target_ratio_wall": round(wall / TARGET_SECONDS, 3),
        "target_met": wall <= TARGET_SECONDS,
        "converged_at": {str(r.spec.number): r.converged_at for r in result.lessons},
    }
    if args.json:
        print(json.dumps(out))
        return 0
    print(f"bench train: lessons {args.lessons}, seed {args.seed}, {out['episodes']} episodes, "
          f"{world.profile} world ({world.perception}, {world.ignitions} fires)")
    print(f"  curriculum (SARSA)        wall {wall:7.2f} s   cpu {cpu:7.2f} s")
    print(f"  same episodes, adf only   wall {sim_wall:7.2f} s   cpu {sim_cpu:7.2f} s   ({played} episodes)")
    print(f"  learning / simulation cpu ratio {out['learning_overhead_ratio_cpu']}")
    print(f"  target ≤ {TARGET_SECONDS:.0f} s wall: {wall / TARGET_SECONDS:.2f} of it, "
          f"{'met' if out['target_met'] else 'MISSED'}")
    return 0


def register(cli) -> None:
    cli.command("bench train", help="time the whole training curriculum (target ≤ 60 s on 2 cores)",
                add_arguments=add_arguments, run=run)
