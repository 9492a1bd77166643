"""Fly uploaded missions (the commanding side): arm, then each vehicle's dialect's start
commands (ArduPilot: AUTO, MISSION_START; PX4: AUTO.MISSION; generic: MISSION_START), the
last of them one synchronised burst; then follow every vehicle to the end of its mission.
Ctrl-C tells every vehicle to hold (its dialect's hold mode).

What the vehicles say is gathered by gcs.flight_telemetry, the progress line printed by
gcs.flight_progress; this module sends the commands and decides when the flight is over.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import TextIO

import numpy as np

from gcs.dialect import Command
from gcs.flight_progress import Progress
from gcs.flight_telemetry import Flight, VehicleFlight, observe
from gcs.link import VehicleLink, burst, message_ids, wait_readable
from gcs.mission_build import VehicleMission
from missions import World
from missions.mavlink import Cmd, Result

log = logging.getLogger(__name__)

ARM = Command(what="arm", command=Cmd.COMPONENT_ARM_DISARM, params=(1,))
DISARM = Command(what="disarm", command=Cmd.COMPONENT_ARM_DISARM, params=(0,))
SETTLE = 0.2  # [s wall] telemetry still read after the last goal (the hold at the goal)
# the telemetry streams of our simulator (ArduPilot sends them too) that nothing reads during
# a flight: passed over undecoded (VehicleLink.unread; two thirds of what our simulator sends),
# and switched off for a flight that may re-plan (gcs.replanning)
UNREAD = ("SYS_STATUS", "SYSTEM_TIME", "GPS_RAW_INT", "ATTITUDE", "LOCAL_POSITION_NED", "VFR_HUD",
          "BATTERY_STATUS", "EXTENDED_SYS_STATE")

Observer = Callable[[VehicleLink, object], None]  # one received message of one link

__all__ = ["ARM", "DISARM", "Flight", "FlightError", "VehicleFlight", "ack_all", "disarm", "fly",
           "hold", "result_name"]


def result_name(code: int) -> str:
    """MAV_RESULT by name: "DENIED (2)"."""
    try:
        return f"{Result(code).name} ({code})"
    except ValueError:
        return f"unknown result {code}"


class FlightError(Exception):
    """A vehicle that refused to arm, change mode or start."""


def ack_all(links: list[VehicleLink], command_for: Callable[[VehicleLink], Command],
             timeout: float, observer: Observer | None = None) -> None:
    """Send each link its COMMAND_LONG (`command_for(link)`), re-sending to those that have
    not acknowledged; every message received meanwhile goes to `observer`. Raises
    FlightError naming the vehicles that refused (with MAV_RESULT by name) or never
    answered."""
    pending = {lk.sysid: lk for lk in links}
    cmds = {lk.sysid: command_for(lk) for lk in links}
    refused: dict[int, str] = {}
    deadline = time.monotonic() + timeout
    next_send = 0.0
    while pending and time.monotonic() < deadline:
        if time.monotonic() >= next_send:  # one tight burst: a simulator takes it in one step
            burst(list(pending.values()),
                  lambda lk: lk.command_long(cmds[lk.sysid].command, *cmds[lk.sysid].params))
            next_send = time.monotonic() + 0.5
        wait_readable(list(pending.values()), 0.05)
        for sid, lk in list(pending.items()):
            while (m := lk.poll()) is not None:
                if observer is not None:
                    observer(lk, m)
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


def _drain(links: list[VehicleLink], observer: Observer) -> list[VehicleLink]:
    """Hand every message waiting on `links` to `observer`; the links that sent a position
    (a heartbeat alone is no news)."""
    news = []
    for lk in links:
        while (m := lk.poll()) is not None:
            observer(lk, m)
            if m.get_type() == "GLOBAL_POSITION_INT":
                news.append(lk)
    return news


def start(links: list[VehicleLink], flight: Flight, observer: Observer,
          command_timeout: float) -> None:
    """Arm, the dialects' preparing commands, then the start command to all at once;
    `flight.t0` is the vehicles' clock just before that burst."""
    ack_all(links, lambda lk: ARM, command_timeout, observer)
    for k in range(max(len(lk.dialect.prepare) for lk in links)):
        ack_all([lk for lk in links if len(lk.dialect.prepare) > k],
                 lambda lk, k=k: lk.dialect.prepare[k], command_timeout, observer)
    _drain(links, observer)  # the clock at the start: the latest telemetry before the burst
    flight.t0 = max((v.now for v in flight.vehicles), default=0.0)
    ack_all(links, lambda lk: lk.dialect.go, command_timeout, observer)
    for v in flight.vehicles:
        v.events.append((flight.t0, "mission start"))


