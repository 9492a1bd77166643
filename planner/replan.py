"""Re-planning in flight (issue 16): which vehicles' remaining planned tracks a change of the
world makes unsafe (`assess`), and new tracks for them from where they are and when
(`replan`), in space-time against everyone still flying and the moving obstacles.

The flight clock: t = 0 is the synchronised mission start, as in every plan's tracks. A
re-planned vehicle holds at positions[id] from `now` until `resume_at` (or a little later, if
leaving then would conflict), then flies to its goal; its track is on the same clock.

Hazards, and how each is avoided (planning) and checked (independently of the kernels):
  static   geometry shapes added to the world (a pop-up obstacle): the re-planning world's
           obstacles; checked with FCL (geometry.ObstacleSet) from `now` on.
  moving   MovingObstacle, a shape moving at constant velocity (its bounding ball): a row of
           the optimizer's traffic grid at the ball's centre asking for the ball's radius
           plus the vehicle radius (kernels.TrafficGrid.extra), so it is dodged in space-time
           and not by blocking its whole swept path; checked by the exact closest approach of
           each track to the centre on the common clock (both piecewise linear).
  gone     a lost vehicle may be anywhere on the vertical segment from its last position down
           to where it lands (geometry.support_height): every other vehicle keeps the
           separation from that segment (its column). Planned as traffic rows along the
           column, checked by the distance of each track to the segment. Its old track is
           dropped.
Separation between vehicles: the exact closest approach from `now` on (checks.min_separation).

The re-planning itself is the team planner's (multi._Planner): a copy of the world whose
vehicles start where the re-planned ones are and whose obstacles include the static hazards,
one vehicle after another against the others' tracks; departure delay = resume_at gives the
hold. A vehicle held on or just inside the obstacles as the optimizer grows them (one held
where its route passed an obstacle at the radius, or rounded a grown box's edge) is planned
from its way out (multi's `ways_out`); one held within the radius (it drifted nearer) may
only get away: no nearer than it starts until it is beyond the radius (`_gets_away`).
"""

from __future__ import annotations

import copy
import hashlib
import math
import time
from collections import namedtuple
from dataclasses import dataclass, field, replace
from types import SimpleNamespace

import numpy as np

from geometry import Ball, Box, Obstacle, ObstacleSet, densify, pack, support_height
from missions import Vehicle, World

from . import grid, kernels
from .checks import Separation, min_separation, positions_at
from .multi import (
    DELAYS,
    DETOUR_TOLERANCE,
    MAX_TRAFFIC_DT,
    SEPARATION_MARGIN,
    Progress,
    Settings,
    _Planner,
    _priority,
    _Sampled,
    explain,
)
from .plan import CostBreakdown, Plan, VehiclePlan
from .problem import ObstacleArrays, Traffic

CHECK_STEP = 0.02  # [map units] spacing of the track points checked against shapes and columns
COLUMN_STEP = 0.4  # [separations] spacing of the traffic rows that stand for a lost vehicle's column
ESCAPE_SLACK = 0.02  # [map units] see _Scene.conflict (a lost vehicle's column)
MAX_PLANS = 2  # times one vehicle is re-planned in one call (again if it conflicts after the first)


@dataclass(frozen=True, eq=False)
class MovingObstacle:
    """A shape (geometry Box / Ball / Convex) moving at constant velocity [map units/s]:
    where it is at time t is the shape translated by velocity * (t - t0), for t0 <= t < until."""

    shape: Obstacle
    velocity: np.ndarray
    t0: float
    until: float = math.inf

    def __post_init__(self):
        object.__setattr__(self, "velocity", np.asarray(self.velocity, float))

    @property
    def ball(self) -> tuple[np.ndarray, float]:
        """(centre at t0, radius) of the shape's bounding ball."""
        s = self.shape
        if isinstance(s, Ball):
            return np.asarray(s.center, float), float(s.radius)
        lo, hi = s.aabb
        c = (np.asarray(lo, float) + np.asarray(hi, float)) / 2
        if isinstance(s, Box):
            return c, float(np.linalg.norm(np.asarray(hi) - c))
        return c, float(np.linalg.norm(np.asarray(s.vertices) - c, axis=1).max())

    def centre(self, t) -> np.ndarray:
        """The bounding ball's centre at times t: shape (..., dim)."""
        c, _ = self.ball
        return c + np.multiply.outer(np.asarray(t, float) - self.t0, self.velocity)


