"""The Q-table: 270 situations × 4 actions of float64, with everything needed to trust it later.

One file, ``.npz``, holding two arrays: ``q`` (float64 [270, 4]) and ``meta`` (a 0-d unicode array with a JSON
object). The JSON records the format version, the state layout and feature definition, the bin edges, the
action names, α, γ, the ε schedule and provenance (lessons, episodes, seed, scores …). Writing goes to a
temporary file in the same folder, then an atomic rename, so a crash never leaves half a table.

Loading checks everything it can and raises `QTableError` naming the file and the problem: not a zip/npz,
missing arrays, wrong shape or dtype, non-finite values, unknown format version, a different state layout or
feature definition, different action names, or bin edges other than the caller expects.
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
from agent.decision.actions import ACTIONS
from agent.decision.features import FEATURE_DEFINITION, FEATURE_LAYOUT, NUM_ACTIONS, NUM_STATES, FeatureBins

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

    def __post_init__(self) -> None:
        values = np.asarray(self.values, dtype=np.float64)
        if values.shape != (NUM_STATES, NUM_ACTIONS):
            raise ValueError(f"Q values must have shape {(NUM_STATES, NUM_ACTIONS)}, got {values.shape}")
        self.values = values
        self.actions = tuple(self.actions)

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
        )

    def greedy(self, state: int) -> int:
        """Best action of a state; ties go to the lowest action index."""
        return int(np.argmax(self.values[state]))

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
        np.savez(buf, q=self.values, meta=np.array(meta))
        return atomic_write(path, buf.getvalue())

    @staticmethod
    def load(path: str | os.PathLike, expect_bins: FeatureBins | None = None) -> QTable:
        """Read a table written by `save`; `expect_bins` (optional) must equal the stored bin edges."""
        path = Path(path)

        def fail(what: str) -> QTableError:
            return QTableError(f"Q-table {path}: {what}")

        try:
            with np.load(path, allow_pickle=False) as data:
                names = set(data.files)
                if not {"q", "meta"} <= names:
                    raise fail(f"not a firebrigade Q-table (arrays {sorted(names)}, need 'q' and 'meta')")
                values = data["q"]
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
        except (KeyError, TypeError, ValueError) as exc:
            raise fail(f"bad metadata: {exc}") from None
        if expect_bins is not None and bins != expect_bins:
            raise fail(f"feature bins {bins.to_json()} differ from the expected {expect_bins.to_json()}")
        provenance = meta.get("provenance", {})
        if not isinstance(provenance, dict):
            raise fail("provenance must be a JSON object")
        return QTable(values.copy(), bins=bins, actions=tuple(ACTIONS), alpha=alpha, gamma=gamma,
                      epsilon=epsilon, provenance=provenance)


def _json_default(obj: Any) -> Any:
    """Provenance often carries numpy scalars/arrays and paths: store them as plain JSON."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    raise TypeError(f"{type(obj).__name__} is not JSON serialisable")
