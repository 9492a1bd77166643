"""`gcs upload FILE --connect URL [--sysid N]`: upload a .plan or .waypoints mission to one
vehicle, then download it back and compare item by item."""

from __future__ import annotations

import argparse

from gcs.cli import Env, ExitStatus
from gcs.export import read_mission_file
from gcs.link import LinkError, VehicleLink
from gcs.mission_protocol import MissionClient, MissionError
from gcs.options import add_link_arguments, signing_key_from, timeouts_from


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE", help="mission file: QGC .plan or .waypoints")
    parser.add_argument("--connect", required=True, metavar="URL",
                        help="the vehicle's MAVLink address, e.g. udpin:127.0.0.1:14550")
    parser.add_argument("--sysid", type=int, metavar="N",
                        help="the vehicle's system id (default: whoever sends a HEARTBEAT)")
    add_link_arguments(parser)


def run(args: argparse.Namespace, env: Env) -> ExitStatus:
    try:
        items = read_mission_file(args.file)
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
