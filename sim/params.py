"""The vehicle's parameters, with ArduCopter's names, units and MAV_PARAM_TYPEs for what the
point mass uses, answered over PARAM_REQUEST_LIST / READ / SET. PARAM_SET keeps a parameter's
own type (whatever type the request carried); a refused PARAM_SET (read-only, out of range, not
a whole number for an integer) is answered with the unchanged value, as ArduPilot does.
Integer values travel as floats of the same value (ArduPilot's encoding, not byte-wise).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

from .limits import MAX_SPEED, MIN_SPEED

DEFAULT_CRUISE_SPEED = 5.0  # [m/s] WPNAV_SPEED / 100
DEFAULT_LAND_SPEED = 50  # [cm/s] ArduCopter LAND_SPEED
DEFAULT_WP_RADIUS = 2.0  # [m] reported only: the point mass passes exactly through waypoints
DEFAULT_RTL_ALT = 1500  # [cm] ArduCopter RTL_ALT
DEFAULT_FENCE_ALT_MAX = 100.0  # [m] ArduCopter FENCE_ALT_MAX


class ParamType(IntEnum):
    """MAV_PARAM_TYPE."""

    INT8 = 2
    INT16 = 4
    INT32 = 6
    REAL32 = 9


@dataclass(frozen=True, kw_only=True)
class Param:
    name: str
    type: ParamType = ParamType.REAL32
    read_only: bool = False
    lo: float = -math.inf
    hi: float = math.inf
    doc: str = ""


PARAMS = (
    Param(name="WPNAV_SPEED", lo=MIN_SPEED * 100, hi=MAX_SPEED * 100,
          doc="[cm/s] cruise speed of missions and GUIDED (DO_CHANGE_SPEED sets it)"),
    Param(name="CRUISE_SPEED", lo=MIN_SPEED, hi=MAX_SPEED,
          doc="[m/s] the same speed in m/s (not an ArduCopter name; kept for old clients)"),
    Param(name="WPNAV_RADIUS", lo=5, hi=1000, doc="[cm] reported only (waypoints are exact)"),
    Param(name="LAND_SPEED", type=ParamType.INT16, lo=30, hi=200,
          doc="[cm/s] descent speed of LAND and of RTL's final descent"),
    Param(name="RTL_ALT", type=ParamType.INT32, lo=0, hi=300000,
          doc="[cm] RTL climbs to at least this height above home before flying home"),
    Param(name="ARMING_CHECK", type=ParamType.INT32, lo=0, hi=2**31 - 1,
          doc="bitmask; reported only (the simulated vehicle has nothing to check)"),
    Param(name="FENCE_ENABLE", type=ParamType.INT8, lo=0, hi=1,
          doc="1: the fence list and FENCE_ALT_MAX are enforced (sim.fence)"),
    Param(name="FENCE_ACTION", type=ParamType.INT8, lo=0, hi=5,
          doc="on a breach: 0 report only, 1 RTL, 2 land, 3 RTL (no SmartRTL), 4 brake,"
              " 5 land (no SmartRTL), as ArduCopter's"),
    Param(name="FENCE_ALT_MAX", lo=0, hi=10000, doc="[m] ceiling above home"),
    Param(name="SYSID_THISMAV", type=ParamType.INT8, read_only=True,
          doc="the vehicle's system id (read-only here)"),
    Param(name="SIM_SPEEDUP", read_only=True, doc="sim serve --speedup (read-only here)"),
    Param(name="SIM_VEH_RADIUS", read_only=True, doc="[m] collision radius of the map"),
)
NAMES = [p.name for p in PARAMS]
BY_NAME = {p.name: p for p in PARAMS}


class Parameters:
    """Values by name; CRUISE_SPEED [m/s] is a view of WPNAV_SPEED [cm/s]."""

    def __init__(self, *, sysid: int, radius_m: float, send: Callable[..., None],
                 speedup: float = 1.0):
        self.send = send
        self.values: dict[str, float] = {
            "WPNAV_SPEED": DEFAULT_CRUISE_SPEED * 100, "WPNAV_RADIUS": DEFAULT_WP_RADIUS * 100,
            "LAND_SPEED": DEFAULT_LAND_SPEED, "RTL_ALT": DEFAULT_RTL_ALT, "ARMING_CHECK": 1,
            "FENCE_ENABLE": 0, "FENCE_ACTION": 1, "FENCE_ALT_MAX": DEFAULT_FENCE_ALT_MAX,
            "SYSID_THISMAV": sysid,
            "SIM_SPEEDUP": speedup, "SIM_VEH_RADIUS": radius_m,
        }

    def __getitem__(self, name: str) -> float:
        if name == "CRUISE_SPEED":
            return self.values["WPNAV_SPEED"] / 100.0
        return self.values[name]

    def __setitem__(self, name: str, value: float) -> None:
        if name == "CRUISE_SPEED":
            self.values["WPNAV_SPEED"] = value * 100.0
        else:
            self.values[name] = value

    def _send(self, index: int) -> None:
        par = PARAMS[index]
        self.send("param_value", param_id=par.name.encode(), param_value=float(self[par.name]),
                  param_type=int(par.type), param_count=len(PARAMS), param_index=index)

    def send_all(self) -> None:
        for i in range(len(PARAMS)):
            self._send(i)

    def handle(self, msg: Any) -> None:
        """PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET."""
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            self.send_all()
            return
        raw = msg.param_id
        name = (raw if isinstance(raw, str) else raw.decode("ascii", "replace")).rstrip("\x00")
        if kind == "PARAM_REQUEST_READ":
            if 0 <= msg.param_index < len(PARAMS):
                self._send(msg.param_index)
            elif msg.param_index < 0 and name in BY_NAME:
                self._send(NAMES.index(name))
        elif kind == "PARAM_SET" and name in BY_NAME:
            par, v = BY_NAME[name], float(msg.param_value)
            ok = not par.read_only and math.isfinite(v) and par.lo <= v <= par.hi
            if ok and par.type != ParamType.REAL32:
                ok = v == int(v)
            if ok:
                self[name] = int(v) if par.type != ParamType.REAL32 else v
            self._send(NAMES.index(name))
