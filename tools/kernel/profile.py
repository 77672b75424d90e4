"""Kernel profiles: config overlays laid over a map's own config in a run directory.

A profile is a world profile of sim_lite's (`sim_lite.world_profile`, files `sim_lite/profiles/<name>.cfg`):
the same object `FireEnv(profile=...)` reads, so both worlds mean the same by a name. Its kernel entries are
written after the map's files so its keys win; the run adds its own keys (port, log, steps, seed).
"""

from __future__ import annotations

from dataclasses import dataclass

from sim_lite.world_profile import (
    KERNEL_PROFILES,
    LEGACY_SCORE,
    ConfigEntry,
    ProfileError,
    WorldProfile,
    config_values,
    get_profile,
)
from sim_lite.world_profile import parse_cfg as _parse_cfg
from tools.kernel.errors import KernelError

PROFILES = KERNEL_PROFILES
Profile = WorldProfile  # the launcher's name for it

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
NO_IGNITIONS = 1e-12  # the smallest rate the ignition simulator takes: no random fire in any real run

__all__ = ["ConfigEntry", "LEGACY_SCORE", "Profile", "config_values"]


def parse_cfg(text: str, source: str = "profile") -> tuple[ConfigEntry, ...]:
    """Parse our overlay syntax; a malformed line is a KernelError naming it."""
    try:
        return _parse_cfg(text, source)
    except ProfileError as exc:
        raise KernelError(str(exc)) from None


def load_profile(name: str) -> WorldProfile:
    """The world profile `name`, which the kernel must be able to run (`paper` is sim_lite's only)."""
    try:
        profile = get_profile(name)
    except ProfileError:
        raise KernelError(f"unknown profile {name!r} (choose from {', '.join(PROFILES)})") from None
    if not profile.kernel:
        raise KernelError(f"profile {profile.name!r} exists in sim_lite only (the kernel's misc no longer lets "
                          f"fire hurt civilians); choose from {', '.join(PROFILES)}")
    return profile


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
    return profile.kernel_entries + run.entries()


def overlay_text(profile: Profile, run: RunSettings) -> str:
    head = [f"# written by firebrigade: profile {profile.name} + this run's settings; applied after the map's config"]
    return "\n".join(head + [e.line() for e in overlay_entries(profile, run)]) + "\n"
