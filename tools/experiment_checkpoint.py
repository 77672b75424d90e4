"""`experiment expert-vs-newbie`'s per-seed results as JSON and back, for its checkpoint journal.

`tools.journal` keeps one line per finished seed, so an interrupted ten-seed run (minutes) resumes with the
seeds it had finished instead of starting over; the table, the summary and the plots of a resumed run are
those of an uninterrupted one.
"""

from __future__ import annotations

from tools import experiments, training


def to_json(result: experiments.ExperimentResult) -> dict:
    """Everything the command prints, summarises and plots: the figures plus each run's episode rows."""
    return {**result.to_json(), "episodes": [[[e.row() for e in r.result.episodes] for r in lv.runs]
                                             for lv in result.levels]}


def from_json(data: dict) -> experiments.ExperimentResult:
    levels = {lv.name: lv for lv in experiments.LEVELS}
    out = []
    for lv, rows_of_runs in zip(data["maps"], data["episodes"], strict=True):
        runs = []
        for r, rows in zip(lv["runs"], rows_of_runs, strict=True):
            episodes = [training.EpisodeRecord(**row) for row in rows]
            lesson = training.LessonResult(training.lesson_spec(6), episodes, None,
                                           float(r["final_training_score"]), 0.0)
            runs.append(experiments.Run(r["learner"], float(r["epsilon_start"]), lesson,
                                        [(int(e), float(g)) for e, g in r["checkpoints"]], r["converged_at"]))
        out.append(experiments.LevelResult(levels[lv["map"]], runs))
    return experiments.ExperimentResult(int(data["seed"]), out, {}, int(data["budget"]))
