"""`firebrigade fidelity episodes`: figures of both worlds per checkpoint, ranges, saved kernel results."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tools import fidelity as fd
from tools.cli import main

DATA = Path(__file__).parent / "kernel" / "data"


def series(values: dict[str, list[float]]) -> fd.Series:
    return fd.Series(**{m: np.asarray(values[m], dtype=np.float64) for m in fd.METRICS})


def test_kernel_figures_from_the_recorded_fire_era_game_log() -> None:
    s = fd.kernel_series(DATA / "test-fire-era-300.log.xz")
    logged = json.loads((DATA / "test-fire-era-300.scores.json").read_text())["scores"]
    assert s.steps == 300 == len(logged)
    assert np.all(np.diff(s.extinguish) >= 0) and np.all(np.diff(s.water) >= 0)  # cumulative
    assert s.water[-1] == 3000 * s.extinguish[-1]  # every command poured a full 3000, none were refused
    assert np.all(np.diff(s.burnt_out) >= 0) and s.burnt_out[-1] > 0
    assert 0 < s.sqrt_b[-1] < s.sqrt_b[0] <= 1


def test_ranges_and_which_kernel_values_fall_inside() -> None:
    steps = 300
    sims = [series({"sqrt_b": [0.5 + 0.01 * k] * steps, "burnt_out": [k] * steps, "on_fire": [1] * steps,
                    "extinguish": [0] * steps, "water": [0] * steps}) for k in range(11)]
    kernel = [series({"sqrt_b": [0.52] * steps, "burnt_out": [3] * steps, "on_fire": [1] * steps,
                      "extinguish": [0] * steps, "water": [0] * steps}),
              series({"sqrt_b": [0.9] * steps, "burnt_out": [3] * steps, "on_fire": [1] * steps,
                      "extinguish": [0] * steps, "water": [0] * steps})]
    report = fd.report_json(sims, kernel, steps, {"map": "m"}, [1, 2])
    last = report["checkpoints"][-1]
    assert last["step"] == 300 and last["sqrt_b"]["sim_range"] == pytest.approx([0.51, 0.59])
    assert last["sqrt_b"]["inside"] == [True, False] and last["burnt_out"]["inside"] == [True, True]
    assert report["final_inside"]["count"] == 1 and report["final_inside"]["of"] == 2
    assert report["sim"]["final"]["burnt_out"] == list(range(11))
    assert report["kernel"]["final"]["sqrt_b"] == [0.52, 0.9]
    # Saved kernel runs come back with the same checkpoint figures.
    runs, seeds = fd.kernel_runs_from_json(json.loads(json.dumps(report)), "saved.json")
    assert seeds == [1, 2] and [r.checkpoints() for r in runs] == report["kernel"]["runs"]
    assert [r.at(300)["sqrt_b"] for r in runs] == [0.52, 0.9]


def test_a_file_without_kernel_runs_is_one_clear_error(tmp_path, capsys, maps_dir) -> None:
    bad = tmp_path / "x.json"
    bad.write_text('{"sim": {}}')
    code = main(["fidelity", "episodes", "--map", str(maps_dir / "test"), "--strategy", "adf", "--seeds", "1",
                 "--kernel-results", str(bad)])
    err = capsys.readouterr().err
    assert code != 0 and "not a fidelity --json result with kernel runs" in err and "Traceback" not in err


def test_sim_lite_side_end_to_end_with_saved_kernel_results(tmp_path, capsys, maps_dir) -> None:
    """sim_lite on the test map's fire scenario, against kernel runs read back from a file."""
    first = tmp_path / "first.json"
    code = main(["fidelity", "episodes", "--map", str(maps_dir / "test"), "--strategy", "extinguish_nearest_to_me",
                 "--seeds", "2", "--steps", "30", "--json", "--json-file", str(first)])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert [c["step"] for c in out["checkpoints"]] == [25]
    assert len(out["sim"]["final"]["sqrt_b"]) == 2 and out["kernel"]["final"]["sqrt_b"] == []
    # Pretend seed 0's run happened twice on the kernel: against seed 0 alone (a range of one value) both lie
    # inside it.
    run0 = out["sim"]["runs"][0]
    out["kernel"] = {"seeds": [1, 2], "runs": [run0, run0]}
    saved = tmp_path / "kernel.json"
    saved.write_text(json.dumps(out))
    code = main(["fidelity", "episodes", "--map", str(maps_dir / "test"), "--strategy", "extinguish_nearest_to_me",
                 "--seeds", "1", "--steps", "30", "--kernel-results", str(saved)])
    text = capsys.readouterr().out
    assert code == 0 and "| 25 |" in text and "kernel seeds [1, 2]" in text
    assert "both inside sim_lite's range in 2 of 2 kernel runs" in text


