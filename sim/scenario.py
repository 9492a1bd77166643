"""A scenario (missions.scenario) played in the simulated world, on the flight clock.

The clock starts (t = 0) at the first physics step at which a vehicle's mission is active
(MISSION_START, or AUTO with a mission): the synchronised start of the ground station's start
burst. Then, at the start of each step:

- an obstacle is part of the collision model for exactly `at <= t < until`, where it is at
  each instant (a moving one translated by velocity x (t - at)): sim.collision.TimedObstacle
  sweeps each vehicle's step against it in the obstacle's own frame (the vehicle's motion
  minus the obstacle's, still a straight line), so contact times are exact within the step;
- a lost vehicle ("silent") stops sending and ignores what it receives (its link is muted)
  and switches to LAND where it is, as ArduCopter's GCS failsafe with FS_GCS_ENABLE = 5 does
  once FS_GCS_TIMEOUT has passed (the scenario's `at` is that moment); "land": STATUSTEXT
  CRITICAL, then LAND, still talking. Either way it keeps being simulated and logged;
- a slowed vehicle flies its GOTO legs (missions, GUIDED, takeoff climbs) at most `factor` x
  the commanded speed, DO_CHANGE_SPEED changes included.

Lost and slow events take effect at the first step starting at or after `at` (at most one
physics step, 0.02 s, late); obstacles are exact. Every event is a flight-log line, and every
obstacle present is logged at the log rate (the line formats: sim/flightlog.py).
"""

from __future__ import annotations

import logging

import numpy as np

from geometry.shapes import translated
from missions import World
from missions.scenario import LostEvent, ObstacleEvent, Scenario, SlowEvent

from .collision import TimedObstacle
from .flightlog import FlightLog, shape_record
from .link import Link
from .protocol import CopterMode, MissionState, Severity
from .vehicle import Vehicle

log = logging.getLogger(__name__)

EPS = 1e-9  # [s]
LOST_TEXT = "Scenario: vehicle lost, landing"


class ScenarioPlayer:
    """Plays `scenario` over the server's vehicles and links (same order) on the flight
    clock; `start` is the sim time of t = 0 (None until a mission is active)."""

    def __init__(self, scenario: Scenario, world: World, vehicles: list[Vehicle],
                 links: list[Link], flightlog: FlightLog, radius: float):
        self.scenario = scenario
        self.vehicles, self.links, self.flightlog = vehicles, links, flightlog
        self.start: float | None = None
        self.pending = [e for e in scenario.events if not isinstance(e, ObstacleEvent)]
        self.obstacles: list[tuple[ObstacleEvent, TimedObstacle]] = []  # 3D, flight clock
        for e in scenario.obstacles:
            v = np.zeros(3) if e.velocity is None else np.r_[e.velocity, [0.0] * (3 - world.dim)]
            off = np.inf if e.until is None else e.until
            self.obstacles.append((e, TimedObstacle(world.embed(e.shape), radius, velocity=v,
                                                    t_on=e.at, t_off=off)))

    # --- the clock and the events --------------------------------------------------------
    def tick(self, now: float, dt: float) -> None:
        """Before the physics step [now, now + dt] (sim s): start the clock, apply what is
        due, log the obstacles that appear or go during the step."""
        if self.start is None:
            if not any(v.mission_state == MissionState.ACTIVE for v in self.vehicles):
                return
            self.start = now
            self.flightlog.record(t=now, event="scenario clock starts",
                                  scenario=self.scenario.name)
            log.info("t=%.2f scenario %s: the flight clock starts", now, self.scenario.name)
        f0 = now - self.start
        while self.pending and self.pending[0].at <= f0 + EPS:
            self._apply(self.pending.pop(0), now)
        for e, o in self.obstacles:
            if f0 - EPS <= e.at < f0 + dt - EPS:
                extra = {"velocity": o.velocity.tolist()} if o.moving else {}
                self.flightlog.record(t=self.start + e.at, at=e.at,
                                      event=f"scenario obstacle {e.name} appears",
                                      obstacle=e.name, shape=shape_record(o.shape), **extra)
            if e.until is not None and f0 - EPS <= e.until < f0 + dt - EPS:
                self.flightlog.record(t=self.start + e.until, at=e.until,
                                      event=f"scenario obstacle {e.name} gone", obstacle=e.name)

    def _apply(self, e: LostEvent | SlowEvent, now: float) -> None:
        v = self.vehicles[e.vehicle - 1]
        what = f"scenario slow {e.factor:g}" if isinstance(e, SlowEvent) else \
            f"scenario lost {e.how}"
        self.flightlog.write(t=now, vid=v.id, xyz=v.pos, mode=v.mode.name, armed=v.armed,
                             event=what, at=e.at)
        log.info("t=%.2f vehicle %d: %s", now, v.id, what)
        if isinstance(e, SlowEvent):
            v.speed_factor = e.factor
            return
        if e.how == "silent":
            self.links[e.vehicle - 1].silent = True
        else:
            v.statustext(LOST_TEXT, Severity.CRITICAL)
        v.set_mode(CopterMode.LAND)

    # --- collisions and the log ------------------------------------------------------------
    def hits(self, t0: float, dt: float, p0: np.ndarray, p1: np.ndarray,
             alive: np.ndarray) -> list[tuple[int, str, float]]:
        """(vehicle index, obstacle name, contact time in [0, 1] of the step) of each contact
        during the step [t0, t0 + dt] (sim s) of the vehicles moving p0 -> p1; `alive`: which
        can still collide (not crashed). A static obstacle can only meet a vehicle standing
        still in the step it appears."""
        if self.start is None:
            return []
        f0 = t0 - self.start
        moving = alive & np.any(p0 != p1, axis=1)
        out = []
        for e, o in self.obstacles:
            idx = np.flatnonzero(alive if o.moving or e.at > f0 - EPS else moving)
            for k, s in o.hits(f0, dt, p0[idx], p1[idx]):
                out.append((int(idx[k]), e.name, s))
        return out

    def log_positions(self, t: float) -> None:
        """One line per obstacle present at sim time t: where it is."""
        if self.start is None:
            return
        f = t - self.start
        for e, o in self.obstacles:
            if e.present(f + EPS):
                shape = translated(o.shape, o.velocity * (f - e.at)) if o.moving else o.shape
                self.flightlog.record(t=t, obstacle=e.name, shape=shape_record(shape))
