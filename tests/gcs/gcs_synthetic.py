"""Plans built from hand-made polylines (smoothed corners), for tests that must not depend on
the optimizer: the same Plan type the planner produces, timed at constant cruise speed."""

from __future__ import annotations

import numpy as np

from geometry import densify
from planner.plan import CostBreakdown, Plan, VehiclePlan

# a small map whose two goals lie 0.3 apart with a required separation of 0.5: no plan of it
# can be safe
CLOSE = """
name = "close"
[bounds]
min = [0, 0, 0]
max = [4, 4, 2]
[vehicles]
starts = [[0.5, 1, 1], [0.5, 3, 1]]
goals = [[3.5, 2, 1], [3.5, 2.3, 1]]
"""


def rounded_corners(points, r: float = 0.3, n: int = 12) -> np.ndarray:
    """A polyline with each inner corner replaced by a quadratic Bezier arc (smooth curve)."""
    p = np.asarray(points, float)
    out = [p[0]]
    for a, b, c in zip(p[:-2], p[1:-1], p[2:]):
        u = b + (a - b) * min(r / np.linalg.norm(a - b), 0.5)
        w = b + (c - b) * min(r / np.linalg.norm(c - b), 0.5)
        s = np.linspace(0, 1, n)[:, None]
        out.extend((1 - s) ** 2 * u + 2 * s * (1 - s) * b + s**2 * w)
    out.append(p[-1])
    return np.asarray(out)


def vehicle_plan(vid: int, points, *, speed: float, delay: float = 0.0) -> VehiclePlan:
    xyz = densify(rounded_corners(points), 0.05)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(xyz, axis=0), axis=1))]
    t = delay + s / speed
    if delay > 0:
        t, xyz = np.r_[0.0, t], np.r_[xyz[:1], xyz]
    return VehiclePlan(
        id=vid, start=tuple(points[0]), goal=tuple(points[-1]),
        waypoints=np.asarray(points, float), t=t, xyz=xyz, departure_delay=delay,
        cost=CostBreakdown(total=float(s[-1]), fuel=float(s[-1]), divergence=0.0, gap=0.0),
        length=float(s[-1]), turning_points=len(points) - 2, clearance=1.0, collision_free=True,
    )


def make_plan(world, routes: dict[int, list], *, speed: float = 0.5,
              delays: dict[int, float] | None = None) -> Plan:
    delays = delays or {}
    return Plan(
        map=world.name, map_source=world.source, algorithm="synthetic", seed=None,
        cruise_speed=speed, radius=world.radius, separation=world.separation,
        vehicles=[vehicle_plan(v, pts, speed=speed, delay=delays.get(v, 0.0))
                  for v, pts in routes.items()],
    )


def map2_slalom(y: float, reverse: bool = False) -> list:
    """Over the low walls (z < 3.9) and under the high ones (z > 2.1) of map 2 at lateral y."""
    xs = [(0, 5), (1.5, 4.6), (2.9, 1.5), (4.1, 1.5), (5.9, 4.5), (7.1, 4.5), (8.9, 1.5),
          (10.1, 1.5), (11.9, 4.5), (13.1, 4.5), (14.9, 1.5), (16.1, 1.5), (17.9, 4.5),
          (19, 5)]
    pts = [(x, y, z) for x, z in xs]
    return pts[::-1] if reverse else pts
