"""A vehicle we did not write: MAVSDK's own vehicle side (MissionRawServer, ActionServer) as
an AUTOPILOT component, one vehicle or several per process. Every mission it receives is written to
--out as JSON (a list of missions, each a list of MISSION_ITEM_INT field dicts; fences, which
MissionRawServer hands to the same callback, in a list of their own), replaced atomically, so
a test can compare what the vehicle got with what was planned. Several vehicles in one
process: --sysid, --connect and --out once per vehicle (each its own Mavsdk instance, so its
own system id, connection and plugins; one Python start-up, ~0.2 s of CPU, for them all).

    python tests/peers/mavsdk_vehicle.py --sysid 1 --connect udpout://127.0.0.1:14550 \
        --out got.json [--sysid 2 --connect ... --out ...] [--refuse-arm] \
        [--heartbeat-period S]

MAVSDK sends its HEARTBEAT once a second, and a ground station that connects waits for one:
with --heartbeat-period, MAVSDK's own latest HEARTBEAT (read back from a second, loopback
connection of its own, so the same fields) is also sent through MAVSDK every S seconds.

Runs until stdin closes or it is killed; prints "ready" once every vehicle's plugins are up.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import struct
import sys
import threading

from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action_server import ActionServer
from mavsdk.plugins.mavlink_direct_server import MavlinkDirectServer, MavlinkMessage
from mavsdk.plugins.mission_raw_server import MissionRawServer

FIELDS = ("seq", "frame", "command", "current", "autocontinue", "param1", "param2", "param3",
          "param4", "x", "y", "z", "mission_type")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sysid", type=int, action="append", required=True,
                    help="the vehicle's system id (repeated: one per vehicle)")
    ap.add_argument("--connect", action="append", required=True,
                    help="MAVSDK connection URL (one per --sysid)")
    ap.add_argument("--out", action="append", required=True,
                    help="JSON file of the missions received (one per --sysid)")
    ap.add_argument("--refuse-arm", action="store_true", help="refuse to arm")
    ap.add_argument("--heartbeat-period", type=float, metavar="S",
                    help="also send MAVSDK's latest HEARTBEAT every S seconds")
    args = ap.parse_args()
    if not len(args.sysid) == len(args.connect) == len(args.out):
        ap.error("give one --connect and one --out per --sysid")

    stop = threading.Event()
    vehicles = [_vehicle(sysid, url, out, refuse_arm=args.refuse_arm,
                         heartbeat_period=args.heartbeat_period, stop=stop)
                for sysid, url, out in zip(args.sysid, args.connect, args.out)]
    failed = False
    for sysid, (_, beats, started) in zip(args.sysid, vehicles):  # every vehicle started
        # MAVSDK sends a HEARTBEAT at once: none means the repeating is broken
        if beats is not None and not started.wait(5.0):
            print(f"mavsdk_vehicle: vehicle {sysid}: no HEARTBEAT of MAVSDK's own to repeat",
                  file=sys.stderr)
            failed = True
            break
    if not failed:
        print("ready", flush=True)
        sys.stdin.read()  # until the test closes our stdin
    stop.set()
    for sdk, beats, _ in vehicles:
        if beats is not None:
            beats.join()
        sdk.destroy()
    return 1 if failed else 0


def _vehicle(sysid: int, url: str, out: str, *, refuse_arm: bool,
             heartbeat_period: float | None, stop: threading.Event):
    """One vehicle (its own Mavsdk instance: its own system id, connection and plugins) in
    this process; with the thread that repeats its HEARTBEAT and the event it sets once it
    has one to repeat (both None without `heartbeat_period`)."""
    config = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
    config.system_id = sysid
    sdk = Mavsdk(config)
    sdk.add_any_connection(url)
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
            tmp = out + ".tmp"
            with open(tmp, "w") as f:
                json.dump({"results": [str(result)], **received}, f)
            os.replace(tmp, out)

    mission = MissionRawServer(component)
    mission.subscribe_incoming_mission(on_mission)
    action = ActionServer(component)
    action.set_armable(not refuse_arm, False)
    action.set_disarmable(True, True)
    action.set_allow_takeoff(True)
    # the plugins live as long as the vehicle (the process)
    _keep.append((component, mission, action, on_mission))
    if not heartbeat_period:
        return sdk, None, None
    echo = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    echo.bind(("127.0.0.1", 0))
    sdk.add_any_connection(f"udpout://127.0.0.1:{echo.getsockname()[1]}")
    started = threading.Event()
    beats = threading.Thread(target=_repeat_heartbeats, daemon=True, args=(
        MavlinkDirectServer(component), echo, sysid, heartbeat_period, started, stop))
    beats.start()
    return sdk, beats, started


_keep: list = []


HEARTBEAT_FIELDS = ("custom_mode", "type", "autopilot", "base_mode", "system_status",
                    "mavlink_version")


def _heartbeat(frame: bytes, sysid: int) -> dict | None:
    """The fields of a MAVLink 2 HEARTBEAT frame from (sysid, component 1), else None."""
    if len(frame) < 11 or frame[0] != 0xFD or frame[5:7] != bytes([sysid, 1]) \
            or frame[7:10] != b"\0\0\0":
        return None
    payload = frame[10:10 + frame[1]].ljust(9, b"\0")  # MAVLink 2 cuts trailing zeros
    return dict(zip(HEARTBEAT_FIELDS, struct.unpack("<IBBBBB", payload[:9]), strict=True))


def _repeat_heartbeats(direct: MavlinkDirectServer, echo: socket.socket, sysid: int,
                       period: float, started: threading.Event, stop: threading.Event) -> None:
    """MAVSDK's latest HEARTBEAT as it reached `echo` (MAVSDK's own and these), sent again
    through MAVSDK every `period` s until `stop`; `started` once the first is known."""
    fields = None
    echo.settimeout(5.0)  # MAVSDK's first HEARTBEAT comes with the connection
    while not stop.is_set():
        try:
            while True:  # everything waiting: the latest counts
                fields = _heartbeat(echo.recv(65536), sysid) or fields
                echo.setblocking(False)
        except OSError:  # nothing (more) waiting
            pass
        if fields is not None:
            direct.send_message(MavlinkMessage(message_name="HEARTBEAT",
                                               fields_json=json.dumps(fields)))
            started.set()
        stop.wait(period)
    echo.close()


if __name__ == "__main__":
    sys.exit(main())
