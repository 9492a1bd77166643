"""Terminal output of a flight: one progress line (per vehicle: item reached / GOAL /
CRASH), rewritten in place on a terminal, one line a second otherwise."""

from __future__ import annotations

import time
from typing import TextIO

from gcs.flight_telemetry import Flight


def progress_line(flight: Flight) -> str:
    parts = []
    for v in flight.vehicles:
        state = "GOAL" if v.complete else ("CRASH" if v.crashed else f"{v.current}/{v.last_seq}")
        parts.append(f"uav{v.id} {state}")
    return f"t={max(0.0, flight.now - flight.t0):6.1f}s  " + "  ".join(parts)


class Progress:
    """Prints `progress_line` to `stream` (None: prints nothing) at most 5 times a second
    on a terminal (in place), once a second otherwise."""

    def __init__(self, stream: TextIO | None):
        self.stream = stream
        self.tty = stream is not None and getattr(stream, "isatty", lambda: False)()
        self._next = 0.0

    def update(self, flight: Flight) -> None:
        if self.stream is None or time.monotonic() < self._next:
            return
        self._print(progress_line(flight), final=False)
        self._next = time.monotonic() + (0.2 if self.tty else 1.0)

    def finish(self, flight: Flight) -> None:
        if self.stream is not None:
            self._print(progress_line(flight), final=True)

    def _print(self, line: str, *, final: bool) -> None:
        if self.tty:
            print("\r" + line + ("\n" if final else ""), end="", file=self.stream, flush=True)
        else:
            print(line, file=self.stream, flush=True)
