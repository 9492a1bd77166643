"""Five (or N) vehicles at once: prioritised planning in space-time.

The paper's constraint chi_ij = 0 (Eq. 4) asks that vehicles' paths do not clash. Our
vehicles fly at the same time from a synchronised start at constant cruise speed, and on
maps 1 and 2 some goals are other vehicles' starts, so paths may share points in space but
never at the same time: we require |p_i(t) - p_j(t)| >= separation for every pair and every
instant (a vehicle waits at its start before departure and holds at its goal after arrival).

Design: vehicles are planned one after another; each one's cost carries a penalty for every
shortfall of separation against the already planned vehicles' trajectories (space-time
penalty), and against the starts of those not planned yet during the first seconds (they
need a moment to leave). Vehicles whose start is near someone's goal go first. If a vehicle
still conflicts, it is re-planned with departure delays; if the whole plan still conflicts,
other priority orders are tried. The closest approach over the final quintic trajectories
is reported either way.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from geometry import Convex, ObstacleSet, densify, pack
from missions import World

from . import grid, kernels, seed_kernels
from .checks import min_separation, positions_at
from .optimizers import ALGORITHMS, make, minimize
from .plan import Plan, VehiclePlan
from .problem import ObstacleArrays, RouteProblem, Traffic, Weights
from .quintic import QuinticTrajectory, timed_track

log = logging.getLogger(__name__)

DEFAULT_K = 6  # intermediate waypoints; the hybrid raises it to fit its seed's bends
ROUND_K = 10  # the hybrid's least K on maps with circles or spheres
CRUISE_SPEED = 0.5  # [map units / s] (5 m/s at the default 10 m per unit)
SAMPLE_SPACING = 0.05  # [map units] between trajectory samples in the plan file
MAX_TRAFFIC_DT = 0.2  # [s] longest time step of the space-time separation penalty
SEPARATION_MARGIN = 1.2  # plan against this multiple of the separation (smoothing slack)
DELAYS = (2.0, 5.0, 10.0, 20.0)  # [s] departure delays tried for a conflicting vehicle
# in large teams (see SEED_SHORTCUT_TEAM) the delays screened with the seed's lanes: every
# second up to the last of DELAYS
SCREEN_DELAYS = tuple(float(d) for d in range(int(DELAYS[-1]) + 1))
DETOUR_TOLERANCE = 0.03  # a longer detour to give way makes a later departure worth trying
# in teams larger than this, a vehicle whose seed path is already clear of obstacles, keeps
# the separation and is at most SEED_SHORTCUT_GAP longer than the straight line (a lower
# bound of any route: the optimizer could gain no more) is not optimised, only polished; in
# smaller teams (the paper's maps) and among round obstacles the optimizer always runs
SEED_SHORTCUT_TEAM = 20
SEED_SHORTCUT_GAP = 0.01
HOLD_REACH = 4  # [margin separations] goals held clear (_Planner.goals_to_hold) near a seed path
WAY_OUT = (0.01, 0.03, 0.1, 0.3, 1.0, 1.5)  # [vehicle radii] how far _way_out looks, nearest first


@dataclass(frozen=True, kw_only=True)
class Settings:
    algorithm: str = "hssa"
    pop: int = 25
    iters: int = 40
    k: int = DEFAULT_K
    cruise_speed: float = CRUISE_SPEED
    weights: Weights = Weights()
    max_orders: int = 4
    seed_search: str = "adaptive"  # or "uniform": the voxel grid of grid.SEED_CELLS (before issue 13)


Progress = Callable[[str], None]


class _Sampled:
    """Planned tracks' positions at times k * dt, k = 0, 1, ..., each track sampled once and
    extended when a longer grid is asked for (a vehicle holds at its goal after arrival)."""

    def __init__(self, dt: float):
        self.dt = dt
        self._pos: dict[int, tuple] = {}

    def __call__(self, track, n: int) -> np.ndarray:
        key = id(track[0])
        have = self._pos.get(key)
        if have is None:  # up to its arrival, then (held at the goal) as long as asked
            m = max(n, int(np.ceil(float(track[0][-1]) / self.dt)) + 2)
            # the track kept: its id stays unique
            have = (track, positions_at(np.arange(0.0, m) * self.dt, *track))
            self._pos[key] = have
        elif len(have[1]) < n:
            pos = have[1]
            have = (track, np.vstack([pos, np.repeat(pos[-1:], max(n, 2 * len(pos)) - len(pos), axis=0)]))
            self._pos[key] = have
        return have[1][:n]


def _traffic(tracks, pending_starts, horizon: float, sep: float, speed: float,
             sampled: _Sampled | None = None, held_goals=()) -> Traffic | None:
    """Positions of the vehicles planned so far (and the starts of those still waiting, for
    their first seconds; and the goals (point, from time) in `held_goals` from then on) on a
    time grid; `sep` is the separation planned against."""
    n = len(tracks) + len(pending_starts) + len(held_goals)
    if n == 0:
        return None
    # two vehicles close in by at most speed * dt between samples (2 * speed, half a step):
    # the step keeps that inside the margin, at any cruise speed
    dt = min(MAX_TRAFFIC_DT, sep * (1 - 1 / SEPARATION_MARGIN) / speed)
    grid_t = np.arange(0.0, horizon + dt, dt)
    if sampled is None or sampled.dt != dt:
        sampled = _Sampled(dt)
    pos, mask = [], []
    for track in tracks:
        pos.append(sampled(track, len(grid_t)))
        mask.append(np.ones(len(grid_t), bool))
    leave = 2.0 * sep / speed  # [s] a vehicle still to be planned is near its start until then
    for s in pending_starts:
        pos.append(np.broadcast_to(np.asarray(s, float), (len(grid_t), len(s))))
        mask.append(grid_t <= leave)
    for g, since in held_goals:
        pos.append(np.broadcast_to(np.asarray(g, float), (len(grid_t), len(g))))
        mask.append(grid_t >= since)
    return Traffic(dt=dt, pos=np.stack(pos), mask=np.stack(mask))


def _lanes(bends: np.ndarray, offset: float) -> list[np.ndarray]:
    """The seed's bends, and (with traffic) the same bends shifted sideways along every axis
    by one and two separations: a lane beside another vehicle's costs almost nothing in
    length, and a swarm seldom finds it from the seed alone."""
    rows = [bends.ravel()]
    if offset > 0:
        for mag in (offset, 2 * offset):
            for k in range(bends.shape[1]):
                for sign in (1, -1):
                    shifted = bends.copy()
                    shifted[:, k] += sign * mag
                    rows.append(shifted.ravel())
    return rows


def _across(start, goal) -> list[np.ndarray]:
    """Unit directions across the straight line start -> goal: both ways along its normal
    in 2D; in 3D both ways along two normals and their two diagonals (eight)."""
    d = np.asarray(goal, float) - np.asarray(start, float)
    d = d / max(float(np.linalg.norm(d)), 1e-12)
    if len(d) == 2:
        across = [np.array([-d[1], d[0]])]
    else:
        e1 = np.cross(d, [0.0, 0.0, 1.0])
        if np.linalg.norm(e1) < 1e-6:
            e1 = np.cross(d, [1.0, 0.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(d, e1)
        across = [e1, e2, (e1 + e2) / np.sqrt(2), (e1 - e2) / np.sqrt(2)]
    return [sign * a for a in across for sign in (1, -1)]


def _bumps(start, goal, bends: np.ndarray, offset: float) -> np.ndarray:
    """The seed's bends pushed sideways by a smooth bump (zero at the ends, largest midway
    along the route) in every direction across the straight line (_across) by one, two and
    three separations: to let another vehicle pass in the middle of a route, as a lane
    (_lanes) does at every bend. (n, K * dim)."""
    pts = np.vstack([start, bends, goal])
    cum = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
    profile = np.sin(np.pi * cum[1:-1] / max(cum[-1], 1e-12))[:, None]  # (K, 1)
    dirs = _across(start, goal)
    return np.array([(bends + m * offset * profile * u).ravel() for m in (1, 2, 3) for u in dirs])


def _dents(start, goal, bends: np.ndarray, offset: float) -> np.ndarray:
    """The seed's bends with one, or two neighbouring, pushed sideways (_across) by one and
    two separations: around a vehicle holding on the way (at its goal, or waiting to
    leave). (n, K * dim)."""
    k = len(bends)
    pushes = np.array([m * offset * u for m in (1, 2) for u in _across(start, goal)])  # (P, dim)
    rows = []
    for width in (1, 2):
        for i in range(k - width + 1):
            b = np.repeat(bends[None], len(pushes), axis=0)  # (P, K, dim)
            b[:, i:i + width] += pushes[:, None]
            rows.append(b.reshape(len(pushes), -1))
    return np.vstack(rows)


class _Clearance:
    """ObstacleSet.path_clearance (the least distance to an obstacle over samples every
    `step`), faster: to boxes and balls it is exact and compiled (seed_kernels.least_signed);
    only polytopes go to FCL (ObstacleSet, where its bounds cannot decide)."""

    def __init__(self, obstacles):
        dim = obstacles[0].aabb[0].size if obstacles else 3
        self.packed = pack([o for o in obstacles if not isinstance(o, Convex)], dim)
        self.polytopes = ObstacleSet([o for o in obstacles if isinstance(o, Convex)])

    def __call__(self, xyz: np.ndarray, step: float) -> float:
        pts = densify(np.asarray(xyz, float), step)
        if len(pts) == 0:
            return np.inf
        least = float(seed_kernels.least_signed(pts, self.packed))
        return min(least, self.polytopes.path_clearance(pts, step=np.inf))  # inf: no new samples


def _smooth(route: np.ndarray, speed: float, clearance: _Clearance, radius: float):
    """Quintic through the route, verified (FCL where the exact bounds cannot decide);
    corners that cut an obstacle get two extra sub-points closer and closer to them, and
    finally a stop (exact straight legs)."""
    pts = route
    repairs = 0
    for frac in (None, 0.3, 0.15, 0.05, "stop"):
        if frac == "stop":
            traj = QuinticTrajectory.through(route, speed, stop_at=range(1, len(route) - 1))
        else:
            if frac is not None:
                a, c, b = route[:-2], route[1:-1], route[2:]
                near_in = c + frac * (a - c)
                near_out = c + frac * (b - c)
                mids = np.stack([near_in, c, near_out], axis=1).reshape(-1, route.shape[1])
                pts = np.vstack([route[:1], mids, route[-1:]])
                repairs = len(pts) - len(route)
            traj = QuinticTrajectory.through(pts, speed)
        xyz = traj.dense(SAMPLE_SPACING)
        least = clearance(xyz, SAMPLE_SPACING / 2)
        if least >= radius - 1e-9:
            return xyz, least, True, repairs
        if frac is None and clearance(route, SAMPLE_SPACING / 2) < radius - 1e-9:
            break  # the route itself collides: no smoothing can repair that
    return xyz, least, False, repairs


def _way_out(p: np.ndarray, grown: ObstacleArrays, exact: ObstacleSet, radius: float
             ) -> tuple[np.ndarray, float] | None:
    """For a start or goal p inside the kernels' grown obstacles: the nearest point found
    within WAY_OUT radii outside them and inside the flyable box, the straight leg to which
    comes no nearer to an obstacle (FCL, exact) than p does or the radius (the one whose leg
    keeps the most clearance), with that clearance. None: no such point (p in an obstacle:
    nothing to get out of)."""
    need = min(exact.point_clearance(p)[0], radius) - 1e-9
    if need <= 0:
        return None
    for reach in WAY_OUT:
        q = p + reach * radius * grid.directions(len(p))
        q = q[~grown.contains(q) & np.all((q >= grown.lo) & (q <= grown.hi), axis=1)]
        clear = [exact.path_clearance(np.vstack([p, e]), step=SAMPLE_SPACING / 2, exact=True)
                 for e in q]
        if len(q) and max(clear) >= need:
            return q[int(np.argmax(clear))], max(clear)
    return None


def ways_out(world: World, grown: ObstacleArrays) -> tuple[World, dict[int, tuple], dict[int, tuple]]:
    """The world the optimizer plans in: each start and goal on or inside the obstacles as
    the kernels grow them (closed, boxes grown to boxes: conservative at edges), from or to
    which every route would start or end with a hit (a vehicle held where its route passed an
    obstacle at the radius or rounded a grown box's edge; a start beside a box's edge), moved
    to its way out (_way_out); and by id the moved starts and goals: (where it is, the
    clearance of its leg). `grown`: the world's obstacles as the kernels take them
    (bounded). _Planner puts those legs on the tracks."""
    ends = np.array([p for v in world.vehicles for p in (v.start, v.goal)], float)
    inside = grown.contains(ends.reshape(-1, world.dim))
    if not inside.any():
        return world, {}, {}
    exact = ObstacleSet(world.obstacles)
    starts: dict[int, tuple] = {}
    goals: dict[int, tuple] = {}
    vehicles = []
    for k, v in enumerate(world.vehicles):
        for j, (end, moved) in enumerate((("start", starts), ("goal", goals))):
            p = ends[2 * k + j]
            if inside[2 * k + j] and (out := _way_out(p, grown, exact, world.radius)) is not None:
                moved[v.id] = (p, out[1])
                v = replace(v, **{end: tuple(float(c) for c in out[0])})
        vehicles.append(v)
    return replace(world, vehicles=tuple(vehicles)), starts, goals


def _leg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The straight leg a -> b sampled at most SAMPLE_SPACING apart, both ends included."""
    return np.linspace(a, b, max(1, int(np.ceil(np.linalg.norm(b - a) / SAMPLE_SPACING))) + 1)


