"""`evaluate` and `experiment` never lose the finished part of a run: a journal named in the interrupt
message, `--resume` to continue, and the output written only when the run is complete."""

from __future__ import annotations

import json

import pytest

from tools import cli, evaluation, experiments, training
from tools.journal import Journal, JournalError

EVAL = ["evaluate", "--no-qtable", "--scenarios", "paper-3fires", "heldout-4fires", "--strategies", "adf",
        "random", "--seeds", "2", "--quiet", "--json"]


def _interrupt_after(module, name: str, calls: int, monkeypatch) -> list:
    """Make `module.name` raise KeyboardInterrupt on call number `calls` + 1; returns the list of calls."""
    evaluation.paper_city()  # chosen once per process by playing candidates (run_case): not a case of the run
    real, seen = getattr(module, name), []

    def wrapper(*a, **k):
        seen.append(a)
        if len(seen) > calls:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(module, name, wrapper)
    return seen


def test_an_interrupted_evaluate_resumes_to_the_same_output(tmp_path, capsys, monkeypatch):
    out = tmp_path / "eval.json"
    out.write_text("old")
    argv = [*EVAL, "--out", str(out)]
    with monkeypatch.context() as m:
        _interrupt_after(evaluation, "run_case", 3, m)
        assert cli.main(argv) == 130
    err = capsys.readouterr().err
    journal = tmp_path / "eval.json.checkpoint.jsonl"
    assert "3 finished cases" in err and str(journal) in err and "--resume" in err
    assert out.read_text() == "old"  # the old output is untouched until the run completes
    with monkeypatch.context() as m:
        played = _interrupt_after(evaluation, "run_case", 99, m)
        assert cli.main([*argv, "--resume"]) == 0
    assert len(played) == 1  # only the one case not finished before
    resumed = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text()) == resumed and not journal.exists()
    assert cli.main(EVAL) == 0
    assert json.loads(capsys.readouterr().out) == resumed  # the same as an uninterrupted run


def test_resume_refuses_another_runs_journal(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with monkeypatch.context() as m:
        _interrupt_after(evaluation, "run_case", 1, m)
        assert cli.main(EVAL) == 130
    capsys.readouterr()
    assert (tmp_path / "evaluate.checkpoint.jsonl").is_file()
    assert cli.main([*EVAL[:-3], "3", "--quiet", "--json", "--resume"]) == 2
    assert "seeds: checkpoint 2, now 3" in capsys.readouterr().err


def test_a_torn_last_line_is_dropped(tmp_path):
    j = Journal(tmp_path / "j.jsonl", {"a": 1})
    j.add("x", [1, 2])
    j.add("y", 3)
    j.close(complete=False)
    text = (tmp_path / "j.jsonl").read_text()
    (tmp_path / "j.jsonl").write_text(text[:-4])  # a crash in the middle of the last line
    assert Journal.resume(tmp_path / "j.jsonl", {"a": 1}).units == {"x": [1, 2]}
    with pytest.raises(JournalError, match="a: checkpoint 1, now 2"):
        Journal.resume(tmp_path / "j.jsonl", {"a": 2})


def _fake_experiment(seed: int, **_) -> experiments.ExperimentResult:
    """A small, seed-dependent result with every field the command prints, summarises and plots."""
    spec = training.lesson_spec(6)
    rec = training.EpisodeRecord(6, spec.name, 1, 1, 1, 1, seed, 1.5, 1.5, 1.0, 0.9, 1, 1, -3.0, 0, -3.0, 0, 0,
                                 0.5, 300, False, 10, True, False, 0.01)
    levels = []
    for lv in experiments.LEVELS:
        runs = [experiments.Run(who, 0.5, training.LessonResult(spec, [rec], None, 1.5, 0.0),
                                [(0, 1.0 + seed), (10, 2.0)], 10 * seed if who == "expert" else None)
                for who in experiments.LEARNERS]
        levels.append(experiments.LevelResult(lv, runs))
    return experiments.ExperimentResult(seed, levels, {}, budget=150)


def test_an_interrupted_experiment_resumes_with_the_seeds_it_had_finished(tmp_path, capsys, monkeypatch):
    out = tmp_path / "exp.json"
    argv = ["experiment", "expert-vs-newbie", "--seeds", "3", "--quiet", "--json", "--out", str(out)]
    calls: list[int] = []

    def fake(seed, **kw):
        calls.append(seed)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return _fake_experiment(seed)

    monkeypatch.setattr(experiments, "expert_vs_newbie", fake)
    assert cli.main(argv) == 130
    assert "seeds 0, 1 are finished" in capsys.readouterr().err and not out.exists()
    calls.clear()
    monkeypatch.setattr(experiments, "expert_vs_newbie", lambda seed, **kw: calls.append(seed) or
                        _fake_experiment(seed))
    assert cli.main([*argv, "--resume"]) == 0
    assert calls == [2]
    resumed = json.loads(capsys.readouterr().out)
    assert json.loads(out.read_text()) == resumed
    assert cli.main(argv[:-2]) == 0
    assert json.loads(capsys.readouterr().out) == resumed
    # Never converged is no number: the JSON says null, the table says "> budget".
    assert all(s["median"]["newbie"] is None for s in resumed["summary"])
