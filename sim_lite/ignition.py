"""How fires start (SIMULATION.md §4): scenario fires, random ignitions and gas-station explosions.

Timing as in the kernel: the ignition simulator flags buildings at step t from the state at the end of t−1;
the fire simulator ignites them in the update that follows, so they burn from step t+1. The fire model's
`ignite` is only applied to buildings that are inflammable and show fieryness 0 or 4 (§1.7); `ignitable`
states that rule once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agent.fireview import HEATING, UNBURNT, WATER_DAMAGE
from sim_lite.city import GAS_STATION, City

GAS_EXPLOSION_RANGE_MM = 50000.0  # ignition.gas_station.explosion.range
LAMBDA_HEAD = 0.000001  # ignition.random.lambda at HEAD: effectively no random fires


@dataclass(frozen=True)
class IgnitionParams:
    random_lambda: float = 0.0  # ignition.random.lambda (fire_era Kobe 0.05, sakae-fire-era 0.09)
    gas_explosion_range: float = GAS_EXPLOSION_RANGE_MM
    gas_stations_explode: bool = True


def ignitable(fieryness: np.ndarray, inflammable: np.ndarray) -> np.ndarray:
    """Buildings an IGNITION flag would light: inflammable and fieryness 0 or 4."""
    f = np.asarray(fieryness)
    return np.asarray(inflammable, dtype=bool) & ((f == UNBURNT) | (f == WATER_DAMAGE))


class Ignition:
    """The ignition simulator of one episode."""

    def __init__(self, city: City, params: IgnitionParams, rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        n = city.n_buildings
        # Shuffled once at start-up; non-inflammable buildings are in the list too (they just never light).
        self._order = rng.permutation(n)
        self._next = 0
        self.gas = np.flatnonzero(city.building_urn == GAS_STATION)
        self._gas_done = np.zeros(len(self.gas), dtype=bool)
        self._blast: list[np.ndarray] = []
        r = params.gas_explosion_range
        if len(self.gas):
            boxes = np.array(
                [[a[:, 0].min(), a[:, 1].min(), a[:, 0].max(), a[:, 1].max()] for a in city.building_apexes]
            )
            for g in self.gas:
                cx, cy = city.building_xy[g]
                hit = (boxes[:, 0] <= cx + r) & (boxes[:, 2] >= cx - r) & (boxes[:, 1] <= cy + r) & (boxes[:, 3] >= cy - r)
                self._blast.append(np.flatnonzero(hit))

    def flags(self, time: int, fieryness_prev: np.ndarray) -> np.ndarray:
        """Buildings flagged IGNITION at step `time` (they burn from time + 1), from the state at time − 1."""
        out: list[np.ndarray] = []
        lam = self.params.random_lambda
        if lam > 0 and self._next < len(self._order):
            k = int(self.rng.poisson(lam))
            if k:
                out.append(self._order[self._next : self._next + k])
                self._next += k
        if self.params.gas_stations_explode and len(self.gas):
            f = np.asarray(fieryness_prev)
            for q, g in enumerate(self.gas):
                if not self._gas_done[q] and f[g] == HEATING:
                    self._gas_done[q] = True
                    out.append(self._blast[q])
        if not out:
            return np.zeros(0, dtype=np.int64)
        return np.unique(np.concatenate(out)).astype(np.int64)
