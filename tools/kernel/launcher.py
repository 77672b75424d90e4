"""Start an rcrs-server kernel with its simulators and civilians, watch the run, stop everything.

The kernel and every component are child processes (each in its own process group, killed with this process
if it dies). Progress is read from the logs the kernel's log4j writes into the run directory: the kernel
logs "Listening for connections", "Timestep N complete" and, at debug level, "Score: S"; each component
launcher logs "success" per connected instance.

The kernel binds every interface (and opens port+1 too); see `tools.kernel.netns` for a loopback-only run.
"""

from __future__ import annotations

import ctypes
import json
import logging
import os
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from collections import deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

from agent.atomic import atomic_write
from sim_lite.city import Scenario
from tools.datapaths import unpack_gml
from tools.kernel.checkout import Checkout, MapSource, find_java, open_checkout, resolve_map
from tools.kernel.errors import ComponentConnectError, KernelError, KernelRunError, ScenarioError
from tools.kernel.gamelog import missed_steps, replay_scores
from tools.kernel.gmlmap import read_map_areas
from tools.kernel.netns import enter_loopback_namespace
from tools.kernel.profile import THINK_TIME, Profile, RunSettings, load_profile, overlay_text
from tools.kernel.scenario import check_scenario, read_scenario, unfilled_slots, write_scenario
from tools.kernel.scenarios import default_scenario
from tools.kernel.startup import (
    Expected,
    all_joined,
    check_connect_time,
    is_join_line,
    raise_if_late,
    read_joins,
    record_startup,
    startup_problems,
)

log = logging.getLogger(__name__)

OVERLAY = "firebrigade.cfg"
#: Every Java process of a run compiles with the quick compiler only. The optimising one spends whole cores
#: on the first hundred steps, and the kernel then hands out KASense and reads commands late: on the test map
#: (kernel seed 1, radio team) the kernel counted 40 of 1,192 brigade-steps missed by default and 0 with this
#: flag, run after run, while our brigades answered 1-3 ms after their KASense either way; on Sakae at 60 ms,
#: 312 of 3,576 against 33. The run took no longer (43.4 s against 44.4 s of steps on the test map).
JVM_FLAGS = ("-XX:TieredStopAtLevel=1",)
POLL_S = 0.05  # how often the logs are looked at while waiting for an event in them
STOP_GRACE_S = 5.0
WATCH_GRACE_S = 5.0
JOIN_GRACE_S = 10.0  # after a component reports success, how long its acknowledge may take to be logged


@dataclass(frozen=True)
class Component:
    """One `rescuecore2.LaunchComponents` process: a simulator, or the sample agents of one kind."""

    name: str
    java_class: str
    config: str
    heap_mb: int
    slot_field: str | None = None  # for agents: the Scenario field whose slots it fills ("*n" instances)
    kernel_name: str = ""  # what the kernel's log calls it when it joins (a simulator's name, an agent's class)

    def launch_arg(self) -> str:
        return f"{self.java_class}*n" if self.slot_field else self.java_class


SIMULATORS = (
    Component("misc", "misc.MiscSimulator", "misc.cfg", 512, kernel_name="misc.MiscSimulator"),
    Component("traffic", "traffic3.simulator.TrafficSimulator", "traffic3.cfg", 1024,
              kernel_name="traffic3.simulator.TrafficSimulator"),
    Component("fire", "firesimulator.FireSimulatorWrapper", "resq-fire.cfg", 1024,
              kernel_name="firesimulator.FireSimulatorWrapper"),
    Component("ignition", "ignition.IgnitionSimulator", "ignition.cfg", 512, kernel_name="Ignition simulator"),
    Component("collapse", "collapse.CollapseSimulator", "collapse.cfg", 512, kernel_name="Collapse Simulator v1.1"),
    Component("clear", "clear.ClearSimulator", "clear.cfg", 512, kernel_name="Area Model Clear Simulator"),
)
# The checkout's own agents fill the civilian slots; brigades are ours. (rcrs-server HEAD ships no sample
# police, ambulance, centre or fire brigade agents, so scenarios with such slots cannot be run here.)
SAMPLE_CIVILIANS = Component("civilian", "sample.SampleCivilian", "civilian.cfg", 1512, "civilians",
                             kernel_name="sample.SampleCivilian")

