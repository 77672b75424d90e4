"""Civilian health as the misc simulator computes it (SIMULATION.md §3), vectorised over civilians.

Per step t (misc's order, §3.2): collapse effects (once, at t = 2, if the optional earthquake is on), fire
injuries for everyone in a building that was on fire (codes 1–3) at the end of t−1 (`paper` only), then
progression ``d ← d + k·d² + l + ε`` of each damage accumulator, ``DAMAGE = round(Σd)`` and
``HP ← max(0, HP − DAMAGE)``. Dead civilians (HP 0) no longer change.

Models (a world profile's civilians, `sim_lite.world_profile`): `paper` is misc as it ran before 2021 (fire
injuries on, the fire-era refuge rule), `head` is today's misc (no fire injuries), which the kernel's `head`
and `fire-era` profiles both run. `fire_era`, this module's old name for `paper`, is still accepted.

Refuges: under `paper` a civilian in a refuge progresses and loses HP that step, then has its damage set
to 0 (§3.5), so it stops losing HP. Under `head` sim_lite has no ambulances, so nobody is ever unloaded into
a waiting list or bed, and a civilian in a refuge is frozen (no progression, no HP change) as the kernel does
for someone who is neither waiting nor in a bed.

Simplifications (documented choices):
- By default civilians stay where the scenario places them. `CivilianWalk` (env option ``civilians_walk``) adds
  the sample civilian's rule: walk to the nearest refuge while undamaged and unburied, stop once hurt.
- The collapse earthquake (t = 1) is off by default: its injuries do not depend on fire fighting and would only
  add noise to the training signal. Turn it on with ``collapse=True``.
- One generator for all civilians instead of one per human; the distributions are the same.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agent.fireview import HP_MAX, on_fire

COLLAPSE, BURY, FIRE = 0, 1, 2  # damage accumulator columns
PROFILES = ("paper", "head")  # civilian models
_OLD_MODEL_NAMES = {"fire_era": "paper"}


@dataclass(frozen=True)
class InjuryKind:
    amounts: tuple[int, int, int]  # slight, serious, critical (`misc.injury.<type>.{slight,serious,critical}`)
    k: float  # progression `misc.injury.<type>.k`
    l: float  # noqa: E741 (the config key is `misc.injury.<type>.l`)
    noise_mean: float  # `….noise.mean`
    noise_sd: float  # `….noise.sd`


@dataclass(frozen=True)
class MiscParams:
    """misc.cfg of maps/test (kobe identical), SIMULATION.md §3.3."""

    collapse: InjuryKind = InjuryKind((2, 10, 10000), 0.00025, 0.01, 0.1, 0.01)
    bury: InjuryKind = InjuryKind((3, 15, 100), 0.000035, 0.01, 0.1, 0.01)
    fire: InjuryKind = InjuryKind((5, 20, 100), 0.00025, 0.03, 0.1, 0.01)
    # Injury probabilities (slight, serious, critical) by building code (wood, steel, concrete) for a
    # degree other than "none" (degree none: all zero).
    collapse_probs: tuple[tuple[float, float, float], ...] = ((0.5, 0.3, 0.02), (0.1, 0.03, 0.005), (0.1, 0.03, 0.005))
    bury_probs: tuple[float, float, float] = (0.4, 0.5, 0.1)
    fire_probs: tuple[float, float, float] = (0.4, 0.2, 0.1)
    # Buriedness value per code × degree (none, partial, half, all) and bury rate per code (degree ≠ none).
    buriedness_value: tuple[tuple[int, int, int, int], ...] = ((0, 20, 30, 60), (0, 20, 35, 70), (0, 35, 60, 80))
    bury_rate: tuple[float, float, float] = (1.0, 0.008, 0.008)
    # Collapse simulator: class probabilities (destroyed, severe, moderate, slight, none) per code and the
    # brokenness mean per class (sd 5), SIMULATION.md §3.4.
    collapse_class_probs: tuple[tuple[float, ...], ...] = (
        (0.2, 0.15, 0.15, 0.1, 0.4),
        (0.2, 0.2, 0.2, 0.2, 0.2),
        (0.35, 0.25, 0.2, 0.1, 0.1),
    )
    collapse_class_mean: tuple[float, ...] = (100.0, 75.0, 50.0, 25.0, 0.0)
    collapse_sd: float = 5.0


def draw_injury(rng: np.random.Generator, probs: np.ndarray, amounts: tuple[int, int, int]) -> np.ndarray:
    """One injury draw per row of `probs` (n × 3: slight, serious, critical); the amount added (0 = none).

    Civilians have the agent-type factor 1, so the amount is the configured one.
    """
    u = rng.random(len(probs))
    c = np.cumsum(probs, axis=1)
    out = np.zeros(len(probs), dtype=np.float64)
    none_left = np.ones(len(probs), dtype=bool)
    for level in range(3):
        hit = none_left & (u < c[:, level])
        out[hit] = amounts[level]
        none_left &= ~hit
    return out


def degree_of(brokenness: np.ndarray) -> np.ndarray:
    """misc degree bands: 0 none (0), 1 partial (1–25), 2 half (26–50), 3 all (51–100)."""
    b = np.asarray(brokenness)
    return np.select([b <= 0, b <= 25, b <= 50], [0, 1, 2], 3)


def draw_brokenness(rng: np.random.Generator, code: np.ndarray, params: MiscParams | None = None) -> np.ndarray:
    """The collapse simulator's earthquake at t = 1: one brokenness 0–100 per building."""
    p = params or MiscParams()
    code = np.clip(np.asarray(code, dtype=np.int64), 0, 2)
    probs = np.asarray(p.collapse_class_probs)[code]
    u = rng.random(len(code))
    cls = (u[:, None] >= np.cumsum(probs, axis=1)).sum(axis=1).clip(0, 4)
    mean = np.asarray(p.collapse_class_mean)[cls]
    noise = rng.normal(0.0, p.collapse_sd, len(code))
    return np.clip((mean + noise).astype(np.int64), 0, 100)


