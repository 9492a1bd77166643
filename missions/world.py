"""The world a mission flies in: bounds, obstacles, vehicles' starts and goals, geodetic home.

Coordinates are map units with x east, y north, z up. A 2D world (the paper's Table 4) has
points of length 2 and flies at `altitude`; `World.embedded()` turns it into a 3D world for
the simulator and the ground station. The obstacle shapes are geometry's (`geometry.shapes`),
re-exported here and from `missions`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from geometry.shapes import Ball, Box, Convex, Obstacle

# ArduPilot SITL's default location (CMAC, Canberra): users recognise it on a map.
DEFAULT_HOME = (-35.363262, 149.165237, 584.0)  # [deg, deg, m AMSL]
DEFAULT_SCALE = 10.0  # [m per map unit]
DEFAULT_RADIUS = 0.1  # [map units] vehicle sphere radius (clearance to obstacles)
DEFAULT_SEPARATION = 0.5  # [map units] minimum centre distance between two vehicles
DEFAULT_ALTITUDE = 1.0  # [map units] flight altitude of a 2D map


def _arr(v) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, kw_only=True)
class Vehicle:
    """One vehicle's task: fly from start to goal. `id` is 1-based (= MAVLink system id)."""

    id: int
    start: tuple[float, ...]
    goal: tuple[float, ...]


@dataclass(frozen=True, kw_only=True)
class GeoHome:
    """Where map coordinate (0, 0, 0) is on Earth, and how big a map unit is."""

    lat: float = DEFAULT_HOME[0]  # [deg]
    lon: float = DEFAULT_HOME[1]  # [deg]
    alt: float = DEFAULT_HOME[2]  # [m AMSL]
    scale: float = DEFAULT_SCALE  # [m per map unit]


@dataclass(frozen=True, kw_only=True, eq=False)
class World:
    name: str
    lo: np.ndarray
    hi: np.ndarray
    obstacles: tuple[Obstacle, ...] = ()
    vehicles: tuple[Vehicle, ...] = ()
    radius: float = DEFAULT_RADIUS  # [map units]
    separation: float = DEFAULT_SEPARATION  # [map units]
    altitude: float = DEFAULT_ALTITUDE  # [map units] used by 2D maps only
    geo: GeoHome = field(default_factory=GeoHome)
    description: str = ""
    source: str = ""  # file the world was read from

    def __post_init__(self):
        object.__setattr__(self, "lo", _arr(self.lo))
        object.__setattr__(self, "hi", _arr(self.hi))

    @property
    def dim(self) -> int:
        return int(self.lo.size)

    @property
    def boxes(self) -> tuple[Box, ...]:
        return tuple(o for o in self.obstacles if isinstance(o, Box))

    def embed(self, o: Obstacle) -> Obstacle:
        """Obstacle `o` of this world as `embedded()` has it: a 2D one as a vertical prism
        z in [0, 2*altitude] (a circle as its circumscribed 64-sided prism); 3D: itself."""
        return o if self.dim == 3 else _prism(o, 2.0 * self.altitude)

    def embedded(self) -> World:
        """This world in 3D: a 2D world becomes a slab of height 2*altitude with its
        obstacles extruded to vertical prisms (circles to circumscribed 64-sided prisms,
        at most 0.12 % of the radius wider than the cylinder)."""
        if self.dim == 3:
            return self
        lift_pt = lambda p: (*p, self.altitude)  # noqa: E731
        return replace(
            self,
            lo=[*self.lo, 0.0],
            hi=[*self.hi, 2.0 * self.altitude],
            obstacles=tuple(self.embed(o) for o in self.obstacles),
            vehicles=tuple(
                Vehicle(id=v.id, start=lift_pt(v.start), goal=lift_pt(v.goal))
                for v in self.vehicles
            ),
        )


def _prism(o: Obstacle, top: float) -> Obstacle:
    if isinstance(o, Box):
        return Box(lo=[*o.lo, 0.0], hi=[*o.hi, top], name=o.name)
    if isinstance(o, Ball):
        n = 64
        ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
        r = o.radius / np.cos(np.pi / n)  # circumscribed: the prism contains the cylinder
        ring = o.center + r * np.c_[np.cos(ang), np.sin(ang)]
        verts = np.r_[np.c_[ring, np.zeros(n)], np.c_[ring, np.full(n, top)]]
        return Convex(vertices=verts, name=o.name)
    ring = o.vertices[o.hull.vertices]
    n = len(ring)
    return Convex(vertices=np.r_[np.c_[ring, np.zeros(n)], np.c_[ring, np.full(n, top)]],
                  name=o.name)
