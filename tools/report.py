"""Why a city burnt: the fire-by-fire and brigade-by-brigade account of one kernel run.

Reads a run directory of `firebrigade kernel` (its game log ``logs/rescue.log.xz``, the ignition
simulator's ``logs/ignition.out`` where present) and the brigades' ``connect --record`` traces where present,
and works out, from the true world and what each brigade perceived:

- every fire episode of every building: when it started and why (the scenario's initial fire, a random
  ignition of the ignition simulator, a gas-station explosion, or spread from the neighbours), when a
  brigade first saw it burning, when it first got water, and how it ended;
- the team's time budget: every brigade-step classified by what its command did;
- the water put on buildings that were not burning: *wetting* where the sender saw the target unburnt or
  water-damaged in that step (the tactics' rule 6 keeps heavy buildings wet on purpose), wasted otherwise;
- the fire-steps no brigade saw;
- the headline figures of issue 13: the share of extinguish commands aimed at a non-burning target (of those
  meant for a fire, wetting aside), and the median time from a root ignition to its first sighting.

How the log is read (see `tools.kernel.gamelog.GameLog`): the perception of step t shows the world at the
end of t−1, and the commands of step t act on that world. So a fire that starts burning at the end of step s
can be seen at the earliest in the perception of s+1 ("first seen s+1", latency 1), and watered at the
earliest by a command of s+1. An extinguish counts as *accepted* when the brigade's tank went down by
exactly its water after that step's refill (refill comes first, SIMULATION.md §2); its target was
*burning* if its true fieryness at the end of t−1 was 1–3.

Moves are classified by where they lead, since the agent logs no intent: to a refill place when the tank
holds less than one shot or no fire the team knows of is within reach of the destination; to a fire when a
building the team believes burning (the newest fieryness any brigade perceived) is within extinguish range
of the destination ("stale" when none of those is really burning); otherwise search. Rest at a refill place
with a tank not full is refilling.
"""

from __future__ import annotations

import gzip
import re
import statistics
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agent.fireview import BURNT_OUT, NEVER_BURNT
from tools.kernel.errors import KernelRunError
from tools.kernel.gamelog import GameLog, read_game, replay_scores

#: The time-budget categories, in the order they are printed.
BUDGET = (
    "useful_extinguish", "extinguish_not_burning", "wetting", "extinguish_rejected", "to_fire", "to_refill",
    "refilling", "search", "rest", "no_command", "disabled", "other",
)
BUDGET_LABELS = {
    "useful_extinguish": "useful extinguish", "extinguish_not_burning": "extinguish at a non-burning target",
    "wetting": "wetting a building seen unburnt",
    "extinguish_rejected": "extinguish rejected by the kernel", "to_fire": "travel to fire",
    "to_refill": "travel to refill", "refilling": "refilling", "search": "search", "rest": "rest",
    "no_command": "no command (none kept by the kernel)", "disabled": "dead or buried", "other": "other command",
}
ROOT_CAUSES = ("initial", "random", "explosion")


class ReportError(Exception):
    """The run directory or one of its files cannot be reported on; the message names it."""


# ------------------------------------------------------------------------------------------ inputs


@dataclass(frozen=True)
class IgnitionLog:
    """The ignition simulator's own account (``ignition.out``): its flags and gas-station explosions."""

    flags: tuple[tuple[int, int], ...]  # (step, building id)
    explosion_flags: frozenset[tuple[int, int]]  # the flags an explosion set


_TIMESTEP = re.compile(r"IgnitionSimulator : Timestep (\d+)\s*$")
_IGNITING = re.compile(r"IgnitionSimulator : Igniting .*\((\d+)\)\s*$")
_EXPLOSION = re.compile(r"IgnitionSimulator : .*Ignited ==> explosion")
_AFTER_SHOCK = re.compile(r"IgnitionSimulator : Ignating after shock")


def read_ignition_out(path: Path) -> IgnitionLog:
    """Parse the ignition simulator's log lines ("Timestep N", "Igniting Building (id)", explosions)."""
    flags: list[tuple[int, int]] = []
    explosion: set[tuple[int, int]] = set()
    step = 0
    in_explosion = False
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise ReportError(f"cannot read {path}: {exc}") from None
    for line in text.splitlines():
        if (mt := _TIMESTEP.search(line)) is not None:
            step, in_explosion = int(mt.group(1)), False
        elif _EXPLOSION.search(line):
            in_explosion = True
        elif _AFTER_SHOCK.search(line):
            in_explosion = False
        elif (mi := _IGNITING.search(line)) is not None and step > 0:
            flags.append((step, int(mi.group(1))))
            if in_explosion:
                explosion.add(flags[-1])
    return IgnitionLog(tuple(flags), frozenset(explosion))