class _FakeKernel:
    """Stands in for `tools.kernel.launch`: records the calls, each run's game log is the recorded one."""

    def __init__(self) -> None:
        self.calls: list[dict] = []
        self.policies: list = []  # what each run's brigades were given to play (`_fake_live`)
        self.port = 40010

    def __call__(self, rcrs_home, map_dir, **kwargs):  # noqa: ANN001, ANN204
        self.calls.append(kwargs)
        return self

    def __enter__(self):  # noqa: ANN204
        return self

    def __exit__(self, *exc) -> None:  # noqa: ANN002
        return None

    def wait(self, timeout: float):  # noqa: ANN201
        from types import SimpleNamespace

        return SimpleNamespace(game_log=str(DATA / "test-fire-era-300.log.xz"))


def test_live_kernel_runs_one_per_seed_and_a_lost_run_is_played_again(monkeypatch, tmp_path, capsys,
                                                                      maps_dir) -> None:
    from types import SimpleNamespace

    from agent import client
    from tools import kernel

    fake = _FakeKernel()
    outcomes = iter([1, 0, 0])  # the first run's brigades end badly (exit code 1), then all is well

    teams = []

    def brigades(host, port, n, policy, **kwargs):  # noqa: ANN001, ANN202
        teams.append(kwargs.get("team_mode"))
        return SimpleNamespace(connected=4, exit_code=next(outcomes), reason="reset (send failed)")

    monkeypatch.setattr(kernel, "launch", fake)
    monkeypatch.setattr(client, "run_brigades_sync", brigades)
    home = tmp_path / "rcrs"
    home.mkdir()
    code = main(["fidelity", "episodes", "--map", str(maps_dir / "test"), "--strategy", "adf", "--seeds", "1",
                 "--steps", "30", "--rcrs-home", str(home), "--kernel-seeds", "3-4", "--run-dir", str(tmp_path),
                 "--json"])
    assert code == 0
    out = json.loads(capsys.readouterr().out)
    assert [c["seed"] for c in fake.calls] == [3, 3, 4]
    assert [Path(c["run_dir"]).name for c in fake.calls] == ["seed3", "seed3-try2", "seed4"]
    assert all(c["profile"] == "fire-era" and c["timesteps"] == 30 for c in fake.calls)
    recorded = fd.kernel_series(DATA / "test-fire-era-300.log.xz")
    assert out["kernel"]["seeds"] == [3, 4]
    assert out["kernel"]["final"]["sqrt_b"] == [recorded.at(30)["sqrt_b"]] * 2
    # the kernel's team is sim_lite's by default: one shared belief and board ('radio' on request)
    assert teams == ["shared"] * 3 and out["kernel_team"] == "shared"
    outcomes = iter([0])
    fake.calls.clear()
    assert main(["fidelity", "episodes", "--map", str(maps_dir / "test"), "--strategy", "adf", "--seeds", "1",
                 "--steps", "30", "--rcrs-home", str(home), "--kernel-seeds", "3", "--run-dir", str(tmp_path / "r"),
                 "--team", "radio", "--json"]) == 0
    assert teams[-1] == "radio" and json.loads(capsys.readouterr().out)["kernel_team"] == "radio"


def test_sim_lite_draws_floors_and_codes_per_seed_as_the_kernels_gis(maps_dir) -> None:
    test = maps_dir / "test"
    fixed = fd.sim_env(test, None, "fire-era", 10)
    a, b, a2 = (fd.sim_env(test, None, "fire-era", 10, gis_seed=s).city for s in (0, 1, 0))
    assert set(fixed.city.floors.tolist()) == {1}  # the GML's
    assert np.array_equal(a.floors, a2.floors) and np.array_equal(a.code, a2.code)  # reproducible
    assert not np.array_equal(a.floors, b.floors)
    assert set(a.floors.tolist()) | set(b.floors.tolist()) == {1, 2, 3}  # gis.cfg: floors 1-3


