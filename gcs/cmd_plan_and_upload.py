"""`gcs plan-and-upload --map NAME`: plan every vehicle, turn the trajectories into missions,
check them as they will be flown, upload them concurrently and verify by download; with
`--fly`, fly them from one synchronised start and report planned against flown.

With no --connect the embedded simulator (`python -m sim serve`) is started and stopped here.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import signal
import threading
import time
from dataclasses import dataclass

from gcs.cli import Env, ExitStatus
from gcs.cmd_export import TOLERANCE, warn_unsafe
from gcs.cmd_plan import add_planning_arguments, failures, make_plan
from gcs.embedded_sim import EmbeddedSim, SimError
from gcs.fence import (
    ACTIONS,
    DEFAULT_ACTION,
    FenceAction,
    FenceOutcome,
    alt_max,
    fence_items,
    upload_fence,
)
from gcs.flight_report import FlightReport, analyse, breach_lines
from gcs.flight_report import format_table as flight_table
from gcs.flight_telemetry import Flight
from gcs.fly import FlightError, fly
from gcs.link import LinkError, VehicleLink
from gcs.mission_build import DEFAULT_TOLERANCE, POINT_RADIUS, MissionSet, build_missions
from gcs.mission_protocol import MissionClient, Timeouts, upload_all
from gcs.options import (
    PORT_STEP,
    add_link_arguments,
    number,
    output_file,
    port_address,
    signing_key_from,
    timeouts_from,
)
from gcs.recording import DEFAULT_LIVE_URL
from gcs.replanning import LOST_TIMEOUT, Replan, Replanner
from missions import Scenario, World, load_map, load_scenario
from planner import Plan, save_plan

log = logging.getLogger(__name__)

DEFAULT_SPEEDUP = 10.0


FLY_MARGIN = 0.005  # [map units]


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_planning_arguments(p)
    g = p.add_argument_group("vehicles")
    g.add_argument("--connect", action="append", metavar="URL",
                   help="a vehicle's MAVLink address, once per vehicle in map order (e.g."
                        " udpin:127.0.0.1:14550); default: start the embedded simulator")
    g.add_argument("--connect-base", metavar="URL",
                   help="vehicle i at this address's port + STEP*i (udpin:127.0.0.1:14550)")
    g.add_argument("--port-step", type=PORT_STEP, default=10, metavar="STEP",
                   help="port step for --connect-base (default 10, as ArduPilot SITL)")
    g.add_argument("--speedup", type=number(lo=0.1, hi=100_000),
                   default=DEFAULT_SPEEDUP, metavar="S",
                   help=f"embedded simulator: sim seconds per wall second (default"
                        f" {DEFAULT_SPEEDUP:g})")
    g.add_argument("--sim-args", default="", metavar="'ARGS'",
                   help="extra arguments for the embedded simulator, e.g. '--loss 0.2' (default: none)")
    g.add_argument("--sim-log", type=output_file, metavar="FILE",
                   help="embedded simulator: write its flight log (JSON lines) here")
    g.add_argument("--scenario", metavar="FILE",
                   help="timed events during the flight (README \"Scenario file format\"): a"
                        " shipped name (map2-popup, ...) or a path; the embedded simulator plays"
                        " them")
    add_link_arguments(p)
    o = p.add_argument_group("output")
    o.add_argument("--fly", action="store_true",
                   help="arm, AUTO, start all missions at once and follow them to the end")
    o.add_argument("--out", type=output_file, metavar="PLAN.json",
                   help="also write the plan file here (default: none)")
    o.add_argument("--rrd", type=output_file, metavar="PATH",
                   help="Rerun recording (default MAP-missions.rrd, with --fly MAP-flight.rrd)")
    o.add_argument("--no-rrd", action="store_true", help="write no recording")
    o.add_argument("--rerun-connect", nargs="?", const=DEFAULT_LIVE_URL, metavar="URL",
                   help="also stream planning and the flight to a running Rerun viewer as"
                        f" they happen (default URL {DEFAULT_LIVE_URL})")
    o.add_argument("--rerun-serve", nargs="?", const=9090, metavar="PORT",
                   type=number(lo=1, hi=65535, integer=True),
                   help="also serve the live recording in Rerun's web viewer on"
                        " http://127.0.0.1:PORT (default 9090) until Ctrl-C")
    o.add_argument("--tolerance", type=TOLERANCE, default=DEFAULT_TOLERANCE, metavar="UNITS",
                   help="largest distance of a mission from its trajectory [map units]"
                        f" (default {DEFAULT_TOLERANCE:g})")
    o.add_argument("--force", action="store_true",
                   help="upload missions that fail the safety checks (loud warning)")
    f = p.add_argument_group("geofence")
    f.add_argument("--no-fence", action="store_true",
                   help="upload no fence (default: the map's bounds and obstacles, enabled)")
    f.add_argument("--fence-action", choices=list(ACTIONS), default=DEFAULT_ACTION,
                   help="what a vehicle does on a fence breach: ArduCopter's FENCE_ACTION"
                        f" report 0, rtl 1, land 2, brake 4 (default {DEFAULT_ACTION}: RTL"
                        " would cross the others' routes)")
    r = p.add_argument_group("re-planning in flight (with --fly; README \"Re-planning in flight\")")
    r.add_argument("--lost-timeout", type=number(lo=0.1, hi=600), default=LOST_TIMEOUT,
                   metavar="S",
                   help="a vehicle with no HEARTBEAT or position for this many seconds of the"
                        " other vehicles' clock (real vehicles: wall seconds) is lost"
                        f" (default {LOST_TIMEOUT:g})")
    r.add_argument("--no-replan", action="store_true",
                   help="fly the plan as uploaded whatever happens (no re-planning)")


def _urls(args, n: int) -> list[str] | None:
    """The vehicles' addresses, or None for the embedded simulator."""
    if args.connect and args.connect_base:
        raise ValueError("give --connect or --connect-base, not both")
    if args.connect:
        if len(args.connect) != n:
            raise ValueError(f"the map has {n} vehicles but {len(args.connect)} --connect"
                             " addresses were given (one per vehicle, in map order)")
        for url in args.connect:  # before planning, not after
            port_address(url, "--connect", lowest=0)
        return list(args.connect)
    if args.connect_base:
        scheme, host, port = port_address(args.connect_base, "--connect-base")
        if n > 1 and args.port_step == 0:
            raise ValueError(f"--port-step 0 puts all {n} vehicles on one address")
        last = port + args.port_step * (n - 1)
        if not 1 <= last <= 65535:
            raise ValueError(f"--connect-base {args.connect_base} with --port-step"
                             f" {args.port_step}: vehicle {n}'s port {last} is outside 1..65535")
        return [f"{scheme}:{host}:{port + args.port_step * i}" for i in range(n)]
    return None