@dataclass
class TraceSummary:
    """What one brigade's `--record` trace adds to the game log: what it sent, when, and what it heard."""

    file: str
    agent_id: int | None
    senses: int = 0
    actions_sent: int = 0
    actions_not_kept: int = 0  # sent, but the game log holds no action of this brigade that step
    late: int = 0  # answered after the kernel's think time
    response_ms_p50: float | None = None
    response_ms_max: float | None = None
    speak_sent: int = 0
    speak_bytes: int = 0
    heard: int = 0

    def to_json(self) -> dict[str, Any]:
        return dict(self.__dict__)


def read_traces(directory: Path, game: GameLog) -> list[TraceSummary]:
    """One summary per ``*.jsonl.gz`` trace in `directory` (connections that never got an agent skipped)."""
    from protocol import messages as m
    from protocol.errors import ProtocolError
    from protocol.trace import TO_AGENT, iter_trace

    think_ms = float(game.config_int("kernel.agents.think-time", 1000))
    out: list[TraceSummary] = []
    for path in sorted(directory.glob("*.jsonl.gz")):
        s = TraceSummary(file=path.name, agent_id=None)
        sensed_at: dict[int, float] = {}
        response: list[float] = []
        try:
            for frame in iter_trace(path):
                msg = m.decode_message(frame.payload)
                if frame.dir == TO_AGENT:
                    if isinstance(msg, m.KAConnectOK):
                        s.agent_id = int(msg.agent_id)
                    elif isinstance(msg, m.KASense):
                        s.senses += 1
                        s.heard += len(msg.hearing)
                        sensed_at[int(msg.time)] = frame.t
                    continue
                if isinstance(msg, (m.AKSpeak, m.AKSay, m.AKTell)):
                    s.speak_sent += 1
                    s.speak_bytes += len(msg.message)
                elif isinstance(msg, m.ACTION_COMMANDS):
                    t = int(msg.time)
                    s.actions_sent += 1
                    if t < len(game.actions) and msg.agent_id not in game.actions[t]:
                        s.actions_not_kept += 1
                    if t in sensed_at:
                        ms = (frame.t - sensed_at[t]) * 1000.0
                        response.append(ms)
                        s.late += ms > think_ms
        except (ProtocolError, OSError, EOFError, gzip.BadGzipFile) as exc:
            raise ReportError(f"trace {path}: {exc}") from None
        if s.agent_id is None:
            continue
        if response:
            s.response_ms_p50 = round(float(np.median(response)), 2)
            s.response_ms_max = round(max(response), 2)
        out.append(s)
    return out


# ------------------------------------------------------------------------------------------ analysis


@dataclass
class Episode:
    """One uninterrupted fire of one building: burning (codes 1–3) at the end of steps start … end−1."""

    building: int
    start: int
    cause: str  # initial | random | explosion | spread
    reignition: bool  # the building had burnt before in this run
    first_seen: int | None = None  # step of the first perception that showed it burning
    first_water: int | None = None  # step of the first accepted extinguish on it
    end: int | None = None  # first step at whose end it was no longer burning; None: burning at the end
    end_code: int | None = None
    shots: int = 0  # accepted extinguishes during the episode
    water: int = 0
    brigades: int = 0  # distinct brigades that watered it

    @property
    def outcome(self) -> str:
        if self.end is None:
            return "burning at the end"
        if self.end_code == BURNT_OUT:
            return "burnt out"
        return "put out" if self.shots else "went out by itself"

    @property
    def seen_after(self) -> int | None:
        return None if self.first_seen is None else self.first_seen - self.start

    @property
    def water_after(self) -> int | None:
        return None if self.first_water is None else self.first_water - self.start

    def to_json(self) -> dict[str, Any]:
        return {"building": self.building, "start": self.start, "cause": self.cause,
                "reignition": self.reignition, "first_seen": self.first_seen, "seen_after": self.seen_after,
                "first_water": self.first_water, "water_after": self.water_after, "end": self.end,
                "end_code": self.end_code, "outcome": self.outcome, "shots": self.shots, "water": self.water,
                "brigades": self.brigades}


