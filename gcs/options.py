"""Command-line options shared by the subcommands, and `number`, the one validator of every
command-line number (same rules as the map file: finite, in range, integers where counted)."""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported where used: `gcs plan` needs no MAVLink (pymavlink is slow to load)
    from gcs.link import VehicleLink
    from gcs.mission_protocol import Timeouts


def number(*, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
           integer: bool = False, unit: str = "") -> Callable[[str], float | int]:
    """An argparse `type=`: parses a finite number in [lo, hi] ((lo, hi] with lo_open), an
    int with `integer`; anything else is a one-line argparse error naming the value."""
    u = f" {unit}" if unit else ""

    def parse(text: str) -> float | int:
        try:
            v: float | int = int(text, 10) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be {'an integer' if integer else 'a number'}, got {text!r}") from None
        if not integer and not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        if lo is not None and (v <= lo if lo_open else v < lo):
            raise argparse.ArgumentTypeError(
                f"must be {'>' if lo_open else 'at least'} {lo:g}{u}, got {text}")
        if hi is not None and v > hi:
            raise argparse.ArgumentTypeError(f"must be at most {hi:g}{u}, got {text}")
        return v

    parse.__name__ = "integer" if integer else "number"  # argparse names it in its messages
    return parse


SYSID = number(lo=1, hi=255, integer=True)  # a MAVLink system id
SECONDS = number(lo=0, hi=86_400, lo_open=True, unit="s")
PORT_STEP = number(lo=-1000, hi=1000, integer=True)


def output_file(text: str) -> str:
    """An argparse `type=` for a file to write: its directory must exist and be writable,
    and it must not be a directory itself (checked before any work is done)."""
    p = Path(text)
    if not text or p.is_dir():
        raise argparse.ArgumentTypeError(f"{text!r} is a directory, not a file name")
    parent = p.parent
    if not parent.is_dir():
        why = "is not a directory" if parent.exists() else "does not exist"
        raise argparse.ArgumentTypeError(f"cannot write {text}: its directory {parent} {why}")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise argparse.ArgumentTypeError(f"cannot write {text}: directory {parent} is not writable")
    return text


def port_address(text: str, what: str, lowest: int = 1) -> tuple[str, str, int]:
    """A vehicle address (gcs.link.parse_url) with a port lowest..65535 (ValueError naming
    the option otherwise)."""
    from gcs.link import parse_url

    port = text.rpartition(":")[2]
    if port.isdigit() and not lowest <= int(port) <= 65535:
        raise ValueError(f"{what} {text!r}: port {int(port)} is outside {lowest}..65535")
    try:
        scheme, host, port = parse_url(text)
    except ValueError as e:
        raise ValueError(f"{what} {e}") from None
    if port < lowest:
        raise ValueError(f"{what} {text!r}: port {port} is outside {lowest}..65535")
    return scheme, host, port


def add_link_arguments(parser: argparse.ArgumentParser) -> None:
    from gcs.mission_protocol import Timeouts

    g = parser.add_argument_group("link")
    g.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing key (32 raw bytes or 64 hex digits): sign everything"
                        " sent and accept only signed packets")
    g.add_argument("--timeout", type=SECONDS, default=10.0, metavar="S",
                   help="seconds to wait for each vehicle's first HEARTBEAT (default 10)")
    g.add_argument("--reply-timeout", type=SECONDS, default=Timeouts.timeout, metavar="S",
                   help="mission protocol: wait for a reply to a count/list/clear"
                        f" (default {Timeouts.timeout:g}, the spec's)")
    g.add_argument("--item-timeout", type=SECONDS, default=Timeouts.item_timeout, metavar="S",
                   help=f"mission protocol: wait between items (default {Timeouts.item_timeout:g})")
    g.add_argument("--transfer-timeout", type=SECONDS, default=Timeouts.no_progress, metavar="S",
                   help="mission protocol: give a transfer up after this long without progress"
                        f" (default {Timeouts.no_progress:g}; raise it on a very lossy link)")


def timeouts_from(args: argparse.Namespace) -> Timeouts:
    from gcs.mission_protocol import Timeouts

    for name in ("timeout", "reply_timeout", "item_timeout", "transfer_timeout"):
        v = getattr(args, name)
        if not (0 < v < 1e6):  # also refuses NaN (argparse's SECONDS already did)
            raise ValueError(f"--{name.replace('_', '-')} must be > 0 seconds, not {v:g}")
    return Timeouts(timeout=args.reply_timeout, item_timeout=args.item_timeout,
                    no_progress=args.transfer_timeout)


def signing_key_from(args: argparse.Namespace) -> bytes | None:
    from missions.mavlink import read_signing_key

    return read_signing_key(args.signing_key) if args.signing_key else None


def add_vehicle_arguments(parser: argparse.ArgumentParser, *, many: bool = False) -> None:
    """--connect URL (once, or once per vehicle with `many`) and --sysid, then the link group."""
    parser.add_argument("--connect", required=True, metavar="URL",
                        action="append" if many else "store",
                        help="the vehicle's MAVLink address, e.g. udpin:127.0.0.1:14550"
                             + (" (repeat for more vehicles)" if many else ""))
    parser.add_argument("--sysid", type=SYSID, metavar="N",
                        help="the vehicle's system id, 1..255 (default: whoever sends a"
                             " HEARTBEAT)")
    add_link_arguments(parser)


def open_vehicle(url: str, args: argparse.Namespace) -> VehicleLink:
    """A link to the vehicle at `url` that has sent its first HEARTBEAT (so its system id and
    dialect are known). Raises ValueError for bad options, LinkError if it never answers."""
    from gcs.link import LinkError, VehicleLink

    link = VehicleLink(url, sysid=args.sysid, signing_key=signing_key_from(args))
    try:
        link.wait_heartbeat(args.timeout)
    except LinkError:
        link.close()
        raise
    return link


def connect_one(args: argparse.Namespace, report: Callable[[str], None]
                ) -> tuple[VehicleLink, Timeouts] | int:
    """For the one-vehicle commands: the link to `--connect` and the protocol's timeouts, or
    the exit status after `report`ing why not (2 bad input, 1 a vehicle that never answered)."""
    from gcs.link import LinkError

    try:
        timeouts = timeouts_from(args)
        return open_vehicle(args.connect, args), timeouts
    except ValueError as e:
        report(str(e))
        return 2
    except LinkError as e:
        report(str(e))
        return 1
