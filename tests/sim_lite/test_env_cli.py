"""`firebrigade sim run` and `firebrigade bench sim` end to end (small runs)."""

from __future__ import annotations

import json

import pytest

from tools.cli import main


def test_sim_run_json_and_picture(maps_dir, tmp_path, capsys) -> None:
    png = tmp_path / "end.png"
    code = main(["sim", "run", "--map", str(maps_dir / "test"), "--strategy", "adf", "--ignite", "953,940",
                 "--brigades", "2", "--steps", "60", "--png", str(png), "--every", "30", "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert out["strategy"] == "adf" and out["brigades"] == 2 and out["steps"] <= 60
    assert out["profile"] == "paper" and out["perception"] == "los"  # the defaults
    assert {"legacy", "rsl21", "score", "reward_sum", "reward_parts", "fieryness_counts"} <= set(out)
    assert sum(out["fieryness_counts"]) == 37 and out["extinguish_accepted"] > 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "end_t030.png").is_file()


def test_sim_run_human_output(maps_dir, capsys) -> None:
    assert main(["sim", "run", "--map", str(maps_dir / "test"), "--strategy", "extinguish_easiest",
                 "--ignite", "254", "--steps", "30"]) == 0
    text = capsys.readouterr().out
    assert "legacy score" in text and "RSL21 score" in text
    assert "buildings by fieryness: unburnt (0) " in text and "burnt out (8) " in text


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--map", "no-such-map", "--strategy", "adf"], "not a map directory nor a known map name"),
        (["--strategy", "nope"], "unknown strategy"),
        (["--strategy", "adf", "--ignite", "12345678"], "not a building"),
        (["--qtable", "missing.json"], "Q-table"),
        (["--strategy", "adf", "--every", "5"], "--every"),
    ],
)
def test_sim_run_bad_input_is_one_line(maps_dir, capsys, argv, message) -> None:
    if "--map" not in argv:
        argv = ["--map", str(maps_dir / "test"), *argv]
    assert main(["sim", "run", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1


def test_bench_sim_json(maps_dir, capsys) -> None:
    assert main(["bench", "sim", "--maps", str(maps_dir), "--steps", "20", "--repeat", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    t = out["targets"]
    assert {"sakae_free_burn_s", "test_episode_s", "sakae_speedup_vs_java", "test_episode_speedup_vs_kernel"} <= set(t)
    ep = out["test_episode_2_brigades"]
    assert ep["total_s"] >= ep["fire_s"] > 0 and ep["choose_calls"] > 0
    los = out["test_episode_2_brigades_los"]  # the same episode with line-of-sight perception, beside it
    assert los["total_s"] >= los["fire_s"] > 0
    assert los["total_median_s"] >= los["total_s"] and ep["total_median_s"] >= ep["total_s"]  # best <= median
    assert t["test_episode_los_vs_omniscient"] == pytest.approx(los["total_s"] / ep["total_s"])
    assert t["test_episode_los_cpu_vs_omniscient"] == pytest.approx(los["cpu_s"] / ep["cpu_s"]) and los["cpu_s"] > 0


def test_sim_run_plays_a_table_in_its_own_world_and_warns_when_told_another(maps_dir, capsys, caplog) -> None:
    import json

    argv = ["sim", "run", "--map", str(maps_dir / "test"), "--steps", "20", "--json"]
    with caplog.at_level("WARNING"):
        assert main(argv) == 0  # the shipped table, trained in the kernel's fire-era world
    assert json.loads(capsys.readouterr().out)["profile"] == "fire-era"
    assert "trained in profile" not in caplog.text
    with caplog.at_level("WARNING"):
        assert main([*argv, "--profile", "paper"]) == 0
    assert json.loads(capsys.readouterr().out)["profile"] == "paper"
    assert "trained in profile 'fire-era' but is played in 'paper'" in caplog.text
    assert main([*argv, "--strategy", "adf"]) == 0  # a fixed rule: sim_lite's default world
    assert json.loads(capsys.readouterr().out)["profile"] == "paper"
