"""The route problem of Saxena & Dewangan, Section 3, and its cost (Eq. 9-12), vectorised.

A route is R = {S, a_1 ... a_K, G} (Eq. 8); the decision vector of one candidate is the K
intermediate waypoints flattened, so a population is an array (pop, K*dim).

C_total = P1*C_fuel + P2*C_divergence + P3*C_gap                                (Eq. 12)
  C_fuel       length flown (Eq. 9); a route that runs into an obstacle stops there.
  C_divergence number of turning points: interior points where the heading changes by more
               than `turn_threshold` (Eq. 10).
  C_gap        distance from where the route stopped to the goal (Eq. 11), 0 if it arrives.
Beyond the paper (documented in README): P4 * [route collided], so that no colliding route
can undercut a collision-free one by stopping just short of the goal, and
P5 * (worst separation shortfall) against vehicles already planned, flying at constant
speed from a synchronised start.

Obstacles are grown by the vehicle radius: boxes to boxes (conservative at edges), balls
exactly, convex polyhedra by offsetting their faces (conservative at edges). The inner loop
is compiled (kernels.py, one pass per candidate); FCL is only for verification (checks.py).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from geometry import PackedObstacles, pack
from missions import World

from . import kernels
from .plan import CostBreakdown


@dataclass(frozen=True, kw_only=True)
class Weights:
    fuel: float = 1.0  # P1 [per map unit]
    divergence: float = 0.1  # P2 [per turning point]
    gap: float = 10.0  # P3 [per map unit short of the goal]
    collision: float = 50.0  # P4 [once, if the route runs into an obstacle]
    separation: float = 100.0  # P5 [per map unit of separation shortfall]
    turn_threshold: float = 45.0  # [deg] heading change that makes a turning point


@dataclass(frozen=True, kw_only=True, eq=False)
class Traffic:
    """Other vehicles' positions on a time grid: pos (n, T, dim) valid where mask (n, T);
    `extra` (n,): clearance a row asks for beyond the separation (moving obstacles)."""

    dt: float  # [s]
    pos: np.ndarray
    mask: np.ndarray

    block: int = 32  # grid steps per bounding box (kernels.traffic_blocks)
    extra: np.ndarray | None = None  # [map units] (None: 0 for every row)

    def __post_init__(self):
        object.__setattr__(self, "pos", np.ascontiguousarray(self.pos, float))
        object.__setattr__(self, "mask", np.ascontiguousarray(self.mask, bool))

    @cached_property
    def grid(self) -> kernels.TrafficGrid:
        """As route_costs takes it, with the bounding box of each block of steps."""
        return kernels.TrafficGrid.of(self.pos, self.mask, self.block, self.dt, self.extra)

    @classmethod
    def none(cls, dim: int) -> Traffic:
        """Nobody else flying."""
        return cls(dt=1.0, pos=np.zeros((0, 0, dim)), mask=np.zeros((0, 0), bool))


def flyable_box(world: World, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Where a vehicle centre may be: [lo + r, hi - r], stretched to take in starts and
    goals placed on the world's boundary (map 2 has some)."""
    ends = np.array([p for v in world.vehicles for p in (v.start, v.goal)], float).reshape(-1, world.dim)
    lo = np.minimum(world.lo + radius, ends.min(axis=0, initial=np.inf))
    hi = np.maximum(world.hi - radius, ends.max(axis=0, initial=-np.inf))
    return lo, hi


class ObstacleArrays:
    """The world's obstacles grown by `radius`, as the compiled segment tests take them
    (`kernel`, geometry.pack). `bounded`: a segment with an end outside the flyable box
    counts as a hit at its start (so that polishing cannot move bends out of the world)."""

    def __init__(self, world: World, radius: float, bounded: bool = False):
        fly = flyable_box(world, radius) if bounded else None
        self.kernel: PackedObstacles = pack(world.obstacles, world.dim, radius, fly)
        self.lo, self.hi = self.kernel.fly_lo, self.kernel.fly_hi
        self.box_lo, self.box_hi = self.kernel.box_lo.T, self.kernel.box_hi.T  # (boxes, dim)
        self.ball_r = self.kernel.ball_r
        self.convex = self.kernel.polytopes()

    def contains(self, pts: np.ndarray, grow: float = 0.0) -> np.ndarray:
        """Which points (n, dim) lie inside a grown obstacle (grown by `grow` more)."""
        return self.kernel.contains(pts, grow)

    def first_hit(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """For segments a->b of shape (..., dim): the smallest t in [0, 1] where the segment
        enters an obstacle (or leaves a bounded world: 0), or inf where it does not."""
        a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float))
        shape = a.shape[:-1]
        # writeable too: a read-only view (np.broadcast_to) would be another compiled
        # signature to load from numba's cache (20-40 ms)
        flat = [np.require(x.reshape(-1, a.shape[-1]), requirements="CW") for x in (a, b)]
        return kernels.first_hits(*flat, self.kernel).reshape(shape)


