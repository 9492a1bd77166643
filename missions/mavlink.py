"""The MAVLink core both ends of our link share: numbers (values from the MAVLink common and
ardupilotmega dialects; tests/missions/test_mavlink.py checks each against pymavlink), the
mission item with its message conversion and the rounding MAVLink applies, PX4's custom-mode
encoding, and the signing-key file reader. Plain Python, no pymavlink: the ground station and
the simulator each import this rather than define their own, and still never import each
other; each wraps pymavlink in its own link module.
"""

from __future__ import annotations

import hashlib
import math
import os
import struct
import time
from dataclasses import dataclass, field
from enum import IntEnum, IntFlag
from pathlib import Path
from typing import Any


class CopterMode(IntEnum):
    """ArduCopter custom modes (HEARTBEAT.custom_mode)."""

    STABILIZE = 0
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    BRAKE = 17


class Autopilot(IntEnum):
    """MAV_AUTOPILOT (HEARTBEAT.autopilot): which firmware's conventions a vehicle follows."""

    GENERIC = 0
    ARDUPILOTMEGA = 3
    INVALID = 8  # sent by ground stations and other non-autopilot components
    PX4 = 12


class MavType(IntEnum):
    """MAV_TYPE (HEARTBEAT.type), the few we use."""

    GENERIC = 0
    FIXED_WING = 1
    QUADROTOR = 2
    GCS = 6


class Result(IntEnum):
    """MAV_RESULT for COMMAND_ACK."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4
    IN_PROGRESS = 5
    COMMAND_LONG_ONLY = 7
    COMMAND_INT_ONLY = 8


class ModeFlag(IntFlag):
    """MAV_MODE_FLAG (HEARTBEAT.base_mode)."""

    CUSTOM_MODE_ENABLED = 1
    TEST_ENABLED = 2
    AUTO_ENABLED = 4
    GUIDED_ENABLED = 8
    STABILIZE_ENABLED = 16
    HIL_ENABLED = 32
    MANUAL_INPUT_ENABLED = 64
    SAFETY_ARMED = 128


class Severity(IntEnum):
    """MAV_SEVERITY (STATUSTEXT.severity)."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


class Px4MainMode(IntEnum):
    """PX4's main modes (px4_custom_mode.h: PX4_CUSTOM_MAIN_MODE_*)."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class Px4AutoMode(IntEnum):
    """PX4's sub modes of AUTO (PX4_CUSTOM_SUB_MODE_AUTO_*)."""

    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


def px4_custom_mode(main: int, sub: int = 0) -> int:
    """HEARTBEAT.custom_mode of a PX4 mode: main mode in byte 2, sub mode in byte 3."""
    return (int(main) & 0xFF) << 16 | (int(sub) & 0xFF) << 24


def px4_mode_of(custom_mode: int) -> tuple[int, int]:
    """(main, sub) of a PX4 HEARTBEAT.custom_mode."""
    return (int(custom_mode) >> 16) & 0xFF, (int(custom_mode) >> 24) & 0xFF


def px4_mode_name(custom_mode: int) -> str:
    """"AUTO.MISSION", "POSCTL", or the numbers of an unknown mode."""
    main, sub = px4_mode_of(custom_mode)
    try:
        name = Px4MainMode(main).name
    except ValueError:
        return f"{main}.{sub}"
    if main == Px4MainMode.AUTO:
        try:
            return f"AUTO.{Px4AutoMode(sub).name}"
        except ValueError:
            return f"AUTO.{sub}"
    return name


def copter_mode_name(custom_mode: int) -> str:
    """ArduCopter custom mode number -> name ("AUTO")."""
    try:
        return CopterMode(custom_mode).name
    except ValueError:
        return str(custom_mode)


