"""Fly uploaded missions: arm, then each vehicle's dialect's start commands (ArduPilot: AUTO,
MISSION_START; PX4: AUTO.MISSION; generic: MISSION_START), the last of them one synchronised
burst; then follow every vehicle (HEARTBEAT, GLOBAL_POSITION_INT, MISSION_CURRENT,
MISSION_ITEM_REACHED, STATUSTEXT) to the end of its mission, with live progress. Ctrl-C tells
every vehicle to hold (its dialect's hold mode).

Times are the vehicles' own clocks (GLOBAL_POSITION_INT.time_boot_ms): for our simulator that
is simulation time, shared by all vehicles of one `sim serve`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np

from gcs.dialect import Command
from gcs.link import VehicleLink, is_armed, wait_readable
from gcs.mission_build import VehicleMission
from missions import World, from_geodetic
from missions.mavlink import Cmd, MissionState, Result, Severity

log = logging.getLogger(__name__)

ARM = Command(what="arm", command=Cmd.COMPONENT_ARM_DISARM, params=(1,))
DISARM = Command(what="disarm", command=Cmd.COMPONENT_ARM_DISARM, params=(0,))


def result_name(code: int) -> str:
    """MAV_RESULT by name: "DENIED (2)"."""
    try:
        return f"{Result(code).name} ({code})"
    except ValueError:
        return f"unknown result {code}"


class FlightError(Exception):
    """A vehicle that refused to arm, change mode or start."""


@dataclass(kw_only=True, eq=False)
class VehicleFlight:
    """What one vehicle did, as its telemetry said."""

    id: int
    name: str
    last_seq: int
    t: list[float] = field(default_factory=list)  # [s] vehicle clock
    xyz: list[np.ndarray] = field(default_factory=list)  # [map units]
    mode: str = "?"
    armed: bool = False
    current: int = 0
    reached: list[int] = field(default_factory=list)
    goal_time: float | None = None  # [s] vehicle clock when the last item was reached
    complete: bool = False
    crashed: bool = False
    events: list[tuple[float, str]] = field(default_factory=list)  # (t [s], text)

    @property
    def track(self) -> tuple[np.ndarray, np.ndarray]:
        t = np.asarray(self.t, float)
        x = np.asarray(self.xyz, float).reshape(-1, 3)
        # strictly increasing times (duplicated or reordered telemetry dropped)
        keep = np.r_[True, np.diff(t) > 0] if len(t) else np.zeros(0, bool)
        return t[keep], x[keep]

    @property
    def now(self) -> float:
        return self.t[-1] if self.t else 0.0


@dataclass(kw_only=True, eq=False)
class Flight:
    vehicles: list[VehicleFlight]
    t0: float  # [s] vehicle clock of the synchronised start
    aborted: bool = False
    timed_out: bool = False
    wall_time: float = 0.0  # [s]

    @property
    def events(self) -> list[tuple[float, int, str]]:
        out = [(t, v.id, text) for v in self.vehicles for t, text in v.events]
        return sorted(out, key=lambda e: e[0])


def _ack_all(links: list[VehicleLink], command_for: Callable[[VehicleLink], Command],
             timeout: float, flights: dict[int, VehicleFlight] | None = None,
             world: World | None = None) -> None:
    """Send each link its COMMAND_LONG (`command_for(link)`), re-sending to those that have
    not acknowledged; raises FlightError naming the vehicles that refused (with MAV_RESULT
    by name) or never answered."""
    pending = {lk.sysid: lk for lk in links}
    cmds = {lk.sysid: command_for(lk) for lk in links}
    refused: dict[int, str] = {}
    deadline = time.monotonic() + timeout
    next_send = 0.0
    while pending and time.monotonic() < deadline:
        if time.monotonic() >= next_send:  # one tight burst: a simulator takes it in one step
            for sid, lk in pending.items():
                lk.command_long(cmds[sid].command, *cmds[sid].params)
            next_send = time.monotonic() + 0.5
        wait_readable(list(pending.values()), 0.05)
        for sid, lk in list(pending.items()):
            while (m := lk.poll()) is not None:
                if flights is not None:
                    _observe(flights[sid], m, world, lk)
                if m.get_type() != "COMMAND_ACK" or m.command != cmds[sid].command:
                    continue
                if m.result == Result.ACCEPTED:
                    pending.pop(sid, None)
                    break
                if m.result != Result.IN_PROGRESS:
                    refused[sid] = (f"{lk.name} ({lk.dialect.name}) refused to"
                                    f" {cmds[sid].what}: {result_name(m.result)}")
                    pending.pop(sid, None)
                    break
    problems = list(refused.values()) + [
        f"{lk.name} did not acknowledge {cmds[sid].what} within {timeout:g} s"
        for sid, lk in pending.items()]
    if problems:
        raise FlightError("; ".join(problems))


def _observe(v: VehicleFlight, m, world: World | None, link: VehicleLink) -> None:
    t = m.get_type()
    if t == "GLOBAL_POSITION_INT" and world is not None:
        v.t.append(m.time_boot_ms / 1000.0)
        v.xyz.append(from_geodetic(world.geo, m.lat / 1e7, m.lon / 1e7, m.alt / 1000.0))
    elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
        mode, armed = link.dialect.mode_name(m.custom_mode), is_armed(m)
        if v.t and (mode != v.mode or armed != v.armed):
            v.events.append((v.now, f"{'armed' if armed else 'disarmed'}, mode {mode}"))
        if v.armed and not armed and v.goal_time is None and v.t:
            v.crashed = True
        v.mode, v.armed = mode, armed
    elif t == "MISSION_CURRENT":
        v.current = m.seq
        if getattr(m, "mission_state", 0) == MissionState.COMPLETE and v.current == v.last_seq:
            if not v.complete:  # (its MISSION_ITEM_REACHED may have been lost)
                v.events.append((v.now, "mission complete"))
            v.complete = True
    elif t == "MISSION_ITEM_REACHED":
        if m.seq not in v.reached:
            v.reached.append(m.seq)
            v.events.append((v.now, f"item {m.seq} reached"))
        if m.seq == v.last_seq and v.goal_time is None:
            v.goal_time = v.now
            v.complete = True
            v.events.append((v.now, "goal reached"))
    elif t == "STATUSTEXT":
        text = m.text if isinstance(m.text, str) else m.text.decode(errors="replace")
        text = text.rstrip("\x00")
        v.events.append((v.now, f"STATUSTEXT: {text}"))
        low = text.lower()
        if m.severity <= Severity.CRITICAL and ("crash" in low or "collision" in low):
            v.crashed = True


def _progress_line(flights: list[VehicleFlight], t0: float) -> str:
    parts = []
    for v in flights:
        state = "GOAL" if v.complete else ("CRASH" if v.crashed else f"{v.current}/{v.last_seq}")
        parts.append(f"uav{v.id} {state}")
    now = max((v.now for v in flights), default=t0)
    return f"t={max(0.0, now - t0):6.1f}s  " + "  ".join(parts)


def fly(
    links: list[VehicleLink],
    missions: list[VehicleMission],
    world: World,
    *,
    progress: TextIO | None = None,
    command_timeout: float = 5.0,
    stall_timeout: float = 10.0,
) -> Flight:
    """Arm, AUTO, synchronised start, follow to the end. `world` is the embedded 3D world.
    Raises FlightError if a vehicle refuses; returns with `aborted` set after Ctrl-C."""
    flights = {lk.sysid: VehicleFlight(id=m.id, name=lk.name,
                                       last_seq=len(lk.dialect.mission(m.items)) - 1)
               for lk, m in zip(links, missions)}
    order = [flights[lk.sysid] for lk in links]
    wall0 = time.monotonic()
    flight = Flight(vehicles=order, t0=0.0)
    tty = progress is not None and getattr(progress, "isatty", lambda: False)()
    try:
        _ack_all(links, lambda lk: ARM, command_timeout, flights, world)
        for k in range(max(len(lk.dialect.prepare) for lk in links)):
            _ack_all([lk for lk in links if len(lk.dialect.prepare) > k],
                     lambda lk, k=k: lk.dialect.prepare[k], command_timeout, flights, world)
        # the clock at the start: the latest telemetry time before the burst
        for lk in links:
            while (m := lk.poll()) is not None:
                _observe(flights[lk.sysid], m, world, lk)
        flight.t0 = max((v.now for v in order), default=0.0)
        _ack_all(links, lambda lk: lk.dialect.go, command_timeout, flights, world)
        for v in order:
            v.events.append((flight.t0, "mission start"))
        duration = max(m.duration for m in missions)
        last_news = {lk.sysid: time.monotonic() for lk in links}
        next_print = 0.0
        while True:
            wait_readable(links, 0.05)
            for lk in links:
                while (m := lk.poll()) is not None:
                    _observe(flights[lk.sysid], m, world, lk)
                    if m.get_type() == "GLOBAL_POSITION_INT":  # a heartbeat alone is no news
                        last_news[lk.sysid] = time.monotonic()
            if all(v.complete or v.crashed for v in order):
                break
            now = max(v.now for v in order)
            if now - flight.t0 > 1.5 * duration + 10.0:
                flight.timed_out = True
                log.warning("vehicles still flying %.0f s after the planned end", now - duration)
                break
            silent = [flights[s].name for s, t in last_news.items()
                      if time.monotonic() - t > stall_timeout]
            if silent:
                flight.timed_out = True
                log.warning("no position from %s for %g s", ", ".join(silent), stall_timeout)
                break
            if progress is not None and time.monotonic() >= next_print:
                line = _progress_line(order, flight.t0)
                print(("\r" + line) if tty else line, end="" if tty else "\n", file=progress,
                      flush=True)
                next_print = time.monotonic() + (0.2 if tty else 1.0)
        # the last telemetry after the goal (the hold at the goal)
        end = time.monotonic() + 0.2
        while time.monotonic() < end:
            wait_readable(links, 0.05)
            for lk in links:
                while (m := lk.poll()) is not None:
                    _observe(flights[lk.sysid], m, world, lk)
        if flight.timed_out:
            hold(links)
    except KeyboardInterrupt:
        flight.aborted = True
        hold(links)
        for v in order:
            v.events.append((v.now, "aborted by the operator: hold"))
    except FlightError:
        disarm(links)  # some may be armed on their pads already
        raise
    finally:
        flight.wall_time = time.monotonic() - wall0
        if progress is not None:
            line = _progress_line(order, flight.t0)
            print(("\r" + line + "\n") if tty else line, end="" if tty else "\n", file=progress,
                  flush=True)
    return flight


def hold(links: list[VehicleLink]) -> None:
    """Tell every vehicle to hold where it is (its dialect's hold); best effort, twice, no
    waiting."""
    _best_effort(links, lambda lk: lk.dialect.hold)


def disarm(links: list[VehicleLink]) -> None:
    """Tell every vehicle to disarm (on the ground after a refused start); best effort."""
    _best_effort(links, lambda lk: DISARM)


def _best_effort(links: list[VehicleLink], command_for: Callable[[VehicleLink], Command]) -> None:
    for _ in range(2):
        for lk in links:
            c = command_for(lk)
            lk.command_long(c.command, *c.params)
        time.sleep(0.05)