def _priority(world: World) -> list[int]:
    """Vehicles whose start is closest to another vehicle's goal leave first."""
    starts = np.array([v.start for v in world.vehicles], float)
    goals = np.array([v.goal for v in world.vehicles], float)
    near = np.linalg.norm(starts[:, None] - goals[None], axis=-1)
    np.fill_diagonal(near, np.inf)

    def key(i):
        # each distance within rounding of the least one again as one norm: the same values
        # (and order of ties) as norms one by one
        close = np.flatnonzero(near[i] <= near[i].min() + 1e-9)
        return (min((np.linalg.norm(starts[i] - goals[j]) for j in close if j != i), default=np.inf), i)

    return sorted(range(len(world.vehicles)), key=key)


class _Planner:
    """What stays fixed while one map is planned: the world, settings, obstacle models, the
    required separation, and each vehicle's seed path (computed once, reused by every
    departure delay and priority order)."""

    def __init__(self, world: World, settings: Settings, sep: float):
        self.obstacles = ObstacleArrays(world, world.radius, bounded=True)
        # starts and goals on or inside the grown obstacles: planned from and to their ways out
        moved, self.moved_starts, self.moved_goals = ways_out(world, self.obstacles)
        if moved is not world:  # (its flyable box takes in the moved ends)
            world, self.obstacles = moved, ObstacleArrays(moved, moved.radius, bounded=True)
        self.world, self.settings, self.sep = world, settings, sep
        margin_sep = sep * SEPARATION_MARGIN
        self.sampled = _Sampled(min(MAX_TRAFFIC_DT, margin_sep * (1 - 1 / SEPARATION_MARGIN)
                                    / settings.cruise_speed))
        self.clearance = _Clearance(world.obstacles)
        self.round = any(o.kind == "ball" for o in world.obstacles)
        self.seeds: list[np.ndarray | None] = [None] * len(world.vehicles)
        self._screened = None  # (tracks, pending, horizon, Traffic) of first_clear_delay
        # in large teams (shortcuts), the goals of the vehicles not planned yet near this one's
        # way, each from its earliest arrival on (goals_to_hold; plan_routes sets them,
        # _traffic holds them clear): a vehicle planned earlier that passed there later would
        # make it detour, whatever its delay
        self.held_goals: list[tuple] = []
        if settings.algorithm == "hssa":
            self.seeds = self.seed_paths(world.vehicles)

    def start(self, idx: int) -> np.ndarray:
        """Where vehicle idx starts (its world start, unless that is its way out: ways_out)."""
        v = self.world.vehicles[idx]
        return self.moved_starts[v.id][0] if v.id in self.moved_starts else np.asarray(v.start, float)

    def goal(self, idx: int) -> np.ndarray:
        """Vehicle idx's goal (its world goal, unless that is its way in: ways_out)."""
        v = self.world.vehicles[idx]
        return self.moved_goals[v.id][0] if v.id in self.moved_goals else np.asarray(v.goal, float)

    def _true_ends(self, idx: int, xyz: np.ndarray, route: np.ndarray, clearance: float):
        """(xyz, route, clearance) with the legs from a moved start to its way out and from a
        moved goal's way in to it (ways_out) put on: the vehicle flies them straight."""
        vid = self.world.vehicles[idx].id
        if vid in self.moved_starts:
            p, leg = self.moved_starts[vid]
            xyz, route, clearance = (np.vstack([_leg(p, xyz[0])[:-1], xyz]),
                                     np.vstack([p, route]), min(clearance, leg))
        if vid in self.moved_goals:
            g, leg = self.moved_goals[vid]
            xyz, route, clearance = (np.vstack([xyz, _leg(xyz[-1], g)[1:]]),
                                     np.vstack([route, g]), min(clearance, leg))
        return xyz, route, clearance

    def seed_paths(self, vehicles) -> list[np.ndarray | None]:
        """The hybrid's deterministic any-angle paths (None: cut off); the grid search
        releases the GIL, so the vehicles' searches share the cores."""
        world = self.world
        h = grid.cell_size(world) if self.settings.seed_search == "uniform" else None
        if h is None:
            grid.adaptive_graph(world, world.radius)
        else:
            grid.voxel_graph(world, world.radius, h)

        def search(v):
            return grid.shortest_path(world, v.start, v.goal, world.radius, h=h)

        with ThreadPoolExecutor(max_workers=os.cpu_count() or 1) as pool:
            return list(pool.map(search, vehicles))

    def traffic(self, tracks, pending, horizon: float) -> Traffic | None:
        """What plan_one plans against: the tracks, and the starts of those still pending
        (planner.replan adds moving obstacles and the flight clock)."""
        return _traffic(tracks, pending, horizon, self.sep * SEPARATION_MARGIN,
                        self.settings.cruise_speed, self.sampled, self.held_goals)

    def goals_to_hold(self, idx: int, later) -> list[tuple]:
        """held_goals for vehicle idx: the goals of the vehicles `later` (indices) that lie
        within HOLD_REACH margin separations of idx's seed path (the lanes and bumps it may
        fly reach three; farther ones seldom matter and cost time), each with its earliest
        arrival (its seed path, else the straight line, at cruise speed)."""
        vehicles, seed_route = self.world.vehicles, self.seeds[idx]
        if seed_route is not None and len(later):
            goals = np.array([vehicles[j].goal for j in later], float)
            a, b = seed_route[:-1], seed_route[1:]
            d = b - a
            s = np.clip(np.einsum("gsk,sk->gs", goals[:, None] - a, d)
                        / np.maximum((d * d).sum(1), 1e-12), 0, 1)
            near = np.linalg.norm(a + s[..., None] * d - goals[:, None], axis=-1).min(axis=1)
            later = [j for j, n in zip(later, near) if n <= HOLD_REACH * self.sep * SEPARATION_MARGIN]
        out = []
        for j in later:
            v = vehicles[j]
            d = (grid.length(self.seeds[j]) if self.seeds[j] is not None
                 else float(np.linalg.norm(np.subtract(v.goal, v.start))))
            out.append((v.goal, d / self.settings.cruise_speed))
        return out

    def _setup(self, idx: int, tracks, pending, delay: float, traffic: Traffic | None = None):
        """One vehicle's route problem at this departure delay (against `traffic` if given,
        else the tracks and pending starts up to the horizon this delay needs), its first
        candidates (the seed's lanes, the straight line), the length it would need with nobody
        to give way to (its seed path, else the straight line) and the straight line's."""
        world, settings = self.world, self.settings
        v = world.vehicles[idx]
        straight = float(np.linalg.norm(np.subtract(v.goal, v.start)))
        unconstrained = straight
        k = settings.k
        seed_route = self.seeds[idx]
        if seed_route is not None:
            k = max(k, len(seed_route) - 2, ROUND_K if self.round else 0)
            unconstrained = grid.length(seed_route)
        margin_sep = self.sep * SEPARATION_MARGIN
        if traffic is None:
            horizon = self.horizon(idx, tracks, delay)
            kept = self._screened  # the screening's, over a horizon at least as long
            if kept is not None and kept[0] is tracks and kept[1] is pending and kept[2] >= horizon:
                traffic = kept[3]
            else:
                traffic = self.traffic(tracks, pending, horizon)
        problem = RouteProblem(
            world, v.start, v.goal, k=k, weights=settings.weights, obstacles=self.obstacles,
            traffic=traffic, separation=margin_sep, speed=settings.cruise_speed, delay=delay,
        )
        x0 = [problem.straight_line()]
        if seed_route is not None:
            x0[:0] = _lanes(grid.resample(seed_route, k), margin_sep if tracks else 0.0)
        return problem, np.array(x0), unconstrained, straight

    def candidates(self, idx: int, problem: RouteProblem, x0: np.ndarray, dents: bool = False
                   ) -> np.ndarray:
        """What a large team's vehicle tries before the optimizer: the seed's lanes (x0 less
        the straight line) and its bumps (_bumps); with `dents`, its local detours instead
        (_dents)."""
        v = self.world.vehicles[idx]
        bends = x0[0].reshape(problem.k, problem.dim)
        offset = self.sep * SEPARATION_MARGIN
        if dents:
            return _dents(v.start, v.goal, bends, offset)
        return np.vstack([x0[:-1], _bumps(v.start, v.goal, bends, offset)])

    def horizon(self, idx: int, tracks, delay: float) -> float:
        """Separation is checked until everyone planned so far has arrived and this vehicle
        most likely has (leaving after `delay`)."""
        v = self.world.vehicles[idx]
        seed_route = self.seeds[idx]
        expected = (1.5 * grid.length(seed_route) if seed_route is not None
                    else 2.0 * float(np.linalg.norm(np.subtract(v.goal, v.start))))
        return max([t[-1] for t, _ in tracks] + [delay + expected / self.settings.cruise_speed])

    def shortcuts(self) -> bool:
        """May a clear seed lane skip the optimizer (and the delays' screening choose the
        departure)? In teams larger than SEED_SHORTCUT_TEAM, with the hybrid."""
        return self.settings.algorithm == "hssa" and len(self.world.vehicles) > SEED_SHORTCUT_TEAM

    def clear_lane(self, problem: RouteProblem, x0: np.ndarray, within: float) -> int | None:
        """The first of the candidates x0 (in their order: the seed, its lanes, bumps, dents)
        that reaches its goal with no obstacle in the way, no separation shortfall against the
        traffic (at the margin separation planned against) and is at most `within` long;
        None if none does. (The first rather than the shortest: in a dense swap the shortest
        leaves less room to those planned later; 0.02 % more in all, more of them delayed.)"""
        t = problem.terms(x0)
        ok = (t["gap"] == 0) & ~t["collided"] & (t["separation"] <= 0) & (t["fuel"] <= within)
        return int(np.argmax(ok)) if ok.any() else None

    def plan_one(self, idx: int, rng, tracks, pending, delay: float) -> tuple[VehiclePlan, float]:
        """Optimise, smooth and verify one vehicle; also returns the length it would need
        with nobody to give way to (its seed path, else the straight line)."""
        world, settings = self.world, self.settings
        v = world.vehicles[idx]
        problem, x0, unconstrained, straight = self._setup(idx, tracks, pending, delay)
        k = problem.k
        lane = None
        if self.seeds[idx] is not None and self.shortcuts():
            near = not self.round and unconstrained <= (1 + SEED_SHORTCUT_GAP) * straight
            within = (1 + SEED_SHORTCUT_GAP) * straight if near else unconstrained * (1 + DETOUR_TOLERANCE)
            for dents in (False, True) if tracks else (False,):
                cands = self.candidates(idx, problem, x0, dents)
                found = self.clear_lane(problem, cands, within)
                if found is not None:
                    break
            if found is not None and near:
                # a lane, bump or dent of the seed near the straight line, clear of obstacles
                # and keeping the margin separation from all traffic: the optimizer could
                # gain little
                lane = found
            elif found is not None and (dents or found >= len(x0) - 1):
                x0 = np.vstack([cands[found], x0[:settings.pop - 1]])  # the optimizer starts there
        if lane is not None:
            best, history = cands[lane], np.array([float(problem(cands[lane][None])[0])])
        else:
            per_waypoint = {"block": world.dim} if settings.algorithm == "hssa" else {}
            opt = make(settings.algorithm, lb=problem.lb, ub=problem.ub, pop=settings.pop,
                       iters=settings.iters, rng=rng, x0=x0, **per_waypoint)
            res = minimize(problem, opt)
            best, history = res.x, res.history
        if settings.algorithm == "hssa":
            best = self._polished(problem, best, k)
        route = problem.routes(best)[0]
        keep = np.r_[True, np.linalg.norm(np.diff(route, axis=0), axis=1) > 1e-9]  # padding
        xyz, clearance, free, repairs = _smooth(
            route[keep], settings.cruise_speed, self.clearance, world.radius
        )
        xyz, route, clearance = self._true_ends(idx, xyz, route, clearance)
        t, xyz_t = timed_track(xyz, settings.cruise_speed, delay)
        terms = problem.terms(best[None])
        return VehiclePlan(
            id=v.id, start=tuple(map(float, self.start(idx))), goal=tuple(map(float, self.goal(idx))),
            waypoints=route, t=t, xyz=xyz_t,
            departure_delay=delay, cost=problem.breakdown(best),
            length=float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum()),
            turning_points=int(terms["divergence"][0]), clearance=clearance,
            collision_free=bool(free and terms["gap"][0] == 0), convergence=history,
            repairs=repairs,
        ), unconstrained

    def first_clear_delay(self, idx: int, tracks, pending) -> float | None:
        """The earliest of SCREEN_DELAYS at which one of the seed's lanes or bumps (else,
        at any, one of its dents: candidates) is clear of obstacles, keeps the margin
        separation from the traffic and is within DETOUR_TOLERANCE of the seed path (one
        clear-or-not cost evaluation of them per delay, against the traffic up to the last
        delay's horizon, kept for plan_one and _separated); None if none is (or the vehicle
        has no seed)."""
        if self.seeds[idx] is None:
            return None
        horizon = self.horizon(idx, tracks, SCREEN_DELAYS[-1])
        traffic = self.traffic(tracks, pending, horizon)
        self._screened = (tracks, pending, horizon, traffic)  # plan_one's at any of its delays
        problem, x0, unconstrained, _ = self._setup(idx, tracks, pending, 0.0, traffic)
        within = unconstrained * (1 + DETOUR_TOLERANCE)
        for dents in (False, True):  # the local detours where no lane or bump will do
            cands = self.candidates(idx, problem, x0, dents)
            for delay in SCREEN_DELAYS:
                if self.clear_lane(problem.at_delay(delay, clear_only=True), cands, within) is not None:
                    return delay
        return None

    def _polished(self, problem: RouteProblem, best: np.ndarray, k: int) -> np.ndarray:
        """The food with its bends polished (obstacles only), if the full cost agrees."""
        if problem.terms(best[None])["gap"][0] != 0:
            return best
        pol = grid.polish(problem.routes(best)[0], self.obstacles, step=0.05, min_step=1e-2,
                          max_tries=8)
        if len(pol) < k + 2:  # polishing dropped bends: pad with the goal
            pol = np.vstack([pol, np.repeat(pol[-1:], k + 2 - len(pol), axis=0)])
        if len(pol) != k + 2:
            return best
        cand = pol[1:-1].ravel()
        return cand if problem(cand[None])[0] < problem(best[None])[0] else best

    def _separated(self, tracks, vp: VehiclePlan) -> bool:
        """Does vp keep the separation from every planned track? First on the sampled grid:
        between samples k * dt each vehicle flies at most cruise speed, so no pair comes
        closer than its sampled distance minus speed * dt; only for the tracks that bound cannot
        decide, the exact closest approach (checks.min_separation)."""
        dt, speed = self.sampled.dt, self.settings.cruise_speed
        n = int(np.ceil(max(float(t[-1]) for t, _ in [*tracks, vp.track]) / dt)) + 2
        mine = positions_at(np.arange(0.0, n) * dt, *vp.track)
        kept = self._screened  # its first rows are these tracks, on the same clock
        if kept is not None and kept[0] is tracks and kept[3].pos.shape[1] >= n and kept[3].dt == dt:
            others = kept[3].pos[:len(tracks), :n]
        else:
            others = np.stack([self.sampled(tr, n) for tr in tracks])
        bound = np.linalg.norm(others - mine, axis=-1).min(axis=1) - speed * dt
        close = [tr for tr, b in zip(tracks, bound) if b < self.sep]  # the others are decided
        if not close:
            return True
        return min_separation([*close, vp.track], only=len(close)).distance >= self.sep

    def closest(self, vehicles: list[VehiclePlan]):
        """checks.min_separation of the whole plan, exact, with fewer pairs: on the sampled
        grid each pair's distance minus speed * dt bounds its closest approach from below
        (as in _separated); pairs are checked exactly in the order of that bound, until it
        is no less than the closest approach found."""
        tracks, ids = [v.track for v in vehicles], [v.id for v in vehicles]
        if len(tracks) < 3:
            return min_separation(tracks, ids=ids)
        dt, speed = self.sampled.dt, self.settings.cruise_speed
        n = int(np.ceil(max(float(t[-1]) for t, _ in tracks) / dt)) + 2
        pos = np.stack([positions_at(np.arange(0.0, n) * dt, *tr) for tr in tracks])
        pairs, bounds = [], []
        for a in range(len(tracks) - 1):
            d = np.linalg.norm(pos[a + 1:] - pos[a], axis=-1).min(axis=1) - speed * dt
            pairs.extend((a, b) for b in range(a + 1, len(tracks)))
            bounds.append(d)
        bounds = np.concatenate(bounds)
        best = None
        for k in np.argsort(bounds, kind="stable"):
            if best is not None and bounds[k] >= best.distance:
                break
            a, b = pairs[k]
            s = min_separation([tracks[a], tracks[b]], ids=[ids[a], ids[b]])
            if best is None or s.distance < best.distance:
                best = s
        return best

    def deconflicted(self, idx: int, rng, tracks, pending) -> VehiclePlan:
        """Plan one vehicle against those already planned. Departing later is tried when it
        still conflicts, or when giving way cost it a detour of more than DETOUR_TOLERANCE:
        the shortest separated candidate wins."""
        best = None
        delays = (0.0, *DELAYS)
        if tracks and self.shortcuts():
            # in large teams the delays are screened first, with the seed's lanes, bumps and
            # dents (first_clear_delay: a cost evaluation per delay); planning starts at the
            # earliest at which one is clear, later ones as before if that does not hold
            first = self.first_clear_delay(idx, tracks, pending)
            if first is not None:
                delays = (first, *(d for d in delays if d > first))
        for delay in delays:
            vp, unconstrained = self.plan_one(idx, rng, tracks, pending, delay)
            if not tracks or not vp.collision_free:
                return vp  # nobody to give way to, or blocked by obstacles: no delay helps
            separated = self._separated(tracks, vp)
            if separated and (best is None or vp.length < best.length):
                best = vp
            if best is not None and best.length <= unconstrained * (1 + DETOUR_TOLERANCE):
                return best
            log.info("vehicle %d with delay %.0f s: %s, length %.2f; trying a later departure",
                     vp.id, delay, "separated" if separated else "conflicts", vp.length)
        return best or vp


