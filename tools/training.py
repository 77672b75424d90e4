"""Lesson-by-lesson training (seed §4.4, §5.1) in sim_lite: lessons, the curriculum and its convergence rule.

Read top to bottom: hyper-parameters (the paper's defaults), the convergence criterion, the six lessons and
how their maps are generated from a seed, one episode, one lesson, the whole curriculum.

**Lessons.** Each lesson is a scenario set of four generated maps (seed §5.1), drawn from the training seed,
so a curriculum is reproducible from one number and never shares a city with evaluation (`tools.evaluation`
draws its cities from another seed namespace). On each map four placements of the lesson's fires, civilians
and brigade starts are drawn, and the 16 scenarios are played in turn (every map, then every map again with
the next placement …). Conditions grow lesson by lesson:

1. one fire;
2. several fires in different parts of the city (spread apart by farthest-point choice) at different
   fieriness: they ignite at different steps and the brigades are held until the last has lit (and at least
   `preburn` steps), so at the brigades' first decision the oldest fire has burnt for several steps;
3. as 2, plus one civilian, placed next to one of the fires (so protecting it is a choice that matters);
4. as 2, plus several civilians, one next to a fire, the others anywhere;
5. as 4, with the kernel's extinguish distance (`fire.extinguish.max-distance`, 50 m), so brigades must move;
6. as 5, with the kernel's tank (`fire.tank.maximum` 15000), so brigades must go and refill.

A lesson may also draw a share (`LessonSpec.paper_share`, 0 in `LESSONS`) of its placements like the
evaluation's test scenarios (`paper_like_placement`). Measured (γ 0.99, tuning cases 200–229, seeds 0–2):
shares 0.5 and 1.0 did not beat the default lessons on held-out cities, so the curriculum keeps 0.

Lessons may also start a share of placements from large fires (`LessonSpec.big_fire_share`, 0 in `LESSONS`):
a pre-burn of `big_preburn` (20–70) steps, and in half of them no civilian next to a fire; `LessonSpec.episodes`
bounds a lesson's episodes (min, max). Measured (γ 0.99, tuning cases 200–229, training seeds 0–2), share 0.5 in
lessons 4–6 with 300-step episodes and 96–200 episodes in lessons 5–6: states updated 56/96/93 → 97/105/120,
held-out decisions in never-updated states 17 % → 1–2 %, but held-out scores did not rise (heldout-3fires mean
over seeds 1.257 → 1.257, heldout-4fires 1.039 → 1.023; seed 0 lost paper-4fires); shares 0.3 and longer
lessons did no better. The spread between training seeds (±0.1) is larger than any of these changes: the
values of the often-visited early states, not coverage, limit the learnt policy. So the curriculum keeps 0.

Before lesson 5 the extinguish distance is unlimited, and before lesson 6 the tank never runs dry (both as
`FireConfig` values far beyond any map), the seed's order of difficulty. Fires start in wooden buildings.

**Convergence** (the seed's "end condition of each training phase"): with K = `window` (16, one round of
the lesson's scenarios, so the average is free of the scenario mix) and P = `patience` (16), a lesson has
converged at episode e when the K-episode moving averages of the score ending at e − P … e all lie within
``band · max(1, |m_e|)`` of each other (band 2 %). If that never holds the lesson stops at `max_episodes`
and is recorded as not converged. "Greedy policy unchanged" is deliberately not part of the rule: with
α = 0.7 the argmax of near-equivalent actions (several actions naming the same building) keeps flipping
even at ε ≈ 1e-5 in every lesson — measured — so it would never hold; the CSV's `policy_changed` column
still reports it per episode.

**Validation** (``Hyperparameters.validate``, off by default): after every round the greedy table is scored
once on each of the lesson's scenarios, and the lesson hands on the table of its best validation (α = 0.7
makes the table mostly its newest samples). Measured: it did not improve held-out scores, so it is opt-in.

**Score** of an episode is the kernel's legacy score at its last step, (A + H)·√B. A lesson without civilians
has A = H = 0 and a legacy score of 0 whatever the brigades do, so there the building factor √B (the legacy
score of a city whose civilians are all well) is used instead; the CSV carries both.

**Reward and step size** (``Hyperparameters.reward``, ``average_early``): the reading of the seed's reward
(`agent.decision.reward.READINGS`, written into the table) and the optional max(α, 1/n) step
(`agent.decision.sarsa`); defaults are the paper's reward and constant α. The greedy choice ignores entries
never updated and uses the table's default action in unvisited states (`agent.decision.qtable`).

**ε schedule**: ε starts at ``epsilon_start`` (1.0) in lesson 1 and is multiplied by 0.9 after every episode
(seed §5.1). Later lessons start from the previous lesson's table and restart ε at ``lesson_epsilon`` (0.5):
they must explore the new conditions, but the table already holds what earlier lessons taught, and a fresh
start at 1.0 would overwrite it (α = 0.7 keeps only 30 % of an old value per update).
"""

from __future__ import annotations