class Cmd(IntEnum):
    NAV_WAYPOINT = 16
    NAV_LOITER_UNLIM = 17
    NAV_LOITER_TURNS = 18
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    NAV_SPLINE_WAYPOINT = 82
    NAV_DELAY = 93
    CONDITION_DELAY = 112
    CONDITION_DISTANCE = 114
    CONDITION_YAW = 115
    DO_SET_MODE = 176
    DO_JUMP = 177
    DO_CHANGE_SPEED = 178
    DO_REPOSITION = 192
    DO_SET_HOME = 179
    DO_SET_RELAY = 181
    DO_REPEAT_RELAY = 182
    DO_SET_SERVO = 183
    DO_REPEAT_SERVO = 184
    DO_LAND_START = 189
    DO_SET_ROI_LOCATION = 195
    DO_SET_ROI_NONE = 197
    DO_SET_ROI = 201
    DO_DIGICAM_CONFIGURE = 202
    DO_DIGICAM_CONTROL = 203
    DO_MOUNT_CONFIGURE = 204
    DO_MOUNT_CONTROL = 205
    DO_SET_CAM_TRIGG_DIST = 206
    DO_SET_CAM_TRIGG_INTERVAL = 214
    DO_SET_MISSION_CURRENT = 224
    DO_PAUSE_CONTINUE = 193
    MISSION_START = 300
    COMPONENT_ARM_DISARM = 400
    GET_HOME_POSITION = 410
    SET_MESSAGE_INTERVAL = 511
    REQUEST_MESSAGE = 512
    REQUEST_PROTOCOL_VERSION = 519
    REQUEST_AUTOPILOT_CAPABILITIES = 520
    GET_MESSAGE_INTERVAL = 510
    DO_GIMBAL_MANAGER_PITCHYAW = 1000
    IMAGE_START_CAPTURE = 2000
    IMAGE_STOP_CAPTURE = 2001
    VIDEO_START_CAPTURE = 2500
    VIDEO_STOP_CAPTURE = 2501


class MissionResult(IntEnum):
    """MAV_MISSION_RESULT for MISSION_ACK."""

    ACCEPTED = 0
    ERROR = 1
    UNSUPPORTED_FRAME = 2
    UNSUPPORTED = 3
    NO_SPACE = 4
    INVALID = 5
    INVALID_PARAM1 = 6
    INVALID_PARAM2 = 7
    INVALID_PARAM3 = 8
    INVALID_PARAM4 = 9
    INVALID_PARAM5_X = 10
    INVALID_PARAM6_Y = 11
    INVALID_PARAM7 = 12
    INVALID_SEQUENCE = 13
    DENIED = 14
    OPERATION_CANCELLED = 15


class MissionType(IntEnum):
    MISSION = 0
    FENCE = 1
    RALLY = 2


class MissionState(IntEnum):
    """MISSION_CURRENT.mission_state."""

    UNKNOWN = 0
    NO_MISSION = 1
    NOT_STARTED = 2
    ACTIVE = 3
    PAUSED = 4
    COMPLETE = 5


class Frame(IntEnum):
    GLOBAL = 0
    LOCAL_NED = 1
    MISSION = 2
    GLOBAL_RELATIVE_ALT = 3
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6
    GLOBAL_TERRAIN_ALT = 10
    GLOBAL_TERRAIN_ALT_INT = 11


GLOBAL_FRAMES = frozenset({Frame.GLOBAL, Frame.GLOBAL_INT, Frame.GLOBAL_RELATIVE_ALT,
                           Frame.GLOBAL_RELATIVE_ALT_INT})
RELATIVE_FRAMES = frozenset({Frame.GLOBAL_RELATIVE_ALT, Frame.GLOBAL_RELATIVE_ALT_INT})
TERRAIN_FRAMES = frozenset({Frame.GLOBAL_TERRAIN_ALT, Frame.GLOBAL_TERRAIN_ALT_INT})
POSITION_FRAMES = GLOBAL_FRAMES | TERRAIN_FRAMES  # x, y are latitude, longitude


def xy_scale(frame: int) -> float:
    """What MISSION_ITEM_INT's x, y are multiplied by: 1e7 (degrees) for a latitude and
    longitude, 1e4 (metres) for local frames."""
    return 1e7 if frame in POSITION_FRAMES else 1e4


def f32(v: float) -> float:
    """`v` as MAVLink carries it in a float field (IEEE float32; NaN and inf pass, values
    beyond float32's range become inf)."""
    v = float(v)
    try:
        return struct.unpack("<f", struct.pack("<f", v))[0]
    except OverflowError:
        return math.copysign(math.inf, v)


