"""Trajectory -> MAVLink mission, and the safety check of what will actually be flown.

Each vehicle's quintic trajectory (dense samples <= 0.05 map units apart) is simplified into
sub-points (Ramer-Douglas-Peucker) so that the straight-line mission between them stays within
`tolerance` map units of every trajectory sample, converted to lat/lon/alt through the map's
geodetic home (missions.to_geodetic) and rounded as MISSION_ITEM_INT carries it (degrees x 1e7,
altitude as float32). The ROUNDED waypoints, converted back to map coordinates, are then checked
against every obstacle with the vehicle radius (FCL) and against the other vehicles' missions in
time (constant cruise speed along the mission polyline after each departure delay, which is how
the vehicles fly it). A segment that cuts a corner too close to an obstacle gets more sub-points.

Mission layout (ArduPilot convention):
    seq 0  home = the vehicle's start (AMSL)
    seq 1  MAV_CMD_NAV_TAKEOFF to the start's altitude (the vehicle is already there)
    seq 2  MAV_CMD_DO_CHANGE_SPEED, param2 = cruise speed [m/s]
    seq 3  MAV_CMD_NAV_DELAY, param1 = departure delay [s] (only if the plan has one)
    then   MAV_CMD_NAV_WAYPOINT per sub-point, the last one the goal.
The mission ends at the goal with no RTL/LAND item: the vehicle holds (loiters) there, as the
paper's vehicles stop at their goals. A mission re-planned in flight (gcs.replanning) starts in
the air at the vehicle's hold point: `build_resumed_mission`.
"""

from __future__ import annotations

import logging
import struct
from dataclasses import dataclass, field

import numpy as np

from gcs.mission_items import MissionItem
from geometry import ObstacleSet
from missions import World, from_geodetic, to_geodetic, to_int
from missions.geo import EARTH_RADIUS
from missions.mavlink import Cmd, Frame
from planner.checks import Separation, min_separation, positions_at
from planner.plan import Plan, VehiclePlan

log = logging.getLogger(__name__)

DEFAULT_TOLERANCE = 0.02  # [map units] mission polyline vs trajectory samples
CHORD_STEP = 0.02  # [map units] a mission leg's clearance is sampled this often (then exact)
ROUNDING = 1.2e-7  # [deg] worst lat/lon error of the 1e-7 deg integers, with margin
POINT_RADIUS = 0.01  # [map units] least clearance even for a point vehicle (radius 0 maps):
# the simulator's contact radius (it needs a positive one), and a margin for the 64-gon
# prisms that stand in for circles in the embedded 3D world


def clearance_radius(world: World) -> float:
    """[map units] how close to an obstacle a vehicle centre may come."""
    return max(world.radius, POINT_RADIUS)


INT_FRAME = {Frame.GLOBAL: Frame.GLOBAL_INT,
             Frame.GLOBAL_RELATIVE_ALT: Frame.GLOBAL_RELATIVE_ALT_INT,
             Frame.GLOBAL_TERRAIN_ALT: Frame.GLOBAL_TERRAIN_ALT_INT}
FILE_FRAME = {v: k for k, v in INT_FRAME.items()}


def f32(v: float) -> float:
    """v as MAVLink carries it in a float field."""
    return struct.unpack("<f", struct.pack("<f", float(v)))[0]


@dataclass(kw_only=True, eq=False)
class VehicleMission:
    """One vehicle's mission and what flying it means in map coordinates."""

    id: int
    items: list[MissionItem]
    points: np.ndarray  # (K, 3) [map units] start + waypoints, after the 1e-7 deg rounding
    t: np.ndarray  # (K,) [s] when each point is reached, from the synchronised start
    departure_delay: float  # [s]
    cruise_speed: float  # [map units / s]
    deviation: float  # [map units] largest distance of a trajectory sample from the mission
    clearance: float  # [map units] min distance of the mission polyline to any obstacle
    length: float  # [map units] of the mission polyline
    first_waypoint: int  # seq of the first NAV_WAYPOINT
    added_for_clearance: int = 0  # sub-points added where a chord cut a corner
    start_clearance: float = np.inf  # [map units] of its first point (a resumed mission's hold point)

    def clear(self, radius: float) -> bool:
        """Clear of every obstacle as flown: at least `radius` from them all along; one that
        starts nearer (resumed from a hold point within the radius: rounded telemetry) may
        only get away, no nearer than it starts (the planner's rule, planner.replan)."""
        return self.clearance >= min(radius, self.start_clearance - 1e-9)

    @property
    def track(self) -> tuple[np.ndarray, np.ndarray]:
        return self.t, self.points

    @property
    def last_seq(self) -> int:
        return len(self.items) - 1

    @property
    def duration(self) -> float:
        return float(self.t[-1])


