"""`firebrigade evaluate --json` prints exactly one object of the documented shape."""

from __future__ import annotations

import json

from agent.decision.qtable import QTable
from agent.decision.strategies import STRATEGY_NAMES
from tools import cli, evaluation


def test_evaluate_json_shape(tmp_path, capsys):
    table = QTable.zeros()
    table.values[:, 1] = 1.0  # greedy: nearest to civilian everywhere
    path = tmp_path / "q.npz"
    table.save(path)
    code = cli.main(["evaluate", "--qtable", str(path), "--scenarios", "heldout-3fires", "paper-4fires",
                     "--seeds", "2", "--json", "--quiet"])
    assert code == 0
    out = capsys.readouterr().out
    data = json.loads(out)
    assert list(data) == ["results"]
    rows = data["results"]
    assert {r["strategy"] for r in rows} == {"qtable", *STRATEGY_NAMES}
    assert {r["scenario"] for r in rows} == {"heldout-3fires", "paper-4fires"}
    assert len(rows) == 2 * (1 + len(STRATEGY_NAMES))
    for r in rows:
        assert set(r) == {"scenario", "strategy", "mean", "ci95", "n"}
        assert r["n"] == 2
        lo, hi = r["ci95"]
        assert lo <= r["mean"] <= hi
    # A table that always picks the civilian's fire plays exactly like that fixed strategy.
    by = {(r["scenario"], r["strategy"]): r["mean"] for r in rows}
    for sc in ("heldout-3fires", "paper-4fires"):
        assert by[sc, "qtable"] == by[sc, "extinguish_nearest_to_civilian"]


def test_unknown_scenario_and_bad_table_are_clear_errors(tmp_path, capsys):
    assert cli.main(["evaluate", "--no-qtable", "--scenarios", "nowhere", "--quiet"]) == 2
    assert "nowhere" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a table")
    assert cli.main(["evaluate", "--qtable", str(bad), "--quiet"]) == 2
    assert "bad.npz" in capsys.readouterr().err


def test_paper_scenarios_place_fires_near_and_far():
    for name, layout in evaluation.LAYOUTS.items():
        fam = evaluation.scenario_families()[f"heldout-{name}"]
        for case in evaluation.make_cases(fam, 3):
            city, sc = case.city, case.placement
            assert len(sc.civilians) == 1 and len(sc.fires) == layout.near + layout.far
            xy = city.building_xy
            civ = xy[city.building_index(sc.civilians[0])]
            d = sorted(float(((xy[city.building_index(f)] - civ) ** 2).sum() ** 0.5) for f in sc.fires)
            assert d[layout.near - 1] < 0.5 * d[-1], "near fires must be much closer than the far one"


def test_one_case_has_no_interval_and_a_tie_names_no_winner(capsys):
    """A single case prints its score with "1 case, no interval" rather than a [x, x] interval."""
    assert cli.main(["evaluate", "--no-qtable", "--scenarios", "test-3fires", "--strategies", "adf", "random",
                     "--seeds", "1"]) == 0
    captured = capsys.readouterr()
    assert "(1 case, no interval)" in captured.out and "[" not in captured.out.split("|---|")[-1]
    # Both strategies put the test map's fires out alike: the progress line says so instead of naming a "best".
    assert "all 2 strategies tie at 1.993" in captured.err and "best" not in captured.err


def test_interval_cell():
    assert evaluation.interval_cell(evaluation.mean_ci95([1.0])) == "1.000 (1 case, no interval)"
    assert evaluation.interval_cell(evaluation.mean_ci95([1.0, 3.0]), signed=True).startswith("+2.000 [")


def test_score_bars_never_draw_an_interval_below_zero(tmp_path, monkeypatch):
    import matplotlib.axes

    seen = {}
    real = matplotlib.axes.Axes.bar

    def bar(self, x, height, *a, yerr=None, **k):
        seen["low"] = [h - e for h, e in zip(height, yerr[0], strict=True)]
        return real(self, x, height, *a, yerr=yerr, **k)

    monkeypatch.setattr(matplotlib.axes.Axes, "bar", bar)
    from tools import plots

    plots.score_bars(tmp_path / "s.png", "x", [("adf", 0.4, -0.2, 1.0), ("random", 1.0, 0.5, 1.5)])
    assert seen["low"] == [0.0, 0.5]
