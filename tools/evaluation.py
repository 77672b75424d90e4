"""Evaluation (seed Table 1): a learned table against the fixed strategies, with 95% intervals.

Statistics first (no simulator needed), then the paper's test scenarios and the evaluation runner.
"""

from __future__ import annotations

import math
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from agent.decision.actions import ACTIONS
from agent.decision.policy import QPolicy
from agent.decision.qtable import QTable
from agent.decision.strategies import STRATEGY_NAMES, make_strategy
from agent.fireview import FireConfig
from sim_lite.city import City, Scenario
from sim_lite.env import EpisodeResult, FireEnv, read_map_config, run_episode
from sim_lite.gml import load_map
from sim_lite.procgen import CityOptions, generate_city
from tools.training import TrainingWorld, make_env, paper_fire_layout, training_city_options

# ---------------------------------------------------------------------------------------------------------
# Statistics: mean and a 95% Student-t interval over seeds; paired differences for "by how much".


def _t_pdf(x: float, df: int) -> float:
    c = math.lgamma((df + 1) / 2) - math.lgamma(df / 2) - 0.5 * math.log(df * math.pi)
    return math.exp(c - (df + 1) / 2 * math.log1p(x * x / df))


def _t_cdf_above_zero(x: float, df: int, steps: int = 2000) -> float:
    """P(0 <= T <= x) by Simpson's rule (the density is smooth and bounded)."""
    h = x / steps
    s = _t_pdf(0.0, df) + _t_pdf(x, df)
    for k in range(1, steps):
        s += (4 if k % 2 else 2) * _t_pdf(k * h, df)
    return s * h / 3


def t_quantile(p: float, df: int) -> float:
    """Upper quantile q with P(T <= q) = p (p in (0.5, 1)) of Student's t with `df` degrees of freedom."""
    if not 0.5 < p < 1.0 or df < 1:
        raise ValueError(f"t_quantile needs 0.5 < p < 1 and df >= 1, got p={p}, df={df}")
    target = p - 0.5
    lo, hi = 0.0, 1.0
    while _t_cdf_above_zero(hi, df) < target:
        hi *= 2.0
    for _ in range(60):
        mid = (lo + hi) / 2
        if _t_cdf_above_zero(mid, df) < target:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


_T975_CACHE: dict[int, float] = {}


def t975(df: int) -> float:
    if df not in _T975_CACHE:
        _T975_CACHE[df] = t_quantile(0.975, df)
    return _T975_CACHE[df]


@dataclass(frozen=True)
class Summary:
    """Mean of a sample and its two-sided 95% t-interval; with one value the interval is that value."""

    mean: float
    lo: float
    hi: float
    n: int
    sd: float

    def to_json(self) -> dict:
        return {"mean": self.mean, "ci95": [self.lo, self.hi], "n": self.n}


def mean_ci95(samples: Sequence[float]) -> Summary:
    x = np.asarray(samples, dtype=np.float64)
    n = int(x.size)
    if n == 0:
        raise ValueError("mean_ci95 needs at least one value")
    mean = float(x.mean())
    if n == 1:
        return Summary(mean, mean, mean, 1, 0.0)
    sd = float(x.std(ddof=1))
    half = t975(n - 1) * sd / math.sqrt(n)
    return Summary(mean, mean - half, mean + half, n, sd)


def bootstrap_ci95(samples: Sequence[float], rng: np.random.Generator, resamples: int = 4000) -> tuple[float, float]:
    """Percentile bootstrap interval of the mean (a check on the t-interval for skewed scores)."""
    x = np.asarray(samples, dtype=np.float64)
    if x.size == 0:
        raise ValueError("bootstrap_ci95 needs at least one value")
    means = x[rng.integers(0, x.size, size=(resamples, x.size))].mean(axis=1)
    lo, hi = np.quantile(means, [0.025, 0.975])
    return float(lo), float(hi)