@dataclass(frozen=True)
class Hazards:
    """static: shapes added to the world (pop-up obstacles); moving: MovingObstacle. A lost
    vehicle's column comes from replan's and assess's `gone`, not from here."""

    static: tuple = ()
    moving: tuple = ()


@dataclass(frozen=True)
class Conflict:
    """Vehicle `vehicle`'s remaining track is unsafe: `cause` (one line) from time `t` [s]."""

    vehicle: int
    cause: str
    t: float


@dataclass
class Replanned:
    """plan: every vehicle still flying (untouched ones keep their VehiclePlan); replanned:
    the ids given new tracks (beyond replan_ids when the set grew); ok: every track is clear
    and separated from `now` on; failures: id -> one line for each vehicle that has no safe
    re-plan (it holds at its position) or is still in conflict."""

    plan: Plan
    replanned: tuple[int, ...]
    ok: bool
    failures: dict[int, str] = field(default_factory=dict)
    planning_time: float = 0.0  # [s] wall clock


_Track = namedtuple("_Track", "id track")  # what _Planner.closest reads of a vehicle


def _name(shape, k: int) -> str:
    return shape.name or f"hazard-{k + 1}"


def _from(track, lo: float, hi: float = math.inf) -> tuple[np.ndarray, np.ndarray] | None:
    """The part of a timed track between times lo and hi (positions interpolated at both
    ends; held before and after, as every track: a finite hi past the track's end is the
    vehicle waiting at its goal until then), or None if hi <= lo."""
    t, xyz = track
    if not hi > lo:
        return None
    hi_t = hi if math.isfinite(hi) else max(float(t[-1]), lo)
    inner = (t > lo) & (t < hi_t)
    ts = np.r_[lo, t[inner], hi_t] if hi_t > lo else np.array([lo, lo + 1e-9])
    return ts, positions_at(ts, t, xyz)


def _dense(track, step: float = CHECK_STEP) -> tuple[np.ndarray, np.ndarray]:
    """The track's positions at most `step` apart, with their times."""
    t, xyz = track
    pts = densify(xyz, step)
    s_track = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xyz, axis=0), axis=1))]
    s_pts = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
    return np.interp(s_pts, s_track, t), pts


def _held(vid: int, p: np.ndarray, goal, now: float, failure: str | None = None) -> VehiclePlan:
    """A vehicle holding at p from `now` on."""
    p = np.asarray(p, float)
    return VehiclePlan(
        id=vid, start=tuple(float(c) for c in p), goal=tuple(goal), waypoints=np.stack([p, p]),
        t=np.array([now, now + 1.0]), xyz=np.stack([p, p]), departure_delay=now,
        cost=CostBreakdown(total=0.0, fuel=0.0, divergence=0.0, gap=0.0), length=0.0,
        turning_points=0, clearance=math.inf, collision_free=failure is None, failure=failure)


