"""Everything the launcher decides and lays out before a process starts; clear errors for bad setups.

These run without Java or a built rcrs-server: a fake checkout has the jar names the build writes.
"""

from __future__ import annotations

import socket
import stat
from pathlib import Path

import pytest

from tools.kernel import (
    JavaError,
    MapFilesError,
    NotABuiltCheckoutError,
    ScenarioError,
    free_port_pair,
    plan_run,
)
from tools.kernel.checkout import REQUIRED_JARS, find_java, java_major_version
from tools.kernel.launcher import OVERLAY, SIMULATORS, lay_out_run_dir
from tools.kernel.profile import config_values, parse_cfg
from tools.kernel.scenario import read_scenario


@pytest.fixture()
def fake_home(tmp_path, maps_dir) -> Path:
    home = tmp_path / "rcrs"
    (home / "jars").mkdir(parents=True)
    (home / "lib").mkdir()
    for j in REQUIRED_JARS:
        (home / "jars" / f"{j}.jar").write_bytes(b"")
    (home / "lib" / "protobuf-java.jar").write_bytes(b"")
    (home / "maps").mkdir()
    (home / "maps" / "test").symlink_to(maps_dir / "test")
    return home


def test_plan_for_the_test_map_fills_every_slot(fake_home, tmp_path):
    plan = plan_run(fake_home, "test", run_dir=tmp_path / "run", timesteps=50, port=40100)
    assert plan.settings.port == 40100 and plan.settings.timesteps == 50
    names = [c.name for c in plan.components]
    assert names == [s.name for s in SIMULATORS] + ["civilian"]
    assert {"fire", "ignition"} <= set(names)
    assert {c.java_class for c in plan.components} >= {"firesimulator.FireSimulatorWrapper", "ignition.IgnitionSimulator"}
    assert len(plan.scenario.fire_brigades) == 4 and plan.scenario.fires


def test_run_dir_holds_config_overlay_scenario_and_leaves_the_map_alone(fake_home, tmp_path, maps_dir):
    before = {p: p.stat().st_mtime_ns for p in (maps_dir / "test").rglob("*") if p.is_file()}
    plan = plan_run(fake_home, "test", run_dir=tmp_path / "run", port=40100, think_time_ms=80, seed=3)
    lay_out_run_dir(plan)
    run = tmp_path / "run"
    assert (run / "config" / "kernel.cfg").read_text() == (maps_dir / "test" / "config" / "kernel.cfg").read_text()
    v = config_values(parse_cfg((run / "config" / OVERLAY).read_text()))
    assert v["score.function"] == ["rescuecore2.standard.score.LegacyScoreFunction"]
    assert v["kernel.agents.think-time"] == ["80"] and v["random.seed"] == ["3"]
    assert v["kernel.port"] == ["40100"] and v["gis.map.dir"] == [str(run / "map")]
    assert v["loadabletypes.inspect.dir"] == [str(fake_home.resolve() / "jars")]
    assert read_scenario(run / "map" / "scenario.xml") == plan.scenario
    assert (run / "map" / "map.gml").read_bytes() == (maps_dir / "test" / "map" / "map.gml").read_bytes()
    assert (run / "logs").is_dir() and "log4j.category.kernel=debug" in (run / "log4j.properties").read_text()
    after = {p: p.stat().st_mtime_ns for p in (maps_dir / "test").rglob("*") if p.is_file()}
    assert after == before


def test_a_map_directory_can_be_given_instead_of_a_name(fake_home, tmp_path, maps_dir):
    plan = plan_run(fake_home, maps_dir / "sakae", run_dir=tmp_path / "run", port=40100)
    assert plan.map_source.name == "sakae" and len(plan.scenario.fire_brigades) == 12


def test_an_unbuilt_checkout_is_named_with_what_is_missing(fake_home):
    (fake_home / "jars" / "resq-fire.jar").unlink()
    for p in (fake_home / "lib").iterdir():
        p.unlink()
    with pytest.raises(NotABuiltCheckoutError, match=r"missing jars/resq-fire\.jar, lib/\*\.jar.*own tooling"):
        plan_run(fake_home, "test")
    with pytest.raises(NotABuiltCheckoutError, match="not a directory"):
        plan_run(fake_home / "nowhere", "test")


