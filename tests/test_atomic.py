"""agent.atomic writes whole files with the permissions open() would give, and never touches the umask."""

from __future__ import annotations

import importlib
import os

import pytest

import agent.atomic


def test_the_umask_is_never_read_or_set(tmp_path, monkeypatch):
    def no_umask(*_):
        raise AssertionError("os.umask called: it sets the umask of the whole process, even to read it")

    monkeypatch.setattr(os, "umask", no_umask)
    module = importlib.reload(agent.atomic)  # importing must not call it either
    module.atomic_write(tmp_path / "a.txt", "hello")
    assert (tmp_path / "a.txt").read_text() == "hello"


@pytest.mark.parametrize("umask", [0o022, 0o077])
def test_a_written_file_gets_the_mode_open_would_give(tmp_path, umask):
    old = os.umask(umask)  # the test may set it: it restores it at once
    try:
        agent.atomic.atomic_write(tmp_path / "t.bin", b"x")
        with open(tmp_path / "plain.bin", "wb") as fh:
            fh.write(b"x")
    finally:
        os.umask(old)
    assert (tmp_path / "t.bin").stat().st_mode & 0o777 == (tmp_path / "plain.bin").stat().st_mode & 0o777
    assert (tmp_path / "t.bin").stat().st_mode & 0o777 == 0o666 & ~umask


def test_a_failed_write_leaves_the_old_file_and_no_temp(tmp_path):
    target = tmp_path / "keep.txt"
    target.write_text("old")
    with pytest.raises(RuntimeError), agent.atomic.atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash")
    assert target.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["keep.txt"]
