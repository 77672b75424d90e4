"""`firebrigade` console script.

Subcommands live in `tools/cmd_*.py`. Each such module defines
``register(cli: CommandLine) -> None`` and calls ``cli.command("group name", ...)``
for every command it provides, so adding a command never means editing this file.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import pkgutil
import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass, field

import tools

AddArguments = Callable[[argparse.ArgumentParser], None]
Run = Callable[[argparse.Namespace], int | None]


class UsageError(Exception):
    """Raised by a command for bad user input; printed as one line, exit code 2."""


def load_qtable(path, profile=None):  # noqa: ANN001, ANN201 - a path; returns agent.decision.qtable.QTable
    """A Q-table named on the command line; a missing or damaged file is a UsageError naming it and the fault.

    With `profile` (the world it is about to play in), a table trained in another world gets a warning."""
    from agent.decision.qtable import (  # here, not at the top: `firebrigade --help` stays fast
        QTable,
        QTableError,
    )

    try:
        table = QTable.load(path)
    except QTableError as exc:  # QTable.load reports every OSError as a QTableError too
        raise UsageError(str(exc)) from None
    if profile is not None:
        from sim_lite.world_profile import check_played_in

        check_played_in(table.world_profile, profile, f"Q-table {path}")
    return table


@contextlib.contextmanager
def terminate_as_interrupt():
    """While the block runs, SIGTERM (`kill`) is handled like Ctrl-C: a KeyboardInterrupt the command turns
    into "interrupted; what was kept where" instead of dying with nothing said."""
    def interrupt(signum, frame):  # noqa: ANN001, ARG001 - the signal module's handler signature
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread: leave signals alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def interruptible(run: Run) -> Run:
    """`run` with SIGTERM handled like Ctrl-C (`terminate_as_interrupt`), for commands that keep a checkpoint."""
    def wrapped(args: argparse.Namespace) -> int | None:
        with terminate_as_interrupt():
            return run(args)

    return wrapped


def port_number(text: str) -> int:
    """argparse type of every `--port` option: a TCP port 0..65535 (0: any free port where that makes sense)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a TCP port number, got {text!r}") from None
    if not 0 <= n <= 65535:
        raise argparse.ArgumentTypeError(f"a TCP port is 0..65535, got {n}")
    return n


def brigade_count(text: str) -> int | str:
    """argparse type of every `--brigades` option: a positive count, or 'all' (every free slot)."""
    if text == "all":
        return "all"
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a positive count or 'all', got {text!r}")
    return n


class _Parser(argparse.ArgumentParser):
    """Bad options are one line on stderr (what was wrong, and where to look), exit code 2."""

    def error(self, message: str):  # noqa: ANN201 - argparse's signature
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


@dataclass
class _Group:
    parser: argparse.ArgumentParser
    sub: argparse._SubParsersAction
    children: dict[str, _Group] = field(default_factory=dict)


class CommandLine:
    def __init__(self) -> None:
        self.parser = _Parser(
            prog="firebrigade",
            description="Learning fire brigade for the RoboCup Rescue Simulation server.",
        )
        self._root = _Group(self.parser, self.parser.add_subparsers(dest="command", metavar="COMMAND",
                                                                     parser_class=_Parser))
        self._flag_aliases: list[tuple[str, str, str]] = []

    def command(self, name: str, *, help: str, add_arguments: AddArguments | None, run: Run) -> None:
        """Register `name` ("train" or "trace check") with its arguments and handler."""
        *groups, leaf = name.split()
        node = self._root
        for g in groups:
            if g not in node.children:
                p = node.sub.add_parser(g, help=f"{g} commands")
                node.children[g] = _Group(p, p.add_subparsers(dest=f"{g}_command", metavar="COMMAND",
                                                              parser_class=_Parser))
            node = node.children[g]
        p = node.sub.add_parser(leaf, help=help, description=help)
        if add_arguments is not None:
            add_arguments(p)
        p.set_defaults(_run=run)

    def flag_alias(self, command: str, flag: str, target: str) -> None:
        """Make `firebrigade COMMAND ... FLAG ...` mean `firebrigade TARGET ...` (e.g. `evaluate --live`)."""
        self._flag_aliases.append((command, flag, target))

    def rewrite(self, argv: list[str]) -> list[str]:
        for command, flag, target in self._flag_aliases:
            if argv[:1] == [command] and flag in argv[1:]:
                return [target, *(a for a in argv[1:] if a != flag)]
        return argv


def build() -> CommandLine:
    cli = CommandLine()
    for info in sorted(pkgutil.iter_modules(tools.__path__), key=lambda m: m.name):
        if info.name.startswith("cmd_"):
            try:
                importlib.import_module(f"tools.{info.name}").register(cli)
            except Exception as exc:  # one broken command module must not take the others down
                print(f"firebrigade: warning: commands of tools.{info.name} unavailable: "
                      f"{type(exc).__name__}: {exc}", file=sys.stderr)
    return cli


def main(argv: list[str] | None = None) -> int:
    cli = build()
    argv = cli.rewrite(list(sys.argv[1:] if argv is None else argv))
    try:
        args = cli.parser.parse_args(argv)
    except SystemExit as exc:  # --help (0) or a bad option (2, already printed): a code, not an exit
        return int(exc.code or 0)
    run = getattr(args, "_run", None)
    if run is None:
        # A group name alone ("firebrigade trace"): show what it holds.
        try:
            cli.parser.parse_args([*argv, "--help"])
        except SystemExit:
            pass
        return 2
    try:
        code = run(args)
    except UsageError as exc:
        print(f"firebrigade: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("firebrigade: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `firebrigade ... | head`: the reader left; nothing to report
        try:
            sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - so the interpreter's final flush stays quiet
        except OSError:
            pass
        return 141
    return int(code or 0)


if __name__ == "__main__":
    # Under `python -m tools.cli` this file runs as __main__, while commands raise `tools.cli.UsageError`:
    # run the imported module's main so both name the same class.
    from tools.cli import main as _imported_main

    sys.exit(_imported_main())
