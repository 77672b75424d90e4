"""The RCRS config reader on a hand-written file and on the real maps' configs."""

from __future__ import annotations

from sim_lite.rcrs_cfg import read_cfg, read_cfg_included, read_cfgs


def test_syntax(tmp_path):
    f = tmp_path / "a.cfg"
    f.write_text("!include common.cfg\n# comment\nkernel.timesteps: 300\nx = 5\n"
                 "kernel.startup.connect-time: 300000 # 5 minute startup time\n"
                 "kernel.commandfilters +: kernel.WrongTimeCommandFilter\nnovalue\nkernel.timesteps: 250\n")
    assert read_cfg(f) == {"kernel.timesteps": "250", "x": "5", "kernel.startup.connect-time": "300000"}
    assert read_cfg(tmp_path / "missing.cfg") == {}


def test_later_file_wins(tmp_path):
    (tmp_path / "a.cfg").write_text("k: 1\nj: 2\n")
    (tmp_path / "b.cfg").write_text("k: 3\n")
    assert read_cfgs([tmp_path / "a.cfg", tmp_path / "b.cfg"]) == {"k": "3", "j": "2"}


def test_real_test_map_config(maps_dir):
    cfg = maps_dir / "test" / "config"
    assert read_cfg(cfg / "resq-fire.cfg")["resq-fire.water_distance"] == "50000"
    assert read_cfg(cfg / "kernel.cfg")["kernel.agents.ignoreuntil"] == "3"


def test_includes_are_read_where_they_stand(tmp_path):
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "inc.cfg").write_text("a: from-include\nb: from-include\n!include ../top.cfg\n")
    (tmp_path / "top.cfg").write_text("a: before\n!include sub/inc.cfg\nb: after\n!include missing.cfg\n")
    # The include overrides what stands before it; what follows overrides the include; a cycle is read once.
    assert read_cfg_included(tmp_path / "top.cfg") == {"a": "from-include", "b": "after"}
    assert read_cfg(tmp_path / "top.cfg") == {"a": "before", "b": "after"}


def test_the_test_maps_radio_noise(maps_dir):
    from sim_lite.env import read_map_config

    comms = read_cfg_included(maps_dir / "test" / "config" / "comms.cfg")
    assert comms["comms.channels.1.bandwidth"] == "1024"
    noise = read_map_config(maps_dir / "test").radio_noise
    assert (noise.failure, noise.dropout) == (0.1, 0.05)


def test_a_bad_noise_probability_is_named():
    import pytest

    from sim_lite.team import RadioNoise

    on = {"comms.channels.1.noise.input.failure.use": "yes"}
    with pytest.raises(ValueError, match=r"comms\.channels\.1\.noise\.input\.failure\.p='lots' is not a number"):
        RadioNoise.from_config({**on, "comms.channels.1.noise.input.failure.p": "lots"}, 1)
    with pytest.raises(ValueError, match="not a probability"):
        RadioNoise.from_config({**on, "comms.channels.1.noise.input.failure.p": "1.5"}, 1)
    assert RadioNoise.from_config({"comms.channels.1.noise.input.failure.p": "0.3"}, 1).failure == 0.0  # not used
