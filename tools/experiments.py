"""Seed §5.3 / Table 3: does an "expert" (lessons 1–5) adapt to lesson-6 conditions faster than a "newbie"?

Three fixed scenarios under lesson-6 conditions (kernel extinguish distance and tank), easy / medium / hard:
more fires and civilians as the level rises, and a bigger city for the hard one. On each, the expert — the
table trained by lessons 1–5 of the curriculum from the same seed — and the newbie — a zero table — are
trained with SARSA for the same budget of episodes. Final score = mean greedy score of a learner's last
checkpoints (below).

**The newbie knows nothing** (`newbie_table`): a zero table whose greedy choice in a state with no learnt
entry is action 0 (``extinguish_easiest``), the argmax of an all-zero row by index order — what the seed's
zero table does. (The curriculum's tables default instead to nearest-to-civilian, our evaluation's best fixed
rule; giving the newbie that default would hand it the conclusion of our evaluation before it has played.)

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
for expert and newbie. The mean score of the last `FINAL_WINDOW` training episodes is reported beside it.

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
    # Not 2×2 blocks: with two fires on a 2×2 city every rule does as well as the blank table's (no map of 20
    # candidates qualified), so an easy map there would have nothing to learn.
    Level("easy", (3, 3), 2, 1),
    Level("medium", (3, 3), 3, 2),
    Level("hard", (4, 3), 4, 3),
)

LEARNERS = ("expert", "newbie", "newbie-same-epsilon")  # the newbie also from the expert's ε (a control)
BUDGET = 150  # episodes per learner and map
WINDOW = 8  # training-score moving average (the experiment's learning curves; its rule never stops early)
FINAL_WINDOW = 16
CHECK_EVERY = 10  # episodes between greedy checkpoints
CHECK_EPISODES = 8  # validation episodes (fixed seeds) per checkpoint
CHECK_SEED = 424242  # first validation episode seed
FINAL_CHECKPOINTS = 3  # checkpoints averaged into a learner's final greedy score
BAND = 0.15  # relative: converged once greedy scores stay ≥ target − BAND · max(1, target)
EXPERIMENT_RULE = Convergence(window=WINDOW, patience=10**9, band=0.0, max_episodes=BUDGET)  # never stops early
CHOICE_SPREAD = 0.5  # a map qualifies when the best fixed action beats the untrained choice by this much
CANDIDATES = 40


NEWBIE_DEFAULT_ACTION = 0  # argmax of an all-zero row by index order (module docstring)


def newbie_table(reward: str) -> QTable:
    """The seed's newbie: a zero table that has not trained at all (module docstring)."""
    return QTable.zeros(reward=reward, default_action=NEWBIE_DEFAULT_ACTION)


PROBE_EPISODES = 4  # episodes (seeds 0..3) per fixed action when a candidate map is probed


def room_to_learn(m: LessonMap) -> float:
    """How much the best of the four fixed paper actions beats the untrained table's choice on the map
    (`NEWBIE_DEFAULT_ACTION` everywhere): mean legacy score over `PROBE_EPISODES` episodes. (One episode is not
    enough: a fire held in most episodes is sometimes lost, and a single probe then misjudges the map.)"""
    scores = [float(np.mean([episode_score(play_episode(m, make_strategy(a), k)) for k in range(PROBE_EPISODES)]))
              for a in ACTIONS]
    return max(scores) - scores[NEWBIE_DEFAULT_ACTION]


def experiment_map(level: Level, seed: int) -> LessonMap:
    """The level's fixed scenario: lesson-6 conditions, drawn from (seed, level, k) for k = 0, 1, …; the
    first candidate with something to learn (`room_to_learn` ≥ `CHOICE_SPREAD`: the choice of fire matters and
    the untrained choice is a wrong one) is taken. A map that the blank table already plays as well as any rule
    measures nothing: every learner "converges" at episode 0 (measured: the easy map of the earlier rule,
    which only asked the four actions to differ, was such a map)."""
    base = lesson_spec(6)
    spec = replace(base, fires=(level.fires, level.fires), civilians=(level.civilians, level.civilians),
                   civilians_near_fire=1, blocks=(level.blocks,), steps=300)
    first = None
    for k in range(CANDIDATES):
        rng = lesson_rng(seed, EXPERIMENT_LESSON, 1000 * (LEVELS.index(level) + 1) + k)
        m = build_lesson_map(spec, 0, rng)[0]
        m.city.name = f"experiment-{level.name}"
        first = first or m
        if room_to_learn(m) >= CHOICE_SPREAD:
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
            for who in LEARNERS:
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
            ("newbie", newbie_table(hyper.reward), hyper.epsilon_start),
            ("newbie-same-epsilon", newbie_table(hyper.reward), hyper.lesson_epsilon),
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


