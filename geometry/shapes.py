"""The obstacle model: axis-aligned boxes, balls and convex polytopes, in 2D or 3D.

Maps load into these (missions.loader); everything the planner, the checks and the simulator
need of an obstacle is derived from them in this package: the compiled kernels' arrays
(packed.py), FCL objects and exact distances (exact.py), landing heights (ground.py).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np


def _arr(v) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    a.setflags(write=False)
    return a


class _Shape:
    def distance(self, p) -> float:
        """Euclidean distance from point p to the solid, negative depth inside (FCL)."""
        from .exact import signed_distance

        return signed_distance(self, p)


@dataclass(frozen=True, kw_only=True, eq=False)
class Box(_Shape):
    """Axis-aligned cuboid given by two opposite corners (the paper's Table 3)."""

    lo: np.ndarray
    hi: np.ndarray
    name: str = ""

    kind = "box"

    def __post_init__(self):
        object.__setattr__(self, "lo", _arr(self.lo))
        object.__setattr__(self, "hi", _arr(self.hi))

    @property
    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        return self.lo, self.hi


@dataclass(frozen=True, kw_only=True, eq=False)
class Ball(_Shape):
    """A circle (2D) or sphere (3D)."""

    center: np.ndarray
    radius: float
    name: str = ""

    kind = "ball"

    def __post_init__(self):
        object.__setattr__(self, "center", _arr(self.center))

    @property
    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        return self.center - self.radius, self.center + self.radius


@dataclass(frozen=True, kw_only=True, eq=False)
class Convex(_Shape):
    """A convex polyhedron (polygon in 2D) given by its vertices: the irregular obstacles."""

    vertices: np.ndarray
    name: str = ""

    kind = "convex"

    def __post_init__(self):
        object.__setattr__(self, "vertices", _arr(self.vertices))

    @property
    def aabb(self) -> tuple[np.ndarray, np.ndarray]:
        return self.vertices.min(axis=0), self.vertices.max(axis=0)

    @cached_property
    def hull(self):
        from scipy.spatial import ConvexHull

        return ConvexHull(self.vertices)

    @cached_property
    def halfspaces(self) -> tuple[np.ndarray, np.ndarray]:
        """(A, b) with unit normals: the solid is {x : A x <= b}."""
        eq = self.hull.equations
        return eq[:, :-1].copy(), -eq[:, -1].copy()

    @cached_property
    def faces(self) -> np.ndarray:
        """Triangles as vertex indices wound counter-clockwise seen from outside (3D), or
        the polygon's edges (2D)."""
        return outward(self.vertices, self.hull.simplices, self.hull.equations[:, :-1])


def outward(vertices: np.ndarray, simplices: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Hull triangles re-wound so that (b - a) x (c - a) points along each facet's outward
    normal (qhull leaves the winding arbitrary); 2D edges are returned as they are."""
    f = np.asarray(simplices, np.int64)
    if f.shape[1] != 3:
        return f
    a, b, c = (vertices[f[:, k]] for k in range(3))
    flip = np.einsum("ij,ij->i", np.cross(b - a, c - a), normals) < 0
    f = f.copy()
    f[flip] = f[flip][:, [0, 2, 1]]
    return f


Obstacle = Box | Ball | Convex


def translated(o: Obstacle, offset) -> Obstacle:
    """The same obstacle moved by `offset` (a moving obstacle where it is at some time)."""
    d = np.asarray(offset, float)
    if isinstance(o, Box):
        return Box(lo=o.lo + d, hi=o.hi + d, name=o.name)
    if isinstance(o, Ball):
        return Ball(center=o.center + d, radius=o.radius, name=o.name)
    return Convex(vertices=o.vertices + d, name=o.name)
