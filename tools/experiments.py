"""Seed §5.3 / Table 3: does an "expert" (lessons 1–5) adapt to lesson-6 conditions faster than a "newbie"?

Three fixed scenarios under lesson-6 conditions (kernel extinguish distance and tank), easy / medium / hard:
more fires, more civilians and a bigger city as the level rises. On each, the expert — the table trained by
lessons 1–5 of the curriculum from the same seed — and the newbie — a zero table — are trained with SARSA for
the same budget of episodes. Final score = mean of a learner's last `FINAL_WINDOW` episodes.

**Episode of convergence** (as read off the seed's Figs 9–10, where both learners end on one plateau): the
target is the best final score of the learners of that map; a learner has converged at the first episode
from which its `WINDOW`-episode moving average never again falls below the target by more than
``TOLERANCE · max(1, target)``. A learner whose curve does not stay at the target has not converged
("> budget"). A plateau criterion alone would call a learner that fails every episode "converged".

ε: each learner starts as the curriculum would start it — the newbie at ``epsilon_start`` (1.0, a zero
table knows nothing), the expert at ``lesson_epsilon`` (a later lesson). As a control, the newbie is also
run from the expert's ε, so a faster expert cannot be explained by its ε schedule alone. Both learners
of a map use the same exploration and simulation seeds.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from agent.decision.actions import ACTIONS
from agent.decision.qtable import QTable
from agent.decision.strategies import make_strategy
from tools.training import (
    Convergence,
    Hyperparameters,
    LessonMap,
    LessonResult,
    build_lesson_map,
    episode_score,
    lesson_rng,
    lesson_spec,
    play_episode,
    train_curriculum,
    train_on_maps,
)

EXPERIMENT_LESSON = 99  # seed-namespace tag of the experiment's maps (not a lesson the curriculum plays)


@dataclass(frozen=True)
class Level:
    name: str
    blocks: tuple[int, int]
    fires: int
    civilians: int


LEVELS = (
    Level("easy", (2, 2), 2, 1),
    Level("medium", (3, 3), 3, 2),
    Level("hard", (4, 3), 4, 3),
)

BUDGET = 150  # episodes per learner and map
WINDOW = 8
FINAL_WINDOW = 16
TOLERANCE = 0.05
EXPERIMENT_RULE = Convergence(window=WINDOW, patience=10**9, band=0.0, max_episodes=BUDGET)  # never stops early
CHOICE_SPREAD = 0.5  # a map qualifies when the four paper actions' scores differ by at least this much
CANDIDATES = 40


def choice_spread(m: LessonMap) -> float:
    """max − min legacy score of the four fixed paper actions on the map (one episode each, seed 0)."""
    scores = [episode_score(play_episode(m, make_strategy(a), 0)) for a in ACTIONS]
    return max(scores) - min(scores)


def experiment_map(level: Level, seed: int) -> LessonMap:
    """The level's fixed scenario: lesson-6 conditions, drawn from (seed, level, k) for k = 0, 1, …; the
    first candidate on which the choice of fire matters (`choice_spread` ≥ `CHOICE_SPREAD`) is taken, so the
    experiment measures learning and not a map that every policy wins (or loses) alike."""
    base = lesson_spec(6)
    spec = replace(base, fires=(level.fires, level.fires), civilians=(level.civilians, level.civilians),
                   civilians_near_fire=1, blocks=(level.blocks,), steps=300)
    first = None
    for k in range(CANDIDATES):
        rng = lesson_rng(seed, EXPERIMENT_LESSON, 1000 * (LEVELS.index(level) + 1) + k)
        m = build_lesson_map(spec, 0, rng)[0]
        m.city.name = f"experiment-{level.name}"
        first = first or m
        if choice_spread(m) >= CHOICE_SPREAD:
            return m
    return first


def final_score(scores: list[float]) -> float:
    return float(np.mean(scores[-FINAL_WINDOW:])) if scores else 0.0


def episode_of_convergence(scores: list[float], target: float) -> int | None:
    """First episode from which the moving average stays within tolerance of `target` (1-based)."""
    floor = target - TOLERANCE * max(1.0, abs(target))
    avg = [float(np.mean(scores[max(0, i + 1 - WINDOW): i + 1])) for i in range(len(scores))]
    at = None
    for i in range(len(avg) - 1, WINDOW - 2, -1):
        if avg[i] < floor:
            break
        at = i + 1
    return at


@dataclass
class Run:
    learner: str  # "expert", "newbie", "newbie-same-epsilon"
    epsilon: float
    result: LessonResult
    converged_at: int | None = None

    @property
    def scores(self) -> list[float]:
        return [e.score for e in self.result.episodes]

    @property
    def final(self) -> float:
        return final_score(self.scores)

    def to_json(self) -> dict:
        return {"learner": self.learner, "epsilon_start": self.epsilon, "converged_at": self.converged_at,
                "episodes": len(self.result.episodes), "final_score": round(self.final, 6)}


@dataclass
class LevelResult:
    level: Level
    runs: list[Run]

    def run(self, learner: str) -> Run:
        return next(r for r in self.runs if r.learner == learner)

    def to_json(self) -> dict:
        return {"map": self.level.name, "blocks": list(self.level.blocks), "fires": self.level.fires,
                "civilians": self.level.civilians, "runs": [r.to_json() for r in self.runs]}


@dataclass
class ExperimentResult:
    seed: int
    levels: list[LevelResult]
    expert_provenance: dict
    budget: int = BUDGET

    def to_json(self) -> dict:
        return {"seed": self.seed, "budget": self.budget, "window": WINDOW, "tolerance": TOLERANCE,
                "maps": [lv.to_json() for lv in self.levels]}

    def markdown(self) -> str:
        lines = ["| map | expert score | expert episode of convergence | newbie score | newbie episode of convergence "
                 "| newbie (expert's ε) score | newbie (expert's ε) episode |",
                 "|---|---|---|---|---|---|---|"]
        for lv in self.levels:
            cells = []
            for who in ("expert", "newbie", "newbie-same-epsilon"):
                r = lv.run(who)
                conv = str(r.converged_at) if r.converged_at is not None else f"> {len(r.result.episodes)}"
                cells += [f"{r.final:.3f}", conv]
            lines.append(f"| {lv.level.name} | " + " | ".join(cells) + " |")
        return "\n".join(lines)


def expert_vs_newbie(
    seed: int = 0,
    *,
    expert: QTable | None = None,
    hyper: Hyperparameters | None = None,
    rule: Convergence = EXPERIMENT_RULE,
    levels: tuple[Level, ...] = LEVELS,
    on_episode=None,
) -> ExperimentResult:
    hyper = hyper or Hyperparameters()
    if expert is None:
        expert = train_curriculum([1, 2, 3, 4, 5], seed=seed, hyper=hyper).table
    out = []
    for level in levels:
        m = experiment_map(level, seed)
        runs = []
        for who, table, eps in (
            ("expert", expert.copy(), hyper.lesson_epsilon),
            ("newbie", QTable.zeros(reward=hyper.reward), hyper.epsilon_start),
            ("newbie-same-epsilon", QTable.zeros(reward=hyper.reward), hyper.lesson_epsilon),
        ):
            # Same exploration / simulation seed stream for every learner of a map: a paired comparison.
            rng = lesson_rng(seed, EXPERIMENT_LESSON, 10 + LEVELS.index(level))
            cb = (lambda rec, who=who, lv=level.name: on_episode(lv, who, rec)) if on_episode else None
            res = train_on_maps(table, [m], m.spec, hyper, rule, rng, epsilon=eps, on_episode=cb)
            runs.append(Run(who, eps, res))
        target = max(r.final for r in runs)
        for r in runs:
            r.converged_at = episode_of_convergence(r.scores, target)
        out.append(LevelResult(level, runs))
    return ExperimentResult(seed, out, expert.provenance, rule.max_episodes)