@dataclass
class Report:
    source: str
    steps: int
    buildings: int
    inflammable: int
    brigades: int
    building_term: float | None  # √B after the last step
    final_score: float | None
    final_counts: dict[str, int]
    episodes: list[Episode]
    ignition_flags: list[dict[str, Any]]
    budget: dict[str, int]
    budget_extra: dict[str, int]
    budget_steps: int
    extinguish: dict[str, int]
    water: dict[str, int]
    fire_steps: int
    fire_steps_unseen: int
    headline: dict[str, Any]
    traces: list[TraceSummary] = field(default_factory=list)
    radio: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    # per-step matrices for the figure (not in the JSON)
    categories: np.ndarray | None = field(default=None, repr=False)  # (T+1, k) index into BUDGET, -1 none
    seen_any: np.ndarray | None = field(default=None, repr=False)  # (T+2, n) in some brigade's perception
    shots: list[tuple[int, int, int, int]] = field(default_factory=list, repr=False)  # (step, b, brigade, w)
    game: GameLog | None = field(default=None, repr=False)

    def per_building(self) -> dict[str, dict[str, Any]]:
        """For every building that burned: its first fire's start and cause, how often it burned, its end."""
        out: dict[str, dict[str, Any]] = {}
        for e in self.episodes:
            b = out.setdefault(str(e.building), {"first_start": e.start, "first_cause": e.cause, "fires": 0,
                                                 "first_seen_after": e.seen_after,
                                                 "first_water_after": e.water_after})
            b["fires"] += 1
            b["outcome"] = e.outcome  # of its last fire
            b["end_code"] = e.end_code
        return out

    def to_json(self) -> dict[str, Any]:
        return {
            "source": self.source, "steps": self.steps, "buildings": self.buildings,
            "inflammable": self.inflammable, "brigades": self.brigades, "building_term": self.building_term,
            "final_score": self.final_score, "final_counts": self.final_counts, "headline": self.headline,
            "episodes": [e.to_json() for e in self.episodes], "buildings_that_burned": self.per_building(),
            "ignition_flags": self.ignition_flags,
            "budget": {"brigade_steps": self.budget_steps, "counts": self.budget, **self.budget_extra},
            "extinguish": self.extinguish, "water": self.water,
            "fire_steps": {"total": self.fire_steps, "unseen_by_every_brigade": self.fire_steps_unseen},
            "radio": self.radio, "traces": [t.to_json() for t in self.traces], "notes": self.notes,
        }


def _median(values: Iterable[float]) -> float | None:
    v = list(values)
    return float(statistics.median(v)) if v else None


def _refill_candidates(game: GameLog, place: int) -> tuple[int, ...]:
    """Water the refill before step t's extinguish may have added (several when the log cannot tell)."""
    if place in game.refuge_ids:
        return (game.config_int("fire.tank.refill_rate", 1500),)
    if place in game.hydrant_ids:  # only the lowest-id brigade on a hydrant is filled
        return (0, game.config_int("fire.tank.refill_hydrant_rate", 400))
    return (0,)


