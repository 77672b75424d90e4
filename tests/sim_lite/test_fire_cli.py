"""`firebrigade sim freeburn`: its JSON shape, checkpoint clipping, determinism, and bad input."""

from __future__ import annotations

import argparse
import json

import pytest

from tools import cmd_sim_freeburn
from tools.cli import UsageError


def run(argv: list[str], capsys) -> tuple[int, str]:
    parser = argparse.ArgumentParser()
    cmd_sim_freeburn.add_arguments(parser)
    code = cmd_sim_freeburn.run(parser.parse_args(argv))
    return code, capsys.readouterr().out


@pytest.fixture(autouse=True)
def private_cache(monkeypatch, tmp_path):
    monkeypatch.setenv("FIREBRIGADE_CACHE", str(tmp_path / "cache"))


def test_json_output(maps_dir, capsys):
    argv = ["--map", str(maps_dir / "test"), "--ignite", "953,254", "--steps", "60", "--seeds", "2", "--json"]
    code, out = run(argv, capsys)
    assert code == 0
    doc = json.loads(out)
    assert list(doc) == ["map", "ignite", "steps", "seeds", "counts"]
    assert doc["map"] == "test" and doc["ignite"] == [953, 254] and doc["seeds"] == [0, 1]
    assert doc["steps"] == [25, 50]  # default checkpoints clipped to --steps
    for seed in ("0", "1"):
        assert list(doc["counts"][seed]) == ["25", "50"]
        for counts in doc["counts"][seed].values():
            assert len(counts) == 9 and sum(counts) == 37
    assert doc["counts"]["0"]["50"][0] < 35  # two fires spread from two ignitions
    _, again = run(argv, capsys)
    assert json.loads(again) == doc  # a seed fixes the run


def test_table_output_and_checkpoints(maps_dir, capsys):
    code, out = run(
        ["--map", str(maps_dir / "test"), "--ignite", "940", "--steps", "30", "--checkpoints", "10,30"],
        capsys,
    )
    assert code == 0
    lines = out.strip().splitlines()
    assert lines[0].startswith("map test: 37 buildings")
    assert lines[1] == "buildings per fieryness code at each checkpoint:"
    assert lines[2].split()[:4] == ["seed", "step", "0", "unburnt"]
    assert [ln.split()[:2] for ln in lines[3:]] == [["0", "10"], ["0", "30"]]


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--ignite", "12345"], "12345 is not a building"),
        (["--ignite", "a,b"], "comma-separated integers"),
        (["--ignite", "953", "--steps", "0"], "--steps"),
        (["--ignite", "953", "--checkpoints", "x"], "--checkpoints"),
    ],
)
def test_bad_input(maps_dir, capsys, argv, message):
    with pytest.raises(UsageError, match=message):
        run(["--map", str(maps_dir / "test"), *argv], capsys)
