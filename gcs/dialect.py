"""Autopilot dialects: what a vehicle's HEARTBEAT.autopilot says about its conventions.

- ArduPilot (MAV_AUTOPILOT_ARDUPILOTMEGA): mission item 0 is home (the vehicle replaces it
  with its own); ArduCopter custom modes; a mission is flown by arm, DO_SET_MODE AUTO
  (custom mode 3), MISSION_START. Hold is LOITER (5); resume (after a re-plan in flight) is
  AUTO again, which carries on from the current item (MIS_RESTART = 0). It answers every
  MISSION_REQUEST_INT by its seq (GCS_MAVLink's MissionItemProtocol looks the item up), so a download may keep
  several requests outstanding (ArduPilot's documented behaviour; tested against our
  simulator, which answers the same way, not a real ArduPilot).
- PX4 (MAV_AUTOPILOT_PX4): no home item (seq 0 is the first real item); custom_mode is
  main/sub mode; a mission is flown by arm, then DO_SET_MODE AUTO.MISSION (param1
  CUSTOM_MODE_ENABLED, param2 main 4, param3 sub 4), as MAVSDK's `start_mission` does for PX4.
  Hold is AUTO.LOITER (4/3), resume AUTO.MISSION. (PX4's documented conventions; tested
  against our simulator's PX4 personality, not a real PX4.)
- Generic (anything else, e.g. a MAVSDK vehicle): no home item, no mode change; arm, then
  MISSION_START; hold is DO_PAUSE_CONTINUE(0), resume DO_PAUSE_CONTINUE(1).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

from missions.mavlink import (
    Autopilot,
    Cmd,
    CopterMode,
    MissionItem,
    ModeFlag,
    Px4AutoMode,
    Px4MainMode,
    copter_mode_name,
    px4_mode_name,
)


@dataclass(frozen=True, kw_only=True)
class Command:
    """A COMMAND_LONG to send: what it is for (for messages), its number and params."""

    what: str
    command: int
    params: tuple[float, ...] = ()


@dataclass(frozen=True, kw_only=True)
class Dialect:
    """One autopilot family's conventions for missions and flying (module docstring)."""

    name: str
    home_item: bool  # mission seq 0 is home (the vehicle's to replace)
    prepare: tuple[Command, ...]  # after arming, in order
    go: Command  # starts the mission: sent to every vehicle in one synchronised burst
    hold: Command
    resume: Command  # after a hold: fly the mission on from its current item (a re-plan)
    # HEARTBEAT.custom_mode -> "AUTO", "AUTO.MISSION"; a generic vehicle's says nothing to us
    mode_name: Callable[[int], str] = lambda custom_mode: f"custom={custom_mode}"
    # download: requests outstanding at once (1: strictly in order, as MAVSDK's vehicle and
    # PX4 answer; ArduPilot answers every MISSION_REQUEST_INT by its seq)
    download_window: int = 1

    def mission(self, items: list[MissionItem]) -> list[MissionItem]:
        """The mission as this dialect stores it, from one built with a home item at seq 0."""
        if self.home_item:
            return list(items)
        return [replace(it, seq=k) for k, it in enumerate(items[1:])]


CUSTOM = float(ModeFlag.CUSTOM_MODE_ENABLED)

ARDUPILOT = Dialect(
    name="ArduPilot", home_item=True, mode_name=copter_mode_name, download_window=16,
    prepare=(Command(what="switch to AUTO", command=Cmd.DO_SET_MODE,
                     params=(CUSTOM, CopterMode.AUTO)),),
    go=Command(what="start the mission", command=Cmd.MISSION_START, params=(0, 0)),
    hold=Command(what="hold (LOITER)", command=Cmd.DO_SET_MODE, params=(CUSTOM, CopterMode.LOITER)),
    resume=Command(what="resume (AUTO)", command=Cmd.DO_SET_MODE, params=(CUSTOM, CopterMode.AUTO)))

PX4 = Dialect(
    name="PX4", home_item=False, mode_name=px4_mode_name,
    prepare=(),
    go=Command(what="start the mission (AUTO.MISSION)", command=Cmd.DO_SET_MODE,
               params=(CUSTOM, Px4MainMode.AUTO, Px4AutoMode.MISSION)),
    hold=Command(what="hold (AUTO.LOITER)", command=Cmd.DO_SET_MODE,
                 params=(CUSTOM, Px4MainMode.AUTO, Px4AutoMode.LOITER)),
    resume=Command(what="resume (AUTO.MISSION)", command=Cmd.DO_SET_MODE,
                   params=(CUSTOM, Px4MainMode.AUTO, Px4AutoMode.MISSION)))

GENERIC = Dialect(
    name="generic", home_item=False,
    prepare=(),
    go=Command(what="start the mission", command=Cmd.MISSION_START, params=(0, 0)),
    hold=Command(what="hold (pause)", command=Cmd.DO_PAUSE_CONTINUE, params=(0,)),
    resume=Command(what="resume (continue)", command=Cmd.DO_PAUSE_CONTINUE, params=(1,)))


def dialect_for(autopilot: int) -> Dialect:
    """The dialect of a vehicle whose HEARTBEAT.autopilot is `autopilot`."""
    return {Autopilot.ARDUPILOTMEGA: ARDUPILOT, Autopilot.PX4: PX4}.get(autopilot, GENERIC)