import csv
import io
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from agent import team as team_rules
from agent.decision.policy import QPolicy
from agent.decision.qtable import QTable
from agent.decision.reward import reward_reading
from agent.decision.sarsa import ALPHA, EPSILON_DECAY, GAMMA, Sarsa
from agent.fireview import FireConfig
from sim_lite.city import BUILDING, City
from sim_lite.env import EpisodeResult, FireEnv, run_episode
from sim_lite.fire import cached_fire_model
from sim_lite.ignition import IgnitionParams
from sim_lite.procgen import CityOptions, generate_city

log = logging.getLogger(__name__)

# Seed namespaces: training cities and evaluation cities are drawn from disjoint seed sequences.
TRAIN_NAMESPACE = 7001
UNLIMITED = 10**9  # mm / water units: beyond any map and any episode's use


# ---------------------------------------------------------------------------------------------------------
# Hyper-parameters (seed §5.1 defaults) and the convergence criterion.


@dataclass(frozen=True)
class Hyperparameters:
    alpha: float = ALPHA  # learning rate, seed §5.1: 0.7
    gamma: float = GAMMA  # discount, seed §5.1: 0.5
    epsilon_start: float = 1.0  # ε of the first episode of lesson 1 (a zero table knows nothing)
    epsilon_decay: float = EPSILON_DECAY  # ε ← ε · 0.9 per episode, seed §5.1
    lesson_epsilon: float = 0.5  # ε restarts here in lessons after the first
    epsilon_floor: float = 0.0
    validate: bool = False  # keep the lesson's table with the best greedy validation score (see docstring)
    reward: str = "paper"  # reward reading (agent.decision.reward.READINGS), stored in the table
    average_early: bool = False  # step max(α, 1/n) on the n-th update of an entry (agent.decision.sarsa)

    def to_json(self) -> dict:
        return dict(self.__dict__)


# The paper's values (seed §5.1) and the shipped table's recipe (qtables/pretrained.npz, README "Results"):
# the same but γ 0.99, which did better than the paper's 0.5 on tuning cases 200–229. `firebrigade train`
# defaults to RECIPE; `--paper-defaults` gives PAPER.
PAPER = Hyperparameters()
RECIPE = replace(PAPER, gamma=0.99)


@dataclass(frozen=True)
class Convergence:
    window: int = 16  # K: episodes in the score's moving average (one round of a lesson's 16 scenarios)
    patience: int = 16  # P: episodes the moving average must stay inside the band
    band: float = 0.02  # relative: max − min of the average ≤ band · max(1, |average|)
    max_episodes: int = 200  # cap per lesson; reaching it means "not converged"

    def to_json(self) -> dict:
        return dict(self.__dict__)


def policy_signature(table: QTable) -> bytes:
    """The greedy policy (`QTable.greedy` of every state), as bytes."""
    return table.greedy_actions().astype(np.int8).tobytes()


class ConvergenceTracker:
    """Feeds the criterion one episode at a time; `converged_at` is the 1-based episode it first held.

    Converged at episode e: e ≥ K + P and the K-episode moving averages ending at e − P … e all lie within
    ``band · max(1, |m_e|)`` of each other (score units: 1 ≈ one civilian's worth of legacy score).
    """

    def __init__(self, rule: Convergence) -> None:
        self.rule = rule
        self.scores: list[float] = []
        self.averages: list[float] = []  # moving average ending at each episode (shorter at the start)
        self.converged_at: int | None = None

    def add(self, score: float) -> bool:
        self.scores.append(float(score))
        k = self.rule.window
        self.averages.append(float(np.mean(self.scores[-k:])))
        if self.converged_at is None and self._holds():
            self.converged_at = len(self.scores)
        return self.converged_at is not None

    def _holds(self) -> bool:
        r, n = self.rule, len(self.scores)
        if n < r.window + r.patience:
            return False
        recent = np.asarray(self.averages[n - r.patience - 1:])
        return float(recent.max() - recent.min()) <= r.band * max(1.0, abs(recent[-1]))


def converged_at(scores: Sequence[float], rule: Convergence) -> int | None:
    """The criterion on a whole score series."""
    tracker = ConvergenceTracker(rule)
    for s in scores:
        tracker.add(s)
    return tracker.converged_at


# ---------------------------------------------------------------------------------------------------------
# The six lessons (seed §4.4) and their generated maps.


