"""What the simulator accepts from the wire: every number a handler uses is checked here
first (finite, in range), so hostile values get a refusal, never an exception or an absurd
state. Positions must lie within MAX_RANGE of home and within an altitude band around it.
Parameters a handler does not use are not checked (MAVLink uses NaN for "unset").
"""

from __future__ import annotations

import math

from .protocol import Result

MAX_RANGE = 100_000.0  # [m] horizontal distance from home a target may have
ALT_BELOW_HOME = 1_000.0  # [m] lowest target altitude below home
ALT_ABOVE_HOME = 10_000.0  # [m] highest target altitude above home
MIN_SPEED = 0.1  # [m/s] slower is a stall, refused
MAX_SPEED = 100.0  # [m/s]
MIN_INTERVAL_US = 1_000  # [us] SET_MESSAGE_INTERVAL: at most 1 kHz (sim time)
MAX_INTERVAL_US = 100_000_000  # [us] at least every 100 s
MAX_HOLD = 86_400.0  # [s] longest delay, hold or loiter time of a mission item


class Refused(Exception):
    """A command or item refused with a MAV_RESULT and a one-line reason (STATUSTEXT)."""

    def __init__(self, text: str, result: Result = Result.DENIED):
        super().__init__(text)
        self.result = result
        self.text = text


def need(ok: bool, text: str, result: Result = Result.DENIED) -> None:
    """Raise Refused(text) unless ok."""
    if not ok:
        raise Refused(text, result)


def finite(x: float, what: str) -> float:
    """x as a float if finite, else Refused."""
    need(isinstance(x, int | float) and math.isfinite(x), f"{what}: not a finite number")
    return float(x)


def whole(x: float, what: str, lo: int, hi: int) -> int:
    """x as an int if it is a finite whole number in [lo, hi], else Refused."""
    x = finite(x, what)
    need(x == int(x) and lo <= x <= hi, f"{what}: {x:g} not an integer in {lo}..{hi}")
    return int(x)


def in_range(x: float, what: str, lo: float, hi: float, unit: str = "") -> float:
    """x as a float if finite and in [lo, hi], else Refused."""
    x = finite(x, what)
    need(lo <= x <= hi, f"{what} {x:.4g}{unit} out of {lo:g}..{hi:g}{unit}")
    return x


def lat_lon(lat: float, lon: float) -> tuple[float, float]:
    """Latitude and longitude [deg] if valid, else Refused."""
    return in_range(lat, "latitude", -90.0, 90.0, " deg"), \
        in_range(lon, "longitude", -180.0, 180.0, " deg")


def speed(v: float, what: str = "speed") -> float:
    """A commanded speed [m/s] in [MIN_SPEED, MAX_SPEED], else Refused."""
    return in_range(v, what, MIN_SPEED, MAX_SPEED, " m/s")


def hold_time(t: float, what: str) -> float:
    """A delay or hold [s] in [0, MAX_HOLD], else Refused."""
    return in_range(t, what, 0.0, MAX_HOLD, " s")
