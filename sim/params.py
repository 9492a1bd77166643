"""The vehicle's small parameter set, answered over PARAM_REQUEST_LIST / READ / SET (all
REAL32). A refused PARAM_SET is answered with the unchanged value, as ArduPilot does."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from .limits import MAX_SPEED, MIN_SPEED
from .protocol import PARAM_TYPE_REAL32

DEFAULT_CRUISE_SPEED = 5.0  # [m/s]
DEFAULT_LAND_SPEED = 50.0  # [cm/s] ArduCopter LAND_SPEED
DEFAULT_WP_RADIUS = 2.0  # [m] reported only: the point mass passes exactly through waypoints


@dataclass(frozen=True, kw_only=True)
class Param:
    name: str
    read_only: bool = False
    lo: float = -math.inf
    hi: float = math.inf


PARAMS = (
    Param(name="CRUISE_SPEED", lo=MIN_SPEED, hi=MAX_SPEED),  # [m/s]
    Param(name="WPNAV_SPEED", lo=MIN_SPEED * 100, hi=MAX_SPEED * 100),  # [cm/s] ArduCopter alias
    Param(name="LAND_SPEED", lo=MIN_SPEED * 100, hi=MAX_SPEED * 100),  # [cm/s]
    Param(name="WP_RADIUS", lo=0.0, hi=1000.0),  # [m]
    Param(name="SYSID_THISMAV", read_only=True),
    Param(name="SIM_VEH_RADIUS", read_only=True),  # [m]
)
NAMES = [p.name for p in PARAMS]


class Parameters:
    """Values by name; WPNAV_SPEED [cm/s] is a view of CRUISE_SPEED [m/s]."""

    def __init__(self, *, sysid: int, radius_m: float, send: Callable[..., None]):
        self.send = send
        self.values = {
            "CRUISE_SPEED": DEFAULT_CRUISE_SPEED, "LAND_SPEED": DEFAULT_LAND_SPEED,
            "WP_RADIUS": DEFAULT_WP_RADIUS, "SYSID_THISMAV": float(sysid),
            "SIM_VEH_RADIUS": radius_m,
        }

    def __getitem__(self, name: str) -> float:
        if name == "WPNAV_SPEED":
            return self.values["CRUISE_SPEED"] * 100.0
        return self.values[name]

    def __setitem__(self, name: str, value: float) -> None:
        if name == "WPNAV_SPEED":
            self.values["CRUISE_SPEED"] = value / 100.0
        else:
            self.values[name] = value

    def _send(self, index: int) -> None:
        par = PARAMS[index]
        self.send("param_value", param_id=par.name.encode(), param_value=self[par.name],
                  param_type=PARAM_TYPE_REAL32, param_count=len(PARAMS), param_index=index)

    def handle(self, msg: Any) -> None:
        """PARAM_REQUEST_LIST, PARAM_REQUEST_READ, PARAM_SET."""
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for i in range(len(PARAMS)):
                self._send(i)
            return
        raw = msg.param_id
        name = (raw if isinstance(raw, str) else raw.decode("ascii", "replace")).rstrip("\x00")
        if kind == "PARAM_REQUEST_READ":
            if 0 <= msg.param_index < len(PARAMS):
                self._send(msg.param_index)
            elif name in NAMES:
                self._send(NAMES.index(name))
        elif kind == "PARAM_SET" and name in NAMES:
            idx = NAMES.index(name)
            par, v = PARAMS[idx], float(msg.param_value)
            if not par.read_only and math.isfinite(v) and par.lo <= v <= par.hi:
                self[name] = v
            self._send(idx)