def follow(links: list[VehicleLink], flight: Flight, observer: Observer, *, duration: float,
           stall_timeout: float, progress: Progress, replanner=None) -> None:
    """Read telemetry until every vehicle is done (goal, crash, lost), the flight runs far
    past its planned `duration` [s], or a vehicle falls silent (`flight.timed_out`).
    `replanner` (gcs.replanning.Replanner) watches and re-plans; it reads the links of the
    vehicles it is uploading to itself, and it, not the stall timeout, judges one vehicle's
    silence; the stall timeout still ends a flight in which nobody is heard."""
    last_news = {lk.sysid: time.monotonic() for lk in links}
    names = {lk.sysid: lk.name for lk in links}
    while True:
        active = [lk for lk in links if replanner is None or not replanner.is_busy(lk.sysid)]
        wait_readable(active, 0.05)
        for lk in _drain(active, observer):
            last_news[lk.sysid] = time.monotonic()
        planned = duration
        if replanner is not None:
            replanner.step()
            # the missions as re-planned (inf while a re-plan is under way; not kept: once
            # kept, a flight that had re-planned never timed out)
            planned = max(duration, replanner.duration)
            if all(replanner.finished(v) for v in flight.vehicles) and replanner.idle:
                break
        elif all(v.done for v in flight.vehicles):
            break
        now = flight.now
        if now - flight.t0 > 1.5 * planned + 10.0:
            flight.timed_out = True
            log.warning("vehicles still flying %.0f s after the planned end", now - planned)
            break
        if replanner is None:
            silent = [names[s] for s, t in last_news.items()
                      if time.monotonic() - t > stall_timeout]
        else:  # it judges one vehicle's silence; everybody's (a dead simulator or radio) ends it
            heard = max(max(last_news.values()), replanner.last_heard)
            silent = list(names.values()) if time.monotonic() - heard > stall_timeout else []
        if silent:
            flight.timed_out = True
            log.warning("no position from %s for %g s", ", ".join(silent), stall_timeout)
            break
        progress.update(flight)
    end = time.monotonic() + SETTLE  # the last telemetry after the goal (the hold at the goal)
    while time.monotonic() < end:
        wait_readable(links, 0.05)
        _drain(links, observer)


def fly(
    links: list[VehicleLink],
    missions: list[VehicleMission],
    world: World,
    *,
    progress: TextIO | None = None,
    command_timeout: float = 5.0,
    stall_timeout: float = 10.0,
    on_position: Callable[[int, float, np.ndarray], None] | None = None,
    replanner=None,
) -> Flight:
    """Arm, AUTO, synchronised start, follow to the end. `world` is the embedded 3D world.
    `on_position(vehicle id, t [s] from the start, xyz)` hears each position after the
    start (a live view). `replanner` (gcs.replanning.Replanner) re-plans in flight. Raises
    FlightError if a vehicle refuses; returns with `aborted` set after Ctrl-C."""
    by_sysid = {lk.sysid: VehicleFlight(id=m.id, name=lk.name,
                                        last_seq=len(lk.dialect.mission(m.items)) - 1)
                for lk, m in zip(links, missions)}
    flight = Flight(vehicles=[by_sysid[lk.sysid] for lk in links], t0=0.0)

    started = False

    def observer(lk: VehicleLink, m) -> None:
        v = by_sysid[lk.sysid]
        observe(v, m, world, lk)
        if replanner is not None:
            replanner.observe(lk, m)
        if started and on_position is not None and m.get_type() == "GLOBAL_POSITION_INT":
            on_position(v.id, v.t[-1] - flight.t0, v.xyz[-1])

    shown = Progress(progress)
    wall0 = time.monotonic()
    unread = [lk.unread for lk in links]
    for lk in links:
        lk.unread = lk.unread | message_ids(UNREAD)
    try:
        if replanner is not None:
            replanner.open()
        start(links, flight, observer, command_timeout)
        started = True
        if replanner is not None:
            replanner.attach(flight, observer)
        follow(links, flight, observer, duration=max(m.duration for m in missions),
               stall_timeout=stall_timeout, progress=shown, replanner=replanner)
        if flight.timed_out:
            hold(links)
    except KeyboardInterrupt:
        flight.aborted = True
        hold(links)
        for v in flight.vehicles:
            v.events.append((v.now, "aborted by the operator: hold"))
    except FlightError:
        disarm(links)  # some may be armed on their pads already
        raise
    finally:
        for lk, before in zip(links, unread):
            lk.unread = before
        if replanner is not None:
            replanner.close()
        flight.wall_time = time.monotonic() - wall0
        shown.finish(flight)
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