@dataclass(frozen=True)
class SeedSpread:
    """How much results vary with the same seed (repeats) beside how much they vary across seeds.

    `within_sd`: pooled standard deviation of the repeats of one seed (sqrt of the mean per-seed variance,
    seeds with at least two repeats); `between_sd`: standard deviation of the per-seed repeat means. A
    within-seed spread near the between-seed one means a single run per seed says little.
    """

    within_sd: float | None
    between_sd: float | None
    seeds: int
    runs: int

    def to_json(self) -> dict:
        return {"within_seed_sd": self.within_sd, "between_seed_sd": self.between_sd, "seeds": self.seeds,
                "runs": self.runs}


def seed_means(by_seed: dict[int, Sequence[float]]) -> dict[int, float]:
    """The mean of each seed's repeats: the unit of every interval and paired difference across seeds."""
    return {k: float(np.mean(v)) for k, v in by_seed.items() if len(v)}


def seed_spread(by_seed: dict[int, Sequence[float]]) -> SeedSpread:
    """Within-seed beside between-seed spread of repeated runs (see `SeedSpread`)."""
    repeated = [np.asarray(v, dtype=np.float64) for v in by_seed.values() if len(v) >= 2]
    within = float(np.sqrt(np.mean([x.var(ddof=1) for x in repeated]))) if repeated else None
    means = list(seed_means(by_seed).values())
    between = float(np.std(means, ddof=1)) if len(means) >= 2 else None
    return SeedSpread(within, between, len(means), sum(len(v) for v in by_seed.values()))


def paired_difference(a: Sequence[float], b: Sequence[float]) -> Summary:
    """Mean of a − b over paired seeds with its 95% t-interval."""
    x, y = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if x.shape != y.shape:
        raise ValueError(f"paired samples differ in length: {x.size} vs {y.size}")
    return mean_ci95(x - y)


# ---------------------------------------------------------------------------------------------------------
# The paper's test scenarios (seed §5.1): one civilian, fires near it and one far from it.

EVAL_NAMESPACE = 7002  # evaluation cities and placements; training uses tools.training.TRAIN_NAMESPACE
QTABLE = "qtable"


@dataclass(frozen=True)
class Layout:
    """How many fires start next to the civilian's building and how many far from it."""

    near: int
    far: int


LAYOUTS: dict[str, Layout] = {"3fires": Layout(2, 1), "4fires": Layout(3, 1)}
def place_paper_fires(city: City, layout: Layout, rng: np.random.Generator, n_brigades: int) -> Scenario:
    """A scenario on `city`: one civilian, `layout.near` fires next to it and `layout.far` far from it
    (`tools.training.paper_fire_layout`), brigades on random roads."""
    civ, near, far = paper_fire_layout(city, layout.near, layout.far, rng)
    roads = rng.choice(len(city.road_ids), size=n_brigades, replace=True)
    ids = city.building_ids
    return replace(
        city.scenario,
        fires=tuple(int(ids[b]) for b in (*near, *far)),
        civilians=(int(ids[civ]),),
        fire_brigades=tuple(int(city.road_ids[r]) for r in roads),
        ambulance_teams=(),
        police_forces=(),
    )


def evaluation_city_options() -> CityOptions:
    """Held-out cities: the size of the largest training map, the same floor and material mix."""
    return training_city_options((3, 3))


CHOICE_SPREAD = 0.5  # the paper city: the four paper actions' scores differ by at least this on both layouts
PAPER_CANDIDATES = 40


def paper_city() -> City:
    """The one generated city of the `paper-*` scenarios, like the seed's single sample scenario: the first
    evaluation city (k = 0, 1, …) on which the choice of fire matters for both layouts — the four fixed paper
    actions' scores (one episode each) spread by at least `CHOICE_SPREAD` — so `paper-*` is a scenario that
    separates strategies, as the seed's Table 1 does. Deterministic; found once per process."""
    if "paper" in _PAPER:
        return _PAPER["paper"]
    chosen = None
    for k in range(PAPER_CANDIDATES):
        city = generate_city(np.random.default_rng([EVAL_NAMESPACE, k]), evaluation_city_options())
        city.name = f"paper-city-{k}"
        chosen = chosen or (city, k)
        spreads = []
        for layout in LAYOUTS.values():
            case = Case("probe", 0, 0, city, _paper_placement(city, k, layout, 2), FireConfig(), 300)
            scores = [o.score for o in run_case(case, list(ACTIONS), None)]
            spreads.append(max(scores) - min(scores))
        if min(spreads) >= CHOICE_SPREAD:
            chosen = (city, k)
            break
    _PAPER["paper"], _PAPER["k"] = chosen[0], chosen[1]
    return chosen[0]