def _summary(plan: Plan, ms: MissionSet) -> str:
    rows = [(f"{'uav':>3} {'items':>5} {'length':>7} {'dev':>6} {'clear':>6} {'delay':>5}"
            f" {'duration':>8}")]
    for m in ms.missions:
        rows.append(f"{m.id:>3} {len(m.items):5d} {m.length:7.3f} {m.deviation:6.4f}"
                    f" {m.clearance:6.3f} {m.departure_delay:5.1f} {m.duration:8.1f}")
    s = ms.separation
    sep = (f"min separation {s.distance:.3f} (uav{s.i}-uav{s.j} at t={s.t:.1f} s; required"
           f" {ms.required_separation:g}), " if len(ms.missions) > 1 else "")
    rows.append(f"missions as flown (after rounding): {sep}tolerance {ms.tolerance:g},"
                f" radius {ms.radius:g}")
    return "\n".join(rows)


@dataclass(frozen=True, kw_only=True)
class Settings:
    """The options checked before planning (a mistake there should not cost a planning run)."""

    timeouts: Timeouts
    key: bytes | None
    sim_extra: list[str]
    urls: list[str] | None  # one per vehicle in map order; None: the embedded simulator
    fence: FenceAction | None = None  # FENCE_ACTION to set with the fences; None: no fence
    scenario: Scenario | None = None  # --scenario, checked against the map


