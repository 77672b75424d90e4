"""Live launcher tests against a built rcrs-server checkout in $RCRS_HOME (skipped without one).

Each test runs the launcher in a child Python process inside a loopback-only network namespace where the
platform allows (so the kernel never listens on a real interface, and pytest's own process stays put),
then checks that every process of the run is gone.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
RCRS_HOME = os.environ.get("RCRS_HOME")
pytestmark = [
    pytest.mark.live,
    pytest.mark.slow,
    pytest.mark.skipif(not RCRS_HOME, reason="RCRS_HOME not set: no built rcrs-server checkout to run"),
]


def _netns_works() -> bool:
    probe = "from tools.kernel.netns import enter_loopback_namespace as e; e()"
    return subprocess.run([sys.executable, "-c", probe], cwd=REPO, capture_output=True).returncode == 0


NETNS = bool(RCRS_HOME) and _netns_works()


def _python(code: str, timeout: float) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "PYTHONPATH": str(REPO)})


def _processes_mentioning(text: str) -> list[str]:
    found = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode("utf-8", "replace")
            except OSError:
                continue
            if text in cmd:
                found.append(f"{d.name}: {cmd[:160]}")
    return found


def test_episode_with_our_brigades_reports_the_legacy_score_and_leaves_nothing(tmp_path):
    run_dir = tmp_path / "run"
    code = f"""
import json
import numpy as np
from tools.kernel import launch
from agent.client import run_brigades_sync
from agent.decision.strategies import make_strategy
with launch({RCRS_HOME!r}, "test", netns={NETNS}, timesteps=15, run_dir={str(run_dir)!r}) as k:
    pids = k.pids()
    policy = make_strategy("extinguish_nearest_to_me", rng=np.random.default_rng(0))
    summary = run_brigades_sync(k.host, k.port, k.brigades, policy)
    r = k.wait(timeout=300)
print(json.dumps({{"pids": pids, "connected": summary.connected, "result": r.to_json()}}))
"""
    proc = _python(code, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    r = out["result"]
    assert out["connected"] == 4
    assert r["steps"] == 15 and len(r["scores"]) == 15
    assert r["score"] == pytest.approx(r["legacy_score"]) == pytest.approx(r["civilian_term"] * r["building_term"])
    assert r["civilians"] == 5 and 0 < r["building_damage"] < 1  # the scenario's fires burn
    assert set(out["pids"]) >= {"kernel", "misc", "traffic", "fire", "ignition", "collapse", "clear", "civilian"}
    for pid in out["pids"].values():
        assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(f"/proc/{pid}/status").read_text()
    assert _processes_mentioning(str(run_dir)) == []
    assert "Score:" in (run_dir / "logs" / "kernel.log").read_text()


def test_a_component_that_does_not_connect_is_reported_with_its_log_tail(tmp_path):
    run_dir = tmp_path / "run"
    code = f"""
from tools.kernel import launch, KernelError
try:
    launch({RCRS_HOME!r}, "test", netns={NETNS}, run_dir={str(run_dir)!r}, connect_timeout_s=0.3)
except KernelError as exc:
    print(type(exc).__name__)
    print(exc)
"""
    proc = _python(code, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    first, _, rest = proc.stdout.partition("\n")
    assert first == "ComponentConnectError"
    assert "kernel did not manage to listen within" in rest and "tail of" in rest
    time.sleep(0.5)
    assert _processes_mentioning(str(run_dir)) == []


def test_cli_ctrl_c_stops_every_process(tmp_path):
    run_dir = tmp_path / "run"
    argv = [sys.executable, "-m", "tools.cli", "kernel", "--rcrs-home", RCRS_HOME or "", "--map", "test",
            "--run-dir", str(run_dir), "--then", "sleep 617"] + (["--netns"] if NETNS else [])
    proc = subprocess.Popen(argv, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "PYTHONPATH": str(REPO)})
    lines = []
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("  running: sleep 617"):
                break
        assert any("kernel ready: agent port" in line for line in lines), "".join(lines)
        assert _processes_mentioning(str(run_dir))  # the run is up
        proc.send_signal(signal.SIGINT)
        rest, _ = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            # A launcher killed here cannot stop what it started: do it, so one failure does not leave a
            # kernel and the --then command behind for the next run to trip over.
            for found in _processes_mentioning(str(run_dir)) + _processes_mentioning("sleep 617"):
                with contextlib.suppress(ProcessLookupError, ValueError):
                    os.kill(int(found.split(":", 1)[0]), signal.SIGKILL)
    assert proc.returncode == 130, "".join(lines) + rest
    assert "every kernel process stopped" in rest
    assert _processes_mentioning(str(run_dir)) == []
    assert _processes_mentioning("sleep 617") == []  # the --then command is stopped too


def test_a_taken_port_is_reported(tmp_path):
    run_dir = tmp_path / "run"
    code = f"""
import socket
from tools.kernel import launch, KernelError, free_port_pair
from tools.kernel.netns import enter_loopback_namespace
if {NETNS}:
    enter_loopback_namespace()
p = free_port_pair()
blocker = socket.socket()
blocker.bind(("", p + 1))  # the kernel's second port
blocker.listen()
try:
    launch({RCRS_HOME!r}, "test", port=p, run_dir={str(run_dir)!r})
except KernelError as exc:
    print(type(exc).__name__, exc)
"""
    proc = _python(code, timeout=120)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert proc.stdout.startswith("ComponentConnectError the kernel could not open port"), proc.stdout[-2000:]
    time.sleep(0.5)
    assert _processes_mentioning(str(run_dir)) == []


def test_two_kernels_at_once_get_their_own_ports(tmp_path):
    code = f"""
from tools.kernel import launch
from tools.kernel.netns import enter_loopback_namespace
if {NETNS}:
    enter_loopback_namespace()
a = launch({RCRS_HOME!r}, "test", run_dir={str(tmp_path / "a")!r})
try:
    b = launch({RCRS_HOME!r}, "test", run_dir={str(tmp_path / "b")!r})
    b.stop()
finally:
    a.stop()
print(a.port, b.port)
"""
    proc = _python(code, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    pa, pb = map(int, proc.stdout.split())
    assert pa % 2 == 0 and pb % 2 == 0 and abs(pa - pb) >= 2
    assert _processes_mentioning(str(tmp_path)) == []
