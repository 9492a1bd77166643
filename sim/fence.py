"""The vehicle's geofence, enforced as ArduCopter's AC_Fence does when FENCE_ENABLE = 1: the
stored fence list (MAV_MISSION_TYPE_FENCE) read into zones, and the breach state checked
after every physics step while armed and in the air.

- Zones: inclusion polygons (5001) and circles (5003), exclusion polygons (5002) and circles
  (5004); the return point (5000) is stored, not used. Polygon items come in runs of param1
  (the vertex count) items; a malformed list loads no fence (ArduPilot: "Polygon fence(s)
  invalid"). Our altitude-band extension (gcs.fence): an exclusion item with z > param2
  applies only between those altitudes (frame as the item's: AMSL in GLOBAL frames, above
  home in relative ones); otherwise it is a full column, the plain 2D reading.
- FENCE_ALT_MAX [m above home] is checked whether or not a fence list is loaded (ArduCopter's
  FENCE_TYPE default includes it); ArduCopter's home circle (FENCE_RADIUS) and floor are not
  modelled.
- A breach is an entry into one of three kinds, "inclusion" (outside an inclusion zone),
  "exclusion" (inside an exclusion zone and its band), "altitude" (at or above FENCE_ALT_MAX):
  one event per entry, not per step; breach_count counts them, breach_time is the boot time
  [ms] at the start of the current breach (ArduPilot's record_breach).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

POLYGON_INCLUSION, POLYGON_EXCLUSION = 5001, 5002
CIRCLE_INCLUSION, CIRCLE_EXCLUSION = 5003, 5004
BREACH_NONE, BREACH_MAXALT, BREACH_BOUNDARY = 0, 2, 3  # FENCE_BREACH


class FenceError(ValueError):
    """A fence list that cannot be read into zones: str says which item and why."""


@dataclass(frozen=True, kw_only=True)
class Zone:
    kind: str  # "inclusion" | "exclusion"
    number: int  # 1-based among the zones of its kind
    ring: np.ndarray | None = None  # (n, 2) [map units] a polygon's vertices
    center: np.ndarray | None = None  # (2,) a circle's centre
    radius: float = 0.0  # [map units]
    band: tuple[float, float] | None = None  # [map units] z range; None: a full column

    def contains(self, p: np.ndarray) -> bool:
        """Is map point p (3,) strictly inside (the band included)?"""
        if self.band is not None and not self.band[0] < p[2] < self.band[1]:
            return False
        if self.ring is None:
            return float(np.hypot(*(p[:2] - self.center))) < self.radius
        x, y = float(p[0]), float(p[1])
        inside = False
        for x0, y0, x1, y1 in self._edges:
            if (y0 > y) != (y1 > y) and x < x0 + (y - y0) * (x1 - x0) / (y1 - y0):
                inside = not inside
        return inside

    @cached_property
    def _edges(self) -> list[tuple[float, float, float, float]]:
        """The polygon's edges (x0, y0, x1, y1) as floats, listed once: contains() runs after
        every physics step, and looping over the array itself took half the simulator's CPU."""
        ring = self.ring.tolist()
        return [(*a, *b) for a, b in zip(ring, ring[1:] + ring[:1])]


Point = Callable[[float, float, float, int], np.ndarray]  # (lat, lon, alt, frame) -> map xyz


def zones(items, point: Point, scale: float) -> list[Zone]:
    """The zones of a fence list (`point`: the vehicle's geodetic -> map conversion, `scale`
    metres per map unit). Raises FenceError."""
    out: list[Zone] = []
    counts = {"inclusion": 0, "exclusion": 0}
    k = 0
    while k < len(items):
        it = items[k]
        kind = "inclusion" if it.command in (POLYGON_INCLUSION, CIRCLE_INCLUSION) else "exclusion"
        if it.command in (POLYGON_INCLUSION, POLYGON_EXCLUSION):
            n = int(it.param1)
            run = items[k:k + n]
            if n < 3 or n != it.param1 or len(run) < n or any(
                    (r.command, r.param1) != (it.command, it.param1) for r in run):
                raise FenceError(f"fence item {k}: a polygon of {it.param1:g} vertices needs"
                                 " that many items of its command")
            ring = np.array([point(r.lat, r.lon, 0.0, r.frame)[:2] for r in run])
            shape = {"ring": ring}
            k += n
        elif it.command in (CIRCLE_INCLUSION, CIRCLE_EXCLUSION):
            if not it.param1 > 0:
                raise FenceError(f"fence item {k}: circle radius {it.param1:g} m")
            shape = {"center": point(it.lat, it.lon, 0.0, it.frame)[:2],
                     "radius": it.param1 / scale}
            k += 1
        else:  # the return point: stored, not used
            k += 1
            continue
        band = None
        if kind == "exclusion" and it.z > it.param2:
            band = (float(point(it.lat, it.lon, it.param2, it.frame)[2]),
                    float(point(it.lat, it.lon, it.z, it.frame)[2]))
        counts[kind] += 1
        out.append(Zone(kind=kind, number=counts[kind], band=band, **shape))
    return out


@dataclass(kw_only=True)
class FenceState:
    """Zones loaded, and the breaches so far."""

    zones: list[Zone] = field(default_factory=list)
    breached: set[str] = field(default_factory=set)  # kinds breached now
    count: int = 0
    time_ms: int = 0  # boot time at the start of the current breach

    @property
    def breach_type(self) -> int:
        if self.breached - {"altitude"}:
            return BREACH_BOUNDARY  # ArduCopter: the boundary wins over the altitude
        return BREACH_MAXALT if self.breached else BREACH_NONE

    def check(self, p: np.ndarray, *, ceiling: float | None, now_ms: int) -> list[str]:
        """The new breaches at map point p: STATUSTEXTs in ArduPilot's wording ("Polygon fence
        breached", "Max Alt fence breached") with the zone that says which one. `ceiling`:
        FENCE_ALT_MAX as a map z (None: none)."""
        found: dict[str, str] = {}
        if ceiling is not None and p[2] >= ceiling:
            found["altitude"] = "Max Alt fence breached"
        for z in self.zones:
            if z.kind in found:
                continue
            if (z.kind == "exclusion") == z.contains(p):
                found[z.kind] = f"Polygon fence breached ({z.kind} {z.number})"
        new = [text for kind, text in found.items() if kind not in self.breached]
        if new and not self.breached:
            self.time_ms = now_ms
        self.count += len(new)
        self.breached = set(found)
        return new

    def clear(self) -> None:
        self.breached = set()