def plan_routes(
    world: World,
    *,
    algorithm: str = "hssa",
    seed: int | None = 0,
    pop: int = 25,
    iters: int = 40,
    k: int = DEFAULT_K,
    separation: float | None = None,
    cruise_speed: float = CRUISE_SPEED,
    weights: Weights | None = None,
    radius: float | None = None,
    progress: Progress | None = None,
    seed_search: str = "adaptive",
) -> Plan:
    """Plan every vehicle of `world`; deterministic for a given seed. `radius` overrides
    the map's vehicle radius (the clearance every trajectory keeps from obstacles);
    `seed_search` "uniform" seeds from the voxel grid used before the adaptive one (for
    benchmarks side by side). An unsafe plan's vehicles say why in `failure` (explain)."""
    if radius is not None and radius != world.radius:
        world = replace(world, radius=float(radius))
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r} (choose from {', '.join(sorted(ALGORITHMS))})")
    settings = Settings(algorithm=algorithm, pop=pop, iters=iters, k=k, cruise_speed=cruise_speed,
                        weights=weights or Weights(), seed_search=seed_search)
    sep = world.separation if separation is None else separation
    if not (kernels.loaded() and seed_kernels.loaded()):
        if progress:
            progress("loading the compiled planner")
        took = kernels.load(progress)
        if progress and took > 2.0:
            progress(f"compiled the planner in {took:.0f} s (first run here; cached for later runs)")
    t0 = time.perf_counter()
    if progress and algorithm == "hssa":
        progress(f"seed paths of {len(world.vehicles)} vehicles")
    planner = _Planner(world, settings, sep)
    root = np.random.SeedSequence(seed)
    orders = [_priority(world)]
    order_rng = np.random.default_rng(root.spawn(1)[0])
    while len(orders) < settings.max_orders and len(world.vehicles) > 1:
        orders.append(list(order_rng.permutation(len(world.vehicles))))
    best_plan = None
    for attempt, order in enumerate(orders):
        streams = root.spawn(len(world.vehicles))
        planned: dict[int, VehiclePlan] = {}
        for n, idx in enumerate(order):
            if planner.shortcuts():
                planner.held_goals = planner.goals_to_hold(idx, order[n + 1:])
            vp = planner.deconflicted(
                idx, np.random.default_rng(streams[idx]),
                tracks=[planned[j].track for j in planned],
                pending=[world.vehicles[j].start for j in order[n + 1 :]],
            )
            planned[idx] = vp
            if progress:
                progress(f"vehicle {vp.id}: length {vp.length:.2f}, cost {vp.cost.total:.2f}"
                         + (f", departs after {vp.departure_delay:g} s" if vp.departure_delay else ""))
        vehicles = [planned[i] for i in range(len(world.vehicles))]
        s = planner.closest(vehicles)
        plan = Plan(
            map=world.name, map_source=world.source, algorithm=algorithm, seed=seed,
            cruise_speed=cruise_speed, radius=world.radius, separation=sep, vehicles=vehicles,
            min_separation=s.distance, min_separation_at=(s.t, s.i, s.j),
            priority=[world.vehicles[i].id for i in order],
        )
        if best_plan is None or (plan.ok, plan.min_separation) > (best_plan.ok, best_plan.min_separation):
            best_plan = plan
        if plan.ok:
            break
        if progress:
            progress(f"priority order {attempt + 1} leaves vehicles {s.i} and {s.j} "
                     f"{s.distance:.2f} apart at t={s.t:.1f} s; trying another order")
    best_plan.planning_time = time.perf_counter() - t0
    if not best_plan.ok:
        explain(world, best_plan, planner.seeds if algorithm == "hssa" else None)
    return best_plan