def _paper_placement(city: City, k: int, layout: Layout, n_brigades: int) -> Scenario:
    rng = np.random.default_rng([EVAL_NAMESPACE, k, layout.near, layout.far])
    return place_paper_fires(city, layout, rng, n_brigades)


def paper_scenario(layout: Layout, n_brigades: int) -> Scenario:
    city = paper_city()
    return _paper_placement(city, _PAPER["k"], layout, n_brigades)


_PAPER: dict[str, Any] = {}


# ---------------------------------------------------------------------------------------------------------
# Scenario families and cases.


@dataclass(eq=False)
class Case:
    """One scenario instance: a city with its scenario, the episode settings, the episode seed."""

    scenario: str
    index: int  # seed index within the scenario, 0-based
    seed: int
    city: City  # may be shared by several cases: the env gets `placement`, the city is never changed
    placement: Scenario
    fire_config: FireConfig
    steps: int


@dataclass(frozen=True)
class ScenarioFamily:
    """A named scenario: which city (fixed, a new held-out one per seed, or a real map) and which layout."""

    name: str
    layout: Layout
    kind: str  # "paper" (one fixed generated city), "heldout" (a new city per seed), "map" (an RCRS map)
    map_dir: Path | None = None


def default_maps_dir() -> Path:
    """The maps the package ships (`tools.datapaths`): test/ and sakae/."""
    from tools.datapaths import shipped_maps_dir

    return shipped_maps_dir()


def scenario_families(maps_dir: Path | None = None, extra_maps: Sequence[Path] = ()) -> dict[str, ScenarioFamily]:
    out: dict[str, ScenarioFamily] = {}
    for lname, layout in LAYOUTS.items():
        out[f"paper-{lname}"] = ScenarioFamily(f"paper-{lname}", layout, "paper")
        out[f"heldout-{lname}"] = ScenarioFamily(f"heldout-{lname}", layout, "heldout")
    base = maps_dir or default_maps_dir()
    for m in ("test", "sakae"):
        for lname, layout in LAYOUTS.items():
            out[f"{m}-{lname}"] = ScenarioFamily(f"{m}-{lname}", layout, "map", base / m)
    for d in extra_maps:
        d = Path(d)
        for lname, layout in LAYOUTS.items():
            out[f"{d.name}-{lname}"] = ScenarioFamily(f"{d.name}-{lname}", layout, "map", d)
    return out


DEFAULT_SCENARIOS = ("paper-3fires", "paper-4fires", "heldout-3fires", "heldout-4fires",
                     "test-3fires", "test-4fires", "sakae-3fires", "sakae-4fires")

_MAP_CACHE: dict[Path, City] = {}


def _load(map_dir: Path) -> City:
    key = map_dir.resolve()
    if key not in _MAP_CACHE:
        _MAP_CACHE[key] = load_map(map_dir)
    return _MAP_CACHE[key]


def make_cases(family: ScenarioFamily, seeds: int, n_brigades: int = 2, first_seed: int = 0) -> list[Case]:
    """Cases `first_seed` … `first_seed + seeds − 1` of a family, each reproducible from (family, seed index)."""
    tag = zlib.crc32(family.name.encode())
    cases = []
    for k in range(first_seed, first_seed + seeds):
        rng = np.random.default_rng([EVAL_NAMESPACE, tag, k])
        steps, fire_config = 300, FireConfig()
        if family.kind == "paper":
            # One fixed generated city and layout (the seed's single sample scenario); seeds vary the episode.
            city = paper_city()
            placement = paper_scenario(family.layout, n_brigades)
        elif family.kind == "heldout":
            city = generate_city(rng, evaluation_city_options())
            city.name = f"heldout-{k}"
            placement = place_paper_fires(city, family.layout, rng, n_brigades)
        else:
            city = _load(family.map_dir)
            cfg = read_map_config(family.map_dir)
            steps, fire_config = cfg.timesteps, cfg.fire_config
            placement = place_paper_fires(city, family.layout, rng, n_brigades)
        cases.append(Case(family.name, k, int(rng.integers(0, 2**31 - 1)), city, placement, fire_config, steps))
    return cases


