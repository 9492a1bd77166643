"""`gcs upload FILE --connect URL [--sysid N]`: upload a .plan or .waypoints mission to one
vehicle, then download it back and compare item by item. The file's home row is dropped for
vehicles whose dialect has no home item (PX4, generic)."""

from __future__ import annotations

import argparse

from gcs.cli import Env, ExitStatus
from gcs.export import read_mission_file
from gcs.mission_protocol import MissionClient, MissionError
from gcs.options import add_vehicle_arguments, connect_one


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE", help="mission file: QGC .plan or .waypoints")
    parser.add_argument("--allow-empty", action="store_true",
                        help="upload a file that holds only home: this clears the vehicle's"
                             " mission")
    add_vehicle_arguments(parser)


def run(args: argparse.Namespace, env: Env) -> ExitStatus:
    try:
        items = read_mission_file(args.file)
        if len(items) < 2 and not args.allow_empty:
            raise ValueError(f"{args.file}: holds only home, no mission items: uploading it"
                             " would clear the vehicle's mission (pass --allow-empty to do that)")
    except ValueError as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    connected = connect_one(args, env.error)
    if isinstance(connected, int):
        return ExitStatus(connected)
    link, timeouts = connected
    try:
        items = link.dialect.mission(items)
        client = MissionClient(link, timeouts)
        client.upload_verified(items)
    except MissionError as e:
        env.error(str(e))
        return ExitStatus.ERROR
    finally:
        link.close()
    print(f"{link.name}: uploaded and verified {len(items)} items from {args.file}"
          f" ({link.dialect.name}, {client.stats.duration:.2f} s, {client.stats.resends}"
          " re-sends)", file=env.stdout)
    return ExitStatus.OK
