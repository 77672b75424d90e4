"""`firebrigade trace check FILE...`: every recorded frame must decode and re-encode to the same bytes."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from protocol.tracecheck import TraceCheck, check_trace
from tools.cli import UsageError


def _add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("files", nargs="+", metavar="FILE", type=Path,
                   help="rcrs-trace/1 files (*.jsonl.gz) or directories holding them; other files given "
                        "(e.g. a README caught by a shell glob) are skipped with a note")
    p.add_argument("--json", action="store_true", help="print one JSON document instead of the text report")
    p.add_argument("--quiet", "-q", action="store_true", help="text report: verdict lines only")


def _print_text(r: TraceCheck, quiet: bool) -> None:
    if r.error is not None:
        print(f"{r.path.name}: FAIL unreadable: {r.error}")
        return
    verdict = "OK" if r.ok else "FAIL"
    print(
        f"{r.path.name}: {verdict}  {r.frames} frames: {r.byte_identical} byte-identical, "
        f"{r.canonical_only} equal up to map order, {r.failed} failed "
        f"({r.fresh_order_identical} byte-identical in our default component order)"
    )
    if r.partial_bytes is not None:
        print(f"  trailing partial frame of {r.partial_bytes} bytes (not checked)")
    if not quiet:
        for key, n in sorted(r.counts.items()):
            print(f"  {key:<32} {n}")
    for f in r.failures:
        print(f"  seq {f.seq} ({f.dir}): {f.reason}")


TRACE_SUFFIX = ".jsonl.gz"


def trace_files(paths: list[Path]) -> tuple[list[Path], list[Path]]:
    """(trace files to check, other files skipped)."""
    files: list[Path] = []
    skipped: list[Path] = []
    for p in paths:
        if p.is_dir():
            files.extend(sorted(p.glob(f"*{TRACE_SUFFIX}")))
        elif not p.exists():
            raise UsageError(f"no such trace file: {p}")
        elif p.name.endswith(TRACE_SUFFIX):
            files.append(p)
        else:
            skipped.append(p)
    if not files:
        raise UsageError(f"no trace files (*{TRACE_SUFFIX}) among {', '.join(map(str, paths))}")
    return files, skipped


def _run(args: argparse.Namespace) -> int:
    files, skipped = trace_files(args.files)
    for p in skipped:
        print(f"firebrigade: skipping {p}: not a trace file (*{TRACE_SUFFIX})", file=sys.stderr)
    results = []
    for i, path in enumerate(files, start=1):
        if args.json:
            print(f"[{i}/{len(files)}] {path.name}", file=sys.stderr)
        r = check_trace(path)
        results.append(r)
        if not args.json:
            _print_text(r, args.quiet)
    bad = [r for r in results if not r.ok]
    first = None
    if bad:
        r = bad[0]
        first = {"file": str(r.path), "seq": r.first_failure.seq if r.first_failure else None,
                 "reason": r.first_failure.reason if r.first_failure else r.error}
    total = sum(r.frames for r in results)
    identical = sum(r.byte_identical for r in results)
    canonical = sum(r.canonical_only for r in results)
    if args.json:
        print(json.dumps({
            "ok": not bad, "files": len(results), "skipped": [str(p) for p in skipped], "frames": total, "byte_identical": identical,
            "canonical_only": canonical, "first_failure": first, "results": [r.to_json() for r in results],
        }, indent=2))
    else:
        print(f"{len(results)} files, {total} frames: {identical} byte-identical, {canonical} equal up to map "
              f"order, {sum(r.failed for r in results)} failed; {len(bad)} file(s) failed")
    if first is not None:
        where = f"seq {first['seq']}" if first["seq"] is not None else "unreadable"
        print(f"firebrigade: trace check failed: {first['file']} {where}: {first['reason']}", file=sys.stderr)
        return 1
    return 0


def register(cli) -> None:  # noqa: ANN001 - tools.cli.CommandLine
    cli.command(
        "trace check",
        help="decode every frame of rcrs-trace/1 files, re-encode and compare byte for byte",
        add_arguments=_add_arguments,
        run=_run,
    )