class _Scene:
    """What remaining tracks are checked against from `now` on, with no optimizer code: the
    static hazards (FCL), the moving obstacles (exact closest approach of their bounding
    ball's centre), the lost vehicles' columns (distance to the vertical segment) and the
    other vehicles (exact closest approach, checks.min_separation)."""

    def __init__(self, world: World, plan: Plan, now: float, hazards: Hazards, gone, positions,
                 speed: float, moving_margin: float = 0.0):
        self.world, self.now, self.radius = world, float(now), world.radius
        self.moving_margin = moving_margin  # kept beyond the radius from moving obstacles
        self.sep, self.speed = plan.separation, speed  # speed: of the fastest vehicle
        self.static = tuple(hazards.static)
        self.static_set = ObstacleSet(self.static) if self.static else None
        self.moving = tuple(hazards.moving)
        by_id = {v.id: v for v in plan.vehicles}
        self.columns = []  # (vehicle id, bottom, top)
        for vid in sorted(gone):
            if positions is not None and vid in positions:
                p = np.asarray(positions[vid], float)
            elif vid in by_id:
                p = positions_at(np.array([now]), *by_id[vid].track)[0]
            else:
                raise ValueError(f"lost vehicle {vid}: not in the plan and no position given")
            bottom = p.copy()
            if world.dim == 3:
                bottom[2] = min(p[2], support_height(world.obstacles, p[:2], world.radius,
                                                    ceiling=p[2], floor=world.lo[2]))
            self.columns.append((vid, bottom, p))
        self.sampled = _Sampled(MAX_TRAFFIC_DT)  # tracks from now on, times from now
        self._rest: dict[int, tuple] = {}

    def rest(self, vp: VehiclePlan) -> tuple:
        """(vp's track from now on, the same with times counted from now), cached."""
        got = self._rest.get(id(vp))
        if got is None or got[0] is not vp:
            t, xyz = _from(vp.track, self.now)
            got = self._rest[id(vp)] = (vp, (t, xyz), (t - self.now, xyz))
        return got[1], got[2]

    def conflict(self, vp: VehiclePlan, until: float) -> Conflict | None:
        """The earliest hazard vp's track meets from now on (moving obstacles are followed
        until `until`, when every vehicle has arrived), or None."""
        (t, xyz), _ = self.rest(vp)
        lo, hi = xyz.min(axis=0), xyz.max(axis=0)

        def near(a, b, margin):  # the track's bounding box comes within margin of [a, b]
            return np.all(lo - margin <= b) and np.all(a <= hi + margin)

        found: list[Conflict] = []
        dense = None
        if self.static_set is not None and any(near(*o.aabb, self.radius) for o in self.static):
            dense = _dense((t, xyz))
            bounds = self.static_set.lower_bounds(dense[1])
            for i in np.flatnonzero(bounds.min(axis=1) < self.radius):
                d, k = self.static_set.point_clearance(dense[1][i])
                if d < self.radius:
                    found.append(Conflict(vp.id, f"crosses obstacle {_name(self.static[k], k)} at"
                                                 f" t={dense[0][i]:.1f} s", float(dense[0][i])))
                    break
        for lost, bottom, top in self.columns:
            if not near(bottom, top, self.sep):
                continue
            dense = dense or _dense((t, xyz))
            d = self.column_axis(dense[1], bottom, top)
            # a vehicle already nearer than the separation when the loss is known (it was
            # passing) can only get away: it must come no nearer than it is now (but for
            # ESCAPE_SLACK: a smooth track turning away may first close in by a little)
            bad = np.flatnonzero((d < self.sep - 1e-9) & (d < d[0] - ESCAPE_SLACK))
            if len(bad):
                k = int(np.argmin(d))
                found.append(Conflict(vp.id, f"comes {d[k]:.2f} from lost vehicle {lost}'s column"
                                             f" (where it comes down) at t={dense[0][k]:.1f} s",
                                      float(dense[0][bad[0]])))
        for k, m in enumerate(self.moving):
            c = self.moving_approach(m, (t, xyz), until)
            if c is not None and c[0] < m.ball[1] + self.radius + self.moving_margin - 1e-9:
                name, gap = _name(m.shape, k), c[0] - m.ball[1]
                found.append(Conflict(vp.id, (f"passes through moving obstacle {name}" if gap < 0
                                              else f"comes {gap:.2f} from moving obstacle {name}")
                                      + f" at t={c[1]:.1f} s", c[1]))
        return min(found, key=lambda c: c.t, default=None)

    @staticmethod
    def column_axis(pts: np.ndarray, bottom: np.ndarray, top: np.ndarray) -> np.ndarray:
        """Distance of points (n, dim) to a lost vehicle's column: the vertical segment
        bottom-top (a point in 2D)."""
        near = np.broadcast_to(top, pts.shape).copy()
        if len(top) == 3:
            near[:, 2] = np.clip(pts[:, 2], bottom[2], top[2])
        return np.linalg.norm(pts - near, axis=1)

    def moving_approach(self, m: MovingObstacle, track, until: float) -> tuple[float, float] | None:
        """(distance, t): the closest the track comes to the obstacle's bounding-ball centre
        while it is there, from now on: both move linearly between the track's sample times,
        so checks.min_separation's closed form per interval is exact."""
        lo, hi = max(self.now, m.t0), min(m.until, until)
        mine = _from(track, lo, hi)
        if mine is None:
            return None
        ends = np.array([lo, mine[0][-1]])
        s = min_separation([mine, (ends, m.centre(ends))])
        return s.distance, s.t

    def closest(self, vp: VehiclePlan, others) -> Separation | None:
        """vp's closest approach to any of `others` from now on if below the separation
        (exact, checks.min_separation), else None. A pair whose distance every dt on the
        sampled grid, less speed * dt (the most two vehicles close in towards the nearest
        sample), keeps the separation is decided by that bound alone."""
        if not others:
            return None
        (mine, mine0), rest = self.rest(vp), [self.rest(o) for o in others]
        dt = self.sampled.dt
        n = int(np.ceil(max(float(r[1][0][-1]) for r in [(mine, mine0), *rest]) / dt)) + 2
        pos = np.stack([self.sampled(r[1], n) for r in rest])
        bound = np.linalg.norm(pos - self.sampled(mine0, n), axis=-1).min(axis=1) - self.speed * dt
        close = np.flatnonzero(bound < self.sep)
        if not len(close):
            return None
        s = min_separation([rest[k][0] for k in close] + [mine],
                           ids=[others[k].id for k in close] + [vp.id], only=len(close))
        return s if s.distance < self.sep - 1e-9 else None

    def plan_closest(self, vehicles) -> Separation:
        """The closest approach of any two vehicles from now on: multi._Planner.closest (the
        same sampled bound per pair, exact where it cannot decide) on the tracks from now."""
        tracks = [_Track(v.id, self.rest(v)[1]) for v in vehicles]
        clock = SimpleNamespace(sampled=self.sampled, settings=Settings(cruise_speed=self.speed))
        s = _Planner.closest(clock, tracks)
        return replace(s, t=s.t + self.now)