def analyse(game: GameLog, *, source: str, ignition: IgnitionLog | None = None,
            traces: list[TraceSummary] | None = None) -> Report:
    """Everything the report prints, from a decoded game log (and the ignition simulator's log)."""
    T = game.steps
    n, k = len(game.building_ids), len(game.brigade_ids)
    fier = game.fieryness
    burning = (fier >= 1) & (fier <= 3)
    max_d = float(game.config_int("fire.extinguish.max-distance", 50000))
    tank_max = game.config_int("fire.tank.maximum", 15000)
    one_shot = game.config_int("fire.extinguish.max-sum", 3000)
    first_step = max(1, game.config_int("kernel.agents.ignoreuntil", 3))
    refill_places = set(game.refuge_ids) | set(game.hydrant_ids)
    notes: list[str] = []

    # --- what the team believed: the newest fieryness any brigade perceived, before each step's commands
    belief = np.zeros((T + 2, n), dtype=np.int64)
    seen_burning = np.zeros((T + 2, n), dtype=bool)  # some brigade's perception of step t showed it burning
    seen_any = np.zeros((T + 2, n), dtype=bool)
    current = fier[0].copy()
    for t in range(1, T + 2):
        for got in game.seen[t].values():
            if got:
                idx = np.fromiter(got.keys(), dtype=np.int64, count=len(got))
                val = np.fromiter(got.values(), dtype=np.int64, count=len(got))
                current[idx] = val
                seen_any[t, idx] = True
                seen_burning[t, idx[(val >= 1) & (val <= 3)]] = True
        belief[t] = current

    # --- every kept command, classified
    cat_index = {c: i for i, c in enumerate(BUDGET)}
    categories = np.full((T + 1, k), -1, dtype=np.int64)
    budget = dict.fromkeys(BUDGET, 0)
    extra = {"to_stale_fire": 0, "rest_with_water_while_unseen_fire": 0, "moves_without_progress": 0}
    ext = {"total": 0, "at_non_burning_target": 0, "accepted": 0, "accepted_at_burning": 0,
           "accepted_at_non_burning": 0, "rejected": 0, "non_burning_target_not_perceived_by_sender": 0,
           "wetting": 0, "from_inside_refuge": 0}
    water = {"on_burning": 0, "on_non_burning": 0, "wetting": 0}
    shots: list[tuple[int, int, int, int]] = []  # (step, building index, brigade index, water) accepted
    bxy_of = game.building_xy
    from protocol import messages as m

    for t in range(first_step, T + 1):
        unseen_fire = bool((burning[t - 1] & ~((belief[t] >= 1) & (belief[t] <= 3))).any())
        believed = np.flatnonzero((belief[t] >= 1) & (belief[t] <= 3))
        for j, bid in enumerate(game.brigade_ids):
            w_prev, w_now = int(game.water[t - 1, j]), int(game.water[t, j])
            place = int(game.position[t - 1, j])
            cmd = game.actions[t].get(bid)
            if game.hp[t - 1, j] <= 0 or game.buriedness[t - 1, j] > 0:
                cat = "disabled"
            elif cmd is None:
                cat = "no_command"
            elif isinstance(cmd, m.AKExtinguish):
                i = game.index_of(int(cmd.target))
                amount = int(cmd.water)
                accepted = any(min(tank_max, w_prev + r) - amount == w_now
                               for r in _refill_candidates(game, place)) and amount > 0
                target_burning = i is not None and bool(burning[t - 1, i])
                ext["total"] += 1
                if place in game.refuge_ids:
                    ext["from_inside_refuge"] += 1
                perceived = game.seen[t].get(bid, {})
                # Water its sender saw land on a building that never burnt was meant to stay there (the tactics'
                # rule 6), not a shot at a fire that had gone out.
                wetting = not target_burning and i is not None and perceived.get(i) in NEVER_BURNT
                if wetting:
                    ext["wetting"] += 1
                elif not target_burning:
                    ext["at_non_burning_target"] += 1
                    if i is None or i not in perceived:
                        ext["non_burning_target_not_perceived_by_sender"] += 1
                if accepted:
                    ext["accepted"] += 1
                    if i is not None:
                        shots.append((t, i, j, amount))
                    if target_burning:
                        ext["accepted_at_burning"] += 1
                        water["on_burning"] += amount
                        cat = "useful_extinguish"
                    elif wetting:
                        water["wetting"] += amount
                        cat = "wetting"
                    else:
                        ext["accepted_at_non_burning"] += 1
                        water["on_non_burning"] += amount
                        cat = "extinguish_not_burning"
                else:
                    ext["rejected"] += 1
                    cat = "extinguish_rejected"
            elif isinstance(cmd, m.AKMove):
                path = tuple(cmd.path)
                dest = path[-1] if path else place
                if cmd.destination_x != -1 and cmd.destination_y != -1:
                    point = (float(cmd.destination_x), float(cmd.destination_y))
                else:
                    point = game.area_xy.get(int(dest), (np.nan, np.nan))
                near = believed
                if near.size:
                    d = bxy_of[near] - np.asarray(point)
                    near = near[np.einsum("ij,ij->i", d, d) <= max_d * max_d]
                if dest == place and place in refill_places and w_prev < tank_max:
                    cat = "refilling"
                elif dest in refill_places and (w_prev < one_shot or near.size == 0):
                    cat = "to_refill"
                elif near.size:
                    cat = "to_fire"
                    if not burning[t - 1, near].any():
                        extra["to_stale_fire"] += 1
                else:
                    cat = "search"
                if len(path) > 1 and game.position[t, j] == place and \
                        (game.brigade_xy[t, j] == game.brigade_xy[t - 1, j]).all():
                    extra["moves_without_progress"] += 1
            elif isinstance(cmd, m.AKRest):
                if place in refill_places and w_prev < tank_max:
                    cat = "refilling"
                else:
                    cat = "rest"
                    if unseen_fire and w_prev >= one_shot:
                        extra["rest_with_water_while_unseen_fire"] += 1
            else:
                cat = "other"
            budget[cat] += 1
            categories[t, j] = cat_index[cat]
    budget_steps = (T + 1 - first_step) * k

    # --- fire episodes
    flags = list(ignition.flags) if ignition is not None else list(game.ignition_flags)
    if ignition is not None and set(ignition.flags) != set(game.ignition_flags):
        notes.append(f"ignition.out lists {len(ignition.flags)} ignition flags, the game log "
                     f"{len(game.ignition_flags)}; the report follows ignition.out")
    explosions = ignition.explosion_flags if ignition is not None else frozenset()
    flag_at: dict[tuple[int, int], tuple[int, int]] = {}  # (building id, step it could start burning) -> flag
    for s, b in flags:
        flag_at.setdefault((b, s + 1), (s, b))
    episodes: list[Episode] = []
    burnt_before: set[int] = set()
    shots_of: dict[int, list[tuple[int, int, int]]] = {}
    for t, i, j, amount in shots:
        shots_of.setdefault(i, []).append((t, j, amount))
    used_flags: set[tuple[int, int]] = set()
    for i, bid in enumerate(game.building_ids.tolist()):
        col = burning[:, i]
        t = 1
        while t <= T:
            if not col[t] or col[t - 1]:
                t += 1
                continue
            start = t
            end = start + 1
            while end <= T and col[end]:
                end += 1
            flag = flag_at.get((bid, start))
            if bid in game.initial_ignition and start <= 1:
                cause = "initial"
            elif flag is not None:
                cause = "explosion" if flag in explosions else "random"
                used_flags.add(flag)
            else:
                cause = "spread"
            ep = Episode(building=bid, start=start, cause=cause, reignition=bid in burnt_before)
            last = end if end <= T else T + 1  # perceptions / commands that could still see it burning
            hits = np.flatnonzero(seen_burning[start + 1:last + 1, i])
            ep.first_seen = int(start + 1 + hits[0]) if hits.size else None
            if end <= T:
                ep.end, ep.end_code = end, int(fier[end, i])
            mine = [(c, j, a) for c, j, a in shots_of.get(i, ()) if start + 1 <= c <= min(last, T)]
            if mine:
                ep.first_water = mine[0][0]
                ep.shots = len(mine)
                ep.water = sum(a for _, _, a in mine)
                ep.brigades = len({j for _, j, _ in mine})
            episodes.append(ep)
            burnt_before.add(bid)
            t = end
    episodes.sort(key=lambda e: (e.start, e.building))
    flag_rows = []
    for s, b in flags:
        i = game.index_of(b)
        effective = (s, b) in used_flags
        why = ""
        if not effective:
            if i is None:
                why = "not a building"
            elif not game.inflammable[i]:
                why = "not inflammable"
            else:
                why = f"fieryness {int(fier[min(s, T), i])} when flagged"
        flag_rows.append({"step": s, "building": b, "explosion": (s, b) in explosions, "effective": effective,
                          "why_not": why})

    # --- fire-steps no brigade saw (burning at the end of t; seen in the perception of t+1)
    fire_steps = int(burning[1:T].sum())
    unseen = int((burning[1:T] & ~seen_any[2:T + 1]).sum())

    # --- headline figures
    roots = [e for e in episodes if e.cause in ROOT_CAUSES]
    found = [e.seen_after for e in roots if e.seen_after is not None]
    never = len(roots) - len(found)
    # Counting a never-seen fire as seen at +∞ keeps the median honest when many are never found.
    censored = sorted(found) + [float("inf")] * never
    median_all = _median(censored) if censored else None
    all_found = [e.seen_after for e in episodes if e.seen_after is not None]
    headline = {
        # Of the commands meant for a fire: wetting shots (at buildings their sender saw unburnt) aside.
        "extinguish_non_burning_pct": (round(100.0 * ext["at_non_burning_target"] / (ext["total"] - ext["wetting"]), 1)
                                       if ext["total"] > ext["wetting"] else None),
        "extinguish_commands": ext["total"],
        "wetting_commands": ext["wetting"],
        "roots": len(roots),
        "roots_seen": len(found),
        "roots_never_seen": never,
        "median_ignition_to_first_seen": median_all if median_all is None or np.isfinite(median_all) else None,
        "median_ignition_to_first_seen_found_only": _median(found),
        "median_first_seen_all_episodes_found_only": _median(all_found),
        "episodes": len(episodes),
        "episodes_never_seen": sum(1 for e in episodes if e.first_seen is None),
    }

    final = fier[T]
    radio = _radio_summary(game)
    # Water damage (code 4) is a building that got water and never burnt: kept wet, or a shot gone astray.
    counts = {"burning": int(((final >= 1) & (final <= 3)).sum()), "put_out": int(((final >= 5) & (final <= 7)).sum()),
              "burnt_out": int((final == BURNT_OUT).sum()), "never_burnt": int(np.isin(final, NEVER_BURNT).sum()),
              "water_damaged": int((final == 4).sum())}
    return Report(
        source=source, steps=T, buildings=n, inflammable=int(game.inflammable.sum()), brigades=k,
        building_term=None, final_score=None, final_counts=counts, episodes=episodes, ignition_flags=flag_rows,
        budget=budget, budget_extra=extra, budget_steps=budget_steps, extinguish=ext,
        water={**water, "wasted_pct": (round(100.0 * water["on_non_burning"] /
                                             (water["on_burning"] + water["on_non_burning"]), 1)
                                       if water["on_burning"] + water["on_non_burning"] else None)},
        fire_steps=fire_steps, fire_steps_unseen=unseen, headline=headline, traces=list(traces or []),
        radio=radio, notes=notes, categories=categories, seen_any=seen_any, shots=shots, game=game,
    )


