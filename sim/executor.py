"""Mission execution as ArduCopter's AP_Mission does it, for a point mass.

One navigation (NAV_*) item is flown at a time. When it starts, the DO_ and CONDITION_ items
between it and the next navigation item run in order while it is flown: DO items at once, a
CONDITION holds back the items after it until it is met (CONDITION_DELAY: param1 seconds
after it started; CONDITION_DISTANCE: within param1 metres of the navigation item's target;
CONDITION_YAW: at once, a point mass turns instantly). Items still waiting when the
navigation item is done are skipped. DO_JUMP is followed when looking for the next navigation
item (param1 target, param2 repeats, -1 for ever). DO items before the first navigation item
run when the mission starts.

What each command does to the point mass: README, "Simulator", command table. Commands with
nothing physical to move (ROI, yaw, servo, relay, camera, gimbal, land start) are logged:
an event in the flight log and a STATUSTEXT at DEBUG severity.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .protocol import Cmd, LandedState, Severity

if TYPE_CHECKING:
    from missions.mavlink import MissionItem

    from .vehicle import Vehicle

NAV = {Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_UNLIM, Cmd.NAV_LOITER_TURNS, Cmd.NAV_LOITER_TIME,
       Cmd.NAV_RETURN_TO_LAUNCH, Cmd.NAV_LAND, Cmd.NAV_TAKEOFF, Cmd.NAV_SPLINE_WAYPOINT,
       Cmd.NAV_DELAY}
CONDITIONS = {Cmd.CONDITION_DELAY, Cmd.CONDITION_DISTANCE, Cmd.CONDITION_YAW}
LOGGED = {Cmd.DO_SET_RELAY, Cmd.DO_REPEAT_RELAY, Cmd.DO_SET_SERVO, Cmd.DO_REPEAT_SERVO,
          Cmd.DO_LAND_START, Cmd.DO_SET_ROI_LOCATION, Cmd.DO_SET_ROI_NONE, Cmd.DO_SET_ROI,
          Cmd.DO_DIGICAM_CONFIGURE, Cmd.DO_DIGICAM_CONTROL, Cmd.DO_MOUNT_CONFIGURE,
          Cmd.DO_MOUNT_CONTROL, Cmd.DO_SET_CAM_TRIGG_DIST, Cmd.DO_SET_CAM_TRIGG_INTERVAL,
          Cmd.DO_GIMBAL_MANAGER_PITCHYAW, Cmd.IMAGE_START_CAPTURE, Cmd.IMAGE_STOP_CAPTURE,
          Cmd.VIDEO_START_CAPTURE, Cmd.VIDEO_STOP_CAPTURE}
DO = LOGGED | {Cmd.DO_CHANGE_SPEED, Cmd.DO_SET_HOME, Cmd.DO_JUMP}
MISSION_COMMANDS = NAV | CONDITIONS | DO
SPLINE_SEGMENTS = 16  # straight pieces a spline leg is flown as
CIRCLE_SEGMENTS = 36  # per turn of LOITER_TURNS
DEFAULT_CIRCLE_RADIUS = 10.0  # [m] LOITER_TURNS with radius 0 (ArduCopter CIRCLE_RADIUS 1000 cm)
MAX_JUMP_HOPS = 64  # DO_JUMPs followed in one search (a loop of DO items is no mission)


def name_of(cmd: int) -> str:
    try:
        return Cmd(cmd).name
    except ValueError:
        return str(cmd)


def find_nav(v: Vehicle, idx: int) -> int | None:
    """Index of the next navigation item from `idx`, following DO_JUMPs (and counting down
    their repeats); None at the end of the mission or past MISSION_START's last item."""
    mission = v.protocol.mission
    last = len(mission) - 1 if v.last_seq is None else min(len(mission) - 1, v.last_seq)
    for _ in range(MAX_JUMP_HOPS + len(mission)):
        if not v.first <= idx <= last:
            return None
        item = mission[idx]
        if item.command in NAV:
            return idx
        if item.command == Cmd.DO_JUMP:
            left = v.jumps.get(idx, int(item.param2))
            target = int(item.param1)
            if left != 0 and v.first <= target < len(mission) and target != idx:
                v.jumps[idx] = left - 1 if left > 0 else left
                idx = target
                continue
        idx += 1
    return None


