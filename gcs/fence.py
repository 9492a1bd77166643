"""Geofences from the map (mavlink.io mission protocol, MAV_MISSION_TYPE_FENCE), and their upload
with the parameters that enable them (FENCE_ENABLE, FENCE_ACTION, FENCE_ALT_MAX).

What a vehicle gets (the same fence items for every vehicle, frame GLOBAL_INT):
- the map's bounds, grown by the vehicle radius (starts and goals may lie on the bounds), as
  one inclusion polygon (MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION 5001, param1 = 4);
- each obstacle as an exclusion fence that lies inside the obstacle itself, so a vehicle that
  keeps its radius from the obstacles (a correct plan, flown as planned) never enters one: a
  box or a vertical prism by its exact footprint (5002, param1 = vertex count) and height; a
  sphere by its largest inscribed cylinder (MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION 5004, param1 =
  radius [m]: R*sqrt(2/3), height 2R/sqrt(3)); any other convex obstacle by the largest
  vertical prism found inside it (the cross-sections at two heights intersected, heights
  tried on a grid of 9); on a 2D map every obstacle is a full column (circles exactly);
- FENCE_ALT_MAX [m above home] = the map's top plus the vehicle radius, per vehicle from its
  start (= its home).

Altitude bands, our extension: MAVLink fence items are 2D (common.xml reserves param2-4 and z
of the exclusion items; ArduPilot's AC_PolyFence_loader stores only latitude, longitude and
the vertex count or radius, and downloads z = 0). Every item of a banded exclusion fence
carries its band as param2 = bottom and z = top [m AMSL, frame GLOBAL_INT]; z <= param2 (both
0 on a 2D map) means a full column. Our simulator reads the band (sim.fence). A vehicle that
ignores it reads a column containing the banded fence: it breaches at least wherever ours does
(safe side), but also under or over an obstacle, where map 2's routes fly. Such a vehicle
(ArduPilot) returns z = 0, param2 = 0 and frame 0 on download: when it kept everything else,
a fence without bands is accepted as it is, and one with bands is cleared again, with a
warning (it would stop correct routes), rather than failing the vehicle.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from gcs.mission_build import POINT_RADIUS
from gcs.mission_protocol import MissionClient, MissionError, MissionItem, MissionResult
from gcs.params import PARAM_TYPE_INT8, PARAM_TYPE_REAL32, ParamError, set_param
from geometry.shapes import Ball, Box, Convex
from missions import World, to_geodetic
from missions.mavlink import Frame, MissionType, deg_e7, same_f32

log = logging.getLogger(__name__)

FENCE_POLYGON_INCLUSION = 5001  # MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
FENCE_POLYGON_EXCLUSION = 5002
FENCE_CIRCLE_EXCLUSION = 5004
PRISM_LEVELS = 9  # heights tried for the prism inscribed in a convex obstacle


class FenceAction(IntEnum):
    """ArduCopter's FENCE_ACTION values we offer (ArduCopter also has 3 SmartRTL or RTL, 5
    SmartRTL or land)."""

    REPORT = 0  # report only
    RTL = 1  # RTL (or land)
    LAND = 2  # always land
    BRAKE = 4  # brake (or land): hold where the breach happened


ACTIONS = {a.name.lower(): a for a in FenceAction}
DEFAULT_ACTION = "brake"  # a team: RTL would climb and cross the others' routes


# --- the fence ---------------------------------------------------------------------------
def _clip(poly: np.ndarray, n: np.ndarray, d: float) -> np.ndarray:
    """The convex polygon `poly` (k, 2) cut to the half-plane n . p <= d."""
    if len(poly) == 0:
        return poly
    eps = 1e-12
    s = poly @ n - d
    out = []
    for k in range(len(poly)):  # Sutherland-Hodgman, one edge a -> b at a time
        j = (k + 1) % len(poly)
        if s[k] <= eps:
            out.append(poly[k])
        if (s[k] < -eps and s[j] > eps) or (s[k] > eps and s[j] < -eps):
            out.append(poly[k] + (poly[j] - poly[k]) * (s[k] / (s[k] - s[j])))
    return np.asarray(out).reshape(-1, 2)


def _area(poly: np.ndarray) -> float:
    if len(poly) < 3:
        return 0.0
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * abs(float(x @ np.roll(y, -1) - y @ np.roll(x, -1)))


def _prism(o: Convex) -> tuple[np.ndarray, float, float] | None:
    """The largest vertical prism (footprint, bottom, top) found inside a 3D convex obstacle:
    for heights a < c the intersection of its cross-sections at a and c is a footprint of a
    prism inside it (convexity). Exact for a vertical prism."""
    A, b = o.halfspaces
    lo, hi = o.aabb
    box = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    zs = np.linspace(lo[2], hi[2], PRISM_LEVELS)
    best = None
    for i, a in enumerate(zs):
        for c in zs[i + 1:]:
            poly = box
            for n, d, nz in zip(A[:, :2], b, A[:, 2]):
                for z in (a, c):
                    if np.hypot(*n) < 1e-12:  # a horizontal face: all or nothing
                        poly = poly if nz * z <= d + 1e-9 else poly[:0]
                    else:
                        poly = _clip(poly, n, d - nz * z)
            vol = _area(poly) * (c - a)
            if vol > 0 and (best is None or vol > best[0]):
                best = (vol, poly, float(a), float(c))
    return None if best is None else best[1:]


def _item(world: World, command: int, p1: float, xy, *, band=None) -> MissionItem:
    lat, lon, _ = to_geodetic(world.geo, (xy[0], xy[1], 0.0))
    bottom, top = (0.0, 0.0) if band is None else (
        world.geo.alt + band[0] * world.geo.scale, world.geo.alt + band[1] * world.geo.scale)
    return MissionItem(seq=0, frame=Frame.GLOBAL_INT, command=command, param1=float(p1),
                       param2=bottom, x=deg_e7(lat), y=deg_e7(lon), z=top,
                       mission_type=MissionType.FENCE)


def _polygon(world: World, command: int, ring, band=None) -> list[MissionItem]:
    ring = np.asarray(ring, float)
    return [_item(world, command, len(ring), p, band=band) for p in ring]


def _rectangle(lo, hi) -> np.ndarray:
    return np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])


def grow(world: World) -> float:
    """[map units] How far the inclusion fence and the ceiling lie beyond the map's bounds."""
    return max(world.radius, POINT_RADIUS)


