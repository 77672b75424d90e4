"""Live: the issue's trap (a connect time the kernel cannot keep) fails with one line, and a normal run
carries the kernel's count of missed brigade-steps. Needs a built rcrs-server in $RCRS_HOME."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
RCRS_HOME = os.environ.get("RCRS_HOME")
pytestmark = [
    pytest.mark.live,
    pytest.mark.slow,
    pytest.mark.skipif(not RCRS_HOME, reason="RCRS_HOME not set: no built rcrs-server checkout to run"),
]


def _kernel(tmp_path: Path, *extra: str) -> subprocess.CompletedProcess:
    argv = [sys.executable, "-m", "tools.cli", "kernel", "--rcrs-home", str(RCRS_HOME), "--map", "test", "--netns",
            "--seed", "5", "--run-dir", str(tmp_path / "run"), "--json", *extra]
    env = {**os.environ, "PYTHONPATH": str(REPO), "FIREBRIGADE_STARTUP_FILE": str(tmp_path / "startup.json")}
    return subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=600, env=env)


def test_a_connect_time_the_kernel_cannot_keep_fails_the_run_with_one_line(tmp_path):
    done = _kernel(tmp_path, "--connect-time", "1000", "--then", "sleep 100000")
    assert done.returncode == 1 and done.stdout == "", done.stderr[-2000:]
    errors = [line for line in done.stderr.splitlines() if line.startswith("firebrigade kernel: error:")]
    assert len(errors) == 1, done.stderr[-2000:]
    assert "joined at step" in errors[0] and "--connect-time 1000 ms is too short" in errors[0], errors[0]


def test_a_normal_run_carries_the_kernels_count_of_missed_brigade_steps(tmp_path):
    done = _kernel(tmp_path, "--timesteps", "40", "--then",
                   f"{sys.executable} -m tools.cli connect --port {{port}} --brigades all")
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout)
    assert result["brigade_steps"] == 4 * (40 - 2)  # steps 3..40 of 4 brigades (ignoreuntil 3)
    assert 0 <= result["missed_brigade_steps"] <= result["brigade_steps"]
    assert sorted(result["missed_by_brigade"]) and len(result["missed_by_brigade"]) == 4
    assert json.loads((tmp_path / "run" / "result.json").read_text())["missed_brigade_steps"] == \
        result["missed_brigade_steps"]
    # The start-up this run measured now refuses a connect time shorter than it, before anything starts.
    measured = json.loads((tmp_path / "startup.json").read_text())["test"]
    refused = _kernel(tmp_path, "--connect-time", "1000")
    assert refused.returncode == 1 and measured > 1.0
    assert "shorter than the start-up measured for map test" in refused.stderr
