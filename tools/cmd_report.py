"""`firebrigade report RUN_DIR`: why a city burnt, from a kernel run's game log and the brigades' traces."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from tools.cli import UsageError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("run", type=Path, metavar="RUN_DIR",
                   help="a `firebrigade kernel --run-dir` directory (or a rescue.log.xz game log)")
    p.add_argument("--traces", type=Path, metavar="DIR",
                   help="the brigades' `connect --record` traces (default: RUN_DIR/traces when it exists)")
    p.add_argument("--png", type=Path, metavar="FILE", help="also draw the map, fire timeline and time budget")
    p.add_argument("--all", action="store_true", help="list every fire, spread fires put out included")
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def run(args: argparse.Namespace) -> int:
    from tools.plots import PlotUnavailable
    from tools.report import ReportError, draw, format_text, report_run

    try:
        rep = report_run(args.run, traces=args.traces)
    except ReportError as exc:
        raise UsageError(str(exc)) from None
    png = None
    if args.png is not None:
        try:
            png = str(draw(rep, args.png))
        except PlotUnavailable as exc:
            raise UsageError(str(exc)) from None
        except OSError as exc:
            raise UsageError(f"cannot write {args.png}: {exc}") from None
    if args.json:
        out = rep.to_json()
        out["png"] = png
        print(json.dumps(out, indent=2))
    else:
        print(format_text(rep, all_episodes=args.all))
        if png:
            print(f"figure: {png}")
    return 0


def register(cli) -> None:  # noqa: ANN001 - tools.cli.CommandLine
    cli.command("report", help="explain a kernel run: every fire, the brigades' time budget, wasted water",
                add_arguments=add_arguments, run=run)
