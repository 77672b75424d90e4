"""The loopback-only network namespace (no rcrs-server needed). Runs in a child process: entering a
namespace cannot be undone."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

CODE = """
import socket
from tools.kernel.netns import enter_loopback_namespace, interfaces, in_loopback_only_namespace
from tools.kernel import NetnsError
try:
    enter_loopback_namespace()
except NetnsError as exc:
    print("unsupported", exc)
    raise SystemExit(0)
enter_loopback_namespace()  # a second call is a no-op
with socket.socket() as server:  # loopback works inside
    server.bind(("127.0.0.1", 0))
    server.listen()
    with socket.create_connection(server.getsockname(), timeout=5):
        pass
print(interfaces(), in_loopback_only_namespace())
"""


def test_namespace_has_only_a_working_loopback():
    proc = subprocess.run([sys.executable, "-c", CODE], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    if proc.stdout.startswith("unsupported"):
        pytest.skip(f"no network namespace on this platform: {proc.stdout.strip()}")
    assert proc.stdout.strip() == "['lo'] True"
