"""The world loop: N vehicles, one UDP link each, a fixed physics step paced against the wall
clock by --speedup. Each iteration: take every pending datagram of every vehicle, then one
physics step for all (so a burst of MISSION_START lands in the same step), then collision
checks, telemetry and the flight log (PyFlyt-style plain loop).
"""

from __future__ import annotations

import logging
import selectors
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from missions import World
from missions.scenario import Scenario

from .collision import ObstacleContacts, SweptSphere, VehicleContacts
from .faults import FaultConfig, FaultyChannel
from .flightlog import FlightLog
from .link import Link
from .mission import IDLE_CANCEL
from .personality import personality
from .scenario import ScenarioPlayer
from .signing_state import STORE_INTERVAL, SigningState
from .vehicle import Vehicle

log = logging.getLogger(__name__)

PHYSICS_DT = 0.02  # [s sim] fixed physics step
BURST_GAP = 0.005  # [s wall] a command burst counts as over after this much silence
BURST_MAX = 0.020  # [s wall] longest a step waits for a burst to finish
BURST_LIMIT = 64  # [commands] more than this in one wait is a flood, not a burst
BURST_PER_VEHICLE = 1  # [commands] nor is a second one to the same vehicle (a start burst: 1)
INPUT_SLICE = 0.004  # [s wall] longest one vehicle's input is handled before the others'
BURST_TYPES = {"COMMAND_LONG", "COMMAND_INT", "SET_MODE"}
LOG_FLUSH = 1.0  # [s wall] the flight log is flushed this often (readable while running)
MAX_LAG = 0.5  # [s wall] behind by more than this: stop catching up (run flat out)
# Behind at rest (no vehicle moved in the last step: all standing or holding still), the loop
# takes at most REST_SHARE of a core instead of running flat out: steps late by more than one
# step spend a credit that grows by REST_SHARE per wall second (at most REST_BURST); without
# credit it holds (input still handled at once) and the sim time held back is not caught up.
# A simulator that keeps up is never held; flights (anything moving) are never held.
REST_SHARE = 0.1  # of a core, behind at rest
REST_BURST = 0.05  # [s CPU] most credit (catching up after a pause costs none of the share)
REST_QUANTUM = 0.002  # [s CPU] credit a hold waits for (a hold lasts >= QUANTUM / SHARE)
PACE_BACKLOG = 24 * 768  # [bytes] unread by a paced reader that hold the next step (~24 datagrams)
PACE_STALL = 0.2  # [s wall] a reader behind this long, reading nothing below that, holds no more


@dataclass(frozen=True, kw_only=True)
class ServeConfig:
    world: World  # will be embedded in 3D
    vehicles: int
    out_addrs: list[tuple[str, int]]
    host: str = "127.0.0.1"
    speedup: float = 1.0
    rate: float = 10.0  # [Hz sim] position telemetry and flight log
    log_path: str | None = None
    seed: int = 0
    faults: FaultConfig = field(default_factory=FaultConfig)
    signing_key: bytes | None = None
    signing_state: str | None = None  # file of stored signing timestamps (sim.signing_state)
    dt: float = PHYSICS_DT
    autopilot: str = "ardupilot"  # the vehicles' personality (sim.personality)
    idle_cancel: float = IDLE_CANCEL  # [s wall] an upload idle this long is cancelled
    sockets: tuple | None = None  # one connected datagram socket per vehicle (an in-memory
    # ground station in this process) instead of UDP sockets bound on `host`
    scenario: Scenario | None = None  # timed events (sim.scenario), checked against `world`
    paced: bool = False  # with `sockets`: wait for the ground station to read (Server._behind)

    def __post_init__(self):
        if self.rate * self.dt > 1.0 + 1e-9:
            raise ValueError(f"--rate {self.rate:g} Hz exceeds the physics rate {1/self.dt:g} Hz")