def explain(world: World, plan: Plan, seeds: list | None = None, narrowest: bool = True) -> None:
    """Set each unsafe vehicle's `failure`: one line saying why (its goal unreachable at this
    clearance, with the narrowest gap that blocks it unless not `narrowest` (a bisection of
    seed searches); no passage found by the optimizer; its trajectory too close to an
    obstacle; separation not held, against whom and when)."""
    r = plan.radius
    shrunk: dict[float, World] = {}  # one world per trial radius: their seed graphs are shared
    for i, v in enumerate(plan.vehicles):
        if v.collision_free:
            continue
        if v.cost.gap > 0:
            seed = seeds[i] if seeds is not None else grid.shortest_path(world, v.start, v.goal, r)
            if seed is None:
                v.failure = (f"its goal is unreachable: no passage leads there for a vehicle of"
                             f" radius {r:g} (grid search)")
                if narrowest:
                    v.failure += _narrowest(world, v, r, shrunk)
                complete = grid.adaptive_graph(world, r).complete_to
                if complete > grid.SEED_CLEARANCE:
                    v.failure += (f" (this map's seed search is complete only to gaps"
                                  f" {complete:.3g} wider than 2 x radius: cell budget)")
            else:
                v.failure = (f"no passage found: the best route runs into an obstacle"
                             f" {v.cost.gap:.3g} from the goal (though the seed search found one"
                             f" {grid.length(seed):.3g} long)")
        else:
            v.failure = (f"its trajectory comes {v.clearance:.3g} from an obstacle, closer than"
                         f" the vehicle radius {r:g}")
    if not plan.separated:
        by_id = {v.id: v for v in plan.vehicles}
        for a in range(len(plan.vehicles)):
            for b in range(a + 1, len(plan.vehicles)):
                va, vb = plan.vehicles[a], plan.vehicles[b]
                s = min_separation([va.track, vb.track], ids=[va.id, vb.id])
                if s.distance >= plan.separation - 1e-9:
                    continue
                for me, other in ((va, vb), (vb, va)):
                    line = (f"separation not held: {s.distance:.3f} from vehicle {other.id} at"
                            f" t={s.t:.1f} s (required {plan.separation:g})")
                    if by_id[me.id].failure is None:
                        by_id[me.id].failure = line


