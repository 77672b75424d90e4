"""Kernel profiles: config overlays laid over a map's own config in a run directory.

A profile is a small `.cfg` file of ours in `tools/kernel/profiles/` ("key: value", "key +: value" appends),
written after the map's files so its keys win. The run adds its own keys (port, log, steps, seed).
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources

from tools.kernel.errors import KernelError

PROFILES = ("fire-era", "head")

# Key names the kernel and simulators read (rcrs-server config keys).
SCORE_FUNCTION = "score.function"
THINK_TIME = "kernel.agents.think-time"
COMMAND_COLLECTORS = "kernel.commandcollectors"
CONNECT_TIME = "kernel.startup.connect-time"
IGNITION_LAMBDA = "ignition.random.lambda"
TIMESTEPS = "kernel.timesteps"
PORT = "kernel.port"
HOST = "kernel.host"
LOG_NAME = "kernel.logname"
JAR_DIR = "loadabletypes.inspect.dir"
MAP_DIR = "gis.map.dir"
MAP_FILE = "gis.map.file"
SCENARIO_FILE = "gis.map.scenario"
SEED = "random.seed"
LEGACY_SCORE = "rescuecore2.standard.score.LegacyScoreFunction"
NO_IGNITIONS = 1e-12  # the smallest rate the ignition simulator takes: no random fire in any real run


@dataclass(frozen=True)
class ConfigEntry:
    key: str
    value: str
    append: bool = False

    def line(self) -> str:
        return f"{self.key} {'+:' if self.append else ':'} {self.value}"


@dataclass(frozen=True)
class Profile:
    name: str
    entries: tuple[ConfigEntry, ...]

    def values(self) -> dict[str, list[str]]:
        return config_values(self.entries)


def config_values(entries: tuple[ConfigEntry, ...] | list[ConfigEntry]) -> dict[str, list[str]]:
    """What the entries leave each key set to, as the kernel's Config reads them (set replaces, +: appends)."""
    out: dict[str, list[str]] = {}
    for e in entries:
        out[e.key] = [*out.get(e.key, []), e.value] if e.append else [e.value]
    return out


def parse_cfg(text: str, source: str = "profile") -> tuple[ConfigEntry, ...]:
    """Parse our overlay syntax; a malformed line is a KernelError naming it."""
    entries = []
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        key, sep, value = line.partition(":")
        append = key.endswith("+")
        key = key.removesuffix("+").strip()
        if not sep or not key or " " in key or not value.strip():
            raise KernelError(f"{source}:{n}: expected 'key: value' or 'key +: value', got {raw!r}")
        entries.append(ConfigEntry(key, value.strip(), append))
    return tuple(entries)


def load_profile(name: str) -> Profile:
    if name not in PROFILES:
        raise KernelError(f"unknown profile {name!r} (choose from {', '.join(PROFILES)})")
    text = resources.files("tools.kernel").joinpath("profiles", f"{name}.cfg").read_text(encoding="utf-8")
    return Profile(name, parse_cfg(text, f"profiles/{name}.cfg"))


@dataclass(frozen=True)
class RunSettings:
    """The keys a single run sets on top of the profile."""

    port: int
    timesteps: int
    log_path: str
    jar_dir: str
    map_dir: str
    seed: int | None = None
    think_time_ms: int | None = None
    ignition_lambda: float | None = None
    connect_time_ms: int | None = None

    def entries(self) -> tuple[ConfigEntry, ...]:
        out = [
            ConfigEntry(HOST, "127.0.0.1"),
            ConfigEntry(PORT, str(self.port)),
            ConfigEntry(TIMESTEPS, str(self.timesteps)),
            ConfigEntry(LOG_NAME, self.log_path),
            ConfigEntry(JAR_DIR, self.jar_dir),
            ConfigEntry(MAP_DIR, self.map_dir),
            ConfigEntry(MAP_FILE, "map.gml"),
            ConfigEntry(SCENARIO_FILE, "scenario.xml"),
        ]
        if self.seed is not None:
            out.append(ConfigEntry(SEED, str(self.seed)))
        if self.think_time_ms is not None:
            out.append(ConfigEntry(THINK_TIME, str(self.think_time_ms)))
        if self.ignition_lambda is not None:
            if not self.ignition_lambda >= 0:
                raise KernelError(f"ignition rate must be >= 0, got {self.ignition_lambda}")
            # The ignition simulator's Poisson generator refuses a mean of 0 (its thread dies): "none" is tiny.
            out.append(ConfigEntry(IGNITION_LAMBDA, repr(max(float(self.ignition_lambda), NO_IGNITIONS))))
        if self.connect_time_ms is not None:
            out.append(ConfigEntry(CONNECT_TIME, str(self.connect_time_ms)))
        return tuple(out)


def overlay_entries(profile: Profile, run: RunSettings) -> tuple[ConfigEntry, ...]:
    return profile.entries + run.entries()


def overlay_text(profile: Profile, run: RunSettings) -> str:
    head = [f"# written by firebrigade: profile {profile.name} + this run's settings; applied after the map's config"]
    return "\n".join(head + [e.line() for e in overlay_entries(profile, run)]) + "\n"
