"""Scenario files: timed events during a flight (TOML, README "Scenario file format").

An obstacle appears (a box, sphere or convex shape in the map file's obstacle syntax, static
or moving at a constant velocity, gone after `until`), a vehicle is lost (silent, or landing
while still talking), a vehicle is slowed. Map units; times on the flight clock (t = 0 is
the synchronised mission start). Read with the map loader's reader and obstacle parser and
validated against the World in use: every problem is one `ScenarioError` naming the file,
the field and the reason, unknown keys with the nearest known one.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from geometry.shapes import Obstacle, translated

from .loader import OBSTACLE_KEYS, _fmt, _Reader, parse_obstacle, read_toml, resolve, shipped
from .schema import SchemaError, safe_name
from .world import World

KINDS = ("obstacle", "lost", "slow")
LOST_HOW = ("silent", "land")
TOP_KEYS = ("name", "description", "map", "events")
EVENT_KEYS = {  # an obstacle event also has its shape's keys (missions.loader.OBSTACLE_KEYS)
    "obstacle": ("at", "kind", "velocity", "until"),
    "lost": ("at", "kind", "vehicle", "how"),
    "slow": ("at", "kind", "vehicle", "factor"),
}
MAX_EVENTS = 1000
MAX_SPEED = 1000.0  # [map units/s] largest velocity component of a moving obstacle
# an obstacle's name is the flight log's and STATUSTEXT's: never a number (map obstacles are
# "obstacle N" there), nothing a log reader could split
OBSTACLE_NAME = re.compile(r"[A-Za-z][A-Za-z0-9._-]{0,39}")


class ScenarioError(ValueError):
    """A scenario that cannot be used: `file`, `field` and `reason` say where and why."""

    def __init__(self, file: str, field: str, reason: str):
        self.file, self.field, self.reason = file, field, reason
        super().__init__(f"{file}: {field}: {reason}" if field else f"{file}: {reason}")


@dataclass(frozen=True, eq=False)
class ObstacleEvent:
    """From `at` [s] an obstacle `shape` (geometry's Box / Ball / Convex, in the map's
    dimension), moving at `velocity` [map units/s] if given, gone from `until` on."""

    at: float
    name: str
    shape: Obstacle
    velocity: np.ndarray | None = None
    until: float | None = None

    kind = "obstacle"

    @property
    def moving(self) -> bool:
        return self.velocity is not None and bool(np.any(self.velocity != 0))

    def present(self, t: float) -> bool:
        """Is it there at flight time t (at <= t < until)?"""
        return self.at <= t and (self.until is None or t < self.until)

    def shape_at(self, t: float) -> Obstacle | None:
        """Where it is at flight time t [s]: the shape translated by velocity * (t - at);
        None before `at` and from `until` on."""
        if not self.present(t):
            return None
        return translated(self.shape, self.velocity * (t - self.at)) if self.moving \
            else self.shape


@dataclass(frozen=True)
class LostEvent:
    """At `at` [s] vehicle `vehicle` is lost: "silent" stops sending and answering and lands
    where it is; "land" switches to LAND and lands, still talking."""

    at: float
    vehicle: int
    how: str = "silent"

    kind = "lost"


@dataclass(frozen=True)
class SlowEvent:
    """From `at` [s] vehicle `vehicle` flies at most `factor` x its commanded speed."""

    at: float
    vehicle: int
    factor: float

    kind = "slow"


Event = ObstacleEvent | LostEvent | SlowEvent


@dataclass(frozen=True, eq=False)
class Scenario:
    name: str
    source: str  # the file it was read from (a shipped scenario's name)
    events: tuple[Event, ...]  # sorted by `at` (file order among equal times)

    @property
    def obstacles(self) -> list[ObstacleEvent]:
        return [e for e in self.events if isinstance(e, ObstacleEvent)]

    @property
    def lost(self) -> list[LostEvent]:
        return [e for e in self.events if isinstance(e, LostEvent)]

    @property
    def slow(self) -> list[SlowEvent]:
        return [e for e in self.events if isinstance(e, SlowEvent)]


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped in missions/scenarios."""
    return shipped("scenarios")


def load_scenario(path: str | Path, world: World) -> Scenario:
    """Load a scenario by shipped name (`map2-popup`) or path, validated against `world`
    (the map it will be flown on, in its own dimension)."""
    name_or_path = str(path)
    p = resolve(name_or_path, "scenarios", ScenarioError)
    shipped_name = p.name == f"{name_or_path}.toml"
    label = name_or_path if shipped_name else str(p)
    raw = read_toml(p, label, ScenarioError, "scenario")
    source = name_or_path if shipped_name else str(p.resolve())
    return parse_scenario(raw, label, world, default_name=p.stem, source=source)