def start(v: Vehicle) -> bool:
    """Begin the current item (AUTO, mission active): run DO items up to a navigation item,
    then fly that. False when there is nothing left (the mission is complete)."""
    mission = v.protocol.mission
    if not v.first <= v.current < len(mission):
        return False
    if mission[v.current].command not in NAV:  # DO items before the navigation item
        v.do_cursor, v.condition = v.current, None
        run_do(v, stop_at_jump=False)
        nav = find_nav(v, v.current)
        if nav is None:
            return False
        v.current = nav
        v.telemetry.mission_current()
    item = mission[v.current]
    if v.landed_state == LandedState.ON_GROUND and v.personality.auto_takeoff \
            and item.command not in (Cmd.NAV_TAKEOFF, Cmd.NAV_LAND, Cmd.NAV_DELAY):
        v.queue_takeoff(v.item_point(item)[2])  # PX4: climb first, then this item
        return True
    v.nav_target = v.item_point(item) if item.command not in (
        Cmd.NAV_RETURN_TO_LAUNCH, Cmd.NAV_DELAY) else v.home.copy()
    v.do_cursor, v.condition = v.current + 1, None
    run_do(v)
    fly_nav(v, item)
    return True


def run_do(v: Vehicle, stop_at_jump: bool = True) -> None:
    """Run the DO / CONDITION items from v.do_cursor until a navigation item, a DO_JUMP or an
    unmet condition."""
    mission = v.protocol.mission
    while v.do_cursor is not None and v.do_cursor < len(mission):
        item = mission[v.do_cursor]
        if item.command in NAV or (item.command == Cmd.DO_JUMP and stop_at_jump):
            v.do_cursor = None
            return
        if item.command in CONDITIONS:
            if v.condition is None:
                v.condition = (v.do_cursor, v.time + v.substep)
                log_item(v, item)
            if not condition_met(v, item, v.condition[1]):
                return
            v.condition = None
        elif item.command != Cmd.DO_JUMP:
            do_item(v, item)
        v.do_cursor += 1
    v.do_cursor = None


def condition_met(v: Vehicle, item: MissionItem, since: float) -> bool:
    if item.command == Cmd.CONDITION_DELAY:
        return v.time + v.substep + 1e-9 >= since + item.param1
    if item.command == Cmd.CONDITION_DISTANCE:
        target = v.nav_target if v.nav_target is not None else v.pos
        return float(np.linalg.norm(target - v.pos)) * v.scale <= item.param1 + 1e-9
    return True  # CONDITION_YAW


def do_item(v: Vehicle, item: MissionItem) -> None:
    if item.command == Cmd.DO_CHANGE_SPEED:
        if item.param2 > 0:
            v.params["CRUISE_SPEED"] = float(item.param2)
    elif item.command == Cmd.DO_SET_HOME:
        if int(item.param1) == 1 or (item.x == 0 and item.y == 0):
            v.home = v.pos.copy()
        else:
            v.home = v.point(item.lat, item.lon, item.z, item.frame)  # checked at upload
        v.telemetry.home_position()
    log_item(v, item, text=item.command in LOGGED)


def log_item(v: Vehicle, item: MissionItem, text: bool = True) -> None:
    """A flight-log event and (`text`) a DEBUG STATUSTEXT naming the item and its params."""
    params = " ".join(f"{p:g}" for p in (item.param1, item.param2, item.param3, item.param4))
    where = f" at {item.lat:.7f},{item.lon:.7f}" if item.x or item.y else ""
    line = f"{item.seq} {name_of(item.command)} {params}{where}"
    v.event(f"do {line}")
    if text:
        v.statustext(line, Severity.DEBUG)


