"""Seed §5.3 / Table 3: does an "expert" (lessons 1–5) adapt to lesson-6 conditions faster than a "newbie"?

Three fixed scenarios under lesson-6 conditions (kernel extinguish distance and tank), easy / medium / hard:
more fires, more civilians and a bigger city as the level rises. On each, the expert — the table trained by
lessons 1–5 of the curriculum from the same seed — and the newbie — a zero table — are trained with SARSA for
the same budget of episodes. Final score = mean greedy score of a learner's last checkpoints (below).

**Episode of convergence** is read off greedy-policy checkpoints, not off the training scores: a training
episode is all-or-nothing (≈ 2.0 when the fire is held, ≈ 0 when it is lost) and ε-exploration makes single
episodes fail at random, so a moving average of training scores crosses any band by chance. Instead, before
training and after every `CHECK_EVERY` episodes, the learner's current greedy table (no exploration, no
learning) plays the map on a fixed validation set of `CHECK_EPISODES` episode seeds — the same seeds for every
learner and checkpoint — and its mean score is the checkpoint's greedy score. A learner's final score is the
mean greedy score of its last `FINAL_CHECKPOINTS` checkpoints; the map's target is the best final score of its
learners; a learner has converged at the first checkpoint from which every later greedy score is at least
``target − BAND · max(1, target)`` (BAND 0.15: at a target of ≈ 2, one validation episode of eight may be lost).
Checkpoint 0 is the untrained table, so an expert that already plays the map well converges at episode 0. A
learner whose greedy score does not stay at the target has not converged ("> budget"). The same rule holds
for expert and newbie. Note that a zero table is not a random player: its greedy choice in a state without
known entries is the table's default action (`agent.decision.qtable`, nearest to civilian), so the newbie's
checkpoint 0 is the best fixed strategy of our evaluation. The mean score of the last `FINAL_WINDOW` training episodes is reported beside it.

ε: each learner starts as the curriculum would start it — the newbie at ``epsilon_start`` (1.0, a zero
table knows nothing), the expert at ``lesson_epsilon`` (a later lesson). As a control, the newbie is also
run from the expert's ε, so a faster expert cannot be explained by its ε schedule alone. Both learners
of a map use the same exploration and simulation seeds.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from agent.decision.actions import ACTIONS
from agent.decision.policy import QPolicy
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
WINDOW = 8  # training-score moving average (the experiment's learning curves; its rule never stops early)
FINAL_WINDOW = 16
CHECK_EVERY = 10  # episodes between greedy checkpoints
CHECK_EPISODES = 8  # validation episodes (fixed seeds) per checkpoint
CHECK_SEED = 424242  # first validation episode seed
FINAL_CHECKPOINTS = 3  # checkpoints averaged into a learner's final greedy score
BAND = 0.15  # relative: converged once greedy scores stay ≥ target − BAND · max(1, target)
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


def greedy_score(table: QTable, m: LessonMap) -> float:
    """Mean score of the greedy table (no exploration, no learning) on the map's validation seeds."""
    policy = QPolicy(table)
    return float(np.mean([episode_score(play_episode(m, policy, CHECK_SEED + k)) for k in range(CHECK_EPISODES)]))


def final_greedy(checkpoints: list[tuple[int, float]]) -> float:
    return float(np.mean([g for _, g in checkpoints[-FINAL_CHECKPOINTS:]])) if checkpoints else 0.0


def checkpoint_of_convergence(checkpoints: list[tuple[int, float]], target: float) -> int | None:
    """Episode of the first checkpoint from which every greedy score stays ≥ target − BAND·max(1, target)."""
    floor = target - BAND * max(1.0, abs(target))
    at = None
    for episode, g in reversed(checkpoints):
        if g < floor:
            break
        at = episode
    return at


@dataclass
class Run:
    learner: str  # "expert", "newbie", "newbie-same-epsilon"
    epsilon: float
    result: LessonResult
    checkpoints: list[tuple[int, float]] = field(default_factory=list)  # (episode, greedy score)
    converged_at: int | None = None

    @property
    def scores(self) -> list[float]:
        return [e.score for e in self.result.episodes]

    @property
    def final(self) -> float:
        """Final greedy score (mean of the last checkpoints): what the learner has learnt."""
        return final_greedy(self.checkpoints)

    @property
    def final_training(self) -> float:
        return final_score(self.scores)

    def to_json(self) -> dict:
        return {"learner": self.learner, "epsilon_start": self.epsilon, "converged_at": self.converged_at,
                "episodes": len(self.result.episodes), "final_score": round(self.final, 6),
                "final_training_score": round(self.final_training, 6),
                "checkpoints": [[e, round(g, 6)] for e, g in self.checkpoints]}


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
        return {"seed": self.seed, "budget": self.budget, "window": WINDOW, "check_every": CHECK_EVERY,
                "check_episodes": CHECK_EPISODES, "final_checkpoints": FINAL_CHECKPOINTS, "band": BAND,
                "maps": [lv.to_json() for lv in self.levels]}

    def markdown(self) -> str:
        lines = ["| map | expert greedy score | expert episode of convergence | newbie greedy score "
                 "| newbie episode of convergence | newbie (expert's ε) greedy score | newbie (expert's ε) episode |",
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
            checkpoints = [(0, greedy_score(table, m))]

            def cb(rec, who=who, lv=level.name, table=table, checkpoints=checkpoints, m=m) -> None:
                if rec.episode % CHECK_EVERY == 0:  # validation episodes use their own seeds: training unchanged
                    checkpoints.append((rec.episode, greedy_score(table, m)))
                if on_episode is not None:
                    on_episode(lv, who, rec)

            res = train_on_maps(table, [m], m.spec, hyper, rule, rng, epsilon=eps, on_episode=cb)
            if checkpoints[-1][0] != len(res.episodes):
                checkpoints.append((len(res.episodes), greedy_score(table, m)))
            runs.append(Run(who, eps, res, checkpoints))
        target = max(r.final for r in runs)
        for r in runs:
            r.converged_at = checkpoint_of_convergence(r.checkpoints, target)
        out.append(LevelResult(level, runs))
    return ExperimentResult(seed, out, expert.provenance, rule.max_episodes)
