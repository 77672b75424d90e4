"""`firebrigade connect`: play a kernel run as N fire brigades (or every free slot)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

import numpy as np

from tools.cli import UsageError, brigade_count, load_qtable, port_number


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--host", default="127.0.0.1", help="kernel host (default 127.0.0.1)")
    p.add_argument("--port", type=port_number, default=27931, help="kernel agent port (default 27931)")
    p.add_argument("--brigades", type=brigade_count, default="all",
                   help="how many fire brigades to connect, or 'all' for every free slot (default all)")
    p.add_argument("--strategy", default="extinguish_nearest_to_me",
                   help="fixed target strategy when no --qtable is given (default extinguish_nearest_to_me); "
                        "'rest': brigades that connect and rest every step (the do-nothing baseline)")
    p.add_argument("--qtable", type=Path, help="drive the brigades with this Q-table (greedy unless --learn)")
    p.add_argument("--learn", action="store_true",
                   help="SARSA-update the --qtable during the run and save it (atomically) at the end")
    p.add_argument("--seed", type=int, default=0, help="seed of the exploration RNG (--learn, strategy random)")
    p.add_argument("--record", type=Path, metavar="DIR", help="write each connection as an rcrs-trace/1 file")
    p.add_argument("--team", choices=("radio", "shared"), default="radio",
                   help="radio: each brigade keeps its own world and reports fires on the kernel's radio, as in "
                        "a competition (default); shared: the brigades of this process share one world in memory")
    p.add_argument("--stall-timeout", type=float, default=60.0,
                   help="end the run if the kernel sends nothing for this many seconds (default 60)")
    p.add_argument("--json", action="store_true", help="print the run summary as JSON")
    p.add_argument("-v", "--verbose", action="store_true", help="log the agent's decisions")


def _policy(args: argparse.Namespace):  # noqa: ANN202 - a strategy or a QPolicy
    from agent.decision.strategies import make_strategy

    rng = np.random.default_rng(args.seed)
    if args.qtable is None:
        if args.learn:
            raise UsageError("--learn needs --qtable FILE (the table to update)")
        try:
            return make_strategy(args.strategy, rng=rng), None
        except ValueError as exc:  # make_strategy names the strategies it knows
            raise UsageError(str(exc)) from None
    from agent.decision.policy import QPolicy
    from agent.decision.sarsa import Sarsa

    table = load_qtable(args.qtable)
    learner = Sarsa.resume(table, rng) if args.learn else None
    return QPolicy(table, learner=learner), table


def run(args: argparse.Namespace) -> int:
    from agent.client import run_brigades_sync

    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    policy, table = _policy(args)
    say = (lambda msg: print(msg, file=sys.stderr)) if not args.json else (lambda msg: None)
    summary = run_brigades_sync(args.host, args.port, args.brigades, policy, record_dir=args.record,
                                stall_timeout=args.stall_timeout, on_event=say, team_mode=args.team)
    saved = None
    if args.learn and table is not None and summary.steps > 0:
        if summary.decision_errors:  # steps the policy did not play are no lesson: keep the old table
            say(f"Q-table not saved: {summary.decision_errors} decision error(s)")
        else:
            saved = str(table.save(args.qtable))
    if args.json:
        out = summary.to_json()
        out["qtable_saved"] = saved
        out["team"] = args.team
        print(json.dumps(out, indent=2))
    else:
        print(f"{summary.reason}")
        print(f"brigades {summary.connected} (team {args.team}), steps {summary.steps}, extinguish commands "
              f"{summary.extinguish_sent}, reward {summary.reward_sum:g}, decision errors "
              f"{summary.decision_errors}, late brigade-steps {summary.late_brigade_steps}, {summary.seconds:.1f} s")
        tm = summary.timing
        if tm:
            print(f"answer span after a step's first KASense: median {tm['span_p50_ms']:g} ms, p99 "
                  f"{tm['span_p99_ms']:g} ms, worst {tm['span_max_ms']:g} ms; KASense arrival spread: median "
                  f"{tm['spread_p50_ms']:g} ms, p99 {tm['spread_p99_ms']:g} ms")
        radios = [b.radio for b in summary.brigades if b.radio]
        if radios:
            print(f"radio: {sum(r['sent'] for r in radios)} reports sent ({sum(r['bytes_sent'] for r in radios)} B), "
                  f"{sum(r['heard'] for r in radios)} heard, {sum(r['empty'] for r in radios)} emptied by noise")
        if saved:
            print(f"Q-table saved to {saved}")
    return summary.exit_code


def register(cli) -> None:  # noqa: ANN001 - tools.cli.CommandLine
    cli.command("connect", help="connect to an RCRS kernel as fire brigades and play the run",
                add_arguments=add_arguments, run=run)
