"""Continuous collision checks with python-fcl: the vehicle is a sphere swept along each
physics step (a capsule), tested against every obstacle's FCL object (geometry.ObstacleSet);
an obstacle that appears, moves at a constant velocity and goes (a scenario's) the same way
in its own frame, over the part of the step it is there; vehicle against vehicle by the exact
closest approach of two linear motions over the step.

A cheap numpy AABB test picks the obstacles a step can touch; the probes are built once and
moved with setTranslation/setRotation (creating FCL objects leaks memory).
"""

from __future__ import annotations

import math
from collections import OrderedDict

import fcl
import numpy as np

from geometry import ObstacleSet

MIN_RADIUS = 0.01  # [map units] FCL needs a positive radius (the 2D map's vehicle is a point)
CAPSULE_CACHE = 256  # capsule objects kept, keyed by exact length
BISECT_STEPS = 30  # contact-time bisection (2^-30 of a step)


def _rotation_z_to(d: np.ndarray) -> np.ndarray:
    """A rotation matrix whose z axis is the unit vector d."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, d)
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    return np.column_stack([u, v, d])


class SweptSphere:
    """A sphere of `radius` swept along moves, against the (3D) obstacles."""

    def __init__(self, obstacles, radius: float):
        self.radius = max(float(radius), MIN_RADIUS)
        solids = ObstacleSet(obstacles)
        self.objects, self.lo, self.hi = solids.objects, solids.lo, solids.hi
        self._sphere = fcl.CollisionObject(fcl.Sphere(self.radius), fcl.Transform())
        self._capsules: OrderedDict[float, fcl.CollisionObject] = OrderedDict()
        self._request = fcl.CollisionRequest()

    def _capsule(self, length: float) -> fcl.CollisionObject:
        obj = self._capsules.get(length)
        if obj is None:
            obj = fcl.CollisionObject(fcl.Capsule(self.radius, length), fcl.Transform())
            self._capsules[length] = obj
            if len(self._capsules) > CAPSULE_CACHE:
                self._capsules.popitem(last=False)
        else:
            self._capsules.move_to_end(length)
        return obj

    def _swept_hits(self, p0: np.ndarray, p1: np.ndarray, index: int) -> bool:
        seg = p1 - p0
        length = float(np.sqrt(seg @ seg))
        if length < 1e-9:
            probe = self._sphere
            probe.setTranslation(np.asarray(p1, float))
        else:
            probe = self._capsule(length)
            probe.setRotation(_rotation_z_to(seg / length))
            probe.setTranslation(np.asarray((p0 + p1) / 2, float))
        return fcl.collide(probe, self.objects[index], self._request, fcl.CollisionResult()) > 0

    def hits(self, p0: np.ndarray, p1: np.ndarray) -> list[tuple[int, int, float]]:
        """For K moves p0[k] -> p1[k] (arrays (K, 3)): (k, obstacle index, contact time in
        [0, 1] of the step) of each move's first obstacle contact."""
        if not self.objects or len(p0) == 0:
            return []
        r = self.radius
        lo = np.minimum(p0, p1) - r
        hi = np.maximum(p0, p1) + r
        near = np.all((lo[:, None, :] <= self.hi[None]) & (hi[:, None, :] >= self.lo[None]), axis=2)
        if not near.any():
            return []
        out = []
        for k in np.flatnonzero(near.any(axis=1)):
            best = None
            for j in np.flatnonzero(near[k]):
                if self._swept_hits(p0[k], p1[k], j):
                    t = self._contact_time(p0[k], p1[k], j)
                    if best is None or t < best[1]:
                        best = (int(j), t)
            if best is not None:
                out.append((int(k), best[0], best[1]))
        return out

    def _contact_time(self, p0: np.ndarray, p1: np.ndarray, index: int) -> float:
        if self._swept_hits(p0, p0, index):
            return 0.0
        lo, hi = 0.0, 1.0  # swept p0 -> p0 + t (p1 - p0) is free at lo, touches at hi
        for _ in range(BISECT_STEPS):
            mid = (lo + hi) / 2
            if self._swept_hits(p0, p0 + mid * (p1 - p0), index):
                hi = mid
            else:
                lo = mid
        return lo


