"""`firebrigade bench decision`: cost of one decision (features + state + greedy action + target).

The map is Sakae (626 buildings, shipped with the package) loaded with `sim_lite.gml`, another map with
--map, or a synthetic 626-building city with --synthetic. Fires and civilians are drawn from a seeded Generator at several
fire sizes. Each figure is the median over rounds of the mean CPU time per call (wall time beside it); the
baseline, one numpy argmin over all buildings' squared distances to the brigade, is timed in the same rounds,
interleaved, so the ratio is a like-for-like figure on whatever machine runs it. Target: a decision <= 1 ms.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from agent.decision.actions import target_of
from agent.decision.features import analyse, features_of, map_cache, state_index
from agent.decision.policy import QPolicy
from agent.decision.qtable import QTable
from agent.fireview import BURNING, BURNT_OUT, HEATING, INFERNO, FireConfig, FireView, MapStatic
from tools.cli import UsageError

HELP = "time one decision (features + state + greedy action) on a Sakae-sized view; target <= 1 ms"
TARGET_US = 1000.0


def default_map_dir() -> Path:
    from tools.datapaths import find_map

    return find_map("sakae")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--map", type=Path, default=None, help="RCRS map directory or map name (default: the shipped Sakae map)")
    p.add_argument("--synthetic", action="store_true", help="use a synthetic 626-building city instead of a map")
    p.add_argument("--fires", default="0.01,0.1,0.5,1.0",
                   help="comma-separated fractions of buildings on fire, one scenario each (default 0.01,0.1,0.5,1.0)")
    p.add_argument("--civilians", type=int, default=300, help="civilians in the view (default 300, fire-era Sakae)")
    p.add_argument("--rounds", type=int, default=15, help="timing rounds (default 15)")
    p.add_argument("--loops", type=int, default=200, help="calls per round (default 200)")
    p.add_argument("--seed", type=int, default=0, help="seed of the scenario draw (default 0)")
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")


def synthetic_static(n: int, rng: np.random.Generator) -> MapStatic:
    """A jittered square grid of n buildings, 35 m apart (Sakae's median nearest-neighbour distance is 28 m)."""
    side = int(np.ceil(np.sqrt(n)))
    gx, gy = np.meshgrid(np.arange(side), np.arange(side))
    xy = np.column_stack([gx.ravel(), gy.ravel()])[:n] * 35000.0 + rng.uniform(-6000, 6000, (n, 2))
    return MapStatic.build(
        building_ids=np.arange(10000, 10000 + n),
        building_xy=xy,
        ground_area=rng.integers(50, 800, n),
        floors=rng.integers(1, 4, n),
        material=np.zeros(n, dtype=np.int64),
        inflammable=np.ones(n, dtype=bool),
    )


def load_static(args: argparse.Namespace, rng: np.random.Generator) -> tuple[MapStatic, str]:
    if args.synthetic:
        return synthetic_static(626, rng), "synthetic-626"
    # The map is shipped with the package: a map that does not load is an error, never a silent synthetic city.
    from sim_lite.gml import MapError, load_map
    from tools.datapaths import DataNotFoundError, find_map

    try:
        map_dir = find_map(args.map) if args.map is not None else default_map_dir()
        city = load_map(map_dir)
    except (DataNotFoundError, MapError, OSError) as exc:
        raise UsageError(f"cannot load map {args.map or 'sakae'}: {exc}") from None
    return city.map_static(), city.name


def scenario_view(static: MapStatic, fire_fraction: float, civilians: int, rng: np.random.Generator) -> FireView:
    n = static.n_buildings
    fier = np.zeros(n, dtype=np.int64)
    burnable = np.flatnonzero(static.inflammable)
    k = max(1, int(round(fire_fraction * burnable.size)))
    fire = rng.choice(burnable, size=min(k, burnable.size), replace=False)
    fier[fire] = rng.choice([HEATING, BURNING, INFERNO], size=fire.size)
    rest = np.setdiff1d(burnable, fire)
    fier[rng.choice(rest, size=rest.size // 10, replace=False)] = BURNT_OUT if rest.size >= 10 else 0
    temp = np.where(fier > 0, rng.uniform(50.0, 900.0, n), 20.0)
    homes = rng.integers(0, n, civilians)
    return FireView(
        static=static,
        time=50,
        fieryness=fier,
        temperature=temp,
        civilian_ids=np.arange(civilians, dtype=np.int64),
        civilian_xy=static.building_xy[homes],
        civilian_building=homes.astype(np.int64),
        civilian_hp=rng.integers(1000, 10001, civilians),
        civilian_damage=rng.integers(0, 30, civilians),
        brigade_ids=np.arange(1, 49, dtype=np.int64),
        brigade_xy=static.building_xy[rng.integers(0, n, 48)],
        brigade_water=np.full(48, 15000, dtype=np.int64),
        config=FireConfig(),
    )


def time_side_by_side(
    fns: dict[str, Callable[[], object]], rounds: int, loops: int
) -> tuple[dict[str, float], dict[str, float]]:
    """Median over rounds of µs per call, as (CPU time, wall time); the functions take turns in each round.

    CPU time (this process's) is the figure to compare: on a machine shared with other jobs, wall time also
    counts the time the scheduler gave to someone else.
    """
    cpu: dict[str, list[float]] = {name: [] for name in fns}
    wall: dict[str, list[float]] = {name: [] for name in fns}
    for fn in fns.values():  # warm up (map cache, numpy dispatch)
        fn()
    for _ in range(rounds):
        for name, fn in fns.items():
            c0, w0 = time.process_time_ns(), time.perf_counter_ns()
            for _ in range(loops):
                fn()
            wall[name].append((time.perf_counter_ns() - w0) / loops / 1000.0)
            cpu[name].append((time.process_time_ns() - c0) / loops / 1000.0)
    return ({n: float(np.median(v)) for n, v in cpu.items()}, {n: float(np.median(v)) for n, v in wall.items()})


def run(args: argparse.Namespace) -> int:
    try:
        fractions = [float(x) for x in args.fires.split(",") if x.strip()]
    except ValueError:
        raise UsageError(f"--fires must be comma-separated fractions, got {args.fires!r}") from None
    if not fractions or any(not 0 < f <= 1 for f in fractions):
        raise UsageError(f"--fires fractions must lie in (0, 1], got {args.fires!r}")
    if args.rounds < 1 or args.loops < 1 or args.civilians < 0:
        raise UsageError("--rounds and --loops must be >= 1, --civilians >= 0")
    rng = np.random.default_rng(args.seed)
    static, map_name = load_static(args, rng)

    t0 = time.perf_counter()
    map_cache(static)
    cache_ms = (time.perf_counter() - t0) * 1000.0
    table = QTable(np.random.default_rng(args.seed + 1).normal(size=(270, 4)))
    policy = QPolicy(table)
    bins = table.bins

    results = []
    for i, frac in enumerate(fractions, 1):
        view = scenario_view(static, frac, args.civilians, rng)
        me_xy = view.brigade_xy[0]
        xy = static.building_xy

        def baseline(xy=xy, me_xy=me_xy):
            d = xy - me_xy
            return int(np.argmin(np.einsum("ij,ij->i", d, d)))

        def decision(view=view):
            # What the first brigade of a step pays: nothing cached for this view yet.
            a = analyse(view)
            features = features_of(a, bins)
            return None if features is None else target_of(a, 0, table.greedy(state_index(features)))

        fns = {
            "baseline_argmin": baseline,
            "features": lambda view=view: features_of(analyse(view), bins),
            "decision": decision,
            # Every further brigade deciding on the same view: QPolicy reuses the view's features.
            "decision_next_brigade": lambda view=view: policy.choose(view, 1),
        }
        print(f"bench decision: scenario {i}/{len(fractions)} ({frac:.0%} on fire) ...", file=sys.stderr, flush=True)
        us, wall_us = time_side_by_side(fns, args.rounds, args.loops)
        feats = features_of(analyse(view), bins)
        results.append({
            "fire_fraction": frac,
            "buildings_on_fire": int(view.burning.sum()),
            "civilians": args.civilians,
            "state": state_index(feats) if feats is not None else None,
            "us": us,  # CPU µs per call
            "wall_us": wall_us,
            "ratio_features_to_baseline": us["features"] / us["baseline_argmin"],
            "ratio_decision_to_baseline": us["decision"] / us["baseline_argmin"],
            "within_target": us["decision"] <= TARGET_US,
        })

    summary = {
        "map": map_name,
        "buildings": static.n_buildings,
        "neighbour_pairs": int(static.neighbour_idx.size),
        "map_cache_build_ms": cache_ms,
        "target_us": TARGET_US,
        "rounds": args.rounds,
        "loops": args.loops,
        "scenarios": results,
        "all_within_target": all(r["within_target"] for r in results),
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"map {map_name}: {static.n_buildings} buildings, {summary['neighbour_pairs']} neighbour pairs, "
          f"per-map cache built in {cache_ms:.1f} ms")
    print(f"CPU µs per call (median of {args.rounds} rounds × {args.loops}); wall = elapsed µs of a decision")
    print(f"{'on fire':>10} {'civ':>5} {'baseline':>9} {'features':>9} {'decision':>9} "
          f"{'next brig.':>10} {'wall':>7} {'feat/base':>10} {'dec/base':>9}  target {TARGET_US:.0f} µs")
    for r in results:
        u = r["us"]
        print(f"{r['buildings_on_fire']:>4} ({r['fire_fraction']:>4.0%}) {r['civilians']:>4} "
              f"{u['baseline_argmin']:>9.1f} {u['features']:>9.1f} {u['decision']:>9.1f} "
              f"{u['decision_next_brigade']:>10.1f} {r['wall_us']['decision']:>7.1f} "
              f"{r['ratio_features_to_baseline']:>10.1f} {r['ratio_decision_to_baseline']:>9.1f}  "
              f"{'ok' if r['within_target'] else 'OVER'}")
    return 0


def register(cli) -> None:
    cli.command("bench decision", help=HELP, add_arguments=add_arguments, run=run)