def _narrowest(world: World, v, radius: float, shrunk: dict, steps: int = 6) -> str:
    """Where the way to v's goal is too narrow: the largest radius (bisection) at which the
    seed search still finds a route, and that route's tightest point, as a clause."""
    lo, hi, path = 0.0, radius, None
    complete = grid.adaptive_graph(world, radius).complete_to
    for _ in range(steps):
        mid = (lo + hi) / 2
        w_mid = shrunk.setdefault(mid, replace(world, radius=mid))
        p = grid.shortest_path(w_mid, v.start, v.goal, mid)
        if p is None:
            hi, complete = mid, grid.adaptive_graph(w_mid, mid).complete_to
        else:
            lo, path = mid, p
    if path is None:
        return ""
    pts = densify(path, 0.02)
    d = pack(world.obstacles, world.dim).lower_bounds(pts).min(axis=1)
    k = int(np.argmin(d))
    where = ", ".join(f"{c:.3g}" for c in pts[k])
    # the seed search finds every gap wider than 2 * radius + its graph's complete_to
    # (SEED_CLEARANCE unless the cell budget ran out): not found at `hi`, this one is at most
    # that wide
    return (f"; the narrowest gap on the way, near ({where}), is at most"
            f" {2 * hi + complete:.3g} wide: a vehicle of radius {lo:.3g} passes")
