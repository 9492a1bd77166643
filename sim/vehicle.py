"""One simulated multicopter: ArduCopter-like modes and actions, and the mission execution of
a point mass flying at constant speed. It knows MAVLink only by message and field names:
`send(name, **fields)` (sim.link) encodes, sim.inbox decides what incoming messages do.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np

from geometry import support_height
from missions import World, from_geodetic, to_int

from . import executor, inbox, limits
from .fence import FenceError, zones
from .mission import NAV_COMMANDS, MissionItem, MissionProtocol
from .params import Parameters
from .personality import PX4, PX4_MIS_TAKEOFF_ALT, ArduPilot, ModeRequest
from .physics import EPS, across, move_toward
from .protocol import (
    ABOVE_HOME_FRAMES,
    Cmd,
    CopterMode,
    Frame,
    LandedState,
    MissionResult,
    MissionState,
    MissionType,
    Result,
    Severity,
)
from .state import VehicleState
from .telemetry import Telemetry

log = logging.getLogger(__name__)

REFUSAL_WINDOW = 1.0  # [s wall]
REFUSAL_BURST = 10  # [STATUSTEXTs] at most this many refusal texts per window
LAND_CLEARANCE = 1e-4  # [map units] gap kept between a landed sphere and the surface
FENCE_MARGIN = 2.0  # [m] RTL stays this far below FENCE_ALT_MAX (ArduCopter's FENCE_MARGIN)
# FENCE_ACTION -> the mode a breach switches to (ArduCopter; no SmartRTL here: 3 is RTL, 5 land)
FENCE_MODES = {1: CopterMode.RTL, 2: CopterMode.LAND, 3: CopterMode.RTL, 4: CopterMode.BRAKE,
               5: CopterMode.LAND}


class TaskKind(Enum):
    GOTO = "goto"  # straight line at cruise speed
    DESCEND = "descend"  # straight down at LAND_SPEED, then landed
    HOLD = "hold"  # stay for `duration` seconds (inf: forever)


@dataclass(kw_only=True)
class Task:
    kind: TaskKind
    target: np.ndarray | None = None
    duration: float = 0.0  # [s] HOLD only
    reach_seq: int | None = None  # send MISSION_ITEM_REACHED(seq) when this task is done
    advance: bool = False  # move to the next mission item when done
    landed: bool = False  # touching down when done (DESCEND, RTL)


class Vehicle(VehicleState):
    """State (sim.state) and behaviour of vehicle `vid` (1-based = system id) of `world`
    (3D)."""

    def __init__(self, *, vid: int, world: World, send: Callable[..., None],
                 event: Callable[[Vehicle, str], None], rate: float,
                 personality: ArduPilot | PX4 | None = None, speedup: float = 1.0):
        super().__init__(vid=vid, world=world, send=send, personality=personality or ArduPilot())
        self._event = event
        self.substep = 0.0  # [s] into the step being flown (for event times)
        self.params = Parameters(sysid=vid, radius_m=world.radius * self.scale, send=send,
                                 speedup=speedup)
        self.tasks: deque[Task] = deque()
        self.last_seq: int | None = None  # MISSION_START's last item
        self.jumps: dict[int, int] = {}  # DO_JUMP seq -> repeats left
        self.do_cursor: int | None = None  # next DO/CONDITION item to run (sim.executor)
        self.condition: tuple[int, float] | None = None  # (seq, sim start time) pending
        self.nav_target: np.ndarray | None = None  # the navigation item's position
        self.protocol = MissionProtocol(send=send,
                                        home_item=self.home_item if self.first else None,
                                        on_replaced=self._mission_replaced,
                                        check_position=self._check_item)
        self.telemetry = Telemetry(self, rate=rate)
        self.speed_factor = 1.0  # a slowed vehicle (sim.scenario) flies at this x commanded
        self.flew = False  # flown in the last step (else it did not move)
        self.still = True  # the last step left it where it was (set by settle)
        self.refusals = 0  # commands and messages refused by sim.limits
        self._refusal_window, self._refusal_sent = 0.0, 0

    # --- geometry ----------------------------------------------------------------------
    @property
    def speed(self) -> float:
        """Cruise speed [map units/s] (a slowed vehicle's: capped at speed_factor x it)."""
        return self.params["CRUISE_SPEED"] / self.scale * self.speed_factor

    def home_item(self) -> MissionItem:
        lat, lon, alt = self.geodetic(self.home)
        x, y = to_int(lat, lon)
        return MissionItem(seq=0, frame=Frame.GLOBAL, command=Cmd.NAV_WAYPOINT, x=x, y=y, z=alt)

    def point(self, lat: float, lon: float, alt: float, frame: int) -> np.ndarray:
        """A global position (alt AMSL or relative to home per frame) in map coordinates."""
        if frame in ABOVE_HOME_FRAMES:  # terrain frames: flat terrain at home's altitude
            alt += self.home_alt
        return from_geodetic(self.world.geo, lat, lon, alt)

    def target(self, lat: float, lon: float, alt: float, frame: int) -> np.ndarray:
        """point() of a commanded target, checked (sim.limits): valid lat/lon [deg] within
        MAX_RANGE of home, altitude [m] in the band around home; else limits.Refused."""
        lat, lon = limits.lat_lon(lat, lon)
        alt = limits.finite(alt, "altitude")
        rel = alt if frame in ABOVE_HOME_FRAMES else alt - self.home_alt
        limits.need(-limits.ALT_BELOW_HOME <= rel <= limits.ALT_ABOVE_HOME,
                    f"altitude {rel:.4g} m from home out of -{limits.ALT_BELOW_HOME:g}.."
                    f"{limits.ALT_ABOVE_HOME:g} m")
        p = self.point(lat, lon, alt, frame)
        far = float(np.hypot(*(p[:2] - self.home[:2]))) * self.scale
        limits.need(far <= limits.MAX_RANGE,
                    f"target {far / 1000:.4g} km from home, over {limits.MAX_RANGE / 1000:g} km")
        return p

    def _check_item(self, item: MissionItem) -> MissionResult:
        """A navigation item's position against home (as target()); lat = lon = 0 is here."""
        frame, z = item.frame, item.z
        if item.command not in executor.NAV:  # ROI, home, land start: the position only
            frame, z = Frame.GLOBAL_RELATIVE_ALT, 0.0
        try:
            if item.x == 0 and item.y == 0:
                lat, lon, _ = self.geodetic(self.home)
                self.target(lat, lon, z, frame)
            else:
                self.target(item.lat, item.lon, z, frame)
        except limits.Refused as e:
            self.refused(f"mission item {item.seq}: {e.text}")
            return MissionResult.INVALID_PARAM7 if "altitude" in e.text else \
                MissionResult.INVALID_PARAM6_Y if "longitude" in e.text else \
                MissionResult.INVALID_PARAM5_X
        return MissionResult.ACCEPTED

    def item_point(self, item: MissionItem) -> np.ndarray:
        """An item's position; lat = lon = 0 means here (ArduPilot), alt 0 in a relative
        frame on a takeoff/land keeps the current altitude's reference as given."""
        p = self.point(item.lat, item.lon, item.z, item.frame)
        if item.x == 0 and item.y == 0:
            p[:2] = self.pos[:2]
        return p

    def ground_below(self, xy) -> float:
        """Height [map units] a sphere centre rests at when landing at xy: the floor, an
        obstacle top (geometry.support_height) or the own home pad, whichever is highest below."""
        r = max(self.world.radius, 0.0)
        z = support_height(self.world.obstacles, xy, r, ceiling=self.pos[2] - r + 1e-9,
                           floor=float(self.world.lo[2]))
        ground = z + r + LAND_CLEARANCE
        if np.hypot(*(np.asarray(xy) - self.home[:2])) <= max(r, 1e-6) \
                and self.home[2] <= self.pos[2] + 1e-9:
            ground = max(ground, float(self.home[2]))
        return min(ground, float(self.pos[2]))

    # --- events ------------------------------------------------------------------------
    def event(self, name: str) -> None:
        self._event(self, name)

    def statustext(self, text: str, severity: Severity = Severity.INFO) -> None:
        self.send("statustext", severity=int(severity), text=text.encode()[:50])

    def refused(self, text: str) -> None:
        """Say why a command or message was refused (STATUSTEXT WARNING), at most
        REFUSAL_BURST per REFUSAL_WINDOW: a flood of bad input is not echoed as a flood."""
        self.refusals += 1
        now = time.monotonic()
        if now - self._refusal_window > REFUSAL_WINDOW:
            self._refusal_window, self._refusal_sent = now, 0
        if self._refusal_sent < REFUSAL_BURST:
            self._refusal_sent += 1
            self.statustext(text, Severity.WARNING)
        log.debug("vehicle %d refused: %s", self.id, text)

    # --- the physics step --------------------------------------------------------------
    def step(self, dt: float) -> None:
        """Advance `dt` sim seconds: execute tasks (mission, RTL, land, takeoff)."""
        self.prev = self.pos.copy()
        self.still = False
        if self.armed:
            self.armed_time += dt
        self.flew = self.armed and not self.crashed  # only flying moves a vehicle in a step
        if self.flew:
            self._fly(dt)
            self.substep = dt
            if self.condition is not None and self.mode == CopterMode.AUTO \
                    and self.mission_state == MissionState.ACTIVE:
                executor.run_do(self)  # a CONDITION may be met now
            self.substep = 0.0
        self.time += dt
        self.settle(dt)
        if self.armed and not self.crashed and self.landed_state != LandedState.ON_GROUND:
            self._check_fence()

    def settle(self, dt: float) -> None:
        """Velocity and heading from this step's motion (again after a crash moved us)."""
        p, q = self.pos.tolist(), self.prev.tolist()
        self.still = p == q
        vx, vy = (p[0] - q[0]) / dt, (p[1] - q[1]) / dt
        self.velocity = (vx, vy, (p[2] - q[2]) / dt)
        if across(vx, vy):  # the heading, worked out when asked (VehicleState.heading)
            self._heading_of = (vx, vy)

    def _fly(self, dt: float) -> None:
        t_left = dt
        guard = 64 + len(self.protocol.mission)
        while t_left > EPS and guard > 0:
            guard -= 1
            self.substep = dt - t_left  # events in this pass happen at time + substep
            if not self.tasks:
                if not self._refill():
                    break
                continue
            task = self.tasks[0]
            if task.kind == TaskKind.HOLD:
                if math.isinf(task.duration):
                    break
                used = min(t_left, task.duration)
                task.duration -= used
                t_left -= used
                if task.duration > EPS:
                    break
            else:
                speed = self.speed if task.kind == TaskKind.GOTO else \
                    self.params["LAND_SPEED"] / 100.0 / self.scale
                if self.landed_state == LandedState.ON_GROUND:
                    self.landed_state = LandedState.IN_AIR
                if task.kind == TaskKind.DESCEND:
                    self.landed_state = LandedState.LANDING
                self.pos, t_left, arrived = move_toward(self.pos, task.target, speed, t_left)
                if not arrived:
                    break
            self.substep = dt - t_left
            self.tasks.popleft()
            self._task_done(task)
            if not self.armed:
                break

    def _task_done(self, task: Task) -> None:
        if self.landed_state == LandedState.TAKEOFF:
            self.landed_state = LandedState.IN_AIR
        if task.landed:
            self.landed_state = LandedState.ON_GROUND
            self.event("landed")
            self._disarm("landed")
        if task.reach_seq is not None:
            self.send("mission_item_reached", seq=task.reach_seq)
            self.event(f"item_reached {task.reach_seq}")
        if task.advance:
            self._advance()
        elif task.landed and self.mode == CopterMode.AUTO:
            self._complete()

    def _advance(self) -> None:
        """The current navigation item is done: on to the next (sim.executor), or complete."""
        nav = executor.find_nav(self, self.current + 1) if self.armed else None
        if nav is None:
            self._complete()
            return
        self.current = nav
        self.telemetry.mission_current()

    def _complete(self) -> None:
        if self.mission_state != MissionState.COMPLETE:
            self.mission_state = MissionState.COMPLETE
            self.statustext("Mission complete")
            self.event("mission_complete")
            self.telemetry.mission_current()

    def _refill(self) -> bool:
        """Queue the tasks of the current mission item (AUTO only); False if nothing to do."""
        if self.mode != CopterMode.AUTO or self.mission_state != MissionState.ACTIVE:
            return False
        if not executor.start(self):
            self._complete()
            return False
        return True

    def queue_goto(self, target: np.ndarray, reach_seq: int | None = None,
                   advance: bool = False) -> None:
        """Fly straight to `target` [map units]."""
        self.tasks.append(Task(kind=TaskKind.GOTO, target=np.asarray(target, float),
                               reach_seq=reach_seq, advance=advance))

    def queue_hold(self, duration: float, reach_seq: int | None = None,
                   advance: bool = False) -> None:
        """Stay where we are for `duration` [s] (inf: for ever)."""
        self.tasks.append(Task(kind=TaskKind.HOLD, duration=duration, reach_seq=reach_seq,
                               advance=advance))

    def queue_takeoff(self, z: float, **kw) -> None:
        if z <= self.pos[2] + EPS:  # at or below the current altitude: done at once
            self.landed_state = LandedState.IN_AIR
            self.event("takeoff")
            self._task_done(Task(kind=TaskKind.GOTO, target=self.pos, **kw))
            return
        self.event("takeoff")
        self.landed_state = LandedState.TAKEOFF
        self.tasks.append(Task(kind=TaskKind.GOTO, target=np.array([*self.pos[:2], z]), **kw))

    def queue_land(self, xy, reach_seq: int | None = None) -> None:
        if np.hypot(*(np.asarray(xy) - self.pos[:2])) > EPS:
            self.tasks.append(Task(kind=TaskKind.GOTO, target=np.array([*xy, self.pos[2]])))
        ground = self.ground_below(xy)
        self.tasks.append(Task(kind=TaskKind.DESCEND, target=np.array([*xy, ground]),
                               reach_seq=reach_seq, landed=True))

    def queue_rtl(self, reach_seq: int | None = None) -> None:
        """ArduCopter's RTL: climb straight up to RTL_ALT above home (or stay higher), fly
        home at that height, descend onto the home pad at LAND_SPEED, land and disarm."""
        z = max(float(self.pos[2]),
                float(self.home[2]) + self.params["RTL_ALT"] / 100.0 / self.scale)
        if self.ceiling is not None:  # ArduCopter keeps RTL's altitude below the fence
            z = min(z, self.ceiling - FENCE_MARGIN / self.scale)
        if z > self.pos[2] + EPS:
            self.tasks.append(Task(kind=TaskKind.GOTO, target=np.array([*self.pos[:2], z])))
        self.tasks.append(Task(kind=TaskKind.GOTO, target=np.array([*self.home[:2], z])))
        self.tasks.append(Task(kind=TaskKind.DESCEND, target=self.home.copy(),
                               reach_seq=reach_seq, landed=True))

    # --- the fence (sim.fence) -----------------------------------------------------------
    @property
    def ceiling(self) -> float | None:
        """FENCE_ALT_MAX as a map z while the fence is enabled, else None."""
        if not self.params["FENCE_ENABLE"]:
            return None
        return float(self.home[2]) + self.params["FENCE_ALT_MAX"] / self.scale

    def _load_fence(self) -> None:
        try:
            self.fence.zones = zones(self.protocol.lists[MissionType.FENCE], self.point,
                                     self.scale)
        except FenceError as e:
            self.fence.zones = []
            self.statustext(f"Polygon fence(s) invalid: {e}"[:50], Severity.WARNING)
        self.event(f"fence_replaced {len(self.fence.zones)}")

    def _check_fence(self) -> None:
        """ArduCopter's fence_check: each new breach is a STATUSTEXT and a flight-log event,
        then FENCE_STATUS, then the FENCE_ACTION mode."""
        if self.ceiling is None:
            self.fence.breached.clear()
            return
        new = self.fence.check(self.pos, ceiling=self.ceiling, now_ms=round(self.time * 1000))
        if not new:
            return
        for text in new:
            self.statustext(text, Severity.CRITICAL)
            self.event(f"fence breach: {text}")
        self.telemetry.fence_status()
        mode = FENCE_MODES.get(int(self.params["FENCE_ACTION"]))
        if mode is not None and mode != self.mode:
            self.set_mode(mode)

    # --- crashes -----------------------------------------------------------------------
    def crash(self, where: np.ndarray, text: str, event: str) -> None:
        """Stop as crashed at `where`: disarmed, staying put."""
        self.pos = np.asarray(where, float).copy()
        self.crashed = True
        self.armed = False
        self.tasks.clear()
        self.landed_state = LandedState.UNDEFINED
        if self.mission_state == MissionState.ACTIVE:
            self.mission_state = MissionState.PAUSED
        self.statustext(text, Severity.CRITICAL)
        self.event(event)
        self.event("disarmed")

    # --- incoming messages and actions -------------------------------------------------
    def handle(self, msg: Any, now: float) -> None:
        """Act on one decoded message (sim.inbox); `now` is wall-clock seconds."""
        inbox.handle(self, msg, now)

    def arm(self, on: bool, *, force: bool = False) -> Result:
        if on:
            if self.crashed:
                self.statustext("PreArm: vehicle crashed", Severity.CRITICAL)
                return Result.FAILED
            if not self.armed:
                self.armed = True
                self.event("armed")
                if self.personality.auto_takeoff and self.mode == CopterMode.AUTO \
                        and self.has_mission:
                    self._start_or_resume(0)  # PX4: armed in AUTO.MISSION flies it
            return Result.ACCEPTED
        if not self.armed:
            return Result.ACCEPTED
        if self.landed_state != LandedState.ON_GROUND and not force:
            return Result.FAILED  # ArduCopter refuses to disarm in flight unless forced
        if self.landed_state != LandedState.ON_GROUND:
            self.crash(self.pos, "Crash: disarmed in flight", "crash")
            return Result.ACCEPTED
        self._disarm("commanded")
        return Result.ACCEPTED

    def _disarm(self, why: str) -> None:
        self.armed = False
        self.tasks.clear()
        self.event("disarmed")
        log.info("vehicle %d disarmed (%s)", self.id, why)

    def request_mode(self, req: ModeRequest | None) -> Result:
        """A mode request read by the personality (None: no such mode -> FAILED)."""
        if req is None:
            return Result.FAILED
        if req.takeoff:  # PX4's AUTO.TAKEOFF
            return self.takeoff(PX4_MIS_TAKEOFF_ALT, Frame.GLOBAL_RELATIVE_ALT)
        return self.set_mode(req.mode)

    def set_mode(self, custom: int) -> Result:
        try:
            mode = CopterMode(custom)
        except ValueError:
            return Result.FAILED
        in_air = self.landed_state != LandedState.ON_GROUND and not self.crashed
        auto_takeoff = self.personality.auto_takeoff
        if mode == CopterMode.AUTO and auto_takeoff and not self.has_mission:
            self.statustext("Auto: no mission available", Severity.WARNING)
            return Result.FAILED
        if mode == CopterMode.AUTO and self.armed and not in_air and not auto_takeoff \
                and not self._starts_with_takeoff():
            self.statustext("Auto: Missing Takeoff Cmd", Severity.WARNING)
            return Result.FAILED
        if mode == self.mode:
            return Result.ACCEPTED
        self.tasks.clear()
        if self.mode == CopterMode.AUTO and self.mission_state == MissionState.ACTIVE:
            self.mission_state = MissionState.PAUSED
        self.mode = mode
        self.event(f"mode {mode.name}")
        if mode == CopterMode.AUTO and (in_air or auto_takeoff) and self.armed:
            self._start_or_resume(0)
        elif mode == CopterMode.RTL and in_air and self.armed:
            self.queue_rtl()
        elif mode == CopterMode.LAND and self.armed:
            if in_air:
                self.queue_land(self.pos[:2].copy())
            else:
                self._disarm("LAND on the ground")
        self.telemetry.heartbeat()
        return Result.ACCEPTED

    def throttle_up(self) -> None:
        """RC throttle raised (RC_CHANNELS_OVERRIDE): in AUTO, armed on the ground, with the
        mission not yet flying, ArduCopter starts the mission."""
        if self.mode == CopterMode.AUTO and self.armed and not self.crashed \
                and self.landed_state == LandedState.ON_GROUND \
                and self.mission_state != MissionState.ACTIVE and self.has_mission:
            self._start_or_resume(0)
            self.event("mission_start")

    def _starts_with_takeoff(self) -> bool:
        m = self.protocol.mission
        return len(m) > self.first and m[self.first].command == Cmd.NAV_TAKEOFF

    def takeoff(self, alt: float, frame: int) -> Result:
        """GUIDED takeoff to `alt` [m] (AMSL in GLOBAL frames, else above home), checked."""
        alt = limits.finite(alt, "takeoff altitude")
        amsl = alt if frame in (Frame.GLOBAL, Frame.GLOBAL_INT) else self.home_alt + alt
        limits.in_range(amsl - self.home_alt, "takeoff altitude", 0.0, limits.ALT_ABOVE_HOME,
                        " m above home")
        if not self.armed or self.crashed or self.mode == CopterMode.AUTO:
            return Result.FAILED
        z = (amsl - self.world.geo.alt) / self.scale
        if self.mode != CopterMode.GUIDED:
            self.mode = CopterMode.GUIDED
            self.event("mode GUIDED")
        self.tasks.clear()
        self.queue_takeoff(z)
        return Result.ACCEPTED

    def goto(self, point: np.ndarray) -> Result:
        """GUIDED: fly a straight line to `point` (map coordinates) and hold there."""
        if not self.armed or self.crashed or self.mode != CopterMode.GUIDED:
            return Result.FAILED
        self.tasks.clear()
        self.tasks.append(Task(kind=TaskKind.GOTO, target=np.asarray(point, float)))
        self.event("goto")
        return Result.ACCEPTED

    def mission_start(self, first: int, last: int) -> Result:
        if not self.armed or self.crashed or not self.has_mission:
            return Result.FAILED
        if first >= len(self.protocol.mission):
            return Result.DENIED
        if self.mode != CopterMode.AUTO:
            self.tasks.clear()
            self.mode = CopterMode.AUTO
            self.event("mode AUTO")
        self.last_seq = last if last > 0 else None
        self._start_or_resume(first)
        self.event("mission_start")
        return Result.ACCEPTED

    def _start_or_resume(self, first: int) -> None:
        self.tasks.clear()
        restart = first >= 1 or self.current < self.first or self.mission_state in (
            MissionState.COMPLETE, MissionState.NO_MISSION, MissionState.NOT_STARTED)
        if restart:
            if first >= 1:
                self.current = first
            elif self.mission_state == MissionState.NOT_STARTED:
                self.current = max(self.current, self.first)  # DO_SET_MISSION_CURRENT's
            else:
                self.current = self.first
            self.jumps.clear()
        if not self.has_mission:
            self.mission_state = MissionState.NO_MISSION
            return
        self.mission_state = MissionState.ACTIVE
        self.telemetry.mission_current()

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < max(len(self.protocol.mission), 1):
            return False
        self.current = seq
        if self.mode == CopterMode.AUTO and self.mission_state == MissionState.ACTIVE:
            self.tasks.clear()
        elif self.mission_state == MissionState.COMPLETE:
            self.mission_state = MissionState.NOT_STARTED
        return True

    def set_home(self, p: list[float], frame: int) -> Result:
        """DO_SET_HOME: param1 1 = here, 0 = the given position (checked, limits.Refused)."""
        use_current = limits.whole(p[0], "DO_SET_HOME param1", 0, 1)
        if use_current:
            self.home = self.pos.copy()
        else:
            self.home = self.target(p[4], p[5], p[6], Frame.GLOBAL)
        self.telemetry.home_position()
        return Result.ACCEPTED

    def _mission_replaced(self, mission_type: int) -> None:
        if mission_type == MissionType.FENCE:
            self._load_fence()
        if mission_type != MissionType.MISSION:
            return
        n = len(self.protocol.mission)
        self.event(f"mission_replaced {n}")
        if self.mission_state == MissionState.ACTIVE and self.current < n:
            self.tasks.clear()  # fly the new item at the same index
            return
        self.tasks.clear()
        self.jumps.clear()
        self.current = 0 if not self.has_mission else min(max(self.current, 0), n - 1)
        self.mission_state = MissionState.NOT_STARTED if self.has_mission \
            else MissionState.NO_MISSION
        self.telemetry.mission_current()


__all__ = ["NAV_COMMANDS", "Task", "TaskKind", "Vehicle"]
