"""The fire-era profile and the run overlay: the keys the kernel will read, with the values intended."""

from __future__ import annotations

import pytest

from tools.kernel.errors import KernelError
from tools.kernel.profile import (
    COMMAND_COLLECTORS,
    CONNECT_TIME,
    IGNITION_LAMBDA,
    LEGACY_SCORE,
    PORT,
    SCORE_FUNCTION,
    THINK_TIME,
    TIMESTEPS,
    RunSettings,
    config_values,
    load_profile,
    overlay_entries,
    overlay_text,
    parse_cfg,
)

RUN = RunSettings(port=40002, timesteps=300, log_path="/run/logs/rescue.log.xz", jar_dir="/rcrs/jars",
                  map_dir="/run/map")


def test_fire_era_selects_legacy_score_fast_steps_and_ignitions():
    v = load_profile("fire-era").values()
    assert v[SCORE_FUNCTION] == [LEGACY_SCORE]
    # Both collectors: the step ends when all agents acted or the think time is over, whichever is first.
    assert v[COMMAND_COLLECTORS] == ["kernel.TimedCommandCollector", "rescuecore2.standard.kernel.StandardCommandCollector"]
    assert 0 < int(v[THINK_TIME][0]) < 1000  # faster than the stock 1 s sleep per step
    assert 0 < int(v[CONNECT_TIME][0]) < 300000  # shorter than the stock 5 minutes
    assert float(v[IGNITION_LAMBDA][0]) > 1e-3  # HEAD ships 1e-6, i.e. no random fires
    assert v["collapse.create-road-blockages"] == ["false"]  # nobody of ours clears blockades


def test_head_profile_changes_nothing_of_the_map_config():
    assert load_profile("head").entries == ()


def test_unknown_profile_is_a_clear_error():
    with pytest.raises(KernelError, match="unknown profile 'kobe'"):
        load_profile("kobe")


def test_run_settings_come_after_the_profile_and_win():
    prof = load_profile("fire-era")
    run = RunSettings(**{**RUN.__dict__, "think_time_ms": 250, "ignition_lambda": 0.0, "seed": 7})
    v = config_values(overlay_entries(prof, run))
    assert v[THINK_TIME] == ["250"]
    assert v[IGNITION_LAMBDA] == ["1e-12"]  # 0 would kill the ignition simulator (Poisson mean must be > 0)
    assert v[PORT] == ["40002"] and v[TIMESTEPS] == ["300"]
    assert v["random.seed"] == ["7"]
    assert v["kernel.host"] == ["127.0.0.1"]
    assert v["gis.map.dir"] == ["/run/map"] and v["gis.map.scenario"] == ["scenario.xml"]
    # The collector list is appended to, not replaced, by the second line.
    assert len(v[COMMAND_COLLECTORS]) == 2


def test_overlay_text_parses_back_to_the_same_entries():
    prof = load_profile("fire-era")
    text = overlay_text(prof, RUN)
    assert parse_cfg(text) == overlay_entries(prof, RUN)
    assert "kernel.commandcollectors +: rescuecore2.standard.kernel.StandardCommandCollector" in text


def test_negative_ignition_rate_is_refused():
    with pytest.raises(KernelError, match="ignition rate must be >= 0"):
        RunSettings(**{**RUN.__dict__, "ignition_lambda": -0.1}).entries()


@pytest.mark.parametrize("line", ["no separator here", ": value without key", "key:", "two words: x"])
def test_malformed_overlay_line_is_named(line):
    with pytest.raises(KernelError, match=r"x\.cfg:2"):
        parse_cfg("# comment\n" + line, "x.cfg")