@dataclass(frozen=True)
class LessonSpec:
    number: int
    name: str
    fires: tuple[int, int]  # how many fires, inclusive range
    max_ignition_delay: int  # fires after the first ignite at a random step in 1..this (0: all at once)
    civilians: tuple[int, int]  # inclusive range
    civilians_near_fire: int  # of those, how many are placed next to a fire
    distance_limited: bool
    tank_limited: bool
    steps: int  # episode length (the kernel's 300 is used where brigades must move and refill)
    preburn: int = 8  # brigades start no earlier than this step: the first fire has spread a little
    second_fire_near: float = 0.5  # with civilians: chance that a second fire starts next to the first one
    # City size of maps 1..4: small to Sakae-like, so the volume and distance bins of big real maps (one
    # building is 1/626 of Sakae) are visited in training too, not only those of small cities.
    blocks: tuple[tuple[int, int], ...] = ((2, 2), (3, 3), (4, 3), (8, 6))
    n_brigades: int = 2
    # Share of placements drawn like the evaluation's test scenarios (`paper_like_placement`): one civilian
    # with 2–3 fires among its nearest buildings and one far away, all lit at once, no pre-burn.
    paper_share: float = 0.0
    # Share of placements with a long pre-burn (`big_preburn` steps, uniform): the brigades start when the fires
    # are already large (volume levels 2–5, several free edges), the states evaluation meets once a fire got
    # away; in half of them no civilian is placed next to a fire (fires far from every civilian).
    big_fire_share: float = 0.0
    big_preburn: tuple[int, int] = (20, 70)
    # (min, max) episodes of this lesson; None: (0, the convergence rule's max_episodes).
    episodes: tuple[int, int] | None = None

    def fire_config(self) -> FireConfig:
        kernel = FireConfig()
        return FireConfig(
            max_distance=kernel.max_distance if self.distance_limited else UNLIMITED,
            max_water_per_step=kernel.max_water_per_step,
            tank_maximum=kernel.tank_maximum if self.tank_limited else UNLIMITED,
            refill_rate=kernel.refill_rate,
            hydrant_refill_rate=kernel.hydrant_refill_rate,
        )

    def to_json(self) -> dict:
        d = dict(self.__dict__)
        d["fire_config"] = self.fire_config().__dict__
        return d


LESSONS: tuple[LessonSpec, ...] = (
    LessonSpec(1, "one fire", (1, 1), 0, (0, 0), 0, False, False, 120),
    LessonSpec(2, "several fires, different fieriness", (2, 3), 12, (0, 0), 0, False, False, 150),
    LessonSpec(3, "several fires and one civilian", (2, 3), 12, (1, 1), 1, False, False, 150),
    LessonSpec(4, "several fires and several civilians", (2, 3), 12, (2, 3), 1, False, False, 150),
    LessonSpec(5, "extinguish distance limited", (2, 3), 12, (2, 3), 1, True, False, 200),
    LessonSpec(6, "tank capacity limited", (2, 3), 12, (2, 3), 1, True, True, 200),
)


def lesson_spec(number: int) -> LessonSpec:
    for spec in LESSONS:
        if spec.number == number:
            return spec
    raise ValueError(f"no lesson {number}; lessons are 1..{len(LESSONS)}")


def parse_lessons(text: str) -> list[int]:
    """'1-6', '3', '1,3,5' or '2-4,6' → sorted lesson numbers; ValueError on anything else."""
    out: set[int] = set()
    for part in text.replace(" ", "").split(","):
        if not part:
            continue
        lo, _, hi = part.partition("-")
        try:
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise ValueError(f"bad lesson range {part!r} (use e.g. 1-6, 3 or 1,3,5)") from None
        if a > b:
            raise ValueError(f"bad lesson range {part!r}: {a} > {b}")
        for n in range(a, b + 1):
            lesson_spec(n)
            out.add(n)
    if not out:
        raise ValueError("no lessons given")
    return sorted(out)




@dataclass(frozen=True)
class TrainingWorld:
    """The world a curriculum trains in, recorded in the table's provenance ("world").

    The default is the world of the tables trained before issue 12: the `paper` profile's civilians (fire hurts
    them), the lessons' staged fires only (``ignitions="staged"``; ``"profile"`` adds the profile's random
    ignitions) and the whole world in view (``perception="omniscient"``; ``"los"``: the kernel's line of sight).
    The shipped recipe trains in `RECIPE_WORLD`."""

    profile: str = "paper"
    perception: str = "omniscient"
    ignitions: str = "staged"

    def __post_init__(self) -> None:
        from sim_lite.perception import PERCEPTION_MODES
        from sim_lite.world_profile import get_profile

        get_profile(self.profile)  # a ProfileError (ValueError) naming an unknown one
        if self.perception not in PERCEPTION_MODES:
            raise ValueError(f"unknown perception {self.perception!r}; known: {', '.join(PERCEPTION_MODES)}")
        if self.ignitions not in ("staged", "profile"):
            raise ValueError(f"ignitions must be 'staged' or 'profile', got {self.ignitions!r}")

    def env_kwargs(self) -> dict[str, Any]:
        kw: dict[str, Any] = {"profile": self.profile, "perception": self.perception}
        if self.ignitions == "staged":
            kw["ignition"] = IgnitionParams()  # the lessons light their own fires, nothing else does
        return kw

    def to_json(self) -> dict[str, str]:
        return {"profile": self.profile, "perception": self.perception, "ignitions": self.ignitions,
                "simulator": "sim_lite"}

    @staticmethod
    def of_table(table: QTable) -> TrainingWorld | None:
        """The sim_lite world a table's provenance records it was trained in; None if it records none (or
        was last trained on the kernel, a world sim_lite can only approximate)."""
        world = table.provenance.get("world")
        if not isinstance(world, dict) or world.get("simulator") != "sim_lite":
            return None
        return TrainingWorld(world["profile"], world.get("perception", "omniscient"),
                             world.get("ignitions", "staged"))