def test_a_map_without_its_files_is_named(fake_home, tmp_path, maps_dir):
    with pytest.raises(MapFilesError, match="no map named 'kobe'.*have: sakae, sakae-fire-era, test"):
        plan_run(fake_home, "kobe")
    partial = tmp_path / "partial"
    (partial / "map").mkdir(parents=True)
    (partial / "map" / "map.gml").write_bytes((maps_dir / "test" / "map" / "map.gml").read_bytes())
    with pytest.raises(MapFilesError, match="lacks config/kernel.cfg"):
        plan_run(fake_home, partial)


def test_a_scenario_naming_non_buildings_is_refused(fake_home, tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text('<s:scenario xmlns:s="urn:roborescue:map:scenario"><s:fire s:location="901"/>'
                   '<s:firebrigade s:location="901"/></s:scenario>')  # 901 is a road of the test map
    with pytest.raises(ScenarioError, match=r"fires \[901\] are not buildings"):
        plan_run(fake_home, "test", scenario=bad)


def test_a_scenario_with_slots_nothing_fills_is_refused(fake_home, maps_dir):
    # The map's own scenario has a police force and an ambulance team: the kernel would wait for them.
    with pytest.raises(ScenarioError, match="police_forces.*ambulance_teams"):
        plan_run(fake_home, "test", scenario=maps_dir / "test" / "map" / "scenario.xml")


@pytest.mark.parametrize("text, major", [
    ('openjdk version "17.0.15" 2025-04-15', 17), ('java version "1.8.0_392"', 8), ('openjdk version "21" 2023', 21),
    ("no version here", None),
])
def test_java_version_parsing(text, major):
    assert java_major_version(text) == major


def _fake_java(tmp_path: Path, banner: str) -> Path:
    home = tmp_path / "jdk"
    (home / "bin").mkdir(parents=True)
    java = home / "bin" / "java"
    java.write_text(f"#!/bin/sh\necho '{banner}' >&2\n")
    java.chmod(java.stat().st_mode | stat.S_IXUSR)
    return home


def test_too_old_java_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv("JAVA_HOME", str(_fake_java(tmp_path, 'java version "1.8.0_392"')))
    with pytest.raises(JavaError, match="Java 8; rcrs-server needs Java 17"):
        find_java()


def test_missing_java_is_refused(tmp_path, monkeypatch):
    monkeypatch.delenv("JAVA_HOME", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(JavaError, match="java not found"):
        find_java()


def test_free_port_pair_gives_two_free_ports_starting_even():
    p = free_port_pair()
    assert p % 2 == 0
    for q in (p, p + 1):
        with socket.socket() as s:
            s.bind(("", q))


def test_free_port_pair_differs_while_one_is_held():
    p = free_port_pair()
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 0)
        s.bind(("", p + 1))
        s.listen()
        for _ in range(20):
            assert free_port_pair() != p  # p + 1 is taken, so p does not qualify


def test_kernel_log_is_read_incrementally_line_by_line(tmp_path):
    from tools.kernel.launcher import ComponentLog, KernelLog

    path = tmp_path / "kernel.log"
    log = KernelLog(path)
    assert log.update().steps == 0 and not log.up  # no file yet
    with open(path, "w") as f:
        f.write("INFO kernel : Listening for connections on port 40000\n"
                "INFO kernel : Waiting for all agents, simulators and viewers to connect.\n"
                "INFO kernel : Timestep 1 complete\nDEBUG kernel : Score: 5.9\nINFO kernel : Timestep 2 comp")
    assert log.update().up and log.steps == 1 and log.scores == [5.9]
    with open(path, "a") as f:  # the rest of a line written in two pieces
        f.write("lete\nDEBUG kernel : Score: 5.5\nINFO kernel : Kernel has shut down\n")
    log.update()
    assert (log.steps, log.scores, log.shut_down, log.start_failed) == (2, [5.9, 5.5], True, False)
    assert log.tail(1) == "INFO kernel : Kernel has shut down"

    out = tmp_path / "civilian.out"
    out.write_text("INFO launcher : success\nINFO launcher : success\nINFO launcher : failed: No more agents\n")
    clog = ComponentLog(out).update()
    assert clog.connected == 2 and not clog.crashed
    with open(out, "a") as f:
        f.write('Exception in thread "Thread-0" java.lang.IllegalArgumentException\n')
    assert clog.update().crashed


def test_a_connect_time_shorter_than_the_maps_measured_start_up_is_refused_up_front(fake_home, tmp_path):
    from tools.kernel import StartupError
    from tools.kernel.startup import record_startup

    plan_run(fake_home, "test", run_dir=tmp_path / "run", port=40100, connect_time_ms=1000)  # nothing measured
    record_startup("test", 12.5)  # what a launch measured on this machine (the test session's own file)
    with pytest.raises(StartupError, match=r"--connect-time 1000 ms is shorter than the start-up measured for "
                                           r"map test \(12500 ms\)"):
        plan_run(fake_home, "test", run_dir=tmp_path / "run", port=40100, connect_time_ms=1000)
    assert plan_run(fake_home, "test", run_dir=tmp_path / "run", port=40100,
                    connect_time_ms=20000).settings.connect_time_ms == 20000


def test_a_shipped_map_runs_by_name_with_its_gml_unpacked(fake_home, tmp_path):
    """A bare clone runs the kernel on the maps the package ships (map.gml.xz): the run dir gets plain GML."""
    import lzma

    from tools.datapaths import shipped_maps_dir

    assert not (fake_home / "maps" / "sakae-fire-era").exists()
    plan = plan_run(fake_home, "sakae-fire-era", run_dir=tmp_path / "run", port=40100)
    assert plan.map_source.root == (shipped_maps_dir() / "sakae-fire-era").resolve()
    assert len(plan.scenario.fire_brigades) == 12 and len(plan.scenario.fires) == 7
    lay_out_run_dir(plan)
    packed = shipped_maps_dir() / "sakae-fire-era" / "map" / "map.gml.xz"
    assert (tmp_path / "run" / "map" / "map.gml").read_bytes() == lzma.decompress(packed.read_bytes())


def test_a_scenario_with_many_agents_gets_the_longer_think_time_unless_one_is_asked_for(fake_home, tmp_path):
    from tools.kernel.launcher import LARGE_SCENARIO_THINK_MS

    small = plan_run(fake_home, "test", run_dir=tmp_path / "small", port=40100)
    assert small.settings.think_time_ms is None  # 9 agents: the profile's 60 ms
    big = plan_run(fake_home, "sakae-fire-era", run_dir=tmp_path / "big", port=40100)
    assert big.settings.think_time_ms == LARGE_SCENARIO_THINK_MS  # 12 brigades + 40 civilians
    asked = plan_run(fake_home, "sakae-fire-era", run_dir=tmp_path / "asked", port=40100, think_time_ms=60)
    assert asked.settings.think_time_ms == 60
    stock = plan_run(fake_home, "sakae-fire-era", run_dir=tmp_path / "stock", port=40100, profile="head")
    assert stock.settings.think_time_ms is None  # head keeps the map's own 1000 ms


def test_every_java_process_runs_with_the_quick_compiler_only(fake_home, tmp_path):
    """The optimising JIT takes the cores the kernel needs in the first steps (see launcher.JVM_FLAGS)."""
    from tools.kernel.launcher import KernelHandle

    plan = plan_run(fake_home, "test", run_dir=tmp_path / "run", port=40100)
    argv = KernelHandle(plan, "java", 1.0)._java_argv(512)
    assert argv[0] == "java" and "-XX:TieredStopAtLevel=1" in argv and "-Xmx512m" in argv
    assert argv.index("-XX:TieredStopAtLevel=1") < argv.index("-cp")  # a JVM option, not a program argument