# Our own log4j 1.2 setup for every Java process of a run: one file per module in the run's log dir,
# the kernel at debug (its per-step score is a debug line), everything else at info on the process's stdout.
LOG4J = """\
log4j.rootLogger=info, console
log4j.appender.console=org.apache.log4j.ConsoleAppender
log4j.appender.console.layout=org.apache.log4j.PatternLayout
log4j.appender.console.layout.ConversionPattern=%p %c %x: %m%n
log4j.appender.kernel=org.apache.log4j.FileAppender
log4j.appender.kernel.File=${log4j.log.dir}/kernel.log
log4j.appender.kernel.Append=true
log4j.appender.kernel.layout=org.apache.log4j.PatternLayout
log4j.appender.kernel.layout.ConversionPattern=%p %c %x: %m%n
log4j.category.kernel=debug, kernel
log4j.additivity.kernel=false
"""

_KERNEL_UP = "Waiting for all agents, simulators and viewers to connect"
_STEP_DONE = re.compile(r"INFO kernel\s*: Timestep (\d+) complete")
_SCORE = re.compile(r"DEBUG kernel\s*: Score: (\S+)")
_SHUT_DOWN = "Kernel has shut down"
_SUCCESS = "INFO launcher : success"
_CRASH = "Exception in thread"  # a component thread died (the process may live on, useless)  # LaunchComponents, once per connected instance
_START_FAIL = "Couldn't start kernel"
_PORT_IN_USE = "Address already in use"


@dataclass
class KernelResult:
    """The outcome of one run. Legacy score = civilian_term * building_term (SIMULATION.md §5).

    `score` and `scores` are what the kernel logged (its configured score function); the terms and the
    building counts come from replaying the game log, and `legacy_score` is their product.
    """

    score: float | None
    steps: int
    timesteps: int
    scores: list[float]
    wall_time_s: float  # launch() to the end of the run
    startup_s: float  # launch() until everything but our brigades was connected
    steps_s: float  # from then until the kernel's last step was logged (brigades connecting included)
    run_dir: str
    kernel_log: str
    game_log: str
    component_logs: dict[str, str] = field(default_factory=dict)
    legacy_score: float | None = None
    building_damage: float | None = None  # B: area- and importance-weighted building condition in [0, 1]
    building_term: float | None = None  # sqrt(B)
    civilian_term: float | None = None  # A + H: civilians alive + mean civilian health
    civilians_alive: int | None = None
    civilian_health: float | None = None
    civilians: int | None = None
    buildings_burning: int | None = None  # fieryness 1-3 at the end
    buildings_extinguished: int | None = None  # fieryness 4-7: put out (by water, or burnt partly then out)
    buildings_burnt_out: int | None = None
    # From the kernel's command log (tools.kernel.gamelog.missed_steps): brigade-steps counted, those whose
    # command did not reach the kernel within the think time, and per brigade id the steps it missed.
    brigade_steps: int | None = None
    missed_brigade_steps: int | None = None
    missed_by_brigade: dict[str, list[int]] = field(default_factory=dict)

    @property
    def missed_fraction(self) -> float | None:
        if self.brigade_steps is None or self.missed_brigade_steps is None:
            return None
        return self.missed_brigade_steps / self.brigade_steps if self.brigade_steps else 0.0

    def to_json(self) -> dict:
        return {**asdict(self), "missed_fraction": self.missed_fraction}