class RouteProblem:
    """One vehicle's route from start to goal through K free waypoints."""

    def __init__(
        self,
        world: World,
        start,
        goal,
        *,
        k: int = 6,
        weights: Weights | None = None,
        radius: float | None = None,
        obstacles: ObstacleArrays | None = None,
        traffic: Traffic | None = None,
        separation: float = 0.0,
        speed: float = 0.5,
        delay: float = 0.0,
    ):
        self.world = world
        self.dim = world.dim
        self.k = k
        self.start = np.asarray(start, float)
        self.goal = np.asarray(goal, float)
        self.weights = weights or Weights()
        self.radius = world.radius if radius is None else radius
        self.obstacles = obstacles or ObstacleArrays(world, self.radius)
        self.traffic = traffic
        self.separation = separation
        self.speed = speed  # [map units / s]
        self.delay = delay  # [s] waits at start before leaving
        margin = min(self.radius, 0.49 * float(np.min(world.hi - world.lo)))
        self.lb = np.tile(world.lo + margin, k)
        self.ub = np.tile(world.hi - margin, k)
        self._cos_turn = float(np.cos(np.radians(self.weights.turn_threshold)))
        w = self.weights
        tr = traffic or Traffic.none(self.dim)
        self._spec = kernels.RouteSpec.of(
            self.start, self.goal, self._cos_turn, [w.fuel, w.divergence, w.gap, w.collision, w.separation],
            delay=delay, speed=speed, separation=separation,
        )
        self._traffic = tr.grid

    def at_delay(self, delay: float, clear_only: bool = False) -> RouteProblem:
        """The same problem leaving after `delay` instead (same traffic, no new arrays).
        `clear_only`: its separation term tells only whether a candidate keeps the
        separation (0) or not (> 0, a lower bound of the shortfall): faster."""
        other = copy.copy(self)
        other.delay = float(delay)
        other._spec = self._spec._replace(delay=float(delay), enough=0.0 if clear_only else np.inf)
        return other

    @property
    def n_var(self) -> int:
        return self.k * self.dim

    def routes(self, x: np.ndarray) -> np.ndarray:
        """(pop, K*dim) decision vectors -> (pop, K+2, dim) routes with start and goal."""
        x = np.atleast_2d(x)
        p = x.shape[0]
        mid = x.reshape(p, self.k, self.dim)
        s = np.broadcast_to(self.start, (p, 1, self.dim))
        g = np.broadcast_to(self.goal, (p, 1, self.dim))
        return np.concatenate([s, mid, g], axis=1)

    def _columns(self, x: np.ndarray) -> np.ndarray:
        """(pop, 6): fuel, turning points, gap, collided, separation shortfall, and the total
        weighted by P1-P5 (compiled)."""
        if not (isinstance(x, np.ndarray) and x.ndim == 2 and x.dtype == float and x.flags.c_contiguous):
            x = np.ascontiguousarray(np.atleast_2d(x), dtype=float)
        return kernels.route_costs(x, self._spec, self.obstacles.kernel, self._traffic)

    def terms(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Every cost term for a whole population, each of shape (pop,)."""
        out = self._columns(x)
        return {"fuel": out[:, 0], "divergence": out[:, 1], "gap": out[:, 2],
                "collided": out[:, 3] > 0, "separation": out[:, 4]}

    def __call__(self, x: np.ndarray) -> np.ndarray:
        """Total cost of each candidate: shape (pop,)."""
        return self._columns(x)[:, 5]

    def breakdown(self, x: np.ndarray) -> CostBreakdown:
        t = {k: float(v[0]) for k, v in self.terms(np.atleast_2d(x)).items()}
        total = float(self(np.atleast_2d(x))[0])
        return CostBreakdown(
            total=total, fuel=t["fuel"], divergence=t["divergence"], gap=t["gap"],
            separation=t["separation"],
        )

    def straight_line(self) -> np.ndarray:
        """The K waypoints evenly spaced on the straight line start -> goal."""
        s = np.linspace(0, 1, self.k + 2)[1:-1, None]
        return (self.start + s * (self.goal - self.start)).ravel()