class _Replanner(_Planner):
    """multi._Planner on the flight clock: the traffic it plans against is valid from `now`
    on only, the re-planned vehicles not planned yet hold at their positions until resume_at
    (and a moment after), lost vehicles' columns are rows of constant positions, moving
    obstacles are rows at their bounding balls' centres asking for more clearance. `old`:
    each vehicle's planned positions from now on (its seed, where still clear)."""

    def __init__(self, world: World, settings: Settings, sep: float, scene: _Scene,
                 resume_at: float, old: dict[int, np.ndarray]):
        self.scene, self.resume_at, self.base, self.old = scene, resume_at, settings, old
        super().__init__(world, settings, sep)
        slack = sep * (SEPARATION_MARGIN - 1)
        # a pair closes in by at most (its two speeds) * dt between samples, half of it to the
        # nearest sample: dt keeps that inside the planning margin (as multi._traffic)
        fastest = max([scene.speed] + [float(np.linalg.norm(m.velocity)) for m in scene.moving])
        self.sampled = _Sampled(min(MAX_TRAFFIC_DT, 2 * slack / (scene.speed + fastest)))
        step = COLUMN_STEP * sep
        self.column_rows = []
        for _, bottom, top in scene.columns:
            n = 1 if len(top) == 2 else max(1, int(np.ceil((top[2] - bottom[2]) / step))) + 1
            self.column_rows += list(np.linspace(bottom, top, n)) if n > 1 else [top]

    def seed_paths(self, vehicles) -> list[np.ndarray | None]:
        """Each vehicle's old route from where it is, pulled taut and shortened, where that is
        still clear of every obstacle (after events that add none: moving obstacles, lost or
        slowed vehicles); else a path in the unchanged world's seed graph (cached since it
        was planned) without the cells the pop-up shapes reach; else, where that finds none
        (a passage the graph was not refined for), multi's seed search in the changed world."""
        r = self.world.radius
        obstacles = ObstacleArrays(self.world, r)
        graph = None
        seeds = []
        for v in vehicles:
            route = np.vstack([v.start, self.old[v.id]])
            if not grid.visible(obstacles, route[:-1], route[1:]).all():
                if graph is None:
                    graph = _without(seed_graph(self.scene.world), self.scene.static, r)
                route = graph.path(v.start, v.goal, obstacles)
            seeds.append(None if route is None else
                         grid.shorten(grid.taut(route, obstacles), obstacles))
        missing = [v for v, p in zip(vehicles, seeds) if p is None]
        if missing:
            found = iter(super().seed_paths(missing))
            seeds = [p if p is not None else next(found) for p in seeds]
        return seeds

    def plan_at(self, idx: int, speed: float, rng, tracks, pending, delay: float):
        """plan_one at this vehicle's own cruise speed."""
        self.settings = replace(self.base, cruise_speed=speed)
        try:
            return self.plan_one(idx, rng, tracks, pending, delay)
        finally:
            self.settings = self.base

    def traffic(self, tracks, pending, horizon: float) -> Traffic | None:
        dt, now = self.sampled.dt, self.scene.now
        grid_t = np.arange(0.0, horizon + dt, dt)
        live = grid_t >= now - 1e-9
        pos, mask, extra = [], [], []

        def row(p, valid, more=0.0):
            pos.append(np.broadcast_to(p, (len(grid_t), self.world.dim)))
            mask.append(valid)
            extra.append(more)

        for track in tracks:
            row(self.sampled(track, len(grid_t)), live)
        leave = self.resume_at + 2.0 * self.sep / self.base.cruise_speed
        for p in pending:
            row(np.asarray(p, float), live & (grid_t <= leave))
        for p in self.column_rows:
            row(p, live)
        for m in self.scene.moving:
            row(m.centre(grid_t), live & (grid_t >= m.t0) & (grid_t < m.until),
                m.ball[1] + self.world.radius + self.scene.moving_margin - self.sep)
        if not pos:
            return None
        return Traffic(dt=dt, pos=np.stack(pos), mask=np.stack(mask), extra=np.array(extra))


