"""Episodes in sim_lite: a Gymnasium-shaped environment driven by the decision module through `FireView`.

``env = FireEnv(city)``; ``views, info = env.reset(seed=...)``; then each step
``views, reward, terminated, truncated, info = env.step(commands)`` with one `agent.tactics` command (or None:
nothing sent) per brigade; `run_episode` gets them from the team's tactics (`env.team(strategy)`,
`sim_lite.team`), the same tactics the live agent plays, so sim_lite decides nothing itself. ``views`` is
the team's `FireView` (brigades indexed by ``me``); ``reward`` is `agent.decision.reward.step_reward(view).total`.

One call of `step` is kernel step t = time + 1, in the kernel's order (SIMULATION.md §1.5, §2, §4.4):

1. ignitions flagged during t − 1 are applied (inflammable, fieryness 0 or 4);
2. the brigades' commands (dropped while t < 3, `kernel.agents.ignoreuntil`);
3. refill, then extinguish validation, from the positions at the end of t − 1; movement of the brigades
   that did not extinguish;
4. the fire model's step with the accepted water;
5. misc: civilian health from the fieryness at the end of t − 1 (and the collapse effects at t = 2 when
   the optional earthquake is on);
6. the ignition simulator flags buildings from the state at t − 1 (they burn from t + 1);
7. scores (legacy and RSL21) on the state at the end of t.

**terminated** when nothing burns and nothing can: no building on fire (codes 1–3), no building at or above
the ignition temperature (a hot burnt-out building can still light a neighbour), no ignition pending, and no
random ignitions configured (λ = 0). The air grid is not consulted, since it only holds heat that came from
buildings and decays by 0.86 per step. **truncated** at ``steps`` (the kernel's ``kernel.timesteps``, 300). After an early termination ``info["final"]``
holds the scores at ``steps`` and the step rewards of the skipped steps (hurt civilians keep losing HP).

Time labels: the view after step t has ``time == t``; the kernel shows that state to its agents in the KASense of
time t + 1, and the commands chosen on it run in step t + 1 — here too. Checked against the recorded `testfire`
kernel run (tests/sim_lite/test_env_trace.py): same tank levels step by step, same extinguish step ±1. (The
reset view already shows scenario fires as heating, the kernel's first KASense not yet; commands on it are
dropped either way.)

**Perception** (``perception``): ``"los"`` (the default) gives the decision module what the kernel's
line-of-sight perception would have told the team (`sim_lite.perception`, PROTOCOL.md §5.8): after every step
each brigade perceives from its position with the map's ``perception.los.*`` settings (``perception_config``;
`read_map_config` reads them), and the sightings are folded into one `TeamBelief`, as the live agent's
`WorldModel` folds its team's KASense: buildings hold their last seen fieryness and (integer) temperature,
``view.last_seen`` the step each was last seen (`agent.world.NEVER_SEEN` before), civilians are those seen at
least once, with HP and damage rounded as the kernel reports them. The step reward is that view's, as on the
kernel, where the agent only knows what it saw; scores are always the true world's. ``"omniscient"`` keeps the
whole world in the view (exact values, every building seen every step), for experiments.

What the view does not model: communication (the team shares one model, as the live agent's brigades of one
process do); brigades take no damage and meet no blockades.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from agent.decision.reward import RewardParts, step_reward
from agent.fireview import FireConfig, FireView, on_fire
from agent.radio import team_channel
from agent.tactics import Command
from agent.team import TEAM_MODES
from sim_lite.brigades import MOVE_MM_PER_STEP, SECONDS_PER_STEP, Brigades
from sim_lite.city import GAS_STATION, HYDRANT, REFUGE, City, Scenario
from sim_lite.civilians import CIVILIAN_MM_PER_STEP, Civilians, CivilianWalk, MiscParams, draw_brokenness
from sim_lite.ignition import Ignition, IgnitionParams, ignitable
from sim_lite.perception import (
    PERCEPTION_MODES,
    PerceptionConfig,
    TeamBelief,
    line_of_sight,
    read_perception_config,
    round_to_precision,
)
from sim_lite.rcrs_cfg import read_cfg_included, read_cfgs
from sim_lite.roads import road_graph
from sim_lite.score import Score, Scorer
from sim_lite.team import CivilianSightings, RadioNoise, RadioTeam, SharedTeam, tactical_map
from sim_lite.world_profile import DEFAULT_PROFILE, PROFILE_NAMES, WorldProfile, get_profile

log = logging.getLogger(__name__)

IGNITION_TEMPERATURE = 47.0  # resq-fire.*_ignition default, for fire models without `ignition_temperature`
PROFILES = PROFILE_NAMES  # world profiles (sim_lite.world_profile)


class FireModelLike(Protocol):
    """What the env needs of `sim_lite.fire.FireModel`."""

    fieryness: np.ndarray
    temperature: np.ndarray

    def ignite(self, indices) -> None: ...

    def step(self, water_per_building: np.ndarray) -> Any: ...


FireFactory = Callable[[City, Any, np.random.Generator], FireModelLike]


def _default_fire_factory(city: City, params: Any, rng: np.random.Generator) -> FireModelLike:
    from sim_lite.fire import FireModel, FireParams  # the physics module

    return FireModel(city, params if params is not None else FireParams(), rng=rng)


@dataclass
class StepInfo:
    """What `step` reports beside the reward (also as the `info` dict, see `as_dict`)."""

    time: int
    reward: RewardParts
    score: Score
    counts: np.ndarray  # buildings per fieryness code 0–8
    extinguish_sent: int
    extinguish_accepted: int
    water_used: int

    def as_dict(self) -> dict[str, Any]:
        return {
            "time": self.time,
            "reward_parts": self.reward.to_json(),
            "score": self.score.as_dict(),
            "legacy": self.score.legacy,
            "rsl21": self.score.rsl21,
            "fieryness_counts": self.counts.tolist(),
            "extinguish_sent": self.extinguish_sent,
            "extinguish_accepted": self.extinguish_accepted,
            "water_used": self.water_used,
        }


#: Namespace of the radio noise's random stream (`FireEnv.reset`).
RADIO_STREAM = 0x7AD10


class FireEnv:
    """One city, N brigades, the scenario's civilians and fires; see the module docstring."""

    def __init__(
        self,
        city: City,
        *,
        n_brigades: int | None = None,
        profile: str | WorldProfile = DEFAULT_PROFILE,
        fire_config: FireConfig | None = None,
        params: Any = None,
        steps: int = 300,
        ignition: IgnitionParams | None = None,
        extra_fires: Sequence[int] = (),
        collapse: bool = False,
        misc: MiscParams | None = None,
        speed_sd: float = 0.0,
        fire_factory: FireFactory | None = None,
        early_termination: bool = True,
        ignite_at: dict[int, Sequence[int]] | None = None,
        civilians_walk: bool = False,
        perception: str = "los",
        perception_config: PerceptionConfig | None = None,
        rng: np.random.Generator | None = None,
        scenario: Scenario | None = None,
        team: str = "shared",
        radio_noise: RadioNoise | None = None,
    ) -> None:
        """`profile`: the world (`sim_lite.world_profile`, the same object the kernel launcher reads): its
        civilian model, its random ignition rate unless `ignition` is given, its score (`score_name`).
        `extra_fires`: building ids lit before step 1 besides the scenario's. `speed_sd` (mm/s): per-brigade
        walking-speed spread drawn at reset (the kernel's is 100; 0 keeps every brigade at 42 m/step).
        `early_termination`: False runs every episode to `steps` (benchmarks). `ignite_at`: step -> building
        indices lit just before that step (0: at reset, like scenario fires), for staged lessons; the episode
        does not terminate while some are still to come. `civilians_walk`: undamaged civilians walk to the
        nearest refuge (the sample civilian agent's rule, `sim_lite.civilians.CivilianWalk`); off by default.
        `collapse`: the collapse simulator's earthquake at t = 1 and its injuries at t = 2; off by default
        because it does not depend on fire fighting. `rng`: the generator a `reset()` without seed draws from
        (default: seeded with 0, so every run is reproducible). `perception`: "los" or "omniscient" (module
        docstring); `perception_config`: the map's `perception.los.*` (default: the shipped maps' values).
        `scenario`: fires, civilians and brigade starts to use instead of `city.scenario` (the city itself is
        never changed, so several envs can share it; refuges, hydrants and gas stations stay the city's, and a
        scenario naming others is refused). `team`: "shared" (one belief and one board, as `connect
        --team shared`) or "radio" (one of each per brigade, mates heard a step late, as `connect --team
        radio`; `sim_lite.team.RadioTeam`); radio needs line-of-sight perception. `radio_noise`: the radio
        team's channel noise (`MapConfig.radio_noise`; default none)."""
        self.world = get_profile(profile)  # ProfileError (a ValueError) names an unknown one
        if steps < 1:
            raise ValueError(f"steps must be ≥ 1, got {steps}")
        if perception not in PERCEPTION_MODES:
            raise ValueError(f"unknown perception {perception!r}; known: {', '.join(PERCEPTION_MODES)}")
        if team not in TEAM_MODES:
            raise ValueError(f"unknown team {team!r}; known: {', '.join(TEAM_MODES)}")
        if team == "radio" and perception != "los":
            raise ValueError("a radio team needs line-of-sight perception (perception='los')")
        self.team_kind = team
        self.radio_noise = radio_noise or RadioNoise()
        self.city = city
        self.static = city.map_static()
        self.profile = self.world.name
        self.config = fire_config or FireConfig()
        self.params = params
        self.steps = int(steps)
        # Random ignitions: the caller's, else the profile's rate, else none (staged fires only).
        lam = self.world.ignition_lambda
        self.ignition_params = ignition or IgnitionParams(random_lambda=0.0 if lam is None else lam)
        self.collapse = collapse
        self.misc = misc or MiscParams()
        self.speed_sd = float(speed_sd)
        self.fire_factory = fire_factory or _default_fire_factory
        self.early_termination = early_termination
        self.civilians_walk = civilians_walk
        self.perception = perception
        self.perception_config = perception_config or PerceptionConfig()
        self.sight = line_of_sight(city, self.perception_config) if perception == "los" else None
        self.belief: TeamBelief | None = None
        #: The building indices each brigade perceived in the last step (line of sight only).
        self.sightings: list[np.ndarray] = []
        #: The civilian indices each brigade perceived in the last step (line of sight only).
        self.civilian_sightings: list[np.ndarray] = []
        self.ignite_at = {int(k): np.asarray(v, dtype=np.int64).reshape(-1) for k, v in (ignite_at or {}).items()}
        self._last_scheduled = max(self.ignite_at, default=0)
        self.graph = road_graph(city)
        self._n_buildings = city.n_buildings
        self._inflammable = city.inflammable
        self._refuge_mask = city.building_urn == REFUGE
        self._hydrant_nodes = np.flatnonzero(city.road_urn == HYDRANT) + city.n_buildings
        self._scorer = Scorer(self.static.total_area, city.importance)
        scen = city.scenario if scenario is None else scenario
        _check_places(city, scen)
        self.scenario = scen
        self._start_fires = [city.building_index(b) for b in (*scen.fires, *extra_fires)]
        starts = [self.graph.node(a) for a in scen.fire_brigades]
        self.n_brigades = len(starts) if n_brigades is None else int(n_brigades)
        if self.n_brigades < 0:
            raise ValueError(f"n_brigades must be ≥ 0, got {n_brigades}")
        self._scenario_starts = starts
        self._civ_nodes = [self.graph.node(a) for a in scen.civilians]
        top = int(max(self.graph.node_ids.max(initial=0), 0))
        self.brigade_ids = np.arange(top + 1, top + 1 + self.n_brigades, dtype=np.int64)
        self.civilian_ids = np.arange(top + 1 + self.n_brigades, top + 1 + self.n_brigades + len(self._civ_nodes), dtype=np.int64)
        self._master = rng if rng is not None else np.random.default_rng(0)
        self.time = 0
        self.fire: FireModelLike | None = None

    @property
    def score_name(self) -> str:
        """'legacy' or 'rsl21': the profile's score function (the map's own for `head`: RSL21 today)."""
        return self.world.score or "rsl21"

    # ---- Gymnasium-shaped API ---------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None) -> tuple[FireView, dict[str, Any]]:
        if seed is not None:
            self._master = np.random.default_rng(seed)
        seeds = self._master.integers(0, 2**63, 4)
        fire_rng, civ_rng, ign_rng, place_rng = (np.random.default_rng(s) for s in seeds)
        self._civ_rng = civ_rng
        # The radio's noise draws from a stream of its own, so the other streams stay as a shared team's.
        self._radio_rng = np.random.default_rng([RADIO_STREAM, int(seeds[0])])
        self.time = 0
        if self.fire is not None and hasattr(self.fire, "reset"):
            # Same city: keep the model (and its per-map precomputation), restart its state and noise.
            self.fire.reset()
            self.fire.rng = fire_rng
        else:
            self.fire = self.fire_factory(self.city, self.params, fire_rng)
        start = np.asarray(self._start_fires, dtype=np.int64)
        if 0 in self.ignite_at:
            start = np.concatenate([start, self.ignite_at[0]])
        if start.size:
            self.fire.ignite(start)
        starts = list(self._scenario_starts[: self.n_brigades])
        if len(starts) < self.n_brigades:
            roads = np.flatnonzero(self.graph.is_road)
            starts += place_rng.choice(roads, size=self.n_brigades - len(starts)).tolist()
        speeds = None
        if self.speed_sd > 0:
            v = place_rng.normal(MOVE_MM_PER_STEP / SECONDS_PER_STEP, self.speed_sd, self.n_brigades)
            speeds = (np.maximum(v, 0.0) * SECONDS_PER_STEP).tolist()
        self.brigades = Brigades(
            self.graph, self.city.building_xy, self._refuge_mask, self._hydrant_nodes, self.config,
            self.brigade_ids, starts, speeds,
        )
        civ_building = np.array([n if n < self._n_buildings else -1 for n in self._civ_nodes], dtype=np.int64)
        civ_xy = self.graph.node_xy[np.asarray(self._civ_nodes, dtype=np.int64)].reshape(-1, 2)
        self.civilians = Civilians(
            self.civilian_ids, civ_building, civ_xy, self._refuge_mask, self.city.code,
            profile=self.world.civilian_model, params=self.misc,
        )
        self._walk = (
            CivilianWalk(self.civilians, self.graph, self._civ_nodes, np.flatnonzero(self._refuge_mask), CIVILIAN_MM_PER_STEP)
            if self.civilians_walk
            else None
        )
        self._ignition = Ignition(self.city, self.ignition_params, ign_rng)
        self._pending = np.zeros(0, dtype=np.int64)
        self._brokenness = np.zeros(self._n_buildings, dtype=np.int64)
        self._fier = np.asarray(self.fire.fieryness, dtype=np.int64).copy()
        self._temp = np.asarray(self.fire.temperature, dtype=np.float64).copy()
        if self.sight is not None:
            self.belief = TeamBelief(self._n_buildings, self.civilians.ids, self.perception_config)
            self._civ_sight: dict[tuple[float, float], np.ndarray] = {}
        view = self._view()
        score = self._scorer.score(self._fier, self.civilians.hp)
        info = StepInfo(0, step_reward(view), score, np.bincount(self._fier, minlength=9), 0, 0, 0).as_dict()
        self.last_view, self.last_score = view, score
        self.final_score = score
        return view, info

    def step(self, commands: Sequence[Command | None]) -> tuple[FireView, float, bool, bool, dict[str, Any]]:
        """One kernel step with one `agent.tactics` command per brigade (None: nothing sent; [] for none)."""
        if self.fire is None:
            raise RuntimeError("call reset() before step()")
        t = self.time + 1
        fire = self.fire
        scheduled = self.ignite_at.get(t)
        if scheduled is not None:
            self._pending = np.unique(np.concatenate([self._pending, scheduled]))
        if self._pending.size:
            lit = self._pending[ignitable(self._fier[self._pending], self._inflammable[self._pending])]
            if lit.size:
                fire.ignite(lit)
            self._pending = np.zeros(0, dtype=np.int64)
        delivered, sent, accepted = self.brigades.execute(commands, self._fier, t, self.static.index_of)
        fire.step(delivered)
        prev = self._fier
        if self.collapse:
            self._earthquake(t)
        self.civilians.step(self._civ_rng, prev)
        if self._walk is not None:
            self._walk.step()  # traffic moves them during t; misc saw their position at t − 1
        self._pending = self._ignition.flags(t, prev)
        self._fier = np.asarray(fire.fieryness, dtype=np.int64).copy()
        self._temp = np.asarray(fire.temperature, dtype=np.float64).copy()
        self.time = t
        view = self._view()
        parts = step_reward(view)
        score = self._scorer.score(self._fier, self.civilians.hp)
        info = StepInfo(t, parts, score, np.bincount(self._fier, minlength=9), sent, accepted, int(delivered.sum()))
        self.last_view, self.last_score = view, score
        self.final_score = score
        terminated = self.early_termination and t < self.steps and self._fire_over()
        truncated = t >= self.steps
        out = info.as_dict()
        if terminated:
            out["final"] = self._project_to_end(view)
        return view, parts.total, terminated, truncated, out

    # ---- helpers ------------------------------------------------------------------------------------------
    def ignite_next(self, indices: Sequence[int] | np.ndarray) -> None:
        """Flag buildings (indices) as the ignition simulator would: they are lit before the next step (if
        inflammable with fieryness 0 or 4) and burn from it. A pending flag also keeps the episode going."""
        idx = np.asarray(indices, dtype=np.int64).reshape(-1)
        if idx.size and ((idx < 0) | (idx >= self._n_buildings)).any():
            raise ValueError(f"building indices out of range 0..{self._n_buildings - 1}: {idx.tolist()}")
        self._pending = np.unique(np.concatenate([self._pending, idx]))

    def brigade_areas(self) -> list[int]:
        """The area id each brigade stands in now."""
        ids = self.graph.node_ids
        return [int(ids[k]) for k in self.brigades.node]

    def team(self, strategy: Any) -> SharedTeam:
        """The team's tactics for the episode just reset (`sim_lite.team`), playing `strategy`."""
        tmap = tactical_map(self.city, self.graph, self.perception_config, self.config)
        if self.team_kind == "radio":
            return RadioTeam(tmap, strategy, self.brigade_ids.tolist(), self.config, lambda: self.sightings,
                             noise=self.radio_noise, rng=self._radio_rng, civilians=self._civilians_seen)
        return SharedTeam(tmap, strategy, self.brigade_ids.tolist(), self.config)

    def _project_to_end(self, view: FireView) -> dict[str, Any]:
        """Scores at `steps` and the step rewards of the steps left, once the fire is over for good.

        With no fire and none possible the buildings no longer change, so only civilian health moves on
        (a hurt civilian keeps losing HP); this runs misc alone for the remaining steps, on a copy."""
        civ = copy.deepcopy(self.civilians)
        rng = np.random.default_rng(self._civ_rng.integers(2**63))
        rest = 0.0
        bel = self.belief

        def seen(hp: np.ndarray, damage: np.ndarray) -> dict[str, np.ndarray]:
            # Under line of sight the team goes on knowing the civilians it knows, at the kernel's precision.
            if bel is None:
                return {"civilian_hp": hp.copy(), "civilian_damage": damage.copy()}
            known = bel.civ_known
            return {"civilian_hp": round_to_precision(hp[known], bel.config.hp_precision),
                    "civilian_damage": round_to_precision(damage[known], bel.config.damage_precision)}

        for t in range(self.time + 1, self.steps + 1):
            hurt = (civ.hp > 0) & (civ.d > 0).any(axis=1)
            if not hurt.any():
                # Nothing changes any more: every remaining step has the same reward.
                v = dataclasses.replace(view, **seen(civ.hp, civ.damage))
                rest += step_reward(v).total * (self.steps + 1 - t)
                break
            civ.step(rng, self._fier)
            v = dataclasses.replace(view, time=t, **seen(civ.hp, civ.damage))
            rest += step_reward(v).total
        score = self._scorer.score(self._fier, civ.hp)
        self.final_score = score
        return {"time": self.steps, "legacy": score.legacy, "rsl21": score.rsl21, "score": score.as_dict(),
                "reward_rest": rest}

    def _earthquake(self, t: int) -> None:
        """Collapse simulator at t = 1; misc applies its effects one step later (SIMULATION.md §3.4)."""
        if t == 1:
            self._brokenness = draw_brokenness(self._civ_rng, self.city.code, self.misc)
        elif t == 2:
            self.civilians.apply_collapse(self._civ_rng, self._brokenness, self._brokenness)

    def _fire_over(self) -> bool:
        if self._pending.size or self.ignition_params.random_lambda > 0 or self.time < self._last_scheduled:
            return False
        if np.count_nonzero(on_fire(self._fier)):
            return False
        # The fire model's own per-building ignition temperatures (from the map's config); the constant only
        # serves fire models that do not expose them.
        t_ign = getattr(self.fire, "ignition_temperature", IGNITION_TEMPERATURE)
        return not np.count_nonzero((self._temp >= t_ign)[self._inflammable])

    def _perceive(self) -> None:
        """Fold this step's line-of-sight perception of every brigade into the team's beliefs."""
        sight, civ, b = self.sight, self.civilians, self.brigades
        positions = list(map(tuple, b.xy.tolist()))
        # The union of what each brigade sees; a building seen twice is folded in twice, to the same values.
        parts = self.sightings = [sight.buildings_seen(x, y) for x, y in positions]
        seen_b = parts[0] if len(parts) == 1 else np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)
        seen_c = np.zeros(0, dtype=np.int64)
        self.civilian_sightings = [seen_c] * len(positions)
        if civ.n:
            # Civilians stand still unless they walk: then whom a position sees is kept for the episode.
            civ_sight = self._civ_sight if self._walk is None else {}
            mask = np.zeros(civ.n, dtype=bool)
            each = []
            for key in positions:
                hit = civ_sight.get(key)
                if hit is None:
                    hit = civ_sight[key] = sight.humans_seen(*key, civ.xy[:, 0], civ.xy[:, 1])
                mask |= hit
                each.append(hit.nonzero()[0])
            seen_c = mask.nonzero()[0]
            self.civilian_sightings = each
        self.belief.observe(self.time, seen_b, self._fier, self._temp, seen_c, civ.xy, civ.building, civ.hp,
                            civ.damage)

    def _civilians_seen(self) -> CivilianSightings | None:
        """What each brigade saw of the civilians in the last step, for a team whose brigades keep their own."""
        if self.belief is None:
            return None
        c = self.civilians
        return CivilianSightings(self.civilian_sightings, self.belief.civilian_ids, c.xy, c.building, c.hp,
                                 c.damage, self.perception_config)

    def _view(self) -> FireView:
        if self.belief is not None:
            return self._belief_view()
        civ = self.civilians
        b = self.brigades
        return FireView(
            static=self.static,
            time=self.time,
            fieryness=self._fier,
            temperature=self._temp,
            civilian_ids=civ.ids,
            civilian_xy=civ.xy if self._walk is None else civ.xy.copy(),  # fixed unless civilians walk
            civilian_building=civ.building if self._walk is None else civ.building.copy(),
            civilian_hp=civ.hp.copy(),
            civilian_damage=civ.damage.copy(),
            brigade_ids=b.ids,
            brigade_xy=b.xy.copy(),
            brigade_water=b.water.copy(),
            config=self.config,
        )

    def _belief_view(self) -> FireView:
        """The team's beliefs after this step's perception (civilians: the ones seen so far, by id)."""
        self._perceive()
        bel, b = self.belief, self.brigades
        known = bel.civ_known.nonzero()[0]
        return FireView(
            static=self.static,
            time=self.time,
            fieryness=bel.fieryness.copy(),
            temperature=bel.temperature.copy(),
            civilian_ids=bel.civilian_ids[known],
            civilian_xy=bel.civ_xy[known],
            civilian_building=bel.civ_building[known],
            civilian_hp=bel.civ_hp[known],
            civilian_damage=bel.civ_damage[known],
            brigade_ids=b.ids,
            brigade_xy=b.xy.copy(),
            brigade_water=b.water.copy(),
            config=self.config,
            last_seen=bel.last_seen.copy(),
        )