#: sim_lite's default world for training and evaluation code that names none (the experiments, benchmarks and
#: tests whose recorded figures were measured there): the `paper` profile, omniscient, staged fires.
TRAINING_WORLD = TrainingWorld()
TRAINING_PROFILE = TRAINING_WORLD.profile
#: The shipped recipe's world (`firebrigade train`'s default; qtables/pretrained.npz): the kernel's `fire-era`
#: profile that `finetune` and the live runs play (fire never hurts a civilian), seen by line of sight as the
#: live brigades see. Fires are the lessons' staged ones only, so the curriculum keeps the paper's shape: the
#: profile's random ignitions (λ 0.05 a step) would light about 6 more fires in lesson 1's one-fire city.
RECIPE_WORLD = TrainingWorld("fire-era", "los", "staged")


def make_env(city: City, *, world: TrainingWorld | None = None, **kwargs: Any) -> FireEnv:
    """A `FireEnv` whose resets reuse the city's fire precomputation, in `world` (default: the training
    world); explicit `profile`, `perception` or `ignition` keywords win."""
    for key, value in (world or TRAINING_WORLD).env_kwargs().items():
        kwargs.setdefault(key, value)
    return FireEnv(city, fire_config=kwargs.pop("fire_config", None), fire_factory=cached_fire_model, **kwargs)


@dataclass(frozen=True)
class Placement:
    """Where a lesson episode's fires, civilians and brigades start (building / road indices)."""

    ignite_at: tuple[tuple[int, tuple[int, ...]], ...]  # (step, building indices lit just before it), 0 = reset
    civilians: tuple[int, ...]
    brigade_roads: tuple[int, ...]

    @property
    def fires(self) -> tuple[int, ...]:
        return tuple(i for _, v in self.ignite_at for i in v)

    hold_until: int  # brigades act from this step on (after the pre-burn and the last ignition)


@dataclass(eq=False)
class LessonMap:
    """One scenario of a lesson: a generated city (map `index`) with one placement of the lesson's fires,
    civilians and brigade starts (variant `variant` of that map)."""

    spec: LessonSpec
    index: int  # 0-based map number
    city: City
    placement: Placement
    variant: int = 0
    world: TrainingWorld = TRAINING_WORLD

    def env(self) -> FireEnv:
        """An env of this city with the placement as its scenario, handed to the env (the shared `City` is not
        changed, so several placements share it and its cached fire precomputation). Fires of later steps are
        the env's staged ignitions (`FireEnv(ignite_at=...)`)."""
        city, placement = self.city, self.placement
        ids = city.building_ids
        first = dict(placement.ignite_at).get(0, ())
        scenario = replace(
            city.scenario,
            fires=tuple(int(ids[b]) for b in first),
            civilians=tuple(int(ids[c]) for c in placement.civilians),
            fire_brigades=tuple(int(city.road_ids[r]) for r in placement.brigade_roads),
        )
        late = {d: list(v) for d, v in placement.ignite_at if d > 0}
        return make_env(city, world=self.world, scenario=scenario, n_brigades=self.spec.n_brigades,
                        fire_config=self.spec.fire_config(), steps=self.spec.steps, ignite_at=late or None)


def training_city_options(blocks: tuple[int, int]) -> CityOptions:
    """Training cities: mostly 1-floor (a fifth 2-floor) buildings with the GIS's material mix (SIMULATION.md
    §6) on block grids. Two brigades can put out a fire in such a city if they choose well, and lose it
    if they do not; with 3-floor buildings (which two brigades cannot cool, §7 G3) every choice loses."""
    return CityOptions(
        blocks=blocks,
        lots_per_block=3,
        rows_per_block=2,
        floors=(1, 2),
        floor_probs=(0.8, 0.2),
        materials=(0, 1, 2),
        material_probs=(0.75, 0.20, 0.05),
        n_refuges=1,
        n_hydrants=2,
        n_fires=0,
        n_civilians=0,
        n_brigades=0,
    )


def spread_apart(xy: np.ndarray, candidates: np.ndarray, k: int, rng: np.random.Generator) -> list[int]:
    """k candidates in different parts of the city: a random first one, then each next one chosen at random
    among the 3 candidates farthest from those already chosen."""
    chosen = [int(rng.choice(candidates))]
    while len(chosen) < min(k, len(candidates)):
        rest = candidates[~np.isin(candidates, chosen)]
        d = np.min(np.linalg.norm(xy[rest][:, None, :] - xy[chosen][None, :, :], axis=2), axis=1)
        top = rest[np.argsort(-d, kind="stable")[:3]]
        chosen.append(int(rng.choice(top)))
    return chosen