_GRAPHS: dict[bytes, grid.AdaptiveGraph] = {}  # seed graphs of planned worlds, by content
KEEP_GRAPHS = 4


def seed_graph(world: World) -> grid.AdaptiveGraph:
    """The seed graph of the world as planned (grid.adaptive_graph: cached since planning for
    this very World object), kept here by the world's content: a world sent to a planning
    process is a copy that grid's cache does not know. Call it before forking a planning
    process: the process inherits the graph, and its first re-plan needs no build."""
    h = hashlib.sha1(np.r_[world.lo, world.hi, world.radius].tobytes())
    for v in world.vehicles:
        h.update(np.asarray([*v.start, *v.goal], float).tobytes())
    for o in world.obstacles:
        h.update(o.kind.encode())
        for a in (o.lo, o.hi) if isinstance(o, Box) else (o.center, [o.radius]) \
                if isinstance(o, Ball) else (o.vertices,):
            h.update(np.asarray(a, float).tobytes())
    key = h.digest()
    if key not in _GRAPHS:
        _GRAPHS[key] = grid.adaptive_graph(world, world.radius)
        while len(_GRAPHS) > KEEP_GRAPHS:
            _GRAPHS.pop(next(iter(_GRAPHS)))
    return _GRAPHS[key]


def _without(graph: grid.AdaptiveGraph, shapes, radius: float) -> grid.AdaptiveGraph:
    """The seed graph with every node whose cell the shapes grown by `radius` may reach cut
    off (its edges infinitely long): its nodes stay cells wholly outside every grown
    obstacle, so its paths stay clear, but it is not refined around the shapes."""
    if not shapes:
        return graph
    dim = graph.xyz.shape[1]
    circum = np.repeat([graph.h0 / 2**level * np.sqrt(dim) / 2 for level in range(len(graph.cells))],
                       [len(c) for c in graph.cells])
    cut = (pack(shapes, dim, radius).lower_bounds(graph.xyz) < circum[:, None]).any(axis=1)
    edge_from = np.repeat(np.arange(graph.nodes), np.diff(graph.indptr))
    out = copy.copy(graph)
    out.weights = np.where(cut[edge_from] | cut[graph.indices], np.inf, graph.weights)
    return out


def hazards_of(events, now: float) -> Hazards:
    """The hazards of obstacle events (missions.scenario.ObstacleEvent) known at `now`: those
    there at now (appeared, not gone); a moving one as a MovingObstacle (until its `until`), a
    static one as a shape added to the world (for good: one that goes later is still kept off)."""
    static, moving = [], []
    for e in events:
        if not e.present(now):
            continue
        if e.moving:
            moving.append(MovingObstacle(e.shape, e.velocity, e.at,
                                         math.inf if e.until is None else e.until))
        else:
            static.append(e.shape)
    return Hazards(static=tuple(static), moving=tuple(moving))