# ---- running whole episodes ---------------------------------------------------------------------------------


@dataclass
class EpisodeResult:
    seed: int | None
    steps: int
    terminated: bool
    legacy: float  # scores at `steps` (projected past an early termination, see FireEnv._project_to_end)
    rsl21: float
    score: dict[str, float]  # their terms
    reward_sum: float  # over the steps run
    reward_parts: dict[str, float]  # summed over the steps run
    reward_rest: float  # step rewards of the steps an early termination skipped (0 if none)
    fieryness_counts: list[int]  # at the end
    extinguish_accepted: int
    water_used: int
    seconds: float
    history: list[dict[str, Any]] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        d = dict(self.__dict__)
        if not self.history:
            d.pop("history")
        return d


def _check_places(city: City, scen: Scenario) -> None:
    """The env plays the scenario's fires, civilians and brigade starts, but the refuges, hydrants and gas
    stations the city was typed with when it was loaded: a scenario naming others would be ignored without a
    word, and its brigades would refill where its author did not put water."""
    static = city.map_static()  # cached on the city
    have = {
        "refuges": static.refuge_ids,
        "hydrants": static.hydrant_ids,
        "gas stations": city.building_ids[city.building_urn == GAS_STATION],
    }
    for what, named in (("refuges", scen.refuges), ("hydrants", scen.hydrants), ("gas stations", scen.gas_stations)):
        missing = sorted(set(int(i) for i in named) - set(have[what].tolist()))
        if missing:
            shown = ", ".join(str(i) for i in missing[:5]) + (", ..." if len(missing) > 5 else "")
            raise ValueError(f"the scenario names {what} the city does not have ({shown}): load the map with this "
                             f"scenario (sim_lite.gml.load_map(map_dir, scenario_path)) so they are built")


