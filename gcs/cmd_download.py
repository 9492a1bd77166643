"""`gcs download --connect URL [--sysid N] --out FILE`: read a vehicle's mission and write it
as a QGC .plan or .waypoints file (by the name's suffix), written to a temporary name and
renamed. For a vehicle without a home item (PX4, generic) the file's home row is the
vehicle's HOME_POSITION if it sends one, else its first positional item."""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

from gcs.cli import Env, ExitStatus
from gcs.export import to_qgc_plan, to_waypoints
from gcs.link import VehicleLink
from gcs.mission_protocol import MissionClient, MissionError, MissionItem
from gcs.options import add_vehicle_arguments, connect_one
from missions.mavlink import POSITION_FRAMES, Cmd, Frame
from planner.plan import write_atomic

DEFAULT_CRUISE = 5.0  # [m/s] a .plan's cruiseSpeed when the mission sets none
HOME_WAIT = 0.5  # [s] how long to wait for the HOME_POSITION asked for (a home row)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_vehicle_arguments(parser)
    parser.add_argument("--out", required=True, metavar="FILE",
                        help="where to write the mission: NAME.plan or NAME.waypoints")


def _home(link: VehicleLink, items: list[MissionItem]) -> MissionItem:
    """A home row for a mission that has none: HOME_POSITION, else the first position."""
    link.command_long(Cmd.REQUEST_MESSAGE, 242)  # HOME_POSITION
    m = link.recv_type("HOME_POSITION", HOME_WAIT)
    if m is not None:
        return MissionItem(seq=0, command=Cmd.NAV_WAYPOINT, frame=Frame.GLOBAL_INT,
                           x=m.latitude, y=m.longitude, z=m.altitude / 1000.0)
    first = next((it for it in items if it.frame in POSITION_FRAMES), None)
    if first is None:
        return MissionItem(seq=0, command=Cmd.NAV_WAYPOINT, frame=Frame.GLOBAL_INT)
    return replace(first, seq=0, command=Cmd.NAV_WAYPOINT, frame=Frame.GLOBAL_INT,
                   param1=0.0, param2=0.0, param3=0.0, param4=0.0)


def _cruise(items: list[MissionItem]) -> float:
    speeds = [it.param2 for it in items if it.command == Cmd.DO_CHANGE_SPEED and it.param2 > 0]
    return speeds[0] if speeds else DEFAULT_CRUISE


def run(args: argparse.Namespace, env: Env) -> ExitStatus:
    out = Path(args.out)
    if out.suffix not in (".plan", ".waypoints"):
        env.error(f"--out {args.out}: the name must end in .plan or .waypoints")
        return ExitStatus.BAD_INPUT
    if not out.parent.is_dir():
        env.error(f"--out {args.out}: no directory {out.parent}")
        return ExitStatus.BAD_INPUT
    connected = connect_one(args, env.error)
    if isinstance(connected, int):
        return ExitStatus(connected)
    link, timeouts = connected
    try:
        items = MissionClient(link, timeouts).download()
        if not link.dialect.home_item:
            items = [_home(link, items)] + [replace(it, seq=k + 1) for k, it in enumerate(items)]
    except MissionError as e:
        env.error(str(e))
        return ExitStatus.ERROR
    finally:
        link.close()
    if not items:
        env.error(f"{link.name}: the vehicle has no mission (not even a home item); nothing"
                  " written")
        return ExitStatus.ERROR
    text = (json.dumps(to_qgc_plan(items, cruise_speed=_cruise(items)), indent=2) + "\n"
            if out.suffix == ".plan" else to_waypoints(items))
    try:
        write_atomic(out, text)
    except OSError as e:
        env.error(f"cannot write {args.out}: {e.strerror or e}")
        return ExitStatus.ERROR
    print(f"{link.name} ({link.dialect.name}): {len(items) - 1} mission items (and home)"
          f" written to {args.out}", file=env.stdout)
    return ExitStatus.OK
