"""Obstacle geometry: one model (boxes, balls, convex polytopes; shapes.py) and everything
derived from it, each in one place: the compiled kernels' arrays with the numpy membership
and distance bounds over them (packed.py), FCL objects with exact distances and polyline
clearance (exact.py), and landing heights (ground.py). tests/geometry holds every fast path
against FCL.

exact.py (and FCL with it) is imported on first use of its names: `import missions` and the
commands that never measure a distance do not load FCL."""

from .ground import support_height
from .packed import PackedObstacles, groups, pack
from .shapes import Ball, Box, Convex, Obstacle, outward, translated

__all__ = [
    "Ball", "Box", "Convex", "Obstacle", "ObstacleSet", "PackedObstacles", "densify", "fcl_object",
    "fcl_surface", "groups", "outward", "pack", "signed_distance", "support_height", "translated",
]

_EXACT = {"ObstacleSet", "densify", "fcl_object", "fcl_surface", "signed_distance"}


def __getattr__(name: str):
    if name in _EXACT:
        from . import exact

        return getattr(exact, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
