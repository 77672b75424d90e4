"""A short training run updates the table, writes one CSV row per episode with every column, and a table
with provenance; bad input is one clear error."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from agent.decision.qtable import QTable
from tools import cli, training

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
    assert prov["hyperparameters"]["alpha"] == 0.7 and prov["hyperparameters"]["gamma"] == 0.5
    # The world it was trained in, so a table played elsewhere can say so.
    assert prov["world"] == {"profile": "paper", "perception": "omniscient", "ignitions": "staged",
                             "simulator": "sim_lite"}
    assert table.world_profile == "paper"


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
