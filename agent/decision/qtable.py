"""The Q-table: 270 situations × 4 actions of float64, with everything needed to trust it later.

One file, ``.npz``, holding ``q`` (float64 [270, 4]), ``visits`` (int64 [270, 4], how many SARSA updates each
entry received; optional when loading, files written before it existed read as all-zero counts) and ``meta``
(a 0-d unicode array with a JSON object). The JSON records the format version, the state layout and feature definition, the bin edges, the
action names, α, γ, the ε schedule and provenance (lessons, episodes, seed, scores …). Writing goes to a
temporary file in the same folder, then an atomic rename, so a crash never leaves half a table.

Loading checks everything it can and raises `QTableError` naming the file and the problem: not a zip/npz,
missing arrays, wrong shape or dtype, non-finite values, unknown format version, a different state layout or
feature definition, different action names, or bin edges other than the caller expects.

**Greedy choice and unvisited entries** (`QTable.greedy`, the one place of this rule). A zero table's
entries are 0 while every reward is ≤ 0, so an entry never updated looks better than every learnt one, and an
all-zero row would go to action 0 (``extinguish_easiest``) by index order — measured: ~10 % of held-out
decisions hit such rows with the old rule, and in visited states untried actions won by being 0. So an
entry is *known* when it was updated (``visits > 0``) or holds a value (``!= 0``: set by hand, or loaded from a
table without counts); the greedy action is the best known one (ties to the lowest index), and a state with
no known entry takes ``default_action`` (stored in the metadata; default ``extinguish_nearest_to_civilian``,
the best fixed strategy over our held-out evaluation, seed §5.1's Table 1 analogue in the README).
"""

from __future__ import annotations

import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agent.atomic import atomic_write
from agent.decision.actions import ACTIONS, NEAREST_TO_CIVILIAN
from agent.decision.features import FEATURE_DEFINITION, FEATURE_LAYOUT, NUM_ACTIONS, NUM_STATES, FeatureBins
from agent.decision.reward import reward_reading

FORMAT = "firebrigade-qtable"
FORMAT_VERSION = 1


class QTableError(Exception):
    """A Q-table file that cannot be used; the message names the file and what is wrong."""


@dataclass
class EpsilonSchedule:
    """ε-greedy exploration: ε starts at `initial`, is multiplied by `decay` per episode, never below `floor`."""

    initial: float = 1.0
    decay: float = 0.9  # seed §5.1: ε ← ε · 0.9 per episode
    floor: float = 0.0
    current: float = 1.0

    def to_json(self) -> dict:
        return {"initial": self.initial, "decay": self.decay, "floor": self.floor, "current": self.current}

    @staticmethod
    def from_json(data: dict) -> EpsilonSchedule:
        return EpsilonSchedule(**{k: float(data[k]) for k in ("initial", "decay", "floor", "current")})


