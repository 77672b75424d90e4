"""`firebrigade train --seeds A-B`: one curriculum per training seed, on any executor, and a summary.

One seed's table decides little (training seeds differ by ±0.1 in held-out score, `tools.training`), so a
sweep trains the same curriculum from every seed of a range. Each seed is one task (`train_seed`): it
returns its table and its per-episode CSV text, and this process writes them (``OUT`` with ``-seedN``
before the suffix, the same for ``--csv``), so tasks on other machines need no shared disk. A seed's table
is the one ``firebrigade train --seed N`` writes, bit for bit, whichever executor trained it.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agent.atomic import atomic_write
from agent.decision.qtable import QTable
from tools import training


def parse_seed_range(text: str) -> list[int]:
    """``A-B`` (inclusive), ``A`` or ``A,B,C`` as a list of seeds; ValueError names what is wrong."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        lo, sep, hi = part.partition("-")
        try:
            a = int(lo)
            b = int(hi) if sep else a
        except ValueError:
            raise ValueError(f"expected seeds like 0-9 or 1,4,7, got {text!r}") from None
        if a < 0 or b < a:
            raise ValueError(f"seed range {part!r} must be A-B with 0 ≤ A ≤ B")
        seeds += range(a, b + 1)
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seed {next(s for s in seeds if seeds.count(s) > 1)} appears twice in {text!r}")
    return seeds


def per_seed_path(path: Path, seed: int) -> Path:
    """``qtable.npz`` → ``qtable-seed3.npz``."""
    return path.with_name(f"{path.stem}-seed{seed}{path.suffix}")


@dataclass
class SeedResult:
    seed: int
    table: QTable
    summary: dict  # CurriculumResult.to_json()
    csv: str


def train_seed(lessons: Sequence[int], seed: int, table: QTable | None, hyper: training.Hyperparameters,
               rule: training.Convergence, world: training.TrainingWorld | None = None) -> SeedResult:
    """The curriculum from one seed in `world`: the unit of work of a sweep (wherever it runs)."""
    start = table.copy() if table is not None else None
    result = training.train_curriculum(lessons, seed=seed, table=start, hyper=hyper, rule=rule, world=world)
    return SeedResult(seed, result.table, result.to_json(), training.episodes_csv(result.episodes))


def summarise(results: Sequence[SeedResult]) -> dict:
    """Per lesson over seeds: episodes, how many seeds converged, the final score's mean and range."""
    lessons = []
    for i, first in enumerate(results[0].summary["lessons"]):
        rows = [r.summary["lessons"][i] for r in results]
        finals = np.array([x["final_score"] for x in rows], dtype=float)
        lessons.append({"lesson": first["lesson"], "name": first["name"],
                        "episodes_mean": float(np.mean([x["episodes"] for x in rows])),
                        "converged": sum(x["converged_at"] is not None for x in rows),
                        "final_score_mean": float(finals.mean()), "final_score_min": float(finals.min()),
                        "final_score_max": float(finals.max())})
    return {"seeds": [r.seed for r in results], "lessons": lessons}


def write_outputs(results: Sequence[SeedResult], out: Path, csv: Path | None) -> list[dict]:
    rows = []
    for r in results:
        path = per_seed_path(out, r.seed)
        r.table.save(path)
        row = {"seed": r.seed, "out": str(path), **{k: r.summary[k] for k in ("episodes", "seconds", "lessons")}}
        if csv is not None:
            atomic_write(per_seed_path(csv, r.seed), r.csv)
            row["csv"] = str(per_seed_path(csv, r.seed))
        rows.append(row)
    return rows


def markdown(rows: Sequence[dict], summary: dict) -> str:
    lines = ["| seed | episodes | " + " | ".join(f"L{x['lesson']} final (converged at)" for x in summary["lessons"])
             + " | table |", "|---|---|" + "---|" * len(summary["lessons"]) + "---|"]
    for row in rows:
        cells = [f"{x['final_score']:.3f} ({x['converged_at'] if x['converged_at'] is not None else 'no'})"
                 for x in row["lessons"]]
        lines.append(f"| {row['seed']} | {row['episodes']} | " + " | ".join(cells) + f" | {row['out']} |")
    lines += ["", "| lesson | name | mean episodes | seeds converged | final score: mean [min, max] |",
              "|---|---|---|---|---|"]
    n = len(summary["seeds"])
    for x in summary["lessons"]:
        lines.append(f"| {x['lesson']} | {x['name']} | {x['episodes_mean']:.1f} | {x['converged']} of {n} | "
                     f"{x['final_score_mean']:.3f} [{x['final_score_min']:.3f}, {x['final_score_max']:.3f}] |")
    return "\n".join(lines)


def to_json(rows: Sequence[dict], summary: dict) -> str:
    return json.dumps({"seeds": list(rows), "summary": summary})


def run_sweep(args, lessons: list[int], hyper: training.Hyperparameters, rule: training.Convergence,
              table: QTable | None,
              world: training.TrainingWorld | None = None) -> int:  # noqa: ANN001 - `train`'s Namespace
    """`train --seeds`: the tasks, the executor, the files, the summary (human or ``--json``)."""
    from tools import executor as ex
    from tools.cli import UsageError
    from tools.progress import StatusLine

    try:
        seeds = parse_seed_range(args.seeds)
    except ValueError as exc:
        raise UsageError(f"--seeds: {exc}") from None
    if args.plot is not None or args.check:
        raise UsageError("--plot and --check train one table: use them with --seed, not --seeds")
    tasks = [ex.Task(f"seed {s}", train_seed, (lessons, s, table, hyper, rule, world)) for s in seeds]
    progress = ex.TaskProgress("train", len(tasks), StatusLine(not args.quiet))
    pool = None
    try:
        pool = ex.executor_from(args, progress)
        results = ex.results_or_raise(pool.run(tasks, stop_on_failure=True))
    except (ex.ExecutorError, ex.TaskError) as exc:
        raise UsageError(str(exc)) from None
    finally:
        if pool is not None:
            pool.close()
        progress.end()
    rows = write_outputs(results, args.out, args.csv)
    summary = summarise(results)
    if args.json:
        print(to_json(rows, summary))
        return 0
    print(f"trained lessons {args.lessons} from seeds {args.seeds} ({len(seeds)} tables)")
    print()
    print(markdown(rows, summary))
    return 0
