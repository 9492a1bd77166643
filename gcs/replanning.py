"""Re-planning in flight, the ground-station side (issue 16). During `plan-and-upload --fly` a
`Replanner` watches the flight (gcs.fly's follow loop calls `step()` after each batch of
telemetry), learns of events the way an operator would, and reacts.

Detection (flight clock: seconds from the synchronised start, the vehicles' own clock):
- an obstacle of the scenario file (`--scenario`) is known once the flight clock reaches its
  `at`, never before; a moving one at its velocity from then on, gone after `until`.
- a lost vehicle: no HEARTBEAT and no position for `lost_timeout` seconds (LOST_TIMEOUT, 1 s:
  one HEARTBEAT and ten 10 Hz positions missed), or one that switched to LAND or RTL on its
  own. The silence is counted on the clock of the others' reports, which is the wall clock for
  real vehicles: a stalled simulator, or a stall of ours, silences everybody at once and is no
  loss. A simulator at speedup S runs that clock S times faster than the wall: a timeout of T
  wall seconds would let the team fly S*T seconds (at the default speedup 10 and T = 1 s, five
  map units) before the gcs reacts; counted on the team's clock it is T of flight at any
  speedup, T/S wall seconds. (A link failsafe waits longer: mavlink.io's heartbeat protocol
  counts a system as gone after four or five missed 1 Hz HEARTBEATs, ArduCopter's
  FS_GCS_TIMEOUT is 5 s; separation cannot wait that long.) A silent vehicle that is heard
  again is told to hold where it is.
- a late or slowed vehicle: its position more than `track_tolerance` from where the mission it
  flies puts it at that moment (0.05 map units, or half the separation margin of the missions
  as flown if that is less, at least 0.02: two vehicles each that far off still keep the
  separation), or its speed (the path its positions trace over SPEED_WINDOW) under SLOW_SHARE
  of its mission's, on SLOW_REPORTS new reports in a row. Its mission is then re-timed to how
  it flies (from where it is, at the median of its last reported speeds) if that is still safe, else it is
  re-planned at that speed (`_deviates`).

Reaction, one re-plan at a time (events that come while one is planned and uploaded wait for
it; once it is verified a new one may take over its vehicles not yet gone): assess
(planner.replan.assess) which still-flying vehicles' remaining tracks are no longer safe; hold
those (and a late one) at once (the dialect's hold, gcs.dialect), with every vehicle that
would close in on one of them standing there before it can leave (`_blocked`), and wait until
they report standing still; re-plan them from there (planner.replan) to leave at resume_at =
now + the expected latency in flight time (the planning time per vehicle measured so far,
first by a trial re-plan as the flight starts, x LATENCY_FACTOR, times the vehicles' clock
rate) and build their missions (gcs.mission_build.build_resumed_mission), both in the
planning process; check them as they will be flown against everyone's missions and the known
static hazards, upload and verify them (upload_all) in a helper thread while the main loop
keeps following everyone else; then
DO_SET_MISSION_CURRENT to the first waypoint and, at resume_at, the dialect's resume (AUTO).
Missions verified after they were to leave all leave later together if that is still safe
(`_later`). A re-plan that is not ok, missions that are not safe, an upload that fails: the
vehicles stay held, the gcs says so in one line and tries again (MAX_ATTEMPTS, with the
latency measured, another seed), then holds for good those the planner found no safe re-plan
for and says so; the others are re-planned around them, and everyone is judged against where
they stand from then on. A vehicle that was left with a mission other than the one it flies is
named in that line.

Meanwhile (`_guard`): while a re-plan is under way (its vehicles coming to a stand, planned,
uploaded), a new event is assessed at once and the vehicles it endangers are held (re-planned
when that re-plan is done); the main loop never waits for held vehicles to stand (`_launch`
starts the planning when they do), so no event waits on that; a held vehicle lost or crashed
before it is resumed is never resumed.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import threading
import time
from collections import deque
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from typing import TextIO

import numpy as np

from gcs.dialect import Command
from gcs.flight_report import departure_clock
from gcs.flight_telemetry import Flight, VehicleFlight
from gcs.fly import UNREAD, FlightError, ack_all
from gcs.link import VehicleLink, message_ids
from gcs.mission_build import (
    DEFAULT_TOLERANCE,
    MissionSet,
    VehicleMission,
    build_resumed_mission,
    clearance_radius,
    lift,
)
from gcs.mission_protocol import MissionClient, Timeouts, upload_all
from geometry import ObstacleSet
from missions import World
from missions.mavlink import Cmd
from planner.checks import min_separation, positions_at
from planner.plan import Plan

log = logging.getLogger(__name__)

LOST_TIMEOUT = 1.0  # [s of the team's clock] see the module docstring
LOST_WALL = 0.5  # [s wall] a lone vehicle's least silence (its clock is predicted)
TRACK_TOLERANCE = 0.05  # [map units] at most (see module docstring)
TRACK_FLOOR = 0.02  # [map units] at least
SLOW_SHARE = 0.9  # of the mission's speed
SLOW_REPORTS = 3  # new reports in a row: slow, or off its timeline
SPEED_WINDOW = 0.5  # [s flight] slow: the path its reports trace over this long, too short
# the speed it is re-timed or re-planned at: the median of its last SLOW_REPORTS reported speeds
# (GLOBAL_POSITION_INT vx, vy, vz, 1 cm/s steps: positions, 1 cm steps, measure a crawl
# over a few reports no better than by half; the median drops one physics step's corner)
MOVING_SHARE = 0.01  # of the mission's speed: slower is standing, not a speed to plan at
SETTLE_AFTER = 0.3  # [s flight] no lateness judged this soon after a departure or resume
STOPPED_SPEED = 0.02  # [map units/s] a held vehicle standing still
STOP_WAIT = 2.0  # [s wall] most we wait for held vehicles to stand still
BASE_LATENCY = 0.2  # [s wall] of a re-plan's latency whatever the number of vehicles
PER_VEHICLE = 0.5  # [s wall] per re-planned vehicle, first guess (then as measured: a trial
# re-plan of one vehicle in the planning process at the start, then each re-plan's)
UPLOAD_GUESS = 0.15  # [s wall] an upload and its verification (they run concurrently)
LATENCY_FACTOR = 1.5  # the hold asked for: this x the expected latency
COMMAND_TIME = 0.03  # [s wall] verified at least this long before resume_at, or too late
MAX_ATTEMPTS = 3
OWN_MODES = ("AUTO", "LOITER", "BRAKE", "GUIDED")  # modes we command or fly missions in
LEFT_MISSION = ("LAND", "RTL")  # a vehicle that switches to these on its own is lost


@dataclass(frozen=True, kw_only=True)
class Replan:
    """One re-plan: what caused it, what it did, how long it took."""

    number: int
    t: float  # [s flight clock] when the gcs learnt of the event
    cause: str  # "obstacle popup crosses vehicles 2, 4"
    held: tuple[int, ...]  # vehicles held for it
    replanned: tuple[int, ...]  # vehicles flying new missions (empty if it failed)
    ok: bool  # new missions verified and flown from resume_at
    resume_at: float | None = None  # [s flight clock]
    latency: float | None = None  # [s wall] event to verified missions
    planning_time: float = 0.0  # [s wall] planner.replan, last attempt
    attempts: int = 1
    line: str = ""  # as reported
    plan: Plan | None = None  # the plan flown from then on (planner.replan's; None if it failed)


@dataclass(kw_only=True, eq=False)
class _Job:
    """One attempt at a re-plan, worked in a helper thread."""

    number: int
    attempt: int
    causes: list[str]
    held: tuple[int, ...]
    event_wall: float  # [s monotonic] when the gcs learnt of the (first) event
    event_t: float  # [s flight clock]
    speeds: dict[int, float]
    marks: dict[int, int]  # the held vehicles' reports when held: standing is seen after them
    stop_by: float  # [s monotonic] planned from where they are then if not standing yet
    started: bool = False  # planning under way (the vehicles stand): `_launch`
    started_wall: float = 0.0  # [s monotonic] this attempt's planning start
    now: float = 0.0  # [s flight clock] positions taken
    resume_at: float = 0.0
    positions: dict[int, np.ndarray] = field(default_factory=dict)
    done: threading.Event = field(default_factory=threading.Event)
    result: object = None  # planner.replan.Replanned
    missions: dict[int, VehicleMission] = field(default_factory=dict)
    uploads: dict[int, str | None] = field(default_factory=dict)  # id -> error or None
    problem: str | None = None  # why the attempt failed ("grow": more vehicles needed)
    extra: tuple[int, ...] = ()  # vehicles to add, besides the planner's
    verified_wall: float | None = None
    planning_time: float = 0.0
    resumed: set[int] = field(default_factory=set)  # switched back to AUTO
    clients: list[MissionClient] = field(default_factory=list)  # its uploads
    handover: threading.Event = field(default_factory=threading.Event)  # links wanted
    go: threading.Event = field(default_factory=threading.Event)  # links handed over
    trace: dict[str, float] = field(default_factory=dict)  # [s monotonic] step -> when (log)
    recheck_at: float = np.inf  # [s flight clock] `_overrun`: who would meet its held vehicles


class Replanner:
    """Detects events and re-plans during one flight (module docstring). `scenario`: a
    missions.scenario.Scenario (its obstacles are learnt at their times) or None."""

    def __init__(self, world: World, plan: Plan, missions: MissionSet,
                 links: list[VehicleLink], *, scenario=None, lost_timeout: float = LOST_TIMEOUT,
                 tolerance: float = DEFAULT_TOLERANCE, timeouts: Timeouts | None = None,
                 command_timeout: float = 5.0, out: TextIO | None = None,
                 err: TextIO | None = None, seed: int = 0):
        self.world = world  # the map (2D or 3D): what the planner plans in
        self.w3 = world.embedded()
        self.plan = plan
        self.original = plan
        self.mission_set = missions
        self.missions = {m.id: m for m in missions.missions}
        self.links = {lk.sysid: lk for lk in links}
        self.obstacles = sorted(scenario.obstacles, key=lambda e: e.at) if scenario else []
        self.lost_timeout = lost_timeout
        self.tolerance = tolerance
        self.timeouts = timeouts or Timeouts()
        self.command_timeout = command_timeout
        self.out, self.err = out, err
        self.seed = seed
        margin = missions.separation.distance - missions.required_separation
        self.track_tolerance = float(np.clip(margin / 2, TRACK_FLOOR, TRACK_TOLERANCE)) \
            if np.isfinite(margin) else TRACK_TOLERANCE
        # moving obstacles are kept this much farther off than the radius: a vehicle may fly
        # the track tolerance off its timeline unremarked, its mission the rounding off its plan
        self.moving_margin = self.track_tolerance + tolerance
        self.flight: Flight | None = None
        self.vehicles: dict[int, VehicleFlight] = {}
        self.observer = None
        self.known: list = []  # the scenario's obstacle events learnt so far
        self.gone: set[int] = set()
        self.held: set[int] = set()  # held by us, not yet resumed
        self.abandoned: set[int] = set()  # held for good: no safe re-plan
        self.closed = False  # the flight is over: a re-plan under way is abandoned (close)
        self.busy: set[int] = set()  # links read by the helper thread
        # GLOBAL_POSITION_INT (vy, vx, -vz) [cm/s] last reported, as they came (`_velocity`)
        self.recent: dict[int, deque] = {}
        self.legs: dict[int, list[float]] = {}  # [map units] between its reports (`_speed`)
        self.columns: dict[int, tuple] = {}  # its mission's (t, points, x, y, z) (`_judge_track`)
        self.slow_reports: dict[int, int] = {}  # new reports in a row: slow
        self.late_reports: dict[int, int] = {}  # new reports in a row: off its timeline
        self.judged: dict[int, int] = {}  # reports judged so far, per vehicle
        self.flying_from: dict[int, int] = {}  # the report its departure was seen at
        self.speeds: dict[int, float] = {}  # [map units/s] slowed vehicles, as observed
        self.retimed: dict[int, int] = {}  # missions re-timed to the vehicle's flying, count
        self.pending: list[tuple[str, str, tuple[int, ...]]] = []  # (kind, text, vehicles)
        self.guarded = 0  # pending causes assessed while a re-plan was under way (`_guard`)
        self.early: set[int] = set()  # held by `_guard`, to be re-planned
        self.event_wall: float | None = None
        self.event_t = 0.0
        self.job: _Job | None = None
        # verified, waiting for resume_at, oldest first: a later re-plan may be verified
        # while an earlier one still waits for some of its vehicles (it takes over only the
        # vehicles it re-plans; one slot for both left the earlier one's others held for good,
        # never resumed, and the flight never ended)
        self.waiting: list[_Job] = []
        self.records: list[Replan] = []
        self.numbered = 0  # re-plans started
        self.on_record = None  # called with each Replan as it is made (a live view)
        self.per_vehicle = PER_VEHICLE  # [s wall] planning time per re-planned vehicle
        self.start: float | None = None  # [s vehicle clock] t = 0 of the flight clock
        self.synced = False  # `start` final
        self.first_report: tuple[float, float] | None = None  # (wall, vehicle clock)
        self.last_report = (time.monotonic(), 0.0)  # (wall, vehicle clock), the latest
        self.last_heard = time.monotonic()  # [s wall] any message of any link
        self.reported: dict[int, float] = {}  # [s vehicle clock] last HEARTBEAT or position
        self.silent_lost: set[int] = set()
        self.lost_at: dict[int, float] = {}  # [s vehicle clock] its last report then
        self.pool: ProcessPoolExecutor | None = None
        self.command_rtt: list[float] = []  # [s wall] a command sent to its ACK, measured
        self.lead: float | None = None  # [s flight] a resume is sent this early
        # vehicles not yet seen off: (the resume's lead or None at the start, the mission,
        # the first report that may show the departure)
        self.departing: dict[int, tuple[float | None, VehicleMission, int]] = {}

    # --- wiring into gcs.fly ------------------------------------------------------------
    def open(self) -> None:
        """Start the planning process: a fork of this one (the planner's compiled kernels
        already loaded), so re-planning does not share the interpreter with the telemetry
        loop (at high speedups thousands of messages a second; sharing halved the
        planner's speed). Without fork (not Linux): re-plans run in a thread. And ask the
        vehicles to stop the streams the gcs does not read (UNREAD): a re-plan needs the
        telemetry read as it comes, and with many vehicles at a high speedup parsing them
        all could not keep up."""
        if self.pool is None and "fork" in multiprocessing.get_all_start_methods():
            from planner.replan import planning_world, seed_graph

            seed_graph(planning_world(self.world, self.plan))  # now: the fork inherits it
            self.pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork"))
            self.pool.submit(int).result()  # forked now, before the flight
            # a trial re-plan of one vehicle, in the background: what a re-plan costs here
            sent = time.monotonic()
            trial = self.pool.submit(_replan, self.world, self.plan, dict(
                now=0.0, resume_at=0.0, positions=None, hazards=_no_hazards(),
                replan_ids=(self.plan.vehicles[0].id,), seed=self.seed))
            trial.add_done_callback(lambda f: self._measured(f, time.monotonic() - sent))
        for _ in range(2):  # best effort: a vehicle that refuses streams them on
            for lk in self.links.values():
                for msg_id in sorted(message_ids(UNREAD)):
                    lk.command_long(Cmd.SET_MESSAGE_INTERVAL, msg_id, -1)

    def _measured(self, trial, took: float) -> None:
        """The trial re-plan's time (it planned one vehicle), unless a re-plan measured one."""
        if trial.exception() is None and self.per_vehicle == PER_VEHICLE:
            self.per_vehicle = took
            log.info("trial re-plan of one vehicle: %.2f s", took)

    def close(self) -> None:
        """After the flight: a re-plan still under way is abandoned (its vehicles hold: said
        in one line), the planning process stopped."""
        self.closed = True
        jobs = ([self.job] if self.job is not None else []) + self.waiting
        for job in jobs:
            for c in job.clients:
                c.cancel()
            self._say(f"re-plan {job.number} abandoned at the end of the flight: vehicles"
                      f" {_ids(set(job.held) - job.resumed)} hold"
                      + (" (their uploads were under way: each has its old or its new"
                         " mission)" if job.missions and not job.done.is_set() else ""),
                      warning=True)
        if self.pool is not None:
            if self.job is not None:  # a planning under way: not waited for at exit
                for proc in list(getattr(self.pool, "_processes", {}).values()):
                    proc.terminate()
            self.pool.shutdown(wait=False, cancel_futures=True)
            self.pool = None

    def attach(self, flight: Flight, observer) -> None:
        """Called by gcs.fly once the mission has started."""
        self.flight = flight
        self.vehicles = {v.id: v for v in flight.vehicles}
        self.observer = observer
        self.reported = dict.fromkeys(self.vehicles, flight.t0)
        self.departing = {vid: (None, m, 0) for vid, m in self.missions.items()}

    def observe(self, lk: VehicleLink, m) -> None:
        """Every message of every link (gcs.fly's observer calls it, from the helper thread
        too while that uploads)."""
        self.last_heard = time.monotonic()
        t = m.get_type()
        if t == "GLOBAL_POSITION_INT":
            vt = m.time_boot_ms / 1000.0
            self.recent.setdefault(lk.sysid, deque(maxlen=SLOW_REPORTS)).append(
                (m.vy, m.vx, -m.vz))  # (in map units when asked: most are never looked at)
            self.reported[lk.sysid] = max(self.reported.get(lk.sysid, vt), vt)
            if vt > self.last_report[1]:
                self.last_report = (time.monotonic(), vt)
                if self.first_report is None:
                    self.first_report = self.last_report
        elif t == "HEARTBEAT" and m.get_srcComponent() == 1:
            self.reported[lk.sysid] = max(self.reported.get(lk.sysid, 0.0), self.last_report[1])

    def _velocity(self, vid: int, back: int = 1) -> np.ndarray:
        """[map units/s] the velocity vehicle `vid` reported `back` reports ago (1: the last;
        zero before any)."""
        if vid not in self.recent:
            return np.zeros(3)
        return np.array(self.recent[vid][-back]) / 100.0 / self.w3.geo.scale

    def is_busy(self, sysid: int) -> bool:
        return sysid in self.busy

    @property
    def idle(self) -> bool:
        return self.job is None and not self.waiting and not self.pending

    @property
    def waiting_vehicles(self) -> set[int]:
        """The vehicles held by a verified re-plan, waiting to resume on their new missions."""
        return {vid for j in self.waiting for vid in set(j.held) - j.resumed}

    @property
    def resume(self) -> _Job | None:
        """The oldest re-plan verified and waiting to resume its vehicles (None: none)."""
        return self.waiting[0] if self.waiting else None

    def finished(self, v: VehicleFlight) -> bool:
        return v.done or v.id in self.abandoned

    @property
    def duration(self) -> float:
        """[s flight clock] when the last mission ends, as things stand (a re-plan under
        way: not yet known)."""
        if not self.idle:
            return np.inf
        return max((float(m.t[-1]) for m in self.missions.values()), default=0.0)

    # --- clocks -------------------------------------------------------------------------
    def _sync(self) -> None:
        """Date t = 0 as the flight report does (gcs.flight_report.departure_clock: each
        vehicle's first sample away from its start), until a second of flight has passed.
        `flight.t0`, the clock before the start burst, can be a whole second early at high
        speedups; obstacles must not be learnt before their time."""
        est = departure_clock(self.flight, self.mission_set)
        if est is not None:
            self.start = est
            self.synced = self.flight.now - est > 1.0

    @property
    def clock(self) -> float:
        """[s] the flight clock: the latest vehicle time heard, from the start."""
        return self.flight.now - (self.start if self.start is not None else self.flight.t0)

    def clock_rate(self) -> float:
        """Vehicle seconds per wall second, as observed (the simulator's speedup)."""
        if self.first_report is None:
            return 1.0
        (w0, c0), (w1, c1) = self.first_report, self.last_report
        return (c1 - c0) / (w1 - w0) if w1 - w0 > 0.2 and c1 > c0 else 1.0

    def predicted_clock(self) -> float:
        """The flight clock now, from the latest report and the clock rate."""
        wall, vt = self.last_report
        return vt - self.start + (time.monotonic() - wall) * self.clock_rate()

    # --- the loop -----------------------------------------------------------------------
    def step(self) -> None:
        """Detect, and move the re-plan in progress on; called by gcs.fly's follow loop."""
        if self.flight is None:
            return
        if not self.synced:
            self._sync()
            if self.start is None:
                return
        self._detect()
        if self.job is not None and self.job.handover.is_set() and not self.job.go.is_set():
            for vid in self.job.missions:  # read by the helper thread until it is done
                self.busy.add(vid)
                self.links[vid].tap = lambda m, lk=self.links[vid]: self.observer(lk, m)
            self.job.go.set()
        if self.job is not None and self.job.done.is_set():
            job, self.job = self.job, None
            job.trace["seen"] = time.monotonic()
            log.info("re-plan %d attempt %d: %s", job.number, job.attempt, ", ".join(
                f"{k} +{v - job.event_wall:.3f}" for k, v in job.trace.items()))
            self._finish(job)
        if self.job is None and self.pending:  # (a resume may still be waiting: first)
            causes, self.pending, self.guarded = self.pending, [], 0
            self._react(causes)
        elif self.job is not None and len(self.pending) > self.guarded:
            self._guard()
        if self.job is not None and self.clock >= self.job.recheck_at:
            self._overrun(self.job)
        if self.job is not None and not self.job.started:
            self._launch(self.job)
        for job in list(self.waiting):
            self._resume(job)

    def _say(self, line: str, *, warning: bool = False) -> None:
        stream = self.err if warning else self.out
        if stream is not None:
            print(f"gcs: WARNING: {line}" if warning else line, file=stream, flush=True)

    def _cause(self, kind: str, text: str, ids: tuple[int, ...] = ()) -> None:
        if self.event_wall is None:
            self.event_wall, self.event_t = time.monotonic(), self.clock
        self.pending.append((kind, text, ids))

    def _detect(self) -> None:
        clock = self.clock
        while self.obstacles and self.obstacles[0].at <= clock:
            ev = self.obstacles.pop(0)
            if ev.until is not None and ev.until <= clock:
                continue
            self.known.append(ev)
            self._cause("obstacle", f"{'moving ' if ev.moving else ''}obstacle {ev.name}")
        for vid, v in self.vehicles.items():
            if vid in self.silent_lost and self.reported[vid] > self.lost_at[vid]:
                self.silent_lost.discard(vid)  # back: it must not fly its old mission on
                self._hold((vid,))
                self._cause("lost", f"vehicle {vid} heard again: held where it is", (vid,))
            if vid in self.gone:
                continue
            if v.crashed:  # it stays where it came down
                self.gone.add(vid)
                self._say(f"vehicle {vid} crashed at t={self.clock:.1f} s", warning=True)
                self._cause("lost", f"vehicle {vid} crashed", (vid,))
            elif v.armed and v.mode.endswith(LEFT_MISSION):
                self._lose(v, f"vehicle {vid} left its mission (mode {v.mode})")
            elif vid not in self.busy and self._silent(vid):
                self.silent_lost.add(vid)
                self.lost_at[vid] = self.reported[vid]
                self._lose(v, f"vehicle {vid} lost (no HEARTBEAT or position for"
                              f" {self.lost_timeout:g} s)")
        if not self.synced:
            return
        self._departed()
        for vid, v in self.vehicles.items():
            if vid in self.gone or vid in self.held or vid in self.departing or v.done \
                    or not v.t or v.mode not in ("AUTO", "AUTO.MISSION") \
                    and not v.mode.startswith("custom"):
                continue
            self._judge_track(v)

    def _silent(self, vid: int) -> bool:
        """No report for `lost_timeout` on the team's clock, and nothing waiting on its link
        (the others' reports may only have been read later than its own)."""
        if self._team_clock(vid) - self.reported[vid] <= self.lost_timeout:
            return False
        lk = self.links[vid]
        while (m := lk.poll()) is not None:
            self.observer(lk, m)
        if self._team_clock(vid) - self.reported[vid] <= self.lost_timeout:
            return False
        alone = not any(o != vid and o not in self.gone for o in self.vehicles)
        # alone, the clock is predicted from our wall clock: a stall of ours of a few ms is a
        # second of flight at speedup 200, so the silence must last LOST_WALL of wall time too
        return not alone or time.monotonic() - self.last_report[0] > LOST_WALL

    def _team_clock(self, vid: int) -> float:
        """[s vehicle clock] the latest report of any other vehicle still flying (a stalled
        simulator, or a stall of ours, silences everyone at once: no loss); alone, the
        predicted clock."""
        others = [self.reported[o] for o in self.vehicles if o != vid and o not in self.gone]
        return max(others) if others else self.predicted_clock() + self.start

    def _departed(self) -> None:
        """Date the departures, at the start and after a resume (the first report away from
        the start or hold point, back along the leg at the mission's speed). A command's timing on the vehicle
        varies by a few milliseconds of wall time, which a fast simulator makes tenths of a
        second of flight: a vehicle that left early or late has its expected times shifted
        by as much if its mission, so shifted, still keeps the separation from everyone and
        its distance from the moving obstacles (else it is late: re-planned). The resume
        lead is corrected by the median error of the resumes."""
        errors = []
        for vid, (lead, m, first) in list(self.departing.items()):
            v = self.vehicles[vid]
            xyz = np.asarray(v.xyz[first:], float).reshape(-1, 3)
            away = np.flatnonzero(np.linalg.norm(xyz - m.points[0], axis=1) > 1e-3)
            if not len(away):  # (these reports need not be looked at again)
                self.departing[vid] = (lead, m, first + len(xyz))
                continue
            del self.departing[vid]
            k = first + int(away[0])
            self.flying_from[vid] = k
            d = float(np.linalg.norm(xyz[away[0]] - m.points[0]))
            if len(m.points) < 2 or d > float(np.linalg.norm(m.points[1] - m.points[0])):
                continue  # already past its first leg: cannot be dated
            err = v.t[k] - self.start - d / m.cruise_speed - m.departure_delay
            if lead is not None:
                errors.append(lead + err)
            log.info("vehicle %d left %.3f s %s its time", vid, abs(err),
                     "after" if err > 0 else "before")
            if abs(err) * m.cruise_speed <= self.track_tolerance / 2:
                m.t = m.t + err  # within what the tolerance absorbs anyway
            elif (problem := self._unsafe(vid, (m.t + err, m.points))) is None:
                m.t = m.t + err
            else:
                self._cause("late", f"vehicle {vid} left {abs(err):.2f} s"
                                    f" {'late' if err > 0 else 'early'} ({problem})", (vid,))
                self.held.add(vid)
        if errors:
            self.lead = max(0.0, float(np.median(errors)))

    def _unsafe(self, vid: int, track, tracks: dict | None = None) -> str | None:
        """Why vehicle `vid` flying `track` from now on would not be safe against the other
        vehicles' missions (or `tracks[id]`, where given) and the moving obstacles (None: it
        is)."""
        now = self.clock
        mine = _after(track, now)
        tracks = tracks or {}
        for o in self.missions:
            if o == vid:
                continue
            other = _after(tracks[o], now) if o in tracks else self._track_of(o, now)
            sep = min_separation([mine, other], ids=[vid, o])
            if sep.distance < self.mission_set.required_separation:
                return f"{sep.distance:.3f} from vehicle {o} at t={sep.t:.1f} s"
        end = max(float(m.t[-1]) for m in self.missions.values())  # waiting at its goal
        end = max(end, float(mine[0][-1]))  # until then too
        d3 = self.world.dim
        for mo in self.hazards().moving:
            lo, hi = max(now, mo.t0), min(mo.until, end)
            if hi <= lo:
                continue
            near = _between(mine, lo, hi)
            ends = np.array([lo, hi])
            sep = min_separation([(near[0], near[1][:, :d3]), (ends, mo.centre(ends))])
            if sep.distance < mo.ball[1] + clearance_radius(self.w3) + self.moving_margin:
                return (f"{sep.distance - mo.ball[1]:.3f} from a moving obstacle at"
                        f" t={sep.t:.1f} s")
        return None

    def _track_of(self, vid: int, now: float) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle `vid`'s track from `now` on as things stand: where it stands if it is lost,
        crashed, held for good or held with its old mission (a re-plan under way); else its
        mission's (a held vehicle whose re-plan is verified: the new one, waiting first)."""
        if self._stands(vid):
            return _standing(self.vehicles[vid], now)
        return _after(self.missions[vid].track, now)

    def _stands(self, vid: int) -> bool:
        """Lost, crashed, held for good, or held with no new mission to leave on yet."""
        return vid in self.gone or vid in self.abandoned or (
            vid in self.held and vid not in self.waiting_vehicles)

    def _lose(self, v: VehicleFlight, text: str) -> None:
        log.info("t=%.1f s: %s", self.clock, text)
        self.gone.add(v.id)
        v.lost = True
        v.events.append((v.now, text))
        self.held.discard(v.id)
        self._cause("lost", text, (v.id,))

    def _judge_track(self, v: VehicleFlight) -> None:
        """Each new report of a vehicle flying its mission: is it slow (its speed over the last
        SPEED_WINDOW under SLOW_SHARE of its mission's) or off its timeline (more than the
        track tolerance from where its mission puts it), on SLOW_REPORTS new reports in a
        row? One report proves nothing: a speed measured over one physics step is short at
        every corner, a position off by a rounding at one report is back at the next."""
        n = len(v.t)
        if self.judged.get(v.id) == n:
            return  # no new report
        self.judged[v.id] = n
        m = self.missions[v.id]
        t = v.t[-1] - self.start
        if t < m.departure_delay + SETTLE_AFTER:  # (after its mission's end, not done: late)
            self.slow_reports[v.id] = self.late_reports[v.id] = 0
            return
        pos = np.asarray(v.xyz[-1])
        off = float(np.linalg.norm(pos - self._planned_at(v.id, t)))
        speed = self._speed(v, SPEED_WINDOW)
        slow = speed is not None and speed < SLOW_SHARE * m.cruise_speed \
            and t < m.t[-1] - SETTLE_AFTER
        self.slow_reports[v.id] = self.slow_reports.get(v.id, 0) + 1 if slow else 0
        late = off > self.track_tolerance
        self.late_reports[v.id] = self.late_reports.get(v.id, 0) + 1 if late else 0
        if slow or late:
            log.debug("vehicle %d at t=%.2f: %.3f off, speed %s", v.id, t, off, speed)
        if self.slow_reports[v.id] >= SLOW_REPORTS or self.late_reports[v.id] >= SLOW_REPORTS:
            self.slow_reports[v.id] = self.late_reports[v.id] = 0
            recent = [float(np.linalg.norm(self._velocity(v.id, k)))
                      for k in range(1, len(self.recent.get(v.id, ())) + 1)]
            self._deviates(v, t, pos, off, float(np.median(recent)) if recent else None)

    def _planned_at(self, vid: int, t: float) -> np.ndarray:
        """Where vehicle `vid`'s mission puts it at flight time t: positions_at's
        interpolation (the same floats), one coordinate at a time over the mission's columns,
        kept until the mission is re-timed or replaced."""
        m = self.missions[vid]
        cols = self.columns.get(vid)
        if cols is None or cols[0] is not m.t or cols[1] is not m.points:
            cols = self.columns[vid] = (m.t, m.points,
                                        *np.ascontiguousarray(np.asarray(m.points, float).T))
        return np.array([np.interp(t, m.t, c) for c in cols[2:]])

    def _speed(self, v: VehicleFlight, span: float) -> float | None:
        """[map units/s] the path its reports trace over the last `span` of flight since it
        departed (None: not flown that long yet)."""
        first = self.flying_from.get(v.id)
        if first is None or len(v.t) - first < 2:
            return None
        tail = max(first, len(v.t) - 64)
        t = np.asarray(v.t[tail:], float)
        if t[-1] - t[0] < span:
            return None
        k = max(0, int(np.searchsorted(t, t[-1] - span, side="right")) - 1)
        legs = self._legs(v)
        return float(np.array(legs[tail + k:]).sum() / (t[-1] - t[k]))

    def _legs(self, v: VehicleFlight) -> list[float]:
        """[map units] the distance between each report of `v` and the next, kept and
        extended as reports come: each the same float as
        np.linalg.norm(np.diff(xyz, axis=0), axis=1) gives (sqrt((dx² + dy²) + dz²))."""
        legs = self.legs.setdefault(v.id, [])
        if len(v.xyz) > len(legs) + 1:
            prev = np.asarray(v.xyz[len(legs)], float).tolist()
            for p in v.xyz[len(legs) + 1:]:
                p = np.asarray(p, float).tolist()
                dx, dy, dz = p[0] - prev[0], p[1] - prev[1], p[2] - prev[2]
                legs.append(math.sqrt(dx * dx + dy * dy + dz * dz))
                prev = p
        return legs

    def _deviates(self, v: VehicleFlight, t: float, pos: np.ndarray, off: float,
                  speed: float | None) -> None:
        """A vehicle slow or off its timeline: its mission re-timed to how it flies (from
        where it is, at the speed it shows) if that still keeps the separation from everyone
        and the distance from the moving obstacles; else re-planned at that speed."""
        m = self.missions[v.id]
        moving = speed is not None and speed > MOVING_SHARE * m.cruise_speed
        slowed = moving and speed < SLOW_SHARE * m.cruise_speed
        flown = speed if slowed else m.cruise_speed
        what = (f"vehicle {v.id} slowed to {speed:.3g} (mission speed {m.cruise_speed:.3g})"
                if slowed else f"vehicle {v.id} is {off:.3f} off its planned position"
                f" (tolerance {self.track_tolerance:.3g})")
        if moving:
            track = _retimed(m, pos, t, flown)
            gap = float(np.linalg.norm(pos - positions_at(np.array([t]), *track)[0]))
            if gap <= self.track_tolerance / 2 and (problem := self._unsafe(v.id, track)) is None:
                self.missions[v.id] = replace(m, t=track[0], cruise_speed=flown)
                self.retimed[v.id] = self.retimed.get(v.id, 0) + 1
                v.events.append((v.now, "mission re-timed to its flying"))
                self._say(f"t={self.clock:.1f} s: {what}: its mission re-timed from where it is"
                          f" (at {flown:.3g}), still safe")
                return
            if gap > self.track_tolerance / 2:
                problem = f"{gap:.3f} off its route"
            log.info("vehicle %d not re-timed: %s", v.id, problem)
        if slowed:
            self.speeds[v.id] = speed
        else:
            self.speeds.pop(v.id, None)
        self.held.add(v.id)
        self._cause("late", what, (v.id,))

    # --- reacting -----------------------------------------------------------------------
    def _positions(self) -> dict[int, np.ndarray]:
        d = self.world.dim
        return {vid: np.asarray(v.xyz[-1], float)[:d] for vid, v in self.vehicles.items() if v.xyz}

    def hazards(self):
        """What the planner avoids: the scenario's obstacles learnt and there now
        (planner.replan.hazards_of)."""
        from planner.replan import hazards_of

        return hazards_of(self.known, self.clock)

    def _react(self, causes: list[tuple[str, str, tuple[int, ...]]]) -> None:
        from planner.replan import assess

        positions, clock = self._positions(), self.clock
        late = ({vid for kind, _, ids in causes if kind == "late" for vid in ids}
                | self.early) - self.gone  # (held by `_guard`: re-planned now)
        self.early = set()
        conflicts = assess(self.world, self.plan, now=clock, hazards=self.hazards(),
                           gone=self._gone(), positions=positions,
                           moving_margin=self.moving_margin)
        affected = sorted({c.vehicle for c in conflicts} - self.gone)
        need = tuple(sorted((set(affected) | late) - self.gone - self.abandoned))
        texts = "; ".join(text for _, text, _ in causes)
        event_wall, event_t = self.event_wall, self.event_t
        self.event_wall = None
        if not need:
            others = "" if all(k == "obstacle" for k, _, _ in causes) else " other"
            self._say(f"t={event_t:.1f} s: {texts}: no{others} planned track is affected")
            return
        cause = texts + (f" crosses vehicles {_ids(affected)}" if affected and all(
            k == "obstacle" for k, _, _ in causes) else
            (f"; conflicts for vehicles {_ids(affected)}" if affected else ""))
        for c in conflicts:
            log.info("conflict: vehicle %d %s", c.vehicle, c.cause)
        self.numbered += 1  # (a re-plan is recorded when it is done: others may start first)
        self._start(number=self.numbered, attempt=1, causes=[cause], need=need,
                    event_wall=event_wall, event_t=event_t)

    def _guard(self) -> None:
        """Events that come while a re-plan is planned and uploaded wait for it, but the
        vehicles they endanger do not fly on meanwhile: they are held at once (and re-planned
        with the event's re-plan)."""
        from planner.replan import assess

        causes, self.guarded = self.pending[self.guarded:], len(self.pending)
        late = {vid for kind, _, ids in causes if kind == "late" for vid in ids}
        conflicts = assess(self.world, self.plan, now=self.clock, hazards=self.hazards(),
                           gone=self._gone(), positions=self._positions(),
                           moving_margin=self.moving_margin)
        hold = (({c.vehicle for c in conflicts} | late) - self.gone - self.abandoned - self.busy
                - set(self.job.held) - self.waiting_vehicles - self.early)
        if not hold:
            return
        hold |= (self._blocked(hold) - self.busy - set(self.job.held) - self.waiting_vehicles
                 - self.early)
        self.early |= hold
        self._say(f"t={self.clock:.1f} s: {'; '.join(text for _, text, _ in causes)}: vehicles"
                  f" {_ids(hold)} hold until re-plan {self.job.number} is done, then are"
                  " re-planned")
        self._hold(tuple(sorted(hold)))

    def _abandon(self, ids) -> None:
        """Held for good: from now on the others are judged (and re-planned) against where
        these stand."""
        ids = set(ids) - self.gone
        if ids:
            self.abandoned |= ids
            self._cause("stuck", f"vehicles {_ids(ids)} hold for good")

    def _gone(self) -> frozenset[int]:
        """For the planner: the vehicles that stand where they are for good (lost, crashed,
        held for good): the others keep the separation from their column."""
        return frozenset(self.gone | self.abandoned)

    def _blocked(self, ids, stay=frozenset()) -> set[int]:
        """The vehicles not in `ids` that would come within the separation (and the track
        tolerance) of a vehicle of `ids` standing where it is now, before it can leave again
        (the expected latency of re-planning them all, and the time to get out of the way):
        each must be held with them, at once, or it flies into them while they are re-planned
        (the planner would name it, but seconds of flight later). Transitively: a vehicle held
        for this stands too. `stay`: those of `ids` the planner found no safe re-plan for (a
        retry): they may hold for good, so they are kept clear of until every mission ends
        (an attempt may take longer than expected: one run under load let vehicle 5 pass
        vehicle 1, held over its goal, 0.356 apart while a second attempt was planned)."""
        now, held = self.clock, set(ids)
        reach = self.mission_set.required_separation + self.track_tolerance
        end = max(float(m.t[-1]) for m in self.missions.values())
        while True:
            until = now + self._latency_sim(len(held)) \
                + 2 * self.mission_set.required_separation / self.plan.cruise_speed
            standing = [(_standing(self.vehicles[h], now), max(until, end) if h in stay
                         else until) for h in held if self.vehicles[h].xyz]
            more = set()
            for o, v in self.vehicles.items():
                if o in held or self._stands(o) or v.done or not v.xyz:
                    continue
                track = self._track_of(o, now)
                if any(min_separation([_between(track, now, hi), st]).distance < reach
                       for st, hi in standing):
                    more.add(o)
            if not more:
                return held - set(ids)
            held |= more

    def _hold(self, ids: tuple[int, ...]) -> None:
        """Hold `ids` now (recorded as decided, then commanded). Not waiting for them to
        stand still: the main loop goes on detecting and guarding (a re-plan waits for that
        in `_launch`)."""
        links = [self.links[vid] for vid in ids]
        self.held |= set(ids)
        for vid in ids:
            self.vehicles[vid].events.append((self.vehicles[vid].now, "held for a re-plan"))
            self.flying_from.pop(vid, None)  # its speed is measured again once it leaves
        sent = time.monotonic()
        try:
            ack_all(links, lambda lk: lk.dialect.hold, self.command_timeout, self.observer)
            self.command_rtt.append(time.monotonic() - sent)
        except FlightError as e:
            self._say(f"{e}", warning=True)

    def _latency_sim(self, n: int) -> float:
        """[s flight] the hold to ask for: the expected latency of re-planning n vehicles
        (their planning time as measured so far, plus an upload), with a margin."""
        wall = BASE_LATENCY + UPLOAD_GUESS + self.per_vehicle * n
        return LATENCY_FACTOR * wall * self.clock_rate()

    def _start(self, *, number: int, attempt: int, causes: list[str], need: tuple[int, ...],
               event_wall: float, event_t: float, stay=frozenset()) -> None:
        need = tuple(vid for vid in need if vid not in self.gone)
        if not need:
            return
        if blocked := self._blocked(need, stay):  # (first: one waiting to resume may be one)
            log.info("re-plan %d: vehicles %s would meet vehicles %s where they hold: held too",
                     number, blocked, need)
            need = tuple(sorted(set(need) | blocked))
        for waiting in self.waiting:
            if not set(need) & set(waiting.held):
                continue
            taken = set(need) & (set(waiting.held) - waiting.resumed)  # not yet resumed
            waiting.held = tuple(v for v in waiting.held if v not in taken)
            if taken:
                self._say(f"re-plan {waiting.number}: vehicles {_ids(taken)} are re-planned"
                          f" again before they left (re-plan {number})")
        self.early -= set(need)
        self._hold(need)
        self.job = _Job(number=number, attempt=attempt, causes=causes, held=need,
                        event_wall=event_wall, event_t=event_t,
                        speeds={vid: self.speeds[vid] for vid in need if vid in self.speeds},
                        marks={vid: len(self.vehicles[vid].t) for vid in need},
                        stop_by=time.monotonic() + STOP_WAIT)
        self.job.trace["held"] = time.monotonic()  # (acknowledged)
        self.job.recheck_at = self.clock + self._latency_sim(len(need))

    def _overrun(self, job: _Job) -> None:
        """The re-plan takes longer than `_blocked` looked ahead when its vehicles were held
        (the expected latency): whoever would now come near them standing where they are
        before it can be done is held with them, at once, and re-planned when it is done (as
        an event's vehicles are, `_guard`). Under load one attempt took 35 s of flight, and a
        vehicle flying its old mission ran into one held for it; a retry took as long, and a
        vehicle passed 0.36 from one that was then held for good."""
        job.recheck_at = self.clock + self._latency_sim(len(job.held))
        held = tuple(vid for vid in job.held if vid not in self.gone)
        more = (self._blocked(held) - self.busy - set(job.held) - self.waiting_vehicles
                - self.early)
        if not more:
            return
        self.early |= more
        text = (f"re-plan {job.number} takes longer than expected: vehicles {_ids(more)} would"
                f" meet vehicles {_ids(held)} where they hold")
        self._say(f"t={self.clock:.1f} s: {text}: they hold until it is done, then are"
                  " re-planned")
        self._hold(tuple(sorted(more)))
        self._cause("late", text, tuple(sorted(more)))  # re-planned when the job is done
        self.guarded = len(self.pending)  # (held already: nothing for `_guard` to do)

    def _launch(self, job: _Job) -> None:
        """Start the job's planning (in the helper thread) once its held vehicles report
        standing still, or STOP_WAIT after they were held: they are re-planned from where they
        are then. Until then the job exists (`step` guards the events that come) but plans
        nothing."""
        stand = all(len(self.vehicles[vid].t) > job.marks[vid]
                    and np.linalg.norm(self._velocity(vid)) <= STOPPED_SPEED
            for vid in job.held if vid not in self.gone)
        if not stand and time.monotonic() < job.stop_by:
            return
        job.started, job.started_wall = True, time.monotonic()
        job.trace["stood"] = job.started_wall
        job.positions, job.now = self._positions(), self.clock
        job.resume_at = job.now + self._latency_sim(len(job.held))
        threading.Thread(target=self._work, args=(job,), name=f"replan-{job.number}",
                         daemon=True).start()

    def _work(self, job: _Job) -> None:
        """The helper thread: re-plan, build, check, upload and verify."""
        try:
            self._plan_and_upload(job)
        except Exception as e:  # noqa: BLE001 - reported in one line, the vehicles held
            if not self.closed:  # (else abandoned, and said so: its planning process stopped)
                log.exception("re-plan %d failed", job.number)
            job.problem = f"the re-plan failed: {e}"
        finally:
            for vid in job.held:
                self.links[vid].tap = None
            self.busy -= set(job.held)
            job.done.set()

    def _plan_and_upload(self, job: _Job) -> None:
        t0 = time.monotonic()
        hazards = self.hazards()
        args = dict(now=job.now, resume_at=job.resume_at, positions=job.positions,
                    replan_ids=job.held, hazards=hazards, gone=self._gone(),
                    speeds=job.speeds or None, moving_margin=self.moving_margin,
                    seed=self.seed + job.attempt - 1)  # (the same seed would fail the same way)
        build = dict(resume_at=job.resume_at, speeds=job.speeds, tolerance=self.tolerance,
                     static=hazards.static)
        r, new, cpu = self.pool.submit(_replan, self.world, self.plan, args, build).result() \
            if self.pool else _replan(self.world, self.plan, args, build)
        job.trace["planned"] = time.monotonic()  # and built
        job.planning_time = r.planning_time
        self.per_vehicle = (job.trace["planned"] - t0) / max(len(r.replanned), 1)
        job.result = r
        log.info("re-plan %d attempt %d: planned in %.2f s (CPU %.3f s, then the missions'"
                 " build %.3f s): ok %s, re-planned %s, failures %s", job.number, job.attempt,
                 job.planning_time, *cpu, r.ok, r.replanned, r.failures)
        if not r.ok:
            why = "; ".join(f"vehicle {vid}: {f}" for vid, f in sorted(r.failures.items()))
            job.problem = f"no safe re-plan ({why or 'not safe'})"
            return
        if lost := set(job.held) & self.gone:
            job.problem = f"vehicles {_ids(lost)} were lost meanwhile"
            return
        if set(r.replanned) - set(job.held):
            job.problem = "grow"
            return
        log.info("re-plan %d: now %.2f resume_at %.2f positions %s", job.number, job.now,
                 job.resume_at, {k: list(np.round(v, 5)) for k, v in job.positions.items()})
        if (problem := self._check(job, new)) is not None:
            job.problem = "grow" if job.extra else \
                f"the new missions are not safe as flown: {problem}"
            return
        job.missions = new
        job.trace["checked"] = time.monotonic()
        ids = sorted(new)
        job.handover.set()  # the main loop hands these links over between two of its reads
        job.go.wait()
        job.trace["handed"] = time.monotonic()
        clients = job.clients = [MissionClient(self.links[vid], self.timeouts) for vid in ids]
        outcomes = upload_all(clients, [self.links[vid].dialect.mission(new[vid].items)
                                        for vid in ids])
        job.uploads = {vid: None if o.ok else str(o.error) for vid, o in zip(ids, outcomes)}
        job.verified_wall = job.trace["verified"] = time.monotonic()

    def _check(self, job: _Job, new: dict[int, VehicleMission]) -> str | None:
        """The new missions as they will be flown: clear of obstacles and the known static
        hazards (VehicleMission.clear), and separated from every other vehicle's mission
        (and a lost vehicle's last position) from now on. (Moving obstacles are the planner's check, on the
        trajectories the missions follow within the tolerance.)"""
        radius = clearance_radius(self.w3)
        for vid, m in sorted(new.items()):
            if not m.clear(radius):
                return f"vehicle {vid} passes {m.clearance:.3f} from an obstacle"
        ids = list(self.vehicles)
        tracks = [_after(new[vid].track, job.now) if vid in new else self._track_of(vid, job.now)
                  for vid in ids]
        required, gone = self.mission_set.required_separation, self._gone()
        for vid in sorted(new):
            sep = min_separation(tracks, ids=ids, only=ids.index(vid))
            if sep.distance < required - 1e-9 and gone:
                sep = self._escaping(vid, tracks, ids, gone, required) or replace(
                    sep, distance=np.inf)
            if sep.distance < required - 1e-9:
                if (other := sep.i if sep.j == vid else sep.j) in self.early:
                    job.extra = (other,)  # held meanwhile where the new missions pass: with them
                return (f"vehicles {sep.i} and {sep.j} come {sep.distance:.3f} apart at"
                        f" t={sep.t:.1f} s")
        return None

    @staticmethod
    def _escaping(vid: int, tracks, ids, gone, required: float):
        """Vehicle `vid`'s new track against each other one's: the closest that fails (None:
        none). From a vehicle that stands for good (lost, crashed, held for good: `gone`) it
        starts nearer than the separation, it may only get away: no nearer than it starts,
        but for ESCAPE_SLACK (the planner's rule, planner.replan). Checked against the
        separation alone, a vehicle held too late, within the separation of a lost one, had
        every re-plan refused and was held for good beside it (map2-lost under load)."""
        from planner.replan import ESCAPE_SLACK

        mine, worst = tracks[ids.index(vid)], None
        for k, o in enumerate(ids):
            if o == vid:
                continue
            s = min_separation([mine, tracks[k]], ids=[vid, o])
            need = required
            if o in gone:
                start = float(np.linalg.norm(mine[1][0] - tracks[k][1][0]))
                need = min(required, start - ESCAPE_SLACK)
            if s.distance < need - 1e-9 and (worst is None or s.distance < worst.distance):
                worst = s
        return worst

    def _finish(self, job: _Job) -> None:
        held = _ids(set(job.held) - self.gone)  # (a lost vehicle does not hold)
        head = f"re-plan {job.number} at t={job.event_t:.1f} s: {'; '.join(job.causes)}"
        if job.problem == "grow":
            extra = tuple(sorted((set(job.result.replanned) | set(job.extra)) - set(job.held)))
            log.info("re-plan %d also needs vehicles %s: holding them too", job.number, extra)
            self._start(number=job.number, attempt=job.attempt + 1, causes=job.causes,
                        need=tuple(sorted(set(job.held) | set(extra))),
                        event_wall=job.event_wall, event_t=job.event_t)
            return
        if job.problem is None and (lost := set(job.held) & self.gone):
            job.problem = f"vehicles {_ids(lost)} were lost meanwhile"  # planned as flying
        if job.problem is None:
            failed = {vid: e for vid, e in job.uploads.items() if e is not None}
            if failed:
                verified = [vid for vid, e in job.uploads.items() if e is None]
                job.problem = "upload failed: " + "; ".join(
                    f"{e}" for _, e in sorted(failed.items())) + (
                    f" (vehicles {_ids(verified)} have their new missions, vehicles"
                    f" {_ids(failed)} not: none flies them)" if verified else "")
            else:
                leave = min(m.departure_delay for m in job.missions.values())
                late = self.predicted_clock() + COMMAND_TIME * self.clock_rate() - leave
                if late >= 0 and (problem := self._later(job, late)) is not None:
                    job.problem = (f"missions verified at t={self.predicted_clock():.1f} s,"
                                   f" after they were to leave at t={leave:.1f} s, and leaving"
                                   f" later is not safe ({problem}; vehicles {held} have the"
                                   " new missions but do not fly them)")
        if job.problem is not None:
            r = job.result
            unplanned = set(r.failures) & set(job.held) - self.gone if r is not None else set()
            if job.attempt < MAX_ATTEMPTS:
                self._say(f"{head}: {job.problem}; vehicles {held} hold, re-planning again",
                          warning=True)
                self._start(number=job.number, attempt=job.attempt + 1, causes=job.causes,
                            need=job.held, event_wall=job.event_wall,
                            event_t=job.event_t, stay=unplanned)
                return
            # those the planner found no safe re-plan for hold for good; the others (held
            # with them: they would have met them) are re-planned around them
            failed = unplanned or set(job.held) - self.gone
            others = set(job.held) - failed - self.gone
            line = (f"{head}: {job.problem}; vehicles {_ids(failed)} hold where they are"
                    f" (no safe re-plan after {job.attempt} attempts)"
                    + (f"; vehicles {_ids(others)} are re-planned around them" if others else ""))
            self._say(line, warning=True)
            self._abandon(failed)
            if others:
                self._cause("late", f"vehicles {_ids(others)} held for re-plan {job.number}",
                            tuple(sorted(others)))
            self._record(Replan(number=job.number, t=job.event_t, cause="; ".join(
                job.causes), held=job.held, replanned=(), ok=False,
                planning_time=job.planning_time, attempts=job.attempt, line=line))
            return
        self._set_current(job)

    def _later(self, job: _Job, late: float) -> str | None:
        """Missions verified `late` [s flight] after they were to leave: all of them leave
        later together (as long again as the commands take, and by the lateness), if that
        keeps the separation from everyone else and the distance from the moving obstacles;
        their vehicles hold meanwhile, so nothing changes among them. None: done; else why
        not."""
        shift = late + LATENCY_FACTOR * (BASE_LATENCY + UPLOAD_GUESS) * self.clock_rate()
        later = {vid: replace(m, t=m.t + shift, departure_delay=m.departure_delay + shift)
                 for vid, m in job.missions.items()}
        tracks = {vid: m.track for vid, m in later.items()}
        for vid in sorted(later):
            if (problem := self._unsafe(vid, tracks[vid], tracks)) is not None:
                return f"vehicle {vid}: {problem}"
        log.info("re-plan %d: verified %.2f s late: leaving %.2f s later", job.number, late, shift)
        job.missions, job.resume_at = later, job.resume_at + shift
        plan = job.result.plan
        job.result.plan = replace(plan, vehicles=[
            replace(vp, t=np.where(vp.t > job.now + 1e-9, vp.t + shift, vp.t),
                    departure_delay=vp.departure_delay + shift) if vp.id in later else vp
            for vp in plan.vehicles])
        return None

    def _set_current(self, job: _Job) -> None:
        """Verified in time: make the new missions current and adopt the plan."""
        links = [self.links[vid] for vid in job.held]

        def first(lk: VehicleLink) -> Command:
            m = job.missions[lk.sysid]
            seq = m.first_waypoint - (0 if lk.dialect.home_item else 1)
            return Command(what=f"set the current item to {seq}",
                           command=Cmd.DO_SET_MISSION_CURRENT, params=(seq,))

        try:
            ack_all(links, first, self.command_timeout, self.observer)
        except FlightError as e:
            self._say(f"re-plan {job.number}: {e}; vehicles {_ids(job.held)} hold with"
                      " their new missions, not flying them", warning=True)
            self._abandon(job.held)
            return
        for vid, m in job.missions.items():
            v = self.vehicles[vid]
            v.last_seq = len(self.links[vid].dialect.mission(m.items)) - 1
            v.complete, v.goal_time = False, None
            self.missions[vid] = m
        self.plan = job.result.plan
        self.waiting.append(job)

    def _resume(self, job: _Job) -> None:
        """Switch the held vehicles whose new missions are due back to AUTO; when all are,
        report the re-plan."""
        # lost or crashed since: never resumed (the loss was assessed against the others'
        # new tracks as it came, and re-plans those it makes unsafe)
        job.held = tuple(vid for vid in job.held if vid not in self.gone)
        self.held -= self.gone
        if not job.held:  # all taken over by a later re-plan (said then) or lost
            self.waiting.remove(job)
            return
        # sent early by the lag between the clock we see (a report's travel behind) and the
        # vehicles acting on a command (its travel): first half a command round trip, then
        # as measured from the departures seen (`_departed`)
        lead = self.lead if self.lead is not None else (
            float(np.median(self.command_rtt[-9:])) / 2 * self.clock_rate()
            if self.command_rtt else 0.0)
        clock = self.predicted_clock() + lead
        due = [vid for vid in job.held if vid not in job.resumed
               and clock >= job.missions[vid].departure_delay]
        if due:
            log.info("resume %s at predicted %.2f + lead %.2f; leave %s; start %.3f", due,
                     clock - lead, lead, [job.missions[v].departure_delay for v in due],
                     self.start)
            try:
                ack_all([self.links[vid] for vid in due], lambda lk: lk.dialect.resume,
                        self.command_timeout, self.observer)
            except FlightError as e:
                self._say(f"re-plan {job.number}: {e}: it holds", warning=True)
            for vid in due:
                self.vehicles[vid].events.append((self.vehicles[vid].now,
                                                  "resumed on its new mission"))
                self.departing[vid] = (lead, job.missions[vid], len(self.vehicles[vid].t))
            job.resumed |= set(due)
            self.held -= set(due)
        if job.resumed < set(job.held):
            return
        self.waiting.remove(job)
        latency = job.verified_wall - job.event_wall
        leave = min(job.missions[vid].departure_delay for vid in job.held)
        line = (f"re-plan {job.number} at t={job.event_t:.1f} s: {'; '.join(job.causes)};"
                f" re-planned {_ids(job.held)}; verified in {latency:.2f} s (event to verified"
                f" missions; planning {job.planning_time:.2f} s); resumed from t={leave:.1f} s")
        self._say(line)
        self._record(Replan(number=job.number, t=job.event_t, cause="; ".join(job.causes),
                            held=job.held, replanned=job.held, ok=True,
                            resume_at=job.resume_at, latency=latency,
                            planning_time=job.planning_time, attempts=job.attempt,
                            line=line, plan=job.result.plan))

    def _record(self, r: Replan) -> None:
        """Kept in the order the re-plans were started (flown_plan applies them in turn): one
        still waiting for a vehicle may be done after a later one."""
        self.records.insert(sum(o.number <= r.number for o in self.records), r)
        if self.on_record is not None:
            self.on_record(r)

    # --- after the flight ---------------------------------------------------------------
    def flown_plan(self) -> Plan:
        """The plan as it was flown (module function `flown_plan`)."""
        return flown_plan(self.original, self.records)


def flown_plan(original: Plan, replans) -> Plan:
    """The plan as it was flown: a re-planned vehicle's track is its old one until the
    re-plan's time (the event: it is held from then on), then it holds where the new track
    starts until that leaves, then the new track (the flight report and the recording judge
    this, not the first plan). A re-plan that took several attempts has its new track start
    at the last attempt's time, seconds after the hold began."""
    vehicles = []
    for vp in original.vehicles:
        t, xyz = np.asarray(vp.t, float), np.asarray(vp.xyz, float)
        changed = False
        for r in replans:
            new = next((n for n in r.plan.vehicles if n.id == vp.id), None) \
                if r.plan is not None and vp.id in r.replanned else None
            if new is None:
                continue
            nt, nx = np.asarray(new.t, float), np.asarray(new.xyz, float)
            if nt[0] > r.t:  # held since the event
                nt, nx = np.r_[r.t, nt], np.r_[nx[:1], nx]
            keep = t < nt[0]
            t, xyz, changed = np.r_[t[keep], nt], np.r_[xyz[keep], nx], True
        if changed:
            length = float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())
            vp = replace(vp, t=t, xyz=xyz, length=length)
        vehicles.append(vp)
    return replace(original, vehicles=vehicles)