def fence_items(world: World) -> list[MissionItem]:
    """The fence of `world` (module docstring), items numbered in order."""
    g = grow(world)
    items = _polygon(world, FENCE_POLYGON_INCLUSION,
                     _rectangle(world.lo[:2] - g, world.hi[:2] + g))
    flat = world.dim == 2
    for o in world.obstacles:
        if isinstance(o, Box):
            items += _polygon(world, FENCE_POLYGON_EXCLUSION, _rectangle(o.lo, o.hi),
                              band=None if flat else (o.lo[2], o.hi[2]))
        elif isinstance(o, Ball):
            r, h = (o.radius, 0.0) if flat else (o.radius * math.sqrt(2 / 3),
                                                  o.radius / math.sqrt(3))
            items.append(_item(world, FENCE_CIRCLE_EXCLUSION, r * world.geo.scale, o.center,
                               band=None if flat else (o.center[2] - h, o.center[2] + h)))
        elif flat:
            items += _polygon(world, FENCE_POLYGON_EXCLUSION, o.vertices[o.hull.vertices])
        elif (prism := _prism(o)) is not None:
            poly, bottom, top = prism
            items += _polygon(world, FENCE_POLYGON_EXCLUSION, poly, band=(bottom, top))
    return [MissionItem(**{**it.fields(), "seq": k}) for k, it in enumerate(items)]


def alt_max(world: World, vehicle_id: int) -> float:
    """FENCE_ALT_MAX [m above home] for a vehicle whose home is its start."""
    w3 = world.embedded()
    home_z = w3.vehicles[vehicle_id - 1].start[2]
    return float((w3.hi[2] + grow(world) - home_z) * world.geo.scale)


# --- the upload --------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class FenceOutcome:
    """One vehicle's fence: verified and enabled (`ok`), refused by the vehicle (`warning`:
    it flies without), or failed (`error`)."""

    id: int
    ok: bool
    warning: str | None = None
    error: str | None = None


def upload_fence(client: MissionClient, vehicle_id: int, items: list[MissionItem], *,
                 action: FenceAction, ceiling: float) -> FenceOutcome:
    """Upload and verify the fence, then FENCE_ACTION, FENCE_ALT_MAX [m] and, last,
    FENCE_ENABLE = 1."""
    name = client.vehicle
    try:
        client.upload_verified(items, MissionType.FENCE)
    except MissionError as e:
        if e.result in (MissionResult.UNSUPPORTED, MissionResult.UNSUPPORTED_FRAME):
            return FenceOutcome(id=vehicle_id, ok=False, warning=(
                f"{name} refuses fences ({e.result.name}): it flies without one"))
        try:
            flat = e.result == MissionResult.MISMATCH and _kept_2d(
                items, client.download(MissionType.FENCE))
            if flat and any(it.z > it.param2 for it in items):
                client.clear(MissionType.FENCE)
                return FenceOutcome(id=vehicle_id, ok=False, warning=(
                    f"{name} keeps its fence without our altitude bands (2D, as ArduPilot):"
                    " a wall would stop routes that pass over or under it, so the fence is"
                    " cleared and it flies without one"))
        except MissionError as again:
            e, flat = again, False
        if not flat:
            return FenceOutcome(id=vehicle_id, ok=False, error=f"fence: {e}")
    try:
        set_param(client.link, "FENCE_ACTION", int(action), param_type=PARAM_TYPE_INT8)
        set_param(client.link, "FENCE_ALT_MAX", ceiling, param_type=PARAM_TYPE_REAL32)
        set_param(client.link, "FENCE_ENABLE", 1, param_type=PARAM_TYPE_INT8)
    except ParamError as e:
        return FenceOutcome(id=vehicle_id, ok=False, warning=(
            f"{e}: its fence is uploaded but not enabled"))
    return FenceOutcome(id=vehicle_id, ok=True)


def _kept_2d(sent: list[MissionItem], got: list[MissionItem]) -> bool:
    """Did the vehicle keep what a 2D fence store keeps (command, vertex count or radius,
    latitude and longitude), whatever it did with frame, param2 and z?"""
    return len(sent) == len(got) and all(
        a.command == b.command and same_f32(a.param1, b.param1) and abs(a.x - b.x) <= 1
        and abs(a.y - b.y) <= 1 for a, b in zip(sent, got))

