"""`firebrigade experiment contested-headroom` and `contested-calibrate`: what the contested benchmark leaves to
learn, on its tuning cases (`tools.contested`)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agent.decision.actions import ACTIONS
from agent.decision.qtable import QTable
from agent.decision.reward import READINGS
from sim_lite import benchmarks
from tools import contested
from tools.cli import UsageError
from tools.evaluation import default_maps_dir
from tools.progress import StatusLine


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--family", default="contested-kinds", choices=tuple(benchmarks.ALL_FAMILIES),
                   help="benchmark family (default contested-kinds; retired and trial ones too: "
                        f"{', '.join([*benchmarks.RETIRED, *benchmarks.TRIALS])})")
    p.add_argument("--cases", type=int, default=12, help="tuning cases (default 12)")
    p.add_argument("--profile", choices=tuple(benchmarks.PROFILE_LAMBDA), default=benchmarks.DEFAULT_PROFILE,
                   help="world profile (default: the benchmark's, fire hurts civilians)")
    p.add_argument("--maps", type=Path, help="folder holding test/ and sakae/ (default: the maps the package ships)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")


def add_headroom_arguments(p: argparse.ArgumentParser) -> None:
    _common(p)
    p.add_argument("--max-states", type=int, default=20,
                   help="policy search: the most visited states tried (default 20)")
    p.add_argument("--sweeps", type=int, default=1, help="policy search: coordinate-ascent sweeps (default 1)")
    p.add_argument("--metric", choices=contested.METRICS, default="legacy",
                   help="what the figures and the search maximise: the legacy score (default) or √B")
    p.add_argument("--min-case-share", type=float, default=0.0, metavar="F",
                   help="policy search: only states visited in at least this share of the cases (default 0)")
    p.add_argument("--save", type=Path, metavar="NPZ",
                   help="write the policy found as a Q-table (greedy = the searched action of every state)")


def run_headroom(args: argparse.Namespace) -> int:
    if args.cases < 1 or args.max_states < 0 or args.sweeps < 1:
        raise UsageError("--cases and --sweeps must be ≥ 1, --max-states ≥ 0")
    if not 0.0 <= args.min_case_share <= 1.0:
        raise UsageError(f"--min-case-share must lie in 0..1, got {args.min_case_share}")
    status = StatusLine(not args.quiet)
    try:
        h = contested.headroom(args.family, args.cases, maps_dir=args.maps or default_maps_dir(),
                               profile=args.profile, max_states=args.max_states, sweeps=args.sweeps,
                               on_step=status.show, metric=args.metric, min_case_share=args.min_case_share)
    except (FileNotFoundError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    finally:
        status.end()
    if args.save is not None:
        table = contested.TablePolicy(h.search_actions).to_qtable(
            made_by="firebrigade experiment contested-headroom", headroom=h.to_json())
        table.save(args.save)
    if args.json:
        print(json.dumps(h.to_json()))
        return 0
    print(f"{h.family}, {h.n} tuning cases, {h.metric}: oracle over the fixed rules {h.oracle:.3f}, "
          f"best single rule {h.best_rule} {h.best_rule_mean:.3f}, per-state policy search {h.search_mean:.3f} "
          f"(from {h.search_start}, {h.search_evaluations} evaluations, {h.seconds:.0f} s)")
    for what, m in (("oracle", h.oracle_margin), ("search", h.search_margin)):
        lo, hi = m["ci95"]
        print(f"  {what} − best rule, paired: {m['mean']:+.3f} [{lo:+.3f}, {hi:+.3f}]")
    for rule, m in h.rule_means.items():
        print(f"  {rule:32s} {m:.3f}")
    return 0


def add_calibrate_arguments(p: argparse.ArgumentParser) -> None:
    _common(p)
    p.add_argument("--brigades", type=int, nargs="+", required=True, metavar="N", help="brigade counts to try")


def run_calibrate(args: argparse.Namespace) -> int:
    if args.cases < 1 or min(args.brigades) < 1:
        raise UsageError("--cases and every --brigades must be ≥ 1")
    try:
        got = contested.calibrate_brigades(args.family, args.brigades, args.cases,
                                           maps_dir=args.maps or default_maps_dir(), profile=args.profile)
    except (FileNotFoundError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    if args.json:
        print(json.dumps({"family": args.family, "brigades": [
            {"n": n, "best_rule": r, "sqrt_b": round(v, 6)} for n, (r, v) in got.items()]}))
        return 0
    for n, (rule, v) in got.items():
        verdict = "in 0.4–0.8" if 0.4 <= v <= 0.8 else "outside 0.4–0.8"
        print(f"{args.family}: {n} brigades, best fixed rule {rule} keeps √B {v:.3f} ({verdict})")
    return 0


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    _common(p)
    p.add_argument("--from", dest="start", required=True, metavar="NPZ|zeros",
                   help="table to start from, or 'zeros' for the seed's empty table (see --default-action, --reward)")
    p.add_argument("--default-action", choices=ACTIONS, default=None,
                   help="with --from zeros: the action of states never updated (default: the table's, "
                        "extinguish_nearest_to_civilian)")
    p.add_argument("--reward", choices=tuple(READINGS), default="paper",
                   help="with --from zeros: the reward reading learnt with (default paper)")
    p.add_argument("--training-cases", type=int, default=40, help="training cases per seed (default 40)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1], metavar="S", help="training seeds (default 0 1)")
    p.add_argument("--episodes", type=int, default=150, help="episodes per seed (default 150)")
    p.add_argument("--alpha", type=float, default=0.1, help="SARSA step size (default 0.1)")
    p.add_argument("--epsilon", type=float, default=0.2, help="exploration at the first episode (default 0.2)")
    p.add_argument("--epsilon-decay", type=float, default=0.99, help="ε factor per episode (default 0.99)")
    p.add_argument("--average-early", action="store_true",
                   help="decaying step size max(α, 1/n): the n-th update of an entry averages its first returns")
    p.add_argument("--out", type=Path, required=True, metavar="NPZ", help="where the selected table goes")


def run_train(args: argparse.Namespace) -> int:
    from tools.cli import load_qtable

    if args.cases < 1 or args.episodes < 1:
        raise UsageError("--cases and --episodes must be ≥ 1")
    if args.training_cases < 1:
        raise UsageError("--training-cases must be ≥ 1")
    if not (0.0 < args.alpha <= 1.0 and 0.0 <= args.epsilon <= 1.0 and 0.0 < args.epsilon_decay <= 1.0):
        raise UsageError("--alpha and --epsilon-decay must lie in (0, 1], --epsilon in [0, 1]")
    if args.start == "zeros":
        extra = {} if args.default_action is None else {"default_action": ACTIONS.index(args.default_action)}
        start = QTable.zeros(reward=args.reward, **extra)
    elif args.default_action is not None or args.reward != "paper":
        raise UsageError("--default-action and --reward apply to --from zeros only (a table keeps its own)")
    else:
        start = load_qtable(Path(args.start))
    status = StatusLine(not args.quiet)
    try:
        best, runs = contested.train_and_select(
            start, args.family, args.seeds, episodes=args.episodes, tuning_cases=args.cases,
            training_cases=args.training_cases, alpha=args.alpha, epsilon=args.epsilon,
            epsilon_decay=args.epsilon_decay, average_early=args.average_early,
            maps_dir=args.maps or default_maps_dir(), profile=args.profile,
            on_seed=lambda r: status.show(f"seed {r.seed}: tuning mean {r.tuning_mean:.3f} ({r.cpu_seconds:.0f} s CPU)",
                                          force=True))
    except (FileNotFoundError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    finally:
        status.end()
    best.table.save(args.out)
    summary = {"selected_seed": best.seed, "out": str(args.out),
               "seeds": [{"seed": r.seed, "tuning_mean": round(r.tuning_mean, 6), "cpu_seconds": round(r.cpu_seconds, 1)}
                         for r in runs]}
    if args.json:
        print(json.dumps(summary))
    else:
        for r in summary["seeds"]:
            print(f"seed {r['seed']}: tuning mean {r['tuning_mean']:.3f}, {r['cpu_seconds']:.1f} s CPU")
        print(f"selected seed {best.seed} -> {args.out}")
    return 0


def add_expert_arguments(p: argparse.ArgumentParser) -> None:
    _common(p)
    p.add_argument("--expert", type=Path, help="the expert table (default: the shipped qtables/pretrained.npz)")
    p.add_argument("--seeds", type=int, nargs="+", default=list(range(10)), metavar="S",
                   help="exploration seeds, one expert and one newbie run each (default 0–9)")
    p.add_argument("--episodes", type=int, default=150, help="training episodes per run (default 150)")
    p.add_argument("--every", type=int, default=25, help="episodes between checkpoints (default 25)")
    p.add_argument("--training-cases", type=int, default=40, help="training cases (default 40)")
    p.add_argument("--alpha", type=float, default=0.1, help="SARSA step size of both learners (default 0.1)")
    p.add_argument("--epsilon", type=float, default=0.2,
                   help="exploration of both learners at the first episode (default 0.2)")


def run_expert(args: argparse.Namespace) -> int:
    from tools.cli import load_qtable
    from tools.cmd_evaluate_benchmark import default_qtable

    if min(args.cases, args.episodes, args.every, args.training_cases) < 1:
        raise UsageError("--cases, --episodes, --every and --training-cases must be ≥ 1")
    if not (0.0 < args.alpha <= 1.0 and 0.0 <= args.epsilon <= 1.0):
        raise UsageError("--alpha must lie in (0, 1], --epsilon in [0, 1]")
    expert = load_qtable(args.expert or default_qtable())
    status = StatusLine(not args.quiet)
    try:
        got = contested.expert_vs_newbie(
            args.family, expert, args.seeds, episodes=args.episodes, every=args.every, check_cases=args.cases,
            training_cases=args.training_cases, alpha=args.alpha, epsilon=args.epsilon,
            maps_dir=args.maps or default_maps_dir(), profile=args.profile,
            on_seed=lambda r: status.show(f"seed {r.seed}: converged at {r.converged_at()}", force=True))
    except (FileNotFoundError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    finally:
        status.end()
    from tools.experiments import episodes_needed

    rows = [r.to_json() for r in got]
    needed = [{w: episodes_needed(r["converged_at"][w], args.episodes) for w in ("expert", "newbie")} for r in rows]
    faster = sum(1 for n in needed if n["expert"] < n["newbie"])
    slower = sum(1 for n in needed if n["expert"] > n["newbie"])
    if args.json:
        print(json.dumps({"family": args.family, "alpha": args.alpha, "epsilon": args.epsilon, "seeds": rows,
                          "expert_faster": faster, "expert_slower": slower}))
        return 0
    print("| seed | expert at 0 / final | expert converged | newbie at 0 / final | newbie converged |")
    print("|---|---|---|---|---|")
    for r in rows:
        e, n = r["checkpoints"]["expert"], r["checkpoints"]["newbie"]
        ce, cn = r["converged_at"]["expert"], r["converged_at"]["newbie"]
        print(f"| {r['seed']} | {e[0][1]:.3f} / {e[-1][1]:.3f} | {_episode(ce)} | {n[0][1]:.3f} / {n[-1][1]:.3f} "
              f"| {_episode(cn)} |")
    print(f"expert sooner on {faster} of {len(rows)} seeds, later on {slower}")
    return 0


def _episode(at: int | None) -> str:
    return "> budget" if at is None else str(at)


def register(cli) -> None:
    cli.command("experiment contested-expert-vs-newbie",
                help="contested benchmark, seed Table 3: the lessons' table against an empty one learning a family",
                add_arguments=add_expert_arguments, run=run_expert)
    cli.command("experiment contested-train",
                help="contested benchmark: SARSA on its training cases per seed, the best on tuning cases kept",
                add_arguments=add_train_arguments, run=run_train)
    cli.command("experiment contested-headroom",
                help="contested benchmark, tuning cases: oracle over the fixed rules, best rule, policy search",
                add_arguments=add_headroom_arguments, run=run_headroom)
    cli.command("experiment contested-calibrate",
                help="contested benchmark, tuning cases: √B of the best fixed rule per brigade count",
                add_arguments=add_calibrate_arguments, run=run_calibrate)
