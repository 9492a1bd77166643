"""What a flight achieved, from the telemetry: per vehicle whether it reached its goal, flight
time, flown against planned length, largest deviation from the planned trajectory, min
clearance to obstacles, fence breaches; and the min pairwise separation over the whole
flight. A fence breach makes the flight not OK. The plan given is the one flown: after a
re-plan in flight (gcs.replanning) a vehicle's planned track is the old one until the re-plan
and the new one after. A lost vehicle is reported lost (its track up to then still counts for
clearance and separation), not as one that missed its goal."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from gcs.flight_telemetry import Breach, Flight
from gcs.mission_build import MissionSet, lift
from geometry import ObstacleSet
from missions import World
from planner.checks import (
    Separation,
    min_separation,
    positions_at,
    separation_series,
)
from planner.plan import Plan

GOAL_TOLERANCE = 0.05  # [map units] a vehicle this close to its goal at the end reached it


def polyline_distance(p: np.ndarray, line: np.ndarray, chunk: int = 512) -> np.ndarray:
    """Distance of each point p (n, 3) to the polyline `line` (m, 3). Only the segments that
    can be nearer than the point's nearest vertex are measured: those starting within that
    distance plus the longest segment (a k-d tree of the vertices finds both)."""
    from scipy.spatial import cKDTree

    p, line = np.asarray(p, float), np.asarray(line, float)
    a, b = line[:-1], line[1:]
    ab = b - a
    den = np.maximum((ab * ab).sum(axis=1), 1e-18)
    tree = cKDTree(a)
    reach = float(np.sqrt(den.max()))
    out = np.empty(len(p))
    for s in range(0, len(p), chunk):
        q = p[s : s + chunk]
        near, _ = tree.query(q)
        segs = tree.query_ball_point(q, near + reach + 1e-9)
        counts = np.fromiter(map(len, segs), int, len(segs))
        j = np.concatenate(segs).astype(int)
        qq = np.repeat(q, counts, axis=0)
        u = np.clip(((qq - a[j]) * ab[j]).sum(axis=1) / den[j], 0.0, 1.0)
        d = np.linalg.norm(qq - (a[j] + u[:, None] * ab[j]), axis=1)
        out[s : s + chunk] = np.minimum.reduceat(d, np.r_[0, np.cumsum(counts)[:-1]])
    return out


@dataclass(frozen=True, kw_only=True)
class VehicleReport:
    id: int
    reached_goal: bool
    crashed: bool
    flight_time: float | None  # [s] from the synchronised start to the goal
    flown_length: float  # [map units]
    planned_length: float  # [map units] of the planned trajectory
    mission_length: float  # [map units] of the mission polyline
    max_deviation: float  # [map units] largest distance of a flown point from the trajectory
    max_timed_deviation: float  # [map units] ... from where the trajectory is at that time
    min_clearance: float  # [map units] to any obstacle, along the flown track
    final_error: float  # [map units] distance from the goal at the end
    breaches: tuple[Breach, ...] = ()  # fence breaches, t [s] from the synchronised start
    lost: bool = False  # fell silent or left its mission (gcs.replanning): not judged on its goal


@dataclass(kw_only=True, eq=False)
class FlightReport:
    vehicles: list[VehicleReport]
    separation: Separation  # flown, over every pair and instant
    required_separation: float
    radius: float
    t0: float  # [s] vehicle clock taken as the synchronised start (see `departure_clock`)
    aborted: bool = False
    timed_out: bool = False
    # time series for the recording: t relative to the synchronised start [s]
    tracks: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    clearance_series: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    separation_series: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def separated(self) -> bool:
        return self.separation.distance >= self.required_separation - 1e-9

    @property
    def ok(self) -> bool:
        return (not self.aborted and self.separated
                and all((v.reached_goal or v.lost) and not v.crashed
                        and v.min_clearance >= self.radius and not v.breaches
                        for v in self.vehicles))


def departure_clock(flight: Flight, missions: MissionSet) -> float | None:
    """The vehicles' clock at the synchronised start, from the telemetry: each vehicle leaves
    its start at constant speed after its delay, so its first sample away from the start
    dates the start exactly (the median over vehicles; None if nobody moved)."""
    est = []
    for vf, vm in zip(flight.vehicles, missions.missions):
        t, xyz = vf.track
        if len(t) < 2:
            continue
        d = np.linalg.norm(xyz - vm.points[0], axis=1)
        moved = np.flatnonzero(d > 1e-3)
        if not len(moved):
            continue
        k = moved[0]
        if np.linalg.norm(vm.points[1] - vm.points[0]) >= d[k]:  # still on the first leg
            est.append(t[k] - d[k] / vm.cruise_speed - vm.departure_delay)
    return float(np.median(est)) if est else None


def analyse(flight: Flight, missions: MissionSet, plan: Plan, world: World,
            events=()) -> FlightReport:
    """`world` is the map; the embedded 3D world is what was flown. Times are from the
    departure clock (see `departure_clock`) when the telemetry allows, else from `flight.t0`
    (the report's `t0`); `flight` is not changed. `events`: the scenario's obstacle events
    known to the gcs (missions.scenario.ObstacleEvent), whose clearance counts where each one
    was when the vehicle was there (on the flight clock, from `flight.t0`)."""
    w3 = world.embedded()
    obstacles = ObstacleSet(w3.obstacles)
    appeared = [_Appeared(e, world) for e in events]
    reports, tracks, clear = [], {}, {}
    planned = {v.id: v for v in plan.vehicles}
    t0 = departure_clock(flight, missions)
    if t0 is None or abs(t0 - flight.t0) >= 1.0:
        t0 = flight.t0
    for vf, vm in zip(flight.vehicles, missions.missions):
        clock, xyz = vf.track
        t = clock - t0
        tracks[vf.id] = (t, xyz)
        vp = planned[vf.id]
        goal = np.asarray(lift(w3, np.asarray([vp.goal]))[0])
        traj = lift(w3, vp.xyz)
        if len(xyz):
            dev = float(polyline_distance(xyz, traj).max()) if len(traj) > 1 else 0.0
            lag = float(np.linalg.norm(xyz - positions_at(t, vp.t, traj), axis=1).max())
            c = obstacles.point_clearances(xyz)
            for a in appeared:
                c = np.minimum(c, a.clearance(clock - flight.t0, xyz))
            min_c = obstacles.path_clearance(xyz, step=0.02)
            flown = float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())
            final = float(np.linalg.norm(xyz[-1] - goal))
        else:
            dev, lag, c, min_c, flown = np.inf, np.inf, np.zeros(0), np.inf, 0.0
            final = np.inf
        clear[vf.id] = (t, c)
        reached = vf.complete and final <= GOAL_TOLERANCE
        arrival = vf.goal_time
        if arrival is None and reached:  # MISSION_ITEM_REACHED lost: first sample at the goal
            near = np.flatnonzero(np.linalg.norm(xyz - goal, axis=1) <= GOAL_TOLERANCE / 5)
            arrival = float(t[near[0]] + t0) if len(near) else None
        reports.append(VehicleReport(
            id=vf.id, reached_goal=reached, crashed=vf.crashed,
            flight_time=(arrival - t0) if arrival is not None else None,
            flown_length=flown, planned_length=float(vp.length), mission_length=vm.length,
            max_deviation=dev, max_timed_deviation=lag,
            min_clearance=float(min(min_c, c.min() if len(c) else np.inf)),
            final_error=final, lost=vf.lost,
            breaches=tuple(replace(b, t=b.t - t0) for b in vf.breaches),
        ))
    usable = [(vid, tr) for vid, tr in tracks.items() if len(tr[0]) > 1]
    if len(usable) > 1:
        sep = min_separation([tr for _, tr in usable], ids=[vid for vid, _ in usable])
        ts, d = separation_series([tr for _, tr in usable], dt=0.05)
        # the exact closest approach too: between two samples 0.05 s apart a brief contact
        # would be missing from the series (and from the recording's violation markers)
        k = int(np.searchsorted(ts, max(sep.t, 0.0)))
        series = np.insert(ts, k, max(sep.t, 0.0)), np.insert(d, k, sep.distance)
    else:
        sep, series = Separation(distance=np.inf, t=0.0, i=0, j=0), None
    return FlightReport(
        vehicles=reports, separation=sep, required_separation=missions.required_separation,
        radius=missions.radius, t0=t0, aborted=flight.aborted, timed_out=flight.timed_out,
        tracks=tracks,
        clearance_series=clear, separation_series=series,
    )


class _Appeared:
    """A scenario obstacle in the flown (embedded) world: the clearance of positions xyz at
    flight times t to it where it was then (inf where it was not there)."""

    def __init__(self, e, world: World):
        self.e, self.shape = e, ObstacleSet([world.embed(e.shape)])
        v = np.zeros(world.dim) if e.velocity is None else np.asarray(e.velocity, float)
        self.velocity = np.r_[v, [0.0] * (3 - world.dim)]

    def clearance(self, t: np.ndarray, xyz: np.ndarray) -> np.ndarray:
        c = np.full(len(xyz), np.inf)
        until = np.inf if self.e.until is None else self.e.until
        k = np.flatnonzero((t >= self.e.at) & (t < until))
        # where the vehicle was relative to the shape as it appeared
        c[k] = self.shape.point_clearances(xyz[k] - np.outer(t[k] - self.e.at, self.velocity))
        return c


def format_table(r: FlightReport) -> str:
    head = (f"{'uav':>3} {'goal':>5} {'time s':>7} {'flown':>7} {'planned':>7} {'dev':>6}"
            f" {'dev@t':>6} {'clear':>6}")
    rows = [head, "-" * len(head)]
    for v in r.vehicles:
        goal = "CRASH" if v.crashed else ("yes" if v.reached_goal else
                                          ("LOST" if v.lost else "NO"))
        ft = f"{v.flight_time:7.2f}" if v.flight_time is not None else f"{'-':>7}"
        rows.append(f"{v.id:>3} {goal:>5} {ft} {v.flown_length:7.3f} {v.planned_length:7.3f}"
                    f" {v.max_deviation:6.3f} {v.max_timed_deviation:6.3f}"
                    f" {v.min_clearance:6.3f}")
    s = r.separation
    if np.isfinite(s.distance):
        rows.append(f"min pairwise separation flown {s.distance:.3f} (uav{s.i}-uav{s.j} at"
                    f" t={s.t:.1f} s; required {r.required_separation:g}):"
                    f" {'ok' if r.separated else 'VIOLATED'}")
    rows.append("map units; dev: largest distance from the planned trajectory, dev@t: from the"
                " planned position at that moment,")
    rows.append(f"clear: least distance to an obstacle (vehicle radius {r.radius:g})")
    rows += breach_lines(r)
    if r.aborted:
        rows.append("flight ABORTED by the operator: vehicles told to hold (LOITER)")
    if r.timed_out:
        rows.append("flight TIMED OUT: not every vehicle finished")
    return "\n".join(rows)


def breach_lines(r: FlightReport) -> list[str]:
    """One line per fence breach, in time order."""
    found = sorted(((b, v.id) for v in r.vehicles for b in v.breaches), key=lambda e: e[0].t)
    return [f"FENCE BREACH uav{vid} at t={b.t:.1f} s ({b.kind}): {b.text}" for b, vid in found]