def _replan(world: World, plan: Plan, args: dict, build: dict | None = None):
    """planner.replan.replan, then (`build`: `_resumed_missions`' keywords) the resumed
    missions of the vehicles asked for, if it is ok and re-planned no others: (Replanned,
    missions or None, (CPU s of the plan, of the build)). In the planning process: the build
    (an exact clearance search along every mission leg near an obstacle) does not share the
    interpreter with the telemetry loop, which had made it take twice its CPU time."""
    from planner.replan import replan

    c0 = time.process_time()
    r = replan(world, plan, **args)
    c1 = time.process_time()
    missions = None if build is None or not r.ok or set(r.replanned) - set(args["replan_ids"]) \
        else _resumed_missions(world, r.plan, args["replan_ids"], **build)
    return r, missions, (c1 - c0, time.process_time() - c1)


def _resumed_missions(world: World, plan: Plan, ids, *, resume_at: float, speeds: dict,
                      tolerance: float, static) -> dict[int, VehicleMission]:
    """The missions of the re-planned vehicles `ids` (gcs.mission_build.build_resumed_mission),
    their clearance measured to the map's obstacles and the static hazards."""
    w3 = world.embedded()
    obstacles = ObstacleSet(list(w3.obstacles) + [world.embed(s) for s in static])
    starts = {v.id: v.start for v in world.vehicles}
    return {vp.id: build_resumed_mission(
                w3, vp, home=lift(w3, np.asarray([starts[vp.id]]))[0], resume_at=resume_at,
                cruise_speed=plan.cruise_speed, flown_speed=speeds.get(vp.id),
                tolerance=tolerance, obstacles=obstacles)
            for vp in plan.vehicles if vp.id in ids}