class Server:
    """Owns the vehicles, their links, the obstacle model and the flight log."""

    def __init__(self, config: ServeConfig):
        self.config = config
        self.world = world = config.world.embedded()
        self.dt = config.dt
        self.time = 0.0  # [s sim]
        self.steps = 0
        self.flightlog = FlightLog(config.log_path)
        self.obstacles = SweptSphere(world.obstacles, world.radius)
        self.radius = self.obstacles.radius  # [map units] >= MIN_RADIUS, as for obstacles
        self.contacts = VehicleContacts(self.radius)
        self.obstacle_contacts = ObstacleContacts(self.obstacles)
        self.links: list[Link] = []
        self.vehicles: list[Vehicle] = []
        self._stalled: set[int] = set()  # links _behind no longer waits for
        self._behind_since: float | None = None  # [s wall] since when a step waits (paced)
        self.paced_wait = 0.0  # [s wall] steps waited for the ground station in all (paced)
        self.selector = selectors.DefaultSelector()
        self.signing = SigningState(config.signing_state) \
            if config.signing_key is not None and config.signing_state else None
        stored = self.signing.timestamp if self.signing else 0
        seeds = np.random.SeedSequence(config.seed).spawn(2 * config.vehicles)
        for i in range(config.vehicles):
            link = Link(sysid=i + 1, host=config.host, out_addr=config.out_addrs[i],
                        tx=FaultyChannel(config.faults, np.random.default_rng(seeds[2 * i])),
                        rx=FaultyChannel(config.faults, np.random.default_rng(seeds[2 * i + 1])),
                        signing_key=config.signing_key, signing_timestamp_min=stored,
                        streams=self.signing.streams.get(i + 1) if self.signing else None,
                        sock=config.sockets[i] if config.sockets else None)
            self.links.append(link)
            v = Vehicle(vid=i + 1, world=world, send=link.send, event=self._on_event,
                        rate=config.rate, personality=personality(config.autopilot),
                        speedup=config.speedup)
            v.telemetry.link = link.stats
            v.dt = self.dt
            v.protocol.idle_cancel = config.idle_cancel
            self.vehicles.append(v)
            self.selector.register(link.sock, selectors.EVENT_READ, i)
        self.scenario = ScenarioPlayer(config.scenario, config.world, self.vehicles, self.links,
                                       self.flightlog, self.radius) if config.scenario else None
        self._log_due = 0.0
        self._flushed = self._stored = time.monotonic()
        self._last_cmd = 0.0  # [s wall] when the last command was handled
        self._burst_cmds = 0  # commands handled in the current burst wait
        self._burst_max = 0  # most commands any one vehicle got in it
        self._burst_of: dict[int, int] = {}  # vehicle index -> commands in it
        self._errors = 0
        self.moved = True  # a vehicle moved in the last step (False: the world is at rest)
        self.closed = False

    # --- events and log ----------------------------------------------------------------
    def _on_event(self, v: Vehicle, name: str) -> None:
        t = v.time + v.substep
        log.info("t=%.2f vehicle %d: %s", t, v.id, name)
        self.flightlog.write(t=t, vid=v.id, xyz=v.pos, mode=v.mode.name, armed=v.armed,
                             event=name)

    def _log_positions(self) -> None:
        if self.time + 1e-9 < self._log_due:
            return
        for v in self.vehicles:
            self.flightlog.write(t=self.time, vid=v.id, xyz=v.pos, mode=v.mode.name,
                                 armed=v.armed)
        if self.scenario is not None:
            self.scenario.log_positions(self.time)
        nxt = self._log_due + 1.0 / self.config.rate
        self._log_due = nxt if nxt > self.time else self.time + 1.0 / self.config.rate

    # --- input -------------------------------------------------------------------------
    def _receive(self, i: int, now: float, deadline: float) -> int:
        """Handle vehicle i's pending datagrams until `deadline` [s wall]; how many messages."""
        v = self.vehicles[i]
        n = 0
        for msgs in self.links[i].receive(now):
            for msg in msgs:
                if msg.get_type() in BURST_TYPES:
                    self._last_cmd = now
                    self._burst_cmds += 1
                    self._burst_of[i] = self._burst_of.get(i, 0) + 1
                    self._burst_max = max(self._burst_max, self._burst_of[i])
                try:
                    v.handle(msg, now)
                except Exception:  # noqa: BLE001 - one message must never stop the server
                    self._error(i, f"handling {msg.get_type()}")
            n += len(msgs)
            if time.monotonic() >= deadline:
                break
        return n

    def _error(self, i: int, what: str) -> None:
        """Count and log (with traceback for the first few) an exception of vehicle i."""
        st = self.links[i].stats
        st.handler_errors += 1
        self._errors += 1
        if st.handler_errors <= 5 or st.handler_errors % 1000 == 0:
            log.warning("vehicle %d: error %s (%d so far)", i + 1, what, st.handler_errors,
                        exc_info=st.handler_errors <= 5)

    def poll(self, timeout: float, deadline: float | None = None) -> int:
        """Wait up to `timeout` [s wall] for datagrams, handle what arrived until `deadline`
        [s wall, default: the end of the wait]; how many messages."""
        now = time.monotonic()
        n = 0
        if self.config.faults.active:  # delayed datagrams may be due on quiet sockets
            for i in range(len(self.links)):
                n += self._receive(i, now, now + INPUT_SLICE)
                self.links[i].flush(now)
            timeout = min(timeout, 0.005)
        end = now + max(timeout, INPUT_SLICE) if deadline is None else deadline
        events = self.selector.select(timeout)
        now = time.monotonic()
        for key, _ in events:  # each vehicle gets a slice, so one flooded link starves none
            n += self._receive(key.data, now, min(end, now + INPUT_SLICE))
        return n

    def _drain_burst(self) -> None:
        """Take what is pending; while a burst of commands is still arriving (one came
        within BURST_GAP, e.g. MISSION_START to every vehicle) wait for it to end, so it lands
        in one physics step. Mission transfers, other traffic and floods (more than
        BURST_LIMIT commands, or BURST_PER_VEHICLE to one vehicle) never delay a step."""
        end = time.monotonic() + BURST_MAX
        self._burst_cmds, self._burst_max, self._burst_of = 0, 0, {}
        if len(self.vehicles) == 1:  # a burst across vehicles needs two of them
            self.poll(0.0, end)
            return
        while True:
            self.poll(0.0, end)
            now = time.monotonic()
            if now - self._last_cmd >= BURST_GAP or now >= end \
                    or self._burst_cmds > BURST_LIMIT or self._burst_max > BURST_PER_VEHICLE:
                return
            self.poll(min(BURST_GAP, end - now), end)

    # --- physics -----------------------------------------------------------------------
    def step(self) -> None:
        """One physics step for every vehicle, then collisions, telemetry and the log."""
        dt = self.dt
        if self.scenario is not None:
            self.scenario.tick(self.time, dt)
        for i, v in enumerate(self.vehicles):
            try:
                v.step(dt)
            except Exception:  # noqa: BLE001
                self._error(i, "in the physics step")
                v.still = v.pos.tolist() == v.prev.tolist()  # (settle's, for _collisions)
        self.steps += 1
        self.time = self.steps * dt
        self._collisions()
        now = time.monotonic()
        for i, (v, link) in enumerate(zip(self.vehicles, self.links, strict=True)):
            try:
                v.protocol.tick(now)
                v.telemetry.tick(self.time)
            except Exception:  # noqa: BLE001
                self._error(i, "sending telemetry")
            link.flush(now)
        self._log_positions()
        if now - self._flushed > LOG_FLUSH:
            self.flightlog.flush()
            self._flushed = now
        if self.signing is not None and now - self._stored > STORE_INTERVAL:
            self._store_signing()
            self._stored = now

    def _store_signing(self) -> None:
        try:
            self.signing.store_now({i + 1: link.signing_snapshot()
                                    for i, link in enumerate(self.links)})
        except ValueError as e:  # a full disk must not stop the vehicles
            log.warning("%s", e)

    def _collisions(self) -> None:
        vs = self.vehicles
        still = [v.still for v in vs]  # p0 == p1 (sim.vehicle: settle)
        self.moved = not all(still)
        if not self.moved and self.scenario is None:
            return  # nothing moved (hovering, standing)
        p0 = np.array([v.prev for v in vs])
        p1 = np.array([v.pos for v in vs])
        moving = ~np.array(still)
        first: dict[int, tuple[float, str, str]] = {}

        def note(k: int, t: float, text: str, event: str) -> None:
            if k not in first or t < first[k][0]:
                first[k] = (t, text, event)

        # with nothing moving, only a scenario's obstacles can meet a vehicle (the contact
        # checks find nothing and, skipped, still continue from the last step's ends)
        for k, j, t in self.obstacle_contacts(p0, p1, moving) if self.moved else ():
            note(k, t, f"Collision with obstacle {j + 1}", f"collision obstacle {j + 1}")
        if self.scenario is not None:  # its obstacles where they are, moving ones too
            alive = np.array([not v.crashed for v in vs])
            for k, name, t in self.scenario.hits(self.time - self.dt, self.dt, p0, p1, alive):
                note(k, t, f"Collision with obstacle {name}", f"collision obstacle {name}")
        for i, j, t in self.contacts(p0, p1, moving) if self.moved else ():
            note(i, t, f"Collision with vehicle {j + 1}", f"collision vehicle {j + 1}")
            note(j, t, f"Collision with vehicle {i + 1}", f"collision vehicle {i + 1}")
        floor = float(self.world.lo[2])
        below = moving & (p1[:, 2] < floor)
        for k in np.flatnonzero(below) if self.moved and below.any() else ():
            t = (p0[k, 2] - floor) / (p0[k, 2] - p1[k, 2]) if p0[k, 2] > floor else 0.0
            note(int(k), float(t), "Crash: hit the ground", "crash")
        for k, (t, text, event) in sorted(first.items()):  # earliest contact of each
            v = self.vehicles[k]
            v.crash(p0[k] + t * (p1[k] - p0[k]), text, event)
            v.settle(self.dt)

    # --- the loop ----------------------------------------------------------------------
    def run(self, should_stop: Callable[[], bool], max_time: float | None = None) -> None:
        """Run until should_stop() (checked at least every 50 ms wall) or sim `max_time`."""
        speedup = self.config.speedup
        wall0 = time.monotonic()
        busy, window0 = 0.0, wall0
        credit, credited, hold = REST_BURST, wall0, 0.0  # at rest: [s CPU], [s wall], [s wall]
        held = False  # the last step was held back (the next is on time only by that)
        for v in self.vehicles:
            v.telemetry.tick(0.0)
        self._log_positions()
        try:
            while not should_stop():
                if max_time is not None and self.time >= max_time - 1e-9:
                    break
                due = wall0 + (self.steps + 1) * self.dt / speedup
                now = time.monotonic()
                credit = min(REST_BURST, credit + (now - credited) * REST_SHARE)
                credited = now
                if now < due or now < hold:  # input until the step is due, never past it
                    until = max(due, hold)
                    self.poll(min(until - now, 0.05), until)
                    continue
                if self.config.paced and self._behind(now):
                    self.poll(0.001)
                    waited = time.monotonic() - now
                    wall0 += waited  # the time held is not caught up
                    self.paced_wait += waited
                    continue
                if now - due > MAX_LAG:
                    wall0 += now - due  # cannot keep up: run flat out from here
                t0, c0 = time.perf_counter(), time.thread_time()
                self._drain_burst()
                self.step()
                busy += time.perf_counter() - t0
                if not self.moved and (held or now - due > self.dt / speedup):  # behind at rest
                    credit -= time.thread_time() - c0
                    held = credit < 0.0
                    if held:  # over its share: hold, and owe nothing for it
                        end = time.monotonic()
                        hold = end + (REST_QUANTUM - credit) / REST_SHARE
                        nxt = wall0 + (self.steps + 1) * self.dt / speedup
                        wall0 += max(0.0, hold - max(nxt, end))
                if now - window0 >= 1.0:
                    load = int(1000 * busy / (now - window0))
                    for v in self.vehicles:
                        v.telemetry.load = load
                        if speedup < 1.0:  # keep heartbeats >= 1 Hz of wall time too
                            v.telemetry.heartbeat()
                    busy, window0 = 0.0, now
        finally:
            self.close()

    def _behind(self, now: float) -> bool:
        """`paced`: is an in-process ground station behind, with more than PACE_BACKLOG of
        a link unread? Then the next step waits for it (the simulated world waits for a
        starved reader rather than run on without it: the flight, in sim time, is the same on
        a busy machine, as SITL's lockstep waits for its physics). A link behind for
        PACE_STALL with nothing read below that (a reader busy elsewhere, or gone) holds no
        more until it is read down."""
        unread = [link.unread() for link in self.links]
        for i, q in enumerate(unread):
            if q <= PACE_BACKLOG:
                self._stalled.discard(i)
        behind = [i for i, q in enumerate(unread) if q > PACE_BACKLOG and i not in self._stalled]
        if not behind:
            self._behind_since = None
            return False
        if self._behind_since is None:
            self._behind_since = now
        elif now - self._behind_since > PACE_STALL:
            self._stalled.update(behind)
            self._behind_since = None
            return False
        return True

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        if self.paced_wait:
            log.info("waited %.2f s for the ground station to read (paced)", self.paced_wait)
        self.flightlog.close()
        if self.signing is not None:
            self._store_signing()
        for link in self.links:
            self.selector.unregister(link.sock)
            link.close()
        self.selector.close()