class TimedObstacle:
    """An obstacle that is there for t_on <= t < t_off, at `shape` translated by
    velocity x (t - t_on) (times on any one clock, the caller's)."""

    def __init__(self, shape, radius: float, *, velocity, t_on: float, t_off: float = np.inf):
        self.shape, self.t_on, self.t_off = shape, float(t_on), float(t_off)
        self.velocity = np.asarray(velocity, float)
        self.moving = bool(np.any(self.velocity != 0))
        self._swept = SweptSphere([shape], radius)

    def hits(self, t0: float, dt: float, p0: np.ndarray,
             p1: np.ndarray) -> list[tuple[int, float]]:
        """For K moves p0[k] -> p1[k] during [t0, t0 + dt]: (k, contact time in [0, 1] of the
        step) of each that touches it. In its frame a move is still a straight line, so this
        is the static sweep over the part of the step it is there."""
        lo, hi = max(t0, self.t_on), min(t0 + dt, self.t_off)
        if hi <= lo or len(p0) == 0:
            return []
        a, b = (lo - t0) / dt, (hi - t0) / dt
        q0 = p0 + a * (p1 - p0) - self.velocity * (lo - self.t_on)
        q1 = p0 + b * (p1 - p0) - self.velocity * (hi - self.t_on)
        return [(k, a + s * (b - a)) for k, _, s in self._swept.hits(q0, q1)]


_PAIRS: dict[int, tuple[np.ndarray, np.ndarray]] = {}


def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    if n not in _PAIRS:
        _PAIRS[n] = np.triu_indices(n, 1)
    return _PAIRS[n]


def vehicle_contacts(p0: np.ndarray, p1: np.ndarray, moving: np.ndarray,
                     radius: float) -> list[tuple[int, int, float]]:
    """Pairs (i, j, t) of vehicles whose spheres come within 2*radius during the step,
    each moving linearly p0 -> p1 over t in [0, 1]; only pairs with a moving member."""
    n = len(p0)
    if n < 2 or radius <= 0 or not moving.any():
        return []
    i, j = _pairs(n)
    lim2 = (2.0 * radius) ** 2
    d0 = p0[i] - p0[j]
    dv = (p1[i] - p0[i]) - (p1[j] - p0[j])
    a = (dv * dv).sum(axis=1)
    b = (d0 * dv).sum(axis=1)
    c0 = (d0 * d0).sum(axis=1)
    # closest approach over the step: at t* = clip(-b / a), |d0 + t dv|^2 = c0 + 2 b t + a t^2
    t = np.clip(-b / np.maximum(a, 1e-300), 0.0, 1.0)
    closest2 = c0 + t * (2.0 * b + a * t)
    hit = (closest2 < lim2) & (c0 >= lim2) & (moving[i] | moving[j])  # new contacts only
    if not hit.any():
        return []
    out = []
    for k in np.flatnonzero(hit):
        # first time |d0 + t dv| = 2 r: a t^2 + 2 b t + (c0 - lim2) = 0, smaller root
        ak, bk = float(a[k]), float(b[k])
        disc = max(bk * bk - ak * (float(c0[k]) - lim2), 0.0)
        tc = (-bk - disc**0.5) / ak if ak > 0 else 0.0
        out.append((int(i[k]), int(j[k]), min(max(tc, 0.0), 1.0)))
    return out


def _path_lengths(p0: list, p1: list) -> list[float]:
    """Each vehicle's squared path length over the step, in python floats (numpy's
    ((d * d).sum(axis=1)) numbers: the same sums in the same order)."""
    out = []
    for (x0, y0, z0), (x1, y1, z1) in zip(p0, p1, strict=True):
        dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
        out.append(dx * dx + dy * dy + dz * dz)
    return out


