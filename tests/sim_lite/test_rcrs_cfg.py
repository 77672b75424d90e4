"""The RCRS config reader on a hand-written file and on the real maps' configs."""

from __future__ import annotations

from sim_lite.rcrs_cfg import read_cfg, read_cfgs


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
