"""Terminal output of a flight: one progress line (per vehicle: item reached / GOAL /
CRASH), rewritten in place on a terminal, one line a second otherwise."""

from __future__ import annotations

from typing import TextIO

from gcs.flight_telemetry import Flight
from gcs.progress import StatusLine


def progress_line(flight: Flight) -> str:
    parts = []
    for v in flight.vehicles:
        state = "GOAL" if v.complete else ("CRASH" if v.crashed else f"{v.current}/{v.last_seq}")
        parts.append(f"uav{v.id} {state}")
    return f"t={max(0.0, flight.now - flight.t0):6.1f}s  " + "  ".join(parts)


class Progress:
    """Prints `progress_line` to `stream` (None: prints nothing) through the command line's
    one status-line printer (gcs.progress): at most 5 times a second on a terminal (in
    place), once a second otherwise."""

    def __init__(self, stream: TextIO | None):
        self.line = StatusLine(stream, every=1.0, tty_every=0.2)

    def update(self, flight: Flight) -> None:
        if self.line.due():
            self.line.show(progress_line(flight))

    def finish(self, flight: Flight) -> None:
        self.line.show(progress_line(flight), final=True)