# ---------------------------------------------------------------------------------------------------------
# Several seeds: one seed's table decides little (a greedy score flips between "fire held" and "fire lost"),
# so the table the README shows is over seeds — each seed its own expert curriculum and its own three maps.


def episodes_to_converge(run: Run, budget: int) -> int:
    """`Run.converged_at`, with a learner that never converged counted as budget + 1 (it needs more)."""
    return episodes_needed(run.converged_at, budget)


def episodes_needed(converged_at: int | None, budget: int) -> int:
    """An episode of convergence, None (never, within `budget` episodes) counted as budget + 1."""
    return converged_at if converged_at is not None else budget + 1


@dataclass
class SeedSummary:
    """One map over several seeds: per learner the episode of convergence of every seed, its median, the
    greedy score at episode 0 (the head start) and at the end; and on how many seeds the expert converged in
    fewer episodes than the newbie (and in more)."""

    level: str
    seeds: list[int]
    converged: dict[str, list[int | None]]  # None: never converged within the budget
    median: dict[str, float | None]  # None: the median seed never converged (more than the budget)
    start: dict[str, float]
    final: dict[str, float]
    expert_faster: int
    expert_slower: int

    def to_json(self) -> dict:
        return dict(self.__dict__)


def summarise(results: list[ExperimentResult]) -> list[SeedSummary]:
    out = []
    budget = results[0].budget
    for i, lv in enumerate(results[0].levels):
        per_seed = [r.levels[i] for r in results]
        eps = {w: [episodes_to_converge(x.run(w), budget) for x in per_seed] for w in LEARNERS}
        faster = sum(e < n for e, n in zip(eps["expert"], eps["newbie"], strict=True))
        slower = sum(e > n for e, n in zip(eps["expert"], eps["newbie"], strict=True))
        out.append(SeedSummary(
            level=lv.level.name, seeds=[r.seed for r in results],
            converged={w: [x.run(w).converged_at for x in per_seed] for w in LEARNERS},
            median={w: (m if (m := float(np.median(eps[w]))) <= budget else None) for w in LEARNERS},
            start={w: float(np.mean([x.run(w).checkpoints[0][1] for x in per_seed])) for w in LEARNERS},
            final={w: float(np.mean([x.run(w).final for x in per_seed])) for w in LEARNERS},
            expert_faster=faster, expert_slower=slower))
    return out


def summary_markdown(summaries: list[SeedSummary], budget: int) -> str:
    def conv(values: list[int | None]) -> str:
        return ", ".join(str(v) if v is not None else f">{budget}" for v in values)

    lines = ["| map | expert: converged at (median) | newbie: converged at (median) | newbie, expert's ε "
             "| expert faster / slower | greedy score at episode 0: expert vs newbie | final: expert vs newbie |",
             "|---|---|---|---|---|---|---|"]
    for s in summaries:
        cells = [f"{conv(s.converged[w])} ({s.median[w]:g})" if s.median[w] is not None
                 else f"{conv(s.converged[w])} (>{budget})" for w in LEARNERS]
        cells.append(f"{s.expert_faster} / {s.expert_slower} of {len(s.seeds)}")
        cells.append(f"{s.start['expert']:.2f} vs {s.start['newbie']:.2f}")
        cells.append(f"{s.final['expert']:.2f} vs {s.final['newbie']:.2f}")
        lines.append(f"| {s.level} | " + " | ".join(cells) + " |")
    return "\n".join(lines)