class LogTail:
    """Reads a growing log file line by line, incrementally; keeps the last lines for error messages."""

    def __init__(self, path: Path, keep: int = 200) -> None:
        self.path = path
        self.recent: deque[str] = deque(maxlen=keep)
        self._pos = 0
        self._partial = b""

    def new_lines(self) -> list[str]:
        try:
            with open(self.path, "rb") as f:
                f.seek(self._pos)
                chunk = f.read()
        except FileNotFoundError:
            return []
        self._pos += len(chunk)
        *complete, self._partial = (self._partial + chunk).split(b"\n")
        lines = [raw.decode("utf-8", "replace") for raw in complete]
        self.recent.extend(lines)
        return lines

    def tail(self, lines: int = 25) -> str:
        self.new_lines()
        return "\n".join(list(self.recent)[-lines:])


class ComponentLog(LogTail):
    """A LaunchComponents process's output: how many instances connected, whether a thread died."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.connected = 0
        self.crashed = False

    def update(self) -> ComponentLog:
        for line in self.new_lines():
            self.connected += line.startswith(_SUCCESS)
            self.crashed = self.crashed or _CRASH in line
        return self


class KernelLog(LogTail):
    """The kernel's log4j file: start-up state, steps done and the score after each step."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.up = self.start_failed = self.port_in_use = self.shut_down = False
        self.steps = 0
        self.scores: list[float] = []
        self.join_lines: list[str] = []  # step starts, connects and acknowledges (tools.kernel.startup)

    def update(self) -> KernelLog:
        for line in self.new_lines():
            if line.startswith("INFO kernel") and is_join_line(line):
                self.join_lines.append(line)
            if line.startswith("DEBUG kernel") and (m := _SCORE.match(line)):
                self.scores.append(float(m.group(1)))
            elif m := _STEP_DONE.match(line):
                self.steps = int(m.group(1))
            elif _KERNEL_UP in line:
                self.up = True
            elif _SHUT_DOWN in line:
                self.shut_down = True
            elif _START_FAIL in line:
                self.start_failed = True
            elif _PORT_IN_USE in line:
                self.port_in_use = True
        return self


def _listening(port: int) -> bool:
    """Whether some socket of this network namespace listens on TCP `port` (Linux /proc; elsewhere assume so)."""
    found_table = False
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            with open(table) as f:
                rows = f.read().splitlines()[1:]
        except OSError:
            continue
        found_table = True
        for row in rows:
            cols = row.split()
            if len(cols) > 3 and cols[3] == "0A" and int(cols[1].rsplit(":", 1)[1], 16) == port:  # 0A = LISTEN
                return True
    return not found_table


