"""`gcs plan-and-upload --map NAME`: plan every vehicle, turn the trajectories into missions,
check them as they will be flown, upload them concurrently and verify by download; with
`--fly`, fly them from one synchronised start and report planned against flown.

With no --connect the embedded simulator (`python -m sim serve`) is started and stopped here.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import shlex
import signal
import threading
import time

from gcs.cli import Env, ExitStatus
from gcs.cmd_export import TOLERANCE, warn_unsafe
from gcs.cmd_plan import add_planning_arguments, failures, make_plan
from gcs.embedded_sim import EmbeddedSim, SimError
from gcs.flight_report import FlightReport, analyse
from gcs.flight_report import format_table as flight_table
from gcs.fly import Flight, FlightError, fly
from gcs.link import LinkError, VehicleLink
from gcs.mission_build import DEFAULT_TOLERANCE, POINT_RADIUS, MissionSet, build_missions
from gcs.mission_protocol import MissionClient, UploadOutcome, upload_all
from gcs.options import (
    PORT_STEP,
    add_link_arguments,
    number,
    output_file,
    port_address,
    signing_key_from,
    timeouts_from,
)
from missions import load_map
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
    add_link_arguments(p)
    o = p.add_argument_group("output")
    o.add_argument("--fly", action="store_true",
                   help="arm, AUTO, start all missions at once and follow them to the end")
    o.add_argument("--out", type=output_file, metavar="PLAN.json",
                   help="also write the plan file here (default: none)")
    o.add_argument("--rrd", type=output_file, metavar="PATH",
                   help="Rerun recording (default MAP-missions.rrd, with --fly MAP-flight.rrd)")
    o.add_argument("--no-rrd", action="store_true", help="write no recording")
    o.add_argument("--tolerance", type=TOLERANCE, default=DEFAULT_TOLERANCE, metavar="UNITS",
                   help="largest distance of a mission from its trajectory [map units]"
                        f" (default {DEFAULT_TOLERANCE:g})")
    o.add_argument("--force", action="store_true",
                   help="upload missions that fail the safety checks (loud warning)")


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


def _connect(urls: list[str], ids: list[int], key: bytes | None) -> tuple[list, list[str]]:
    """Open a link per vehicle (system id = vehicle id); returns the links (None where one
    could not be opened) and the errors."""
    links: list[VehicleLink | None] = []
    errors = []
    for vid, url in zip(ids, urls):
        try:
            links.append(VehicleLink(url, sysid=vid, signing_key=key))
        except LinkError as e:
            links.append(None)
            errors.append(str(e))
    return links, errors


def _wait_heartbeats(links: list, timeout: float) -> list[str]:
    deadline = time.monotonic() + timeout
    errors = []
    for i, lk in enumerate(links):
        if lk is None:
            continue
        try:
            lk.wait_heartbeat(max(0.05, deadline - time.monotonic()), nominal=timeout)
        except LinkError as e:
            errors.append(str(e))
            links[i] = None
    return errors


def _record(path: str, world, plan: Plan, ms: MissionSet, outcomes, flight: Flight | None,
            report: FlightReport | None) -> None:
    from gcs import recording

    with recording.recording(path, series=("checks", "flight")) as rec:
        recording.log_world(rec, world)
        recording.log_plan(rec, world, plan)
        recording.log_missions(rec, world, ms, outcomes)
        if flight is not None and report is not None:
            recording.log_flight(rec, world, flight, report)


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
        if not self.signalled:  # after a signal, keep ignoring them until the process ends
            for s, h in self.saved.items():
                signal.signal(s, h)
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
    try:
        timeouts = timeouts_from(args)
        key = signing_key_from(args)
        if args.speedup <= 0:
            raise ValueError("--speedup must be > 0")
        if args.tolerance <= 0:
            raise ValueError("--tolerance must be > 0")
        sim_extra = shlex.split(args.sim_args)
    except ValueError as e:
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    try:  # addresses first: a mistake there should not cost a planning run
        urls = _urls(args, len(load_map(args.map).vehicles))
    except ValueError as e:  # includes MapError
        env.error(str(e))
        return ExitStatus.BAD_INPUT
    # point vehicles (radius 0 maps) are planned with the clearance the mission check asks
    # for, plus the few thousandths by which a circle's embedded prism is wider
    result = make_plan(args, env, min_radius=POINT_RADIUS + FLY_MARGIN)
    if isinstance(result, ExitStatus):
        return result
    world, plan = result
    out = env.stdout
    quiet = args.quiet
    if args.out:
        try:
            save_plan(plan, args.out)
        except OSError as e:
            env.error(f"cannot write {args.out}: {e.strerror}")
            return ExitStatus.BAD_INPUT
        if not quiet:
            print(f"plan file {args.out}", file=out)
    if not plan.ok:
        for line in failures(plan, world):
            print(f"gcs: WARNING: {line}", file=env.stderr)
        print("gcs: WARNING: the planner reports an unsafe plan (collision or separation)",
              file=env.stderr)
    ms = build_missions(world, plan, tolerance=args.tolerance)
    if not quiet:
        print(_summary(plan, ms), file=out)
    if not warn_unsafe(ms, env, args.force):
        env.error("refusing to upload unsafe missions: nothing was uploaded (use --force to"
                  " override)")
        return ExitStatus.ERROR
    rrd = None if args.no_rrd else (
        args.rrd or f"{world.name}-{'flight' if args.fly else 'missions'}.rrd")
    if rrd:
        from gcs import recording

        recording.preload()  # a stop on a signal then only has to write it
    ids = [m.id for m in ms.missions]  # = map order: urls[i] is vehicle i+1
    failed: dict[int, str] = {}
    links: list = []
    sim = None
    flight = report = None
    outcomes: list[UploadOutcome] = []
    clients: list[MissionClient] = []
    helpers: list[threading.Thread] = []
    status = ExitStatus.OK
    try:
        if urls is None:
            links, errors = _connect(["udpin:127.0.0.1:0"] * len(ids), ids, key)
            sim = EmbeddedSim(args.map, [lk.local_port for lk in links], speedup=args.speedup,
                              signing_key=args.signing_key, log_path=args.sim_log,
                              extra=sim_extra)
            sim.start()
        else:
            links, errors = _connect(urls, ids, key)
        errors += _wait_heartbeats(links, args.timeout)
        for vid, lk in zip(ids, links):
            if lk is None:
                failed[vid] = next((e for e in errors if e.startswith(f"vehicle {vid}:")),
                                   "no connection")
        live = [(lk, m) for lk, m in zip(links, ms.missions) if lk is not None]
        t0 = time.monotonic()
        clients = [MissionClient(lk, timeouts) for lk, _ in live]
        outcomes = _interruptible(upload_all, clients,
                                  [lk.dialect.mission(m.items) for lk, m in live],
                                  started=helpers)
        for (_, m), o in zip(live, outcomes):
            if not o.ok:
                failed[m.id] = str(o.error)
        if not quiet:
            ok = sum(o.ok for o in outcomes)
            print(f"uploaded and verified {ok} of {len(plan.vehicles)} missions in"
                  f" {time.monotonic() - t0:.2f} s", file=out)
        if args.fly and not failed:
            try:
                flight = fly([lk for lk, _ in live], [m for _, m in live], world.embedded(),
                             progress=None if quiet else env.stderr)
            except FlightError as e:
                env.error(str(e))
                status = ExitStatus.ERROR
            if flight is not None:
                report = analyse(flight, ms, plan, world)
                if not quiet:
                    print(flight_table(report), file=out)
                if flight.aborted:
                    status = ExitStatus.INTERRUPTED
                elif not report.ok:
                    bad = [v.id for v in report.vehicles if not v.reached_goal or v.crashed
                           or v.min_clearance < report.radius]
                    env.error("the flight did not go as planned"
                              + (f" (vehicles {', '.join(map(str, bad))})" if bad else "")
                              + ("" if report.separated else "; separation violated"))
                    status = ExitStatus.ERROR
        elif args.fly:
            env.error("not flying: not every vehicle has its mission")
    except SimError as e:
        env.error(str(e))
        status = ExitStatus.ERROR
    except KeyboardInterrupt:
        signals.stopping()
        for c in clients:  # cancel transfers in flight: they give up at their next check
            c.timeouts = dataclasses.replace(c.timeouts, no_progress=0.0)
        for t in helpers:
            t.join(2.0)
        env.error("interrupted")
        status = ExitStatus.INTERRUPTED
    finally:
        signals.stopping()
        for lk in links:
            if lk is not None:
                lk.close()
        if sim is not None:
            sim.stop()
        if rrd:
            try:
                _record(rrd, world, plan, ms, outcomes, flight, report)
                if not quiet:
                    print(f"recording {rrd} (open with: rerun {rrd})", file=out)
            except OSError as e:
                env.error(f"cannot write the recording {rrd}: {e.strerror or e}")
    for vid, why in sorted(failed.items()):
        env.error(why if why.startswith("vehicle") else f"vehicle {vid}: {why}")
    if failed:
        env.error(f"failed vehicles: {', '.join(map(str, sorted(failed)))}")
        return ExitStatus.ERROR
    return status