def _radio_summary(game: GameLog) -> dict[str, Any]:
    """The brigades' talk as the kernel kept it and as their mates heard it (from the log alone)."""
    from protocol import messages as m

    brigades = set(game.brigade_ids)
    sent = 0
    sent_bytes = 0
    peak = 0  # most bytes our brigades put on one channel in one step
    for t in range(len(game.speaks)):
        per_channel: dict[int, int] = {}
        for msgs in game.speaks[t].values():
            for msg in msgs:
                if isinstance(msg, m.AKSpeak):
                    sent += 1
                    sent_bytes += len(msg.message)
                    per_channel[msg.channel] = per_channel.get(msg.channel, 0) + len(msg.message)
        peak = max([peak, *per_channel.values()])
    heard = empty = 0
    for t in range(len(game.hearing)):
        for me, msgs in game.hearing[t].items():
            for sender, _channel, size in msgs:
                if sender in brigades and sender != me:
                    heard += size > 0
                    empty += size == 0
    mates = max(0, len(brigades) - 1)
    return {"reports_sent": sent, "bytes_sent": sent_bytes, "peak_channel_bytes_per_step": peak,
            "heard_by_mates": heard, "heard_empty": empty,
            "delivered_pct": round(100.0 * heard / (sent * mates), 1) if sent and mates else None}


