"""`firebrigade sim freeburn`: let fires burn unfought on a map and count buildings per fieryness code.

Per seed (which drives both the ray sampling of the radiation weights and the burn noise) it prints the
number of buildings at each fieryness code (0 unburnt … 8 burnt out, one named column each) at each checkpoint.
Defaults: the shipped test map lit where its fire scenario lights it (`tools.datapaths.fire_scenario`);
`firebrigade map info` lists a map's building ids. `--json` prints one object
``{"map", "ignite", "steps", "seeds", "counts": {"<seed>": {"<step>": [c0..c8]}}}``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

from agent.fireview import FIERYNESS_NAMES
from sim_lite.fire import FireModel, FireParams, precompute
from sim_lite.gml import MapError, load_map
from tools.cli import UsageError
from tools.datapaths import DataNotFoundError, find_map, fire_scenario, map_fires

DEFAULT_CHECKPOINTS = (25, 50, 100, 150, 200, 250, 300)
DEFAULT_RAY_SEED = 1023  # random.seed of the test map; seed k of a run uses ray seed 1023 + k


def _int_list(text: str, what: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"{what}: expected comma-separated integers, got {text!r}") from None
    if not values:
        raise UsageError(f"{what}: no values given")
    return values


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--map", default="test",
                   help="RCRS map directory (holding map/map.gml) or its map/ folder, or a map name (default test)")
    p.add_argument("--scenario", help="scenario.xml to use instead of the map's own")
    p.add_argument("--ignite", help="building id(s) to ignite at the start, comma-separated (default: the fires "
                                    "of the map's fire scenario; `firebrigade map info` lists the ids)")
    p.add_argument("--steps", type=int, default=300, help="steps to simulate (default 300)")
    p.add_argument(
        "--seeds", type=int, default=1, help="number of seeds: seed k uses ray seed 1023+k (default 1)"
    )
    p.add_argument(
        "--checkpoints", help="steps at which to count, comma-separated (default 25,50,100,150,200,250,300)"
    )
    p.add_argument("--config", help="config dir with resq-fire.cfg (default: the map's config/, if any)")
    p.add_argument(
        "--no-cache", action="store_true", help="recompute rays and coverage instead of using the cache"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def run(args: argparse.Namespace) -> int:
    if args.steps < 1:
        raise UsageError("--steps must be at least 1")
    if args.seeds < 1:
        raise UsageError("--seeds must be at least 1")
    checkpoints = (
        _int_list(args.checkpoints, "--checkpoints") if args.checkpoints else list(DEFAULT_CHECKPOINTS)
    )
    if any(c < 0 for c in checkpoints):
        raise UsageError("--checkpoints must not be negative")
    checkpoints = sorted({c for c in checkpoints if c <= args.steps}) or [args.steps]

    try:
        map_dir = find_map(args.map)
    except DataNotFoundError as exc:
        raise UsageError(f"--map: {exc}") from None
    if args.ignite:
        ignite_ids = _int_list(args.ignite, "--ignite")
    else:
        fires_from = Path(args.scenario) if args.scenario else fire_scenario(map_dir)
        ignite_ids = list(map_fires(fires_from)) if fires_from is not None else []
        if not ignite_ids:
            raise UsageError(f"--ignite: {map_dir.name} has no fire scenario to take fires from; give building ids "
                             "(`firebrigade map info` lists them)")
    try:
        city = load_map(map_dir, args.scenario)
    except MapError as exc:
        raise UsageError(str(exc)) from None
    known = set(city.building_ids.tolist())
    missing = [b for b in ignite_ids if b not in known]
    if missing:
        raise UsageError(f"--ignite: {missing[0]} is not a building of {city.name}")
    indices = [city.building_index(b) for b in ignite_ids]

    cfg = Path(args.config) if args.config else None
    if cfg is None:
        for cand in (map_dir / "config", map_dir.parent / "config"):
            if (cand / "resq-fire.cfg").is_file():
                cfg = cand
                break
    if args.config and not (cfg / "resq-fire.cfg").is_file():
        raise UsageError(f"--config: no resq-fire.cfg in {cfg}")
    base = FireParams.from_config(cfg) if cfg is not None else FireParams()

    seeds = list(range(args.seeds))
    counts: dict[str, dict[str, list[int]]] = {}
    for k, seed in enumerate(seeds):
        params = dataclasses.replace(base, ray_seed=DEFAULT_RAY_SEED + seed)
        t0 = time.perf_counter()
        pre = precompute(city, params, use_cache=not args.no_cache)
        t1 = time.perf_counter()
        model = FireModel(city, params, rng=np.random.default_rng(seed), precomputed=pre)
        model.ignite(indices)
        per_step: dict[str, list[int]] = {}
        if 0 in checkpoints:
            per_step["0"] = np.bincount(model.fieryness, minlength=9).tolist()
        for step in range(1, args.steps + 1):
            model.step()
            if step in checkpoints:
                per_step[str(step)] = np.bincount(model.fieryness, minlength=9).tolist()
        t2 = time.perf_counter()
        counts[str(seed)] = per_step
        print(
            f"[{k + 1}/{len(seeds)}] seed {seed}: precomputation {t1 - t0:.2f} s, {args.steps} steps {t2 - t1:.3f} s",
            file=sys.stderr,
        )

    if args.json:
        out = {"map": city.name, "ignite": ignite_ids, "steps": checkpoints, "seeds": seeds, "counts": counts}
        print(json.dumps(out))
        return 0
    print(f"map {city.name}: {city.n_buildings} buildings, ignited {','.join(map(str, ignite_ids))}")
    print("buildings per fieryness code at each checkpoint:")
    names = [f"{k} {FIERYNESS_NAMES[k]}" for k in range(9)]
    widths = [max(5, len(n)) for n in names]
    print("seed  step " + " ".join(f"{n:>{w}}" for n, w in zip(names, widths, strict=True)))
    for seed in seeds:
        for step in checkpoints:
            row = counts[str(seed)][str(step)]
            print(f"{seed:>4} {step:>5} " + " ".join(f"{v:>{w}}" for v, w in zip(row, widths, strict=True)))
    if len(seeds) > 1:
        print("burnt out (code 8) over seeds, min / mean / max:")
        for step in checkpoints:
            burnt = [counts[str(seed)][str(step)][8] for seed in seeds]
            print(f"  step {step:>4}: {min(burnt)} / {np.mean(burnt):.1f} / {max(burnt)}")
    return 0


def register(cli) -> None:
    cli.command(
        "sim freeburn",
        help="free burn of a map from given ignitions: buildings per fieryness code at checkpoints, per seed",
        add_arguments=add_arguments,
        run=run,
    )
