"""The contested-city benchmark (`sim_lite.benchmarks`) from the tools' side: evaluation with paired margins,
the headroom figures (case-by-case oracle, best single rule, per-state policy search), brigade calibration and
SARSA training on the benchmark's own cases.

Every strategy plays the same cases with the same episode seed, so differences are paired. The score is the
kernel's legacy score (A + H)·√B at the last step; the building term √B is reported beside it.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agent.decision.actions import ACTIONS, target_of
from agent.decision.features import NUM_ACTIONS, NUM_STATES, FeatureBins, analyse, features_of, state_index
from agent.decision.policy import QPolicy
from agent.decision.qtable import QTable
from agent.decision.sarsa import Sarsa
from agent.decision.strategies import STRATEGY_NAMES, make_strategy
from sim_lite import benchmarks
from sim_lite.benchmarks import ContestedCase
from tools.evaluation import QTABLE, Summary, mean_ci95, paired_difference

BENCHMARKS = ("contested",)
# Fixed rules of the headroom figures: deterministic ones only (random's best case is luck, not a rule).
FIXED_RULES = (*ACTIONS, "adf")
CASE_NAMESPACE = 99  # the `random` strategy's generator per case: (CASE_NAMESPACE, case seed)


class TablePolicy:
    """A deterministic policy given as one action per state (what a greedy Q-table plays), counting visits."""

    def __init__(self, actions: Sequence[int], bins: FeatureBins | None = None, name: str = "table") -> None:
        self.actions = np.asarray(actions, dtype=np.int64).reshape(NUM_STATES)
        self.bins = bins or FeatureBins.default()
        self.name = name
        self.visits = np.zeros(NUM_STATES, dtype=np.int64)

    def choose(self, view: Any, me: int) -> int | None:
        a = analyse(view)
        f = features_of(a, self.bins)
        if f is None:
            return None
        s = state_index(f)
        self.visits[s] += 1
        return target_of(a, me, int(self.actions[s]))

    def to_qtable(self, **provenance: Any) -> QTable:
        """A Q-table whose greedy policy is this one (value 1 on the chosen action, 0 elsewhere, all known)."""
        values = np.zeros((NUM_STATES, NUM_ACTIONS))
        values[np.arange(NUM_STATES), self.actions] = 1.0
        return QTable(values, bins=self.bins, visits=np.ones((NUM_STATES, NUM_ACTIONS), dtype=np.int64),
                      provenance=dict(provenance))


def player(name: str, table: QTable | None, case: ContestedCase) -> Any:
    if name == QTABLE:
        if table is None:
            raise ValueError("strategy 'qtable' needs a Q-table")
        return QPolicy(table)
    return make_strategy(name, np.random.default_rng([CASE_NAMESPACE, case.seed]))


# ---------------------------------------------------------------------------------------------------------
# Evaluation: every strategy on every case of the families, legacy score and √B, paired margins.


@dataclass
class ContestedEvaluation:
    families: list[str]
    strategies: list[str]
    legacy: dict[tuple[str, str], list[float]] = field(default_factory=dict)
    sqrt_b: dict[tuple[str, str], list[float]] = field(default_factory=dict)

    def add(self, fam: str, strategy: str, legacy: float, sqrt_b: float) -> None:
        self.legacy.setdefault((fam, strategy), []).append(float(legacy))
        self.sqrt_b.setdefault((fam, strategy), []).append(float(sqrt_b))

    def summary(self, fam: str, strategy: str, metric: str = "legacy") -> Summary:
        return mean_ci95(getattr(self, metric)[(fam, strategy)])

    def margin(self, fam: str, over: str, of: str = QTABLE, metric: str = "legacy") -> Summary:
        data = getattr(self, metric)
        return paired_difference(data[(fam, of)], data[(fam, over)])

    def best_fixed(self, fam: str, metric: str = "legacy") -> str:
        fixed = [s for s in self.strategies if s != QTABLE]
        return max(fixed, key=lambda s: self.summary(fam, s, metric).mean)

    def to_json(self) -> dict:
        def ci(s: Summary) -> dict:
            return {"mean": round(s.mean, 6), "ci95": [round(s.lo, 6), round(s.hi, 6)], "n": s.n}

        rows, margins = [], []
        for fam in self.families:
            for st in self.strategies:
                rows.append({"scenario": fam, "strategy": st, **ci(self.summary(fam, st)),
                             "sqrt_b": ci(self.summary(fam, st, "sqrt_b"))})
            if QTABLE in self.strategies:
                for st in self.strategies:
                    if st != QTABLE:
                        margins.append({"scenario": fam, "over": st, **ci(self.margin(fam, st)),
                                        "sqrt_b": ci(self.margin(fam, st, metric="sqrt_b"))})
        return {"results": rows, "margins": margins}

    def markdown(self) -> str:
        lines = ["| strategy | " + " | ".join(f"{f} legacy | {f} √B" for f in self.families) + " |",
                 "|---|" + "---|---|" * len(self.families)]
        for st in self.strategies:
            cells = []
            for fam in self.families:
                for metric in ("legacy", "sqrt_b"):
                    s = self.summary(fam, st, metric)
                    cells.append(f"{s.mean:.3f} [{s.lo:.3f}, {s.hi:.3f}]")
            lines.append(f"| {st} | " + " | ".join(cells) + " |")
        if QTABLE in self.strategies:
            lines += ["", "| qtable − strategy | " + " | ".join(f"{f} legacy | {f} √B" for f in self.families)
                      + " |", "|---|" + "---|---|" * len(self.families)]
            for st in self.strategies:
                if st == QTABLE:
                    continue
                cells = []
                for fam in self.families:
                    for metric in ("legacy", "sqrt_b"):
                        m = self.margin(fam, st, metric=metric)
                        cells.append(f"{m.mean:+.3f} [{m.lo:+.3f}, {m.hi:+.3f}]")
                lines.append(f"| {st} | " + " | ".join(cells) + " |")
        return "\n".join(lines)


def evaluate(table: QTable | None, families: Sequence[str | benchmarks.ContestedFamily], *, cases: int, first_seed: int = 0,
             split: str = "heldout", strategies: Sequence[str] | None = None, maps_dir: Path | None = None,
             profile: str = benchmarks.DEFAULT_PROFILE, perception: str = benchmarks.DEFAULT_PERCEPTION,
             on_case: Callable[[ContestedCase, dict[str, float]], None] | None = None) -> ContestedEvaluation:
    names = list(strategies) if strategies is not None else \
        ([QTABLE] if table is not None else []) + list(STRATEGY_NAMES)
    fams = [benchmarks.family(f) for f in families]
    ev = ContestedEvaluation([f.name for f in fams], names)
    for fam in fams:
        for case in benchmarks.make_cases(fam, split, cases, first_seed, maps_dir=maps_dir, profile=profile,
                                          perception=perception):
            env = benchmarks.case_env(case)
            got = {}
            for st in names:
                r = benchmarks.run_case(case, player(st, table, case), env)
                ev.add(fam.name, st, r.legacy, benchmarks.building_term(r))
                got[st] = float(r.legacy)
            if on_case is not None:
                on_case(case, got)
    return ev


# ---------------------------------------------------------------------------------------------------------
# Headroom on tuning cases: oracle over the fixed rules, best single rule, per-state policy search.


METRICS = ("legacy", "sqrt_b")  # what the headroom figures and the search maximise


def case_metric(result: Any, metric: str = "legacy") -> float:
    """The legacy score of an episode, or its building term √B (far less noisy: no civilian's death in it)."""
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; known: {', '.join(METRICS)}")
    return float(result.legacy) if metric == "legacy" else benchmarks.building_term(result)


def score_policy(policy: Any, cases: Sequence[ContestedCase], envs: Sequence[Any] | None = None,
                 metric: str = "legacy") -> np.ndarray:
    """Legacy score (or √B) of one policy on each case."""
    envs = envs or [None] * len(cases)
    return np.array([case_metric(benchmarks.run_case(c, policy, e), metric)
                     for c, e in zip(cases, envs, strict=True)])


@dataclass
class Headroom:
    family: str
    n: int
    rule_means: dict[str, float]
    oracle: float  # mean over cases of the best fixed rule's score in that case
    best_rule: str
    best_rule_mean: float
    search_start: str
    search_mean: float  # the per-state policy found by coordinate ascent, on the same tuning cases
    search_actions: list[int]
    search_evaluations: int
    seconds: float
    # Paired over the tuning cases, against the best single rule: what the oracle and the search gain there.
    oracle_margin: dict = field(default_factory=dict)
    search_margin: dict = field(default_factory=dict)
    metric: str = "legacy"

    def to_json(self) -> dict:
        def rounded(v: Any) -> Any:
            if isinstance(v, float):
                return round(v, 6)
            if isinstance(v, dict):
                return {k: rounded(x) for k, x in v.items()}
            if isinstance(v, list) and v and isinstance(v[0], float):
                return [round(x, 6) for x in v]
            return v

        return {k: rounded(v) for k, v in self.__dict__.items()}


def case_visits(policy_actions: np.ndarray, cases: Sequence[ContestedCase], envs: Sequence[Any],
                metric: str = "legacy") -> tuple[np.ndarray, np.ndarray]:
    """Scores of a table policy on each case, and in how many cases each state was visited [NUM_STATES]."""
    scores, in_cases = [], np.zeros(NUM_STATES, dtype=np.int64)
    for c, e in zip(cases, envs, strict=True):
        probe = TablePolicy(policy_actions)
        scores.append(case_metric(benchmarks.run_case(c, probe, e), metric))
        in_cases += probe.visits > 0
    return np.array(scores), in_cases


def policy_search(cases: Sequence[ContestedCase], start: int, *, max_states: int = 20, sweeps: int = 1,
                  on_step: Callable[[str], None] | None = None, metric: str = "legacy",
                  min_case_share: float = 0.0) -> tuple[np.ndarray, float, int]:
    """Coordinate ascent over the states' actions on `cases`: start from the constant policy `start`; for the
    `max_states` states visited in most cases by it (and in at least `min_case_share` of the cases: a state
    seen in a few cases only would be fitted to their noise), in that order, try each other action and keep
    the best (strictly better total). Returns (actions, mean score, evaluations)."""
    envs = [benchmarks.case_env(c) for c in cases]
    actions = np.full(NUM_STATES, int(start), dtype=np.int64)
    scores, in_cases = case_visits(actions, cases, envs, metric)
    best = scores.mean()
    floor = max(1, int(np.ceil(min_case_share * len(cases))))
    order = [int(s) for s in np.argsort(-in_cases, kind="stable") if in_cases[s] >= floor][:max_states]
    evaluations = 1
    for sweep in range(sweeps):
        changed = False
        for s in order:
            for a in range(NUM_ACTIONS):
                if a == actions[s]:
                    continue
                trial = actions.copy()
                trial[s] = a
                m = score_policy(TablePolicy(trial), cases, envs, metric).mean()
                evaluations += 1
                if m > best + 1e-9:
                    best, actions, changed = m, trial, True
                if on_step is not None:
                    on_step(f"sweep {sweep + 1} state {s} action {a}: {m:.3f} (best {best:.3f})")
        if not changed:
            break
    return actions, float(best), evaluations


def feature_groups(feature: str) -> np.ndarray:
    """Group id of every state: its level of one feature (`agent.decision.features.FEATURE_LAYOUT` name)."""
    from agent.decision.features import FEATURE_LAYOUT, state_features

    names = [n for n, _ in FEATURE_LAYOUT]
    if feature not in names:
        raise ValueError(f"unknown feature {feature!r}; known: {', '.join(names)}")
    k = names.index(feature)
    return np.array([state_features(s).as_tuple()[k] for s in range(NUM_STATES)], dtype=np.int64)


def group_search(fit: Sequence[ContestedCase], check: Sequence[ContestedCase], start: int, groups: np.ndarray,
                 *, on_step: Callable[[str], None] | None = None) -> dict:
    """Coordinate ascent over one action per group of states (e.g. per volume level) on the `fit` cases, then
    the policy found and the start policy scored on the disjoint `check` cases: a search with few free
    choices and an out-of-sample check, so noise fitted on `fit` shows as a gap on `check`."""
    fit_envs = [benchmarks.case_env(c) for c in fit]
    per_group = np.full(int(groups.max()) + 1, int(start), dtype=np.int64)
    best = score_policy(TablePolicy(per_group[groups]), fit, fit_envs).mean()
    start_fit = best
    for g in range(per_group.size):
        for a in range(NUM_ACTIONS):
            if a == per_group[g]:
                continue
            trial = per_group.copy()
            trial[g] = a
            m = score_policy(TablePolicy(trial[groups]), fit, fit_envs).mean()
            if m > best + 1e-9:
                best, per_group = m, trial
            if on_step is not None:
                on_step(f"group {g} action {a}: {m:.3f} (best {best:.3f})")
    start_check = score_policy(TablePolicy(np.full(NUM_STATES, int(start))), check)
    found_check = score_policy(TablePolicy(per_group[groups]), check)
    diff = paired_difference(found_check, start_check)
    return {"group_actions": per_group.tolist(), "fit_start": float(start_fit), "fit_found": float(best),
            "check_start": float(start_check.mean()), "check_found": float(found_check.mean()),
            "check_margin": diff.to_json(), "n_fit": len(fit), "n_check": len(check)}


def headroom(fam: str | benchmarks.ContestedFamily, cases: int, *, first_seed: int = 0, maps_dir: Path | None = None,
             profile: str = benchmarks.DEFAULT_PROFILE, max_states: int = 20, sweeps: int = 1,
             on_step: Callable[[str], None] | None = None, metric: str = "legacy",
             min_case_share: float = 0.0) -> Headroom:
    """The headroom figures on `cases` tuning cases, in `metric` (legacy score or √B)."""
    started = time.perf_counter()
    cs = benchmarks.make_cases(fam, "tuning", cases, first_seed, maps_dir=maps_dir, profile=profile)
    scores = {}
    for rule in FIXED_RULES:
        scores[rule] = score_policy(make_strategy(rule), cs, metric=metric)
        if on_step is not None:
            on_step(f"{fam} {rule}: {scores[rule].mean():.3f}")
    matrix = np.array([scores[r] for r in FIXED_RULES])
    best_rule = max(FIXED_RULES, key=lambda r: scores[r].mean())
    start = max(range(NUM_ACTIONS), key=lambda a: scores[ACTIONS[a]].mean())
    actions, found, evals = policy_search(cs, start, max_states=max_states, sweeps=sweeps, on_step=on_step,
                                          metric=metric, min_case_share=min_case_share)
    found_scores = score_policy(TablePolicy(actions), cs, metric=metric)
    return Headroom(benchmarks.family(fam).name, len(cs), {r: float(scores[r].mean()) for r in FIXED_RULES},
                    float(matrix.max(0).mean()), best_rule, float(scores[best_rule].mean()), ACTIONS[start], found,
                    actions.tolist(), evals, time.perf_counter() - started,
                    paired_difference(matrix.max(0), scores[best_rule]).to_json(),
                    paired_difference(found_scores, scores[best_rule]).to_json(), metric)


def calibrate_brigades(fam: str, counts: Sequence[int], cases: int, *, maps_dir: Path | None = None,
                       profile: str = benchmarks.DEFAULT_PROFILE) -> dict[int, tuple[str, float]]:
    """For each brigade count: the best fixed rule on `cases` tuning cases and its mean √B (the family's
    count is chosen so that this lies in 0.4–0.8)."""
    out = {}
    for n in counts:
        cs = benchmarks.make_cases(fam, "tuning", cases, maps_dir=maps_dir, profile=profile, n_brigades=n)
        means = {}
        for rule in FIXED_RULES:
            means[rule] = float(np.mean([benchmarks.building_term(benchmarks.run_case(c, make_strategy(rule)))
                                         for c in cs]))
        best = max(means, key=means.get)
        out[int(n)] = (best, means[best])
    return out


# ---------------------------------------------------------------------------------------------------------
# SARSA on the benchmark's training cases (a split disjoint from tuning and held-out cases).


class EpisodeConsistentSarsa(Sarsa):
    """SARSA whose ε-greedy choice is drawn once per state and episode, then kept for that episode.

    Why: a brigade decides every step and a state lasts many steps, so a one-step exploratory action changes
    almost nothing and its value cannot be told from noise; drawn once per episode, the exploration plays a
    *policy* that differs in that state, and its return shows what the choice is worth. The update rule is
    eq. (1) unchanged."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._episode_choice: dict[int, int] = {}

    def select(self, state: int) -> int:
        if state not in self._episode_choice:
            self._episode_choice[state] = super().select(state)
        return self._episode_choice[state]

    def decay_epsilon(self, factor: float | None = None) -> float:
        self._episode_choice.clear()
        return super().decay_epsilon(factor)


def train_on_cases(table: QTable, cases: Sequence[ContestedCase], episodes: int, *, alpha: float, gamma: float,
                   epsilon: float, seed: int, epsilon_decay: float = 0.99, epsilon_floor: float = 0.02,
                   average_early: bool = False, consistent: bool = False,
                   after_episode: Callable[[int, QTable], None] | None = None) -> QTable:
    """SARSA on `cases` in turn; `after_episode(episodes done, table)` after each (checkpoints)."""
    rng = np.random.default_rng([benchmarks.SPLITS["training"], seed])
    kind = EpisodeConsistentSarsa if consistent else Sarsa
    learner = kind(table, alpha, gamma, epsilon, rng, epsilon_floor, epsilon_decay, average_early=average_early)
    envs = {}
    for e in range(episodes):
        case = cases[e % len(cases)]
        env = envs.get(id(case)) or envs.setdefault(id(case), benchmarks.case_env(case))
        benchmarks.run_episode(env, QPolicy(table, learner=learner), int(rng.integers(0, 2**31 - 1)))
        if after_episode is not None:
            after_episode(e + 1, table)
    return table


# ---------------------------------------------------------------------------------------------------------
# Seed Table 3 on the benchmark: does a table that already learnt the lessons (the expert) learn a family
# faster than the seed's empty table (the newbie)? Same training cases, exploration seed and checkpoints.


@dataclass
class LearningCurves:
    seed: int
    checkpoints: dict[str, list[tuple[int, float]]]  # learner -> (episodes done, greedy mean on the check cases)

    def converged_at(self) -> dict[str, int | None]:
        """Per learner, `tools.experiments.checkpoint_of_convergence` against the better final score."""
        from tools.experiments import checkpoint_of_convergence

        target = max(cps[-1][1] for cps in self.checkpoints.values())
        return {who: checkpoint_of_convergence(cps, target) for who, cps in self.checkpoints.items()}

    def to_json(self) -> dict:
        return {"seed": self.seed, "checkpoints": {k: [[e, round(g, 6)] for e, g in v]
                                                   for k, v in self.checkpoints.items()},
                "converged_at": self.converged_at()}


def expert_vs_newbie(fam: str | benchmarks.ContestedFamily, expert: QTable, seeds: Sequence[int], *,
                     episodes: int = 150, every: int = 25, check_cases: int = 10, training_cases: int = 40,
                     alpha: float = 0.1, gamma: float = 0.99, epsilon: float = 0.2,
                     maps_dir: Path | None = None, profile: str = benchmarks.DEFAULT_PROFILE,
                     on_seed: Callable[[LearningCurves], None] | None = None) -> list[LearningCurves]:
    """Per seed: the expert (a copy of `expert`) and the newbie (zeros, the expert's reward reading) learn the
    family's training cases with the same exploration seed; every `every` episodes (and before the first)
    the greedy table plays `check_cases` tuning cases. Convergence as in the lesson experiment."""
    train = benchmarks.make_cases(fam, "training", training_cases, maps_dir=maps_dir, profile=profile)
    check = benchmarks.make_cases(fam, "tuning", check_cases, maps_dir=maps_dir, profile=profile)
    envs = [benchmarks.case_env(c) for c in check]
    out = []
    for seed in seeds:
        curves: dict[str, list[tuple[int, float]]] = {}
        for who, start in (("expert", expert), ("newbie", QTable.zeros(bins=expert.bins, reward=expert.reward))):
            table = start.copy()
            cps = [(0, float(score_policy(QPolicy(table), check, envs).mean()))]

            def checkpoint(done: int, t: QTable, cps: list = cps) -> None:
                if done % every == 0:
                    cps.append((done, float(score_policy(QPolicy(t), check, envs).mean())))

            train_on_cases(table, train, episodes, alpha=alpha, gamma=gamma, epsilon=epsilon, seed=int(seed),
                           consistent=True, after_episode=checkpoint)
            curves[who] = cps
        result = LearningCurves(int(seed), curves)
        out.append(result)
        if on_seed is not None:
            on_seed(result)
    return out


@dataclass
class TrainedTable:
    seed: int
    table: QTable
    tuning_mean: float
    cpu_seconds: float


def train_and_select(start: QTable, fam: str | benchmarks.ContestedFamily, seeds: Sequence[int], *,
                     episodes: int = 150, training_cases: int = 40, tuning_cases: int = 12, alpha: float = 0.1,
                     gamma: float = 0.99, epsilon: float = 0.2, epsilon_decay: float = 0.99,
                     average_early: bool = False,
                     maps_dir: Path | None = None, profile: str = benchmarks.DEFAULT_PROFILE,
                     on_seed: Callable[[TrainedTable], None] | None = None) -> tuple[TrainedTable, list[TrainedTable]]:
    """From `start` (copied), episode-consistent SARSA on the family's training cases, once per seed; the table
    kept is the one with the best greedy mean on the tuning cases (never the held-out ones)."""
    name = benchmarks.family(fam).name
    train = benchmarks.make_cases(fam, "training", training_cases, maps_dir=maps_dir, profile=profile)
    tune = benchmarks.make_cases(fam, "tuning", tuning_cases, maps_dir=maps_dir, profile=profile)
    envs = [benchmarks.case_env(c) for c in tune]
    runs = []
    for seed in seeds:
        table = start.copy()
        began = time.process_time()
        train_on_cases(table, train, episodes, alpha=alpha, gamma=gamma, epsilon=epsilon, seed=int(seed),
                       epsilon_decay=epsilon_decay, consistent=True, average_early=average_early)
        cpu = time.process_time() - began
        mean = float(score_policy(QPolicy(table), tune, envs).mean())
        table.provenance = {
            "made_by": "firebrigade experiment contested-train", "benchmark": "contested", "family": name,
            "profile": profile, "seed": int(seed), "episodes": int(episodes), "training_cases": int(training_cases),
            "alpha": alpha, "gamma": gamma, "epsilon": epsilon, "epsilon_decay": epsilon_decay,
            "step_size": "max(alpha, 1/n)" if average_early else "constant",
            "exploration": "once per state and episode", "tuning_cases": int(tuning_cases),
            "tuning_mean": round(mean, 6), "cpu_seconds": round(cpu, 1), "previous": start.provenance or None}
        run = TrainedTable(int(seed), table, mean, cpu)
        runs.append(run)
        if on_seed is not None:
            on_seed(run)
    best = max(runs, key=lambda r: r.tuning_mean)
    for r in runs:
        r.table.provenance["selected_over_seeds"] = {str(x.seed): round(x.tuning_mean, 6) for x in runs}
    return best, runs
