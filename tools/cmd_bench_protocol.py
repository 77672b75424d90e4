"""`firebrigade bench protocol`: our decode cost vs the bare protobuf parse plus one walk over every field.

For every KA_CONNECT_OK and KA_SENSE payload of the recorded traces, the same run times
(a) ``protocol.decode_message`` — bytes to immutable typed messages, map order kept — and
(b) the baseline: ``MessageProto.FromString`` (upb parses lazily, so the parse alone is no floor) plus
one hand-written walk reading every field of the parsed message once.
Times are the benchmarking thread's CPU time (``time.thread_time_ns``), so other processes on a shared
machine do not inflate them. Rounds interleave (a) and (b); each figure is the best round's mean time
per frame (like timeit; the medians are in --json), and the
ratio (a)/(b) is the figure that matters (target <= 2x). Per-frame p50/p99 of (a) are reported too.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

from protocol import TraceError, decode_message, read_trace, schema
from protocol.urn import MessageURN
from tools.cli import UsageError
from tools.cmd_trace import trace_files

HELP = "time our decode of KA_CONNECT_OK / KA_SENSE vs protobuf parse + one field walk; target <= 2x"
TARGET_RATIO = 2.0
KINDS = {"KA_CONNECT_OK": MessageURN.KA_CONNECT_OK, "KA_SENSE": MessageURN.KA_SENSE}


def default_traces() -> Path:
    from tools.datapaths import traces_dir

    return traces_dir()


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("traces", nargs="*", type=Path,
                   help="trace files or directories (default: the recorded traces the package ships)")
    p.add_argument("--rounds", type=int, default=9, help="timing rounds (default 9)")
    p.add_argument("--max-frames", type=int, default=2000,
                   help="at most this many frames of each kind, spread over the traces (default 2000)")
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")


# ---- the baseline walk: read every field of the parsed MessageProto once ------------------------


def _walk_properties(props) -> None:  # noqa: ANN001
    for p in props:
        _ = p.urn, p.defined
        kind = p.WhichOneof("value")
        if kind == "intValue":
            _ = p.intValue
        elif kind == "intList":
            _ = tuple(p.intList.values)
        elif kind == "edgeList":
            for e in p.edgeList.edges:
                _ = (e.startX, e.startY, e.endX, e.endY, e.neighbour)
        elif kind is not None:
            _ = getattr(p, kind)


def _walk_message(m) -> None:  # noqa: ANN001
    _ = m.urn
    for _key, c in m.components.items():
        kind = c.WhichOneof("component")
        if kind == "changeSet":
            for ch in c.changeSet.changes:
                _ = ch.entityID, ch.urn
                _walk_properties(ch.properties)
            _ = tuple(c.changeSet.deletes)
        elif kind == "entityList":
            for e in c.entityList.entities:
                _ = e.entityID, e.urn
                _walk_properties(e.properties)
        elif kind == "commandList":
            for cmd in c.commandList.commands:
                _walk_message(cmd)
        elif kind == "config":
            for _k, _v in c.config.data.items():
                pass
        elif kind in ("intList", "entityIDList"):
            _ = tuple(getattr(c, kind).values)
        elif kind is not None:
            _ = getattr(c, kind)


def baseline(payload: bytes) -> None:
    _walk_message(schema.MessageProto.FromString(payload))


def parse_only(payload: bytes) -> None:
    schema.MessageProto.FromString(payload)


# ---- timing -------------------------------------------------------------------------------------


def _mean_us(fn: Callable[[bytes], object], frames: list[bytes], loops: int) -> float:
    t0 = time.thread_time_ns()
    for _ in range(loops):
        for f in frames:
            fn(f)
    return (time.thread_time_ns() - t0) / 1000.0 / (loops * len(frames))


def _collect(paths: list[Path], max_frames: int) -> dict[str, list[bytes]]:
    files, _ = trace_files(paths)  # other files are skipped: a shell glob may also catch the traces' README
    found: dict[str, list[bytes]] = {k: [] for k in KINDS}
    kind_of = {code: name for name, code in KINDS.items()}
    for f in files:
        try:
            trace = read_trace(f)
        except TraceError as exc:
            raise UsageError(str(exc)) from None
        for frame in trace.frames:
            payload = frame.payload
            if len(payload) < 3 or payload[0] != 0x08:
                continue
            name = kind_of.get(_varint2(payload))
            if name is not None:
                found[name].append(payload)
    for name, frames in found.items():
        if len(frames) > max_frames:  # spread evenly so every trace is represented
            step = len(frames) / max_frames
            found[name] = [frames[int(i * step)] for i in range(max_frames)]
    return found


def _varint2(payload: bytes) -> int:
    """The message urn of a payload that starts with field 1 (2-byte varint for our URNs)."""
    b1 = payload[1]
    if b1 < 0x80:
        return b1
    return (b1 & 0x7F) | (payload[2] << 7)


def run(args: argparse.Namespace) -> int:
    if args.rounds < 1 or args.max_frames < 1:
        raise UsageError("--rounds and --max-frames must be >= 1")
    frames_by_kind = _collect(args.traces or [default_traces()], args.max_frames)
    results = {}
    for name, frames in frames_by_kind.items():
        if not frames:
            raise UsageError(f"no {name} frames in the traces given")
        for f in frames:  # warm up, and make sure every frame decodes before timing anything
            decode_message(f)
            baseline(f)
        loops = max(1, 200 // len(frames))
        ours, base, parse = [], [], []
        for r in range(args.rounds):
            print(f"bench protocol: {name} round {r + 1}/{args.rounds}", file=sys.stderr, flush=True)
            ours.append(_mean_us(decode_message, frames, loops))
            base.append(_mean_us(baseline, frames, loops))
            parse.append(_mean_us(parse_only, frames, loops))
        per_frame = []
        for f in frames:
            t0 = time.perf_counter_ns()
            decode_message(f)
            per_frame.append((time.perf_counter_ns() - t0) / 1000.0)  # wall clock: what a step waits
        per_frame.sort()
        ours_us, base_us = min(ours), min(base)
        results[name] = {
            "frames": len(frames),
            "mean_bytes": round(sum(map(len, frames)) / len(frames)),
            "decode_us": round(ours_us, 2),
            "baseline_us": round(base_us, 2),
            "parse_only_us": round(min(parse), 2),
            "ratio": round(ours_us / base_us, 3),
            "median_decode_us": round(statistics.median(ours), 2),
            "median_baseline_us": round(statistics.median(base), 2),
            "median_ratio": round(statistics.median(ours) / statistics.median(base), 3),
            "decode_p50_us": round(per_frame[len(per_frame) // 2], 2),
            "decode_p99_us": round(per_frame[min(len(per_frame) - 1, int(len(per_frame) * 0.99))], 2),
            "within_target": ours_us / base_us <= TARGET_RATIO,
        }
    if args.json:
        print(json.dumps({"target_ratio": TARGET_RATIO, "results": results}, indent=2))
    else:
        print(f"{'message':<14} {'frames':>6} {'bytes':>7} {'decode µs':>10} {'parse+walk µs':>14} "
              f"{'parse µs':>9} {'ratio':>6}  p50/p99 µs")
        for name, r in results.items():
            flag = "" if r["within_target"] else f"  (over the {TARGET_RATIO:g}x target)"
            print(f"{name:<14} {r['frames']:>6} {r['mean_bytes']:>7} {r['decode_us']:>10.1f} "
                  f"{r['baseline_us']:>14.1f} {r['parse_only_us']:>9.1f} {r['ratio']:>5.2f}x  "
                  f"{r['decode_p50_us']:.0f}/{r['decode_p99_us']:.0f}{flag}")
        print(f"ratio = our decode / (protobuf parse + one walk over every field), same run; target <= {TARGET_RATIO:g}x")
    return 0


def register(cli) -> None:  # noqa: ANN001 - tools.cli.CommandLine
    cli.command("bench protocol", help=HELP, add_arguments=add_arguments, run=run)
