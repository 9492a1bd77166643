"""`gcs upload FILE --connect URL [--sysid N]`: upload a .plan or .waypoints mission to one
vehicle, then download it back and compare item by item."""

from __future__ import annotations

import argparse

from gcs.cli import Env, ExitStatus
from gcs.export import read_mission_file
from gcs.link import LinkError, VehicleLink
from gcs.mission_protocol import MissionClient, MissionError
from gcs.options import SYSID, add_link_arguments, signing_key_from, timeouts_from


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE", help="mission file: QGC .plan or .waypoints")
    parser.add_argument("--connect", required=True, metavar="URL",
                        help="the vehicle's MAVLink address, e.g. udpin:127.0.0.1:14550")
    parser.add_argument("--sysid", type=SYSID, metavar="N",
                        help="the vehicle's system id, 1..255 (default: whoever sends a"
                             " HEARTBEAT)")
    parser.add_argument("--allow-empty", action="store_true",
                        help="upload a file that holds only home: this clears the vehicle's"
                             " mission")
    add_link_arguments(parser)


def run(args: argparse.Namespace, env: Env) -> ExitStatus:
    try:
        items = read_mission_file(args.file)
        if len(items) < 2 and not args.allow_empty:
            raise ValueError(f"{args.file}: holds only home, no mission items: uploading it"
                             " would clear the vehicle's mission (pass --allow-empty to do that)")
        timeouts = timeouts_from(args)
        key = signing_key_from(args)
    except ValueError as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    try:
        link = VehicleLink(args.connect, sysid=args.sysid, signing_key=key)
    except LinkError as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    try:
        link.wait_heartbeat(args.timeout)
        client = MissionClient(link, timeouts)
        items = link.dialect.mission(items)
        client.upload_verified(items)
    except (LinkError, MissionError) as e:
        env.error(str(e))
        return ExitStatus.ERROR
    finally:
        link.close()
    print(f"{link.name}: uploaded and verified {len(items)} items from {args.file}"
          f" ({link.dialect.name}, {client.stats.duration:.2f} s, {client.stats.resends}"
          " re-sends)", file=env.stdout)
    return ExitStatus.OK