class VehicleContacts:
    """vehicle_contacts() step after step, skipped while no pair can be near: after a full
    check it keeps the smallest gap between the spheres at the step's end; a pair closes by
    at most the two vehicles' path lengths since, so while twice the longest move of each
    step summed stays below that gap, there is no contact to find (the same answer, cheaper).
    A position that did not continue from the last step's end forces the full check."""

    TOLERANCE = 1e-6  # [map units] kept off the gap (rounding in the closest-approach test)

    def __init__(self, radius: float):
        self.radius = radius
        self._last: list | None = None  # p1 of the last step (lists: cheaper than numpy)
        self._gap = -np.inf  # [map units] smallest sphere gap at the last full check
        self._spent = np.inf  # [map units] closing bound since

    def __call__(self, p0: np.ndarray, p1: np.ndarray,
                 moving: np.ndarray) -> list[tuple[int, int, float]]:
        a, b = p0.tolist(), p1.tolist()
        if a == self._last:  # nothing jumped (a NaN never compares equal, as in numpy)
            lengths = _path_lengths(a, b)
            longest = max(lengths) if not math.isnan(sum(lengths)) else math.nan  # numpy's
            self._spent += 2.0 * math.sqrt(longest)
        else:
            self._spent = np.inf
        self._last = b
        if self._spent < self._gap:
            return []
        out = vehicle_contacts(p0, p1, moving, self.radius)
        if len(p1) >= 2:
            i, j = _pairs(len(p1))
            dd = p1[i] - p1[j]
            self._gap = float(np.sqrt((dd * dd).sum(axis=1).min())) - 2.0 * self.radius \
                - self.TOLERANCE
            self._spent = 0.0
        return out


class ObstacleContacts:
    """SweptSphere.hits() for the moving vehicles step after step, skipped while none can be
    near an obstacle's box: after a full check it keeps each vehicle's clearance, the
    farthest any axis of its sphere's box is off each obstacle's box, nearest obstacle;
    while every moving vehicle's path length since stays below its own, no swept box can
    reach an obstacle's (the same answer, cheaper). A position that did not continue from
    the last step's end forces the full check."""

    TOLERANCE = 1e-6  # [map units]

    def __init__(self, swept: SweptSphere):
        self.swept = swept
        self._last: list | None = None  # p1 of the last step (lists: cheaper than numpy)
        self._clear: list[float] = []  # [map units] per vehicle, at the last check
        self._spent: list[float] = []  # [map units] path length since

    def __call__(self, p0: np.ndarray, p1: np.ndarray,
                 moving: np.ndarray) -> list[tuple[int, int, float]]:
        """(vehicle index, obstacle index, contact time in [0, 1]) as SweptSphere.hits."""
        a, b = p0.tolist(), p1.tolist()
        self._last, last = b, self._last
        if a == last:  # nothing jumped (a NaN never compares equal, as in numpy)
            spent, clear = self._spent, self._clear
            for k, length in enumerate(_path_lengths(a, b)):
                spent[k] += math.sqrt(length)
            if all(s < c for s, c, m in zip(spent, clear, moving.tolist()) if m):
                return []
        idx = np.flatnonzero(moving)
        out = [(int(idx[k]), j, t) for k, j, t in self.swept.hits(p0[idx], p1[idx])]
        s, r = self.swept, self.swept.radius
        if s.objects:
            sep = np.maximum(s.lo[None] - r - p1[:, None], p1[:, None] - s.hi[None] - r)
            self._clear = (sep.max(axis=2).min(axis=1) - self.TOLERANCE).tolist()
        else:
            self._clear = [math.inf] * len(p1)
        self._spent = [0.0] * len(p1)
        return out
