"""A vehicle we did not write: MAVSDK's own vehicle side (MissionRawServer, ActionServer) as
an AUTOPILOT component, one process per vehicle. Every mission it receives is written to
--out as JSON (a list of missions, each a list of MISSION_ITEM_INT field dicts; fences, which
MissionRawServer hands to the same callback, in a list of their own), replaced atomically, so
a test can compare what the vehicle got with what was planned.

    python tests/peers/mavsdk_vehicle.py --sysid 1 --connect udpout://127.0.0.1:14550 \
        --out got.json [--refuse-arm]

Runs until stdin closes or it is killed; prints "ready" once its plugins are up.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action_server import ActionServer
from mavsdk.plugins.mission_raw_server import MissionRawServer

FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
          "param4", "x", "y", "z", "mission_type")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sysid", type=int, required=True)
    ap.add_argument("--connect", required=True, help="MAVSDK connection URL")
    ap.add_argument("--out", required=True, help="JSON file of the missions received")
    ap.add_argument("--refuse-arm", action="store_true", help="refuse to arm")
    args = ap.parse_args()

    config = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
    config.system_id = args.sysid
    sdk = Mavsdk(config)
    sdk.add_any_connection(args.connect)
    component = sdk.server_component()
    received: dict[str, list[list[dict]]] = {"missions": [], "fences": []}
    lock = threading.Lock()

    def on_mission(result, plan, _ud):
        with lock:
            items = [{f: getattr(it, f) for f in FIELDS} for it in plan.mission_items]
            if not items:  # a transfer that failed (under loss) is announced empty
                return
            fence = items[0]["mission_type"] == 1  # MAV_MISSION_TYPE_FENCE
            received["fences" if fence else "missions"].append(items)
            tmp = args.out + ".tmp"
            with open(tmp, "w") as f:
                json.dump({"results": [str(result)], **received}, f)
            os.replace(tmp, args.out)

    mission = MissionRawServer(component)
    mission.subscribe_incoming_mission(on_mission)
    action = ActionServer(component)
    action.set_armable(not args.refuse_arm, False)
    action.set_disarmable(True, True)
    action.set_allow_takeoff(True)
    print("ready", flush=True)
    sys.stdin.read()  # until the test closes our stdin
    sdk.destroy()
    return 0


if __name__ == "__main__":
    sys.exit(main())