# ------------------------------------------------------------------------------------------ run dirs


def find_game_log(run: Path) -> Path:
    """The game log of a run directory (or `run` itself when it is a .xz game log)."""
    if run.is_file():
        return run
    for candidate in (run / "logs" / "rescue.log.xz", run / "rescue.log.xz"):
        if candidate.is_file():
            return candidate
    if not run.exists():
        raise ReportError(f"{run}: no such run directory or game log")
    raise ReportError(f"{run}: no game log (expected logs/rescue.log.xz in a `firebrigade kernel` run dir)")


def report_run(run: Path, *, traces: Path | None = None) -> Report:
    """Read a run directory (or a bare game log) and analyse it."""
    run = Path(run)
    log_path = find_game_log(run)
    try:
        game = read_game(log_path)
        scores = replay_scores(log_path)
    except KernelRunError as exc:
        raise ReportError(str(exc)) from None
    base = run if run.is_dir() else log_path.parent
    ignition_path = next((p for p in (base / "logs" / "ignition.out", base / "ignition.out") if p.is_file()), None)
    ignition = read_ignition_out(ignition_path) if ignition_path is not None else None
    trace_dir = traces if traces is not None else (base / "traces" if (base / "traces").is_dir() else None)
    if traces is not None and not traces.is_dir():
        raise ReportError(f"{traces}: no such trace directory")
    summaries = read_traces(trace_dir, game) if trace_dir is not None else []
    rep = analyse(game, source=str(log_path), ignition=ignition, traces=summaries)
    if scores:
        last = scores[-1].score
        rep.building_term = round(float(last.building_term), 4)
        rep.final_score = round(float(last.legacy), 4)
    if ignition is None:
        rep.notes.append("no ignition.out: random ignitions come from the game log's IGNITION flags, "
                         "gas-station explosions are not told apart")
    if trace_dir is None:
        rep.notes.append("no brigade traces (connect --record DIR; give --traces DIR)")
    return rep


# ------------------------------------------------------------------------------------------ text


def _step(v: int | None) -> str:
    return "never" if v is None else f"+{v}"