def _tracks_end(vehicles) -> float:
    return max((float(v.t[-1]) for v in vehicles), default=0.0)


def planning_world(world: World, plan: Plan) -> World:
    """The world re-planned in: the map with the radius the plan was made with (a point-vehicle
    map, radius 0, is planned and flown with a clearance: gcs.cmd_plan.make_plan)."""
    return world if plan.radius <= world.radius else replace(world, radius=plan.radius)


def assess(world: World, plan: Plan, *, now: float, hazards: Hazards, gone=frozenset(),
           positions: dict | None = None, moving_margin: float = 0.0) -> list[Conflict]:
    """Which still-flying vehicles' remaining planned tracks (t >= now) are no longer safe:
    through a static hazard, within its radius (plus the vehicle's) of a moving obstacle when
    they would be there, not separated from a lost vehicle's column (`positions[id]` of the
    lost, else its planned position at now). `moving_margin` [map units]: kept from moving
    obstacles beyond the radius (the vehicles' timing deviation). One Conflict per vehicle
    (the earliest cause), in the plan's order."""
    world = planning_world(world, plan)
    scene = _Scene(world, plan, now, hazards, gone, positions, plan.cruise_speed, moving_margin)
    flying = [v for v in plan.vehicles if v.id not in gone]
    until = max(_tracks_end(flying), now)
    return [c for v in flying if (c := scene.conflict(v, until)) is not None]


def replan(world: World, plan: Plan, *, now: float, resume_at: float, positions: dict,
           replan_ids, hazards: Hazards, gone=frozenset(), speeds: dict | None = None,
           seed: int = 0, progress: Progress | None = None,
           moving_margin: float = 0.0) -> Replanned:
    """New tracks for the vehicles `replan_ids` and those assess finds unsafe: each from
    positions[id] (its planned position at now if not given), holding there from now until
    resume_at, then at speeds[id] (default: the plan's cruise speed) to its goal. A vehicle
    with no safe re-plan holds where it is; an untouched vehicle whose track conflicts with a
    held one is re-planned too (held at its position from now), and the held one tried once
    more. Lost vehicles (`gone`) are dropped. Moving obstacles are kept `moving_margin`
    farther off than the radius (as assess). The plan's min_separation is from now on. See
    the module docstring."""
    t_start = time.perf_counter()
    world = planning_world(world, plan)
    if resume_at < now:
        raise ValueError(f"resume_at {resume_at:g} s is before now {now:g} s")
    gone, speeds = frozenset(gone), dict(speeds or {})
    by_id = {v.id: v for v in plan.vehicles}
    unknown = sorted(set(replan_ids) - set(by_id))
    if unknown:
        raise ValueError(f"vehicle {unknown[0]} is not in the plan")
    if not kernels.loaded():
        if progress:
            progress("loading the compiled planner")
        kernels.load()
    top_speed = max([plan.cruise_speed] + list(speeds.values()))
    scene = _Scene(world, plan, now, hazards, gone, positions, top_speed, moving_margin)
    current = {v.id: v for v in plan.vehicles if v.id not in gone}  # every track as it stands
    until = max(_tracks_end(current.values()), now)

    def where(vid: int) -> np.ndarray:
        if positions is not None and vid in positions:
            return np.asarray(positions[vid], float)
        return positions_at(np.array([now]), *by_id[vid].track)[0]

    unsafe = {v.id for v in current.values() if scene.conflict(v, until)}
    planned: dict[int, int] = {}  # id -> times planned
    failures: dict[int, str] = {}
    queue = sorted((set(replan_ids) - gone) | unsafe)
    while queue:
        planner = _replanner(world, scene, queue, where, by_id, plan, resume_at)
        order = [planner.world.vehicles[i].id for i in _priority(planner.world)]
        for n, vid in enumerate(order):
            planned[vid] = planned.get(vid, 0) + 1
            others = [current[o] for o in current if o != vid and o not in order[n:]]
            vp, why = _plan_vehicle(planner, queue.index(vid), speeds.get(vid, plan.cruise_speed),
                                    seed, others, [where(o) for o in order[n + 1:]], resume_at,
                                    until)
            if vp is None:
                failures[vid] = f"no safe re-plan ({why}); it holds at {_fmt(where(vid))}"
                vp = _held(vid, where(vid), by_id[vid].goal, now, failures[vid])
            else:
                failures.pop(vid, None)
            current[vid] = vp
            until = max(until, float(vp.t[-1]))
            if progress:
                progress(f"vehicle {vid}: " + ("holds (no safe re-plan)" if vid in failures else
                                                f"re-planned, length {vp.length:.2f}, leaves at"
                                                f" t={vp.departure_delay:.1f} s"))
        queue = _grown(scene, current, planned, failures)
    vehicles = [current[v.id] for v in plan.vehicles if v.id not in gone]
    failures.update(_verify(world, scene, vehicles, planned, failures, until))
    sep = scene.plan_closest(vehicles)
    out = replace(plan, vehicles=vehicles, min_separation=sep.distance,
                  min_separation_at=(sep.t, sep.i, sep.j))
    out.planning_time = time.perf_counter() - t_start
    return Replanned(plan=out, replanned=tuple(sorted(planned)), ok=not failures,
                     failures=failures, planning_time=out.planning_time)


