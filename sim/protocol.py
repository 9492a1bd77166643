"""MAVLink constants the simulator uses, as Enums: the shared core (missions.mavlink,
re-exported) plus a few only a vehicle needs (tests/sim/test_sim_commands.py checks them
against pymavlink)."""

from __future__ import annotations

from enum import IntEnum, IntFlag

from missions.mavlink import (  # noqa: F401 - re-exported for the simulator's modules
    GLOBAL_FRAMES,
    POSITION_FRAMES,
    RELATIVE_FRAMES,
    TERRAIN_FRAMES,
    Autopilot,
    Cmd,
    CopterMode,
    Frame,
    MavType,
    MissionResult,
    MissionState,
    MissionType,
    ModeFlag,
    Px4AutoMode,
    Px4MainMode,
    Result,
    Severity,
    px4_custom_mode,
    px4_mode_of,
)

ABOVE_HOME_FRAMES = RELATIVE_FRAMES | TERRAIN_FRAMES  # terrain is flat at home's altitude


class LandedState(IntEnum):
    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class MavState(IntEnum):
    STANDBY = 3
    ACTIVE = 4
    EMERGENCY = 6


class Sensor(IntFlag):
    """SYS_STATUS onboard_control_sensors_* bits."""

    GYRO = 1
    ACCEL = 2
    MAG = 4
    PRESSURE = 8
    GPS = 32
    MOTOR_OUTPUTS = 32768
    GEOFENCE = 1048576
    AHRS = 2097152
    PREARM_CHECK = 268435456


class Capability(IntFlag):
    """AUTOPILOT_VERSION.capabilities bits."""

    MISSION_FLOAT = 1
    PARAM_FLOAT = 2
    MISSION_INT = 4
    COMMAND_INT = 8
    MAVLINK2 = 8192
    MISSION_FENCE = 16384
    MISSION_RALLY = 32768


FORCE_ARM_MAGIC = 21196  # ARM_DISARM param2 that forces (dis)arming

# message ids the vehicle can emit on request (REQUEST_MESSAGE / SET_MESSAGE_INTERVAL)
MSG_IDS = {
    "HEARTBEAT": 0, "SYS_STATUS": 1, "SYSTEM_TIME": 2, "GPS_RAW_INT": 24, "ATTITUDE": 30,
    "LOCAL_POSITION_NED": 32, "GLOBAL_POSITION_INT": 33, "MISSION_CURRENT": 42, "VFR_HUD": 74,
    "BATTERY_STATUS": 147, "AUTOPILOT_VERSION": 148, "FENCE_STATUS": 162, "HOME_POSITION": 242,
    "EXTENDED_SYS_STATE": 245,
}
# REQUEST_DATA_STREAM's MAV_DATA_STREAM groups, as ArduPilot fills them (ALL = 0: every one)
DATA_STREAMS = {
    2: ("SYS_STATUS", "GPS_RAW_INT", "MISSION_CURRENT", "FENCE_STATUS"),  # EXTENDED_STATUS
    6: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),  # POSITION
    10: ("ATTITUDE",),  # EXTRA1
    11: ("VFR_HUD",),  # EXTRA2
    12: ("BATTERY_STATUS", "SYSTEM_TIME", "EXTENDED_SYS_STATE"),  # EXTRA3
}
