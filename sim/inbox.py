"""What a vehicle does with each incoming message: commands (COMMAND_LONG / COMMAND_INT, each
answered with a COMMAND_ACK, UNSUPPORTED for unknown ones), modes, guided targets, and the
hand-off of mission and parameter messages. The vehicle's actions live in sim.vehicle."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from . import limits
from .mission import MissionProtocol, item_from_message
from .params import Parameters
from .personality import PX4, ArduPilot, ModeRequest
from .protocol import (
    FORCE_ARM_MAGIC,
    POSITION_FRAMES,
    Cmd,
    CopterMode,
    Frame,
    MissionResult,
    MissionType,
    Result,
)
from .telemetry import Telemetry


class Commandable(Protocol):
    """What incoming messages may ask of a vehicle (sim.vehicle.Vehicle is one); actions
    return the COMMAND_ACK result, bad numbers raise limits.Refused."""

    id: int
    mode: CopterMode
    armed: bool
    personality: ArduPilot | PX4
    protocol: MissionProtocol
    params: Parameters
    telemetry: Telemetry
    send: Callable[..., None]

    def refused(self, text: str) -> None: ...
    def arm(self, on: bool, *, force: bool = False) -> Result: ...
    def request_mode(self, req: ModeRequest | None) -> Result: ...
    def set_mode(self, custom: int) -> Result: ...
    def takeoff(self, alt: float, frame: int) -> Result: ...
    def mission_start(self, first: int, last: int) -> Result: ...
    def set_current(self, seq: int) -> bool: ...
    def set_home(self, p: list[float], frame: int) -> Result: ...
    def target(self, lat: float, lon: float, alt: float, frame: int) -> Any: ...
    def goto(self, point: Any) -> Result: ...
    def throttle_up(self) -> None: ...


REQUESTS = (Cmd.REQUEST_MESSAGE, Cmd.REQUEST_AUTOPILOT_CAPABILITIES, Cmd.GET_HOME_POSITION,
            Cmd.GET_MESSAGE_INTERVAL)
FTP_NAK, FTP_ACK = 129, 128  # MAVFTP response opcodes
FTP_ERR_FILE_NOT_FOUND = 10
FTP_SESSION_OPS = {1, 2}  # TerminateSession, ResetSessions: ACKed (nothing to close)
MAV_CMD_SET_MODE_MSG = 11  # COMMAND_ACK.command ArduPilot uses to answer a SET_MODE message


def accepts(v: Commandable, msg: Any) -> bool:
    """Is this message for vehicle v (target system 0 or its own, component 0 or 1)?"""
    ts = getattr(msg, "target_system", None)
    if ts is not None and ts not in (0, v.id):
        return False
    tc = getattr(msg, "target_component", None)
    return tc is None or tc in (0, 1)


def handle(v: Commandable, msg: Any, now: float) -> None:
    """Act on one decoded message; `now` is wall-clock seconds (protocol timeouts)."""
    if not accepts(v, msg):
        return
    kind = msg.get_type()
    if kind in ("COMMAND_LONG", "COMMAND_INT"):
        _command_message(v, msg)
    elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM") and msg.current == 2 \
            and getattr(msg, "mission_type", 0) == MissionType.MISSION:
        _guided_item(v, msg)  # ArduPilot's "guided mode waypoint", not stored
    elif kind == "SET_POSITION_TARGET_GLOBAL_INT":
        _position_target(v, msg)
    elif kind == "MISSION_SET_CURRENT":
        v.set_current(msg.seq)
        v.telemetry.mission_current()
    elif kind.startswith("MISSION_"):
        v.protocol.handle(msg, now)
    elif kind == "SET_MODE":
        ok = v.request_mode(v.personality.mode_request_custom(msg.custom_mode)) \
            if msg.base_mode & 1 else Result.UNSUPPORTED
        v.send("command_ack", command=MAV_CMD_SET_MODE_MSG, result=int(ok))
    elif kind.startswith("PARAM_"):
        v.params.handle(msg)
    elif kind == "REQUEST_DATA_STREAM":
        v.telemetry.data_stream(int(msg.req_stream_id), int(msg.req_message_rate),
                                bool(msg.start_stop) and msg.req_message_rate > 0)
    elif kind == "FILE_TRANSFER_PROTOCOL":
        _ftp(v, msg)
    elif kind == "RC_CHANNELS_OVERRIDE":
        if THROTTLE_UP <= msg.chan3_raw <= THROTTLE_MAX:
            v.throttle_up()  # ArduCopter: AUTO armed on the ground starts on throttle


THROTTLE_UP, THROTTLE_MAX = 1100, 2200  # [us PWM] RC 3 raised above idle, and a sane top


def _ftp(v: Commandable, msg: Any) -> None:
    """MAVFTP: no file system here. Every request gets a NAK (FileNotFound) at once, so
    clients such as MAVProxy fall back to PARAM_REQUEST_LIST without waiting for a timeout."""
    if getattr(msg, "target_network", 0) != 0:
        return
    data = bytes(msg.payload)
    seq, session, opcode = int.from_bytes(data[0:2], "little"), data[2], data[3]
    reply = bytearray(251)
    reply[0:2] = ((seq + 1) & 0xFFFF).to_bytes(2, "little")
    reply[2] = session
    reply[5] = opcode  # req_opcode
    if opcode in FTP_SESSION_OPS:
        reply[3] = FTP_ACK
    else:
        reply[3], reply[4], reply[12] = FTP_NAK, 1, FTP_ERR_FILE_NOT_FOUND
    v.send("file_transfer_protocol", target_network=0, target_system=msg.get_srcSystem(),
           target_component=msg.get_srcComponent(), payload=list(reply))


def _command_message(v: Commandable, msg: Any) -> None:
    p = [msg.param1, msg.param2, msg.param3, msg.param4]
    if msg.get_type() == "COMMAND_INT":
        frame = msg.frame
        p += [msg.x / 1e7, msg.y / 1e7, msg.z] if frame in POSITION_FRAMES else \
            [msg.x, msg.y, msg.z]
    else:
        frame = Frame.GLOBAL_RELATIVE_ALT
        p += [msg.param5, msg.param6, msg.param7]
    cmd = int(msg.command)
    try:
        result = command(v, cmd, p, frame)
    except limits.Refused as e:
        result = e.result
        v.refused(f"{_cmd_name(cmd)}: {e.text}")
    except (ValueError, OverflowError, TypeError) as e:  # a number the checks missed
        result = Result.DENIED
        v.refused(f"{_cmd_name(cmd)}: bad parameter ({e})")
    v.send("command_ack", command=cmd, result=int(result),
           target_system=msg.get_srcSystem(), target_component=msg.get_srcComponent())
    if result == Result.ACCEPTED and cmd in REQUESTS:
        v.telemetry.on_request(cmd, p)


def _cmd_name(cmd: int) -> str:
    try:
        return Cmd(cmd).name
    except ValueError:
        return f"command {cmd}"


def command(v: Commandable, cmd: int, p: list[float], frame: int) -> Result:
    """Execute command `cmd` with params p[0..6] (lat/lon in degrees); the ACK result.
    Every parameter the command uses is checked first (sim.limits; limits.Refused)."""
    if cmd == Cmd.COMPONENT_ARM_DISARM:
        on = limits.whole(p[0], "param1 (arm)", 0, 1)
        return v.arm(bool(on), force=p[1] == FORCE_ARM_MAGIC)
    if cmd == Cmd.DO_SET_MODE:
        base = limits.whole(p[0], "param1 (base mode)", 0, 255)
        if not base & 1:
            return Result.UNSUPPORTED  # only custom modes
        main = limits.whole(p[1], "param2 (custom mode)", 0, 255)
        sub = limits.whole(p[2], "param3 (sub mode)", 0, 255) \
            if v.personality.uses_sub_mode else 0
        return v.request_mode(v.personality.mode_request(main, sub))
    if cmd == Cmd.NAV_TAKEOFF:
        return v.takeoff(p[6], frame)
    if cmd == Cmd.MISSION_START:
        n = len(v.protocol.mission)
        first = limits.whole(p[0], "param1 (first item)", 0, max(n - 1, 0))
        last = limits.whole(p[1], "param2 (last item)", 0, max(n - 1, 0))
        return v.mission_start(first, last)
    if cmd == Cmd.DO_SET_MISSION_CURRENT:
        ok = v.set_current(limits.whole(p[0], "param1 (item)", 0, 65535))
        if ok:
            v.telemetry.mission_current()
        return Result.ACCEPTED if ok else Result.DENIED
    if cmd == Cmd.DO_CHANGE_SPEED:
        if p[1] == -1:
            return Result.ACCEPTED  # -1: no change
        v.params["CRUISE_SPEED"] = limits.speed(p[1], "param2 (speed)")
        return Result.ACCEPTED
    if cmd == Cmd.DO_SET_HOME:
        return v.set_home(p, frame)
    if cmd == Cmd.DO_REPOSITION:
        point = v.target(p[4], p[5], p[6], frame)
        if p[0] != -1 and p[0] != 0:  # -1 / 0: keep the speed
            v.params["CRUISE_SPEED"] = limits.speed(p[0], "param1 (speed)")
        if v.mode != CopterMode.GUIDED and v.armed:
            v.set_mode(CopterMode.GUIDED)
        return v.goto(point)
    if cmd == Cmd.NAV_RETURN_TO_LAUNCH:
        return v.set_mode(CopterMode.RTL)
    if cmd == Cmd.NAV_LAND:
        return v.set_mode(CopterMode.LAND)
    if cmd in (Cmd.REQUEST_MESSAGE, Cmd.SET_MESSAGE_INTERVAL, Cmd.GET_MESSAGE_INTERVAL,
               Cmd.REQUEST_AUTOPILOT_CAPABILITIES, Cmd.GET_HOME_POSITION):
        return v.telemetry.check_request(cmd, p)
    return Result.UNSUPPORTED


def _guided_item(v: Commandable, msg: Any) -> None:
    item = item_from_message(msg)
    try:
        limits.need(not isinstance(item, MissionResult) and item.frame in POSITION_FRAMES,
                    "guided item: bad frame or coordinates")
        result = v.goto(v.target(item.lat, item.lon, item.z, item.frame))
    except limits.Refused as e:
        v.refused(f"guided item: {e.text}")
        result = Result.DENIED
    v.send("mission_ack", target_system=msg.get_srcSystem(),
           target_component=msg.get_srcComponent(),
           type=int(MissionResult.ACCEPTED if result == Result.ACCEPTED else MissionResult.ERROR),
           mission_type=0)


def _position_target(v: Commandable, msg: Any) -> None:
    if msg.type_mask & 0b111 or msg.coordinate_frame not in POSITION_FRAMES:
        return  # velocity / acceleration targets are not simulated
    try:
        v.goto(v.target(msg.lat_int / 1e7, msg.lon_int / 1e7, msg.alt, msg.coordinate_frame))
    except limits.Refused as e:
        v.refused(f"position target: {e.text}")