def format_text(rep: Report, *, all_episodes: bool = False) -> str:
    """The human-readable report."""
    h = rep.headline
    lines = [f"run: {rep.source}", f"{rep.steps} steps, {rep.brigades} brigades, {rep.buildings} buildings "
             f"({rep.inflammable} inflammable)"]
    if rep.building_term is not None:
        lines.append(f"final score {rep.final_score}, building term √B {rep.building_term}")
    c = rep.final_counts
    lines.append(f"at the end: {c['burnt_out']} burnt out, {c['burning']} burning, {c['put_out']} put out, "
                 f"{c['never_burnt']} never burnt" + (f" ({c['water_damaged']} of them water-damaged)"
                                                     if c.get("water_damaged") else ""))
    lines.append("")
    pct = h["extinguish_non_burning_pct"]
    wet = rep.extinguish["wetting"]
    lines.append(f"extinguish commands at non-burning targets: "
                 f"{'-' if pct is None else f'{pct}%'} ({rep.extinguish['at_non_burning_target']} of "
                 f"{rep.extinguish['total'] - wet}"
                 + (f"; besides, {wet} wetting shots at buildings their sender saw unburnt)" if wet else ")"))
    med = h["median_ignition_to_first_seen"]
    med_found = h["median_ignition_to_first_seen_found_only"]
    lines.append(f"median ignition -> first seen (initial, random and explosion fires): "
                 f"{'never' if med is None else f'{med:g} steps'} over {h['roots']} "
                 f"({h['roots_never_seen']} never seen; over the {h['roots_seen']} seen: "
                 f"{'-' if med_found is None else f'{med_found:g}'})")
    lines.append("")
    lines.append("fires (start step, cause; f = first seen, w = first water, steps after the start):")
    shown = rep.episodes if all_episodes else [e for e in rep.episodes if e.cause != "spread" or
                                               e.outcome in ("burnt out", "burning at the end")]
    for e in shown:
        cause = e.cause + (" (re-ignition)" if e.reignition else "")
        end = "" if e.end is None else f"@{e.end}({e.end_code})"
        lines.append(f"  {e.building:>7}@{e.start:<4} {cause:<22} f{_step(e.seen_after):<6} "
                     f"w{_step(e.water_after):<6} {e.outcome}{end}"
                     + (f", {e.shots} shots from {e.brigades} brigade(s)" if e.shots else ""))
    if not all_episodes and len(shown) < len(rep.episodes):
        lines.append(f"  ({len(rep.episodes) - len(shown)} spread fires that were put out or went out not listed;"
                     f" --all lists them)")
    eff = sum(1 for f in rep.ignition_flags if f["effective"])
    lines.append(f"ignition flags: {len(rep.ignition_flags)}, of which {eff} lit a building")
    lines.append("")
    lines.append(f"time budget ({rep.budget_steps} brigade-steps):")
    for key in BUDGET:
        v = rep.budget[key]
        if v or key in ("useful_extinguish", "extinguish_not_burning", "to_fire", "to_refill", "refilling",
                        "search", "rest"):
            share = 100.0 * v / rep.budget_steps if rep.budget_steps else 0.0
            lines.append(f"  {BUDGET_LABELS[key]:<40} {v:>6}  {share:5.1f}%")
    lines.append(f"  of which travel to a fire already out: {rep.budget_extra['to_stale_fire']}; rest with "
                 f"water while a fire burned unseen: {rep.budget_extra['rest_with_water_while_unseen_fire']}; "
                 f"moves that left the brigade where it was: {rep.budget_extra['moves_without_progress']}")
    w = rep.water
    lines.append(f"water: {w['on_burning']} on burning buildings, {w['on_non_burning']} wasted on non-burning "
                 f"ones ({'-' if w['wasted_pct'] is None else str(w['wasted_pct']) + '%'}), "
                 f"{w['wetting']} kept in unburnt ones; "
                 f"{rep.extinguish['rejected']} extinguish commands rejected, "
                 f"{rep.extinguish['from_inside_refuge']} sent from inside a refuge")
    share = 100.0 * rep.fire_steps_unseen / rep.fire_steps if rep.fire_steps else 0.0
    lines.append(f"fire-steps no brigade saw: {rep.fire_steps_unseen} of {rep.fire_steps} ({share:.0f}%)")
    r = rep.radio
    if r.get("reports_sent"):
        lines.append(f"radio: {r['reports_sent']} reports kept by the kernel ({r['bytes_sent']} B, at most "
                     f"{r['peak_channel_bytes_per_step']} B on a channel in one step); mates heard "
                     f"{r['heard_by_mates']} ({r['delivered_pct']}% of what could be heard), "
                     f"{r['heard_empty']} emptied by noise")
    if rep.traces:
        lines.append("")
        lines.append("brigade traces:")
        for s in rep.traces:
            lines.append(f"  {s.agent_id}: {s.actions_sent} actions sent, {s.actions_not_kept} not kept by the "
                         f"kernel, {s.late} late; response p50 {s.response_ms_p50} ms, max {s.response_ms_max} ms;"
                         f" radio {s.speak_sent} sent ({s.speak_bytes} B), {s.heard} heard")
    for note in rep.notes:
        lines.append(f"note: {note}")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------ figure

_FINAL_COLOURS = {"never_burnt": "#e6e6e6", "put_out": "#9ecae1", "burnt_out": "#67000d", "burning": "#fd8d3c"}
_BUDGET_COLOURS = {
    "useful_extinguish": "#2ca02c", "extinguish_not_burning": "#d62728", "wetting": "#17becf",
    "extinguish_rejected": "#ff9896",
    "to_fire": "#ff7f0e", "to_refill": "#1f77b4", "refilling": "#aec7e8", "search": "#9467bd",
    "rest": "#c7c7c7", "no_command": "#000000", "disabled": "#8c564b", "other": "#e377c2",
}


