"""Start-up checks: did every simulator and the civilians join before step 1 (from the kernel's own log)?

`test-connect-time-1000.kernel.log.gz` is the INFO part of the kernel log of the issue's failing run
(`firebrigade kernel --map test --netns --seed 5 --connect-time 1000 --then "sleep 100000"`): the kernel
stepped before anything had joined. `sakae-fire-era-valid.kernel.log.gz` is the start of a normal Sakae run.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import pytest

from tools.kernel import StartupError
from tools.kernel.launcher import SAMPLE_CIVILIANS, SIMULATORS
from tools.kernel.startup import (
    Expected,
    check_connect_time,
    check_startup,
    measured_startups,
    read_joins,
    record_startup,
    startup_problems,
)

DATA = Path(__file__).parent / "data"


def _lines(name: str) -> list[str]:
    return gzip.open(DATA / name, "rt", encoding="utf-8").read().splitlines()


def _expected(civilians: int) -> list[Expected]:
    return ([Expected(f"{c.name} simulator", "simulator", c.kernel_name) for c in SIMULATORS]
            + [Expected("civilian agents", "agent", SAMPLE_CIVILIANS.kernel_name, civilians)])


def test_the_recorded_connect_time_1000_run_fails_with_one_line_naming_components_and_steps():
    lines = _lines("test-connect-time-1000.kernel.log.gz")
    with pytest.raises(StartupError) as err:
        check_startup(lines, _expected(5), connect_time_ms=1000)
    text = str(err.value)
    assert "\n" not in text
    # What that kernel log says: fire joined during step 134, collapse 131, misc 128, the civilians 126-134.
    assert "fire simulator joined at step 134" in text
    assert "collapse simulator joined at step 131" in text and "misc simulator joined at step 128" in text
    assert "5 of 5 civilian agents joined at steps 126-134" in text
    assert "--connect-time 1000 ms is too short" in text


def test_joins_carry_the_step_running_when_the_kernel_acknowledged_them():
    joins = read_joins(_lines("test-connect-time-1000.kernel.log.gz"))
    fire = [j for j in joins if j.name == "firesimulator.FireSimulatorWrapper"]
    assert len(fire) == 1 and fire[0].kind == "simulator" and fire[0].step == 134 and fire[0].late
    assert sum(j.name == "sample.SampleCivilian" for j in joins) == 5


def test_a_normal_sakae_start_up_passes_with_every_component_before_step_1():
    lines = _lines("sakae-fire-era-valid.kernel.log.gz")
    joins = read_joins(lines)
    assert joins and all(j.step == 0 for j in joins)
    assert sum(j.name == "firebrigade.agent" for j in joins) == 12  # our brigades, before step 1 too
    check_startup(lines, _expected(civilians=sum(j.name == "sample.SampleCivilian" for j in joins)))


def test_a_component_that_never_joined_is_named():
    lines = [line for line in _lines("sakae-fire-era-valid.kernel.log.gz") if "Ignition" not in line
             and "Simulator 2 " not in line]
    problems = startup_problems(read_joins(lines), _expected(civilians=1))
    assert problems == ["ignition simulator never joined"]


def test_a_connect_time_shorter_than_the_measured_start_up_is_refused(tmp_path):
    f = tmp_path / "startup.json"
    check_connect_time("test", 1000, f)  # nothing measured: nothing to refuse on
    record_startup("test", 12.4, f)
    record_startup("test", 9.0, f)  # the longest start-up is kept
    assert measured_startups(f) == {"test": 12.4}
    with pytest.raises(StartupError, match=r"--connect-time 1000 ms is shorter than the start-up measured "
                                           r"for map test \(12400 ms\)"):
        check_connect_time("test", 1000, f)
    check_connect_time("test", 13000, f)
    check_connect_time("test", None, f)
    check_connect_time("sakae", 1000, f)  # another map


def test_an_unreadable_startup_file_refuses_nothing(tmp_path):
    f = tmp_path / "startup.json"
    f.write_text("{not json")
    assert measured_startups(f) == {}
    check_connect_time("test", 10, f)
    f.write_text(json.dumps({"test": "slow"}))
    assert measured_startups(f) == {}


def test_the_last_agents_acknowledge_after_timestep_1_is_no_late_join():
    """The kernel starts once every agent slot is taken and logs the last acknowledge after `Timestep 1`
    (seen live); a simulator, though, counts only from its acknowledge."""
    lines = [
        "INFO kernel : Simulator 'Ignition simulator' id 1 (TCPConnection: local port 1, endpoint = /127.0.0.1:2 "
        "request ID 1) connected",
        "INFO kernel : Agent 'firebrigade.agent' id 77 (TCPConnection: local port 1, endpoint = /127.0.0.1:3 "
        "request ID 4) connected",
        "INFO kernel : Timestep 1",
        "INFO kernel : Agent 77 (TCPConnection: local port 1, endpoint = /127.0.0.1:3 request ID 4) acknowledged",
        "INFO kernel : Timestep 2",
        "INFO kernel : Simulator 1 (TCPConnection: local port 1, endpoint = /127.0.0.1:2 request ID 1) acknowledged",
    ]
    joins = read_joins(lines)
    assert [(j.kind, j.name, j.step) for j in joins] == [("agent", "firebrigade.agent", 0),
                                                          ("simulator", "Ignition simulator", 2)]
    assert startup_problems(joins, [Expected("ignition simulator", "simulator", "Ignition simulator")]) == [
        "ignition simulator joined at step 2"]