def _die_with_parent() -> None:
    """In the child before exec: get SIGKILL when the launching process dies, so nothing is left behind."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        pass


def free_port_pair() -> int:
    """An even port p such that p and p+1 are both free on every interface (the kernel opens both)."""
    for _ in range(200):
        with socket.socket() as s:
            s.bind(("", 0))
            p = s.getsockname()[1]
        p -= p % 2
        if p < 1024 or p + 1 > 65535:
            continue
        if all(_port_free(q) for q in (p, p + 1)):
            return p
    raise KernelError("found no free pair of TCP ports for the kernel")


def _port_free(port: int) -> bool:
    with socket.socket() as s:
        try:
            s.bind(("", port))
        except OSError:
            return False
    return True


@dataclass(frozen=True)
class LaunchPlan:
    """Everything decided before a process starts (also what the unit tests check)."""

    checkout: Checkout
    map_source: MapSource
    profile: Profile
    scenario: Scenario
    run_dir: Path
    settings: RunSettings
    components: tuple[Component, ...]

    @property
    def config_dir(self) -> Path:
        return self.run_dir / "config"

    @property
    def log_dir(self) -> Path:
        return self.run_dir / "logs"


#: The kernel perceives its agents one after another and only then starts the think time, but on a 2-core
#: machine it hands out the KASense and takes in the commands late when many agents share the step: on Sakae
#: (12 brigades, 40 civilians, kernel seed 1) brigades that only rest missed 4.0-5.0 % of brigade-steps at 60 ms
#: and 0.25 % at 120 ms, by the kernel's own count. A scenario with more agents than LARGE_SCENARIO_AGENTS gets
#: at least LARGE_SCENARIO_THINK_MS unless a think time is asked for.
LARGE_SCENARIO_AGENTS = 20
LARGE_SCENARIO_THINK_MS = 120


def large_scenario_think_time(profile: Profile, scenario: Scenario) -> int | None:
    """The think time a scenario with many agents needs when the profile's is shorter; None: the profile's."""
    agents = len(scenario.fire_brigades) + len(scenario.civilians)
    values = profile.values().get(THINK_TIME)
    current = int(values[-1]) if values else None
    if agents > LARGE_SCENARIO_AGENTS and current is not None and current < LARGE_SCENARIO_THINK_MS:
        return LARGE_SCENARIO_THINK_MS
    return None


def plan_run(rcrs_home: str | os.PathLike[str], map_: str | os.PathLike[str], *,
             scenario: str | os.PathLike[str] | Scenario | None = None, profile: str = "fire-era",
             think_time_ms: int | None = None, port: int | None = None, timesteps: int = 300,
             run_dir: str | os.PathLike[str] | None = None, seed: int | None = None,
             ignition_lambda: float | None = None, connect_time_ms: int | None = None) -> LaunchPlan:
    """Check the checkout, map and scenario; choose the port and run directory. Starts nothing."""
    checkout = open_checkout(rcrs_home)
    source = resolve_map(map_, checkout)
    prof = load_profile(profile)
    areas = read_map_areas(source.gml)
    if isinstance(scenario, Scenario):
        scen, origin = scenario, "given scenario"
    elif scenario is not None:
        scen, origin = read_scenario(Path(scenario)), str(scenario)
    else:
        scen, origin = default_scenario(source.name, areas)
    check_scenario(scen, areas, source=origin)
    check_connect_time(source.name, connect_time_ms)
    if not scen.fire_brigades:
        raise ScenarioError(f"{origin} has no fire brigade slots: there would be nothing for our agent to do")
    components = list(SIMULATORS) + ([SAMPLE_CIVILIANS] if scen.civilians else [])
    left = unfilled_slots(scen, frozenset({"fire_brigades", "civilians"}))
    if left:
        raise ScenarioError(f"{origin}: agent slots nothing will fill (the kernel would wait for them): {left}; "
                            "use a scenario with only fire brigade and civilian slots")
    if timesteps < 1:
        raise KernelError(f"timesteps must be >= 1, got {timesteps}")
    if think_time_ms is None:
        think_time_ms = large_scenario_think_time(prof, scen)
    rd = Path(run_dir) if run_dir is not None else Path(tempfile.mkdtemp(prefix=f"firebrigade-kernel-{source.name}-"))
    rd = rd.resolve()
    settings = RunSettings(
        port=port if port is not None else free_port_pair(), timesteps=timesteps,
        log_path=str(rd / "logs" / "rescue.log.xz"), jar_dir=str(checkout.jars), map_dir=str(rd / "map"),
        seed=seed, think_time_ms=think_time_ms, ignition_lambda=ignition_lambda, connect_time_ms=connect_time_ms)
    return LaunchPlan(checkout, source, prof, scen, rd, settings, tuple(components))


def lay_out_run_dir(plan: LaunchPlan) -> None:
    """run_dir/config: the map's config + our overlay; run_dir/map: map.gml + the scenario; run_dir/logs."""
    rd = plan.run_dir
    rd.mkdir(parents=True, exist_ok=True)
    if plan.config_dir.exists():
        shutil.rmtree(plan.config_dir)
    shutil.copytree(plan.map_source.config, plan.config_dir)
    for p in plan.config_dir.rglob("*"):  # the source may be read-only; our copy must not be
        p.chmod(0o755 if p.is_dir() else 0o644)
    (plan.config_dir / OVERLAY).write_text(overlay_text(plan.profile, plan.settings), encoding="utf-8")
    (rd / "map").mkdir(exist_ok=True)
    gml = rd / "map" / "map.gml"
    gml.unlink(missing_ok=True)
    if plan.map_source.gml.suffix == ".xz":  # a shipped map: the kernel's GIS reads plain GML only
        unpack_gml(plan.map_source.gml, gml)
    else:
        try:
            gml.symlink_to(plan.map_source.gml)
        except OSError:
            shutil.copyfile(plan.map_source.gml, gml)
    write_scenario(plan.scenario, rd / "map" / "scenario.xml", comment=f"firebrigade run, profile {plan.profile.name}")
    if plan.log_dir.exists():
        shutil.rmtree(plan.log_dir)
    plan.log_dir.mkdir()
    (rd / "log4j.properties").write_text(LOG4J, encoding="utf-8")


