"""Valid MAVLink 2 frames (correct CRC, addressed to the vehicle) whose numbers are hostile:
NaN, +-inf, +-1e38, float32 images of integer limits, 1e-30, and integer fields at their
type's limits (signed: both; unsigned: the maximum, since 0 is an ordinary value). Used by
tests/sim/test_sim_fuzz.py and benchmarks/sim_hostile.py.

Every frame is one the vehicle must refuse or ignore without acting: commands without any
parameter the vehicle checks (RTL, LAND) are left out, since any frame of them is valid, and
MISSION_CLEAR_ALL comes only with an invalid mission type (any other is a valid clear).
"""

from __future__ import annotations

import os
import random

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import ardupilotmega as mavlink

HOSTILE_FLOATS = [float("nan"), float("inf"), float("-inf"), 1e38, -1e38, 2147483647.0,
                  -2147483648.0, 4294967295.0, 1e-30, -1e-30, 3e6]
INT_LIMITS = {"int8_t": (-128, 127), "int16_t": (-32768, 32767),
              "int32_t": (-2**31, 2**31 - 1), "int64_t": (-2**63, 2**63 - 1),
              "uint8_t": (255,), "uint16_t": (65535,), "uint32_t": (2**32 - 1,),
              "uint64_t": (2**64 - 1,), "uint8_t_mavlink_version": (255,)}
COMMANDS = [400, 176, 22, 300, 224, 178, 179, 192, 512, 511, 510, 520, 410, 31000]
PARAM_NAMES = [b"CRUISE_SPEED", b"WPNAV_SPEED", b"LAND_SPEED", b"WPNAV_RADIUS", b"RTL_ALT",
               b"SYSID_THISMAV", b"SIM_SPEEDUP", b"NO_SUCH_PARAM"]
# message types the vehicle handles (sim.inbox), each sent with hostile numbers
HANDLED = ["COMMAND_LONG", "COMMAND_INT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_COUNT",
           "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_REQUEST_LIST", "MISSION_ACK",
           "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT", "MISSION_WRITE_PARTIAL_LIST",
           "SET_POSITION_TARGET_GLOBAL_INT", "SET_MODE", "PARAM_SET", "PARAM_REQUEST_READ",
           "PARAM_REQUEST_LIST", "REQUEST_DATA_STREAM", "FILE_TRANSFER_PROTOCOL", "SYSTEM_TIME",
           "RC_CHANNELS_OVERRIDE", "HEARTBEAT"]
FIXED = {"target_component": 1, "confirmation": 0, "target_network": 0}


def _value(ftype: str, n: int, name: str, rng: random.Random):
    if ftype == "char":
        return bytes(rng.choice(PARAM_NAMES)) if name == "param_id" else b"\xff" * max(n, 1)
    if ftype in ("float", "double"):
        vals = [float(rng.choice(HOSTILE_FLOATS)) for _ in range(max(n, 1))]
    else:
        lims = INT_LIMITS[ftype]
        vals = [int(rng.choice(lims)) for _ in range(max(n, 1))]
    return vals if n else vals[0]


def hostile_message(kind: str, sysid: int, rng: random.Random):
    """One message of type `kind` for vehicle `sysid` with hostile values in every field."""
    cls = mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{kind}")]
    fields = {}
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        fields[name] = _value(ftype, n, name, rng)
    if "target_system" in fields:
        fields["target_system"] = sysid
    fields.update({k: v for k, v in FIXED.items() if k in fields})
    if "command" in fields and kind.startswith("COMMAND"):
        fields["command"] = int(rng.choice(COMMANDS))
    if kind.startswith("COMMAND_INT"):
        fields["frame"] = int(rng.choice([0, 3, 5, 6, 10, 11, 255]))
    if "mission_type" in fields and rng.random() < 0.7 and kind != "MISSION_CLEAR_ALL":
        fields["mission_type"] = 0
    if kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and rng.random() < 0.5:
        fields["current"] = 2  # ArduPilot's guided waypoint
        fields["frame"] = int(rng.choice([0, 3, 5, 6]))
        fields["command"] = 16
    if kind == "SET_POSITION_TARGET_GLOBAL_INT" and rng.random() < 0.7:
        fields["type_mask"] = 0b110111111000  # position only: the checked path
        fields["coordinate_frame"] = int(rng.choice([0, 3, 5, 6]))
    return cls(**fields)


def hostile_frames(n: int, sysid: int, seed: int = 0, src_system: int = 66) -> list[bytes]:
    """n packed frames, cycling over HANDLED; every 40th is a well-formed MISSION_COUNT(3)
    from the attacker, so the hostile items that follow reach item validation."""
    rng = random.Random(seed)  # (numpy's Generator: 4x the time, per draw)
    enc = mavlink.MAVLink(None, srcSystem=src_system, srcComponent=190)
    out = []
    for k in range(n):
        if k % 40 == 0:
            msg = mavlink.MAVLink_mission_count_message(sysid, 1, 3, 0)
        else:
            msg = hostile_message(HANDLED[k % len(HANDLED)], sysid, rng)
        out.append(bytes(msg.pack(enc)))
    return out


ACKED_IDS = {mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_INT,
             mavlink.MAVLINK_MSG_ID_SET_MODE}  # each is answered with one COMMAND_ACK


def msg_id(frame: bytes) -> int:
    """Message id of a packed MAVLink 2 frame (-1 for anything else)."""
    return int.from_bytes(frame[7:10], "little") if frame[:1] == b"\xfd" and len(frame) > 10 \
        else -1
