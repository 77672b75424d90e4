"""The paper's four fire-fighting actions (seed §4.1), each turning a view into a target building.

Every action chooses among the buildings on fire (codes 1–3) and returns a building **index** into the
`MapStatic` arrays, or None when nothing burns. Ties (equal temperature or distance) go to the building with
the lowest entity id, so the choice never depends on array order.

- ``extinguish_easiest``: lowest temperature (the paper's "easiest building").
- ``extinguish_nearest_to_civilian``: smallest distance to a living civilian (HP > 0). With no living civilian
  known, the action falls back to ``extinguish_nearest_to_me`` (cheapest to reach) rather than returning
  nothing, so the policy always has a target while something burns.
- ``extinguish_nearest_to_center``: smallest distance to the city centre (`MapStatic.centre`).
- ``extinguish_nearest_to_me``: smallest distance to brigade `me`.
"""

from __future__ import annotations

import numpy as np

from agent.decision.features import FireAnalysis, analyse
from agent.fireview import FireView

ACTIONS = (
    "extinguish_easiest",
    "extinguish_nearest_to_civilian",
    "extinguish_nearest_to_center",
    "extinguish_nearest_to_me",
)
EASIEST, NEAREST_TO_CIVILIAN, NEAREST_TO_CENTER, NEAREST_TO_ME = range(4)


def action_index(action: int | str) -> int:
    if isinstance(action, str):
        try:
            return ACTIONS.index(action)
        except ValueError:
            raise ValueError(f"unknown action {action!r}; known: {', '.join(ACTIONS)}") from None
    if not 0 <= int(action) < len(ACTIONS):
        raise ValueError(f"action index {action} outside 0..{len(ACTIONS) - 1}")
    return int(action)


def lowest_key(candidates: np.ndarray, keys: np.ndarray, ids: np.ndarray) -> int:
    """The candidate with the smallest key; among equal keys, the one with the lowest id."""
    best = keys == keys.min()
    tied = candidates[best]
    return int(tied[np.argmin(ids[tied])])


def _distance_to_point(a: FireAnalysis, xy: np.ndarray) -> np.ndarray:
    d = a.view.static.building_xy[a.fire_idx] - np.asarray(xy, dtype=np.float64)
    return np.einsum("ij,ij->i", d, d)  # squared: same order, no sqrt needed


def target_of(a: FireAnalysis, me: int, action: int | str) -> int | None:
    """`choose_target` on an already analysed view."""
    act = action_index(action)
    if a.fire_idx.size == 0:
        return None
    ids = a.cache.ids
    if act == EASIEST:
        keys = np.asarray(a.view.temperature, dtype=np.float64)[a.fire_idx]
    elif act == NEAREST_TO_CENTER:
        keys = a.cache.dist_center[a.fire_idx]
    else:
        keys = a.civilian_sq_distance() if act == NEAREST_TO_CIVILIAN else None
        if keys is None:  # nearest to me, or nearest to civilian with no living civilian known
            keys = _distance_to_point(a, np.asarray(a.view.brigade_xy, dtype=np.float64)[me])
    return lowest_key(a.fire_idx, keys, ids)


def choose_target(view: FireView, me: int, action: int | str) -> int | None:
    """Building index the action targets for brigade `me`, or None when nothing is on fire."""
    return target_of(analyse(view), me, action)