@dataclass(frozen=True, kw_only=True)
class Planned:
    """The plan, and the missions built from it as they will be flown."""

    world: World
    plan: Plan
    missions: MissionSet


@dataclass(frozen=True, kw_only=True)
class VehicleUpload:
    """One vehicle's upload: verified by download (`ok`), or why not (`error`)."""

    id: int
    ok: bool
    items: int = 0  # in the dialect's mission (ArduPilot: with the home item)
    error: str | None = None


@dataclass(frozen=True, kw_only=True)
class Uploads:
    vehicles: list[VehicleUpload]  # map order
    seconds: float = 0.0  # [s wall] the concurrent upload, until the last mission verified
    fenced: int = 0  # vehicles whose fence is verified and enabled
    fence_seconds: float = 0.0  # [s wall] the longest vehicle's fence (each right after its
    # own mission)
    warnings: tuple[str, ...] = ()  # vehicles that fly without a fence, and why

    @property
    def failed(self) -> dict[int, str]:
        return {u.id: u.error or "failed" for u in self.vehicles if not u.ok}

    @property
    def verified(self) -> int:
        return sum(u.ok for u in self.vehicles)


@dataclass(frozen=True, kw_only=True)
class Flown:
    """The flight as telemetry said and the report on it; `error`: a vehicle refused;
    `replans`: the re-plans in flight, in order."""

    flight: Flight | None = None
    report: FlightReport | None = None
    error: str | None = None
    replans: tuple[Replan, ...] = ()


class _Vehicles:
    """The links (by vehicle id) and the embedded simulator when there is one; `errors`:
    the vehicles that could not be reached, by id. `close()` closes everything."""

    def __init__(self):
        self.links: dict[int, VehicleLink] = {}
        self.errors: dict[int, str] = {}
        self.sim: EmbeddedSim | None = None
        self.clients: list[MissionClient] = []
        self.helpers: list[threading.Thread] = []

    def connect(self, settings: Settings, ids: list[int], args) -> None:
        """Open a link per vehicle (system id = vehicle id), start the embedded simulator
        when there are no addresses, wait for every vehicle's HEARTBEAT."""
        urls = settings.urls or ["udpin:127.0.0.1:0"] * len(ids)
        for vid, url in zip(ids, urls):
            try:
                self.links[vid] = VehicleLink(url, sysid=vid, signing_key=settings.key)
            except LinkError as e:
                self.errors[vid] = str(e)
        if settings.urls is None:
            self.sim = EmbeddedSim(args.map, [lk.local_port for lk in self.links.values()],
                                   speedup=args.speedup, signing_key=args.signing_key,
                                   log_path=args.sim_log, scenario=args.scenario,
                                   extra=settings.sim_extra)
            self.sim.start()
        deadline = time.monotonic() + args.timeout
        for vid, lk in list(self.links.items()):
            try:
                lk.wait_heartbeat(max(0.05, deadline - time.monotonic()), nominal=args.timeout)
            except LinkError as e:
                self.errors[vid] = str(e)
                del self.links[vid]

    def cancel(self) -> None:
        """Ctrl-C: cancel the transfers in flight and give their threads a moment."""
        for c in self.clients:
            c.cancel()
        for t in self.helpers:
            t.join(2.0)

    def close(self) -> None:
        for lk in self.links.values():
            lk.close()
        if self.sim is not None:
            self.sim.stop()

