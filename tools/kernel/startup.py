"""Did every component join before step 1? Read from the kernel's own log, and what start-up takes per map.

The kernel starts stepping once every expected agent and simulator connected, or once
``kernel.startup.connect-time`` has passed, whichever comes first. With too short a connect time it steps
without its fire simulator or civilians, and such a run looks normal from outside (the launcher still sees
each component's "success"). The kernel's log says what happened: it logs ``Timestep N`` when step N
starts, ``Simulator 'NAME' id K … connected`` / ``Simulator K … acknowledged`` and ``Agent 'CLASS' id K …
connected`` / ``Agent K … acknowledged`` as components join. A simulator counts as joined at its
acknowledge (only then does the kernel send it commands and fetch its updates); an agent at its connect
(the kernel starts stepping as soon as every agent slot is taken, and logs the last acknowledge after
``Timestep 1``). The step is the one running then (0: before step 1).

The start-up the launcher measured (kernel listening until the last simulator and civilian connected) is
kept per map in a small JSON file, so a ``--connect-time`` shorter than that can be refused before a run.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

from agent.atomic import atomic_write
from tools.kernel.errors import StartupError

_STEP_STARTED = re.compile(r"INFO kernel\s*: Timestep (\d+)$")
_CONNECTED = re.compile(r"INFO kernel\s*: (Simulator|Agent) '([^']*)' id (\d+) .* connected$")
_ACKNOWLEDGED = re.compile(r"INFO kernel\s*: (Simulator|Agent) (\d+) .* acknowledged$")


@dataclass(frozen=True)
class Join:
    """One component the kernel added: `name` is what it calls itself (a simulator's name, an agent's class)."""

    kind: str  # "simulator" or "agent"
    name: str
    id: int  # the kernel's simulator number, or the agent's entity id
    step: int  # the step running when it was acknowledged; 0 = before step 1

    @property
    def late(self) -> bool:
        return self.step > 0


def is_join_line(line: str) -> bool:
    """Whether `line` matters to `read_joins` (a step start, a connect or an acknowledge)."""
    return bool(_STEP_STARTED.match(line) or _CONNECTED.match(line) or _ACKNOWLEDGED.match(line))


def read_joins(lines: Iterable[str]) -> list[Join]:
    """Every acknowledged component of a kernel log, in log order, with the step it joined at."""
    step = 0
    names: dict[tuple[str, int], str] = {}
    joins: list[Join] = []
    for line in lines:
        line = line.rstrip("\r\n")
        if m := _STEP_STARTED.match(line):
            step = int(m.group(1))
        elif m := _CONNECTED.match(line):
            kind, name, ident = m.group(1).lower(), m.group(2), int(m.group(3))
            if kind == "agent":  # the kernel starts once every agent slot is taken, before the last acknowledge
                joins.append(Join(kind, name, ident, step))
            else:
                names[(kind, ident)] = name
        elif (m := _ACKNOWLEDGED.match(line)) and m.group(1) == "Simulator":
            ident = int(m.group(2))  # a simulator counts from its acknowledge: only then is it sent commands
            joins.append(Join("simulator", names.get(("simulator", ident), "?"), ident, step))
    return joins


@dataclass(frozen=True)
class Expected:
    """A component the run needs before step 1: `label` names it in messages; `count` instances of `name`."""

    label: str
    kind: str
    name: str
    count: int = 1


def _steps(steps: list[int]) -> str:
    lo, hi = min(steps), max(steps)
    return f"step {lo}" if lo == hi else f"steps {lo}-{hi}"


def startup_problems(joins: Iterable[Join], expected: Iterable[Expected]) -> list[str]:
    """One phrase per expected component that joined late or not at all (empty: a valid start-up)."""
    joins = list(joins)
    problems = []
    for e in expected:
        mine = [j for j in joins if j.kind == e.kind and j.name == e.name]
        late = sorted(j.step for j in mine if j.late)
        missing = e.count - len(mine)
        if e.count == 1:
            if late:
                problems.append(f"{e.label} joined at step {late[0]}")
            elif missing > 0:
                problems.append(f"{e.label} never joined")
            continue
        if late:
            problems.append(f"{len(late)} of {e.count} {e.label} joined at {_steps(late)}")
        if missing > 0:
            problems.append(f"{missing} of {e.count} {e.label} never joined")
    return problems


def all_joined(joins: Iterable[Join], expected: Iterable[Expected]) -> bool:
    """Whether every expected component has joined, in time or not."""
    joins = list(joins)
    return all(sum(1 for j in joins if j.kind == e.kind and j.name == e.name) >= e.count for e in expected)


def raise_if_late(problems: list[str], connect_time_ms: int | None = None) -> None:
    """The one message of an invalid start-up: `StartupError`, one line naming each late component."""
    if problems:
        hint = (f" (--connect-time {connect_time_ms} ms is too short)" if connect_time_ms is not None
                else " (the kernel's connect time ran out first)")
        raise StartupError("invalid run: the kernel started stepping before every component joined: "
                           + "; ".join(problems) + hint)


def check_startup(lines: Iterable[str], expected: Iterable[Expected], *, connect_time_ms: int | None = None) -> None:
    """Raise `StartupError` (one line) if any expected component joined late or never."""
    raise_if_late(startup_problems(read_joins(lines), expected), connect_time_ms)


# ------------------------------------------------------------------------------ measured start-up per map


def startup_file() -> Path:
    """Where measured start-ups are kept: $FIREBRIGADE_STARTUP_FILE, else the user's cache folder."""
    explicit = os.environ.get("FIREBRIGADE_STARTUP_FILE")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "firebrigade" / "kernel-startup.json"


def measured_startups(path: Path | None = None) -> dict[str, float]:
    """Map name -> the longest start-up (seconds, kernel listening to all connected) measured so far."""
    path = path or startup_file()
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError):
        return {}  # nothing measured yet (or an unreadable file): nothing to refuse on
    if not isinstance(data, Mapping):
        return {}
    return {str(k): float(v) for k, v in data.items() if isinstance(v, (int, float))}


def record_startup(map_name: str, seconds: float, path: Path | None = None) -> None:
    """Keep the longest start-up seen for `map_name` (a slow start-up is the one a connect time must cover)."""
    path = path or startup_file()
    known = measured_startups(path)
    if seconds <= known.get(map_name, 0.0):
        return
    known[map_name] = round(float(seconds), 3)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, json.dumps(known, indent=1, sort_keys=True) + "\n")
    except OSError:
        pass  # a read-only home must not fail a run; the check after the run still holds


def check_connect_time(map_name: str, connect_time_ms: int | None, path: Path | None = None) -> None:
    """Refuse a connect time shorter than the start-up measured for the map on this machine."""
    if connect_time_ms is None:
        return
    measured = measured_startups(path).get(map_name)
    if measured is not None and connect_time_ms < measured * 1000.0:
        raise StartupError(f"--connect-time {connect_time_ms} ms is shorter than the start-up measured for map "
                           f"{map_name} ({measured * 1000.0:.0f} ms): the kernel would start stepping before its "
                           "simulators and civilians joined")
