"""Setting a vehicle's parameters (mavlink.io parameter protocol): PARAM_SET, re-sent until
the vehicle's PARAM_VALUE echo. A vehicle answers every PARAM_SET of a parameter it has with
PARAM_VALUE, carrying the unchanged value when it refuses the new one (ArduPilot); one that
does not have the parameter stays silent, or says so at once with PARAM_ERROR (common.xml's
newer answer, MAVSDK's vehicle side: MAV_PARAM_ERROR_DOES_NOT_EXIST), which is taken as the
final answer, as MAVSDK's own parameter client does."""

from __future__ import annotations

import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.link import VehicleLink
from missions.mavlink import f32

PARAM_ERRORS = {k: v.name.removeprefix("MAV_PARAM_ERROR_")  # MAV_PARAM_ERROR by value
                for k, v in mavlink.enums["MAV_PARAM_ERROR"].items()}

PARAM_TYPE_INT8 = 2  # MAV_PARAM_TYPE
PARAM_TYPE_REAL32 = 9


class ParamError(Exception):
    """A parameter the vehicle did not set: str names the vehicle, parameter and why."""


def set_param(link: VehicleLink, name: str, value: float, *, param_type: int = PARAM_TYPE_REAL32,
              timeout: float = 0.5, tries: int = 3) -> None:
    """Set `name` to `value`, re-sending PARAM_SET every `timeout` seconds until the echo.
    Raises ParamError if the vehicle never echoes it, echoes another value or answers with
    PARAM_ERROR (no re-send then: it has told us)."""
    want = f32(value)
    for _ in range(tries):
        link.send("PARAM_SET", param_id=name.encode(), param_value=float(value),
                  param_type=param_type)
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            m = link.recv(left)
            if m is None or m.get_type() not in ("PARAM_VALUE", "PARAM_ERROR"):
                continue
            got = m.param_id if isinstance(m.param_id, str) else m.param_id.decode(errors="replace")
            if got.rstrip("\x00") != name:
                continue
            if m.get_type() == "PARAM_ERROR":
                if m.target_system not in (0, link.mav.srcSystem):
                    continue  # another ground station's
                why = f"(PARAM_ERROR {PARAM_ERRORS.get(m.error, m.error)})"
                if m.error == mavlink.MAV_PARAM_ERROR_DOES_NOT_EXIST:
                    raise ParamError(f"{link.name}: has no parameter {name} {why}")
                raise ParamError(f"{link.name}: refused {name} = {value:g} {why}")
            if f32(m.param_value) != want:
                raise ParamError(f"{link.name}: refused {name} = {value:g} (keeps"
                                 f" {m.param_value:g})")
            return
    raise ParamError(f"{link.name}: no PARAM_VALUE for {name} after {tries} PARAM_SET"
                     f" (the vehicle has no such parameter?)")