class _Signals:
    """SIGTERM takes the Ctrl-C path (KeyboardInterrupt: vehicles told to hold, links
    closed, recording written); from the first signal on, further SIGINT/SIGTERM are noted
    and ignored, so a second Ctrl-C cannot cut the hold or the recording short."""

    def __init__(self):
        self.saved: dict = {}
        self.signalled = False

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self.saved[s] = signal.signal(s, self._interrupt)
        return self

    def _interrupt(self, signum, frame):
        self.signalled = True
        self.stopping()
        raise KeyboardInterrupt

    def stopping(self) -> None:
        """From here on a signal does not interrupt the clean-up."""
        if threading.current_thread() is threading.main_thread():
            for s in (signal.SIGINT, signal.SIGTERM):
                self.saved.setdefault(s, signal.getsignal(s))
                signal.signal(s, lambda signum, frame: log.warning(
                    "stopping already: the vehicles are told to hold, the recording is written"))

    def __exit__(self, *exc):
        if not self.signalled:
            for s, h in self.saved.items():
                signal.signal(s, h)
        elif threading.current_thread() is threading.main_thread():
            # after a signal, ignore further ones until the process ends: the interpreter's
            # shutdown puts back the default action for Python-level handlers (not SIG_IGN),
            # and a late Ctrl-C would then kill the process with no exit status of ours
            for s in (signal.SIGINT, signal.SIGTERM):
                signal.signal(s, signal.SIG_IGN)
        return False


def _interruptible(fn, *args, started: list[threading.Thread]):
    """fn(*args) in a helper thread (appended to `started`), so that Ctrl-C or SIGTERM in the
    main thread abandons it at once instead of waiting for every transfer to time out."""
    box: dict = {}

    def target():
        try:
            box["value"] = fn(*args)
        except BaseException as e:  # handed to the main thread
            box["error"] = e

    t = threading.Thread(target=target, name=getattr(fn, "__name__", "work"), daemon=True)
    t.start()
    started.append(t)
    while t.is_alive():
        t.join(0.05)
    if "error" in box:
        raise box["error"]
    return box["value"]


def run(args: argparse.Namespace, env: Env) -> ExitStatus:
    with _Signals() as signals:
        try:
            return _run(args, env, signals)
        except KeyboardInterrupt:  # before anything needed cleaning up
            env.error("interrupted")
            return ExitStatus.INTERRUPTED


def _run(args: argparse.Namespace, env: Env, signals: _Signals) -> ExitStatus:
    settings = _settings(args, env)
    if isinstance(settings, ExitStatus):
        return settings
    live = _live(args, env)
    if isinstance(live, ExitStatus):
        return live
    try:
        return _run_live(args, env, signals, settings, live)
    finally:
        if live is not None:
            live.close()


