"""The `firebrigade` dispatcher: command discovery, groups, the `evaluate --live` alias, usage errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from tools import cli


def test_every_documented_command_is_registered():
    parser = cli.build().parser
    for argv in (["trace", "check", "--help"], ["trace", "replay", "--help"], ["sim", "freeburn", "--help"],
                 ["sim", "run", "--help"], ["train", "--help"], ["evaluate", "--help"], ["connect", "--help"],
                 ["kernel", "--help"], ["finetune", "--help"], ["experiment", "expert-vs-newbie", "--help"],
                 ["bench", "protocol", "--help"], ["bench", "sim", "--help"], ["bench", "agent", "--help"],
                 ["bench", "decision", "--help"], ["bench", "train", "--help"]):
        with pytest.raises(SystemExit) as exc:
            parser.parse_args(argv)
        assert exc.value.code == 0, argv


def test_evaluate_live_flag_reaches_the_live_evaluation(tmp_path, capsys):
    missing = tmp_path / "no-checkout"
    code = cli.main(["evaluate", "--live", "--rcrs-home", str(missing), "--seeds", "1"])
    err = capsys.readouterr().err
    assert code == 2
    assert "no such directory" in err and str(missing) in err


def test_rewrite_leaves_other_commands_alone():
    c = cli.build()
    assert c.rewrite(["evaluate", "--seeds", "3"]) == ["evaluate", "--seeds", "3"]
    assert c.rewrite(["train", "--live"]) == ["train", "--live"]
    assert c.rewrite(["evaluate", "--json", "--live"]) == ["evaluate-live", "--json"]


def test_usage_error_is_one_line_under_python_dash_m(tmp_path):
    # Run as `python -m tools.cli`, the module is __main__; a UsageError must still be caught.
    proc = subprocess.run([sys.executable, "-m", "tools.cli", "sim", "freeburn", "--map", str(tmp_path / "none"),
                           "--ignite", "1", "--steps", "1", "--seeds", "1"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "firebrigade: error:" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_a_group_alone_shows_its_commands_and_fails(capsys):
    assert cli.main(["trace"]) == 2
    out = capsys.readouterr().out
    assert "check" in out and "replay" in out


@pytest.mark.parametrize("argv", [
    ["train", "--lessons", "1", "--init"],
    ["evaluate", "--seeds", "1", "--qtable"],
    ["experiment", "expert-vs-newbie", "--expert"],
    ["sim", "run", "--map", "{maps}/test", "--qtable"],
    ["connect", "--qtable"],
])
@pytest.mark.parametrize("content", ["text", "npy", "pickle", "random"])
def test_a_damaged_qtable_is_one_usage_error_naming_the_file_in_every_command(argv, content, tmp_path, capsys,
                                                                             maps_dir):
    import io
    import pickle

    import numpy as np

    bad = tmp_path / "table.npz"
    if content == "npy":  # a bare array, not the table's archive (np.load returns an ndarray, not a zip)
        buf = io.BytesIO()
        np.save(buf, np.zeros((270, 4)))
        bad.write_bytes(buf.getvalue())
    elif content == "pickle":
        bad.write_bytes(pickle.dumps({"q": [0.0]}))
    elif content == "random":
        bad.write_bytes(np.random.default_rng(3).bytes(600))
    else:
        bad.write_bytes(b"not a zip")
    assert cli.main([a.format(maps=maps_dir) for a in argv] + [str(bad)]) == 2
    err = capsys.readouterr().err
    assert f"Q-table {bad}: damaged" in err and err.count("\n") == 1
    assert "allow_pickle" not in err and "Traceback" not in err


@pytest.mark.parametrize("argv", [
    ["connect", "--port", "99999"],
    ["trace", "replay", "trace.jsonl.gz", "--port", "99999"],
    ["kernel", "--map", "test", "--port", "-1"],
    ["connect", "--port", "http"],
    ["evaluate", "--no-such-option"],
    ["connect", "--strategy", "nope"],
    ["fidelity", "episodes", "--map", "test", "--strategy", "nope", "--kernel-results", "none.json"],
])
def test_a_bad_option_is_one_line_and_exit_2(argv, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "error:" in err and "Traceback" not in err
    if "nope" in argv:  # the strategies make_strategy knows, the do-nothing baseline among them
        assert "unknown strategy 'nope'" in err and "adf, rest" in err
    if "--port" in argv:
        assert "--port" in err and "0..65535" in err or "port number" in err
