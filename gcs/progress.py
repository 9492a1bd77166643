"""The one status-line printer of the command line (long work shows progress): a line
rewritten in place on a terminal, a new line now and then otherwise (a log file or a pipe
must not fill up), and the final line always."""

from __future__ import annotations

import time
from typing import TextIO


class StatusLine:
    """Shows one status line on `stream` (None: shows nothing). On a terminal the line is
    rewritten in place, at most every `tty_every` seconds; elsewhere a new line is printed at
    most every `every` seconds. `show(..., final=True)` always prints and ends the line."""

    def __init__(self, stream: TextIO | None, *, every: float, tty_every: float = 0.0):
        self.stream = stream
        self.tty = stream is not None and bool(getattr(stream, "isatty", lambda: False)())
        self.every = tty_every if self.tty else every
        self._next = -float("inf")

    def due(self) -> bool:
        """Whether a non-final `show` would print now (to skip building its text)."""
        return self.stream is not None and time.monotonic() >= self._next

    def show(self, text: str, *, final: bool = False) -> None:
        if self.stream is None or not (final or self.due()):
            return
        self._next = time.monotonic() + self.every
        if self.tty:
            print("\r" + text + ("\n" if final else ""), end="", file=self.stream, flush=True)
        else:
            print(text, file=self.stream, flush=True)