# ---------------------------------------------------------------------------------------------------------
# Running strategies on cases.


def make_player(name: str, table: QTable | None, case: Case) -> Any:
    if name == QTABLE:
        if table is None:
            raise ValueError("strategy 'qtable' needs a Q-table")
        return QPolicy(table)
    return make_strategy(name, np.random.default_rng([EVAL_NAMESPACE, case.seed, 99]))


@dataclass
class Outcome:
    scenario: str
    strategy: str
    seed: int
    score: float
    result: EpisodeResult


def run_case(case: Case, strategies: Sequence[str], table: QTable | None,
             on_end: Callable[[Case, str, FireEnv], None] | None = None,
             world: TrainingWorld | None = None) -> list[Outcome]:
    """Every strategy on one case in `world` (default `training.TRAINING_WORLD`), same episode seed (paired
    comparison)."""
    env = make_env(case.city, world=world, scenario=case.placement, n_brigades=len(case.placement.fire_brigades),
                   fire_config=case.fire_config, steps=case.steps)
    out = []
    for name in strategies:
        result = run_episode(env, make_player(name, table, case), case.seed)
        out.append(Outcome(case.scenario, name, case.seed, float(result.legacy), result))
        if on_end is not None:
            on_end(case, name, env)
    return out


@dataclass
class Evaluation:
    outcomes: list[Outcome]
    scenarios: list[str]
    strategies: list[str]

    def scores(self, scenario: str, strategy: str) -> list[float]:
        return [o.score for o in self.outcomes if o.scenario == scenario and o.strategy == strategy]

    def summary(self, scenario: str, strategy: str) -> Summary:
        return mean_ci95(self.scores(scenario, strategy))

    def results_json(self) -> dict:
        rows = []
        for sc in self.scenarios:
            for st in self.strategies:
                s = self.summary(sc, st)
                rows.append({"scenario": sc, "strategy": st, "mean": round(s.mean, 6),
                             "ci95": [round(s.lo, 6), round(s.hi, 6)], "n": s.n})
        return {"results": rows}

    def margins(self, scenario: str, of: str = QTABLE) -> dict[str, Summary]:
        """Paired difference `of` − every other strategy on one scenario."""
        base = self.scores(scenario, of)
        return {st: paired_difference(base, self.scores(scenario, st)) for st in self.strategies if st != of}

    def markdown(self) -> str:
        lines = ["| strategy | " + " | ".join(self.scenarios) + " |",
                 "|---|" + "---|" * len(self.scenarios)]
        for st in self.strategies:
            cells = [interval_cell(self.summary(sc, st)) for sc in self.scenarios]
            lines.append(f"| {st} | " + " | ".join(cells) + " |")
        return "\n".join(lines)

    def margins_markdown(self) -> str:
        if QTABLE not in self.strategies:
            return ""
        others = [s for s in self.strategies if s != QTABLE]
        lines = ["| qtable − strategy | " + " | ".join(self.scenarios) + " |",
                 "|---|" + "---|" * len(self.scenarios)]
        margins = {sc: self.margins(sc) for sc in self.scenarios}
        for st in others:
            cells = [interval_cell(margins[sc][st], signed=True) for sc in self.scenarios]
            lines.append(f"| {st} | " + " | ".join(cells) + " |")
        return "\n".join(lines)


def interval_cell(s: Summary, signed: bool = False) -> str:
    """'mean [lo, hi]'; one case has no interval, and says so instead of showing [x, x]."""
    f = "+.3f" if signed else ".3f"
    if s.n < 2:
        return f"{s.mean:{f}} (1 case, no interval)"
    return f"{s.mean:{f}} [{s.lo:{f}}, {s.hi:{f}}]"


@dataclass(frozen=True)
class CaseRef:
    """Which case, without its city: what `evaluate`'s callbacks get (the case itself may live in a worker)."""

    scenario: str
    index: int  # seed index within the scenario
    seed: int | None = None  # the episode seed, once the case has run


