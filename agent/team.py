"""How a world drives `agent.tactics` for one brigade of a team: the rules both worlds need, stated once.

`agent.brigade` (the kernel) and `sim_lite.team` (sim_lite's shared team) both turn a strategy and the
brigade's state into a `tactics.Situation` and play its command. What they must agree on lives here:

- `chooser` and `refill_threshold`: the decision module as the tactics use it (a learner is never asked
  twice in a step; a strategy may change when to refill);
- `rests`: the do-nothing baseline (strategy ``rests = True``) and held starts (``rests(step) -> bool``:
  training holds its brigades until a lesson's staged fires have lit);
- `refill_places`: where the kernel refills now — refuges whose fieryness allows it (SIMULATION.md §2)
  and hydrants no lower-id brigade of the team stands on (the fire simulator fills only the lowest id);
- `play`: the per-step bookkeeping around `tactics.decide` (motion tracking for the stuck rule, the last
  command).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from agent import tactics
from agent.decision import rules
from agent.fireview import REFUGE_NO_REFILL_FIERYNESS, FireConfig

#: How the brigades of a team share knowledge: each its own world plus radio reports, or one world in memory.
#: Both worlds play both (`connect --team`, `FireEnv(team=...)`).
TEAM_MODES = ("radio", "shared")


def refill_threshold(strategy: Any, config: FireConfig) -> int:
    """The strategy's refill threshold (refill when water <= it), else `rules.refill_threshold`."""
    fn = getattr(strategy, "refill_threshold", None)
    value = fn(config) if callable(fn) else None
    return rules.refill_threshold(config) if value is None else int(value)


def chooser(strategy: Any, me: int) -> tactics.Chooser:
    """`strategy.choose(view, me)` (and `observe`) for brigade index `me`; a learner is asked once a step."""
    observe = getattr(strategy, "observe", None)
    return tactics.Chooser(
        lambda v: strategy.choose(v, me),
        (lambda v: observe(v, me)) if callable(observe) else None,
        rechoose=getattr(strategy, "learner", None) is None,
    )


def rests(strategy: Any, step: int) -> bool:
    """True when the strategy sends a rest for the command of `step` whatever the world looks like."""
    flag = getattr(strategy, "rests", False)
    return bool(flag(step)) if callable(flag) else bool(flag)


def refill_places(refuges: Iterable[tuple[int, int | None]], hydrants: Iterable[int],
                  lower_mates_at: Iterable[int | None]) -> list[int]:
    """Area ids where the tank fills now: refuges (id, believed fieryness) that can refill, then the hydrants
    not taken by a lower-id mate (`lower_mates_at`: the areas those mates stand in)."""
    out = [int(r) for r, f in refuges if f not in REFUGE_NO_REFILL_FIERYNESS]
    hydrants = list(map(int, hydrants))
    taken = set(lower_mates_at).intersection(hydrants)
    out.extend([h for h in hydrants if h not in taken] if taken else hydrants)
    return out


def play(strategy: Any, memory: tactics.Memory, step: int, xy: tuple[float, float] | None,
         decide: Callable[[], tactics.Command]) -> tactics.Command:
    """One step of one brigade: track its motion, then `decide()` unless the strategy rests; remember it."""
    memory.track_motion(xy)
    action = tactics.Rest("rest strategy") if rests(strategy, step) else decide()
    memory.last_command = action
    memory.last_xy = xy
    return action