def _run_live(args, env: Env, signals: _Signals, settings: Settings, live) -> ExitStatus:
    planned = _planned(args, env)
    if isinstance(planned, ExitStatus):
        return planned
    if live is not None:
        live.plan(planned.world, planned.plan)
    rrd = None if args.no_rrd else (
        args.rrd or f"{planned.world.name}-{'flight' if args.fly else 'missions'}.rrd")
    if rrd:
        from gcs import recording

        recording.preload()  # a stop on a signal then only has to write it
    ids = [m.id for m in planned.missions.missions]  # = map order: urls[i] is vehicle i+1
    uploads = Uploads(vehicles=[])
    flown = Flown()
    status = ExitStatus.OK
    vehicles = _Vehicles()
    try:
        vehicles.connect(settings, ids, args)
        uploads = _upload(vehicles, planned, settings, ids)
        if live is not None:
            live.missions(planned.world, planned.plan, planned.missions, uploads.vehicles)
        for line in uploads.warnings:
            print(f"gcs: WARNING: {line}", file=env.stderr)
        if not args.quiet:
            print(f"uploaded and verified {uploads.verified} of {len(ids)} missions in"
                  f" {uploads.seconds:.2f} s", file=env.stdout)
            if settings.fence is not None:
                print(f"fences verified and enabled on {uploads.fenced} of {len(ids)} vehicles"
                      f" in {uploads.fence_seconds:.2f} s (FENCE_ACTION"
                      f" {settings.fence.name.lower()})", file=env.stdout)
        if args.fly and not uploads.failed:
            replanner = None if args.no_replan else _replanner(args, env, settings, vehicles,
                                                               planned)
            if live is not None:  # what changes, as it comes
                if settings.scenario is not None:
                    live.scenario(settings.scenario)
                if replanner is not None:
                    replanner.on_record = live.replan
            flown = _fly(vehicles, planned, progress=None if args.quiet else env.stderr,
                         on_position=live.position if live is not None else None,
                         replanner=replanner, scenario=settings.scenario)
            if live is not None and flown.report is not None:
                live.flight(planned.world, planned.plan, planned.missions, uploads.vehicles,
                            flown.flight, flown.report, scenario=settings.scenario,
                            replans=flown.replans)
            status = _flight_verdict(flown, env, quiet=args.quiet)
        elif args.fly:
            env.error("not flying: not every vehicle has its mission")
    except SimError as e:
        env.error(str(e))
        status = ExitStatus.ERROR
    except KeyboardInterrupt:
        signals.stopping()
        vehicles.cancel()
        env.error("interrupted")
        status = ExitStatus.INTERRUPTED
    finally:
        signals.stopping()
        vehicles.close()
        uploads = _with_connection_errors(uploads, vehicles.errors, ids)
        if rrd:
            _record(rrd, planned, uploads, flown, env, quiet=args.quiet,
                    scenario=settings.scenario)
    failed = uploads.failed
    for vid, why in sorted(failed.items()):
        env.error(why if why.startswith("vehicle") else f"vehicle {vid}: {why}")
    if failed:
        env.error(f"failed vehicles: {', '.join(map(str, sorted(failed)))}")
        status = ExitStatus.ERROR
    if live is not None and live.web_url and status != ExitStatus.INTERRUPTED:
        _serve_until_stopped(live, env)
    return status


def _live(args, env: Env):
    """The live view (`--rerun-connect`, `--rerun-serve`), None without; an exit status if
    it cannot be started."""
    if args.rerun_connect is None and args.rerun_serve is None:
        return None
    from gcs import recording

    try:
        live = recording.Live(connect=args.rerun_connect, serve=args.rerun_serve is not None,
                              web_port=args.rerun_serve or 9090)
    except (OSError, RuntimeError) as e:
        env.error(f"cannot start the live view: {getattr(e, 'strerror', None) or e}")
        return ExitStatus.ERROR
    if live.web_url:
        print(f"live view: {live.web_url}", file=env.stdout, flush=True)
    return live


def _serve_until_stopped(live, env: Env) -> None:
    """--rerun-serve: keep the web viewer up after the run, until Ctrl-C or SIGTERM."""
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():
        for s in (signal.SIGINT, signal.SIGTERM):
            signal.signal(s, lambda signum, frame: stop.set())
    print(f"serving the recording at {live.web_url} (Ctrl-C to stop)", file=env.stdout,
          flush=True)
    while not stop.wait(0.2):
        pass


def _settings(args, env: Env) -> Settings | ExitStatus:
    try:
        timeouts = timeouts_from(args)
        key = signing_key_from(args)
        if args.speedup <= 0:
            raise ValueError("--speedup must be > 0")
        if args.tolerance <= 0:
            raise ValueError("--tolerance must be > 0")
        sim_extra = shlex.split(args.sim_args)
        world = load_map(args.map)  # MapError and ScenarioError are ValueErrors
        urls = _urls(args, len(world.vehicles))
        scenario = load_scenario(args.scenario, world) if args.scenario else None
    except ValueError as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    return Settings(timeouts=timeouts, key=key, sim_extra=sim_extra, urls=urls,
                    fence=None if args.no_fence else ACTIONS[args.fence_action],
                    scenario=scenario)


