"""Tactical water rules shared by the brigade tactics of both worlds (SIMULATION.md §2).

The kernel accepts one extinguish per brigade per step, of at most ``fire.extinguish.max-sum`` water and at
most what the tank holds, aimed at a building whose centroid is within ``fire.extinguish.max-distance`` of
the brigade. These functions are the one place that states those limits for our tactics.
"""

from __future__ import annotations

import numpy as np

from agent.fireview import FireConfig


def refill_threshold(config: FireConfig) -> int:
    """Water level at or below which a brigade goes to refill.

    Our rule: refill once the tank cannot pay one full-power extinguish (water < max water per step), so a
    15000 tank with 3000 per step fires five full shots before refilling. Strategies may differ (the ADF
    heuristic refills at water <= max water per step) and say so through their own `refill_threshold`.
    """
    return config.max_water_per_step - 1


def needs_refill(water: int, config: FireConfig, threshold: int | None = None) -> bool:
    """True when the tank holds too little for a useful extinguish (water <= threshold)."""
    limit = refill_threshold(config) if threshold is None else threshold
    return int(water) <= limit


def refill_complete(water: int, config: FireConfig) -> bool:
    """True when a refilling brigade may leave: the tank is full (refill is capped at the maximum)."""
    return int(water) >= config.tank_maximum


def extinguish_water(water: int, config: FireConfig) -> int:
    """Water to put in one extinguish: everything allowed this step, never more than the tank holds."""
    return max(0, min(int(water), config.max_water_per_step))


def in_range(brigade_xy, building_xy, config: FireConfig) -> bool:
    """True when the building's centroid is within the extinguish distance (the kernel rejects > max)."""
    dx, dy = np.asarray(building_xy, dtype=np.float64) - np.asarray(brigade_xy, dtype=np.float64)
    return bool(dx * dx + dy * dy <= float(config.max_distance) ** 2)
