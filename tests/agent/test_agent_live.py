"""Opt-in live test: our brigades against the real kernel with fire (tools.kernel.launch), on the test map.

Runs only when RCRS_HOME points at a built rcrs-server checkout (jars/ and lib/) and java is installed;
otherwise it skips and says why. About 1–2 minutes (60 steps at 100 ms think time).
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from agent.client import run_brigades_sync
from agent.decision.strategies import make_strategy
from protocol.urn import PropertyURN as P

pytestmark = [pytest.mark.live, pytest.mark.slow]

TIMESTEPS = 60


def _rcrs_home() -> Path:
    home = os.environ.get("RCRS_HOME")
    if not home:
        pytest.skip("RCRS_HOME is not set (point it at a built rcrs-server checkout to run the live test)")
    path = Path(home)
    if not (path / "jars").is_dir() or not (path / "lib").is_dir():
        pytest.skip(f"RCRS_HOME={home} is not a built rcrs-server checkout (no jars/ and lib/)")
    if shutil.which("java") is None:
        pytest.skip("no java on PATH")
    return path


def test_brigades_fight_fires_on_the_real_kernel(tmp_path):
    home = _rcrs_home()
    from tools.kernel import launch

    # netns: the kernel binds every interface; a loopback-only namespace keeps it off the network.
    with launch(home, "test", think_time_ms=100, timesteps=TIMESTEPS, run_dir=tmp_path / "run",
                netns=True) as kernel:
        summary = run_brigades_sync(kernel.host, kernel.port, "all", make_strategy("extinguish_nearest_to_me"),
                                    stall_timeout=60.0, record_dir=tmp_path / "traces")
        result = kernel.wait(timeout=120, terms=False)
    print(f"live: {summary.reason}; brigades {summary.connected}/{kernel.brigades}, steps {summary.steps}, "
          f"extinguish {summary.extinguish_sent}, kernel steps {result.steps}, score {result.score}")
    assert summary.connected == kernel.brigades and summary.refused == "No more agents"
    assert all(b.end_reason in ("shutdown", "eof") for b in summary.brigades if b.agent_id is not None)
    ignore_until = summary.world.config.ignore_until
    assert summary.steps == TIMESTEPS - ignore_until + 1  # every step from ignoreuntil answered
    assert summary.extinguish_sent > 0
    fought = {t for b in summary.brigades for t in b.targets}
    final = {t: summary.world.entity(t).get(P.FIERYNESS) for t in fought}
    put_out = [t for t, f in final.items() if f in (5, 6, 7)]
    print(f"fought {sorted(fought)}, final fieryness {final}, put out {put_out}")
    assert put_out, f"no building our brigades fought was put out: {final}"
    # The default team talks over the kernel's radio: every brigade heard its mates, nothing unreadable.
    radios = [b.radio for b in summary.brigades if b.agent_id is not None]
    assert all(r is not None and r["heard"] > 0 and r["malformed"] == 0 for r in radios), radios
    # And `firebrigade report` reads the run: the kernel kept our extinguishes, the traces show the talk.
    from tools.report import report_run

    rep = report_run(tmp_path / "run", traces=tmp_path / "traces")
    assert 0 < rep.extinguish["total"] <= summary.extinguish_sent
    assert len(rep.traces) == kernel.brigades
    assert all(t.speak_sent == summary.steps for t in rep.traces)