def _planned(args, env: Env) -> Planned | ExitStatus:
    """Plan, write the plan file, build the missions and check them as they will be flown;
    an exit status when there is nothing to upload."""
    # point vehicles (radius 0 maps) are planned with the clearance the mission check asks
    # for, plus the few thousandths by which a circle's embedded prism is wider
    result = make_plan(args, env, min_radius=POINT_RADIUS + FLY_MARGIN)
    if isinstance(result, ExitStatus):
        return result
    world, plan = result
    if args.out:
        try:
            save_plan(plan, args.out)
        except OSError as e:
            env.error(f"cannot write {args.out}: {e.strerror}")
            return ExitStatus.BAD_INPUT
        if not args.quiet:
            print(f"plan file {args.out}", file=env.stdout)
    if not plan.ok:
        for line in failures(plan, world):
            print(f"gcs: WARNING: {line}", file=env.stderr)
        print("gcs: WARNING: the planner reports an unsafe plan (collision or separation)",
              file=env.stderr)
    ms = build_missions(world, plan, tolerance=args.tolerance)
    if not args.quiet:
        print(_summary(plan, ms), file=env.stdout)
    if not warn_unsafe(ms, env, args.force):
        env.error("refusing to upload unsafe missions: nothing was uploaded (use --force to"
                  " override)")
        return ExitStatus.ERROR
    return Planned(world=world, plan=plan, missions=ms)


def _upload(vehicles: _Vehicles, planned: Planned, settings: Settings,
            ids: list[int]) -> Uploads:
    """Upload every reachable vehicle's mission concurrently, verified by download; each
    vehicle's fence (gcs.fence) as soon as its own mission is verified, without waiting for
    the others' missions (a slow vehicle holds no other; a vehicle whose mission failed gets
    no fence)."""
    missions = {m.id: m for m in planned.missions.missions}
    live = [vid for vid in ids if vid in vehicles.links]
    world = planned.world
    t0 = time.monotonic()
    vehicles.clients = [MissionClient(vehicles.links[vid], settings.timeouts) for vid in live]
    then = None
    if settings.fence is not None:
        items = fence_items(world)

        def then(i: int, client: MissionClient) -> tuple[FenceOutcome, float]:
            start = time.monotonic()
            fence = upload_fence(client, live[i], items, action=settings.fence,
                                 ceiling=alt_max(world, live[i]))
            return fence, time.monotonic() - start

    outcomes = _interruptible(
        upload_all, vehicles.clients,
        [vehicles.links[vid].dialect.mission(missions[vid].items) for vid in live], then,
        started=vehicles.helpers)
    done = [VehicleUpload(id=vid, ok=o.ok, items=o.items, error=None if o.ok else str(o.error))
            for vid, o in zip(live, outcomes)]
    seconds = max((o.finished for o in outcomes), default=t0) - t0
    if settings.fence is None:
        return Uploads(vehicles=done, seconds=seconds)
    fences = {vid: o.then[0] for vid, o in zip(live, outcomes) if o.ok}
    return Uploads(
        vehicles=[VehicleUpload(id=u.id, ok=False, items=u.items, error=fences[u.id].error)
                  if u.id in fences and fences[u.id].error else u for u in done],
        seconds=seconds, fenced=sum(f.ok for f in fences.values()),
        fence_seconds=max((o.then[1] for o in outcomes if o.ok), default=0.0),
        warnings=tuple(f.warning for f in fences.values() if f.warning))