def same_f32(a: float, b: float) -> bool:
    """Equal once both are carried as float32 (NaN equals NaN: an unused param)."""
    a, b = f32(a), f32(b)
    return (math.isnan(a) and math.isnan(b)) or a == b


def deg_e7(deg: float) -> int:
    """Degrees -> the 1e-7 degree integer of MISSION_ITEM_INT / GLOBAL_POSITION_INT."""
    return int(round(deg * 1e7))


class BadItem(ValueError):
    """A mission item message whose fields cannot be an item; `result` says which field."""

    def __init__(self, result: MissionResult, text: str):
        super().__init__(text)
        self.result = result


@dataclass(frozen=True, kw_only=True)
class MissionItem:
    """One mission item in MISSION_ITEM_INT encoding: x, y are latitude, longitude in
    degrees * 1e7 for global frames (metres * 1e4 otherwise), z the altitude [m].
    `float_position`: read from a float MISSION_ITEM, so x, y are only as good as float32
    (~4e-6 deg, ~0.4 m); it takes no part in comparisons."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = MissionType.MISSION
    float_position: bool = field(default=False, compare=False)

    @property
    def lat(self) -> float:
        return self.x / 1e7

    @property
    def lon(self) -> float:
        return self.y / 1e7

    @classmethod
    def from_message(cls, m: Any) -> MissionItem:
        """From a MISSION_ITEM_INT, or a float MISSION_ITEM (scaled to the integer encoding:
        1e7 for latitude/longitude frames, 1e4 otherwise). Raises BadItem for a float position that has
        no integer encoding (NaN, inf, beyond int32)."""
        x, y = m.x, m.y
        as_float = m.get_type() == "MISSION_ITEM"
        if as_float:
            k = xy_scale(m.frame)
            for v, res, name in ((x, MissionResult.INVALID_PARAM5_X, "x"),
                                 (y, MissionResult.INVALID_PARAM6_Y, "y")):
                if not (math.isfinite(v) and -2**31 <= round(v * k) < 2**31):
                    raise BadItem(res, f"item {m.seq}: {name} = {v!r} has no integer encoding")
            x, y = round(x * k), round(y * k)
        return cls(seq=m.seq, frame=m.frame, command=m.command, current=m.current,
                   autocontinue=m.autocontinue, param1=m.param1, param2=m.param2,
                   param3=m.param3, param4=m.param4, x=int(x), y=int(y), z=m.z,
                   mission_type=getattr(m, "mission_type", 0), float_position=as_float)

    def fields(self) -> dict[str, Any]:
        """MISSION_ITEM_INT's fields (pymavlink's names), without the target ids."""
        return {"seq": self.seq, "frame": self.frame, "command": self.command,
                "current": self.current, "autocontinue": self.autocontinue,
                "param1": self.param1, "param2": self.param2, "param3": self.param3,
                "param4": self.param4, "x": self.x, "y": self.y, "z": self.z,
                "mission_type": self.mission_type}


# --- signing -------------------------------------------------------------------------------
SIGNING_EPOCH = 1420070400  # [s, Unix time] of 2015-01-01 00:00 GMT, signing's zero


def signing_timestamp(unix_time: float | None = None) -> int:
    """A MAVLink signing timestamp [10 us since 2015-01-01 GMT] of `unix_time` (now)."""
    t = time.time() if unix_time is None else unix_time
    return int((max(t, SIGNING_EPOCH) - SIGNING_EPOCH) * 100_000)


def read_signing_key(path: str | os.PathLike) -> bytes:
    """A MAVLink 2 signing key file: 32 raw bytes, 64 hex digits, or a passphrase whose key is
    the SHA-256 of its bytes (surrounding white space stripped; as MAVProxy's `signing setup`
    hashes the UTF-8 passphrase typed). Raises ValueError naming the file."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise ValueError(f"{path}: cannot read signing key ({e.strerror or e})") from None
    if len(data) == 32:
        return data
    text = data.strip()
    if not text:
        raise ValueError(f"{path}: empty signing key file")
    if len(text) == 64:
        try:
            return bytes.fromhex(text.decode("ascii"))
        except (UnicodeDecodeError, ValueError):
            pass
    return hashlib.sha256(text).digest()
