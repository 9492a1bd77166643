"""Clearance and separation over every instant of a flight, from the simulator's flight log
alone (the line formats: sim/flightlog.py), independent of the planner and its kernels: the
distances are geometry.ObstacleSet's exact ones (FCL), the separations closed-form.

The flown track of a vehicle is its log records (positions at the log rate and every event,
which the simulator logs at the exact moment and place: waypoints reached, crashes, mode
changes) joined by straight lines in time. The simulator flies exact polylines at constant
speed, so between two records the true track leaves that line only where an unlogged corner
lies between them, and by at most sqrt((v dt)^2 - d^2) / 2 for records dt apart and d apart
at a speed never above v (the semi-minor axis of the ellipse of the points reachable from one
record and the other in time): `FlightCheck.interpolation` is the largest such figure over the
flown records, with v the vehicle's fastest chord (or the `speed` given). Clearances are
sampled along the interpolated track (and along the track relative to a moving obstacle, in
its own frame) every `step` map units, so each is within interpolation + step / 2 of the
exact one; separations are the exact closest approach of the interpolated tracks, within
2 x interpolation.

A vehicle counts as flying from the record it is armed at to the record it is disarmed at
(landing, a crash). Clearance is measured while a vehicle flies (parked on its pad or landed
on an obstacle's top it touches what it stands on); separation while at least one of the
pair flies: a vehicle that has landed or crashed where others fly is still in their way.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from geometry import ObstacleSet
from geometry.shapes import Ball, Box, Convex, translated
from missions.loader import _Reader, parse_obstacle

STEP = 0.01  # [map units] clearance sampling along a track


@dataclass(frozen=True)
class Closest:
    """The least distance of `vehicle` to `other` (an obstacle's name, or a vehicle id) at
    log time `t` [s sim]: centre to obstacle surface, or centre to centre."""

    distance: float
    t: float
    vehicle: int
    other: str | int

    def __str__(self) -> str:
        other = f"vehicle {self.other}" if isinstance(self.other, int) else self.other
        return f"vehicle {self.vehicle}: {self.distance:.4f} from {other} at t={self.t:.2f} s"


@dataclass(frozen=True)
class Track:
    """One vehicle's log records in time order (equal times merged, the last kept)."""

    t: np.ndarray  # (n,) [s sim]
    xyz: np.ndarray  # (n, 3)
    armed: np.ndarray  # (n,) bool: the state from this record to the next
    events: tuple[tuple[float, str], ...] = ()

    def flying(self) -> np.ndarray:
        """(n - 1,) which segments are flown (armed at their start)."""
        return self.armed[:-1]


@dataclass(frozen=True)
class ScenarioObstacle:
    """A scenario obstacle as the log has it: `shape` where it was at `t_on` [s sim],
    moving at `velocity`, gone at `t_off`."""

    name: str
    shape: Box | Ball | Convex
    velocity: np.ndarray
    t_on: float
    t_off: float = np.inf

    def at(self, t: float):
        return translated(self.shape, self.velocity * (t - self.t_on))


@dataclass(frozen=True)
class FlightLog:
    tracks: dict[int, Track]
    obstacles: tuple[ScenarioObstacle, ...]
    clock: float | None  # [s sim] the flight clock's t = 0 (None: no scenario)
    samples: dict[str, list[tuple[float, dict]]] = field(default_factory=dict)  # logged shapes


@dataclass(frozen=True)
class FlightCheck:
    clearance: dict[int, Closest]  # to the map's obstacles, per flying vehicle
    scenario_clearance: dict[int, Closest]  # to the scenario's obstacles where they were
    pairs: dict[tuple[int, int], Closest]  # (i, j), i < j: each pair's closest (one flying)
    interpolation: float  # [map units] largest deviation the track interpolation may hide
    step: float  # [map units] clearance sampling step
    clock: float | None  # [s sim] the flight clock's t = 0

    @property
    def clearance_error(self) -> float:
        """[map units] how far a clearance here may be above the true one."""
        return self.interpolation + self.step / 2

    @property
    def separation_error(self) -> float:
        """[map units] how far a separation here may be above the true one."""
        return 2 * self.interpolation

    def separation(self, vehicles=None) -> Closest | None:
        """The closest pair (among `vehicles` only, if given); None: fewer than two flew."""
        keep = None if vehicles is None else set(vehicles)
        return min((c for (i, j), c in self.pairs.items()
                    if keep is None or (i in keep and j in keep)),
                   key=lambda c: c.distance, default=None)

    def violations(self, radius: float, separation: float, *, vehicles=None) -> list[str]:
        """One line per vehicle (of `vehicles`, default all) closer than `radius` to an
        obstacle, the map's or the scenario's, and one for the closest pair if nearer than
        `separation`. The figures are the interpolated tracks' (see `interpolation`)."""
        keep = None if vehicles is None else set(vehicles)
        out = [f"{c} (radius {radius:g})" for d in (self.clearance, self.scenario_clearance)
               for v, c in sorted(d.items()) if (keep is None or v in keep)
               and c.distance < radius]
        sep = self.separation(vehicles)
        if sep is not None and sep.distance < separation:
            out.append(f"{sep} (separation {separation:g})")
        return out


def shape_of(rec: dict, name: str = "", file: str = "flight log"):
    """A logged SHAPE (the map file's syntax, 3D) as a geometry shape, read by the map file's
    own obstacle parser."""
    return parse_obstacle(_Reader(file), rec, "shape", 3, name)


def read_flight_log(path: str | Path) -> FlightLog:
    recs = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    by_vehicle: dict[int, list[dict]] = {}
    appears: dict[str, dict] = {}
    gone: dict[str, float] = {}
    samples: dict[str, list[tuple[float, dict]]] = {}
    clock = None
    for r in recs:
        if "id" in r:
            by_vehicle.setdefault(r["id"], []).append(r)
            continue
        event = r.get("event", "")
        if event == "scenario clock starts":
            clock = r["t"]
        elif event.endswith(" appears"):
            appears[r["obstacle"]] = r
        elif event.endswith(" gone"):
            gone[r["obstacle"]] = r["t"]
        elif "obstacle" in r:
            samples.setdefault(r["obstacle"], []).append((r["t"], r["shape"]))
    tracks = {}
    for vid, rs in by_vehicle.items():
        rs.sort(key=lambda r: r["t"])  # stable: log order among equal times
        t = np.array([r["t"] for r in rs])
        last = np.r_[t[1:] != t[:-1], True]  # the last record of each time
        tracks[vid] = Track(t=t[last], xyz=np.array([r["xyz"] for r in rs], float)[last],
                            armed=np.array([r["armed"] for r in rs])[last],
                            events=tuple((r["t"], r["event"]) for r in rs if "event" in r))
    obstacles = tuple(
        ScenarioObstacle(name=name, shape=shape_of(r["shape"], name, str(path)), t_on=r["t"],
                         velocity=np.array(r.get("velocity", [0.0, 0.0, 0.0]), float),
                         t_off=gone.get(name, np.inf))
        for name, r in appears.items())
    return FlightLog(tracks=tracks, obstacles=obstacles, clock=clock, samples=samples)


def _interpolation(track: Track, speed: float | None) -> float:
    """The largest deviation of the true track from the interpolated one (module docstring)."""
    fly = track.flying()
    if not fly.any():
        return 0.0
    dt = np.diff(track.t)[fly]
    d = np.linalg.norm(np.diff(track.xyz, axis=0), axis=1)[fly]
    v = speed if speed is not None else float(np.max(d / np.maximum(dt, 1e-12)))
    return float(np.max(np.sqrt(np.maximum((v * dt) ** 2 - d**2, 0.0)) / 2))


def _flown(track: Track, lo: float = -np.inf, hi: float = np.inf):
    """The flown segments clipped to [lo, hi]: (t0, t1, p0, p1) arrays."""
    fly = track.flying()
    t0, t1 = track.t[:-1][fly], track.t[1:][fly]
    p0, p1 = track.xyz[:-1][fly], track.xyz[1:][fly]
    a, b = np.maximum(t0, lo), np.minimum(t1, hi)
    keep = b > a
    t0, t1, p0, p1, a, b = t0[keep], t1[keep], p0[keep], p1[keep], a[keep], b[keep]
    dur = (t1 - t0)[:, None]
    q0 = p0 + (p1 - p0) * ((a - t0)[:, None] / dur)
    q1 = p0 + (p1 - p0) * ((b - t0)[:, None] / dur)
    return a, b, q0, q1


def _samples(t0, t1, p0, p1, step: float):
    """Points every `step` (or closer) along each segment, both ends included, with times."""
    if len(t0) == 0:
        return np.empty(0), np.empty((0, 3))
    n = np.maximum(1, np.ceil(np.linalg.norm(p1 - p0, axis=1) / step)).astype(int)
    seg = np.repeat(np.arange(len(t0)), n + 1)
    first = np.r_[0, np.cumsum(n + 1)[:-1]]
    frac = (np.arange(seg.size) - first[seg]) / n[seg]
    return t0[seg] + frac * (t1 - t0)[seg], p0[seg] + frac[:, None] * (p1 - p0)[seg]


def _least(oset: ObstacleSet, pts: np.ndarray) -> tuple[float, int, int]:
    """(least signed distance, point index, obstacle index) over the points: exact distances
    in order of their lower bounds until the bound passes the best found."""
    if len(pts) == 0 or len(oset) == 0:
        return np.inf, -1, -1
    bound = oset.lower_bounds(pts)
    m = bound.shape[1]
    flat = bound.ravel()
    best, where = np.inf, (-1, -1)
    for k in np.argsort(flat, kind="stable"):
        if flat[k] >= best:
            break
        i, j = divmod(int(k), m)
        d = oset.distance(pts[i], j)
        if d < best:
            best, where = d, (i, j)
    return float(best), *where


def _separation(a: Track, b: Track) -> tuple[float, float]:
    """(least centre distance, when) of two interpolated tracks while one of them flies."""
    lo, hi = max(a.t[0], b.t[0]), min(a.t[-1], b.t[-1])
    if hi <= lo:
        return np.inf, np.nan
    grid = np.unique(np.r_[a.t[(a.t >= lo) & (a.t <= hi)], b.t[(b.t >= lo) & (b.t <= hi)],
                           lo, hi])
    mid = (grid[:-1] + grid[1:]) / 2
    either = a.armed[np.searchsorted(a.t, mid, "right") - 1] \
        | b.armed[np.searchsorted(b.t, mid, "right") - 1]
    if not either.any():
        return np.inf, np.nan

    def at(tr: Track, t):
        return np.stack([np.interp(t, tr.t, tr.xyz[:, k]) for k in range(3)], axis=1)

    d = at(a, grid) - at(b, grid)
    d0, dd = d[:-1][either], np.diff(d, axis=0)[either]
    t0, dur = grid[:-1][either], np.diff(grid)[either]
    s = np.clip(-(d0 * dd).sum(1) / np.maximum((dd * dd).sum(1), 1e-300), 0.0, 1.0)
    dist = np.linalg.norm(d0 + s[:, None] * dd, axis=1)
    k = int(np.argmin(dist))
    return float(dist[k]), float(t0[k] + s[k] * dur[k])


def check_flight(log: str | Path | FlightLog, world, *, speed: float | None = None,
                 step: float = STEP) -> FlightCheck:
    """Clearance of each flying vehicle to `world`'s obstacles (missions.World, embedded for
    a 2D map) and to the scenario's obstacles where they were, and the least separation of
    every pair while one of them flies, over every instant of the tracks (module docstring).
    `speed` [map units/s]: the vehicles' top speed (default: each one's fastest chord)."""
    flog = log if isinstance(log, FlightLog) else read_flight_log(log)
    world = world.embedded()
    static = ObstacleSet(world.obstacles)
    names = [o.name or f"obstacle {k + 1}" for k, o in enumerate(world.obstacles)]
    moving = [(o, ObstacleSet([o.shape])) for o in flog.obstacles]
    clearance, scen, interp = {}, {}, 0.0
    for vid, tr in sorted(flog.tracks.items()):
        if not tr.flying().any():
            continue
        interp = max(interp, _interpolation(tr, speed))
        ts, pts = _samples(*_flown(tr), step)
        d, i, j = _least(static, pts)
        if j >= 0:
            clearance[vid] = Closest(d, float(ts[i]), vid, names[j])
        best = None
        for o, oset in moving:  # in the obstacle's frame: its base shape, the track moved back
            a, b, q0, q1 = _flown(tr, o.t_on, o.t_off)
            q0 = q0 - o.velocity * (a - o.t_on)[:, None]
            q1 = q1 - o.velocity * (b - o.t_on)[:, None]
            ts, pts = _samples(a, b, q0, q1, step)
            d, i, _ = _least(oset, pts)
            if i >= 0 and (best is None or d < best.distance):
                best = Closest(d, float(ts[i]), vid, o.name)
        if best is not None:
            scen[vid] = best
    pairs = {}
    ids = sorted(flog.tracks)
    for x, i in enumerate(ids):
        for j in ids[x + 1:]:
            d, t = _separation(flog.tracks[i], flog.tracks[j])
            if np.isfinite(d):
                pairs[(i, j)] = Closest(d, t, i, j)
    return FlightCheck(clearance=clearance, scenario_clearance=scen, pairs=pairs,
                       interpolation=interp, step=step, clock=flog.clock)