def _with_connection_errors(uploads: Uploads, errors: dict[int, str], ids: list[int]) -> Uploads:
    """Every vehicle's upload in map order, with the unreachable ones and why (a run stopped
    before the upload has only those)."""
    done = {u.id: u for u in uploads.vehicles}
    unreachable = {vid: VehicleUpload(id=vid, ok=False, error=why) for vid, why in errors.items()}
    return Uploads(vehicles=[unreachable.get(vid) or done[vid] for vid in ids
                             if vid in unreachable or vid in done],
                   seconds=uploads.seconds, fenced=uploads.fenced,
                   fence_seconds=uploads.fence_seconds, warnings=uploads.warnings)


def _replanner(args, env: Env, settings: Settings, vehicles: _Vehicles,
               planned: Planned) -> Replanner:
    """Re-planning in flight (gcs.replanning)."""
    return Replanner(planned.world, planned.plan, planned.missions,
                     [vehicles.links[m.id] for m in planned.missions.missions
                      if m.id in vehicles.links],
                     scenario=settings.scenario, lost_timeout=args.lost_timeout,
                     tolerance=args.tolerance,
                     timeouts=settings.timeouts, out=None if args.quiet else env.stdout,
                     err=env.stderr, seed=args.seed or 0)


def _fly(vehicles: _Vehicles, planned: Planned, *, progress, on_position=None,
         replanner: Replanner | None = None, scenario: Scenario | None = None) -> Flown:
    """Fly every mission from one synchronised start and report planned against flown (for
    re-planned vehicles: the plan as re-planned; clearance to the `scenario`'s obstacles too,
    where they were)."""
    order = [m for m in planned.missions.missions if m.id in vehicles.links]
    try:
        flight = fly([vehicles.links[m.id] for m in order], order, planned.world.embedded(),
                     progress=progress, on_position=on_position, replanner=replanner)
    except FlightError as e:
        return Flown(error=str(e))
    plan = replanner.flown_plan() if replanner is not None else planned.plan
    return Flown(flight=flight, report=analyse(flight, planned.missions, plan, planned.world,
                                               events=scenario.obstacles if scenario else ()),
                 replans=tuple(replanner.records) if replanner is not None else ())


def _flight_verdict(flown: Flown, env: Env, *, quiet: bool) -> ExitStatus:
    """Print the flight table; the exit status the flight earns."""
    if flown.error is not None:
        env.error(flown.error)
        return ExitStatus.ERROR
    report = flown.report
    if not quiet:
        print(flight_table(report), file=env.stdout)
    if flown.flight.aborted:
        return ExitStatus.INTERRUPTED
    for line in breach_lines(report):
        env.error(line)
    for v in report.vehicles:
        if v.lost:
            print(f"gcs: WARNING: vehicle {v.id} was lost in flight: not judged on its goal",
                  file=env.stderr)
    if not report.ok:
        bad = [v.id for v in report.vehicles if (not v.reached_goal and not v.lost)
               or v.crashed or v.min_clearance < report.radius or v.breaches]
        env.error("the flight did not go as planned"
                  + (f" (vehicles {', '.join(map(str, bad))})" if bad else "")
                  + ("" if report.separated else "; separation violated"))
        return ExitStatus.ERROR
    if lost := [v.id for v in report.vehicles if v.lost]:  # the operator must act: not OK
        env.error(f"vehicles {', '.join(map(str, lost))} lost in flight (every other vehicle"
                  " reached its goal, clear and separated)")
        return ExitStatus.ERROR
    return ExitStatus.OK


def _record(path: str, planned: Planned, uploads: Uploads, flown: Flown, env: Env, *,
            quiet: bool, scenario=None) -> None:
    from gcs import recording

    try:
        recording.write_flight_recording(path, planned.world, planned.plan, planned.missions,
                                         uploads.vehicles, flown.flight, flown.report,
                                         scenario=scenario, replans=flown.replans)
        if not quiet:
            print(f"recording {path} (open with: rerun {path})", file=env.stdout)
    except OSError as e:
        env.error(f"cannot write the recording {path}: {e.strerror or e}")
