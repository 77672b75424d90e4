"""The rcrs-trace/1 reader and writer: exact format, every defect named, crash-safe recording."""

from __future__ import annotations

import base64
import gzip
import json
from pathlib import Path

import pytest

from protocol import AKRest, TraceError, TraceWriter, read_trace
from protocol.trace import TO_AGENT, TO_KERNEL, TraceReader
from protocol.tracecheck import check_trace

HEADER = {"format": "rcrs-trace/1", "map": "test", "client": "c", "kernel": "k", "recorded": "2026-01-01T00:00:00+00:00",
          "framing": "f"}


def _write_lines(path: Path, lines: list[dict | str]) -> Path:
    body = "".join((json.dumps(x) if isinstance(x, dict) else x) + "\n" for x in lines)
    path.write_bytes(gzip.compress(body.encode()))
    return path


def _frame_line(seq: int, data: bytes, direction: str = TO_KERNEL) -> dict:
    return {"seq": seq, "t": 0.5 * seq, "dir": direction, "data": base64.b64encode(data).decode()}


def test_writer_output_reads_back_and_copies_a_recorded_trace(tmp_path: Path, trace_files: list[Path]) -> None:
    source = read_trace(trace_files[0])
    out = tmp_path / "copy.jsonl.gz"
    with TraceWriter(out, map=source.header.map, client=source.header.client, kernel=source.header.kernel,
                     recorded=source.header.recorded, framing=source.header.framing) as w:
        for f in source.frames:
            w.write_frame(f.dir, f.data, f.t)
    assert not (tmp_path / "copy.jsonl.gz.part").exists()
    # Same lines as the recorded file, byte for byte once decompressed.
    assert gzip.decompress(out.read_bytes()) == gzip.decompress(trace_files[0].read_bytes())
    again = read_trace(out)
    assert again.header == source.header and again.frames == source.frames


def test_writer_part_file_is_readable_before_close(tmp_path: Path) -> None:
    out = tmp_path / "live.jsonl.gz"
    w = TraceWriter(out, map="test", client="firebrigade", kernel="k", recorded="2026-01-01T00:00:00+00:00")
    frame = AKRest(1, 2).frame()
    w.write_frame(TO_KERNEL, frame, 0.25)
    w.write_frame(TO_AGENT, frame, 0.5)
    # A crash now leaves the .part file: every flushed frame is recoverable.
    recovered = read_trace(w.part_path, recover=True)
    assert [f.data for f in recovered.frames] == [frame, frame]
    assert recovered.truncated
    with pytest.raises(TraceError, match="truncated"):
        read_trace(w.part_path)
    w.write_partial(TO_AGENT, frame[:3])
    with pytest.raises(TraceError, match="partial"):
        w.write_frame(TO_KERNEL, frame, 1.0)
    w.close()
    t = read_trace(out)
    assert len(t.frames) == 2 and t.partial is not None and t.partial.data == frame[:3]
    assert check_trace(out).ok and check_trace(out).partial_bytes == 3


def test_writer_into_a_missing_directory_is_a_trace_error(tmp_path: Path) -> None:
    with pytest.raises(TraceError, match="cannot create"):
        TraceWriter(tmp_path / "no" / "such.jsonl.gz", map="m", client="c", kernel="k", recorded="r")


def test_writer_refuses_a_frame_whose_prefix_lies(tmp_path: Path) -> None:
    with TraceWriter(tmp_path / "x.jsonl.gz", map="m", client="c", kernel="k", recorded="r") as w:
        with pytest.raises(TraceError, match="length prefix"):
            w.write_frame(TO_KERNEL, b"\x00\x00\x00\x09abc", 0.0)
        with pytest.raises(ValueError, match="direction"):
            w.write_frame("sideways", AKRest(1, 1).frame(), 0.0)


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        ([{"format": "rcrs-trace/2"}], "not an rcrs-trace/1 header"),
        (["not json"], "line 1 is not a JSON header"),
        ([HEADER, _frame_line(1, AKRest(1, 1).frame())], "seq 1 .*expected seq 0"),
        ([HEADER, _frame_line(0, b"\x00\x00\x00\x05ab")], "seq 0 .*length prefix says 5"),
        ([HEADER, {"seq": 0, "t": 0, "dir": "up", "data": ""}], "'dir' is 'up'"),
        ([HEADER, {"seq": 0, "t": 0, "dir": TO_AGENT, "data": "***"}], "not valid base64"),
        ([HEADER, {"seq": 0, "dir": TO_AGENT, "data": "AAAA"}], "'t' missing"),
        ([HEADER, {"seq": 0, "dir": TO_AGENT, "partial": True, "data": "AAAA"},
          _frame_line(1, AKRest(1, 1).frame())], "after the partial line"),
        ([HEADER, "[1, 2]"], "not a JSON object"),
    ],
)
def test_reader_names_the_defect(tmp_path: Path, lines: list, message: str) -> None:
    path = _write_lines(tmp_path / "bad.jsonl.gz", lines)
    with pytest.raises(TraceError, match=message):
        read_trace(path)
    assert not check_trace(path).ok


def test_reader_rejects_non_gzip_empty_and_missing(tmp_path: Path) -> None:
    plain = tmp_path / "plain.jsonl.gz"
    plain.write_text(json.dumps(HEADER) + "\n")
    with pytest.raises(TraceError, match="gzip"):
        read_trace(plain)
    empty = tmp_path / "empty.jsonl.gz"
    empty.write_bytes(gzip.compress(b""))
    with pytest.raises(TraceError, match="empty"):
        read_trace(empty)
    with pytest.raises(TraceError, match="cannot open"):
        read_trace(tmp_path / "missing.jsonl.gz")


def test_truncated_recorded_trace_is_an_error_naming_the_file(tmp_path: Path, trace_files: list[Path]) -> None:
    data = trace_files[0].read_bytes()
    cut = tmp_path / trace_files[0].name
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(TraceError, match=cut.name):
        read_trace(cut)
    partial = read_trace(cut, recover=True)
    assert partial.truncated and 0 < len(partial.frames) < len(read_trace(trace_files[0]).frames)


def test_streaming_reader(trace_files: list[Path]) -> None:
    with TraceReader(trace_files[0]) as r:
        first = next(iter(r))
    assert first.seq == 0 and first.dir == TO_KERNEL


def test_check_counts_frames_equal_only_up_to_map_entries(tmp_path: Path) -> None:
    """A repeated map entry (legal protobuf: the last one wins) re-encodes shorter but to an equal message."""
    rest = AKRest(5, 9).encode()
    duplicated = rest + bytes.fromhex("12 07 08 8e 04 12 02 48 09")  # Time again, same value
    frame = len(duplicated).to_bytes(4, "big") + duplicated
    path = _write_lines(tmp_path / "dup.jsonl.gz", [HEADER, _frame_line(0, frame), _frame_line(1, AKRest(5, 9).frame())])
    r = check_trace(path)
    assert r.ok and r.frames == 2 and r.byte_identical == 1 and r.canonical_only == 1