def _gets_away(obstacles: ObstacleSet, xyz: np.ndarray, radius: float) -> bool:
    """Does a track from within the radius of an obstacle (a vehicle held where it drifted
    nearer) only get away: no nearer than it starts until it is beyond the radius, and beyond
    it from then on (every CHECK_STEP, FCL)? (tracks from a way out, multi.ways_out, do.)"""
    c = obstacles.point_clearances(densify(xyz, CHECK_STEP))
    out = int(np.argmax(c >= radius - 1e-9)) if c.max() >= radius - 1e-9 else len(c)
    return bool(c[0] > 0 and np.all(c[:out] >= c[0] - 1e-9) and np.all(c[out:] >= radius - 1e-9))


def _fmt(p) -> str:
    return "(" + ", ".join(f"{c:.2f}" for c in p) + ")"


def _replanner(world: World, scene: _Scene, ids, where, by_id, plan: Plan,
               resume_at: float) -> _Replanner:
    """The planner of the vehicles `ids` in a copy of the world where they start where they
    are and the static hazards are obstacles."""
    vehicles = tuple(Vehicle(id=i, start=tuple(float(c) for c in where(i)), goal=by_id[i].goal)
                     for i in ids)
    sub = replace(world, obstacles=tuple(world.obstacles) + scene.static, vehicles=vehicles)
    old = {i: scene.rest(by_id[i])[0][1] for i in ids}
    return _Replanner(sub, Settings(cruise_speed=plan.cruise_speed), plan.separation, scene,
                      resume_at, old)


def _plan_vehicle(planner: _Replanner, idx: int, speed: float, seed: int, others, pending,
                  resume_at: float, until: float) -> tuple[VehiclePlan | None, str]:
    """Plan one vehicle leaving at resume_at, or later (multi.DELAYS after it) when that is
    not safe or costs a detour: of the candidates clear of every hazard and separated from
    the others, the one that arrives first wins (a vehicle re-planned in flight hovers while
    it waits: a later departure must pay for itself in a shorter route, not only be shorter
    as in multi's deconfliction before take-off). Returns (plan, "") or (None, why not)."""
    v = planner.world.vehicles[idx]
    scene, start, goal = planner.scene, planner.start(idx), planner.goal(idx)
    if np.linalg.norm(start - goal) < 1e-6:  # arrived: it can only stay
        vp = _held(v.id, start, tuple(goal), scene.now)
        c = _check(scene, vp, others, until)
        return (vp, "") if c is None else (None, f"at its goal, {c.cause}")
    if scene.static_set is not None:  # a pop-up on top of it or of its goal: nothing to plan
        for whose, p in (("it is", start), ("its goal is", goal)):
            d, k = scene.static_set.point_clearance(p)
            if d < scene.radius:
                return None, (f"{whose} {'inside' if d <= 0 else 'within its radius of'} obstacle"
                              f" {_name(scene.static[k], k)}")
    rng = np.random.default_rng([seed, v.id])
    best, why = None, ""
    for extra in (0.0, *DELAYS):
        vp, unconstrained = planner.plan_at(idx, speed, rng, [o.track for o in others], pending,
                                            resume_at + extra)
        if not vp.collision_free:  # blocked by obstacles: no delay helps
            if best is None:
                tmp = Plan(map="", map_source="", algorithm="hssa", seed=seed, cruise_speed=speed,
                           radius=planner.world.radius, separation=planner.sep, vehicles=[vp])
                explain(planner.world, tmp, [planner.seeds[idx]], narrowest=False)
                why = vp.failure or "no collision-free route"
            break
        vp = _on_clock(vp, scene.now)
        c = _check(scene, vp, others, max(until, float(vp.t[-1])))
        if c is None and (best is None or vp.t[-1] < best.t[-1]):
            best = vp
        if best is not None and (best.length <= unconstrained * (1 + DETOUR_TOLERANCE) or
                                 _next_delay(extra) + unconstrained / speed
                                 >= best.t[-1] - resume_at):
            break  # no later departure can arrive earlier
        if c is not None:
            why = c.cause
            if c.t <= resume_at:  # while it holds: leaving later cannot help
                break
    return best, why


