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
    # From the kernel's own game log: no water from inside a refuge, and (almost) none on a building that
    # was not burning when the command was sent (the stale-belief lock of the 2026-12-17 diagnosis).
    shots, blind, from_refuge = _extinguishes(Path(result.game_log))
    print(f"extinguish commands {shots}, at non-burning targets {blind}, from inside a refuge {from_refuge}")
    assert from_refuge == 0
    assert blind <= 0.05 * shots + 1


def _extinguishes(game_log: Path) -> tuple[int, int, int]:
    """(extinguish commands the kernel kept, those at a building not on fire at the step's start, those sent
    from inside a refuge), decoded from the game log. Each step logs the perceptions, then the commands, then
    the step's changes, so the state read before a command is the one its sender acted on."""
    from protocol import decode_changeset, decode_entities, iter_fields, schema
    from protocol.messages import AKExtinguish, decode_message
    from protocol.urn import EntityURN
    from tools.kernel.gamelog import records

    fieryness: dict[int, int] = {}
    refuges: set[int] = set()
    position: dict[int, int] = {}
    shots = blind = from_refuge = 0
    for number, payload in records(game_log):
        fields = [(f, s, e) for f, _wt, s, e in iter_fields(payload, 0, len(payload))]
        if number == 2:
            for e in decode_entities([schema.EntityProto.FromString(payload[s:e]) for f, s, e in fields if f == 1]):
                if e.urn == EntityURN.REFUGE:
                    refuges.add(e.id)
                if e.value(P.FIERYNESS) is not None:
                    fieryness[e.id] = int(e.value(P.FIERYNESS))
        elif number in (4, 6):  # a perception (own position) or the step's true changes
            for f, s, e in fields:
                if f == (3 if number == 4 else 2):
                    for c in decode_changeset(schema.ChangeSetProto.FromString(payload[s:e])).changes:
                        if number == 4 and c.urn == EntityURN.FIRE_BRIGADE and c.value(P.POSITION) is not None:
                            position[c.id] = int(c.value(P.POSITION))
                        if number == 6 and c.value(P.FIERYNESS) is not None:
                            fieryness[c.id] = int(c.value(P.FIERYNESS))
        elif number == 3:
            for f, s, e in fields:
                if f != 2:
                    continue
                msg = decode_message(payload[s:e])
                if isinstance(msg, AKExtinguish):
                    shots += 1
                    blind += not 1 <= fieryness.get(msg.target, 0) <= 3
                    from_refuge += position.get(msg.agent_id) in refuges
    return shots, blind, from_refuge