def fly_nav(v: Vehicle, item: MissionItem) -> None:
    """Queue the tasks of navigation item `item` (v.current)."""
    seq, cmd = v.current, item.command
    goto, hold = v.queue_goto, v.queue_hold
    if cmd == Cmd.NAV_TAKEOFF:
        v.queue_takeoff(v.nav_target[2], reach_seq=seq, advance=True)
    elif cmd == Cmd.NAV_WAYPOINT:
        wait = max(item.param1, 0.0)
        goto(v.nav_target, reach_seq=seq, advance=wait <= 0)
        if wait > 0:
            hold(wait, advance=True)
    elif cmd == Cmd.NAV_SPLINE_WAYPOINT:
        pts = spline(v, v.nav_target)
        for p in pts[:-1]:
            goto(p)
        wait = max(item.param1, 0.0)
        goto(pts[-1], reach_seq=seq, advance=wait <= 0)
        if wait > 0:
            hold(wait, advance=True)
    elif cmd == Cmd.NAV_LOITER_TURNS:
        pts = circle(v, v.nav_target, item)
        for p in pts[:-1]:
            goto(p)
        goto(pts[-1], reach_seq=seq, advance=True)
    elif cmd in (Cmd.NAV_LOITER_UNLIM, Cmd.NAV_LOITER_TIME):
        goto(v.nav_target, reach_seq=seq)
        forever = cmd == Cmd.NAV_LOITER_UNLIM
        hold(math.inf if forever else max(item.param1, 0.0), advance=not forever)
    elif cmd == Cmd.NAV_DELAY:
        hold(max(item.param1, 0.0), reach_seq=seq, advance=True)
    elif cmd == Cmd.NAV_LAND:
        xy = v.nav_target[:2] if (item.x or item.y) else v.pos[:2]
        v.queue_land(xy, reach_seq=seq)
    elif cmd == Cmd.NAV_RETURN_TO_LAUNCH:
        v.queue_rtl(reach_seq=seq)


def next_nav_point(v: Vehicle) -> np.ndarray | None:
    """Position of the navigation item after the current one (no jumps followed), if any."""
    mission = v.protocol.mission
    for item in mission[v.current + 1:]:
        if item.command in NAV:
            if item.command in (Cmd.NAV_RETURN_TO_LAUNCH, Cmd.NAV_DELAY):
                return None
            return v.item_point(item)
    return None


def spline(v: Vehicle, target: np.ndarray) -> list[np.ndarray]:
    """A cubic Hermite curve from here to `target`: leaving along the current velocity (or
    straight at the target from rest), arriving along the chord to the next waypoint
    (Catmull-Rom), as ArduCopter's spline legs; sampled into SPLINE_SEGMENTS points."""
    p0, p1 = v.pos.copy(), np.asarray(target, float)
    chord = p1 - p0
    length = float(np.linalg.norm(chord))
    if length < 1e-9:
        return [p1]
    speed = float(np.linalg.norm(v.vel))
    t0 = v.vel / speed * length if speed > 1e-9 else chord
    nxt = next_nav_point(v)
    t1 = (nxt - p0) / 2 if nxt is not None and np.linalg.norm(nxt - p0) > 1e-9 else chord
    s = np.linspace(0.0, 1.0, SPLINE_SEGMENTS + 1)[1:, None]
    h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
    h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
    pts = h00 * p0 + h10 * t0 + h01 * p1 + h11 * t1
    pts[-1] = p1
    return list(pts)


def circle(v: Vehicle, centre: np.ndarray, item: MissionItem) -> list[np.ndarray]:
    """LOITER_TURNS: to the circle's east edge, then param1 turns (param3 radius [m],
    negative: counter-clockwise) sampled into CIRCLE_SEGMENTS points per turn."""
    turns = max(int(item.param1), 0)
    r = (abs(item.param3) or DEFAULT_CIRCLE_RADIUS) / v.scale
    sign = 1.0 if item.param3 < 0 else -1.0  # clockwise seen from above: angle decreasing
    n = max(turns * CIRCLE_SEGMENTS, 0)
    ang = sign * np.linspace(0.0, 2 * math.pi * turns, n + 1)
    pts = [np.array([centre[0] + r * math.cos(a), centre[1] + r * math.sin(a), centre[2]])
           for a in ang]
    return pts