def parse_scenario(raw: dict, file: str, world: World, *, default_name: str = "scenario",
                   source: str | None = None) -> Scenario:
    """A parsed TOML document as a Scenario, checked against `world`."""
    r = _Reader(file, ScenarioError)
    r.keys(raw, TOP_KEYS)
    name = raw.get("name", re.sub(r"[^A-Za-z0-9._-]", "_", default_name).lstrip("._-")[:64]
                   or "scenario")
    try:
        safe_name(name, "name")
    except SchemaError as e:
        r.fail(e.field, e.reason)
    r.text(raw.get("description", ""), "description")
    if "map" in raw and r.text(raw["map"], "map") != world.name:
        r.fail("map", f"this scenario is for map {raw['map']!r}, the map in use is"
                      f" {world.name!r}")
    events = raw.get("events", [])
    if not isinstance(events, list):
        r.fail("events", "expected an array of tables ([[events]])")
    if len(events) > MAX_EVENTS:
        r.fail("events", f"{len(events)} events: at most {MAX_EVENTS} are supported")
    parsed: list[Event] = []
    names: dict[str, int] = {}
    lost: dict[int, int] = {}
    for i, e in enumerate(events):
        ev = _event(r, e, f"events[{i}]", i, world)
        if isinstance(ev, ObstacleEvent):
            if ev.name in names:
                r.fail(f"events[{i}].name", f"{ev.name!r} is already the name of"
                                            f" events[{names[ev.name]}]")
            names[ev.name] = i
        elif isinstance(ev, LostEvent):
            if ev.vehicle in lost:
                r.fail(f"events[{i}].vehicle", f"vehicle {ev.vehicle} is already lost in"
                                               f" events[{lost[ev.vehicle]}]")
            lost[ev.vehicle] = i
        parsed.append(ev)
    parsed.sort(key=lambda ev: ev.at)  # stable: file order among equal times
    return Scenario(name=name, source=source or file, events=tuple(parsed))


def _event(r: _Reader, e, f: str, i: int, world: World) -> Event:
    if not isinstance(e, dict):
        r.fail(f, "expected a table")
    kind = e.get("kind")
    if kind is None:
        r.fail(f"{f}.kind", f"missing ({', '.join(KINDS)})")
    if kind not in KINDS:
        r.fail(f"{f}.kind", f"unknown event kind {kind!r} ({', '.join(KINDS)})")
    shape_keys = {k for keys in OBSTACLE_KEYS.values() for k in keys}
    r.keys(e, {k for keys in EVENT_KEYS.values() for k in keys} | shape_keys, f"{f}.")  # typos
    own = set(EVENT_KEYS[kind]) | (shape_keys if kind == "obstacle" else set())
    article = "an" if kind == "obstacle" else "a"
    for key in e:
        if key not in own:
            r.fail(f"{f}.{key}", f"not a key of {article} {kind} event (its keys:"
                                 f" {', '.join(sorted(own))})")
    at = r.number(e.get("at"), f"{f}.at", 0.0, None, unit="s")
    if kind == "obstacle":
        shape = parse_obstacle(r, {k: v for k, v in e.items() if k in shape_keys}, f,
                               world.dim, f"event-{i + 1}")
        if not OBSTACLE_NAME.fullmatch(shape.name):
            r.fail(f"{f}.name", f"{shape.name!r} is not a usable obstacle name (letters,"
                                " digits, '.', '_', '-', starting with a letter; at most 40)")
        lo, hi = shape.aabb
        if np.any(lo < world.lo) or np.any(hi > world.hi):
            r.fail(f, f"obstacle {shape.name} {_fmt(lo)}-{_fmt(hi)} is not inside the map"
                      f" bounds {_fmt(world.lo)}-{_fmt(world.hi)}")
        velocity = None
        if "velocity" in e:
            velocity = np.array(r.point(e["velocity"], f"{f}.velocity", world.dim))
            if np.any(np.abs(velocity) > MAX_SPEED):
                r.fail(f"{f}.velocity", f"{_fmt(velocity)}: at most {MAX_SPEED:g} map units/s"
                                        " on each axis")
            velocity.setflags(write=False)
        until = None
        if "until" in e:
            until = r.number(e["until"], f"{f}.until", at, None, lo_open=True,
                             unit="s (after at)")
        return ObstacleEvent(at, shape.name, shape, velocity, until)
    vehicle = _vehicle(r, e.get("vehicle"), f"{f}.vehicle", world)
    if kind == "lost":
        how = e.get("how", "silent")
        if how not in LOST_HOW:
            r.fail(f"{f}.how", f"expected one of {', '.join(map(repr, LOST_HOW))}, got {how!r}")
        return LostEvent(at, vehicle, how)
    factor = r.number(e.get("factor"), f"{f}.factor", 0.0, 1.0, lo_open=True)
    return SlowEvent(at, vehicle, factor)


def _vehicle(r: _Reader, v, field: str, world: World) -> int:
    if v is None:
        r.fail(field, "missing")
    n = len(world.vehicles)
    if isinstance(v, bool) or not isinstance(v, int):
        r.fail(field, f"expected a vehicle id (an integer 1-{n}), got {v!r}")
    if not 1 <= v <= n:
        r.fail(field, f"vehicle {v} is not in map {world.name} (vehicles 1-{n})")
    return v
