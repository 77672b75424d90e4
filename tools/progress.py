"""The status line of long commands, on stderr.

On a terminal the line is rewritten in place. Anywhere else (a log file, CI, a pipe) carriage returns would
pile every update into one endless line, so there each update is a plain line, at most one every `every`
seconds unless forced (a lesson converged, the last case).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO


class StatusLine:
    def __init__(self, enabled: bool = True, stream: TextIO | None = None, every: float = 5.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = bool(enabled) and self.stream is not None
        isatty = getattr(self.stream, "isatty", None)
        self.tty = self.enabled and callable(isatty) and bool(isatty())
        self.every = float(every)
        self.clock = clock
        self._last: float | None = None
        self._width = 0  # length of the line now on the terminal, so a shorter one can blank its tail

    def show(self, text: str, *, force: bool = False) -> None:
        if not self.enabled:
            return
        if self.tty:
            self.stream.write("\r" + text + " " * max(0, self._width - len(text)))
            self._width = len(text)
        else:
            now = self.clock()
            if not force and self._last is not None and now - self._last < self.every:
                return
            self._last = now
            self.stream.write(text + "\n")
        self.stream.flush()

    def end(self, text: str | None = None) -> None:
        """Leave the last line (or `text`) standing and start the next output on a fresh line."""
        if text is not None:
            self.show(text, force=True)
        if self.enabled and self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0
