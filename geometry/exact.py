"""The obstacles as FCL objects: exact (signed) distances, and the clearance of polylines.

One builder (`fcl_object`) for every use: the checks on what will be flown, the simulator's
continuous collisions and the shapes' own `distance`. A 2D obstacle becomes a vertical prism
z in [-1, 1] (a circle a cylinder) and 2D points are probed at z = PROBE_Z, where the distance
to the prism is the 2D distance. Not at z = 0: FCL 0.7's GJK returns distances up to 0.5 too
large for a point on a polytope prism's mid-plane (tests/geometry shows it; 3D prisms, such
as World.embedded makes, have the same trap at their mid-height). FCL objects are built once
and reused (creating them leaks).

Distances are FCL's unsigned ones (exact for balls and boxes, GJK's to ~1e-13 for
polytopes); inside an obstacle, where FCL's signed distance (libccd's EPA) is off by up to
4e-4 for a ball and can abort the process near a surface, the depth is the model's own,
exact for every shape (PackedObstacles.lower_bounds).
"""

from __future__ import annotations

import weakref

import fcl
import numpy as np

from .packed import groups, pack
from .shapes import Ball, Box, Convex, outward

_REQUEST = fcl.DistanceRequest()  # unsigned: -1 on overlap


def fcl_object(o) -> fcl.CollisionObject:
    """The FCL collision object of one obstacle (2D ones as prisms about z = 0)."""
    if isinstance(o, Box):
        lo, hi = np.asarray(o.lo, float), np.asarray(o.hi, float)
        if lo.size == 2:
            lo, hi = np.r_[lo, -1.0], np.r_[hi, 1.0]
        return fcl.CollisionObject(fcl.Box(*(hi - lo)), fcl.Transform((lo + hi) / 2))
    if isinstance(o, Ball):
        if o.center.size == 2:
            geom, centre = fcl.Cylinder(float(o.radius), 2.0), np.r_[o.center, 0.0]
            return fcl.CollisionObject(geom, fcl.Transform(centre))
        return fcl.CollisionObject(fcl.Sphere(float(o.radius)), fcl.Transform(np.asarray(o.center, float)))
    if isinstance(o, Convex):
        verts, faces = np.asarray(o.vertices, float), o.faces
        if verts.shape[1] == 2:
            from scipy.spatial import ConvexHull

            ring = verts[o.hull.vertices]
            n = len(ring)
            verts = np.r_[np.c_[ring, -np.ones(n)], np.c_[ring, np.ones(n)]]
            hull = ConvexHull(verts)
            faces = outward(verts, hull.simplices, hull.equations[:, :-1])
        flat = np.c_[np.full(len(faces), 3), faces].ravel().astype(np.int64)
        return fcl.CollisionObject(fcl.Convex(verts, len(faces), flat), fcl.Transform())
    raise TypeError(f"unknown obstacle {o!r}")


PROBE_Z = 0.5  # where 2D points are probed, inside the prisms' z range but off their mid-plane


def _lift(p) -> np.ndarray:
    p = np.asarray(p, float)
    return np.r_[p, PROBE_Z] if p.size == 2 else p


_SINGLE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def signed_distance(o, p) -> float:
    """Distance from point p to obstacle o, negative depth inside (its FCL object, cached)."""
    one = _SINGLE.get(o)
    if one is None:
        one = _SINGLE[o] = ObstacleSet([o])
    return one.distance(p, 0)


class ObstacleSet:
    """Obstacles as FCL objects with their bounding boxes, built once for many queries."""

    def __init__(self, obstacles):
        self.obstacles = tuple(obstacles)
        self.objects = [fcl_object(o) for o in self.obstacles]
        dim = self.obstacles[0].aabb[0].size if self.obstacles else 3
        self.lo = np.array([o.aabb[0] for o in self.obstacles], float).reshape(-1, dim)
        self.hi = np.array([o.aabb[1] for o in self.obstacles], float).reshape(-1, dim)
        self._packed = pack(self.obstacles, dim)
        self._order = groups(self.obstacles)
        self._probe = fcl.CollisionObject(fcl.Sphere(0.0), fcl.Transform())

    def __len__(self) -> int:
        return len(self.objects)

    def distance(self, p, k: int) -> float:
        """Signed distance from point p to obstacle k (negative depth inside)."""
        self._probe.setTranslation(_lift(p))
        d = float(fcl.distance(self._probe, self.objects[k], _REQUEST, fcl.DistanceResult()))
        if d > 0:
            return d
        return float(self.lower_bounds(np.asarray(p, float)[None])[0, k])  # exact inside

    def point_clearance(self, p) -> tuple[float, int]:
        """Signed distance from p to the nearest obstacle surface and its index (-1: none)."""
        best, which = np.inf, -1
        for k in range(len(self.objects)):
            d = self.distance(p, k)
            if d < best:
                best, which = d, k
        return float(best), which

    def lower_bounds(self, pts: np.ndarray) -> np.ndarray:
        """(n, m) lower bounds of the distance from each point to each obstacle (numpy)."""
        out = np.empty((len(pts), len(self.objects)))
        out[:, self._order] = self._packed.lower_bounds(pts)
        return out

    def path_clearance(self, xyz: np.ndarray, step: float = 0.02) -> float:
        """Minimum clearance along a polyline sampled every `step` map units. FCL computes
        the distances that can decide it: (sample, obstacle) pairs in order of the lower
        bound, until the bound reaches the least FCL distance found."""
        pts = densify(np.asarray(xyz, float), step)
        if not self.objects or len(pts) == 0:
            return np.inf
        bound = self.lower_bounds(pts).ravel()  # (n * m,)
        m = len(self.objects)
        best = np.inf
        while True:
            flat = int(np.argmin(bound))
            if bound[flat] >= best:
                break
            i, k = divmod(flat, m)
            best = min(best, self.distance(pts[i], k))
            bound[flat] = np.inf
        return float(best)


def densify(xyz: np.ndarray, step: float) -> np.ndarray:
    """Insert points so consecutive points of the polyline are at most `step` apart."""
    xyz = np.asarray(xyz, float)
    if len(xyz) < 2:
        return xyz
    legs = np.diff(xyz, axis=0)
    n = np.maximum(1, np.ceil(np.linalg.norm(legs, axis=1) / step)).astype(int)
    leg = np.repeat(np.arange(len(legs)), n)  # which leg each new point is on
    first = np.r_[0, np.cumsum(n)[:-1]]
    frac = (np.arange(n.sum()) - first[leg] + 1) / n[leg]  # (0, 1] along its leg
    return np.vstack([xyz[:1], xyz[leg] + frac[:, None] * legs[leg]])
