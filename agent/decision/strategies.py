"""Strategies: which building a brigade should fight. The learned policy and the fixed baselines.

A strategy only picks the target; reaching it, refilling and the extinguish itself are the tactics' job
(`agent.decision.rules`), as in ADF where the detector is kept apart from the fire-fighting action. A strategy
may change *when* to refill through `refill_threshold(config)`, which the tactics read
(refill when ``water <= strategy.refill_threshold(config)``).

Baselines of seed §5.1 plus the heuristic today's teams would use:

- the four paper actions, each applied at every decision (``extinguish_easiest`` …);
- ``random``: a uniformly random one of the four actions at every decision, from a seeded Generator (the
  untrained agent of the paper, ε = 1);
- ``adf``: the nearest building to me that is on fire but not an inferno (codes 1–2), falling back to the
  nearest inferno; refills when water <= max water per step (ADF's default request threshold).

Live only (`LIVE_STRATEGY_NAMES`): ``rest``, brigades that connect and rest every step: the do-nothing
baseline on the same footing as the others (same launcher, same connect, same checks). sim_lite has no
such brigade, so offline evaluation does not list it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from agent.decision import rules
from agent.decision.actions import ACTIONS, NEAREST_TO_ME, action_index, lowest_key, target_of
from agent.decision.features import analyse
from agent.fireview import INFERNO, FireConfig, FireView


@runtime_checkable
class Strategy(Protocol):
    """Picks targets. Optionally also ``refill_threshold(config) -> int`` (refill when water <= it); tactics
    fall back to `rules.refill_threshold` when a strategy has none. Every strategy here has one."""

    name: str

    def choose(self, view: FireView, me: int) -> int | None:
        """Target building index for brigade `me`, or None when there is nothing to do."""
        ...


@dataclass
class FixedAction:
    """Always the same paper action."""

    action: int
    name: str = ""

    def __post_init__(self) -> None:
        self.action = action_index(self.action)
        self.name = self.name or ACTIONS[self.action]

    def choose(self, view: FireView, me: int) -> int | None:
        return target_of(analyse(view), me, self.action)

    def refill_threshold(self, config: FireConfig) -> int:
        return rules.refill_threshold(config)


@dataclass
class RandomAction:
    """A uniformly random paper action at each decision."""

    rng: np.random.Generator
    name: str = "random"
    last_action: int | None = field(default=None, init=False)

    def choose(self, view: FireView, me: int) -> int | None:
        a = analyse(view)
        if a.fire_idx.size == 0:
            return None
        self.last_action = int(self.rng.integers(len(ACTIONS)))
        return target_of(a, me, self.last_action)

    def refill_threshold(self, config: FireConfig) -> int:
        return rules.refill_threshold(config)


@dataclass
class AdfHeuristic:
    """Nearest non-inferno fire to me, else the nearest fire; refill at water <= max water per step."""

    name: str = "adf"

    def choose(self, view: FireView, me: int) -> int | None:
        a = analyse(view)
        if a.fire_idx.size == 0:
            return None
        fier = np.asarray(view.fieryness)[a.fire_idx]
        tame = a.fire_idx[fier < INFERNO]
        if tame.size == 0:
            return target_of(a, me, NEAREST_TO_ME)
        d = view.static.building_xy[tame] - np.asarray(view.brigade_xy, dtype=np.float64)[me]
        return lowest_key(tame, np.einsum("ij,ij->i", d, d), a.cache.ids)

    def refill_threshold(self, config: FireConfig) -> int:
        return config.max_water_per_step


@dataclass
class RestEveryStep:
    """No fire-fighting at all. `rests` tells the tactics to send AKRest every step (no search, no refill)."""

    name: str = "rest"
    rests: bool = True

    def choose(self, view: FireView, me: int) -> int | None:
        return None

    def refill_threshold(self, config: FireConfig) -> int:
        return rules.refill_threshold(config)


STRATEGY_NAMES = (*ACTIONS, "random", "adf")
#: What a live run (`connect`, `evaluate --live`) can play: the strategies above and the do-nothing baseline.
LIVE_STRATEGY_NAMES = (*STRATEGY_NAMES, "rest")


def make_strategy(name: str, rng: np.random.Generator | None = None) -> Strategy:
    """A fixed strategy by name (`STRATEGY_NAMES`); ``random`` needs a seeded Generator."""
    if name in ACTIONS:
        return FixedAction(ACTIONS.index(name))
    if name == "random":
        if rng is None:
            raise ValueError("strategy 'random' needs a seeded numpy.random.Generator (rng=...)")
        return RandomAction(rng)
    if name == "adf":
        return AdfHeuristic()
    if name == "rest":
        return RestEveryStep()
    raise ValueError(f"unknown strategy {name!r}; known: {', '.join(LIVE_STRATEGY_NAMES)}")