@dataclass(eq=False)
class QTable:
    values: np.ndarray  # float64 [NUM_STATES, NUM_ACTIONS]
    bins: FeatureBins = field(default_factory=FeatureBins.default)
    actions: tuple[str, ...] = ACTIONS
    alpha: float = 0.7
    gamma: float = 0.5
    epsilon: EpsilonSchedule = field(default_factory=EpsilonSchedule)
    provenance: dict[str, Any] = field(default_factory=dict)
    visits: np.ndarray | None = None  # int64 [NUM_STATES, NUM_ACTIONS]: SARSA updates per entry (None: zeros)
    default_action: int = NEAREST_TO_CIVILIAN  # greedy action of a state with no known entry (module docstring)
    reward: str = "paper"  # the `agent.decision.reward` reading the table learns with (READINGS)
    min_visits: int = 1  # updates before a learnt entry counts as known (module docstring)

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=np.float64)
        if values.shape != (NUM_STATES, NUM_ACTIONS):
            raise ValueError(f"Q values must have shape {(NUM_STATES, NUM_ACTIONS)}, got {values.shape}")
        self.values = values
        self.actions = tuple(self.actions)
        visits = np.zeros(values.shape, dtype=np.int64) if self.visits is None else np.asarray(self.visits)
        if visits.shape != values.shape:
            raise ValueError(f"visit counts must have shape {values.shape}, got {visits.shape}")
        self.visits = visits.astype(np.int64, copy=False)
        if not 0 <= int(self.default_action) < NUM_ACTIONS:
            raise ValueError(f"default action {self.default_action} outside 0..{NUM_ACTIONS - 1}")
        self.default_action = int(self.default_action)
        reward_reading(self.reward)  # a ValueError naming the known readings if unknown
        if int(self.min_visits) < 1:
            raise ValueError(f"min_visits must be ≥ 1, got {self.min_visits}")
        self.min_visits = int(self.min_visits)

    @staticmethod
    def zeros(bins: FeatureBins | None = None, **kwargs: Any) -> QTable:
        """The seed's starting table (§5.1: "the initial Q-Table is set to zero")."""
        return QTable(np.zeros((NUM_STATES, NUM_ACTIONS)), bins=bins or FeatureBins.default(), **kwargs)

    def copy(self) -> QTable:
        return QTable(
            self.values.copy(),
            bins=self.bins,
            actions=self.actions,
            alpha=self.alpha,
            gamma=self.gamma,
            epsilon=EpsilonSchedule(**self.epsilon.to_json()),
            provenance=json.loads(json.dumps(self.provenance)),
            visits=self.visits.copy(),
            default_action=self.default_action,
            reward=self.reward,
            min_visits=self.min_visits,
        )

    def known(self, state: int) -> np.ndarray:
        """Which actions of a state carry information: updated `min_visits` times, or (never updated) holding
        a value set by hand or loaded from a table without counts."""
        v = self.visits[state]
        return (v >= self.min_visits) | ((v == 0) & (self.values[state] != 0.0))

    def greedy(self, state: int) -> int:
        """Best known action of a state, ties to the lowest index; no known action → `default_action`."""
        known = self.known(state)
        if not known.any():
            return self.default_action
        return int(np.argmax(np.where(known, self.values[state], -np.inf)))

    def greedy_actions(self) -> np.ndarray:
        """`greedy` of every state, as an int array [NUM_STATES]."""
        known = (self.visits >= self.min_visits) | ((self.visits == 0) & (self.values != 0.0))
        best = np.argmax(np.where(known, self.values, -np.inf), axis=1)
        return np.where(known.any(axis=1), best, self.default_action)

    # ---- the world the table was trained in (provenance "world") --------------------------------------
    @property
    def world_profile(self) -> str | None:
        """The world profile (`sim_lite.world_profile`) the table was last trained in, None if unknown.

        Tables from before the profiles were recorded: one fine-tuned on the kernel played its fire-era
        profile, one trained by sim_lite alone played sim_lite's only world then, today's `paper`."""
        world = self.provenance.get("world")
        if isinstance(world, dict) and isinstance(world.get("profile"), str):
            return world["profile"]
        if isinstance(self.provenance.get("finetune"), dict):
            return "fire-era"
        if self.provenance.get("simulator") == "sim_lite":
            return "paper"
        return None

    def record_world(self, profile: str, **details: Any) -> None:
        """Record in the provenance the world the table is being trained in (profile name, how it perceived,
        which simulator …); a different earlier world is kept under "before"."""
        world: dict[str, Any] = {"profile": profile, **details}
        previous = self.provenance.get("world")
        if isinstance(previous, dict):
            if {k: v for k, v in previous.items() if k != "before"} == world:
                return  # the same world again (every fine-tuning episode): keep what came before it
            world["before"] = previous
        self.provenance["world"] = world

    def metadata(self) -> dict:
        return {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "states": NUM_STATES,
            "feature_layout": [list(x) for x in FEATURE_LAYOUT],
            "feature_definition": FEATURE_DEFINITION,
            "bins": self.bins.to_json(),
            "actions": list(self.actions),
            "alpha": self.alpha,
            "gamma": self.gamma,
            "epsilon": self.epsilon.to_json(),
            "default_action": self.actions[self.default_action],
            "reward": self.reward,
            "min_visits": self.min_visits,
            "provenance": self.provenance,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write atomically (temp file in the same folder + rename). Returns the path written."""
        path = Path(path)
        if not np.isfinite(self.values).all():
            # load() would refuse it; better to fail now, while the previous file is still intact.
            raise QTableError(f"Q-table {path}: not saved, {int((~np.isfinite(self.values)).sum())} values are "
                              "NaN or infinite")
        try:
            meta = json.dumps(self.metadata(), sort_keys=True, allow_nan=False, default=_json_default)
        except (TypeError, ValueError) as exc:
            raise QTableError(f"Q-table {path}: not saved, metadata is not JSON ({exc})") from None
        buf = io.BytesIO()
        np.savez(buf, q=self.values, visits=self.visits, meta=np.array(meta))
        return atomic_write(path, buf.getvalue())

    @staticmethod
    def load(path: str | os.PathLike, expect_bins: FeatureBins | None = None) -> QTable:
        """Read a table written by `save`; `expect_bins` (optional) must equal the stored bin edges."""
        path = Path(path)

        def fail(what: str) -> QTableError:
            return QTableError(f"Q-table {path}: {what}")

        try:
            if not zipfile.is_zipfile(path):  # a bare .npy, a pickle or any other file: say so, not numpy's advice
                if not path.exists():
                    raise fail("file not found")
                if path.is_dir():
                    raise fail("is a directory, not a Q-table file")
                raise fail("damaged or not an .npz file (a firebrigade Q-table is an .npz archive of q, visits "
                           "and meta, as `firebrigade train` writes it)")
            with np.load(path, allow_pickle=False) as data:
                names = set(data.files)
                if not {"q", "meta"} <= names:
                    raise fail(f"not a firebrigade Q-table (arrays {sorted(names)}, need 'q' and 'meta')")
                values = data["q"]
                visits = data["visits"] if "visits" in names else None
                meta_text = str(data["meta"][()])
        except QTableError:
            raise
        except FileNotFoundError:
            raise fail("file not found") from None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
            raise fail(f"damaged or not an .npz file ({type(exc).__name__}: {exc})") from None

        try:
            meta = json.loads(meta_text)
        except json.JSONDecodeError as exc:
            raise fail(f"metadata is not valid JSON ({exc})") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise fail("metadata does not describe a firebrigade Q-table")
        if meta.get("format_version") != FORMAT_VERSION:
            raise fail(f"unknown format version {meta.get('format_version')!r} (this code reads {FORMAT_VERSION})")
        if values.dtype != np.float64 or values.shape != (NUM_STATES, NUM_ACTIONS):
            raise fail(f"Q values are {values.dtype} {values.shape}, expected float64 {(NUM_STATES, NUM_ACTIONS)}")
        if not np.isfinite(values).all():
            raise fail(f"{int((~np.isfinite(values)).sum())} Q values are NaN or infinite")
        if visits is not None and (visits.dtype.kind not in "iu" or visits.shape != values.shape
                                   or (visits < 0).any()):
            raise fail(f"visit counts are {visits.dtype} {visits.shape}, expected non-negative integers "
                       f"{(NUM_STATES, NUM_ACTIONS)}")
        layout = [list(x) for x in FEATURE_LAYOUT]
        if meta.get("feature_layout") != layout or meta.get("states") != NUM_STATES:
            raise fail(f"state layout {meta.get('feature_layout')!r} differs from this code's {layout!r}")
        if meta.get("feature_definition") != FEATURE_DEFINITION:
            raise fail(
                f"feature definition {meta.get('feature_definition')!r} differs from this code's {FEATURE_DEFINITION!r}"
            )
        if meta.get("actions") != list(ACTIONS):
            raise fail(f"actions {meta.get('actions')!r} differ from this code's {list(ACTIONS)!r}")
        try:
            bins = FeatureBins.from_json(meta["bins"])
            epsilon = EpsilonSchedule.from_json(meta["epsilon"])
            alpha, gamma = float(meta["alpha"]), float(meta["gamma"])
            default_action = list(ACTIONS).index(meta.get("default_action", ACTIONS[NEAREST_TO_CIVILIAN]))
            reward = reward_reading(str(meta.get("reward", "paper"))).name
            min_visits = int(meta.get("min_visits", 1))
        except (KeyError, TypeError, ValueError) as exc:
            raise fail(f"bad metadata: {exc}") from None
        if expect_bins is not None and bins != expect_bins:
            raise fail(f"feature bins {bins.to_json()} differ from the expected {expect_bins.to_json()}")
        provenance = meta.get("provenance", {})
        if not isinstance(provenance, dict):
            raise fail("provenance must be a JSON object")
        return QTable(values.copy(), bins=bins, actions=tuple(ACTIONS), alpha=alpha, gamma=gamma,
                      epsilon=epsilon, provenance=provenance,
                      visits=None if visits is None else visits.astype(np.int64), default_action=default_action,
                      reward=reward, min_visits=min_visits)


def _json_default(obj: Any) -> Any:
    """Provenance often carries numpy scalars/arrays and paths: store them as plain JSON."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")