def draw(rep: Report, path: Path) -> Path:
    """Map (left), fire timeline (right) and the team's time budget (bottom right) in one PNG."""
    from matplotlib.patches import Polygon

    from tools.plots import _pyplot, save_figure

    plt = _pyplot()
    game = rep.game
    if game is None or rep.categories is None or rep.seen_any is None:
        raise ReportError("the report holds no game to draw (built without analyse()?)")
    T = rep.steps
    fig = plt.figure(figsize=(16, 9))
    grid = fig.add_gridspec(3, 2, width_ratios=(1, 1.3), height_ratios=(1, 1, 0.7))
    ax_map = fig.add_subplot(grid[:, 0])
    ax_fire = fig.add_subplot(grid[0:2, 1])
    ax_budget = fig.add_subplot(grid[2, 1], sharex=ax_fire)

    final = game.fieryness[T]
    for i, outline in enumerate(game.outlines):
        if len(outline) < 3:
            continue
        f = int(final[i])
        state = ("burnt_out" if f == BURNT_OUT else "burning" if 1 <= f <= 3 else
                 "put_out" if 5 <= f <= 7 else "never_burnt")
        bid = int(game.building_ids[i])
        edge = "#2ca02c" if bid in game.refuge_ids else "#555555"
        ax_map.add_patch(Polygon(outline / 1000.0, closed=True, facecolor=_FINAL_COLOURS[state], edgecolor=edge,
                                 linewidth=2.0 if bid in game.refuge_ids else 0.5))
    for h in game.hydrant_ids:
        x, y = game.area_xy.get(h, (np.nan, np.nan))
        ax_map.plot(x / 1000.0, y / 1000.0, "v", color="#1f77b4", markersize=7)
    for j in range(len(game.brigade_ids)):
        xy = game.brigade_xy[:, j] / 1000.0
        ax_map.plot(xy[:, 0], xy[:, 1], "-", linewidth=1.0, alpha=0.6)
    for e in rep.episodes:
        if e.cause == "spread":
            continue
        i = game.index_of(e.building)
        x, y = game.building_xy[i] / 1000.0
        marker = "*" if e.cause == "initial" else "o"
        ax_map.plot(x, y, marker, markersize=12 if marker == "*" else 8,
                    markerfacecolor="black" if e.first_seen is not None else "none", markeredgecolor="red")
    ax_map.set_aspect("equal")
    ax_map.autoscale_view()
    ax_map.set_title("final state (grey never burnt, blue put out, dark red burnt out, orange burning);\n"
                     "* initial, o random fire (filled: seen), v hydrant, green outline refuge, lines: brigades",
                     fontsize=8)
    ax_map.set_xlabel("x (m)")
    ax_map.set_ylabel("y (m)")

    burnt = [i for i in range(len(game.building_ids)) if ((game.fieryness[:, i] >= 1) &
                                                           (game.fieryness[:, i] <= 3)).any()]
    first = {e.building: e.start for e in reversed(rep.episodes)}
    burnt.sort(key=lambda i: first.get(int(game.building_ids[i]), 0))
    row = {i: r for r, i in enumerate(burnt)}
    steps = np.arange(1, T + 1)
    for i, r in row.items():
        col = game.fieryness[1:, i]
        on = (col >= 1) & (col <= 3)
        seen = rep.seen_any[2:T + 2, i] if rep.seen_any.shape[0] >= T + 2 else np.zeros(T, dtype=bool)
        seen = np.concatenate([seen, np.zeros(max(0, T - len(seen)), dtype=bool)])[:T]
        ax_fire.scatter(steps[on & seen], np.full(int((on & seen).sum()), r), s=4, color="#fd8d3c", marker="s")
        ax_fire.scatter(steps[on & ~seen], np.full(int((on & ~seen).sum()), r), s=4, color="#d62728", marker="s")
        out = col == BURNT_OUT
        if out.any():
            ax_fire.plot([steps[out][0], T], [r, r], color="#67000d", linewidth=0.8)
    for t, i, _j, _w in rep.shots:
        if i in row:
            ax_fire.plot(t, row[i], "|", color="black", markersize=6)
    for e in rep.episodes:
        i = game.index_of(e.building)
        if e.cause != "spread" and i in row:
            ax_fire.plot(e.start, row[i], "*" if e.cause == "initial" else "o", color="blue", markersize=5)
    if len(burnt) <= 60:
        ax_fire.set_yticks(range(len(burnt)))
        ax_fire.set_yticklabels([str(int(game.building_ids[i])) for i in burnt], fontsize=6)
    else:  # a big city: ids would overlap
        ax_fire.set_ylabel(f"{len(burnt)} buildings that burned, by first ignition")
    ax_fire.set_title("fires: orange burning and seen, red burning unseen by every brigade, | accepted water, "
                      "o/* random/initial ignition, dark line burnt out", fontsize=8)

    bins = np.arange(0, T + 10, 10)
    cats = rep.categories
    bottom = np.zeros(len(bins) - 1)
    for c, key in enumerate(BUDGET):
        counts = np.array([(cats[b0:b1] == c).sum() for b0, b1 in zip(bins[:-1], bins[1:], strict=True)],
                          dtype=float)
        if counts.any():
            ax_budget.bar(bins[:-1] + 5, counts, width=10, bottom=bottom, color=_BUDGET_COLOURS[key],
                          label=BUDGET_LABELS[key])
            bottom += counts
    ax_budget.set_xlabel("step")
    ax_budget.set_ylabel("brigade-steps / 10 steps")
    ax_budget.legend(fontsize=6, ncol=3, loc="upper left", bbox_to_anchor=(0, -0.25))
    h = rep.headline
    med = h["median_ignition_to_first_seen"]
    fig.suptitle(f"{rep.source}: √B {rep.building_term}, extinguish at non-burning targets "
                 f"{h['extinguish_non_burning_pct']}%, median ignition→seen "
                 f"{'never' if med is None else f'{med:g} steps'}", fontsize=10)
    return save_figure(fig, path)
