"""The kernel's score functions (SIMULATION.md §5), computed every step on sim_lite's full world.

- Legacy: ``(A + H) · sqrt(B)`` with ``B = Σ TA·I·φ(code) / Σ TA·I`` over every building (refuges included).
- RSL21: ``A · exp(−5·(1 − H))``; ignores buildings.

``N`` = civilians, ``A`` = civilians with HP > 0, ``H = ΣHP / (10000·N)``. With no civilians ``H`` is taken
as 0 (the kernel would divide by zero), so both scores are 0 and only the building term ``B`` says anything.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agent.fireview import HP_MAX

# φ by fieryness code 0–8 (`score.standard.building-fire.*`; 0 is fixed at 1.0).
BUILDING_FACTOR = np.array([1.0, 0.66, 0.33, 0.0, 0.90, 0.75, 0.5, 0.25, 0.0])


@dataclass(frozen=True)
class Score:
    """Both scores and their terms for one step."""

    legacy: float
    rsl21: float
    alive: int  # A
    health: float  # H, in [0, 1]
    buildings: float  # B, in [0, 1]
    n_civilians: int  # N

    @property
    def civilian_term(self) -> float:
        """A + H: the legacy score's civilian factor."""
        return self.alive + self.health

    @property
    def building_term(self) -> float:
        """sqrt(B): the legacy score's building factor."""
        return math.sqrt(self.buildings)

    def as_dict(self) -> dict[str, float]:
        return {
            "legacy": self.legacy,
            "rsl21": self.rsl21,
            "alive": self.alive,
            "health": self.health,
            "buildings": self.buildings,
            "civilian_term": self.civilian_term,
            "building_term": self.building_term,
            "n_civilians": self.n_civilians,
        }


class Scorer:
    """Precomputes the building weights TA·I of one city; `score()` is then a few vector operations."""

    def __init__(self, total_area: np.ndarray, importance: np.ndarray) -> None:
        w = np.asarray(total_area, dtype=np.float64) * np.asarray(importance, dtype=np.float64)
        total = float(w.sum())
        self._weights = w / total if total > 0 else w

    def building_ratio(self, fieryness: np.ndarray) -> float:
        """B: the importance- and area-weighted mean of φ(fieryness)."""
        return float(self._weights @ BUILDING_FACTOR[fieryness])

    def score(self, fieryness: np.ndarray, hp: np.ndarray) -> Score:
        b = self.building_ratio(fieryness)
        return civilian_score(hp, b)


def civilian_score(hp: np.ndarray, buildings: float) -> Score:
    """Both scores from civilian HPs and a building ratio B."""
    n = int(len(hp))
    alive = int(np.count_nonzero(hp > 0))
    health = float(hp.sum()) / (HP_MAX * n) if n else 0.0
    legacy = (alive + health) * math.sqrt(max(buildings, 0.0))
    rsl21 = alive * math.exp(-5.0 * (1.0 - health)) if n else 0.0
    return Score(legacy, rsl21, alive, health, buildings, n)
