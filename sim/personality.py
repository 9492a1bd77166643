"""Which autopilot a vehicle pretends to be (`sim serve --autopilot`): the HEARTBEAT it sends
and how it reads mode requests and mission numbering. The point mass behind it is the same;
the vehicle's modes are ArduCopter's (CopterMode) inside, translated here.

ArduPilot (ArduCopter 4.5): mission seq 0 is home; custom modes are CopterMode numbers;
base_mode as ArduCopter's GCS_MAVLINK_Copter::base_mode() computes it (CUSTOM_MODE,
MANUAL_INPUT and STABILIZE always, GUIDED in AUTO/GUIDED/RTL/LOITER/BRAKE, SAFETY_ARMED when
armed; never AUTO_ENABLED): 81 disarmed in STABILIZE, 217 armed in AUTO.

PX4 (v1.15): seq 0 is the first real item (no home item); custom_mode = main << 16 | sub <<
24; DO_SET_MODE param1 = CUSTOM_MODE_ENABLED, param2 = main, param3 = sub. Inside: MANUAL,
ALTCTL, STABILIZED, ACRO -> STABILIZE; POSCTL -> LOITER (holds position, flies no mission);
AUTO.LOITER and AUTO.READY -> GUIDED (hold; DO_REPOSITION targets); AUTO.MISSION -> AUTO;
AUTO.RTL -> RTL; AUTO.LAND -> LAND; AUTO.TAKEOFF -> a GUIDED takeoff to MIS_TAKEOFF_ALT.
OFFBOARD is refused (no offboard setpoints are simulated).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from .protocol import (
    Autopilot,
    CopterMode,
    LandedState,
    ModeFlag,
    Px4AutoMode,
    Px4MainMode,
    px4_custom_mode,
    px4_mode_of,
)

if TYPE_CHECKING:
    from .state import VehicleState

COPTER_GUIDED_FLAG = {CopterMode.GUIDED, CopterMode.AUTO, CopterMode.RTL, CopterMode.LOITER,
                      CopterMode.BRAKE}  # ArduCopter's base_mode() sets GUIDED_ENABLED in these
PX4_AUTO_MODES = {CopterMode.GUIDED, CopterMode.AUTO, CopterMode.RTL, CopterMode.LAND,
                  CopterMode.BRAKE}
PX4_MIS_TAKEOFF_ALT = 2.5  # [m above home] PX4's MIS_TAKEOFF_ALT default


@dataclass(frozen=True)
class ModeRequest:
    """A mode a ground station asked for, in the vehicle's terms: the CopterMode to enter,
    and whether it is a takeoff (PX4's AUTO.TAKEOFF)."""

    mode: CopterMode
    takeoff: bool = False


class ArduPilot:
    name = "ardupilot"
    autopilot = Autopilot.ARDUPILOTMEGA
    first_item = 1  # seq of the first flown item: 0 is home
    flight_sw_version = (4 << 24) | (5 << 16) | (0 << 8) | 255  # 4.5.0 official
    auto_takeoff = False  # AUTO on the ground needs a NAV_TAKEOFF first (ArduCopter)
    uses_sub_mode = False  # DO_SET_MODE param3 is ignored

    def custom_mode(self, v: VehicleState) -> int:
        return int(v.mode)

    def base_mode(self, v: VehicleState) -> int:
        base = ModeFlag.CUSTOM_MODE_ENABLED | ModeFlag.MANUAL_INPUT_ENABLED \
            | ModeFlag.STABILIZE_ENABLED
        if v.mode in COPTER_GUIDED_FLAG:
            base |= ModeFlag.GUIDED_ENABLED
        if v.armed:
            base |= ModeFlag.SAFETY_ARMED
        return int(base)

    def mode_request(self, main: int, sub: int) -> ModeRequest | None:
        """DO_SET_MODE param2 / param3 (or SET_MODE custom_mode, sub 0) -> a request."""
        try:
            return ModeRequest(CopterMode(main))
        except ValueError:
            return None

    def mode_request_custom(self, custom_mode: int) -> ModeRequest | None:
        """SET_MODE's custom_mode -> a request."""
        return self.mode_request(custom_mode, 0)


class PX4:
    name = "px4"
    autopilot = Autopilot.PX4
    first_item = 0  # no home item
    flight_sw_version = (1 << 24) | (15 << 16) | (0 << 8) | 255  # v1.15.0 release
    auto_takeoff = True  # AUTO.MISSION on the ground climbs to the first item by itself
    uses_sub_mode = True  # DO_SET_MODE param3 is the sub mode

    _MAIN = {Px4MainMode.MANUAL: CopterMode.STABILIZE, Px4MainMode.ALTCTL: CopterMode.ALT_HOLD,
             Px4MainMode.STABILIZED: CopterMode.STABILIZE, Px4MainMode.ACRO: CopterMode.STABILIZE,
             Px4MainMode.POSCTL: CopterMode.LOITER}
    _AUTO = {Px4AutoMode.READY: CopterMode.GUIDED, Px4AutoMode.LOITER: CopterMode.GUIDED,
             Px4AutoMode.MISSION: CopterMode.AUTO, Px4AutoMode.RTL: CopterMode.RTL,
             Px4AutoMode.LAND: CopterMode.LAND}
    _OUT = {CopterMode.STABILIZE: (Px4MainMode.MANUAL, 0),
            CopterMode.ALT_HOLD: (Px4MainMode.ALTCTL, 0),
            CopterMode.LOITER: (Px4MainMode.POSCTL, 0),
            CopterMode.GUIDED: (Px4MainMode.AUTO, Px4AutoMode.LOITER),
            CopterMode.BRAKE: (Px4MainMode.AUTO, Px4AutoMode.LOITER),
            CopterMode.AUTO: (Px4MainMode.AUTO, Px4AutoMode.MISSION),
            CopterMode.RTL: (Px4MainMode.AUTO, Px4AutoMode.RTL),
            CopterMode.LAND: (Px4MainMode.AUTO, Px4AutoMode.LAND)}

    def custom_mode(self, v: VehicleState) -> int:
        if v.mode == CopterMode.GUIDED and v.landed_state == LandedState.TAKEOFF:
            return px4_custom_mode(Px4MainMode.AUTO, Px4AutoMode.TAKEOFF)
        return px4_custom_mode(*self._OUT.get(v.mode, (Px4MainMode.AUTO, Px4AutoMode.LOITER)))

    def base_mode(self, v: VehicleState) -> int:
        base = ModeFlag.CUSTOM_MODE_ENABLED | ModeFlag.STABILIZE_ENABLED
        if v.mode in PX4_AUTO_MODES:
            base |= ModeFlag.GUIDED_ENABLED | ModeFlag.AUTO_ENABLED
        if v.mode in (CopterMode.STABILIZE, CopterMode.ALT_HOLD, CopterMode.LOITER):
            base |= ModeFlag.MANUAL_INPUT_ENABLED
        if v.armed:
            base |= ModeFlag.SAFETY_ARMED
        return int(base)

    def mode_request(self, main: int, sub: int) -> ModeRequest | None:
        if main == Px4MainMode.AUTO:
            if sub == Px4AutoMode.TAKEOFF:
                return ModeRequest(CopterMode.GUIDED, takeoff=True)
            mode = self._AUTO.get(sub)
        else:
            mode = self._MAIN.get(main)
        return None if mode is None else ModeRequest(mode)

    def mode_request_custom(self, custom_mode: int) -> ModeRequest | None:
        return self.mode_request(*px4_mode_of(custom_mode))


PERSONALITIES = {"ardupilot": ArduPilot, "px4": PX4}


def personality(name: str) -> ArduPilot | PX4:
    """The personality called `name` ("ardupilot" or "px4")."""
    return PERSONALITIES[name]()
