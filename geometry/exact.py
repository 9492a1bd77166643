"""The obstacles as FCL objects: exact (signed) distances, and the clearance of polylines.

Built here for every use (the checks on what will be flown, the simulator's continuous
collisions, the shapes' own `distance`): `fcl_object` the solid of each obstacle, faces wound
outward, and `fcl_surface` a polytope's surface mesh (for distances, below). A 2D obstacle
becomes a vertical prism z in [-1, 1] (a circle a cylinder) and 2D points are probed at
z = 0, where the distance to the prism is the 2D distance. FCL objects are built once and
reused (creating them leaks).

Distances are FCL's unsigned ones: exact for balls and boxes; for a polytope, to the
triangle mesh of its surface (`fcl_surface`, a BVHModel), because fcl.Convex's GJK returns
distances up to 0.5 too large from points on the mid-plane of a prism (as World.embedded
makes of 2D obstacles, flown at exactly that height; tests/geometry shows it). Inside an
obstacle, where FCL's signed distance (libccd's EPA) is off by up to 4e-4 for a ball and can
abort the process near a surface, the depth is the model's own, exact for every shape
(PackedObstacles.lower_bounds). Collisions (the simulator's swept spheres) use the solid
fcl.Convex, which a body wholly inside still collides with.
"""

from __future__ import annotations

import weakref

import fcl
import numpy as np

from .packed import groups, pack
from .shapes import Ball, Box, Convex, outward

_REQUEST = fcl.DistanceRequest()  # unsigned: -1 on overlap
# fcl.distance returns the query's distance; it copies it into its result, with the nearest
# points and both objects, only if below the result's minimum: this result at -inf is never
# written, and that copy, about two thirds of a point's query, is not made (nothing reads it)
_UNRECORDED = fcl.DistanceResult(-np.inf)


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
        verts, faces = _mesh(o)
        flat = np.c_[np.full(len(faces), 3), faces].ravel().astype(np.int64)
        return fcl.CollisionObject(fcl.Convex(verts, len(faces), flat), fcl.Transform())
    raise TypeError(f"unknown obstacle {o!r}")


def fcl_surface(o: Convex) -> fcl.CollisionObject:
    """What distances to a polytope are measured to: the mesh of its surface."""
    verts, faces = _mesh(o)
    mesh = fcl.BVHModel()
    mesh.beginModel(len(verts), len(faces))
    mesh.addSubModel(verts, faces.astype(np.int32))
    mesh.endModel()
    return fcl.CollisionObject(mesh, fcl.Transform())


def _mesh(o: Convex) -> tuple[np.ndarray, np.ndarray]:
    """A polytope's vertices and outward-wound triangles in 3D (a 2D polygon as its prism)."""
    verts, faces = np.asarray(o.vertices, float), o.faces
    if verts.shape[1] == 2:
        from scipy.spatial import ConvexHull

        ring = verts[o.hull.vertices]
        n = len(ring)
        verts = np.r_[np.c_[ring, -np.ones(n)], np.c_[ring, np.ones(n)]]
        hull = ConvexHull(verts)
        faces = outward(verts, hull.simplices, hull.equations[:, :-1])
    return verts, faces


def _lift(p) -> np.ndarray:
    p = np.asarray(p, float)
    return np.array((p[0], p[1], 0.0)) if p.size == 2 else p  # (np.r_: ten times the time)


_SINGLE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def signed_distance(o, p) -> float:
    """Distance from point p to obstacle o, negative depth inside (its ObstacleSet, cached)."""
    one = _SINGLE.get(o)
    if one is None:
        one = _SINGLE[o] = ObstacleSet([o])
    return one.distance(p, 0)


