"""`bench agent` runs and reports its figures; the synthesised Sakae KAConnectOK makes a sound world."""

from __future__ import annotations

import json

import pytest

from agent.world import WorldModel
from protocol.messages import KAConnectOK, decode_message
from tools.agent_bench import synthesise_connect_ok
from tools.cli import main


def test_bench_agent_json(traces_dir, capsys):
    assert main(["bench", "agent", "--traces", str(traces_dir), "--passes", "1", "--no-sakae", "--team-steps", "4",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    team = out["team_steps"]  # the shipped Sakae team of 12, replayed in one world
    assert team["brigades"] == 12 and team["steps"] == 4 and team["p99_ms"] > 0
    assert out["team_step_p99_target_ms"] == 30.0 and isinstance(out["team_step_p99_ok"], bool)
    names = {s["trace"] for s in out["steps"]}
    assert names == {"test-firebrigade-1.jsonl.gz", "testfire-firebrigade-1.jsonl.gz"}
    for s in out["steps"]:
        assert s["steps"] == 300 and 0 < s["bare_parse_p50_ms"] < s["p50_ms"] <= s["p95_ms"]
        assert s["radio_p50_ms"] > 0  # the recorded test map has radio channels: the radio team's extra
        assert s["cold_p50_ms"] > s["bare_parse_p50_ms"]  # every change decoded afresh, beside the memo's step
    assert all(b["entities"] == 98 for b in out["world_builds"])


@pytest.mark.slow
def test_synthesised_sakae_world(maps_dir):
    payload = synthesise_connect_ok(maps_dir / "sakae", maps_dir / "sakae-fire-era" / "map" / "scenario.xml")
    ok = decode_message(payload)
    assert isinstance(ok, KAConnectOK)
    w = WorldModel.from_connect_ok(ok)
    assert w.static.n_buildings == 626 and len(w.refuge_ids) == 3 and len(w.hydrant_ids) == 53
    assert w.config.fire.tank_maximum == 140000 and w.config.fire.max_distance == 60000
    me = w.human(ok.agent_id)
    assert me.water == 140000 and w.graph.path(me.position, w.refuge_ids[0]) is not None
    # Passable edges are mutual, as in the map: a's neighbour b lists a back.
    g = w.graph
    assert all(g.connected(b, int(a)) for a in g.ids for b in g.neighbour_sets[g.index[int(a)]])
