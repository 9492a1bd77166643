"""Command line: `sim serve` (host N vehicles) and `sim check` (conformance check)."""

from __future__ import annotations

import argparse
import gc
import logging
import signal
import sys
from collections.abc import Callable
from enum import IntEnum
from typing import TYPE_CHECKING, TextIO

from missions import MapError, ScenarioError, load_map, load_scenario
from missions.mavlink import read_signing_key

from .faults import FaultConfig
from .mission import IDLE_CANCEL

if TYPE_CHECKING:
    from .server import ServeConfig


class ExitStatus(IntEnum):
    OK = 0
    CHECK_FAILED = 1
    BAD_INPUT = 2


class UsageError(Exception):
    """Bad command-line input: reported on one line, exit status 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with bad input reported on one line (`sim: error: ...`), exit status 2."""

    def error(self, message: str):
        self.exit(ExitStatus.BAD_INPUT, f"sim: error: {message} (see {self.prog} --help)\n")


class _WithDefaults(argparse.ArgumentDefaultsHelpFormatter):
    """Help that shows each option's default, where it has one."""

    def _get_help_string(self, action):
        if action.default is None or isinstance(action.default, bool):
            return action.help
        return super()._get_help_string(action)


def _seed(text: str) -> int:
    """argparse type of --seed: an integer 0..2**32-1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if not 0 <= v < 2**32:
        raise argparse.ArgumentTypeError(f"{v} is outside 0..2**32-1")
    return v


def build_parser() -> argparse.ArgumentParser:
    ap = _Parser(prog="sim", description=__doc__)
    ap.add_argument("--version", action=_Version, nargs=0, help="show the version and exit")
    sub = ap.add_subparsers(dest="command", required=True)
    defaults = _WithDefaults
    s = sub.add_parser("serve", help="simulate a map's vehicles, one MAVLink endpoint each",
                       formatter_class=defaults)
    s.add_argument("--map", required=True, help="shipped map name (map1..map4, map2d, ...) or path")
    s.add_argument("--vehicles", type=int, default=None, help="how many (default: all the map's)")
    s.add_argument("--host", default="127.0.0.1", help="address the vehicles bind and send to")
    s.add_argument("--base-port", type=int, default=14550, help="vehicle i sends to base+step*i")
    s.add_argument("--port-step", type=int, default=10, help="port step between vehicles")
    s.add_argument("--out-ports", default=None, help="P1,P2,...: vehicle i sends to the i-th")
    s.add_argument("--speedup", type=float, default=1.0, help="sim seconds per wall second")
    s.add_argument("--rate", type=float, default=10.0, help="position telemetry [Hz sim time]")
    s.add_argument("--log", default=None, help="flight log, JSON lines")
    s.add_argument("--seed", type=_seed, default=0,
                   help="seed of the fault injection, 0..2**32-1 (default 0)")
    s.add_argument("--loss", type=float, default=0.0, help="drop probability per datagram")
    s.add_argument("--duplicate", type=float, default=0.0, help="duplicate probability")
    s.add_argument("--reorder", type=float, default=0.0, help="reorder probability")
    s.add_argument("--latency", type=float, default=0.0, help="one-way delay [ms]")
    s.add_argument("--signing-key", default=None, help="MAVLink 2 signing key file")
    s.add_argument("--signing-state", default=None,
                   help="file keeping signing timestamps across restarts (default: KEY.state.json"
                        " next to the key file)")
    s.add_argument("--autopilot", choices=["ardupilot", "px4"], default="ardupilot",
                   help="which autopilot the vehicles behave as (HEARTBEAT, modes, missions)")
    s.add_argument("--scenario", default=None, metavar="FILE",
                   help="timed events (obstacles appear, vehicles lost or slowed) on the flight"
                        " clock: a shipped scenario name (map2-popup, ...) or a path")
    s.add_argument("--duration", type=float, default=None, help="stop after this many sim s")
    s.add_argument("--idle-cancel", type=float, default=IDLE_CANCEL, metavar="S",
                   help="cancel a mission upload that gets no item for this long [s wall]"
                        " (ArduPilot's 8 s)")
    s.add_argument("--quiet", action="store_true", help="no per-vehicle lines, warnings only")
    c = sub.add_parser("check", help="conformance check of one vehicle with plain pymavlink",
                       formatter_class=defaults)
    c.add_argument("--connect", required=True, help="e.g. udpin:127.0.0.1:14550")
    c.add_argument("--sysid", type=int, default=None, help="vehicle system id (default: first)")
    c.add_argument("--timeout", type=float, default=5.0, help="per step [s wall]")
    c.add_argument("--speed", type=float, default=10.0, help="mission speed [m/s]")
    c.add_argument("--signing-key", default=None, help="MAVLink 2 signing key file")
    return ap


class _Version(argparse.Action):
    """--version, the installed package's version looked up only when asked (importlib.metadata
    costs ~25 ms of every start-up)."""

    def __call__(self, parser, namespace, values, option_string=None):
        from importlib.metadata import PackageNotFoundError, version

        try:
            v = version("salpgcs")
        except PackageNotFoundError:
            v = "unknown"
        print(f"{parser.prog} {v}")
        parser.exit()


def read_key(path: str) -> bytes:
    """The --signing-key file, read by the shared core (missions.mavlink.read_signing_key)."""
    try:
        return read_signing_key(path)
    except ValueError as e:
        raise UsageError(f"--signing-key {e}") from None


def _port(text: str, what: str) -> int:
    try:
        p = int(text)
    except ValueError:
        raise UsageError(f"{what}: {text!r} is not a port number") from None
    if not 1 <= p <= 65535:
        raise UsageError(f"{what}: {p} is not a port number (1..65535)")
    return p


def serve_config(args: argparse.Namespace) -> ServeConfig:
    """Validate `sim serve` arguments into a ServeConfig (UsageError on bad input)."""
    from .server import ServeConfig

    try:
        world = load_map(args.map)
    except MapError as e:
        raise UsageError(f"--map: {e}") from None
    n_map = len(world.vehicles)
    n = n_map if args.vehicles is None else args.vehicles
    if not 1 <= n <= n_map:
        raise UsageError(f"--vehicles {n}: map {world.name} has {n_map} vehicle(s)")
    if args.out_ports is not None:
        ports = [_port(p.strip(), "--out-ports") for p in args.out_ports.split(",") if p.strip()]
        if len(ports) < n:
            raise UsageError(f"--out-ports: {len(ports)} port(s) given for {n} vehicles")
    else:
        _port(str(args.base_port), "--base-port")
        ports = [_port(str(args.base_port + args.port_step * i), "--base-port/--port-step")
                 for i in range(n)]
    if not args.speedup > 0:
        raise UsageError(f"--speedup must be > 0, got {args.speedup:g}")
    if not args.idle_cancel > 0:
        raise UsageError(f"--idle-cancel must be > 0 s, got {args.idle_cancel:g}")
    if not 0 < args.rate <= 50:
        raise UsageError(f"--rate must be in (0, 50] Hz, got {args.rate:g}")
    try:
        faults = FaultConfig(loss=args.loss, duplicate=args.duplicate, reorder=args.reorder,
                             latency=args.latency / 1000.0)
    except ValueError as e:
        raise UsageError(str(e)) from None
    scenario = _scenario(args.scenario, world, n) if args.scenario else None
    key = read_key(args.signing_key) if args.signing_key else None
    state = args.signing_state or (f"{args.signing_key}.state.json" if key else None)
    return ServeConfig(world=world, vehicles=n, out_addrs=[(args.host, p) for p in ports[:n]],
                       host=args.host, speedup=args.speedup, rate=args.rate, log_path=args.log,
                       seed=args.seed, faults=faults, signing_key=key, signing_state=state,
                       autopilot=args.autopilot, idle_cancel=args.idle_cancel,
                       scenario=scenario)


def _scenario(path: str, world, n: int):
    """--scenario, checked against the map and the vehicles served (UsageError)."""
    try:
        scenario = load_scenario(path, world)
    except ScenarioError as e:
        raise UsageError(f"--scenario: {e}") from None
    for e in (*scenario.lost, *scenario.slow):
        if e.vehicle > n:
            raise UsageError(f"--scenario: {path}: its {e.kind} event at t={e.at:g} s is for"
                             f" vehicle {e.vehicle}, but only {n} are served (--vehicles {n})")
    return scenario


def serve(args: argparse.Namespace, out: TextIO,
          should_stop: Callable[[], bool] | None = None) -> ExitStatus:
    """`sim serve`: until SIGINT/SIGTERM, or (another thread of this process serving, as the
    tests do) until should_stop()."""
    from .server import Server

    config = serve_config(args)
    try:
        server = Server(config)
    except OSError as e:
        what = f"--log {args.log}" if e.filename else f"sockets on --host {args.host}"
        raise UsageError(f"cannot open {what}: {e.strerror or e}") from None
    _collector_on()
    if should_stop is None:
        stop = {"flag": False}

        def on_signal(signum, frame):
            stop["flag"] = True

        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)

        def should_stop():
            return stop["flag"]
    for name in ("sim.server", "sim.vehicle", "sim.mission"):
        logging.getLogger(name).setLevel(logging.WARNING)
    log = logging.getLogger("sim")
    for i, link in enumerate(server.links):
        host, port = config.out_addrs[i]
        if not args.quiet:
            print(f"vehicle {i + 1} sysid {i + 1} -> {host}:{port}", file=out, flush=True)
        la = link.address
        log.info("vehicle %d listens on %s:%d", i + 1, la[0], la[1])
    print("ready", file=out, flush=True)
    server.run(should_stop, max_time=args.duration)
    for i, link in enumerate(server.links):
        st = link.stats
        log.info("vehicle %d: %d datagrams in, %d out, %d undecodable, %d unsigned rejected, "
                 "%d bad signatures, %d replays, %d handler errors, %d encode errors",
                 i + 1, st.datagrams_in, st.datagrams_out, st.bad_data, st.unsigned_rejected,
                 st.bad_signature, st.replayed, st.handler_errors, st.encode_errors)
    log.info("stopped at sim time %.2f s, flight log closed", server.time)
    return ExitStatus.OK


_collector = {"off": False}  # the program (main with no argv) turned the collector off


def _collector_on() -> None:
    """The program's collector, off since its imports (main), on again: what start-up built
    lives to the end, so it is frozen first (later collections skip it). A caller's own
    process (main(argv), serve in a thread) keeps its collector as it is."""
    if _collector["off"]:
        _collector["off"] = False
        gc.freeze()
        gc.enable()


def main(argv: list[str] | None = None, out: TextIO | None = None,
         err: TextIO | None = None) -> int:
    """The `sim` program (argv None), or a caller's command line in its own process. The
    program collects no garbage while it starts (imports, the map, the server build objects
    that live to the end: `sim serve` then freezes them, gcs.cli does the same) and freezes
    what it holds before it exits, so that the exit's collection skips it (~45 ms of
    CPU a `sim serve`, a fifth of its start-up)."""
    if argv is None:
        gc.disable()
        _collector["off"] = True
        try:
            return _main(argv, out, err)
        finally:
            gc.freeze()
            gc.enable()
    return _main(argv, out, err)


def _main(argv: list[str] | None, out: TextIO | None, err: TextIO | None) -> int:
    out = out or sys.stdout
    err = err or sys.stderr
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return ExitStatus.BAD_INPUT if e.code else ExitStatus.OK
    quiet = getattr(args, "quiet", False)
    logging.basicConfig(level=logging.WARNING if quiet else logging.INFO, stream=err,
                        format="sim: %(message)s")
    try:
        if args.command == "serve":
            return serve(args, out)
        from .check import run_check

        _collector_on()
        key = read_key(args.signing_key) if args.signing_key else None
        return ExitStatus.OK if run_check(args.connect, sysid=args.sysid, timeout=args.timeout,
                                          speed=args.speed, signing_key=key, out=out) \
            else ExitStatus.CHECK_FAILED
    except (UsageError, ValueError) as e:
        print(f"sim: error: {e}", file=err)
        return ExitStatus.BAD_INPUT