class Civilians:
    """All civilians of an episode. Positions are fixed (the building index, -1 on a road)."""

    def __init__(
        self,
        ids: np.ndarray,
        building: np.ndarray,
        xy: np.ndarray,
        refuge_mask: np.ndarray,
        code: np.ndarray,
        *,
        profile: str = "paper",
        params: MiscParams | None = None,
    ) -> None:
        profile = _OLD_MODEL_NAMES.get(profile, profile)
        if profile not in PROFILES:
            raise ValueError(f"unknown profile {profile!r}; known: {', '.join(PROFILES)}")
        self.profile = profile
        self.params = params or MiscParams()
        self.ids = np.asarray(ids, dtype=np.int64)
        self.building = np.asarray(building, dtype=np.int64)
        self.xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        n = len(self.ids)
        in_b = self.building >= 0
        self.in_building = in_b
        self.in_refuge = np.zeros(n, dtype=bool)
        self.in_refuge[in_b] = np.asarray(refuge_mask, dtype=bool)[self.building[in_b]]
        self._code = np.clip(np.asarray(code, dtype=np.int64), 0, 2)
        self.hp = np.full(n, HP_MAX, dtype=np.int64)
        self.d = np.zeros((n, 3), dtype=np.float64)
        self.damage = np.zeros(n, dtype=np.int64)
        self.buriedness = np.zeros(n, dtype=np.int64)
        p = self.params
        kinds = (p.collapse, p.bury, p.fire)
        self._k = np.array([q.k for q in kinds])
        self._l = np.array([q.l for q in kinds])
        self._mu = np.array([q.noise_mean for q in kinds])
        self._sd = np.array([q.noise_sd for q in kinds])
        self._fire_probs = np.asarray(p.fire_probs, dtype=np.float64)
        # Fire injury draw as a lookup: u below the k-th cumulative probability → amount k (last: none).
        self._fire_cum = np.cumsum(self._fire_probs)
        self._fire_amounts = np.array([*p.fire.amounts, 0], dtype=np.float64)
        self._safe = self.building.copy()
        self._safe[~in_b] = 0  # index placeholder for civilians on roads (masked out below)

    @property
    def n(self) -> int:
        return len(self.ids)

    def apply_collapse(self, rng: np.random.Generator, brokenness_increase: np.ndarray, new_brokenness: np.ndarray) -> None:
        """Collapse effects for civilians in buildings whose brokenness rose (§3.2 step 3); old degree none."""
        p = self.params
        alive = self.hp > 0
        hit = self.in_building & alive
        hit[hit] = np.asarray(brokenness_increase)[self.building[hit]] > 0
        idx = np.flatnonzero(hit)
        if idx.size == 0:
            return
        b = self.building[idx]
        code = self._code[b]
        deg = degree_of(np.asarray(new_brokenness)[b])
        value = np.asarray(p.buriedness_value)[code, deg]
        rate = np.where(deg > 0, np.asarray(p.bury_rate)[code], 0.0)
        buried = (~self.in_refuge[idx]) & (rng.random(idx.size) < rate) & (value != 0)
        self.buriedness[idx[buried]] += value[buried]
        if buried.any():
            bury_probs = np.tile(p.bury_probs, (int(buried.sum()), 1))
            self.d[idx[buried], BURY] += draw_injury(rng, bury_probs, p.bury.amounts)
        coll_probs = np.where((deg > 0)[:, None], np.asarray(p.collapse_probs)[code], 0.0)
        self.d[idx, COLLAPSE] += draw_injury(rng, coll_probs, p.collapse.amounts)

    def step(self, rng: np.random.Generator, fieryness_prev: np.ndarray) -> None:
        """Fire injuries (paper) and progression for one step; `fieryness_prev` is the state at t−1."""
        alive = self.hp > 0
        if not np.count_nonzero(alive):  # count_nonzero: a C call, where .any() goes through Python
            return  # everyone is dead: nothing changes any more
        fire_era = self.profile == "paper"  # misc as it ran in the fire era, before 2021
        if fire_era:
            f = np.asarray(fieryness_prev)[self._safe]
            idx = (alive & self.in_building & on_fire(f)).nonzero()[0]
            if idx.size:
                level = np.searchsorted(self._fire_cum, rng.random(idx.size), side="right")
                self.d[idx, FIRE] += self._fire_amounts[level]
            progress = alive
        else:
            progress = alive & ~self.in_refuge  # head: a refuge civilian outside beds/queues is frozen
        d = self.d
        active = (d > 0) & progress[:, None]
        if not np.count_nonzero(active):
            return  # nobody hurt: nothing progresses, no HP changes
        eps = rng.normal(self._mu, self._sd, size=d.shape)
        d = np.where(active, d + self._k * d * d + self._l + eps, d)
        dmg = np.floor(d.sum(axis=1) + 0.5).astype(np.int64)  # Java Math.round
        self.hp = np.where(progress, np.maximum(0, self.hp - np.maximum(dmg, 0)), self.hp)
        if fire_era and np.count_nonzero(self.in_refuge):
            d[self.in_refuge] = 0.0  # fire_era refuge: damage cleared after this step's loss
            dmg = np.floor(d.sum(axis=1) + 0.5).astype(np.int64)
        self.d = d
        self.damage = np.where(self.hp > 0, dmg, 0)


