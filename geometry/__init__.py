"""Obstacle geometry: one model (boxes, balls, convex polytopes; shapes.py) and everything
derived from it, each in one place: the compiled kernels' arrays with the numpy membership
and distance bounds over them (packed.py), FCL objects with exact distances and polyline
clearance (exact.py), and landing heights (ground.py). tests/geometry holds every fast path
against FCL."""

from .exact import ObstacleSet, densify, fcl_object, fcl_surface, signed_distance
from .ground import support_height
from .packed import PackedObstacles, groups, pack
from .shapes import Ball, Box, Convex, Obstacle, outward

__all__ = [
    "Ball", "Box", "Convex", "Obstacle", "ObstacleSet", "PackedObstacles", "densify", "fcl_object",
    "fcl_surface", "groups", "outward", "pack", "signed_distance", "support_height",
]
