"""`firebrigade trace replay`: serve a recorded fire-brigade trace to an agent and check its answers."""

from __future__ import annotations

import argparse
import asyncio
import json
import sys
from pathlib import Path

from tools.cli import UsageError, port_number


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=Path, help="an rcrs-trace/1 file of a fire-brigade connection")
    p.add_argument("--port", type=port_number, default=27931, help="port to listen on, 127.0.0.1 (0: any free port)")
    p.add_argument("--think-time", type=float, default=None,
                   help="seconds to wait for each step's action (default: the trace's think time)")
    p.add_argument("--idle-timeout", type=float, default=10.0,
                   help="seconds to wait for the agent's handshake and for its close at the end (default 10)")
    p.add_argument("--accept-timeout", type=float, default=600.0,
                   help="give up if no agent session finished within this many seconds (default 600)")
    p.add_argument("--json", action="store_true", help="print the report as JSON")


def run(args: argparse.Namespace) -> int:
    from tools.replay import RecordedRun, ReplayError, ReplayKernel

    if not args.file.is_file():
        raise UsageError(f"no such trace file: {args.file}")
    try:
        recorded = RecordedRun.load(args.file)
    except ReplayError as exc:
        raise UsageError(str(exc)) from None

    async def serve():  # noqa: ANN202
        kernel = ReplayKernel(recorded, port=args.port, think_time=args.think_time,
                              idle_timeout=args.idle_timeout)
        try:
            await kernel.start()
        except OSError as exc:
            raise UsageError(f"cannot listen on 127.0.0.1:{args.port}: {exc}") from None
        print(f"replay kernel for {args.file.name} listening on 127.0.0.1:{kernel.port}", file=sys.stderr)
        try:
            return await kernel.wait(args.accept_timeout)
        finally:
            await kernel.stop()

    try:
        report = asyncio.run(serve())
    except TimeoutError:
        print(f"firebrigade: error: no agent session finished within {args.accept_timeout:g} s", file=sys.stderr)
        return 3
    if args.json:
        print(json.dumps(report.to_json(), indent=2))
    else:
        print(f"{report.trace}: {report.outcome}, agent {report.agent_id}, {report.steps_served} steps served, "
              f"commands {dict(report.commands)}, {len(report.deviations)} deviation(s)")
        for d in report.deviations:
            print(f"  {d}")
    return 0 if report.ok else 1


def register(cli) -> None:  # noqa: ANN001 - tools.cli.CommandLine
    cli.command("trace replay", help="replay a recorded fire-brigade trace as a kernel and check the agent",
                add_arguments=add_arguments, run=run)
