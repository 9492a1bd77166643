"""Command-line options shared by the subcommands that talk to vehicles."""

from __future__ import annotations

import argparse

from gcs.link import LinkError, VehicleLink
from gcs.mission_protocol import Timeouts
from missions.mavlink import read_signing_key


def add_link_arguments(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("link")
    g.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing key (32 raw bytes or 64 hex digits): sign everything"
                        " sent and accept only signed packets")
    g.add_argument("--timeout", type=float, default=10.0, metavar="S",
                   help="seconds to wait for each vehicle's first HEARTBEAT (default 10)")
    g.add_argument("--reply-timeout", type=float, default=Timeouts.timeout, metavar="S",
                   help="mission protocol: wait for a reply to a count/list/clear"
                        f" (default {Timeouts.timeout:g}, the spec's)")
    g.add_argument("--item-timeout", type=float, default=Timeouts.item_timeout, metavar="S",
                   help=f"mission protocol: wait between items (default {Timeouts.item_timeout:g})")
    g.add_argument("--transfer-timeout", type=float, default=Timeouts.no_progress, metavar="S",
                   help="mission protocol: give a transfer up after this long without progress"
                        f" (default {Timeouts.no_progress:g}; raise it on a very lossy link)")


def timeouts_from(args: argparse.Namespace) -> Timeouts:
    for name in ("timeout", "reply_timeout", "item_timeout", "transfer_timeout"):
        v = getattr(args, name)
        if not (0 < v < 1e6):  # also refuses NaN
            raise ValueError(f"--{name.replace('_', '-')} must be > 0 seconds, not {v:g}")
    return Timeouts(timeout=args.reply_timeout, item_timeout=args.item_timeout,
                    no_progress=args.transfer_timeout)


def signing_key_from(args: argparse.Namespace) -> bytes | None:
    return read_signing_key(args.signing_key) if args.signing_key else None


def add_vehicle_arguments(parser: argparse.ArgumentParser, *, many: bool = False) -> None:
    """--connect URL (once, or once per vehicle with `many`) and --sysid, then the link group."""
    parser.add_argument("--connect", required=True, metavar="URL",
                        action="append" if many else "store",
                        help="the vehicle's MAVLink address, e.g. udpin:127.0.0.1:14550"
                             + (" (repeat for more vehicles)" if many else ""))
    parser.add_argument("--sysid", type=int, metavar="N",
                        help="the vehicle's system id (default: whoever sends a HEARTBEAT)")
    add_link_arguments(parser)


def open_vehicle(url: str, args: argparse.Namespace) -> VehicleLink:
    """A link to the vehicle at `url` that has sent its first HEARTBEAT (so its system id and
    dialect are known). Raises ValueError for bad options, LinkError if it never answers."""
    link = VehicleLink(url, sysid=args.sysid, signing_key=signing_key_from(args))
    try:
        link.wait_heartbeat(args.timeout)
    except LinkError:
        link.close()
        raise
    return link