def run_episode(
    env: FireEnv,
    strategy: Any,
    seed: int | None = None,
    *,
    history: bool = False,
    on_step: Callable[[FireView, dict[str, Any]], None] | None = None,
) -> EpisodeResult:
    """Run one episode with a strategy or policy (anything with ``choose(view, me)``), played by the team's
    tactics (`agent.tactics` through `sim_lite.team.SharedTeam`), as the live agent plays it.

    The strategy's ``refill_threshold(config)`` (if any) drives the tactics' refill rule; a learner gets
    ``choose`` when the tactics need a target and ``observe(view, me)`` while its brigade refills.
    ``end_episode(final_view)`` is called at the end if the strategy has it.
    """
    started = _time.perf_counter()
    view, info = env.reset(seed=seed)
    team = env.team(strategy)
    keys = ("water_damage", "fiery", "burnt_out", "civilians", "total")
    parts_sum = dict.fromkeys(keys, 0.0)
    reward_sum = 0.0
    accepted = water = 0
    hist: list[dict[str, Any]] = []
    rest = 0.0
    terminated = truncated = False
    while not (terminated or truncated):
        commands = team.commands(view, env.brigade_areas())
        view, reward, terminated, truncated, info = env.step(commands)
        reward_sum += reward
        for k in keys:
            parts_sum[k] += info["reward_parts"][k]
        accepted += info["extinguish_accepted"]
        water += info["water_used"]
        if history:
            hist.append(info)
        if terminated:
            rest = info["final"]["reward_rest"]
        if on_step is not None:
            on_step(view, info)
    end = getattr(strategy, "end_episode", None)
    if callable(end):
        end(view)
    score = env.final_score
    return EpisodeResult(
        seed=seed,
        steps=env.time,
        terminated=terminated,
        legacy=score.legacy,
        rsl21=score.rsl21,
        score=score.as_dict(),
        reward_sum=reward_sum,
        reward_parts=parts_sum,
        reward_rest=rest,
        fieryness_counts=info["fieryness_counts"],
        extinguish_accepted=accepted,
        water_used=water,
        seconds=_time.perf_counter() - started,
        history=hist,
    )


