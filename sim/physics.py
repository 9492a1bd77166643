"""Point-mass motion at constant speed along exact straight lines.

Time, not distance, is the budget of a physics step: what is left of a step after reaching a
waypoint carries into the next leg, so the flown path is exactly the polyline and the time
to fly it is exactly arc length / speed.
"""

from __future__ import annotations

import math

import numpy as np

EPS = 1e-12


def move_toward(pos: np.ndarray, target: np.ndarray, speed: float,
                t_left: float) -> tuple[np.ndarray, float, bool]:
    """Fly from `pos` toward `target` at `speed` [map units/s] for at most `t_left` [s].

    Returns (new position, time left over, arrived). In python floats (a 3-vector's numpy
    operations cost more than their arithmetic); the same numbers as numpy's (delta @ delta
    sums in this order)."""
    px, py, pz = pos.tolist()
    tx, ty, tz = target.tolist()
    dx, dy, dz = tx - px, ty - py, tz - pz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    if dist <= EPS:
        return target.copy(), t_left, True
    if speed <= 0.0:
        return pos, 0.0, False
    t_need = dist / speed
    if t_need <= t_left:
        return target.copy(), t_left - t_need, True
    f = speed * t_left / dist
    return np.array([px + dx * f, py + dy * f, pz + dz * f]), 0.0, False


def across(vx: float, vy: float) -> bool:
    """Does a velocity move across (else it has no heading)?"""
    return vx * vx + vy * vy >= 1e-18


def heading_deg(velocity) -> float | None:
    """Compass heading [deg, 0 = north, clockwise] of a map-frame velocity, None at rest
    (numpy's arctan2: libm's atan2 differs from it in the last bit now and then)."""
    vx, vy = float(velocity[0]), float(velocity[1])
    if not across(vx, vy):
        return None
    return float(np.degrees(np.arctan2(vx, vy)) % 360.0)
