"""`firebrigade train`'s checkpoint: the lessons finished so far, in a file of their own, resumable.

`train` writes its `--out` table only when the whole curriculum is done (atomically: the old file or the
new complete table, never a partial one under that name). After every lesson it writes the table so far to
`checkpoint_path(out)` (`NAME.checkpoint.npz` beside `--out`), with what resuming needs in its provenance
under ``"checkpoint"``: the settings that made it and every finished lesson's figures and episode rows (so
the CSV and the plots of a resumed run are those of an uninterrupted one). `train --resume` continues
from it; each lesson draws its maps and exploration from (seed, lesson) alone, so the resumed table equals
the uninterrupted one. The checkpoint is removed once `--out` is written.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from agent.decision.qtable import QTable
from tools import training

KEY = "checkpoint"


def checkpoint_path(out: Path) -> Path:
    out = Path(out)
    return out.with_name(f"{out.stem}.checkpoint{out.suffix or '.npz'}")


def settings(seed: int, lessons: list[int], hyper: training.Hyperparameters, rule: training.Convergence,
             world: training.TrainingWorld | None = None) -> dict:
    """What a resumed run must share with the run that wrote the checkpoint."""
    return {"seed": int(seed), "lessons": list(lessons), "hyperparameters": hyper.to_json(),
            "convergence": rule.to_json(), "world": (world or training.TRAINING_WORLD).to_json()}


def save(path: Path, result: training.CurriculumResult, run_settings: dict) -> Path:
    """Write the curriculum so far (its table and finished lessons) to the checkpoint file, atomically."""
    table = result.table.copy()
    table.provenance[KEY] = {
        "settings": run_settings,
        "lessons": [r.to_json() for r in result.lessons],
        "episodes": [[e.row() for e in r.episodes] for r in result.lessons],
    }
    return table.save(path)


@dataclass
class Resumed:
    table: QTable  # the table the finished lessons left, provenance reset to that of the starting table
    done: list[training.LessonResult]
    settings: dict


class CheckpointError(Exception):
    """A checkpoint that is missing, damaged, or made with other settings; the message says which."""


def _differences(stored: dict, now: dict, prefix: str = ""):
    for key, new in now.items():
        old = stored.get(key)
        if isinstance(new, dict) and isinstance(old, dict):
            yield from _differences(old, new, f"{prefix}{key}.")
        elif old != new:
            yield f"{prefix}{key}", old, new


def load(path: Path, run_settings: dict) -> Resumed:
    from agent.decision.qtable import QTableError

    if not Path(path).is_file():
        raise CheckpointError(f"no checkpoint {path} to resume (a run writes it after its first lesson)")
    try:
        table = QTable.load(path)
    except QTableError as exc:
        raise CheckpointError(str(exc)) from None
    data = table.provenance.get(KEY)
    if not isinstance(data, dict) or "settings" not in data:
        raise CheckpointError(f"{path}: not a training checkpoint (no {KEY!r} in its provenance)")
    stored = data["settings"]
    diffs = [f"{name}: checkpoint {old!r}, now {new!r}" for name, old, new in _differences(stored, run_settings)]
    if diffs:
        raise CheckpointError(f"{path} was made with other settings ({'; '.join(diffs)}); give the same options "
                              "to resume, or start afresh without --resume")
    try:
        done = [training.LessonResult.from_json(lj, rows)
                for lj, rows in zip(data["lessons"], data["episodes"], strict=True)]
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{path}: damaged checkpoint ({type(exc).__name__}: {exc})") from None
    table.provenance = dict(table.provenance.get("previous") or {})  # that of the table training started from
    return Resumed(table, done, stored)


__all__ = ["CheckpointError", "Resumed", "checkpoint_path", "load", "save", "settings"]