# Civilians walk far slower than rescue agents: in the recorded test-map kernel runs (protocol/data/traces,
# test-civilian-1..5) the sample civilians' longest step along their POSITION_HISTORY is 9.5–11.1 m.
CIVILIAN_MM_PER_STEP = 10000.0


class CivilianWalk:
    """Optional: the sample civilian's behaviour (SIMULATION.md §3.6) — walk to the nearest refuge along the
    roads while undamaged and unburied; stop where you are once hurt. Speed `CIVILIAN_MM_PER_STEP`
    (measured on kernel traces); civilians inside a refuge stay there."""

    def __init__(self, civilians: Civilians, graph, start_nodes, refuge_nodes, speed_mm: float) -> None:
        self.civ = civilians
        self.graph = graph
        self.speed = float(speed_mm)
        self.area = [int(s) for s in start_nodes]
        refuges = [int(r) for r in refuge_nodes]
        # The route to the nearest refuge comes from the one path module (`RoadGraph.area_graph`).
        self.tree = graph.area_graph.tree_to(refuges) if refuges else None
        self._refuges = set(refuges)
        self._n_buildings = graph.n_buildings

    def step(self) -> None:
        """Move every civilian that is alive, undamaged, unburied and not yet in a refuge."""
        from sim_lite.roads import follow_tree

        civ = self.civ
        if self.tree is None:
            return
        dist, nxt = self.tree
        movers = np.flatnonzero(
            (civ.hp > 0) & (civ.damage == 0) & (civ.buriedness == 0) & ~civ.in_refuge & ~(civ.d > 0).any(axis=1)
        )
        for c in movers.tolist():
            if not math.isfinite(dist[self.area[c]]):
                continue  # no road to a refuge: stay
            x, y, area = follow_tree(self.graph, nxt, float(civ.xy[c, 0]), float(civ.xy[c, 1]), self.area[c],
                                     self.speed)
            self.area[c] = area
            civ.xy[c] = (x, y)
            civ.building[c] = area if area < self._n_buildings else -1
            civ.in_building[c] = area < self._n_buildings
            cx, cy = self.graph._xy_list[area]
            civ.in_refuge[c] = area in self._refuges and x == cx and y == cy
        if movers.size:
            civ._safe = np.where(civ.building >= 0, civ.building, 0)
