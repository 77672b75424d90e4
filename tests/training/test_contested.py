"""The contested-city benchmark: case drawing (splits, placements), episodes, the headroom tools and the CLI."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from agent.decision.actions import NEAREST_TO_CIVILIAN
from agent.decision.features import NUM_STATES
from agent.decision.strategies import make_strategy
from sim_lite import benchmarks
from sim_lite.city import BUILDING
from tools import contested
from tools.cli import main

# Short episodes keep the tests fast; the placement rules are those of the real families.
SHORT_CITY = dataclasses.replace(benchmarks.RETIRED["contested-city"], steps=60, blocks=((3, 3),))


def _digest(case: benchmarks.ContestedCase) -> tuple:
    return (case.seed, case.civilians, case.brigade_roads, tuple(sorted(case.ignite_at.items())),
            case.city.building_xy.round(3).tobytes())


def test_cases_are_reproducible_and_the_splits_disjoint():
    a = benchmarks.make_cases(SHORT_CITY, "tuning", 3)
    b = benchmarks.make_cases(SHORT_CITY, "tuning", 3)
    held = benchmarks.make_cases(SHORT_CITY, "heldout", 3)
    assert [_digest(c) for c in a] == [_digest(c) for c in b]
    assert not {_digest(c) for c in a} & {_digest(c) for c in held}
    assert [c.index for c in benchmarks.make_cases(SHORT_CITY, "heldout", 2, first=5)] == [5, 6]
    assert _digest(benchmarks.make_cases(SHORT_CITY, "heldout", 1, first=2)[0]) == _digest(held[2])


def test_a_case_has_spread_civilians_staged_waves_and_random_ignitions():
    fam = SHORT_CITY
    for case in benchmarks.make_cases(fam, "tuning", 4):
        city = case.city
        assert fam.civilians[0] <= len(case.civilians) <= fam.civilians[1]
        assert len(set(case.civilians)) == len(case.civilians)
        assert all(city.building_urn[c] == BUILDING for c in case.civilians)
        fires = [b for v in case.ignite_at.values() for b in v]
        assert not set(fires) & set(case.civilians)
        assert len(set(fires)) == len(fires)
        assert set(case.ignite_at) <= {w * fam.wave_gap for w in range(fam.waves)}
        assert len(case.ignite_at) >= 2  # several waves: more fire arrives while the brigades fight
        assert len(case.brigade_roads) == fam.n_brigades
        assert case.random_lambda == pytest.approx(benchmarks.FIRE_ERA_LAMBDA_PER_BUILDING * city.n_buildings)
    head = benchmarks.make_cases(fam, "tuning", 1, profile="head")[0]
    assert head.random_lambda == 0.0


def test_bad_names_are_one_clear_error():
    with pytest.raises(ValueError, match="unknown contested family"):
        benchmarks.make_cases("nope", "tuning", 1)
    with pytest.raises(ValueError, match="unknown split"):
        benchmarks.make_cases(SHORT_CITY, "nope", 1)
    with pytest.raises(ValueError, match="needs the folder"):
        benchmarks.make_cases("contested-test", "tuning", 1)


def test_an_episode_is_deterministic_and_the_staged_fires_burn():
    case = benchmarks.make_cases(SHORT_CITY, "tuning", 1)[0]
    env = benchmarks.case_env(case)
    r1 = benchmarks.run_case(case, make_strategy("adf"), env)
    r2 = benchmarks.run_case(case, make_strategy("adf"), env)
    assert r1.legacy == r2.legacy and r1.fieryness_counts == r2.fieryness_counts
    assert r1.steps == SHORT_CITY.steps  # no early end: random ignitions may always come
    assert sum(r1.fieryness_counts[1:4]) + sum(r1.fieryness_counts[5:]) > 0  # something burnt
    assert r1.score["n_civilians"] == len(case.civilians)


def test_table_policy_is_what_its_qtable_plays():
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 4, NUM_STATES)
    table = contested.TablePolicy(actions).to_qtable(made_by="test")
    assert (table.greedy_actions() == actions).all()
    case = benchmarks.make_cases(SHORT_CITY, "tuning", 1)[0]
    env = benchmarks.case_env(case)
    a = benchmarks.run_case(case, contested.TablePolicy(actions), env).legacy
    b = benchmarks.run_case(case, contested.player("qtable", table, case), env).legacy
    assert a == b


def test_policy_search_never_ends_below_its_start():
    cases = benchmarks.make_cases(dataclasses.replace(SHORT_CITY, steps=40), "tuning", 2)
    start = contested.score_policy(contested.TablePolicy(np.full(NUM_STATES, NEAREST_TO_CIVILIAN)), cases).mean()
    actions, found, evaluations = contested.policy_search(cases, NEAREST_TO_CIVILIAN, max_states=2)
    assert found >= start - 1e-12
    assert evaluations >= 1
    assert contested.score_policy(contested.TablePolicy(actions), cases).mean() == pytest.approx(found)


def test_cli_json_has_results_and_paired_margins(maps_dir, capsys):
    rc = main(["evaluate", "--benchmark", "contested", "--families", "contested-test", "--seeds", "2",
               "--strategies", "extinguish_easiest", "adf", "--maps", str(maps_dir), "--json", "--quiet"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert {(r["scenario"], r["strategy"]) for r in out["results"]} == {
        ("contested-test", s) for s in ("qtable", "extinguish_easiest", "adf")}
    assert all(r["n"] == 2 and len(r["ci95"]) == 2 and "sqrt_b" in r for r in out["results"])
    assert {m["over"] for m in out["margins"]} == {"extinguish_easiest", "adf"}
    m = out["margins"][0]
    lo, hi = m["ci95"]
    assert lo <= m["mean"] <= hi and m["n"] == 2


def test_cli_rejects_an_unknown_family(capsys):
    assert main(["evaluate", "--benchmark", "contested", "--families", "nope", "--no-qtable"]) != 0
    err = capsys.readouterr().err
    assert "unknown family 'nope'" in err and "Traceback" not in err


def test_group_search_reports_an_out_of_sample_check():
    cases = benchmarks.make_cases(dataclasses.replace(SHORT_CITY, steps=30), "tuning", 2)
    groups = contested.feature_groups("distance_from_civilian")
    assert set(groups.tolist()) == {0, 1, 2}
    r = contested.group_search(cases[:1], cases[1:], NEAREST_TO_CIVILIAN, groups)
    assert r["fit_found"] >= r["fit_start"] - 1e-12
    assert len(r["group_actions"]) == 3 and r["n_fit"] == 1 and r["n_check"] == 1
    assert r["check_margin"]["mean"] == pytest.approx(r["check_found"] - r["check_start"])
    with pytest.raises(ValueError, match="unknown feature"):
        contested.feature_groups("nope")


def test_episode_consistent_sarsa_keeps_its_choice_for_the_episode():
    from agent.decision.qtable import QTable

    learner = contested.EpisodeConsistentSarsa(QTable.zeros(), 0.1, 0.9, 1.0, np.random.default_rng(3))
    first = [learner.select(7) for _ in range(20)]
    assert len(set(first)) == 1  # ε = 1 would draw a new random action every call without the episode memory
    seen = {first[0]}
    for _ in range(30):
        learner.decay_epsilon(1.0)
        seen.add(learner.select(7))
    assert len(seen) > 1  # a new episode draws again


def test_headroom_and_calibrate_commands(maps_dir, tmp_path, capsys):
    from agent.decision.qtable import QTable

    out = tmp_path / "searched.npz"
    assert main(["experiment", "contested-headroom", "--family", "contested-test", "--cases", "1",
                 "--max-states", "0", "--maps", str(maps_dir), "--save", str(out), "--json", "--quiet"]) == 0
    h = json.loads(capsys.readouterr().out)
    assert h["oracle"] >= h["best_rule_mean"] == pytest.approx(max(h["rule_means"].values()), abs=1e-6)
    # No state tried: the policy found is the constant start.
    assert h["search_mean"] == pytest.approx(h["rule_means"][h["search_start"]], abs=1e-6)
    assert (QTable.load(out).greedy_actions() == h["search_actions"]).all()
    # Paired against the best rule: the oracle never loses to it, and the unchanged start is the best paper action.
    assert h["oracle_margin"]["mean"] >= 0 and h["oracle_margin"]["n"] == 1
    assert h["search_margin"]["mean"] == pytest.approx(h["search_mean"] - h["best_rule_mean"], abs=1e-6)
    assert main(["experiment", "contested-calibrate", "--family", "contested-test", "--cases", "1",
                 "--brigades", "1", "--maps", str(maps_dir), "--json"]) == 0
    c = json.loads(capsys.readouterr().out)
    assert c["family"] == "contested-test" and [b["n"] for b in c["brigades"]] == [1]
    assert 0.0 <= c["brigades"][0]["sqrt_b"] <= 1.0


def test_train_and_select_keeps_the_best_seed_on_tuning_cases():
    from agent.decision.qtable import QTable

    fam = dataclasses.replace(SHORT_CITY, steps=30)
    start = QTable.zeros(default_action=0)
    best, runs = contested.train_and_select(start, fam, [0, 1], episodes=2, training_cases=1, tuning_cases=1)
    assert [r.seed for r in runs] == [0, 1]
    assert best.tuning_mean == max(r.tuning_mean for r in runs)
    assert (start.values == 0).all()  # the start table is copied, not trained in place
    assert best.table.visits.sum() > 0
    p = best.table.provenance
    assert p["family"] == fam.name and p["seed"] == best.seed and set(p["selected_over_seeds"]) == {"0", "1"}


def test_perception_is_the_whole_world_unless_line_of_sight_is_asked():
    case = benchmarks.make_cases(SHORT_CITY, "tuning", 1)[0]
    assert benchmarks.case_env(case).perception == "omniscient"  # the README's figures
    los = benchmarks.make_cases(SHORT_CITY, "tuning", 1, perception="los")[0]
    assert benchmarks.case_env(los).perception == "los"


def test_the_town_family_is_a_larger_city_with_more_civilians_than_the_city_family():
    town = benchmarks.make_cases("contested-town", "tuning", 2)
    city = benchmarks.make_cases("contested-city", "tuning", 2)
    fam = benchmarks.RETIRED["contested-town"]
    for case in town:
        assert case.city.n_buildings >= 150  # a 5 × 5 block grid or larger: many buildings share the outcome
        assert fam.civilians[0] <= len(case.civilians) <= fam.civilians[1]
        assert len(case.brigade_roads) == fam.n_brigades
    assert min(c.city.n_buildings for c in town) > max(c.city.n_buildings for c in city)


def test_contested_train_from_an_empty_table_keeps_its_reading_and_default(tmp_path, capsys):
    from agent.decision.qtable import QTable

    out = tmp_path / "t.npz"
    assert main(["experiment", "contested-train", "--family", "contested-city", "--from", "zeros",
                 "--default-action", "extinguish_nearest_to_me", "--reward", "area-hp", "--seeds", "0",
                 "--episodes", "1", "--cases", "1", "--training-cases", "1", "--out", str(out), "--json",
                 "--quiet"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["selected_seed"] == 0
    table = QTable.load(out)
    assert table.reward == "area-hp" and table.actions[table.default_action] == "extinguish_nearest_to_me"
    assert table.visits.sum() > 0
    # The reading and default belong to a fresh table: asked of a saved one, they are one clear error.
    assert main(["experiment", "contested-train", "--from", str(out), "--reward", "paper-hp",
                 "--out", str(tmp_path / "u.npz")]) == 2
    assert "--from zeros only" in capsys.readouterr().err


def test_headroom_in_the_building_term(maps_dir, capsys):
    assert main(["experiment", "contested-headroom", "--family", "contested-test", "--cases", "1",
                 "--max-states", "0", "--metric", "sqrt_b", "--maps", str(maps_dir), "--json", "--quiet"]) == 0
    h = json.loads(capsys.readouterr().out)
    assert h["metric"] == "sqrt_b"
    case = benchmarks.make_cases("contested-test", "tuning", 1, maps_dir=maps_dir)[0]
    adf = benchmarks.building_term(benchmarks.run_case(case, make_strategy("adf")))
    assert h["rule_means"]["adf"] == pytest.approx(adf, abs=1e-6)
    assert all(0.0 <= v <= 1.0 for v in h["rule_means"].values())
    with pytest.raises(ValueError, match="unknown metric"):
        contested.case_metric(None, "rsl")


# ---------------------------------------------------------------------------------------------------------
# contested-kinds: a fixed city, two kinds of case that the civilian-distance feature tells apart.

KINDS = benchmarks.FAMILIES["contested-kinds"]


def _first_features(case: benchmarks.ContestedCase):
    """The decision features of the first step in which something burns (the staged fires lit at reset)."""
    from agent.decision.features import FeatureBins, analyse, features_of

    short = dataclasses.replace(case, steps=6)
    seen = []

    class Probe:
        name = "probe"

        def choose(self, view, me):
            f = features_of(analyse(view), FeatureBins.default())
            if f is not None and not seen:
                seen.append(f)
            return None

    benchmarks.run_case(short, Probe())
    return seen[0]


def test_kinds_cases_share_one_city_and_differ_only_in_the_template():
    cases = benchmarks.make_cases(KINDS, "tuning", 12)
    assert {c.situation for c in cases} == set(benchmarks.KINDS)
    assert len({id(c.city) for c in cases}) == 1  # one fixed city
    city = cases[0].city
    assert set(np.unique(city.floors)) == {1, 2} and (city.code == 0).all()  # all wood, 2-floor districts
    for c in cases:
        assert c.random_lambda == 0.0  # only the staged fires decide
        assert len(set(c.civilians)) == len(c.civilians) == 8
        fires = [b for v in c.ignite_at.values() for b in v]
        assert len(fires) == 2 and not set(fires) & set(c.civilians)
        assert c.ignite_at.get(0)  # the big fire is lit at reset
        big = c.ignite_at[0][0]
        assert city.floors[big] == 2 and city.floors[fires[1]] == 1
        assert len(c.brigade_roads) == KINDS.n_brigades
    held = benchmarks.make_cases(KINDS, "heldout", 12)
    assert not {_digest(c) for c in cases} & {_digest(c) for c in held}
    assert [_digest(c) for c in benchmarks.make_cases(KINDS, "tuning", 12)] == [_digest(c) for c in cases]


def test_the_civilian_distance_feature_tells_the_kinds_apart():
    from agent.decision.features import HIGH

    cases = benchmarks.make_cases(KINDS, "tuning", 8)
    for c in cases:
        f = _first_features(c)
        if c.situation == "centre":
            assert f.distance_from_civilian == HIGH
        else:
            assert f.distance_from_civilian < HIGH


def test_min_case_share_tries_only_states_most_cases_visit():
    short = dataclasses.replace(KINDS, steps=25)
    cases = benchmarks.make_cases(short, "tuning", 4)
    envs = [benchmarks.case_env(c) for c in cases]
    start = np.full(NUM_STATES, 2, dtype=np.int64)
    _, in_cases = contested.case_visits(start, cases, envs)
    common = int((in_cases >= 2).sum())
    assert 0 < common < int((in_cases > 0).sum())  # some states only one case visits
    tried = set()
    contested.policy_search(cases, 2, max_states=50, min_case_share=0.5,
                            on_step=lambda msg: tried.add(int(msg.split("state ")[1].split()[0])))
    assert tried == {int(s) for s in np.flatnonzero(in_cases >= 2)}


def test_contested_train_records_its_step_size_and_exploration(tmp_path, capsys):
    from agent.decision.qtable import QTable

    out = tmp_path / "t.npz"
    assert main(["experiment", "contested-train", "--family", "contested-city", "--from", "zeros", "--seeds", "3",
                 "--episodes", "1", "--cases", "1", "--training-cases", "1", "--alpha", "0.3", "--epsilon", "0.5",
                 "--epsilon-decay", "0.9", "--average-early", "--out", str(out), "--json", "--quiet"]) == 0
    capsys.readouterr()
    prov = QTable.load(out).provenance
    assert (prov["alpha"], prov["epsilon"], prov["epsilon_decay"]) == (0.3, 0.5, 0.9)
    assert prov["step_size"] == "max(alpha, 1/n)" and prov["seed"] == 3
    for bad in (["--alpha", "0"], ["--epsilon", "1.5"], ["--epsilon-decay", "2"]):
        assert main(["experiment", "contested-train", "--from", "zeros", "--out", str(tmp_path / "u.npz"),
                     *bad]) == 2
        err = capsys.readouterr().err
        assert "--alpha" in err and "Traceback" not in err
    assert not (tmp_path / "u.npz").exists()


def test_the_shipped_kinds_table_guards_civilians_only_where_a_fire_is_near_them():
    """qtables/contested-kinds.npz (SARSA on the family's training cases) plays *nearest to civilian* in the
    states the civilians kind starts in, and another rule where every fire is far from civilians."""
    from pathlib import Path

    import qtables
    from agent.decision.features import state_index
    from agent.decision.qtable import QTable

    table = QTable.load(Path(qtables.__file__).parent / "contested-kinds.npz")
    assert table.provenance["family"] == "contested-kinds"
    for c in benchmarks.make_cases(KINDS, "tuning", 8):
        action = table.greedy(state_index(_first_features(c)))
        assert (action == NEAREST_TO_CIVILIAN) == (c.situation == "civilians"), c.situation


def test_expert_vs_newbie_checkpoints_both_learners_on_the_same_cases(capsys):
    from agent.decision.policy import QPolicy
    from agent.decision.qtable import QTable
    from tools.experiments import episodes_needed

    short = dataclasses.replace(KINDS, steps=30)
    expert = QTable.zeros(default_action=2)  # plays nearest to centre everywhere: not the newbie's default
    got = contested.expert_vs_newbie(short, expert, [0], episodes=2, every=1, check_cases=2, training_cases=1)
    cps = got[0].checkpoints
    assert [e for e, _ in cps["expert"]] == [e for e, _ in cps["newbie"]] == [0, 1, 2]
    check = benchmarks.make_cases(short, "tuning", 2)
    assert cps["expert"][0][1] == pytest.approx(contested.score_policy(QPolicy(expert), check).mean())
    assert cps["newbie"][0][1] == pytest.approx(contested.score_policy(QPolicy(QTable.zeros()), check).mean())
    assert expert.visits.sum() == 0  # the expert table itself is not trained, a copy is
    assert set(got[0].to_json()["converged_at"]) == {"expert", "newbie"}
    def sooner(a, b):  # how run_expert counts a seed on which the expert converged sooner (budget 50)
        return episodes_needed(a, 50) < episodes_needed(b, 50)

    assert sooner(0, None) and sooner(25, 50) and not sooner(None, 0) and not sooner(50, 50)
    assert not sooner(None, None)
    assert main(["experiment", "contested-expert-vs-newbie", "--episodes", "0", "--json"]) == 2
    assert "must be ≥ 1" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------------------
# The kinds recipe on other cities: a new generated city per case, and a map's own buildings.

KINDS_CITIES = benchmarks.FAMILIES["contested-kinds-cities"]


def test_kinds_cities_play_a_new_city_per_case_and_disjoint_cities_per_split():
    tuning = benchmarks.make_cases(KINDS_CITIES, "tuning", 6)
    held = benchmarks.make_cases(KINDS_CITIES, "heldout", 6)
    names = [c.city.name for c in tuning]
    assert len(set(names)) == 6 and not set(names) & {c.city.name for c in held}
    assert [c.city.name for c in benchmarks.make_cases(KINDS_CITIES, "tuning", 6)] == names
    for c in tuning:
        assert set(np.unique(c.city.floors)) == {1, 2} and (c.city.code == 0).all()
        fires = [b for v in c.ignite_at.values() for b in v]
        assert len(fires) == 2 and c.city.floors[c.ignite_at[0][0]] == 2 and c.random_lambda == 0.0


def test_kinds_cities_draw_the_civilians_kind_at_its_share_and_the_feature_tells_it():
    from agent.decision.features import HIGH

    cases = benchmarks.make_cases(KINDS_CITIES, "tuning", 30)
    civilians = sum(c.situation == "civilians" for c in cases)
    assert 15 < civilians < 28  # share 2/3, not ½
    for c in cases[:8]:
        f = _first_features(c)
        assert (f.distance_from_civilian == HIGH) == (c.situation == "centre")


def test_a_kinds_layout_on_a_map_raises_a_copy_and_leaves_the_shared_map_alone(maps_dir):
    layout = benchmarks.KindsLayout(base="test", big_fire_buildings=(2, 2))
    kc = benchmarks.kinds_city(layout, maps_dir)
    original = benchmarks._map_city(maps_dir / "test")
    assert (original.floors == 1).all() and (kc.city.floors == 2).sum() > 4
    assert kc.city.n_buildings == original.n_buildings
    with pytest.raises(ValueError, match="maps_dir"):
        benchmarks.kinds_city(dataclasses.replace(layout, city_seed=2))


def test_retired_families_leave_the_default_benchmark_but_stay_playable_by_name():
    assert not (set(benchmarks.RETIRED) | set(benchmarks.TRIALS)) & set(benchmarks.FAMILIES)
    assert {"contested-kinds", "contested-kinds-cities"} <= set(benchmarks.FAMILIES)
    assert benchmarks.family("contested-city") is benchmarks.RETIRED["contested-city"]
    with pytest.raises(ValueError, match="contested-town"):
        benchmarks.family("contested-nowhere")  # the error names the retired ones as well


def test_the_sakae_trial_starts_the_civilians_kind_by_the_big_fire_with_two_small_fires(maps_dir):
    fam = benchmarks.TRIALS["contested-kinds-sakae"]
    cases = benchmarks.make_cases(fam, "tuning", 8, maps_dir=maps_dir)
    civ = [c for c in cases if c.situation == "civilians"]
    assert civ and len(civ) < len(cases)
    for c in civ:
        xy, roads = c.city.building_xy, c.city.road_xy
        big, smalls = c.ignite_at[0][0], [b for v in c.ignite_at.values() for b in v][1:]
        assert len(smalls) == 2 and all(c.city.floors[b] == 1 for b in smalls)
        start = roads[list(c.brigade_roads)].mean(axis=0)
        d_big = np.linalg.norm(xy[big] - start)
        assert d_big < 0.06 * np.hypot(*(xy.max(0) - xy.min(0)))  # next to the big fire, not at the centre
        assert len(set(smalls)) == 2 and not set(smalls) & set(c.civilians)


def test_expert_vs_newbie_names_a_bad_step_size_or_exploration_in_one_line(capsys):
    for bad in (["--alpha", "0"], ["--epsilon", "-0.1"]):
        assert main(["experiment", "contested-expert-vs-newbie", "--family", "contested-kinds", *bad]) == 2
        err = capsys.readouterr().err
        assert "--alpha" in err and "Traceback" not in err
