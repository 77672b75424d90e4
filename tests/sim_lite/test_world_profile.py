"""One world profile, named once: the kernel launcher and sim_lite read the same object and mean the same world."""

from __future__ import annotations

import logging

import pytest
from env_cities import line_city

from sim_lite.env import FireEnv
from sim_lite.ignition import IgnitionParams
from sim_lite.world_profile import (
    CIVILIAN_FIRE_DAMAGE,
    KERNEL_ONLY_KEYS,
    PROFILE_NAMES,
    SIM_LITE_KEYS,
    ProfileError,
    check_played_in,
    get_profile,
    parse_cfg,
)
from tools.kernel.errors import KernelError
from tools.kernel.profile import RunSettings, config_values, load_profile, overlay_entries

RUN = RunSettings(port=40002, timesteps=300, log_path="/run/log.xz", jar_dir="/rcrs/jars", map_dir="/run/map")


@pytest.mark.parametrize("name", ["head", "fire-era"])
def test_kernel_and_sim_lite_hold_the_same_profile_object(name) -> None:
    assert load_profile(name) is get_profile(name)
    env = FireEnv(line_city(), profile=name)
    assert env.world is load_profile(name)


@pytest.mark.parametrize("name", PROFILE_NAMES)
def test_every_key_of_a_profile_means_something_in_sim_lite_or_is_listed_as_kernel_only(name) -> None:
    """A key added to a profile must be modelled by sim_lite or listed (with a reason) as the kernel's alone."""
    keys = set(get_profile(name).values())
    unexplained = keys - SIM_LITE_KEYS - set(KERNEL_ONLY_KEYS)
    assert not unexplained, f"profile {name} sets {sorted(unexplained)}: model it in sim_lite or list it"


@pytest.mark.parametrize("name", ["head", "fire-era"])
def test_sim_lite_reads_the_world_from_the_profile_the_kernel_runs(name) -> None:
    prof = load_profile(name)
    kernel = config_values(overlay_entries(prof, RUN))
    env = FireEnv(line_city(), profile=name)
    lam = kernel.get("ignition.random.lambda")
    assert env.ignition_params.random_lambda == (float(lam[-1]) if lam else 0.0)
    score = kernel.get("score.function", ["RSL21"])[-1]
    assert env.score_name == ("legacy" if "Legacy" in score else "rsl21")
    # Today's misc (both kernel profiles) never lets fire hurt a civilian: sim_lite's head civilian model.
    assert env.world.civilian_model == "head"
    assert not any(k.startswith("sim_lite.") for k in kernel)  # sim_lite's keys stay out of the kernel


def test_fire_era_is_the_launchers_world() -> None:
    prof = get_profile("fire-era")
    assert prof.score == "legacy" and prof.ignition_lambda == pytest.approx(0.05)
    assert not prof.civilian_fire_damage


def test_paper_is_fire_era_with_fire_damaged_civilians_and_sim_lite_only() -> None:
    paper, era = get_profile("paper"), get_profile("fire-era")
    pv, ev = paper.values(), era.values()
    assert {k: v for k, v in pv.items() if k != CIVILIAN_FIRE_DAMAGE} == \
        {k: v for k, v in ev.items() if k != CIVILIAN_FIRE_DAMAGE}
    assert paper.civilian_fire_damage and paper.civilian_model == "paper"
    with pytest.raises(KernelError, match="exists in sim_lite only"):
        load_profile("paper")


def test_the_old_sim_lite_name_means_paper(caplog) -> None:
    with caplog.at_level(logging.WARNING):
        assert get_profile("fire_era") is get_profile("paper")
    assert "old name" in caplog.text
    with pytest.raises(ProfileError, match="unknown profile 'kobe'"):
        get_profile("kobe")
    with pytest.raises(ValueError, match="unknown profile"):
        FireEnv(line_city(), profile="kobe")


def test_the_profile_shapes_the_civilians_and_the_ignitions() -> None:
    """The civilian in a burning building is hurt in `paper` only; `ignition=` overrides the profile's rate."""
    city = line_city(building_at=(0, 5), civilians_in=(0,))
    city.scenario = type(city.scenario)(fires=(1,), fire_brigades=(100,), civilians=(1,))
    hp = {}
    for name in ("paper", "fire-era"):
        env = FireEnv(city, n_brigades=0, profile=name, steps=30, ignition=IgnitionParams())
        env.reset(seed=2)
        for _ in range(30):
            env.step([])
        hp[name] = int(env.civilians.hp[0])
        assert env.ignition_params.random_lambda == 0.0
    assert hp["paper"] < 10000 and hp["fire-era"] == 10000
    assert FireEnv(city, profile="paper").ignition_params.random_lambda == pytest.approx(0.05)


def test_a_table_played_outside_its_profile_warns(caplog) -> None:
    with caplog.at_level(logging.WARNING):
        assert check_played_in("paper", "paper")
        assert not caplog.text
        assert not check_played_in("paper", "fire-era")
    assert "trained in profile 'paper' but is played in 'fire-era'" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert not check_played_in(None, "fire-era")
    assert "records no world profile" in caplog.text


def test_a_malformed_profile_line_is_named() -> None:
    with pytest.raises(ProfileError, match=r"x\.cfg:1"):
        parse_cfg("no separator", "x.cfg")
    assert [(e.key, e.append) for e in parse_cfg("a: 1\na +: 2")] == [("a", False), ("a", True)]


def test_tables_record_their_world_and_older_tables_are_read_by_their_provenance(tmp_path) -> None:
    from agent.decision.qtable import QTable

    t = QTable.zeros(provenance={"simulator": "sim_lite"})
    assert t.world_profile == "paper"  # sim_lite trained only in today's paper world before profiles
    assert QTable.zeros(provenance={"finetune": {"episodes": 3}}).world_profile == "fire-era"
    assert QTable.zeros().world_profile is None
    t.record_world("paper", perception="omniscient")
    t.record_world("fire-era", perception="los")
    t.record_world("fire-era", perception="los")  # the same world again changes nothing
    t.save(tmp_path / "t.npz")
    back = QTable.load(tmp_path / "t.npz")
    assert back.world_profile == "fire-era"
    assert back.provenance["world"] == {"profile": "fire-era", "perception": "los",
                                        "before": {"profile": "paper", "perception": "omniscient"}}
