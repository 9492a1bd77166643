"""`gcs status --connect URL [--connect URL ...]`: a read-only look at each vehicle: system id,
autopilot (dialect), mode, armed, position, mission count and current item. Sends nothing but
requests for messages (REQUEST_MESSAGE) and, if MISSION_CURRENT carries no total, a mission
count query (REQUEST_LIST answered by the vehicle's COUNT, closed at once with an ACK)."""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

from gcs.cli import Env, ExitStatus
from gcs.link import LinkError, VehicleLink, is_armed, wait_readable
from gcs.options import add_vehicle_arguments, open_vehicle
from missions.mavlink import Cmd, MissionResult, MissionType

LISTEN = 1.0  # [s] how long to listen for telemetry at most
UNKNOWN_TOTAL = 65535  # MISSION_CURRENT.total when the vehicle does not say


@dataclass(kw_only=True)
class VehicleStatus:
    name: str
    sysid: int
    dialect: str
    mode: str
    armed: bool
    position: tuple[float, float, float] | None = None  # lat, lon [deg], alt [m AMSL]
    mission_count: int | None = None
    current: int | None = None

    def line(self) -> str:
        pos = ("no position" if self.position is None else
               f"{self.position[0]:.7f} {self.position[1]:.7f} {self.position[2]:.1f} m")
        count = "?" if self.mission_count is None else str(self.mission_count)
        cur = "?" if self.current is None else str(self.current)
        return (f"{self.sysid:>3} {self.dialect:<9} {self.mode:<13}"
                f" {'armed' if self.armed else 'disarmed':<8} {count:>5} {cur:>7}  {pos}")


HEADER = f"{'sys':>3} {'autopilot':<9} {'mode':<13} {'state':<8} {'items':>5} {'current':>7}  position"


def _mission_count(link: VehicleLink) -> int | None:
    """The vehicle's mission count by a REQUEST_LIST closed with an ACK (a read only)."""
    for _ in range(3):
        link.send("MISSION_REQUEST_LIST", mission_type=MissionType.MISSION)
        m = link.recv_type("MISSION_COUNT", 0.5)
        if m is not None:
            link.send("MISSION_ACK", type=MissionResult.ACCEPTED,
                      mission_type=MissionType.MISSION)
            return int(m.count)
    return None


def read_status(link: VehicleLink) -> VehicleStatus:
    """Listen to one vehicle (asking for what it does not stream) and sum it up."""
    for msg_id in (33, 42):  # GLOBAL_POSITION_INT, MISSION_CURRENT
        link.command_long(Cmd.REQUEST_MESSAGE, msg_id)
    hb, pos, cur = link.last_heartbeat, None, None
    deadline = time.monotonic() + LISTEN
    while time.monotonic() < deadline and (pos is None or cur is None):
        wait_readable([link], 0.05)
        while (m := link.poll()) is not None:
            t = m.get_type()
            if t == "GLOBAL_POSITION_INT":
                pos = m
            elif t == "MISSION_CURRENT":
                cur = m
            elif t == "HEARTBEAT" and m.get_srcComponent() == link.compid:
                hb = m
    # MISSION_CURRENT.total leaves a stored home out already; MISSION_COUNT does not
    count = getattr(cur, "total", UNKNOWN_TOTAL) if cur is not None else UNKNOWN_TOTAL
    if count == UNKNOWN_TOTAL:
        count = _mission_count(link)
        if count is not None and link.dialect.home_item:
            count = max(0, count - 1)
    return VehicleStatus(
        name=link.name, sysid=link.sysid, dialect=link.dialect.name,
        mode=link.dialect.mode_name(hb.custom_mode), armed=is_armed(hb),
        position=None if pos is None else (pos.lat / 1e7, pos.lon / 1e7, pos.alt / 1000.0),
        mission_count=count, current=None if cur is None else int(cur.seq))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_vehicle_arguments(parser, many=True)


def run(args: argparse.Namespace, env: Env) -> ExitStatus:
    rows, status = [], ExitStatus.OK
    for url in args.connect:
        try:
            link = open_vehicle(url, args)
        except ValueError as e:
            env.error(str(e))
            return ExitStatus.BAD_INPUT
        except LinkError as e:
            env.error(str(e))
            status = ExitStatus.ERROR
            continue
        try:
            rows.append(read_status(link).line())
        finally:
            link.close()
    if rows:
        print("\n".join([HEADER, *rows]), file=env.stdout)
    return status