def evaluate_case(family: ScenarioFamily, index: int, n_brigades: int, strategies: Sequence[str],
                  table: QTable | None, png_dir: Path | None = None,
                  paper: tuple[City, int] | None = None, world: TrainingWorld | None = None) -> list[Outcome]:
    """Case `index` of a family, rebuilt from (family, index) and played by every strategy: the unit of work
    of an evaluation (a worker rebuilds the case rather than receive its city). `paper` is the paper city
    found by the caller (`paper_city`), so a worker on another machine need not search for it again. With
    `png_dir`, the end of each episode is drawn into ``png_dir/<scenario>-<strategy>.png``."""
    if paper is not None and "paper" not in _PAPER:
        _PAPER["paper"], _PAPER["k"] = paper
    case = make_cases(family, 1, n_brigades, index)[0]
    on_end = None
    if png_dir is not None:
        from sim_lite.render import render_city

        def on_end(case: Case, strategy: str, env: FireEnv) -> None:
            render_city(case.city, env.last_view, png_dir / f"{case.scenario}-{strategy}.png",
                        title=f"{case.scenario}: {strategy}, score {env.final_score.legacy:.3f}")

    return run_case(case, strategies, table, on_end, world)


def prepare(families: Sequence[ScenarioFamily]) -> None:
    """Build what cases share — the paper city, the real maps — once here: a bad map fails now with its own
    error, and forked workers inherit it instead of each rebuilding it."""
    for family in families:
        if family.kind == "paper":
            paper_city()
        elif family.kind == "map":
            _load(family.map_dir)
            read_map_config(family.map_dir)


def evaluate(
    table: QTable | None,
    scenarios: Sequence[str],
    *,
    seeds: int = 10,
    strategies: Sequence[str] | None = None,
    maps_dir: Path | None = None,
    extra_maps: Sequence[Path] = (),
    n_brigades: int = 2,
    first_seed: int = 0,
    on_case: Callable[[CaseRef, list[Outcome]], None] | None = None,
    png_dir: Path | None = None,
    executor: Any = None,
    finished: Callable[[CaseRef], list[Outcome] | None] | None = None,
    world: TrainingWorld | None = None,
) -> Evaluation:
    """Every strategy on every case in `world` (default `training.TRAINING_WORLD`), on `executor`
    (`tools.executor`; default serial), in case order.
    `on_case` sees each case's outcomes as it finishes (in this process, in finishing order); `finished`
    may return the outcomes of a case done by an earlier run, which is then not played again; pictures of
    the first seed's episodes go to `png_dir`."""
    from tools.executor import SerialExecutor, Task, results_or_raise

    families = scenario_families(maps_dir, extra_maps)
    unknown = [s for s in scenarios if s not in families]
    if unknown:
        raise ValueError(f"unknown scenario {unknown[0]!r}; known: {', '.join(families)}")
    names = list(strategies) if strategies is not None else ([QTABLE] if table is not None else []) + list(STRATEGY_NAMES)
    prepare([families[sc] for sc in scenarios])
    refs = [CaseRef(sc, k) for sc in scenarios for k in range(first_seed, first_seed + seeds)]
    earlier = {ref: finished(ref) for ref in refs} if finished is not None else {}
    todo = [ref for ref in refs if earlier.get(ref) is None]
    paper = (_PAPER["paper"], _PAPER["k"]) if "paper" in _PAPER else None  # found by `prepare`
    tasks = [Task(f"{ref.scenario} case {ref.index}", evaluate_case,
                  (families[ref.scenario], ref.index, n_brigades, names, table,
                   png_dir if ref.index == first_seed else None,
                   paper if families[ref.scenario].kind == "paper" else None, world)) for ref in todo]

    def done(i: int, _task: Task, result: Any) -> None:
        if on_case is not None and isinstance(result, list) and result:
            on_case(CaseRef(todo[i].scenario, todo[i].index, result[0].seed), result)

    results = results_or_raise((executor or SerialExecutor()).run(tasks, done, stop_on_failure=True))
    played = dict(zip(todo, results, strict=True))
    return Evaluation([o for ref in refs for o in (earlier.get(ref) or played[ref])], list(scenarios), names)
