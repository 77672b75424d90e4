"""`firebrigade trace check` and `firebrigade bench protocol` end to end (through tools.cli.main)."""

from __future__ import annotations

import base64
import gzip
import json
from pathlib import Path

import pytest

from tools.cli import main


def test_trace_check_passes_on_recorded_traces(trace_files: list[Path], capsys: pytest.CaptureFixture) -> None:
    files = [str(f) for f in trace_files if "firebrigade" in f.name]
    assert main(["trace", "check", *files]) == 0
    out = capsys.readouterr().out
    assert "testfire-firebrigade-1.jsonl.gz: OK  611 frames: 611 byte-identical" in out
    assert "to_kernel AK_EXTINGUISH" in out


def test_trace_check_json(trace_files: list[Path], capsys: pytest.CaptureFixture) -> None:
    assert main(["trace", "check", "--json", str(trace_files[0])]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["ok"] and doc["frames"] == doc["byte_identical"] > 0 and doc["first_failure"] is None
    assert sum(doc["results"][0]["counts"].values()) == doc["frames"]


def test_trace_check_names_the_first_failing_frame(tmp_path: Path, trace_files: list[Path],
                                                   capsys: pytest.CaptureFixture) -> None:
    lines = gzip.decompress(trace_files[0].read_bytes()).splitlines()
    frame = json.loads(lines[3])
    data = bytearray(base64.b64decode(frame["data"]))
    data[4:7] = b"\x08\x96\x02"  # claim KA_SENSE: its declared components are then missing
    frame["data"] = base64.b64encode(bytes(data)).decode()
    lines[3] = json.dumps(frame).encode()
    bad = tmp_path / "bad.jsonl.gz"
    bad.write_bytes(gzip.compress(b"\n".join(lines) + b"\n"))
    assert main(["trace", "check", str(trace_files[1]), str(bad)]) == 1
    captured = capsys.readouterr()
    assert f"{bad} seq {frame['seq']}" in captured.err and "KA_SENSE(278)" in captured.err
    assert "bad.jsonl.gz: FAIL" in captured.out


def test_trace_check_usage_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["trace", "check", str(tmp_path / "nope.jsonl.gz")]) == 2
    assert "no such trace file" in capsys.readouterr().err
    (tmp_path / "README.md").write_text("not a trace")
    assert main(["trace", "check", str(tmp_path / "README.md")]) == 2
    assert "no trace files" in capsys.readouterr().err


def test_trace_check_skips_non_trace_files_of_a_glob(tmp_path: Path, trace_files: list[Path],
                                                     capsys: pytest.CaptureFixture) -> None:
    readme = tmp_path / "README.md"  # what `trace check protocol/data/traces/*` also picks up
    readme.write_text("# traces")
    assert main(["trace", "check", "-q", str(readme), str(trace_files[0])]) == 0
    captured = capsys.readouterr()
    assert "skipping" in captured.err and "README.md" in captured.err
    assert f"{trace_files[0].name}: OK" in captured.out


def test_bench_protocol_reports_ratios(trace_files: list[Path], capsys: pytest.CaptureFixture) -> None:
    files = [str(f) for f in trace_files if "firebrigade-1" in f.name]
    assert main(["bench", "protocol", "--json", "--rounds", "1", "--max-frames", "5", *files]) == 0
    doc = json.loads(capsys.readouterr().out)
    for kind in ("KA_CONNECT_OK", "KA_SENSE"):
        r = doc["results"][kind]
        assert r["frames"] > 0 and r["decode_us"] > 0 and r["baseline_us"] > 0
        assert r["ratio"] == pytest.approx(r["decode_us"] / r["baseline_us"], rel=1e-2)
