"""`firebrigade sim run`: one sim_lite episode on an RCRS map with a strategy or a Q-table, and its picture.

Prints the final scores with their terms (legacy ``(A + H)·sqrt(B)`` and RSL21), the summed reward by part,
buildings per fieryness code and the water used; ``--json`` prints the same as one object. ``--png FILE``
draws the city at the end (and, with ``--every K``, every K steps into ``FILE`` with ``_tNNN`` added).
The map's ``config/`` gives the fire-brigade limits, λ of the random ignitions and the number of steps.

Defaults: the shipped test map, a scenario with fire (the map's own if it has fires, else our shipped fire
scenario for that map: `tools.datapaths.fire_scenario`), the shipped Q-table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from agent.fireview import FIERYNESS_NAMES
from sim_lite.world_profile import DEFAULT_PROFILE, OLD_NAMES, PROFILE_NAMES
from tools.cli import UsageError, load_qtable
from tools.progress import StatusLine


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--map", default="test",
                   help="RCRS map directory (holding map/map.gml and config/) or map name (default test)")
    p.add_argument("--scenario", help="scenario.xml to use (default: the map's own if it has fires, else our "
                                      "shipped fire scenario for the map)")
    who = p.add_mutually_exclusive_group()
    who.add_argument("--strategy", help="fixed strategy name (extinguish_easiest, ..., random, adf)")
    who.add_argument("--qtable", help="Q-table file to play greedily (default: the shipped qtables/pretrained.npz)")
    p.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    p.add_argument("--steps", type=int, help="steps (default: the map's kernel.timesteps, else 300)")
    p.add_argument("--brigades", type=int, help="number of fire brigades (default: the scenario's)")
    p.add_argument("--ignite", help="extra building id(s) lit before step 1, comma-separated")
    p.add_argument("--profile", choices=(*PROFILE_NAMES, *OLD_NAMES),
                   help="world profile, as `firebrigade kernel --profile`: civilians, random ignitions, score "
                        f"(default: the one a Q-table was trained in, else {DEFAULT_PROFILE}, where fire hurts "
                        "civilians; fire_era is paper's old name)")
    p.add_argument("--perception", choices=("los", "omniscient"), default="los",
                   help="what the brigades know: the kernel's line of sight (default) or the whole world")
    p.add_argument("--lambda", dest="lam", type=float,
                   help="random ignitions per step (default: the profile's, else the map's)")
    p.add_argument("--png", nargs="?", const="sim-run.png", metavar="FILE",
                   help="write a picture of the city at the end to this PNG file (default name sim-run.png)")
    p.add_argument("--every", type=int, help="with --png: also draw every K steps (FILE_tNNN.png)")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")


def _strategy(args: argparse.Namespace):
    from agent.decision.strategies import make_strategy

    if args.qtable or not args.strategy:
        from agent.decision.policy import QPolicy
        from tools.cmd_evaluate import default_qtable

        table = load_qtable(args.qtable or default_qtable())
        if args.profile is None:  # play a table in its own world unless told otherwise
            trained = table.world_profile
            args.profile = trained if trained in PROFILE_NAMES else DEFAULT_PROFILE
        else:
            from sim_lite.world_profile import check_played_in

            check_played_in(table.world_profile, args.profile, f"Q-table {args.qtable or default_qtable()}")
        return QPolicy(table)
    if args.profile is None:
        args.profile = DEFAULT_PROFILE
    try:
        return make_strategy(args.strategy, rng=np.random.default_rng(args.seed))
    except ValueError as exc:
        raise UsageError(str(exc)) from None


def run(args: argparse.Namespace) -> int:
    from sim_lite.env import FireEnv, read_map_config, run_episode
    from sim_lite.fire import FireParams
    from sim_lite.gml import MapError, load_map
    from sim_lite.ignition import IgnitionParams
    from sim_lite.world_profile import get_profile

    if args.every is not None and (args.every < 1 or not args.png):
        raise UsageError("--every needs --png and a value ≥ 1")
    if args.steps is not None and args.steps < 1:
        raise UsageError("--steps must be at least 1")
    if args.brigades is not None and args.brigades < 0:
        raise UsageError("--brigades must not be negative")
    from tools.datapaths import DataNotFoundError, find_map, fire_scenario

    try:
        map_dir = find_map(args.map)
    except DataNotFoundError as exc:
        raise UsageError(f"--map: {exc}") from None
    scenario = args.scenario
    if scenario is None:
        scenario = fire_scenario(map_dir)
        if scenario is None and not args.ignite:
            print(f"firebrigade: note: the scenario of {map_dir.name} has no fire and no fire scenario is shipped "
                  "for it; light buildings with --ignite ID,... (`firebrigade map info` lists them) or give "
                  "--scenario", file=sys.stderr)
    try:
        city = load_map(map_dir, scenario)
    except MapError as exc:
        raise UsageError(str(exc)) from None
    extra: list[int] = []
    if args.ignite:
        try:
            extra = [int(v) for v in args.ignite.split(",") if v.strip()]
        except ValueError:
            raise UsageError(f"--ignite: expected comma-separated building ids, got {args.ignite!r}") from None
        known = set(city.building_ids.tolist())
        unknown = [b for b in extra if b not in known]
        if unknown:
            raise UsageError(f"--ignite: {unknown[0]} is not a building of {map_dir.name}")
    cfg_dir = map_dir / "config"
    try:
        cfg = read_map_config(map_dir)
        params = FireParams.from_config(cfg_dir) if cfg_dir.is_dir() else FireParams()
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    strategy = _strategy(args)
    steps = args.steps or cfg.timesteps
    world = get_profile(args.profile)
    if args.lam is not None:
        lam = args.lam
    else:
        lam = world.ignition_rate(cfg.random_lambda)
    env = FireEnv(city, n_brigades=args.brigades, profile=world, fire_config=cfg.fire_config,
                  params=params, steps=steps, ignition=IgnitionParams(random_lambda=lam), extra_fires=extra,
                  perception=args.perception, perception_config=cfg.perception)

    render = None
    if args.png:
        from sim_lite.render import RenderError, render_city

        def render(view, path):
            try:
                render_city(city, view, path)
            except RenderError as exc:
                raise UsageError(str(exc)) from None

    png = Path(args.png) if args.png else None
    status = StatusLine(not args.json)

    def on_step(view, info) -> None:
        if view.time % 10 == 0 or view.time == steps:
            status.show(f"step {view.time}/{steps}", force=view.time == steps)
        if render and args.every and view.time % args.every == 0:
            render(view, png.with_name(f"{png.stem}_t{view.time:03d}{png.suffix or '.png'}"))

    result = run_episode(env, strategy, args.seed, on_step=on_step)
    status.end()
    if render:
        render(env.last_view, png)
    name = args.strategy or f"qtable:{args.qtable or 'pretrained'}"
    if args.json:
        out = {"map": str(map_dir), "scenario": str(scenario) if scenario else None, "strategy": name,
               "profile": env.profile, "perception": env.perception, "brigades": env.n_brigades,
               **result.to_json()}
        print(json.dumps(out, sort_keys=True))
        return 0
    s = result.score
    counts = result.fieryness_counts
    print(f"map {city.name}: {city.n_buildings} buildings, {env.n_brigades} brigades, "
          f"{s['n_civilians']} civilians; strategy {name}; seed {args.seed}")
    print(f"scenario: {scenario or 'the map’s own'}; fires at the start: "
          f"{', '.join(map(str, (*city.scenario.fires, *extra))) or 'none'}")
    end = "fire out" if result.terminated else "time up"
    print(f"steps run: {result.steps} ({end}); wall time {result.seconds:.3f} s")
    print(f"legacy score {result.legacy:.4f} = (A {s['alive']} + H {s['health']:.4f}) × sqrt(B {s['buildings']:.4f})")
    print(f"RSL21 score  {result.rsl21:.4f} = A {s['alive']} × exp(-5·(1 − H))")
    parts = result.reward_parts
    print(f"reward {result.reward_sum:.2f}: water damage {parts['water_damage']:.0f}, fiery {parts['fiery']:.0f}, "
          f"burnt out {parts['burnt_out']:.0f}, civilians {parts['civilians']:.2f}"
          + (f"; after the fire: {result.reward_rest:.2f}" if result.terminated else ""))
    print("buildings by fieryness: " + ", ".join(f"{FIERYNESS_NAMES[k]} ({k}) {c}" for k, c in enumerate(counts)))
    print(f"extinguish accepted {result.extinguish_accepted}, water used {result.water_used}")
    if png:
        print(f"picture: {png}")
    return 0


def register(cli) -> None:  # noqa: ANN001 - tools.cli.CommandLine
    cli.command("sim run", help="run one sim_lite episode with a strategy or Q-table and draw the city",
                add_arguments=add_arguments, run=run)
