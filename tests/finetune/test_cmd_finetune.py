"""`firebrigade finetune` and `firebrigade evaluate-live` end to end, with the fake kernel and runner."""

from __future__ import annotations

import functools
import json

import pytest
from finetune_fakes import FakeKernelError, FakeLauncher, FakeRunner

from agent.decision.qtable import QTable
from tools import cli
from tools import cmd_evaluate_live as cmd_live
from tools import cmd_finetune as cmd_ft
from tools import finetune as ft


@pytest.fixture
def fake_world(monkeypatch):
    launcher = FakeLauncher()
    runner = FakeRunner()
    monkeypatch.setattr(cmd_ft.ft, "LiveEpisode", functools.partial(
        ft.LiveEpisode, launch=launcher, run_brigades=runner, failures=(FakeKernelError,)))
    import tools.live_eval as le

    monkeypatch.setattr(cmd_live.le, "LivePlay", functools.partial(
        le.LivePlay, launch=launcher, run_brigades=runner, failures=(FakeKernelError,)))
    return launcher


@pytest.fixture
def pretrained(tmp_path):
    t = QTable.zeros()
    t.epsilon.current = 0.3
    return t.save(tmp_path / "pre.npz")


def test_finetune_cli_runs_resumes_and_plots(tmp_path, pretrained, fake_world, capsys):
    out = tmp_path / "ft.npz"
    base = ["finetune", "--rcrs-home", str(tmp_path), "--out", str(out)]
    assert cli.main([*base, "--map", "test", "--qtable", str(pretrained), "--episodes", "2", "--seed", "4"]) == 0
    err = capsys.readouterr().err
    assert "episode   2/2 [" in err and "2 episodes; mean score" in err
    assert out.exists() and (tmp_path / "ft.npz.csv").exists() and (tmp_path / "ft.npz.png").exists()
    # The kernel of episode e gets its own seed (when the launcher takes one).
    assert [c["seed"] for c in fake_world.calls] == [ft.finetune_kernel_seed_base(4) + e for e in (1, 2)]
    # Without --resume an existing run is refused with one line; with it, map and table come from the state.
    assert cli.main([*base, "--map", "test", "--qtable", str(pretrained), "--episodes", "3"]) == 2
    assert "--resume" in capsys.readouterr().err
    assert cli.main([*base, "--resume", "--episodes", "3", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes_done"] == 3 and summary["newly_done"] == 1
    assert [r["episode"] for r in summary["rows"]] == [1, 2, 3]
    assert summary["table_change"]["states_updated_live"] > 0


def test_finetune_cli_reports_a_double_failure_and_stops(tmp_path, pretrained, fake_world, capsys):
    fake_world.launch_errors = {2: FakeKernelError("ComponentConnectError: fire simulator did not connect"),
                                3: FakeKernelError("ComponentConnectError: fire simulator did not connect")}
    out = tmp_path / "ft.npz"
    code = cli.main(["finetune", "--rcrs-home", str(tmp_path), "--out", str(out), "--map", "test",
                     "--qtable", str(pretrained), "--episodes", "3"])
    assert code == 1
    err = capsys.readouterr().err
    assert "episode 2 failed twice" in err and "1 episodes are committed" in err and "--resume" in err


def test_finetune_cli_bad_input_is_one_line(tmp_path, pretrained, capsys):
    out = tmp_path / "ft.npz"
    assert cli.main(["finetune", "--rcrs-home", str(tmp_path), "--out", str(out), "--map", "test",
                     "--qtable", str(tmp_path / "missing.npz")]) == 2
    assert "no such file" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a table")
    assert cli.main(["finetune", "--rcrs-home", str(tmp_path), "--out", str(out), "--map", "test",
                     "--qtable", str(bad)]) == 2
    assert "Q-table" in capsys.readouterr().err
    assert cli.main(["finetune", "--rcrs-home", str(tmp_path), "--out", str(out), "--resume"]) == 2
    assert "nothing to resume" in capsys.readouterr().err
    assert cli.main(["finetune", "--rcrs-home", str(tmp_path), "--out", str(out), "--map", "test",
                     "--qtable", str(pretrained), "--brigades", "zero"]) == 2


def test_evaluate_live_cli_writes_markdown_and_json(tmp_path, pretrained, fake_world, capsys):
    js, md = tmp_path / "live.json", tmp_path / "live.md"
    base = ["evaluate-live", "--rcrs-home", str(tmp_path), "--qtable", f"pretrained={pretrained}",
            "--strategies", "adf", "--seeds", "2", "--runs", str(tmp_path / "r.jsonl"), "--run-dir", str(tmp_path / "k")]
    code = cli.main([*base, "--json-file", str(js), "--markdown", str(md)])
    assert code == 0
    out = capsys.readouterr().out
    assert out.splitlines()[0] == "| scenario | pretrained | adf |" and md.read_text() == out
    # --resume with every run done only summarises; --json prints exactly one JSON object.
    assert cli.main([*base, "--resume", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(js.read_text())
    data = json.loads(js.read_text())
    assert [(r["scenario"], r["strategy"], r["n"]) for r in data["results"]] == [("test", "pretrained", 2),
                                                                                   ("test", "adf", 2)]
    assert len(data["runs"]) == 4 and len(fake_world.calls) == 4