def _fake_live(monkeypatch, tmp_path) -> tuple[_FakeKernel, Path]:  # noqa: ANN001 - pytest fixtures
    """Kernel runs that all end well (each game log the recorded one), and an rcrs-server folder to name."""
    from types import SimpleNamespace

    from agent import client
    from tools import kernel

    fake = _FakeKernel()
    monkeypatch.setattr(kernel, "launch", fake)

    def brigades(host, port, n, policy, **kwargs):  # noqa: ANN001, ANN202
        fake.policies.append(policy)
        return SimpleNamespace(connected=4, exit_code=0, reason="shutdown")

    monkeypatch.setattr(client, "run_brigades_sync", brigades)
    home = tmp_path / "rcrs"
    home.mkdir()
    return fake, home


def test_repeats_play_each_kernel_seed_again_and_report_the_spread(monkeypatch, tmp_path, capsys, maps_dir) -> None:
    fake, home = _fake_live(monkeypatch, tmp_path)
    assert main(["fidelity", "episodes", "--map", str(maps_dir / "test"), "--strategy", "adf", "--seeds", "1",
                 "--steps", "30", "--rcrs-home", str(home), "--kernel-seeds", "3-4", "--repeats", "2",
                 "--run-dir", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [c["seed"] for c in fake.calls] == [3, 3, 4, 4]
    assert [Path(c["run_dir"]).name for c in fake.calls] == ["seed3-repeat1", "seed3-repeat2", "seed4-repeat1",
                                                             "seed4-repeat2"]
    assert out["kernel"]["seeds"] == [3, 3, 4, 4] and out["final_inside"]["of"] == 4
    spread = out["kernel"]["sqrt_b_spread"]
    # every run replays the same recorded log: no spread within a seed nor between seeds
    assert spread["within_seed_sd"] == 0.0 and spread["between_seed_sd"] == 0.0
    assert spread["seeds"] == 2 and spread["runs"] == 4
    assert main(["fidelity", "episodes", "--map", str(maps_dir / "test"), "--strategy", "adf", "--repeats", "2"]) == 2
    assert "--repeats plays the kernel runs again: it needs --rcrs-home" in capsys.readouterr().err


def test_rest_plays_no_fire_fighting_in_both_worlds(monkeypatch, tmp_path, capsys, maps_dir) -> None:
    """`--strategy rest` compares the fire models alone: the kernel's brigades are sent the do-nothing
    baseline and sim_lite's never spray."""
    fake, home = _fake_live(monkeypatch, tmp_path)
    assert main(["fidelity", "episodes", "--map", str(maps_dir / "test"), "--strategy", "rest", "--seeds", "2",
                 "--steps", "30", "--rcrs-home", str(home), "--kernel-seeds", "3", "--run-dir", str(tmp_path),
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["player"] == "rest" and len(fake.calls) == 1
    assert len(fake.policies) == 1 and getattr(fake.policies[0], "rests", False) is True
    for row in out["checkpoints"]:
        assert row["extinguish"]["sim_range"] == [0, 0] and row["water"]["sim_range"] == [0, 0]
    assert [row["step"] for row in out["checkpoints"]] == [25]  # 30 steps: the first checkpoint only
    assert main(["fidelity", "episodes", "--map", str(maps_dir / "test"), "--strategy", "sleep", "--seeds", "1",
                 "--kernel-results", str(tmp_path / "none.json")]) == 2
    assert "unknown strategy 'sleep'" in capsys.readouterr().err


def test_the_mean_difference_weighs_each_kernel_seed_by_its_repeats_mean() -> None:
    sim = [fd.Series.of([{m: 0.5 if m == "sqrt_b" else 0.0 for m in fd.METRICS}])]

    def run(b: float) -> fd.Series:
        return fd.Series.of([{m: b if m == "sqrt_b" else 0.0 for m in fd.METRICS}])

    # seed 1 twice at 0.9 and 0.7 (mean 0.8), seed 2 once at 0.6: seeds weigh alike, runs do not
    report = fd.report_json(sim, [run(0.9), run(0.7), run(0.6)], 1, {}, [1, 1, 2])
    assert report["final_inside"]["mean_sqrt_b_difference"] == pytest.approx((0.8 + 0.6) / 2 - 0.5)
    assert report["kernel"]["sqrt_b_spread"]["within_seed_sd"] == pytest.approx(np.std([0.9, 0.7], ddof=1))


def test_sim_lite_plays_the_buildings_a_kernel_run_drew(maps_dir) -> None:
    """The game log's initial world gives the floors and codes the kernel's GIS drew; sim_lite plays them."""
    from sim_lite.gml import MapError, with_floors_and_codes

    series_, drawn, _ = fd.kernel_run(DATA / "test-fire-era-300.log.xz")
    assert series_.steps == 300
    test = maps_dir / "test"
    env = fd.sim_env(test, None, "fire-era", 10, gis_seed=3, buildings=drawn)
    city = env.city
    assert set(drawn.floors) == set(city.building_ids.tolist())
    assert [drawn.floors[b] for b in city.building_ids.tolist()] == city.floors.tolist()
    assert [drawn.codes[b] for b in city.building_ids.tolist()] == city.code.tolist()
    assert len(set(city.floors.tolist())) > 1  # the kernel drew them (the GML has one floor everywhere)
    own = fd.sim_env(test, None, "fire-era", 10, gis_seed=3).city
    assert not np.array_equal(own.floors, city.floors)  # not sim_lite's own draw for that seed
    # Saved and read back, they are the same buildings.
    back = fd.KernelBuildings.from_json(json.loads(json.dumps(drawn.to_json())), "saved")
    assert back.floors == drawn.floors and back.codes == drawn.codes
    # Another map's buildings are one clear error naming where they came from.
    foreign = fd.KernelBuildings({1: 2}, {1: 0}, "run-x/rescue.log.xz")
    with pytest.raises(MapError, match="run-x/rescue.log.xz: its buildings are not this map's"):
        with_floors_and_codes(city, foreign.floors, foreign.codes, foreign.source)


def test_kernel_buildings_from_live_runs_are_saved_and_replayed(monkeypatch, tmp_path, capsys, maps_dir) -> None:
    _, home = _fake_live(monkeypatch, tmp_path)
    saved = tmp_path / "k.json"
    test = str(maps_dir / "test")
    assert main(["fidelity", "episodes", "--map", test, "--strategy", "adf", "--seeds", "2", "--steps", "30",
                 "--rcrs-home", str(home), "--kernel-seeds", "1", "--run-dir", str(tmp_path / "r"),
                 "--kernel-buildings", "--json", "--json-file", str(saved)]) == 0
    live = json.loads(capsys.readouterr().out)
    _, drawn, _ = fd.kernel_run(DATA / "test-fire-era-300.log.xz")
    assert live["kernel"]["buildings"] == [drawn.to_json()] and live["buildings"].startswith("the kernel runs'")
    # Read back from the file, sim_lite plays the same buildings and so the same episodes.
    assert main(["fidelity", "episodes", "--map", test, "--strategy", "adf", "--seeds", "2", "--steps", "30",
                 "--kernel-results", str(saved), "--kernel-buildings", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["sim"]["runs"] == live["sim"]["runs"]
    # A file saved without buildings cannot replay them: one clear error.
    del live["kernel"]["buildings"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(live))
    code = main(["fidelity", "episodes", "--map", test, "--strategy", "adf", "--seeds", "1", "--steps", "30",
                 "--kernel-results", str(old), "--kernel-buildings"])
    err = capsys.readouterr().err
    assert code != 0 and "holds no kernel buildings" in err and "Traceback" not in err
    code = main(["fidelity", "episodes", "--map", test, "--strategy", "adf", "--seeds", "1", "--kernel-buildings"])
    assert code != 0 and "give --rcrs-home or --kernel-results" in capsys.readouterr().err


def test_kernel_run_reads_the_random_fires_its_ignition_simulator_started(maps_dir) -> None:
    """The game log's IGNITION flags are the kernel seed's random ignitions; sim_lite replays them at their steps."""
    from agent.decision.strategies import make_strategy
    from sim_lite.env import run_episode

    _, drawn, fires = fd.kernel_run(DATA / "test-fire-era-300.log.xz")
    assert len(fires.flags) == 12 and fires.flags[:2] == ((48, 905), (56, 958)) and fires.gas_heating == {}
    assert [t for t, _ in fires.flags] == sorted(t for t, _ in fires.flags)
    test = maps_dir / "test"
    lit = {}
    for name, ignitions in (("replayed", fires), ("drawn", None)):
        env = fd.sim_env(test, None, "fire-era", 60, buildings=drawn, ignitions=ignitions)
        at = env.city.building_ids.tolist().index(958)
        seen: list[int] = []
        run_episode(env, make_strategy("adf", rng=np.random.default_rng(0)), seed=0,
                    on_step=lambda view, info, env=env, at=at, seen=seen: seen.append(int(env._fier[at])))
        lit[name] = next((t for t, f in enumerate(seen, 1) if f), None)
    assert lit == {"replayed": 57, "drawn": None}  # flagged at 56, it burns from 57; sim_lite's own draw spares it
    back = fd.KernelIgnitions.from_json(json.loads(json.dumps(fires.to_json())), "saved")
    assert back.flags == fires.flags and back.gas_heating == fires.gas_heating
    with pytest.raises(fd.FidelityError, match="saved: kernel ignitions are not"):
        fd.KernelIgnitions.from_json({"flags": [[1]]}, "saved")
    two_runs = {"kernel": {"runs": [{}, {}], "ignitions": [fires.to_json()]}}
    with pytest.raises(fd.FidelityError, match="f.json: kernel ignitions must be one entry per kernel run"):
        fd.kernel_ignitions_from_json(two_runs, "f.json")
    assert fd.kernel_ignitions_from_json({"kernel": {"runs": []}}, "f.json") is None
    with pytest.raises(fd.FidelityError, match="run-y/rescue.log.xz: its ignitions are not this map's"):
        fd.KernelIgnitions(((3, 1),), {}, "run-y/rescue.log.xz").ignite_at(env.city)


def test_a_gas_station_blast_is_left_to_sim_lite_and_the_random_fires_are_replayed(maps_dir) -> None:
    """A blast the kernel raised the step after a gas station first heated is not a random ignition: sim_lite's
    own gas stations explode when its fires reach them. A random flag in the same step stays."""
    from sim_lite.city import GAS_STATION
    from sim_lite.ignition import Ignition, IgnitionParams

    with fd.temp_workdir() as work:
        sakae = maps_dir / "sakae-fire-era"
        city = fd.sim_env(sakae, fd.kernel_scenario_file(sakae, None, Path(work)), "fire-era", 10).city
    ids = city.building_ids.tolist()
    gas = int(np.flatnonzero(city.building_urn == GAS_STATION)[0])
    heating = np.zeros(city.n_buildings, dtype=np.int64)
    heating[gas] = 1
    blast = Ignition(city, IgnitionParams(), np.random.default_rng(0)).flags(151, heating).tolist()
    other = next(i for i in range(len(ids)) if i not in blast)
    flags = ((12, ids[other]),) + tuple((151, ids[b]) for b in blast) + ((151, ids[other + 1]),)
    lit = fd.KernelIgnitions(flags, {ids[gas]: 150}).ignite_at(city)
    assert len(blast) > 1 and gas in blast and other + 1 not in blast
    assert lit == {13: [other], 152: [other + 1]}  # flagged at t: lit just before t + 1
    # The same flags without that gas station heating first are random ignitions, all replayed.
    assert fd.KernelIgnitions(flags, {}).ignite_at(city)[152] == sorted(blast + [other + 1])


def test_kernel_ignitions_from_live_runs_are_saved_and_replayed(monkeypatch, tmp_path, capsys, maps_dir) -> None:
    _, home = _fake_live(monkeypatch, tmp_path)
    saved = tmp_path / "k.json"
    test = str(maps_dir / "test")
    args = ["fidelity", "episodes", "--map", test, "--strategy", "adf", "--seeds", "2", "--steps", "60"]
    assert main([*args, "--rcrs-home", str(home), "--kernel-seeds", "1", "--run-dir", str(tmp_path / "r"),
                 "--kernel-buildings", "--kernel-ignitions", "--json", "--json-file", str(saved)]) == 0
    live = json.loads(capsys.readouterr().out)
    _, _, fires = fd.kernel_run(DATA / "test-fire-era-300.log.xz")
    assert live["kernel"]["ignitions"] == [fires.to_json()] and live["ignitions"].startswith("the kernel runs'")
    # Read back from the file, sim_lite plays the same fires and so the same episodes; drawn fires differ.
    assert main([*args, "--kernel-results", str(saved), "--kernel-buildings", "--kernel-ignitions", "--json"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["sim"]["runs"] == live["sim"]["runs"]
    assert main([*args, "--kernel-results", str(saved), "--kernel-buildings", "--json"]) == 0
    drawn = json.loads(capsys.readouterr().out)
    assert drawn["sim"]["runs"] != live["sim"]["runs"] and drawn["ignitions"].startswith("random ignitions drawn")
    # A file saved without ignitions cannot replay them: one clear error; nor can no kernel runs at all.
    del live["kernel"]["ignitions"]
    old = tmp_path / "old.json"
    old.write_text(json.dumps(live))
    code = main([*args, "--kernel-results", str(old), "--kernel-ignitions"])
    err = capsys.readouterr().err
    assert code != 0 and "holds no kernel ignitions for --kernel-ignitions" in err and "Traceback" not in err
    assert main([*args, "--kernel-ignitions"]) != 0
    assert "--kernel-ignitions plays the kernel runs' random ignitions: give --rcrs-home" in capsys.readouterr().err


def test_kernel_world_plays_the_kernel_seeds_buildings_fires_and_burn_noise(monkeypatch, tmp_path, capsys,
                                                                             maps_dir) -> None:
    """--kernel-world is the three together; the burn noise is that of the kernel run's random.seed."""
    _, home = _fake_live(monkeypatch, tmp_path)
    saved = tmp_path / "k.json"
    args = ["fidelity", "episodes", "--map", str(maps_dir / "test"), "--strategy", "adf", "--seeds", "2",
            "--steps", "60"]
    assert main([*args, "--rcrs-home", str(home), "--kernel-seeds", "3", "--run-dir", str(tmp_path / "r"),
                 "--kernel-world", "--json", "--json-file", str(saved)]) == 0
    world = json.loads(capsys.readouterr().out)
    assert world["buildings"].startswith("the kernel runs'") and world["ignitions"].startswith("the kernel runs'")
    assert world["burn_noise"].startswith("the kernel's stream") and world["kernel"]["seeds"] == [3]
    # Each kernel run is also judged against the sim_lite seeds of its own world.
    (row,) = world["by_kernel_seed"]
    lo, hi = row["sim_range"]
    kb = world["kernel"]["final"]["sqrt_b"][0]
    assert row["seed"] == 3 and row["sim_seeds"] == 2 and row["kernel_sqrt_b"] == [kb]
    assert row["sim_mean"] == pytest.approx(np.mean(world["sim"]["final"]["sqrt_b"]))
    assert row["mean_sqrt_b_difference"] == pytest.approx(kb - row["sim_mean"])
    assert row["inside"][0] == (lo <= kb <= hi and row["sim_burnt_out_range"][0] <= row["kernel_burnt_out"][0]
                                <= row["sim_burnt_out_range"][1])
    assert world["final_inside"]["same_world"] == {"count": int(row["inside"][0]), "of": 1}
    assert main([*args, "--kernel-results", str(saved), "--kernel-buildings", "--kernel-ignitions",
                 "--kernel-burn-noise", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["sim"]["runs"] == world["sim"]["runs"]
    assert main([*args, "--kernel-results", str(saved), "--kernel-buildings", "--kernel-ignitions", "--json"]) == 0
    own_noise = json.loads(capsys.readouterr().out)
    assert own_noise["sim"]["runs"] != world["sim"]["runs"] and own_noise["burn_noise"] == "sim_lite's own draws"
    assert main([*args, "--kernel-results", str(saved), "--json"]) == 0
    assert "by_kernel_seed" not in json.loads(capsys.readouterr().out)  # drawn worlds: nothing to pair
    # The noise follows the seed: the same saved runs relabelled as seed 4 burn differently.
    relabelled = json.loads(saved.read_text())
    relabelled["kernel"]["seeds"] = [4]
    other = tmp_path / "seed4.json"
    other.write_text(json.dumps(relabelled))
    assert main([*args, "--kernel-results", str(other), "--kernel-world", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["sim"]["runs"] != world["sim"]["runs"]
    assert main([*args, "--kernel-results", str(saved), "--kernel-world", "--fixed-buildings"]) != 0
    assert "cannot keep the GML's" in capsys.readouterr().err
    assert main([*args, "--kernel-burn-noise"]) != 0
    assert "--kernel-burn-noise plays the kernel runs' burn noise: give --rcrs-home" in capsys.readouterr().err
