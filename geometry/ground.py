"""Where a vehicle comes to rest when it lands: on the floor or on an obstacle's top."""

from __future__ import annotations


def support_height(obstacles, xy, radius: float, ceiling: float, floor: float) -> float:
    """The height a sphere of `radius` descending at xy rests on, by bounding boxes: the
    highest obstacle top at most `ceiling` whose footprint, grown by `radius`, covers xy
    (conservative: never below the obstacle's surface), else `floor`."""
    z = float(floor)
    for o in obstacles:
        lo, hi = o.aabb
        if lo[0] - radius <= xy[0] <= hi[0] + radius and lo[1] - radius <= xy[1] <= hi[1] + radius \
                and hi[2] <= ceiling:
            z = max(z, float(hi[2]))
    return z
