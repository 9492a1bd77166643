"""`gcs clear --connect URL [--sysid N]`: clear a vehicle's mission (MISSION_CLEAR_ALL), then
read it back to show it is empty (ArduPilot keeps its home item)."""

from __future__ import annotations

import argparse

from gcs.cli import Env, ExitStatus
from gcs.mission_protocol import MissionClient, MissionError
from gcs.options import add_vehicle_arguments, connect_one


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_vehicle_arguments(parser)


def run(args: argparse.Namespace, env: Env) -> ExitStatus:
    connected = connect_one(args, env.error)
    if isinstance(connected, int):
        return ExitStatus(connected)
    link, timeouts = connected
    try:
        client = MissionClient(link, timeouts)
        client.clear()
        left = len(client.download()) - (1 if link.dialect.home_item else 0)
    except MissionError as e:
        env.error(str(e))
        return ExitStatus.ERROR
    finally:
        link.close()
    if left > 0:
        env.error(f"{link.name}: acknowledged the clear but still has {left} mission items")
        return ExitStatus.ERROR
    print(f"{link.name} ({link.dialect.name}): mission cleared", file=env.stdout)
    return ExitStatus.OK