@dataclass(kw_only=True, eq=False)
class MissionSet:
    missions: list[VehicleMission]
    separation: Separation  # closest approach of two missions flown in time
    required_separation: float  # [map units]
    radius: float  # [map units]
    tolerance: float  # [map units]
    problems: list[str] = field(default_factory=list)

    @property
    def safe(self) -> bool:
        return not self.problems


def lift(world: World, xyz: np.ndarray) -> np.ndarray:
    """Trajectory samples in the embedded (3D) world: a 2D plan flies at world.altitude."""
    xyz = np.asarray(xyz, float)
    if xyz.shape[1] == 2:
        return np.c_[xyz, np.full(len(xyz), world.altitude)]
    return xyz


def segment_distances(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distances of points p (n, d) to the segment a-b."""
    ab = b - a
    den = float(ab @ ab)
    if den < 1e-18:
        return np.linalg.norm(p - a, axis=1)
    s = np.clip((p - a) @ ab / den, 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def dedupe(xyz: np.ndarray) -> np.ndarray:
    """Drop consecutive repeated points (a trajectory waiting at its start or goal)."""
    keep = np.r_[True, np.linalg.norm(np.diff(xyz, axis=0), axis=1) > 1e-9]
    return xyz[keep]


def simplify(xyz: np.ndarray, tol: float) -> list[int]:
    """Ramer-Douglas-Peucker: indices of the samples to keep so every sample is within `tol`
    of the chord of the kept samples around it. Keeps the first and last sample."""
    n = len(xyz)
    if n <= 2:
        return list(range(n))
    keep = {0, n - 1}
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j <= i + 1:
            continue
        d = segment_distances(xyz[i + 1 : j], xyz[i], xyz[j])
        k = int(np.argmax(d))
        if d[k] > tol:
            m = i + 1 + k
            keep.add(m)
            stack += [(i, m), (m, j)]
    return sorted(keep)


def rounded(world: World, p) -> tuple[int, int, float]:
    """(lat e7, lon e7, alt float32) of a map point, as MISSION_ITEM_INT carries it."""
    lat, lon, alt = to_geodetic(world.geo, p)
    x, y = to_int(lat, lon)
    return x, y, f32(alt)


def as_flown(world: World, x: int, y: int, alt: float) -> np.ndarray:
    return from_geodetic(world.geo, x / 1e7, y / 1e7, alt)


def rounding_margin(world: World) -> float:
    """[map units] how far the 1e-7 deg rounding can move a point (~1.1 cm)."""
    return ROUNDING * np.pi / 180 * EARTH_RADIUS / world.geo.scale


def timed(points: np.ndarray, speed: float, delay: float) -> np.ndarray:
    """Arrival times at the points flying straight lines at constant `speed` after `delay`."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return delay + np.r_[0.0, np.cumsum(seg)] / speed


@dataclass(frozen=True, kw_only=True)
class _Route:
    """A trajectory simplified into mission points, rounded as MISSION_ITEM_INT carries them."""

    ints: list[tuple[int, int, float]]  # (lat e7, lon e7, alt float32) per kept sample
    points: np.ndarray  # (K, 3) the same points back in map coordinates
    deviation: float  # [map units] largest distance of a sample from its chord, rounded
    clearance: float  # [map units] of the rounded polyline
    added: int  # sub-points added where a chord cut a corner


def _route(world: World, samples: np.ndarray, tolerance: float,
           obstacles: ObstacleSet) -> _Route:
    """Simplify `samples` (deduplicated, 3D) into sub-points so the rounded straight-line
    mission stays within `tolerance` of them; sub-points are added where the rounded mission
    passes closer to an obstacle than the vehicle radius, as long as the samples themselves
    are clear there."""
    margin = rounding_margin(world)
    radius = clearance_radius(world)
    keep = simplify(samples, max(tolerance - 2 * margin, tolerance / 2))
    added = 0
    ints_at: dict[int, tuple[int, int, float]] = {}
    sampled_at: dict[tuple[int, int], float] = {}  # (i, j) -> the rounded chord's, sampled
    exact_at: dict[tuple[int, int], float] = {}  # (i, j) -> the same, exact

    def chord(i: int, j: int, floor: float = radius) -> float:
        """The clearance of the rounded chord i-j: exact (to 1e-9) where it may be less than
        `floor`, else its sampled minimum, which is then at least `floor` (between two
        samples the distance falls at most half their spacing below theirs): the exact
        search of every chord was most of a re-plan's mission build."""
        if (i, j) in exact_at:
            return exact_at[i, j]
        ends = np.array([as_flown(world, *ints_at[i]), as_flown(world, *ints_at[j])])
        if (i, j) not in sampled_at:
            sampled_at[i, j] = obstacles.path_clearance(ends, step=CHORD_STEP)
        if sampled_at[i, j] - CHORD_STEP / 2 >= floor:
            return sampled_at[i, j]
        exact_at[i, j] = obstacles.path_clearance(ends, step=CHORD_STEP, exact=True)
        return exact_at[i, j]

    sample_bounds: np.ndarray | None = None  # (samples, obstacles) lower bounds
    sample_near: dict[tuple[int, int], bool] = {}  # (sample, obstacle) -> nearer than radius

    def trajectory_clear(i: int, j: int) -> bool:
        """Is the trajectory itself clear between samples i and j? (If not, more sub-points
        cannot help: the plan is unsafe there and the check reports it.) Measured (FCL) only
        where the distance's lower bound does not decide it."""
        nonlocal sample_bounds
        if sample_bounds is None:
            sample_bounds = obstacles.lower_bounds(samples)
        for p, k in zip(*np.nonzero(sample_bounds[i : j + 1] < radius)):
            key = (i + int(p), int(k))
            if key not in sample_near:
                sample_near[key] = obstacles.distance(samples[key[0]], key[1]) < radius
            if sample_near[key]:
                return False
        return True

    for _ in range(500):
        for k in keep:
            if k not in ints_at:
                ints_at[k] = rounded(world, samples[k])
        bad = [a for a in range(len(keep) - 1)
               if keep[a + 1] - keep[a] > 1 and chord(keep[a], keep[a + 1]) < radius
               and trajectory_clear(keep[a], keep[a + 1])]
        if not bad:
            break
        for a in reversed(bad):
            i, j = keep[a], keep[a + 1]
            d = segment_distances(samples[i + 1 : j], samples[i], samples[j])
            keep.insert(a + 1, i + 1 + int(np.argmax(d)))
            added += 1
    ints = [ints_at[k] for k in keep]
    pts = np.array([as_flown(world, *r) for r in ints])
    # deviation of every sample from its chord, after rounding
    dev = 0.0
    for a in range(len(keep) - 1):
        i, j = keep[a], keep[a + 1]
        dev = max(dev, float(segment_distances(samples[i : j + 1], pts[a], pts[a + 1]).max()))
    # the least exact chord clearance: the chords in order of their sampled one, each
    # searched exactly only while it may come below the least found so far
    clearance = np.inf if len(keep) > 1 else obstacles.point_clearance(pts[0])[0]
    for ij in sorted(zip(keep, keep[1:]), key=lambda ij: chord(*ij, floor=-np.inf)):
        clearance = min(clearance, chord(*ij, floor=clearance))
    return _Route(ints=ints, points=pts, deviation=dev, clearance=clearance, added=added)


def _frames(world: World, home, relative_alt: bool) -> tuple[tuple[int, int, float], int, float]:
    """(home as rounded ints, the waypoints' frame, the altitude they are relative to)."""
    hx, hy, halt = rounded(world, home)
    return ((hx, hy, halt), Frame.GLOBAL_RELATIVE_ALT_INT if relative_alt else Frame.GLOBAL_INT,
            halt if relative_alt else 0.0)


def build_vehicle_mission(
    world: World,
    vp: VehiclePlan,
    *,
    cruise_speed: float,
    tolerance: float = DEFAULT_TOLERANCE,
    obstacles: ObstacleSet | None = None,
    relative_alt: bool = False,
) -> VehicleMission:
    """Simplify one vehicle's trajectory into a mission (world must be the embedded 3D
    world). Sub-points are added where the rounded mission passes closer to an obstacle than
    the vehicle radius, as long as the trajectory itself is clear there."""
    obstacles = obstacles or ObstacleSet(world.obstacles)
    samples = dedupe(lift(world, vp.xyz))
    start = np.asarray(lift(world, np.asarray([vp.start]))[0])
    r = _route(world, samples, tolerance, obstacles)
    speed_ms = f32(cruise_speed * world.geo.scale)
    (hx, hy, halt), wp_frame, ref_alt = _frames(world, start, relative_alt)
    items = [
        MissionItem(seq=0, command=Cmd.NAV_WAYPOINT, frame=Frame.GLOBAL_INT,
                    x=hx, y=hy, z=halt),
        MissionItem(seq=1, command=Cmd.NAV_TAKEOFF, frame=wp_frame,
                    x=hx, y=hy, z=f32(halt - ref_alt)),
        MissionItem(seq=2, command=Cmd.DO_CHANGE_SPEED, frame=Frame.MISSION,
                    param1=1.0, param2=speed_ms, param3=-1.0),
    ]
    delay = f32(vp.departure_delay) if vp.departure_delay > 0 else 0.0
    if delay > 0:
        items.append(MissionItem(seq=3, command=Cmd.NAV_DELAY, frame=Frame.MISSION,
                                 param1=delay, param2=-1.0, param3=-1.0, param4=-1.0))
    first = len(items)
    for x, y, alt in r.ints[1:]:  # the vehicle starts at samples[0]
        items.append(MissionItem(seq=len(items), command=Cmd.NAV_WAYPOINT, frame=wp_frame,
                                 x=x, y=y, z=f32(alt - ref_alt)))
    flown = np.r_[start[None, :], r.points[1:]]
    return VehicleMission(
        id=vp.id, items=items, points=flown,
        t=timed(flown, speed_ms / world.geo.scale, delay),
        departure_delay=delay, cruise_speed=speed_ms / world.geo.scale, deviation=r.deviation,
        clearance=r.clearance,
        length=float(np.linalg.norm(np.diff(flown, axis=0), axis=1).sum()),
        first_waypoint=first, added_for_clearance=r.added,
    )


def build_resumed_mission(
    world: World,
    vp: VehiclePlan,
    *,
    home,
    resume_at: float,
    cruise_speed: float,
    flown_speed: float | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    obstacles: ObstacleSet | None = None,
    relative_alt: bool = False,
) -> VehicleMission:
    """The mission of a vehicle re-planned in flight (gcs.replanning): it holds at the first
    sample of `vp`'s track from `resume_at` on (world: the embedded 3D world) and flies the
    rest, from when its track leaves the hold point (`departure_delay` of the result: resume_at
    or later, the planner may wait longer). Layout:
        seq 0  home (the vehicle's own, unchanged: `home`)
        seq 1  NAV_TAKEOFF at the hold point (never flown in the air: the current item is
               set past it; a vehicle on the ground would climb there)
        seq 2  NAV_WAYPOINT at the hold point = `first_waypoint`: DO_SET_MISSION_CURRENT
               goes here, and the vehicle, being there, reaches it at once
        seq 3  DO_CHANGE_SPEED cruise speed: a DO item after a navigation item runs when that
               item starts (AP_Mission), so the speed is set again on every resume (ArduCopter
               resets its waypoint speed to WPNAV_SPEED when AUTO is entered)
        then   NAV_WAYPOINT per sub-point.
    No NAV_DELAY: the gcs switches the vehicle back to AUTO when it is to leave. The points
    are timed at `flown_speed` (a slowed vehicle's observed speed; default the cruise speed)
    from then; the commanded speed stays `cruise_speed`."""
    obstacles = obstacles or ObstacleSet(world.obstacles)
    t = np.asarray(vp.t, float)
    xyz = lift(world, vp.xyz)
    hold_point = positions_at(np.array([resume_at]), t, xyz)
    moving = np.flatnonzero((t > resume_at) & (np.linalg.norm(xyz - hold_point, axis=1) > 1e-9))
    leave = max(resume_at, float(t[moving[0] - 1])) if len(moving) else resume_at
    samples = dedupe(np.r_[hold_point, xyz[t > leave]])
    r = _route(world, samples, tolerance, obstacles)
    speed_ms = f32(cruise_speed * world.geo.scale)
    (hx, hy, halt), wp_frame, ref_alt = _frames(world, np.asarray(home, float), relative_alt)
    px, py, palt = r.ints[0]
    items = [
        MissionItem(seq=0, command=Cmd.NAV_WAYPOINT, frame=Frame.GLOBAL_INT, x=hx, y=hy, z=halt),
        MissionItem(seq=1, command=Cmd.NAV_TAKEOFF, frame=wp_frame, x=px, y=py,
                    z=f32(palt - ref_alt)),
        MissionItem(seq=2, command=Cmd.NAV_WAYPOINT, frame=wp_frame, x=px, y=py,
                    z=f32(palt - ref_alt)),
        MissionItem(seq=3, command=Cmd.DO_CHANGE_SPEED, frame=Frame.MISSION,
                    param1=1.0, param2=speed_ms, param3=-1.0),
    ]
    for x, y, alt in r.ints[1:]:
        items.append(MissionItem(seq=len(items), command=Cmd.NAV_WAYPOINT, frame=wp_frame,
                                 x=x, y=y, z=f32(alt - ref_alt)))
    speed = flown_speed or speed_ms / world.geo.scale
    return VehicleMission(
        id=vp.id, items=items, points=r.points, t=timed(r.points, speed, leave),
        departure_delay=leave, cruise_speed=speed, deviation=r.deviation,
        clearance=r.clearance,
        length=float(np.linalg.norm(np.diff(r.points, axis=0), axis=1).sum()),
        first_waypoint=2, added_for_clearance=r.added,
        start_clearance=obstacles.point_clearance(r.points[0])[0],
    )


def build_missions(
    world: World, plan: Plan, *, tolerance: float = DEFAULT_TOLERANCE, relative_alt: bool = False
) -> MissionSet:
    """Missions for every vehicle of the plan, checked as they will be flown. `world` is the
    map (2D maps are embedded here). Missions come in vehicle-id order (= MAVLink system id).
    The result lists every problem; `safe` if none."""
    world = world.embedded()
    obstacles = ObstacleSet(world.obstacles)
    missions = [
        build_vehicle_mission(world, vp, cruise_speed=plan.cruise_speed, tolerance=tolerance,
                              obstacles=obstacles, relative_alt=relative_alt)
        for vp in sorted(plan.vehicles, key=lambda v: v.id)
    ]
    problems = []
    required = max(plan.separation, world.separation)
    for m in missions:
        if m.clearance < clearance_radius(world):
            problems.append(
                f"vehicle {m.id}: mission passes {m.clearance:.4f} from an obstacle, closer"
                f" than the vehicle radius {clearance_radius(world):g}")
        lo, hi = world.lo, world.hi
        slack = rounding_margin(world)
        if np.any(m.points < lo - slack) or np.any(m.points > hi + slack):
            problems.append(f"vehicle {m.id}: mission leaves the map bounds")
        if m.deviation > tolerance + 1e-9:
            log.warning("vehicle %d: mission deviates %.4f from its trajectory (tolerance %g)",
                        m.id, m.deviation, tolerance)
    sep = min_separation([m.track for m in missions], ids=[m.id for m in missions])
    if len(missions) > 1 and sep.distance < required - 1e-9:
        problems.append(
            f"vehicles {sep.i} and {sep.j}: missions come {sep.distance:.3f} apart at"
            f" t={sep.t:.2f} s, less than the required separation {required:g}")
    return MissionSet(missions=missions, separation=sep, required_separation=required,
                      radius=clearance_radius(world), tolerance=tolerance, problems=problems)
