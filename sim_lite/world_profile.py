"""World profiles: one name for one world, the same object for the kernel launcher and for sim_lite.

A profile is a config overlay of ours, `sim_lite/profiles/<name>.cfg` ("key: value", "key +: value" appends),
laid over a map's own config. The kernel launcher (`firebrigade kernel --profile P`, `tools.kernel.profile`)
writes its kernel keys into the run directory; `FireEnv(profile=P)` reads the keys that shape sim_lite's world
from the same object:

| key | sim_lite |
|---|---|
| `ignition.random.lambda` | the ignition simulator's random rate (absent: the caller's, staged fires only by default) |
| `score.function` | which score is the profile's (`WorldProfile.score`; absent: the map's own) |
| `sim_lite.civilians.fire-damage` | civilians take fire damage, as before 2021 (absent: false, today's misc) |
| `sim_lite.extends` | start from another profile's entries (sim_lite-only line, never written for the kernel) |

Every other key a profile sets must be listed in `KERNEL_ONLY_KEYS` with the reason sim_lite does not model
it, so a key added on one side cannot silently mean nothing on the other (tests/sim_lite/test_world_profile).

Profiles: `head` (the map's config as today's rcrs-server ships it), `fire-era` (the launcher's fast,
headless world: legacy score, random ignitions, today's misc, which never lets fire hurt a civilian), and
`paper` (sim_lite only: `fire-era` with fire-damaged civilians, the world of the seed's kernel; before the
profiles were shared, sim_lite called it `fire_era`, a name still accepted with a warning).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from functools import cache
from importlib import resources

log = logging.getLogger(__name__)

PROFILE_NAMES = ("head", "fire-era", "paper")
KERNEL_PROFILES = ("head", "fire-era")  # the ones the real kernel can run
DEFAULT_PROFILE = "paper"  # sim_lite's default world (the tables' training world before issue 12's retraining)
#: Names from before the profiles were shared, and the profile each meant.
OLD_NAMES = {"fire_era": "paper"}

IGNITION_LAMBDA = "ignition.random.lambda"
SCORE_FUNCTION = "score.function"
CIVILIAN_FIRE_DAMAGE = "sim_lite.civilians.fire-damage"
EXTENDS = "sim_lite.extends"
SIM_LITE_PREFIX = "sim_lite."
LEGACY_SCORE = "rescuecore2.standard.score.LegacyScoreFunction"
RSL21_SCORE = "rescuecore2.standard.score.RSL21ScoreFunction"
#: Keys sim_lite reads from a profile.
SIM_LITE_KEYS = frozenset((IGNITION_LAMBDA, SCORE_FUNCTION, CIVILIAN_FIRE_DAMAGE, EXTENDS))
#: Keys only the kernel reads, and why sim_lite has nothing to do with them.
KERNEL_ONLY_KEYS = {
    "kernel.agents.think-time": "sim_lite has no wall clock: every brigade acts every step",
    "kernel.commandcollectors": "sim_lite has no wall clock: a step ends when every brigade has acted",
    "kernel.startup.connect-time": "sim_lite has no start-up",
    "collapse.create-road-blockages": "sim_lite has no blockades (the profile turns them off on the kernel)",
}


class ProfileError(ValueError):
    """An unknown profile name or a malformed profile file; the message names which."""


@dataclass(frozen=True)
class ConfigEntry:
    key: str
    value: str
    append: bool = False

    def line(self) -> str:
        return f"{self.key} {'+:' if self.append else ':'} {self.value}"


def config_values(entries: tuple[ConfigEntry, ...] | list[ConfigEntry]) -> dict[str, list[str]]:
    """What the entries leave each key set to, as the kernel's Config reads them (set replaces, +: appends)."""
    out: dict[str, list[str]] = {}
    for e in entries:
        out[e.key] = [*out.get(e.key, []), e.value] if e.append else [e.value]
    return out


def parse_cfg(text: str, source: str = "profile") -> tuple[ConfigEntry, ...]:
    """Parse our overlay syntax; a malformed line is a ProfileError naming it."""
    entries = []
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        key, sep, value = line.partition(":")
        append = key.endswith("+")
        key = key.removesuffix("+").strip()
        if not sep or not key or " " in key or not value.strip():
            raise ProfileError(f"{source}:{n}: expected 'key: value' or 'key +: value', got {raw!r}")
        entries.append(ConfigEntry(key, value.strip(), append))
    return tuple(entries)


