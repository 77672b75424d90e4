"""The paper's per-step reward (seed §4.2) on a `FireView`, by part.

Buildings, by RCRS fieryness code (SIMULATION.md §5 table):

- −1 per water-damaged building (code 4, WATER_DAMAGE: extinguished before it burnt, damaged by water);
- −2 per fiery building (codes 1–3, on fire);
- −3 per burnt-out building (code 8);
- 0 for code 0 (unburnt) and codes 5–7 (extinguished after partly burning). The seed names only the three
  classes above, so the others are not penalised: code 0 is the goal, and 5–7 are "extinguished" in the seed's
  sense. (SIMULATION.md §8 q3 leaves this open; this is our reading.)

Civilians: the seed gives "HP − 1000 per damaged civilian" with a healthy HP of 1000, which read literally is
≥ 0 for a mostly healthy civilian, a bonus for being hurt. We read it as the civilian's HP loss, negated, in
units of 1000 RCRS HP (RCRS's healthy HP is 10000): ``(HP − 10000) / 1000`` per civilian, i.e. −1 per 1000 HP
lost, between 0 (healthy) and −10 (dead: HP 0 counts as fully damaged). This is SIMULATION.md §8 q2's
plausible reading; it keeps a dead civilian worth a few burnt-out buildings rather than thousands. Undamaged
civilians contribute 0 by the same formula. Agents see HP rounded to 1000s, so live rewards are integers.

**Readings** (`RewardReading`, chosen by name, stored in the Q-table's metadata so learning and fine-tuning
always use the reading a table was trained with; `step_reward(view)` is the paper reading):

- ``paper`` — the reading above.
- ``paper-hp`` — the seed's "HP − 1000" taken literally with the seed's healthy HP 1000, i.e. RCRS HP / 10:
  each damaged civilian gives −(HP lost in the seed's units) = ``(HP − 10000) / 10`` per step (dead = −1000).
  Civilians weigh ×100 more than in ``paper``, matching the legacy score where one civilian is worth the
  whole city's building factor.
- ``area`` / ``area-hp`` — a documented deviation: each building's −1/−2/−3 is multiplied by its share of the
  city's total floor area times the number of buildings (``N · area_i / Σ area``, so an average-sized building
  still weighs 1 and the scale against civilians is unchanged), as the legacy score's B counts area, not
  buildings; civilians as in ``paper`` / ``paper-hp``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agent.fireview import BURNT_OUT, HEATING, HP_MAX, INFERNO, WATER_DAMAGE, FireView, on_fire

WATER_DAMAGE_REWARD = -1.0
FIERY_REWARD = -2.0
BURNT_OUT_REWARD = -3.0
CIVILIAN_HP_UNIT = 1000.0  # RCRS HP per reward point: the paper's 1000-HP scale mapped onto RCRS's 10000


@dataclass(frozen=True)
class RewardReading:
    """How the seed's reward is read: civilians' HP per reward point, buildings counted or area-weighted."""

    name: str
    civilian_hp_unit: float = CIVILIAN_HP_UNIT
    area_weighted: bool = False


PAPER_READING = RewardReading("paper")
READINGS: dict[str, RewardReading] = {
    r.name: r for r in (
        PAPER_READING,
        RewardReading("paper-hp", civilian_hp_unit=HP_MAX / 1000.0),  # seed HP 1000 ↔ RCRS HP 10000
        RewardReading("area", area_weighted=True),
        RewardReading("area-hp", civilian_hp_unit=HP_MAX / 1000.0, area_weighted=True),
    )
}


def reward_reading(name: str) -> RewardReading:
    try:
        return READINGS[name]
    except KeyError:
        raise ValueError(f"unknown reward reading {name!r}; known: {', '.join(READINGS)}") from None


@dataclass(frozen=True)
class RewardParts:
    water_damage: float
    fiery: float
    burnt_out: float
    civilians: float
    total: float

    def to_json(self) -> dict:
        return {"water_damage": self.water_damage, "fiery": self.fiery, "burnt_out": self.burnt_out,
                "civilians": self.civilians, "total": self.total}


def step_reward(view: FireView, reading: RewardReading = PAPER_READING) -> RewardParts:
    """The reward of one step's world state (the paper reading unless another `RewardReading` is given)."""
    fier = np.asarray(view.fieryness)
    if reading.area_weighted:
        w = _area_weights(view.static)
        water, fiery, burnt = (float(w[mask].sum()) for mask in (fier == WATER_DAMAGE, on_fire(fier),
                                                                  fier == BURNT_OUT))
    else:  # one count of every code (0–8) instead of three masks: this runs every step of every episode
        counts = np.bincount(fier, minlength=BURNT_OUT + 1)
        water, fiery, burnt = int(counts[WATER_DAMAGE]), int(counts[HEATING:INFERNO + 1].sum()), int(counts[BURNT_OUT])
    # "+ 0.0" turns −0.0 (a zero count times a negative weight) into 0.0 for clean logs and JSON.
    water = WATER_DAMAGE_REWARD * water + 0.0
    fiery = FIERY_REWARD * fiery + 0.0
    burnt = BURNT_OUT_REWARD * burnt + 0.0
    hp = np.asarray(view.civilian_hp, dtype=np.float64)
    if hp.size:  # clipped to 0..HP_MAX (np.minimum/np.maximum: np.clip's dispatch costs more than the work)
        hp = np.minimum(np.maximum(hp, 0.0), float(HP_MAX))
    civilians = float((hp - HP_MAX).sum() / reading.civilian_hp_unit) + 0.0
    total = water + fiery + burnt + civilians
    return RewardParts(water, fiery, burnt, civilians, total)


_AREA_WEIGHTS: dict[int, tuple[object, np.ndarray]] = {}


def _area_weights(static: object) -> np.ndarray:
    """N · area_i / Σ area of a map (mean 1), computed once per `MapStatic`."""
    hit = _AREA_WEIGHTS.get(id(static))
    if hit is not None and hit[0] is static:
        return hit[1]
    area = np.asarray(static.total_area, dtype=np.float64)
    w = area * (area.size / area.sum()) if area.sum() > 0 else np.ones_like(area)
    if len(_AREA_WEIGHTS) > 64:
        _AREA_WEIGHTS.clear()
    _AREA_WEIGHTS[id(static)] = (static, w)
    return w