def near(xy: np.ndarray, centre: int, candidates: np.ndarray, rng: np.random.Generator, nearest: int = 4) -> int:
    """A random one of the `nearest` candidates closest to building `centre` (itself excluded)."""
    rest = candidates[candidates != centre]
    d = np.linalg.norm(xy[rest] - xy[centre], axis=1)
    return int(rng.choice(rest[np.argsort(d, kind="stable")[:nearest]]))


def lesson_rng(seed: int, lesson: int, purpose: int) -> np.random.Generator:
    return np.random.default_rng([TRAIN_NAMESPACE, int(seed), int(lesson), int(purpose)])


PAPER_NEAR_CANDIDATES = 6  # "near": among the 6 buildings closest to the civilian's
PAPER_FAR_QUANTILE = 0.75  # "far": among the buildings farther from the civilian than 75 % of all


def paper_fire_layout(city: City, n_near: int, n_far: int,
                      rng: np.random.Generator) -> tuple[int, np.ndarray, np.ndarray]:
    """The seed's test situation (§5.1) on a city, as building indices: (the civilian's building, the fires
    near it, the fires far from it). The civilian is in an ordinary building away from the map edge (inside
    the 60 % of them closest to their mean), so its near fires can surround it; "near" and "far" as above."""
    xy = city.building_xy
    ordinary = np.flatnonzero(city.building_urn == BUILDING)
    if ordinary.size < PAPER_NEAR_CANDIDATES + n_far + 2:
        raise ValueError(f"{city.name}: {ordinary.size} ordinary buildings are too few for a paper scenario")
    d_centre = np.linalg.norm(xy[ordinary] - xy[ordinary].mean(axis=0), axis=1)
    civ = int(rng.choice(ordinary[d_centre <= np.quantile(d_centre, 0.6)]))
    others = ordinary[ordinary != civ]
    d = np.linalg.norm(xy[others] - xy[civ], axis=1)
    near_pool = others[np.argsort(d, kind="stable")[:PAPER_NEAR_CANDIDATES]]
    near = rng.choice(near_pool, size=n_near, replace=False)
    far = rng.choice(others[d >= np.quantile(d, PAPER_FAR_QUANTILE)], size=n_far, replace=False)
    return civ, near, far


def paper_like_placement(spec: LessonSpec, city: City, rng: np.random.Generator) -> Placement:
    """A civilian in an inner building, 2–3 fires among its nearest buildings and one in the far quarter, all
    lit at step 0 (the seed's test situation, on a training city); the lesson's further civilians anywhere."""
    civ, near_fires, far_fires = paper_fire_layout(city, int(rng.integers(2, 4)), 1, rng)
    fires = [int(b) for b in (*near_fires, *far_fires)]
    n_civ = int(rng.integers(spec.civilians[0], spec.civilians[1] + 1))
    ordinary = np.flatnonzero(city.building_urn == BUILDING)
    safe = ordinary[~np.isin(ordinary, [civ, *fires])]
    civilians = [civ] + [int(rng.choice(safe)) for _ in range(max(0, n_civ - 1))]
    starts = rng.choice(len(city.road_ids), size=spec.n_brigades, replace=True)
    return Placement(ignite_at=((0, tuple(fires)),), civilians=tuple(civilians),
                     brigade_roads=tuple(int(r) for r in starts), hold_until=0)


def draw_placement(spec: LessonSpec, city: City, rng: np.random.Generator) -> Placement:
    """The lesson's fires (spread apart, staggered), civilians (some next to a fire) and brigade starts; a
    `spec.paper_share` of placements are `paper_like_placement` instead."""
    if spec.paper_share > 0 and rng.random() < spec.paper_share:
        return paper_like_placement(spec, city, rng)
    xy = city.building_xy
    ordinary = np.flatnonzero(city.building_urn == BUILDING)
    # Fires start in wooden buildings: steel and concrete ones may go out by themselves (SIMULATION.md §7 G1)
    # before a later fire has lit, and a lesson's fire should be one the brigades have to fight.
    wooden = ordinary[city.code[ordinary] == 0]
    n_fires = int(rng.integers(spec.fires[0], spec.fires[1] + 1))
    fires = spread_apart(xy, wooden if wooden.size >= n_fires else ordinary, n_fires, rng)
    if spec.max_ignition_delay > 0:
        delays = [0] + sorted(int(rng.integers(1, spec.max_ignition_delay + 1)) for _ in fires[1:])
    else:
        delays = [0] * len(fires)
    big = spec.big_fire_share > 0 and rng.random() < spec.big_fire_share
    preburn = int(rng.integers(spec.big_preburn[0], spec.big_preburn[1] + 1)) if big else spec.preburn
    near_count = 0 if big and rng.random() < 0.5 else spec.civilians_near_fire
    n_civ = int(rng.integers(spec.civilians[0], spec.civilians[1] + 1))
    safe = ordinary[~np.isin(ordinary, fires)]
    civilians: list[int] = []
    for c in range(n_civ):
        if c < near_count:
            civilians.append(near(xy, fires[c % len(fires)], safe, rng))
        else:
            civilians.append(int(rng.choice(safe)))
    if civilians and len(fires) >= 2 and near_count and rng.random() < spec.second_fire_near:
        # A second fire next to the first civilian: a civilian caught between fires, as in the seed's tests.
        free = wooden[~np.isin(wooden, fires) & ~np.isin(wooden, civilians)]
        if free.size:
            fires[-1] = near(xy, civilians[0], free, rng)
    ignite_at: dict[int, list[int]] = {}
    for b, d in zip(fires, delays, strict=True):
        ignite_at.setdefault(d, []).append(b)
    starts = rng.choice(len(city.road_ids), size=spec.n_brigades, replace=True)
    return Placement(
        ignite_at=tuple((d, tuple(v)) for d, v in sorted(ignite_at.items())),
        civilians=tuple(civilians),
        brigade_roads=tuple(int(r) for r in starts),
        hold_until=max(preburn, max(delays) + 1),
    )


