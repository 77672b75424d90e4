"""Opt-in: fine-tuning and live evaluation against a real rcrs-server (RCRS_HOME = a built checkout).

Runs `firebrigade finetune` in a subprocess (its own loopback-only network namespace with --netns where
the platform allows): one episode, then --resume to a second, so the real path of resume is exercised too.
"""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from agent.decision.qtable import QTable

REPO = Path(__file__).resolve().parents[2]
RCRS_HOME = os.environ.get("RCRS_HOME")

pytestmark = [pytest.mark.live, pytest.mark.slow]


def _skip_reason() -> str | None:
    if not RCRS_HOME:
        return "RCRS_HOME is not set (point it at a built rcrs-server checkout to run the live fine-tuning test)"
    home = Path(RCRS_HOME)
    if not (home / "jars").is_dir() or not (home / "lib").is_dir():
        return f"RCRS_HOME={home} is not a built rcrs-server checkout (no jars/ and lib/)"
    return None


@pytest.fixture(scope="module")
def rcrs_home() -> Path:
    reason = _skip_reason()
    if reason:
        pytest.skip(reason)
    return Path(RCRS_HOME)


def _netns_flag() -> list[str]:
    return ["--netns"] if sys.platform == "linux" and os.geteuid() == 0 else []


def _firebrigade(*args: str, timeout: float) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    return subprocess.run([sys.executable, "-m", "tools.cli", *args], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_two_live_episodes_with_a_resume_in_between(tmp_path, rcrs_home):
    start = QTable.zeros()
    start.epsilon.current = 0.3
    pre = start.save(tmp_path / "start.npz")
    out = tmp_path / "ft.npz"
    common = ["finetune", "--rcrs-home", str(rcrs_home), "--out", str(out), *_netns_flag()]
    first = _firebrigade(*common, "--map", "test", "--qtable", str(pre), "--episodes", "1", "--epsilon", "0.3",
                         timeout=900)
    assert first.returncode == 0, first.stderr[-3000:]
    second = _firebrigade(*common, "--resume", "--episodes", "2", "--json", timeout=900)
    assert second.returncode == 0, second.stderr[-3000:]
    summary = json.loads(second.stdout)
    assert summary["episodes_done"] == 2 and summary["newly_done"] == 1
    with open(tmp_path / "ft.npz.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["episode"]) for r in rows] == [1, 2]
    for r in rows:
        assert 0.0 < float(r["score"]) <= 6.0  # legacy score on the test map: (A + H)·√B, 5 civilians
        assert int(r["steps"]) > 0 and int(r["brigades"]) > 0
        assert float(r["reward_sum"]) < 0  # there were fires
    table = QTable.load(out)
    assert table.provenance["finetune"]["episodes"] == 2
    assert (table.values != 0).any()  # the live episodes' SARSA updates were saved
    assert float(rows[1]["epsilon"]) == pytest.approx(0.3 * 0.9)
