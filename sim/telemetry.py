"""What a vehicle streams and sends on request: HEARTBEAT, SYS_STATUS, positions, attitude,
home, extended state, mission current, autopilot version. Rates are in sim time (like SITL
with --speedup): at speedup S a 10 Hz stream arrives at 10*S messages per wall second.
"""

from __future__ import annotations

import math
import time

import numpy as np

from . import limits
from .protocol import (
    DATA_STREAMS,
    MSG_IDS,
    Capability,
    Cmd,
    CopterMode,
    LandedState,
    MavState,
    MavType,
    MissionState,
    Result,
    Sensor,
)
from .state import VehicleState

SENSORS = (Sensor.GYRO | Sensor.ACCEL | Sensor.MAG | Sensor.PRESSURE | Sensor.GPS
           | Sensor.MOTOR_OUTPUTS | Sensor.AHRS | Sensor.PREARM_CHECK)
HOME_INTERVAL = 5.0  # [s sim]
BATTERY_MV = 16800  # [mV] constant: a full 4S LiPo
ARMED_CURRENT_CA = 1500  # [cA] 15 A while armed
BATTERY_ENDURANCE = 1200.0  # [s sim armed] from 100 % to 0 %
NAMES = {v: k for k, v in MSG_IDS.items()}


class Telemetry:
    """Streams of one vehicle (read from its sim.state.VehicleState), each with an interval
    [s sim] (0 = off)."""

    def __init__(self, vehicle: VehicleState, *, rate: float):
        self.v = vehicle
        self.defaults = {
            "HEARTBEAT": 1.0, "SYS_STATUS": 1.0, "EXTENDED_SYS_STATE": 1.0,
            "MISSION_CURRENT": 1.0, "HOME_POSITION": HOME_INTERVAL,
            "GLOBAL_POSITION_INT": 1.0 / rate, "LOCAL_POSITION_NED": 1.0 / rate,
            "ATTITUDE": 1.0 / rate, "GPS_RAW_INT": 0.5, "VFR_HUD": 0.5, "BATTERY_STATUS": 1.0,
            "SYSTEM_TIME": 1.0, "FENCE_STATUS": 1.0,
        }
        self.intervals = dict(self.defaults)
        self.due = dict.fromkeys(self.intervals, 0.0)
        self._senders = {name: getattr(self, name.lower()) for name in self.intervals}
        self._next = 0.0  # earliest due time of any stream
        self.load = 0  # [permille] of the main loop, set by the server
        self.link = None  # sim.link.LinkStats, set by the server: comm error counters

    def tick(self, t: float) -> None:
        if t + 1e-9 < self._next:
            return
        due, senders = self.due, self._senders
        soonest = math.inf
        for name, interval in self.intervals.items():
            if interval > 0:
                d = due[name]
                if t + 1e-9 >= d:
                    senders[name]()
                    d += interval
                    due[name] = d = d if d > t else t + interval
                if d < soonest:
                    soonest = d
        self._next = soonest

    # --- requests ----------------------------------------------------------------------
    def check_request(self, cmd: int, p: list[float]) -> Result:
        """Check REQUEST_MESSAGE / SET_MESSAGE_INTERVAL (applied here) and the other requests;
        bad numbers raise limits.Refused."""
        if cmd in (Cmd.GET_HOME_POSITION, Cmd.REQUEST_AUTOPILOT_CAPABILITIES):
            return Result.ACCEPTED
        top = 0xFFFF if cmd == Cmd.GET_MESSAGE_INTERVAL else 2**24 - 1  # MESSAGE_INTERVAL: u16
        msg_id = limits.whole(p[0], "param1 (message id)", 0, top)
        name = NAMES.get(msg_id)
        if cmd == Cmd.GET_MESSAGE_INTERVAL:
            return Result.ACCEPTED  # answered with MESSAGE_INTERVAL (0: not available)
        if name is None:
            return Result.UNSUPPORTED
        if cmd == Cmd.SET_MESSAGE_INTERVAL:
            if name not in self.intervals:
                return Result.UNSUPPORTED
            us = limits.finite(p[1], "param2 (interval)")
            if us == -1:
                self.intervals[name] = 0.0
            elif us == 0:
                self.intervals[name] = self.defaults[name]
            else:
                limits.in_range(us, "interval", limits.MIN_INTERVAL_US, limits.MAX_INTERVAL_US,
                                " us")
                self.intervals[name] = us / 1e6
                self.due[name] = min(self.due[name], self.v.time + self.intervals[name])
            self._next = self.v.time  # re-plan at the next tick
        return Result.ACCEPTED

    def on_request(self, cmd: int, p: list[float]) -> None:
        if cmd == Cmd.GET_HOME_POSITION:
            self.home_position()
        elif cmd == Cmd.REQUEST_AUTOPILOT_CAPABILITIES:
            self.autopilot_version()
        elif cmd == Cmd.GET_MESSAGE_INTERVAL:
            msg_id = int(p[0])
            name = NAMES.get(msg_id)
            interval = self.intervals.get(name) if name else None
            us = 0 if interval is None else -1 if interval == 0 else round(interval * 1e6)
            self.v.send("message_interval", message_id=msg_id, interval_us=us)
        else:
            getattr(self, NAMES[int(p[0])].lower())()

    def data_stream(self, stream: int, rate: int, on: bool) -> None:
        """REQUEST_DATA_STREAM: the group's messages at `rate` [Hz sim], or off (ArduPilot's
        groups; rates above the physics rate are capped at it; no answer is sent)."""
        streams = DATA_STREAMS if stream == 0 else {stream: DATA_STREAMS.get(stream, ())}
        hz = min(rate, 1.0 / self.v.dt) if on else 0
        for names in streams.values():
            for name in names:
                self.intervals[name] = 1.0 / hz if hz > 0 else 0.0
                self.due[name] = min(self.due[name], self.v.time + self.intervals[name])
        self._next = self.v.time

    # --- messages ----------------------------------------------------------------------
    @property
    def _ms(self) -> int:
        return round(self.v.time * 1000) & 0xFFFFFFFF

    def heartbeat(self) -> None:
        """HEARTBEAT as the personality's autopilot sends it; system_status as ArduCopter's:
        STANDBY on the ground, ACTIVE in the air, EMERGENCY after a crash."""
        v = self.v
        pers = v.personality
        state = MavState.EMERGENCY if v.crashed else \
            MavState.STANDBY if v.landed_state == LandedState.ON_GROUND else MavState.ACTIVE
        v.send("heartbeat", type=int(MavType.QUADROTOR), autopilot=int(pers.autopilot),
               base_mode=pers.base_mode(v), custom_mode=pers.custom_mode(v),
               system_status=int(state), mavlink_version=3)

    def sys_status(self) -> None:
        v = self.v
        st = self.link
        health = SENSORS
        if v.crashed:  # motors and arming checks are honestly not healthy after a crash
            health &= ~(Sensor.MOTOR_OUTPUTS | Sensor.PREARM_CHECK)
        if not v.fence.breached:
            health |= Sensor.GEOFENCE
        enabled = SENSORS  # the fence as ArduPilot's sys_status_enabled(): not report-only
        if v.params["FENCE_ENABLE"] and v.params["FENCE_ACTION"]:
            enabled |= Sensor.GEOFENCE
        v.send("sys_status", onboard_control_sensors_present=int(SENSORS | Sensor.GEOFENCE),
               onboard_control_sensors_enabled=int(enabled),
               onboard_control_sensors_health=int(health),
               load=min(int(self.load), 1000), voltage_battery=BATTERY_MV,
               current_battery=self._current_ca, battery_remaining=self._remaining,
               drop_rate_comm=0,
               errors_comm=_u16(st.bad_data if st else 0),
               errors_count1=_u16(st.unsigned_rejected if st else 0),
               errors_count2=_u16(st.bad_signature if st else 0),
               errors_count3=_u16(st.replayed if st else 0),
               errors_count4=_u16(st.handler_errors + st.encode_errors if st else 0))

    def global_position_int(self) -> None:
        v = self.v
        lat, lon, alt = v.geodetic()
        ilat, ilon = _ints(lat, lon)
        s = v.scale
        ve, vn, vu = (c * s * 100.0 for c in v.velocity)  # [cm/s] map frame (east, north, up)
        v.send("global_position_int", time_boot_ms=self._ms, lat=ilat, lon=ilon,
               alt=_i32(alt * 1000), relative_alt=_i32((alt - v.home_alt) * 1000),
               vx=_i16(vn), vy=_i16(ve), vz=_i16(-vu),
               hdg=round(v.heading * 100) % 36000)

    def local_position_ned(self) -> None:
        v = self.v
        s = v.scale
        de, dn, du = ((p - o) * s for p, o in zip(v.pos.tolist(), v.origin.tolist()))
        ve, vn, vu = (c * s for c in v.velocity)
        v.send("local_position_ned", time_boot_ms=self._ms, x=dn, y=de, z=-du, vx=vn, vy=ve,
               vz=-vu)

    def attitude(self) -> None:
        yaw = math.radians(self.v.heading)
        if yaw > math.pi:
            yaw -= 2 * math.pi
        self.v.send("attitude", time_boot_ms=self._ms, roll=0.0, pitch=0.0, yaw=yaw,
                    rollspeed=0.0, pitchspeed=0.0, yawspeed=0.0)

    def home_position(self) -> None:
        v = self.v
        lat, lon, alt = v.geodetic(v.home)
        ilat, ilon = _ints(lat, lon)
        d = (v.home - v.origin) * v.scale
        v.send("home_position", latitude=ilat, longitude=ilon, altitude=_i32(alt * 1000),
               x=float(d[1]), y=float(d[0]), z=float(-d[2]), q=[1.0, 0.0, 0.0, 0.0],
               approach_x=0.0, approach_y=0.0, approach_z=0.0,
               time_usec=int(v.time * 1e6))

    def extended_sys_state(self) -> None:
        self.v.send("extended_sys_state", vtol_state=0, landed_state=int(self.v.landed_state))

    def mission_current(self) -> None:
        v = self.v
        n = len(v.protocol.mission)
        total = n - v.first if v.has_mission else 0xFFFF  # home excluded; UINT16_MAX: none
        state = v.mission_state if v.has_mission else MissionState.NO_MISSION
        v.send("mission_current", seq=int(v.current), total=total, mission_state=int(state),
               mission_mode=1 if v.mode == CopterMode.AUTO else 2)

    # battery model: constant 16.8 V (a full 4S LiPo), 15 A while armed, the charge falling
    # linearly with armed time to 0 % after BATTERY_ENDURANCE (nothing happens at 0 %)
    @property
    def _remaining(self) -> int:
        return max(0, round(100 * (1 - self.v.armed_time / BATTERY_ENDURANCE)))

    @property
    def _current_ca(self) -> int:
        return ARMED_CURRENT_CA if self.v.armed else 0

    @property
    def _ground_speed(self) -> float:
        """[m/s] (numpy's hypot: libm's, as math.hypot is not)"""
        ve, vn, _ = self.v.velocity
        return float(np.hypot(ve, vn)) * self.v.scale

    def battery_status(self) -> None:
        v = self.v
        used_mah = round(ARMED_CURRENT_CA * 10 * v.armed_time / 3600)  # [mAh]
        v.send("battery_status", id=0, battery_function=0, type=1, temperature=32767,
               voltages=[BATTERY_MV // 4] * 4 + [0xFFFF] * 6, current_battery=self._current_ca,
               current_consumed=used_mah, energy_consumed=-1,
               battery_remaining=self._remaining)

    def gps_raw_int(self) -> None:
        v = self.v
        lat, lon, alt = v.geodetic()
        ilat, ilon = _ints(lat, lon)
        ground = self._ground_speed
        v.send("gps_raw_int", time_usec=int(v.time * 1e6), fix_type=3, lat=ilat, lon=ilon,
               alt=_i32(alt * 1000), eph=100, epv=100, vel=min(round(ground * 100), 65534),
               cog=round(v.heading * 100) % 36000, satellites_visible=10)

    def vfr_hud(self) -> None:
        v = self.v
        ground = self._ground_speed
        flying = v.armed and v.landed_state != LandedState.ON_GROUND
        v.send("vfr_hud", airspeed=ground, groundspeed=ground, heading=round(v.heading) % 360,
               throttle=50 if flying else 0, alt=float(v.geodetic()[2]),
               climb=v.velocity[2] * v.scale)

    def fence_status(self) -> None:
        """FENCE_STATUS while FENCE_ENABLE (ArduCopter sends it only then), and at once on a
        breach."""
        v = self.v
        if not v.params["FENCE_ENABLE"]:
            return
        f = v.fence
        v.send("fence_status", breach_status=int(bool(f.breached)),
               breach_count=min(f.count, 0xFFFF), breach_type=f.breach_type,
               breach_time=f.time_ms & 0xFFFFFFFF)

    def system_time(self) -> None:
        self.v.send("system_time", time_unix_usec=int(time.time() * 1e6), time_boot_ms=self._ms)

    def autopilot_version(self) -> None:
        caps = (Capability.MISSION_FLOAT | Capability.PARAM_FLOAT | Capability.MISSION_INT
                | Capability.COMMAND_INT | Capability.MAVLINK2 | Capability.MISSION_FENCE
                | Capability.MISSION_RALLY)
        self.v.send("autopilot_version", capabilities=int(caps),
                    flight_sw_version=self.v.personality.flight_sw_version, middleware_sw_version=0,
                    os_sw_version=0, board_version=0, flight_custom_version=[0] * 8,
                    middleware_custom_version=[0] * 8, os_custom_version=[0] * 8,
                    vendor_id=0, product_id=0, uid=self.v.id)


def _ints(lat: float, lon: float) -> tuple[int, int]:
    return _i32(lat * 1e7), _i32(lon * 1e7)


def _i32(x: float) -> int:
    """Rounded and clamped to int32 (NaN -> 0): a message field never overflows."""
    return max(-2**31, min(2**31 - 1, round(x))) if math.isfinite(x) else 0


def _u16(n: int) -> int:
    return min(int(n), 0xFFFF)


def _i16(x: float) -> int:
    return max(-32768, min(32767, round(x))) if math.isfinite(x) else 0


__all__ = ["LandedState", "Telemetry"]