def build_lesson_map(spec: LessonSpec, index: int, rng: np.random.Generator, *, variants: int = 1,
                     blocks: tuple[int, int] | None = None) -> list[LessonMap]:
    """Map `index` of a lesson from `rng`, with `variants` placements drawn on it."""
    city = generate_city(rng, training_city_options(blocks or spec.blocks[index % len(spec.blocks)]))
    city.name = f"lesson{spec.number}-map{index + 1}"
    return [LessonMap(spec, index, city, draw_placement(spec, city, rng), v) for v in range(variants)]


def build_lesson(spec: LessonSpec, seed: int, n_maps: int = 4, variants: int = 4) -> list[LessonMap]:
    """The lesson's scenario set: `n_maps` cities (map k drawn from (seed, lesson, k)), `variants`
    placements on each, in play order: every map once with placement 0, then every map with placement 1 …"""
    per_map = [build_lesson_map(spec, k, lesson_rng(seed, spec.number, 100 + k), variants=variants)
               for k in range(n_maps)]
    return [per_map[k][v] for v in range(variants) for k in range(n_maps)]


# ---------------------------------------------------------------------------------------------------------
# One episode: staged ignitions, brigades held until the last fire has lit, then the strategy plays.


class HeldStrategy:
    """Wraps a strategy so the brigades neither act nor learn before step `hold_until` (the fires pre-burn)."""

    def __init__(self, inner: Any, hold_until: int) -> None:
        self.inner = inner
        self.hold_until = int(hold_until)
        self.name = getattr(inner, "name", "strategy")

    def _held(self, view: Any) -> bool:
        return view.time + 1 < self.hold_until  # the command chosen on this view runs at step time + 1

    def choose(self, view: Any, me: int) -> int | None:
        return None if self._held(view) else self.inner.choose(view, me)

    def observe(self, view: Any, me: int) -> None:
        inner = getattr(self.inner, "observe", None)
        if inner is not None and not self._held(view):
            inner(view, me)

    def rests(self, step: int) -> bool:
        """Held brigades rest (no patrol, no refill) until the command of step `hold_until` (`agent.team.rests`)."""
        return step < self.hold_until or team_rules.rests(self.inner, step)

    def refill_threshold(self, config: FireConfig) -> int | None:
        inner = getattr(self.inner, "refill_threshold", None)
        return inner(config) if callable(inner) else None

    def end_episode(self, final_view: Any) -> None:
        inner = getattr(self.inner, "end_episode", None)
        if callable(inner):
            inner(final_view)


def play_episode(lesson_map: LessonMap, strategy: Any, seed: int) -> EpisodeResult:
    """One episode of a lesson map with a strategy or a learning `QPolicy` (`sim_lite.env.run_episode`),
    plus the lesson's staged start: fires listed for step d > 0 are lit just before step d (the env's
    `ignite_at`), and before `hold_until` the brigades neither act nor learn."""
    hold = lesson_map.placement.hold_until
    played = HeldStrategy(strategy, hold) if hold > 0 else strategy
    return run_episode(lesson_map.env(), played, seed)


def episode_score(result: EpisodeResult) -> float:
    """Legacy score; with no civilians (legacy ≡ 0) the building factor √B instead (module docstring)."""
    if result.score.get("n_civilians", 0) > 0:
        return float(result.legacy)
    return float(result.score["building_term"])


# ---------------------------------------------------------------------------------------------------------
# One lesson, then the curriculum.

CSV_COLUMNS = (
    "lesson", "lesson_name", "map", "variant", "episode", "global_episode", "seed", "score", "legacy", "rsl21",
    "buildings", "alive", "civilians", "reward", "reward_water_damage", "reward_fiery", "reward_burnt_out",
    "reward_civilians", "epsilon", "steps", "terminated", "updates", "policy_changed", "converged", "seconds",
)