# ---- map configuration ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MapConfig:
    """The parts of a map's `config/*.cfg` the episode needs."""

    fire_config: FireConfig
    random_lambda: float
    timesteps: int
    legacy_score: bool
    perception: PerceptionConfig = PerceptionConfig()
    radio_noise: RadioNoise = RadioNoise()  # the radio team's channel (comms.cfg)


def read_map_config(map_dir: str | Path) -> MapConfig:
    """`fire.*` limits (resq-fire.cfg), `ignition.random.lambda`, `kernel.timesteps`, the score function,
    `perception.los.*` and the radio team's channel noise (comms.cfg) of an RCRS map directory; defaults
    (`FireConfig()`, λ 0, 300 steps, no noise) where a file or key is missing."""
    cfg = Path(map_dir) / "config"
    keys = read_cfgs(cfg / name for name in ("kernel.cfg", "resq-fire.cfg", "ignition.cfg", "score.cfg"))

    def num(key: str, default: float) -> float:
        raw = keys.get(key)
        if raw is None:
            return default
        try:
            return float(raw)
        except ValueError:
            raise ValueError(f"{cfg}: {key}={raw!r} is not a number") from None

    fc = FireConfig.from_config(lambda key, default: int(num(key, default)))
    return MapConfig(
        fire_config=fc,
        random_lambda=num("ignition.random.lambda", 0.0),
        timesteps=int(num("kernel.timesteps", 300)),
        legacy_score="Legacy" in keys.get("score.function", ""),
        perception=read_perception_config(map_dir),
        radio_noise=_radio_noise(read_cfg_included(cfg / "comms.cfg")),
    )


def _radio_noise(comms: dict[str, str]) -> RadioNoise:
    """The noise of the channel a radio team uses (`agent.radio.team_channel`, the live agent's choice)."""
    channel = team_channel(comms)
    return RadioNoise() if channel is None else RadioNoise.from_config(comms, channel.index)


__all__ = ["FireEnv", "EpisodeResult", "run_episode", "read_map_config", "MapConfig", "StepInfo"]
