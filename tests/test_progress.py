"""The status line: rewritten in place on a terminal, throttled plain lines anywhere else."""

from __future__ import annotations

import io

from tools.progress import StatusLine


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_on_a_terminal_the_line_is_rewritten_and_a_shorter_one_blanks_the_rest():
    out = Terminal()
    status = StatusLine(stream=out)
    status.show("episode 10 score 1.234")
    status.show("episode 11")
    status.end()
    assert out.getvalue() == "\repisode 10 score 1.234" + "\repisode 11" + " " * 12 + "\n"


def test_in_a_log_updates_are_whole_lines_at_most_one_per_interval_unless_forced():
    now = [0.0]
    out = io.StringIO()
    status = StatusLine(stream=out, every=5.0, clock=lambda: now[0])
    for t, text in [(0.0, "a"), (1.0, "b"), (5.5, "c"), (6.0, "d")]:
        now[0] = t
        status.show(text)
    status.show("last", force=True)
    status.end()
    assert out.getvalue() == "a\nc\nlast\n"
    assert "\r" not in out.getvalue()


def test_disabled_writes_nothing():
    out = Terminal()
    status = StatusLine(False, stream=out)
    status.show("x", force=True)
    status.end("done")
    assert out.getvalue() == ""


def test_end_with_text_leaves_it_standing():
    out = Terminal()
    status = StatusLine(stream=out)
    status.show("lesson 1 [####] ep 32")
    status.end("lesson 1 [####] ep 32 converged")
    assert out.getvalue().endswith("\rlesson 1 [####] ep 32 converged\n")
    status.end()  # nothing open: no stray blank line
    assert out.getvalue().count("\n") == 1