class ObstacleSet:
    """Obstacles as FCL objects with their bounding boxes, built once for many queries."""

    def __init__(self, obstacles):
        self.obstacles = tuple(obstacles)
        self.objects = [fcl_object(o) for o in self.obstacles]  # solids, for collisions
        self._surfaces = [fcl_surface(o) if isinstance(o, Convex) else obj  # for distances
                          for o, obj in zip(self.obstacles, self.objects)]
        dim = self.obstacles[0].aabb[0].size if self.obstacles else 3
        self.lo = np.array([o.aabb[0] for o in self.obstacles], float).reshape(-1, dim)
        self.hi = np.array([o.aabb[1] for o in self.obstacles], float).reshape(-1, dim)
        self._packed = pack(self.obstacles, dim)
        self._order = groups(self.obstacles)
        self._probe = fcl.CollisionObject(fcl.Sphere(0.0), fcl.Transform())

    def __len__(self) -> int:
        return len(self.objects)

    def _distance(self, p, k: int, bound: float) -> float:
        """Signed distance from p to obstacle k, given its lower bound: that is the exact
        depth inside (bound <= 0), FCL measures outside."""
        if bound <= 0:
            return float(bound)
        self._probe.setTranslation(_lift(p))
        return float(fcl.distance(self._probe, self._surfaces[k], _REQUEST, _UNRECORDED))

    def distance(self, p, k: int) -> float:
        """Signed distance from point p to obstacle k (negative depth inside)."""
        return self._distance(p, k, self.lower_bounds(np.asarray(p, float)[None])[0, k])

    def point_clearance(self, p) -> tuple[float, int]:
        """Signed distance from p to the nearest obstacle surface and its index (-1: none)."""
        best, which = np.inf, -1
        bounds = self.lower_bounds(np.asarray(p, float)[None])[0]
        for k in range(len(self.objects)):
            d = self._distance(p, k, bounds[k])
            if d < best:
                best, which = d, k
        return float(best), which

    def point_clearances(self, pts) -> np.ndarray:
        """point_clearance(p)[0] of each point p of pts (n, dim): the lower bounds of all
        points at once, which are the distances to boxes and balls; FCL asked only for a
        convex obstacle's points whose bound is below the least distance found so far (the
        others cannot be nearer)."""
        pts = np.asarray(pts, float)
        out = np.full(len(pts), np.inf)
        if not self.objects or not len(pts):
            return out
        bounds = self.lower_bounds(pts)
        convex = np.array([isinstance(o, Convex) for o in self.obstacles])
        if not convex.all():
            out = bounds[:, ~convex].min(axis=1)
        for k in np.flatnonzero(convex):
            for i in np.flatnonzero(bounds[:, k] < out):
                out[i] = min(out[i], self._distance(pts[i], int(k), float(bounds[i, k])))
        return out

    def lower_bounds(self, pts: np.ndarray) -> np.ndarray:
        """(n, m) lower bounds of the distance from each point to each obstacle (numpy)."""
        out = np.empty((len(pts), len(self.objects)))
        out[:, self._order] = self._packed.lower_bounds(pts)
        return out

    def path_clearance(self, xyz: np.ndarray, step: float = 0.02, exact: bool = False) -> float:
        """Minimum clearance along a polyline sampled every `step` map units. FCL computes
        the distances that can decide it: (sample, obstacle) pairs in order of the lower
        bound, until the bound reaches the least FCL distance found. `exact`: then each segment
        that may come nearer than that to an obstacle (between two samples a distance falls
        at most half their spacing below theirs) is searched for its least distance to it
        (convex along a straight segment): the polyline's own minimum, to 1e-9."""
        pts = densify(np.asarray(xyz, float), step)
        if not self.objects or len(pts) == 0:
            return np.inf
        bounds = self.lower_bounds(pts)  # (n, m)
        bound = bounds.ravel().copy()
        m = len(self.objects)
        best = np.inf
        while True:
            flat = int(np.argmin(bound))
            if bound[flat] >= best:
                break
            i, k = divmod(flat, m)
            best = min(best, self._distance(pts[i], k, bound[flat]))
            bound[flat] = np.inf
        if not exact or len(pts) < 2 or not np.isfinite(best):
            return float(best)
        xyz = np.asarray(xyz, float)
        legs = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
        n = np.maximum(1, np.ceil(legs / step)).astype(int)  # densify's pieces per segment
        first = np.r_[0, np.cumsum(n)]  # segment j: points first[j] .. first[j + 1]
        near = np.minimum(np.minimum.reduceat(bounds, first[:-1], axis=0), bounds[first[1:]])
        for i, k in zip(*np.nonzero(near - (legs / n)[:, None] / 2 < best)):
            best = min(best, self._least_on(xyz[i], xyz[i + 1], int(k)))
        return float(best)

    def _least_on(self, a: np.ndarray, b: np.ndarray, k: int) -> float:
        """The least signed distance from the segment a-b to obstacle k (golden-section search:
        the distance to a convex shape is convex along a line)."""
        g = (np.sqrt(5.0) - 1) / 2
        lo, hi = 0.0, 1.0
        f = lambda u: self.distance(a + u * (b - a), k)  # noqa: E731
        x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
        f1, f2 = f(x1), f(x2)
        length = float(np.linalg.norm(b - a))
        while (hi - lo) * length > 1e-9:
            if f1 <= f2:
                hi, x2, f2 = x2, x1, f1
                x1 = hi - g * (hi - lo)
                f1 = f(x1)
            else:
                lo, x1, f1 = x1, x2, f2
                x2 = lo + g * (hi - lo)
                f2 = f(x2)
        return min(f1, f2, f(0.0), f(1.0))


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