def _next_delay(extra: float) -> float:
    later = [d for d in DELAYS if d > extra]
    return later[0] if later else math.inf


def _on_clock(vp: VehiclePlan, now: float) -> VehiclePlan:
    """plan_one's track waits at its start from t = 0: from `now` instead."""
    t, xyz = vp.t, vp.xyz
    if len(t) > 1 and t[0] < now:
        if t[1] > now:
            t = np.r_[now, t[1:]]
        else:  # leaves at now: no wait
            t, xyz = t[1:], xyz[1:]
    vp.t, vp.xyz = t, xyz
    return vp


def _check(scene: _Scene, vp: VehiclePlan, others, until: float) -> Conflict | None:
    """vp's first conflict from now on: a hazard (the earliest), else the closest approach
    to another vehicle if below the separation."""
    c = scene.conflict(vp, until)
    if c is not None:
        return c
    s = scene.closest(vp, others)
    if s is None:
        return None
    other = s.i if s.j == vp.id else s.j
    return Conflict(vp.id, f"{s.distance:.2f} from vehicle {other} at t={s.t:.1f} s"
                           f" (required {scene.sep:g})", s.t)


def _grown(scene: _Scene, current: dict, planned: dict, failures: dict) -> list[int]:
    """What to plan next after a round: the vehicles a held one (no safe re-plan) comes
    closer than the separation to, if not re-planned yet or with a re-plan left; then, if
    there are any, the held ones again (with a re-plan left)."""
    held = [current[h] for h in failures]
    if not held:
        return []
    new = [o.id for o in current.values() if o.id not in failures
           and planned.get(o.id, 0) < MAX_PLANS and scene.closest(o, held) is not None]
    if not new:
        return []
    return new + [h for h in failures if planned[h] < MAX_PLANS]


def _verify(world: World, scene: _Scene, vehicles, planned, failures, until: float) -> dict[int, str]:
    """One line for each vehicle unsafe from now on that `failures` does not name yet: a
    re-planned track against the world and the static hazards with FCL (from within the
    radius of one it may only get away: _gets_away), against the hazards and, exactly, every
    other vehicle; an untouched one against the hazards (it was safe
    before, and from the others, untouched ones included)."""
    out: dict[int, str] = {}
    fcl_world = ObstacleSet(tuple(world.obstacles) + scene.static)
    for v in vehicles:
        if v.id in failures:
            continue
        if v.id not in planned:
            c = scene.conflict(v, until)
        else:
            xyz = scene.rest(v)[0][1]
            clear = fcl_world.path_clearance(xyz, step=CHECK_STEP)
            if clear < world.radius - 1e-9 and not _gets_away(fcl_world, xyz, world.radius):
                out[v.id] = (f"its new track comes {clear:.3f} from an obstacle, closer than"
                             f" the vehicle radius {world.radius:g}")
                continue
            c = _check(scene, v, [o for o in vehicles if o.id != v.id], until)
        if c is not None:
            out[v.id] = c.cause
    return out