@dataclass(frozen=True, eq=False)
class WorldProfile:
    """One named world: its config overlay and what sim_lite makes of it (see the module docstring)."""

    name: str
    entries: tuple[ConfigEntry, ...]  # after `sim_lite.extends` is resolved

    def values(self) -> dict[str, list[str]]:
        return config_values(self.entries)

    def _last(self, key: str) -> str | None:
        v = self.values().get(key)
        return v[-1] if v else None

    @property
    def kernel(self) -> bool:
        """Whether the real kernel can run this world."""
        return self.name in KERNEL_PROFILES

    @property
    def kernel_entries(self) -> tuple[ConfigEntry, ...]:
        """The overlay the kernel reads: every entry but sim_lite's own."""
        return tuple(e for e in self.entries if not e.key.startswith(SIM_LITE_PREFIX))

    @property
    def ignition_lambda(self) -> float | None:
        """`ignition.random.lambda` of the profile; None where the map's own (or the caller's) applies."""
        raw = self._last(IGNITION_LAMBDA)
        if raw is None:
            return None
        try:
            return float(raw)
        except ValueError:
            raise ProfileError(f"profile {self.name}: {IGNITION_LAMBDA}={raw!r} is not a number") from None

    def ignition_rate(self, map_lambda: float) -> float:
        """The random ignition rate on a map whose own config sets `map_lambda`: the profile's overlay wins,
        as it does on the kernel."""
        lam = self.ignition_lambda
        return float(map_lambda) if lam is None else lam

    @property
    def score(self) -> str | None:
        """'legacy' or 'rsl21': the score function the profile selects; None where the map's own applies."""
        raw = self._last(SCORE_FUNCTION)
        if raw is None:
            return None
        if "Legacy" in raw:
            return "legacy"
        if "RSL21" in raw:
            return "rsl21"
        raise ProfileError(f"profile {self.name}: {SCORE_FUNCTION}={raw!r} is a score sim_lite does not compute")

    @property
    def civilian_fire_damage(self) -> bool:
        raw = (self._last(CIVILIAN_FIRE_DAMAGE) or "false").lower()
        if raw not in ("true", "false"):
            raise ProfileError(f"profile {self.name}: {CIVILIAN_FIRE_DAMAGE}={raw!r} is not true or false")
        return raw == "true"

    @property
    def civilian_model(self) -> str:
        """`sim_lite.civilians` model: 'paper' (fire hurts, fire-era refuges) or 'head' (today's misc)."""
        return "paper" if self.civilian_fire_damage else "head"

    def __repr__(self) -> str:
        return f"WorldProfile({self.name!r})"


def canonical_name(name: str) -> str:
    """A profile name, old names mapped (with a warning); ProfileError for an unknown one."""
    if name in OLD_NAMES:
        new = OLD_NAMES[name]
        log.warning("profile %r is sim_lite's old name of %r (fire hurts civilians); the kernel's world is "
                    "'fire-era'", name, new)
        return new
    if name not in PROFILE_NAMES:
        raise ProfileError(f"unknown profile {name!r} (choose from {', '.join(PROFILE_NAMES)})")
    return name


@cache
def _load(name: str) -> WorldProfile:
    text = resources.files("sim_lite").joinpath("profiles", f"{name}.cfg").read_text(encoding="utf-8")
    entries = parse_cfg(text, f"profiles/{name}.cfg")
    base = [e for e in entries if e.key == EXTENDS]
    if base:
        parent = base[-1].value
        if parent == name or parent not in PROFILE_NAMES:
            raise ProfileError(f"profiles/{name}.cfg: {EXTENDS}: {parent!r} is not another profile")
        entries = _load(parent).entries + tuple(e for e in entries if e.key != EXTENDS)
    return WorldProfile(name, entries)


def get_profile(profile: str | WorldProfile) -> WorldProfile:
    """The one `WorldProfile` object of a name (the same object on every call)."""
    if isinstance(profile, WorldProfile):
        return profile
    return _load(canonical_name(profile))


def check_played_in(trained: str | None, played: str | WorldProfile, what: str = "Q-table") -> bool:
    """Warn (and return False) when a table trained in profile `trained` is played in another world."""
    here = get_profile(played).name
    if trained is None:
        log.warning("%s records no world profile; it is played in %r", what, here)
        return False
    if canonical_name(trained) != here:
        log.warning("%s was trained in profile %r but is played in %r: what it learnt may not hold here",
                    what, trained, here)
        return False
    return True


__all__ = [
    "PROFILE_NAMES", "KERNEL_PROFILES", "DEFAULT_PROFILE", "OLD_NAMES", "SIM_LITE_KEYS", "KERNEL_ONLY_KEYS",
    "ConfigEntry", "WorldProfile", "ProfileError", "config_values", "parse_cfg", "get_profile",
    "canonical_name", "check_played_in",
]