class KernelHandle:
    """A running kernel. `.port` is the agent port; `.wait()` follows the run to its end; `.stop()` kills all."""

    def __init__(self, plan: LaunchPlan, java: str, connect_timeout_s: float) -> None:
        self.plan = plan
        self.port = plan.settings.port
        self.host = "127.0.0.1"
        self.brigades = len(plan.scenario.fire_brigades)
        self._java = java
        self._connect_timeout_s = connect_timeout_s
        self._procs: dict[str, subprocess.Popen] = {}
        self._outs: dict[str, Path] = {}
        self._kernel_log = KernelLog(plan.log_dir / "kernel.log")
        self._started = time.monotonic()
        self._startup_s = 0.0
        self._steps_s = 0.0
        self._result: KernelResult | None = None

    # -- start-up -----------------------------------------------------------------------------------------
    def _java_argv(self, heap_mb: int) -> list[str]:
        return [self._java, *JVM_FLAGS, f"-Xmx{heap_mb}m", "-Djava.awt.headless=true",
                f"-Dlog4j.configuration=file:{self.plan.run_dir / 'log4j.properties'}",
                f"-Dlog4j.log.dir={self.plan.log_dir}", "-cp", self.plan.checkout.classpath()]

    def _spawn(self, name: str, argv: list[str]) -> None:
        out = self.plan.log_dir / f"{name}.out"
        with open(out, "wb") as f:
            self._procs[name] = subprocess.Popen(
                argv, cwd=self.plan.run_dir, stdin=subprocess.DEVNULL, stdout=f, stderr=subprocess.STDOUT,
                start_new_session=True, preexec_fn=_die_with_parent)
        self._outs[name] = out
        log.debug("started %s (pid %d): %s", name, self._procs[name].pid, " ".join(argv))

    def _start(self, progress: Callable[[str], None]) -> None:
        cfg = self.plan.config_dir
        overlay = ["-c", str(cfg / OVERLAY)]
        self._spawn("kernel", self._java_argv(2048) + [
            "kernel.StartKernel", "-c", str(cfg / "kernel.cfg"), *overlay, "--nomenu", "--nogui", "--autorun"])
        # The kernel logs "Listening" just before it binds both ports; it waits for components only once it has.
        self._wait_for("kernel", lambda: self._kernel_log.update().up and _listening(self.port),
                       "to listen", self._kernel_log)
        progress(f"kernel listening on port {self.port}")
        listening = time.monotonic()
        sims = [c for c in self.plan.components if c.slot_field is None]
        agents = [c for c in self.plan.components if c.slot_field is not None]
        for c in sims + agents:
            self._spawn(c.name, self._java_argv(c.heap_mb) + [
                "rescuecore2.LaunchComponents", c.launch_arg(), "-c", str(cfg / c.config), *overlay, "--nogui"])
        logs = {c.name: ComponentLog(self._outs[c.name]) for c in sims + agents}
        for c in sims:
            self._wait_for(c.name, lambda t=logs[c.name]: t.update().connected >= 1, "to connect", logs[c.name])
            progress(f"{c.name} simulator connected")
        for c in agents:
            n = self._slots(c)
            self._wait_for(c.name, lambda t=logs[c.name], n=n: t.update().connected >= n,
                           f"to connect {n} agents", logs[c.name], may_exit=True)
            progress(f"{n} {c.name} agents connected")
        self._startup_s = time.monotonic() - self._started
        connected_s = time.monotonic() - listening
        self._check_joined_in_time()
        record_startup(self.plan.map_source.name, connected_s)  # only a valid start-up is a measurement

    def expected_joins(self) -> list[Expected]:
        """What must have joined before step 1: every simulator, and each civilian slot's agent."""
        return [Expected(f"{c.name} simulator" if c.slot_field is None else f"{c.name} agents",
                         "simulator" if c.slot_field is None else "agent", c.kernel_name,
                         1 if c.slot_field is None else self._slots(c))
                for c in self.plan.components]

    def _check_joined_in_time(self) -> None:
        """Each component said "success"; the kernel's own log must show it joined before step 1.

        The acknowledges may be logged a moment after the components' lines: wait for them (briefly).
        """
        expected = self.expected_joins()
        deadline = time.monotonic() + JOIN_GRACE_S
        while True:
            joins = read_joins(self._kernel_log.update().join_lines)
            if all_joined(joins, expected) or time.monotonic() > deadline:
                break
            time.sleep(POLL_S)
        raise_if_late(startup_problems(joins, expected), self.plan.settings.connect_time_ms)

    def startup_problems(self) -> list[str]:
        """From the whole kernel log: expected components late or missing, and agents (ours) that joined late."""
        joins = read_joins(self._kernel_log.update().join_lines)
        problems = startup_problems(joins, self.expected_joins())
        ours = [j for j in joins if j.kind == "agent" and j.late
                and j.name not in {c.kernel_name for c in self.plan.components}]
        if ours:
            problems.append(f"{len(ours)} fire brigade(s) joined at steps "
                            + ", ".join(str(j.step) for j in ours))
        return problems

    def _slots(self, c: Component) -> int:
        return len(getattr(self.plan.scenario, c.slot_field or ""))

    def _wait_for(self, name: str, ready: Callable[[], bool], what: str, out: LogTail, *,
                  may_exit: bool = False) -> None:
        """Poll until `ready()`; fail fast, with the tail of `out`, on a dead kernel or component."""
        deadline = time.monotonic() + self._connect_timeout_s
        proc = self._procs[name]
        kernel = self._kernel_log
        while not ready():
            if self._procs["kernel"].poll() is not None:
                raise ComponentConnectError(
                    f"the kernel exited (code {self._procs['kernel'].returncode}) while waiting for {name} {what}; "
                    f"tail of {self._outs['kernel']}:\n{LogTail(self._outs['kernel']).tail()}\n"
                    f"tail of {kernel.path}:\n{kernel.tail()}")
            if kernel.update().start_failed:
                why = (f"could not open port {self.port} or {self.port + 1} (in use)" if kernel.port_in_use
                       else "failed to start")
                raise ComponentConnectError(f"the kernel {why}; tail of {kernel.path}:\n{kernel.tail()}")
            if isinstance(out, ComponentLog) and out.crashed:
                raise ComponentConnectError(f"{name} crashed before it managed {what}; tail of {out.path}:\n"
                                            f"{out.tail()}")
            if proc.poll() is not None and not (may_exit and ready()):
                raise ComponentConnectError(f"{name} exited (code {proc.returncode}) before it managed {what}; "
                                            f"tail of {out.path}:\n{out.tail()}")
            if time.monotonic() > deadline:
                raise ComponentConnectError(f"{name} did not manage {what} within {self._connect_timeout_s:.0f} s; "
                                            f"tail of {out.path}:\n{out.tail()}")
            time.sleep(POLL_S)

    def pids(self) -> dict[str, int]:
        """Process ids of everything this handle started (component name -> pid)."""
        return {n: p.pid for n, p in self._procs.items()}

    # -- the run --------------------------------------------------------------------------------------------
    def steps_done(self) -> int:
        return self._kernel_log.update().steps

    def wait(self, timeout: float | None = None, *, progress: Callable[[int, float | None], None] | None = None,
             watch: subprocess.Popen | None = None, terms: bool = True) -> KernelResult:
        """Follow the run until the kernel's last step (or shutdown), then stop everything and report.

        `watch`: a process (our agent) whose early exit ends the run with a KernelRunError.
        `terms`: also split the final score into its building and civilian terms (replays the game log).
        """
        if self._result is not None:
            return self._result
        deadline = None if timeout is None else time.monotonic() + timeout
        total = self.plan.settings.timesteps
        last_seen = 0
        watch_gone = 0.0
        try:
            while True:
                klog = self._kernel_log.update()
                steps = klog.steps
                if progress is not None and steps != last_seen:
                    progress(steps, klog.scores[-1] if klog.scores else None)
                    last_seen = steps
                if klog.shut_down or steps >= total:
                    self._steps_s = time.monotonic() - self._started - self._startup_s
                    break
                kernel = self._procs["kernel"]
                if kernel.poll() is not None:
                    raise KernelRunError(f"the kernel exited (code {kernel.returncode}) after step {steps} of {total}; "
                                         f"tail of {self._kernel_log.path}:\n{self._kernel_log.tail()}")
                if watch is not None and watch.poll() is not None:
                    # The agent may see the shutdown a moment before the kernel's last lines are read.
                    watch_gone = watch_gone or time.monotonic()
                    if time.monotonic() - watch_gone > WATCH_GRACE_S:
                        raise KernelRunError(f"the agent command exited (code {watch.returncode}) at step {steps} "
                                             f"of {total}, before the run ended")
                if deadline is not None and time.monotonic() > deadline:
                    raise KernelRunError(f"the run did not end within {timeout:.0f} s (at step {steps} of {total})")
                time.sleep(POLL_S)
            self._await_shutdown()
        finally:
            self.stop()
        raise_if_late(self.startup_problems(), self.plan.settings.connect_time_ms)
        self._result = self._make_result(terms)
        return self._result

    def _await_shutdown(self) -> None:
        """After the last step the kernel writes and closes its game log; give it a moment to do so."""
        deadline = time.monotonic() + 10.0
        while not self._kernel_log.update().shut_down and time.monotonic() < deadline:
            if self._procs["kernel"].poll() is not None:
                break
            time.sleep(POLL_S)

    def _make_result(self, terms: bool) -> KernelResult:
        scores = list(self._kernel_log.update().scores)
        score = scores[-1] if scores else None
        result = KernelResult(
            score=score, steps=self.steps_done(), timesteps=self.plan.settings.timesteps, scores=scores,
            wall_time_s=time.monotonic() - self._started, startup_s=self._startup_s, steps_s=self._steps_s,
            run_dir=str(self.plan.run_dir),
            kernel_log=str(self._kernel_log.path), game_log=self.plan.settings.log_path,
            component_logs={k: str(v) for k, v in self._outs.items()})
        if terms and score is not None:
            self._add_terms(result)
        self._add_missed(result)
        return result

    @staticmethod
    def _add_missed(result: KernelResult) -> None:
        """Which brigade-steps had no command reach the kernel in time, from its command log."""
        try:
            missed = missed_steps(Path(result.game_log))
        except KernelRunError as exc:
            log.warning("could not count missed brigade-steps: %s", exc)
            return
        result.brigade_steps = missed.brigade_steps
        result.missed_brigade_steps = missed.total
        result.missed_by_brigade = {str(b): steps for b, steps in sorted(missed.missed.items())}

    def _add_terms(self, result: KernelResult) -> None:
        """Split the final score into its terms by replaying the game log (the kernel logs only the total)."""
        try:
            replayed = replay_scores(Path(result.game_log))
        except KernelRunError as exc:
            log.warning("could not split the score into its terms: %s", exc)
            return
        if not replayed:
            return
        last = replayed[-1].score
        if result.score is not None and abs(last.legacy - result.score) > 1e-6 * max(1.0, abs(result.score)):
            # Another score function (head profile: RSL21), or a log that ends early: say so, keep both.
            log.info("kernel score %.6f differs from the replayed legacy score %.6f", result.score, last.legacy)
        result.legacy_score = last.legacy
        result.building_damage = last.buildings
        result.building_term = last.building_term
        result.civilian_term = last.civilian_term
        result.civilians_alive = last.alive
        result.civilian_health = last.health
        result.civilians = last.n_civilians
        result.buildings_burning = replayed[-1].burning
        result.buildings_extinguished = replayed[-1].extinguished
        result.buildings_burnt_out = replayed[-1].burnt_out

    # -- shutting down --------------------------------------------------------------------------------------
    def stop(self) -> None:
        """Stop every process this handle started (SIGTERM to each process group, SIGKILL after a grace)."""
        alive = {n: p for n, p in self._procs.items() if p.poll() is None}
        for p in alive.values():
            _signal_group(p, signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        for p in alive.values():
            try:
                p.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
        for p in self._procs.values():
            _signal_group(p, signal.SIGKILL)  # also reaps anything the component forked
            if p.poll() is None:
                p.wait()

    def __enter__(self) -> KernelHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _signal_group(p: subprocess.Popen, sig: int) -> None:
    try:
        os.killpg(p.pid, sig)  # start_new_session made pid the group id
    except (ProcessLookupError, PermissionError):
        pass


def launch(rcrs_home: str | os.PathLike[str], map: str | os.PathLike[str], *,  # noqa: A002 - the issue's name
           scenario: str | os.PathLike[str] | Scenario | None = None, profile: str = "fire-era",
           think_time_ms: int | None = None, port: int | None = None, timesteps: int = 300,
           run_dir: str | os.PathLike[str] | None = None, netns: bool = False, seed: int | None = None,
           ignition_lambda: float | None = None, connect_time_ms: int | None = None,
           connect_timeout_s: float = 180.0, progress: Callable[[str], None] | None = None) -> KernelHandle:
    """Start a kernel, all simulators and the sample agents for every slot but the fire brigades.

    Returns once everything is connected; the kernel then waits for `handle.brigades` fire brigades on
    `handle.port` (host 127.0.0.1) and runs `timesteps` steps. `netns=True` first moves the calling thread
    (and so every process it starts) into a loopback-only network namespace: connect the agent from the
    same thread. If start-up fails, everything started so far is stopped before the error is raised.
    """
    open_checkout(rcrs_home)  # a checkout that is not built is the likelier mistake: say that first
    java = find_java()
    if netns:
        enter_loopback_namespace()
    attempts = 3 if port is None else 1
    for attempt in range(attempts):
        plan = plan_run(rcrs_home, map, scenario=scenario, profile=profile, think_time_ms=think_time_ms, port=port,
                        timesteps=timesteps, run_dir=run_dir, seed=seed, ignition_lambda=ignition_lambda,
                        connect_time_ms=connect_time_ms)
        lay_out_run_dir(plan)
        handle = KernelHandle(plan, java, connect_timeout_s)
        try:
            handle._start(progress or (lambda msg: log.info("%s", msg)))
            return handle
        except ComponentConnectError as exc:
            handle.stop()
            if "could not open port" in str(exc) and attempt + 1 < attempts:
                log.info("port %d taken meanwhile; trying another", plan.settings.port)
                continue
            raise
        except BaseException:
            handle.stop()
            raise
    raise AssertionError("unreachable")


def write_result(result: KernelResult, path: Path) -> None:
    """Atomically write the result as JSON."""
    atomic_write(path, json.dumps(result.to_json(), indent=1))


__all__ = ["Component", "KernelHandle", "KernelResult", "LaunchPlan", "launch", "plan_run", "lay_out_run_dir",
           "free_port_pair", "write_result"]
