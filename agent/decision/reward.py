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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agent.fireview import BURNT_OUT, HP_MAX, WATER_DAMAGE, FireView, on_fire

WATER_DAMAGE_REWARD = -1.0
FIERY_REWARD = -2.0
BURNT_OUT_REWARD = -3.0
CIVILIAN_HP_UNIT = 1000.0  # RCRS HP per reward point: the paper's 1000-HP scale mapped onto RCRS's 10000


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


def step_reward(view: FireView) -> RewardParts:
    """The reward of one step's world state."""
    fier = np.asarray(view.fieryness)
    # "+ 0.0" turns −0.0 (a zero count times a negative weight) into 0.0 for clean logs and JSON.
    water = WATER_DAMAGE_REWARD * int(np.count_nonzero(fier == WATER_DAMAGE)) + 0.0
    fiery = FIERY_REWARD * int(np.count_nonzero(on_fire(fier))) + 0.0
    burnt = BURNT_OUT_REWARD * int(np.count_nonzero(fier == BURNT_OUT)) + 0.0
    hp = np.clip(np.asarray(view.civilian_hp, dtype=np.float64), 0.0, HP_MAX)
    civilians = float((hp - HP_MAX).sum() / CIVILIAN_HP_UNIT) + 0.0
    total = water + fiery + burnt + civilians
    return RewardParts(water, fiery, burnt, civilians, total)
