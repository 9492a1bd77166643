"""The flight log: JSON lines, one object per line, in the order things happened.

Vehicles, at the telemetry rate (every vehicle) and once per event (with "event"):
  {"t": 12.34, "id": 1, "xyz": [2.0, 10.5, 2.0], "mode": "AUTO", "armed": true,
   "event": "item_reached 3"}
  "t" sim seconds since start, "xyz" map coordinates (2D maps embedded in 3D). Scenario
  events of a vehicle are such lines too: "scenario lost silent", "scenario lost land",
  "scenario slow 0.5" (factor), with "at" (the event's flight-clock time) beside.

A scenario's own lines (sim/scenario.py) have no "id":
  {"t": 3.42, "event": "scenario clock starts", "scenario": "map2-popup"}
      the flight clock's t = 0 in sim time; scenario times `at` are t - 3.42
  {"t": 11.42, "at": 8.0, "event": "scenario obstacle popup appears", "obstacle": "popup",
   "shape": SHAPE, "velocity": [0.0, 0.2, 0.0]}
      SHAPE where it is when it appears; "velocity" [map units/s] only for a moving one
  {"t": 43.42, "at": 40.0, "event": "scenario obstacle popup gone", "obstacle": "popup"}
  {"t": 11.5, "obstacle": "popup", "shape": SHAPE}
      at the telemetry rate (with the vehicles' lines), every obstacle present, where it is
  SHAPE is the map file's obstacle syntax in the simulator's 3D coordinates:
  {"type": "box", "min": [..], "max": [..]}, {"type": "sphere", "center": [..], "radius": r}
  or {"type": "convex", "vertices": [[..], ..]}; a moving obstacle at time t is its shape
  of the "appears" line translated by velocity x (t - that line's t), for appears <= t < gone.
  Collisions with one are vehicle events "collision obstacle NAME" (map obstacles: "collision
  obstacle N", N the 1-based index in the map file; names never are numbers).

Numbers are rounded to 6 decimals.
"""

from __future__ import annotations

import functools
import json
import math
from pathlib import Path
from typing import IO

import numpy as np

from geometry.shapes import Ball, Box, Obstacle


def _r(x) -> float:
    return round(float(x), 6)


def _number(x: float) -> str:
    """A float as json.dumps writes it."""
    return repr(x) if math.isfinite(x) else json.dumps(x)


@functools.cache
def _string(text: str) -> str:
    return json.dumps(text)


def shape_record(o: Obstacle) -> dict:
    """An obstacle as the log writes it (the map file's syntax)."""
    if isinstance(o, Box):
        return {"type": "box", "min": [_r(c) for c in o.lo], "max": [_r(c) for c in o.hi]}
    if isinstance(o, Ball):
        return {"type": "sphere", "center": [_r(c) for c in o.center], "radius": _r(o.radius)}
    return {"type": "convex", "vertices": [[_r(c) for c in p] for p in o.vertices]}


class FlightLog:
    def __init__(self, path: str | Path | None):
        self._f: IO[str] | None = open(path, "w", encoding="utf-8") if path else None  # noqa: SIM115

    def write(self, *, t: float, vid: int, xyz, mode: str, armed: bool,
              event: str | None = None, **extra) -> None:
        """A vehicle's line (its position; an event when `event` is given)."""
        if self._f is None:
            return
        if event is None and not extra and type(vid) is int and type(armed) is bool:
            # json.dumps's line, written out (a position line at the log rate, every vehicle)
            x, y, z = (_number(round(c, 6)) for c in np.asarray(xyz, float).tolist())  # _r
            self._f.write(f'{{"t":{_number(float(round(t, 6)))},"id":{vid},"xyz":[{x},{y},{z}],'
                          f'"mode":{_string(mode)},"armed":{"true" if armed else "false"}}}\n')
            return
        rec = {"t": round(t, 6), "id": vid, "xyz": [_r(c) for c in xyz], "mode": mode,
               "armed": armed}
        if event is not None:
            rec["event"] = event
        rec.update(extra)
        self._f.write(json.dumps(rec, separators=(",", ":")) + "\n")

    def record(self, *, t: float, **fields) -> None:
        """Any other line (the scenario's)."""
        if self._f is None:
            return
        self._f.write(json.dumps({"t": round(t, 6), **fields}, separators=(",", ":")) + "\n")

    def flush(self) -> None:
        if self._f is not None:
            self._f.flush()

    def close(self) -> None:
        if self._f is not None:
            self._f.flush()
            self._f.close()
            self._f = None