@dataclass
class EpisodeRecord:
    lesson: int
    lesson_name: str
    map: int
    variant: int
    episode: int
    global_episode: int
    seed: int
    score: float
    legacy: float
    rsl21: float
    buildings: float
    alive: int
    civilians: int
    reward: float
    reward_water_damage: float
    reward_fiery: float
    reward_burnt_out: float
    reward_civilians: float
    epsilon: float
    steps: int
    terminated: bool
    updates: int
    policy_changed: bool
    converged: bool
    seconds: float

    def row(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in CSV_COLUMNS}


@dataclass
class LessonResult:
    spec: LessonSpec
    episodes: list[EpisodeRecord]
    converged_at: int | None
    final_score: float  # mean score of the last window's episodes
    seconds: float
    validations: list[tuple[int, float]] = field(default_factory=list)  # (episode, greedy score)
    kept: int | None = None  # episode whose table was kept (best greedy validation), None: the last

    def to_json(self) -> dict:
        return {
            "lesson": self.spec.number,
            "name": self.spec.name,
            "episodes": len(self.episodes),
            "converged_at": self.converged_at,
            "final_score": self.final_score,
            "seconds": round(self.seconds, 3),
            "validations": [[e, round(v, 6)] for e, v in self.validations],
            "kept_table_of_episode": self.kept,
        }

    @staticmethod
    def from_json(data: dict, rows: Sequence[dict]) -> LessonResult:
        """A finished lesson back from `to_json` and its episodes' CSV rows (a training checkpoint)."""
        return LessonResult(lesson_spec(int(data["lesson"])), [EpisodeRecord(**r) for r in rows],
                            data["converged_at"], float(data["final_score"]), float(data["seconds"]),
                            [(int(e), float(v)) for e, v in data.get("validations", [])],
                            data.get("kept_table_of_episode"))


EpisodeCallback = Callable[[EpisodeRecord], None]


def train_on_maps(
    table: QTable,
    maps: Sequence[LessonMap],
    spec: LessonSpec,
    hyper: Hyperparameters,
    rule: Convergence,
    rng: np.random.Generator,
    *,
    epsilon: float,
    first_global_episode: int = 1,
    on_episode: EpisodeCallback | None = None,
) -> LessonResult:
    """SARSA on `maps` in turn until the convergence rule holds or `rule.max_episodes` is reached.

    With ``hyper.validate``, after every round over the maps (and at the end) the greedy table is scored
    on every map once (`validation_score`), and the lesson hands on the table of the best validation, so a
    last unlucky update (α = 0.7 keeps 70 % of the newest sample) cannot throw a good policy away."""
    started = time.perf_counter()
    learner = Sarsa(table, hyper.alpha, hyper.gamma, epsilon, rng, hyper.epsilon_floor, hyper.epsilon_decay,
                    average_early=hyper.average_early)
    tracker = ConvergenceTracker(rule)
    records: list[EpisodeRecord] = []
    validations: list[tuple[int, float]] = []
    best: tuple[float, int, np.ndarray] | None = None
    before = policy_signature(table)

    def validate(episode: int) -> None:
        nonlocal best
        v = validation_score(table, maps)
        validations.append((episode, v))
        if best is None or v > best[0] + 1e-9:
            best = (v, episode, table.values.copy())

    if hyper.validate:
        validate(0)
    min_episodes, max_episodes = spec.episodes if spec.episodes is not None else (0, rule.max_episodes)
    for episode in range(1, max_episodes + 1):
        m = maps[(episode - 1) % len(maps)]
        eps = learner.epsilon
        policy = QPolicy(table, learner=learner)
        seed = int(rng.integers(0, 2**31 - 1))
        result = play_episode(m, policy, seed)  # ends with policy.end_episode: terminal updates, ε decay
        after = policy_signature(table)
        score = episode_score(result)
        done = tracker.add(score) and episode >= min_episodes  # converged, and the lesson's minimum played
        p = result.reward_parts
        rec = EpisodeRecord(
            lesson=spec.number, lesson_name=spec.name, map=m.index + 1, variant=m.variant + 1, episode=episode,
            global_episode=first_global_episode + episode - 1, seed=seed, score=round(score, 6),
            legacy=round(result.legacy, 6), rsl21=round(result.rsl21, 6),
            buildings=round(float(result.score["buildings"]), 6), alive=int(result.score["alive"]),
            civilians=int(result.score["n_civilians"]), reward=round(result.reward_sum, 3),
            reward_water_damage=p["water_damage"], reward_fiery=p["fiery"], reward_burnt_out=p["burnt_out"],
            reward_civilians=round(p["civilians"], 3), epsilon=round(eps, 6), steps=result.steps,
            terminated=result.terminated, updates=policy.updates, policy_changed=after != before,
            converged=done, seconds=round(result.seconds, 4),
        )
        before = after
        records.append(rec)
        if on_episode is not None:
            on_episode(rec)
        if hyper.validate and (done or episode % len(maps) == 0 or episode == max_episodes):
            validate(episode)
        if done:
            break
    k = min(rule.window, len(records))
    final = float(np.mean([r.score for r in records[-k:]])) if records else 0.0
    kept = None
    if best is not None and best[1] != len(records):
        table.values[:] = best[2]
        kept = best[1]
    return LessonResult(spec, records, tracker.converged_at, final, time.perf_counter() - started,
                        validations, kept)


