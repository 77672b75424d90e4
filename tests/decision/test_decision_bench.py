"""`firebrigade bench decision` runs end to end (tiny timing budget; the figures are not asserted)."""

from __future__ import annotations

import json

from tools import cli


def test_bench_decision_json_on_synthetic_city(capsys):
    code = cli.main(["bench", "decision", "--synthetic", "--rounds", "1", "--loops", "2", "--fires", "0.05,1",
                     "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["buildings"] == 626 and len(out["scenarios"]) == 2
    for s in out["scenarios"]:
        assert set(s["us"]) == {"baseline_argmin", "features", "decision", "decision_next_brigade"}
        assert all(v > 0 for v in s["us"].values()) and 0 <= s["state"] < 270
    assert out["scenarios"][1]["buildings_on_fire"] == 626


def test_bench_decision_rejects_bad_fractions(capsys):
    assert cli.main(["bench", "decision", "--synthetic", "--fires", "0,2"]) == 2
    assert "--fires" in capsys.readouterr().err