def _no_hazards():
    from planner.replan import Hazards

    return Hazards()


def _ids(ids) -> str:
    return ", ".join(map(str, sorted(ids)))


def _standing(v: VehicleFlight, now: float) -> tuple[np.ndarray, np.ndarray]:
    """A lost or crashed vehicle where it was last seen, from `now` on."""
    p = np.asarray(v.xyz[-1], float)
    return np.array([now, now + 1.0]), np.array([p, p])


def _between(track, lo: float, hi: float) -> tuple[np.ndarray, np.ndarray]:
    """A timed track between times lo < hi (held before its start and after its end)."""
    t, x = track
    inner = (t > lo) & (t < hi)
    ts = np.r_[lo, t[inner], hi]
    return ts, positions_at(ts, t, x)


def _after(track: tuple[np.ndarray, np.ndarray], now: float) -> tuple[np.ndarray, np.ndarray]:
    """A timed track from `now` on."""
    t, x = track
    later = t > now
    return np.r_[now, t[later]], np.r_[positions_at(np.array([now]), t, x), x[later]]


def _retimed(m: VehicleMission, pos: np.ndarray, t: float,
             speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Mission `m`'s track re-timed to a vehicle at `pos` at time t flying on at `speed`:
    where it is along the route (the nearest point of the legs around where the mission
    puts it) is reached at t, the rest at `speed`; the points behind it are shifted alike."""
    pts = m.points
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))]
    expected = float(np.interp(t, m.t, s))
    best, at = np.inf, expected
    for i in range(len(pts) - 1):  # the legs within a second's flight or so of it
        if s[i + 1] < expected - 2.0 or s[i] > expected + 2.0 or s[i + 1] <= s[i]:
            continue
        d = pts[i + 1] - pts[i]
        u = float(np.clip(np.dot(pos - pts[i], d) / np.dot(d, d), 0.0, 1.0))
        gap = float(np.linalg.norm(pts[i] + u * d - pos))
        if gap < best:
            best, at = gap, s[i] + u * (s[i + 1] - s[i])
    shift = t - float(np.interp(at, s, m.t))
    new = np.where(s <= at, m.t + shift, t + (s - at) / speed)
    return np.maximum.accumulate(new), pts
