"""A short training run updates the table, writes one CSV row per episode with every column, and a table
with provenance; bad input is one clear error."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

import qtables
from agent.decision.qtable import QTable
from tools import cli, train_checkpoint, training

SHORT = ["--max-episodes", "6", "--window", "2", "--patience", "2", "--quiet"]


def test_train_on_maps_updates_the_table_and_decays_epsilon():
    table = QTable.zeros()
    maps = training.build_lesson(training.lesson_spec(3), 0)[:2]
    rule = training.Convergence(window=2, patience=2, band=0.0, max_episodes=4)
    res = training.train_on_maps(table, maps, maps[0].spec, training.Hyperparameters(), rule,
                                 np.random.default_rng(0), epsilon=1.0)
    assert len(res.episodes) == 4
    assert np.count_nonzero(table.values) > 0
    assert [r.epsilon for r in res.episodes] == pytest.approx([1.0, 0.9, 0.81, 0.729])
    assert all(r.updates > 0 for r in res.episodes)
    assert [r.map for r in res.episodes] == [1, 2, 1, 2]


def test_train_cli_writes_table_csv_and_json(tmp_path, capsys):
    out, rows = tmp_path / "q.npz", tmp_path / "episodes.csv"
    code = cli.main(["train", "--lessons", "1-2", "--seed", "5", "--out", str(out), "--csv", str(rows), "--json",
                     *SHORT])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert [lesson["lesson"] for lesson in summary["lessons"]] == [1, 2]
    with rows.open() as fh:
        reader = csv.DictReader(fh)
        assert tuple(reader.fieldnames) == training.CSV_COLUMNS
        records = list(reader)
    assert len(records) == summary["episodes"] > 0
    for r in records:
        assert all(r[c] != "" for c in training.CSV_COLUMNS), r
        assert float(r["reward"]) <= 0.0
        assert float(r["reward"]) == pytest.approx(sum(float(r[k]) for k in (
            "reward_water_damage", "reward_fiery", "reward_burnt_out", "reward_civilians")), abs=1e-2)
    assert {r["lesson"] for r in records} == {"1", "2"}
    table = QTable.load(out)
    assert np.count_nonzero(table.values) > 0
    prov = table.provenance
    assert prov["seed"] == 5 and prov["made_by"] == "firebrigade train"
    assert [lesson["lesson"] for lesson in prov["lessons"]] == [1, 2]
    # The defaults are the shipped table's recipe (the paper's rates with γ 0.99) ...
    assert prov["hyperparameters"] == training.RECIPE.to_json()
    assert prov["hyperparameters"]["alpha"] == 0.7 and prov["hyperparameters"]["gamma"] == 0.99
    # The world it was trained in, so a table played elsewhere can say so: by default the kernel's fire-era
    # world that `finetune` plays, seen by line of sight, with the lessons' own fires.
    assert prov["world"] == {"profile": "fire-era", "perception": "los", "ignitions": "staged",
                             "simulator": "sim_lite"}
    assert table.world_profile == "fire-era"


def test_train_profile_chooses_the_named_world_and_a_table_played_elsewhere_warns(tmp_path, capsys, caplog):
    out = tmp_path / "q.npz"
    assert cli.main(["train", "--lessons", "1", "--out", str(out), "--profile", "paper", "--perception",
                     "omniscient", *SHORT]) == 0
    table = QTable.load(out)
    assert table.provenance["world"]["profile"] == "paper" and table.world_profile == "paper"
    assert training.TrainingWorld.of_table(table) == training.TrainingWorld("paper", "omniscient", "staged")
    capsys.readouterr()
    caplog.clear()
    with caplog.at_level("WARNING"):
        assert cli.main(["evaluate", "--qtable", str(out), "--profile", "fire-era", "--scenarios", "heldout-3fires",
                         "--seeds", "1", "--strategies", "random", "--quiet", "--json", "--checkpoint",
                         str(tmp_path / "ev.jsonl")]) == 0
    assert "trained in profile 'paper' but is played in 'fire-era'" in caplog.text
    assert cli.main(["train", "--lessons", "1", "--out", str(out), "--profile", "kobe", *SHORT]) == 2
    assert "--profile" in capsys.readouterr().err


def test_paper_defaults_give_the_papers_rates_and_a_flag_still_wins(tmp_path, capsys):
    out = tmp_path / "q.npz"
    assert cli.main(["train", "--lessons", "1", "--out", str(out), "--paper-defaults", *SHORT]) == 0
    assert QTable.load(out).provenance["hyperparameters"] == training.PAPER.to_json()
    assert training.PAPER.gamma == 0.5 and training.PAPER.alpha == 0.7 and training.PAPER.epsilon_decay == 0.9
    assert cli.main(["train", "--lessons", "1", "--out", str(out), "--paper-defaults", "--alpha", "0.3", *SHORT]) == 0
    hyper = QTable.load(out).provenance["hyperparameters"]
    assert hyper["alpha"] == 0.3 and hyper["gamma"] == 0.5
    capsys.readouterr()


def test_shipped_table_is_made_by_the_default_recipe():
    """The shipped table's provenance names the recipe `train` defaults to (README's Quick start)."""
    shipped = QTable.load(Path(qtables.__file__).parent / "pretrained.npz").provenance["hyperparameters"]
    assert shipped == training.RECIPE.to_json()


def test_the_summary_table_names_its_columns(tmp_path, capsys):
    assert cli.main(["train", "--lessons", "1", "--out", str(tmp_path / "q.npz"), *SHORT]) == 0
    out = capsys.readouterr().out
    assert "| lesson | name | episodes | converged | mean episode score, last 2 episodes | seconds |" in out
    row = next(line for line in out.splitlines() if line.startswith("| 1 |"))
    assert row.split("|")[4].strip() in ("yes", "no (stopped at the cap of 6)")


def test_same_seed_same_table(tmp_path, capsys):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    for path in (a, b):
        assert cli.main(["train", "--lessons", "1", "--seed", "2", "--out", str(path), *SHORT]) == 0
    capsys.readouterr()
    assert np.array_equal(QTable.load(a).values, QTable.load(b).values)


@pytest.mark.parametrize("argv,needle", [
    (["train", "--lessons", "9"], "--lessons"),
    (["train", "--alpha", "1.5"], "--alpha"),
    (["train", "--init", "missing.npz"], "missing.npz"),
])
def test_bad_input_is_one_clear_error(argv, needle, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err
    assert not (tmp_path / "qtable-trained.npz").exists()


def _interrupt_in_lesson(number: int, monkeypatch) -> None:
    """Ctrl-C as lesson `number` starts (after the lessons before it were trained and checkpointed)."""
    real = training.train_on_maps

    def train_on_maps(table, maps, spec, *a, **k):
        if spec.number == number:
            raise KeyboardInterrupt
        return real(table, maps, spec, *a, **k)

    monkeypatch.setattr(training, "train_on_maps", train_on_maps)


def test_an_interrupted_train_keeps_the_old_out_and_resumes_to_the_same_table(tmp_path, capsys, monkeypatch):
    out, rows = tmp_path / "q.npz", tmp_path / "rows.csv"
    out.write_bytes(b"the previous table")
    rows.write_text("the previous csv\n")
    argv = ["train", "--lessons", "1-3", "--seed", "4", "--out", str(out), "--csv", str(rows), *SHORT]
    with monkeypatch.context() as m:
        _interrupt_in_lesson(3, m)
        assert cli.main(argv) == 130
    err = capsys.readouterr().err
    checkpoint = train_checkpoint.checkpoint_path(out)
    assert str(checkpoint) in err and "--resume" in err and "lessons 1,2" in err
    assert out.read_bytes() == b"the previous table" and rows.read_text() == "the previous csv\n"
    assert [r["lesson"] for r in QTable.load(checkpoint).provenance["checkpoint"]["lessons"]] == [1, 2]
    assert not list(tmp_path.glob(".*.tmp"))  # no temp file left behind

    assert cli.main([*argv, "--resume"]) == 0
    assert not checkpoint.exists()
    resumed, resumed_rows = QTable.load(out), rows.read_text()
    whole = tmp_path / "whole.npz"
    assert cli.main(["train", "--lessons", "1-3", "--seed", "4", "--out", str(whole), "--csv",
                     str(tmp_path / "whole.csv"), *SHORT]) == 0
    capsys.readouterr()
    uninterrupted = QTable.load(whole)
    assert np.array_equal(resumed.values, uninterrupted.values)
    assert np.array_equal(resumed.visits, uninterrupted.visits)
    assert "checkpoint" not in resumed.provenance
    assert resumed.provenance["episodes"] == uninterrupted.provenance["episodes"]
    strip = [line.rsplit(",", 1)[0] for line in resumed_rows.splitlines()]  # the last column is wall time
    assert strip == [line.rsplit(",", 1)[0] for line in (tmp_path / "whole.csv").read_text().splitlines()]


def test_resume_refuses_other_settings_and_a_missing_checkpoint(tmp_path, capsys, monkeypatch):
    out = tmp_path / "q.npz"
    argv = ["train", "--lessons", "1-2", "--out", str(out), *SHORT]
    assert cli.main([*argv, "--resume"]) == 2
    assert "no checkpoint" in capsys.readouterr().err
    with monkeypatch.context() as m:
        _interrupt_in_lesson(2, m)
        assert cli.main(argv) == 130
    assert cli.main([*argv, "--resume", "--gamma", "0.5"]) == 2
    err = capsys.readouterr().err
    assert "hyperparameters.gamma: checkpoint 0.99, now 0.5" in err and "Traceback" not in err
    assert cli.main([*argv, "--resume", "--profile", "paper"]) == 2
    assert "world.profile: checkpoint 'fire-era', now 'paper'" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.slow
@pytest.mark.parametrize("signame", ["SIGKILL", "SIGTERM"])
def test_train_killed_leaves_the_old_table_and_resumes(tmp_path, signame):
    """kill -9 (no handler runs) or kill (handled like Ctrl-C) once the first lesson is checkpointed: --out is
    still the old file, the checkpoint is whole, and --resume ends with the complete table."""
    import os
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "q.npz"
    out.write_bytes(b"old")
    argv = [sys.executable, "-m", "tools.cli", "train", "--lessons", "1-3", "--out", str(out), *SHORT]
    repo = Path(__file__).resolve().parents[2]
    proc = subprocess.Popen(argv, cwd=repo, stderr=subprocess.PIPE, text=True)
    checkpoint = train_checkpoint.checkpoint_path(out)
    deadline = time.monotonic() + 120
    while not checkpoint.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    sig = getattr(signal, signame)
    os.kill(proc.pid, sig)
    err = proc.communicate()[1]
    if proc.returncode != 0:  # killed before it completed (the usual case)
        assert out.read_bytes() == b"old"
        QTable.load(checkpoint)  # whole: written atomically
        if sig == signal.SIGTERM:
            assert proc.returncode == 130 and str(checkpoint) in err and "Traceback" not in err
        else:
            assert proc.returncode == -signal.SIGKILL
        done = subprocess.run([*argv, "--resume"], cwd=repo, capture_output=True)
        assert done.returncode == 0, done.stderr
    assert QTable.load(out).provenance["lessons_requested"] == [1, 2, 3]  # the new complete table