VALIDATION_SEED = 12345


def validation_score(table: QTable, maps: Sequence[LessonMap]) -> float:
    """Mean episode score of the greedy table (no learning) over the maps, one fixed seed each."""
    policy = QPolicy(table)
    return float(np.mean([episode_score(play_episode(m, policy, VALIDATION_SEED + k)) for k, m in enumerate(maps)]))


@dataclass
class CurriculumResult:
    table: QTable
    lessons: list[LessonResult]
    seed: int
    seconds: float
    hyper: Hyperparameters
    rule: Convergence

    @property
    def episodes(self) -> list[EpisodeRecord]:
        return [e for lesson in self.lessons for e in lesson.episodes]

    def to_json(self) -> dict:
        return {
            "seed": self.seed,
            "seconds": round(self.seconds, 3),
            "episodes": len(self.episodes),
            "hyperparameters": self.hyper.to_json(),
            "convergence": self.rule.to_json(),
            "lessons": [r.to_json() for r in self.lessons],
        }


def train_curriculum(
    lessons: Sequence[int],
    *,
    seed: int = 0,
    table: QTable | None = None,
    hyper: Hyperparameters | None = None,
    rule: Convergence | None = None,
    on_episode: EpisodeCallback | None = None,
    on_lesson_start: Callable[[LessonSpec], None] | None = None,
    on_lesson_done: Callable[[CurriculumResult], None] | None = None,
    done: Sequence[LessonResult] = (),
    world: TrainingWorld | None = None,
) -> CurriculumResult:
    """Train lesson after lesson, each starting from the previous lesson's table (seed §4.4), in `world`
    (default: the shipped tables' world, `TrainingWorld()`).

    `done`: lessons already trained (a resumed checkpoint; `table` is then the table they left): they are
    kept in the result and not played again. Each lesson draws its maps and exploration from (seed, lesson)
    alone, so a resumed curriculum ends with the same table as an uninterrupted one."""
    world = world or TRAINING_WORLD
    hyper = hyper or Hyperparameters()
    rule = rule or Convergence()
    table = table if table is not None else QTable.zeros()
    table.reward = reward_reading(hyper.reward).name  # QPolicy learns with the table's reading
    previous = table.provenance or None
    results: list[LessonResult] = list(done)
    started = time.perf_counter() - sum(r.seconds for r in results)
    next_episode = 1 + sum(len(r.episodes) for r in results)
    finished = {r.spec.number for r in results}

    def snapshot() -> CurriculumResult:
        seconds = time.perf_counter() - started
        table.provenance = {
            "made_by": "firebrigade train",
            "simulator": "sim_lite",
            "world": world.to_json(),
            "seed": int(seed),
            "lessons_requested": list(lessons),
            "lessons": [r.to_json() for r in results],
            "hyperparameters": hyper.to_json(),
            "convergence": rule.to_json(),
            "lesson_specs": [lesson_spec(r.spec.number).to_json() for r in results],
            "episodes": sum(len(r.episodes) for r in results),
            "seconds": round(seconds, 3),
            "previous": previous,
        }
        return CurriculumResult(table, list(results), int(seed), seconds, hyper, rule)

    for k, number in enumerate(lessons):
        if number in finished:
            continue
        spec = lesson_spec(number)
        if on_lesson_start is not None:
            on_lesson_start(spec)
        maps = [replace(m, world=world) for m in build_lesson(spec, seed)]
        eps = hyper.epsilon_start if (k == 0 and number == 1) else hyper.lesson_epsilon
        result = train_on_maps(table, maps, spec, hyper, rule, lesson_rng(seed, number, 1), epsilon=eps,
                               first_global_episode=next_episode, on_episode=on_episode)
        next_episode += len(result.episodes)
        results.append(result)
        log.info("lesson %d: %d episodes, converged at %s, score %.3f", number, len(result.episodes),
                 result.converged_at, result.final_score)
        if on_lesson_done is not None:
            on_lesson_done(snapshot())
    return snapshot()


# ---------------------------------------------------------------------------------------------------------
# CSV output (one row per episode); callers write it atomically.


def episodes_csv(records: Sequence[EpisodeRecord]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(CSV_COLUMNS), lineterminator="\n")
    w.writeheader()
    for r in records:
        w.writerow(r.row())
    return buf.getvalue()


__all__ = [
    "CSV_COLUMNS", "LESSONS", "Convergence", "ConvergenceTracker", "CurriculumResult", "EpisodeRecord",
    "Hyperparameters", "LessonMap", "LessonResult", "LessonSpec", "RECIPE_WORLD", "TRAINING_WORLD", "TrainingWorld",
    "build_lesson", "build_lesson_map",
    "converged_at", "episode_score", "episodes_csv", "lesson_spec", "parse_lessons", "play_episode",
    "policy_signature", "train_curriculum", "train_on_maps",
]
