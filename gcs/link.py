"""One MAVLink 2 connection per vehicle: the only module of `gcs` that imports pymavlink.

A `VehicleLink` owns its socket (`udpin:HOST:PORT` listens and answers whoever sent the last
valid packet, `udpout:HOST:PORT` sends there, `tcp:HOST:PORT` connects) and uses pymavlink's
public encoder/decoder (`MAVLink`) on it. It learns the vehicle's system id and autopilot from
its first HEARTBEAT, addresses everything it sends to that vehicle, and signs what it sends when
given a signing key. Messages come back as pymavlink message objects; callers read their fields
by name (`m.get_type()`, `m.seq`) and never need pymavlink themselves.

A link may also be handed a socket already open: a bound `udpin:` socket (held from the
moment its port was chosen, so no other program can take the port in between), or one end
of `memory_pair()`, an in-memory datagram channel (`MEMORY`) for running the protocol against
a vehicle in the same process without ports.
"""

from __future__ import annotations

import logging
import os
import select
import socket
import time
from collections.abc import Callable
from typing import Any

os.environ["MAVLINK20"] = "1"  # before any pymavlink import: MAVLink 2 framing
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from gcs.dialect import Dialect, dialect_for
from missions.mavlink import Autopilot, MavType, ModeFlag, signing_timestamp

log = logging.getLogger(__name__)

GCS_SYSID = 255  # [MAVLink system id] the usual ground-station id
GCS_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER
AUTOPILOT_COMPID = 1
RECEIVE_BUFFER = 4 << 20  # [bytes] asked of the OS for each socket
MAX_DATAGRAM = 65535
SCHEMES = ("udpin", "udpout", "udp", "tcp")
MEMORY = "memory:"  # the address of a link over one end of memory_pair()


def memory_pair() -> tuple[socket.socket, socket.socket]:
    """Two connected in-memory datagram sockets (AF_UNIX): one for a `VehicleLink(MEMORY,
    sock=...)`, the other for the vehicle. Room for bursts as on a UDP socket."""
    pair = socket.socketpair(socket.AF_UNIX, socket.SOCK_DGRAM)
    for s in pair:
        for opt in (socket.SO_SNDBUF, socket.SO_RCVBUF):
            s.setsockopt(socket.SOL_SOCKET, opt, RECEIVE_BUFFER)
    return pair


class LinkError(Exception):
    """A connection that cannot be opened or a vehicle that never answered."""


def parse_url(url: str) -> tuple[str, str, int]:
    """`SCHEME:HOST:PORT` -> (scheme, host, port); `udp:` means `udpin:` (as in MAVProxy).
    Raises ValueError naming what is wrong."""
    scheme, _, rest = url.partition(":")
    host, _, port = rest.rpartition(":")
    if not scheme or not host or not port.isdigit():
        raise ValueError(f"{url!r}: expected SCHEME:HOST:PORT, e.g. udpin:127.0.0.1:14550")
    if scheme not in SCHEMES:
        raise ValueError(f"{url!r}: unknown scheme {scheme!r} (one of {', '.join(SCHEMES)})")
    if not 0 <= int(port) <= 65535:
        raise ValueError(f"{url!r}: port {int(port)} is outside 0..65535")
    if int(port) == 0 and scheme not in ("udpin", "udp"):
        raise ValueError(f"{url!r}: port 0 only makes sense for udpin (any free port)")
    return ("udpin" if scheme == "udp" else scheme), host, int(port)


class _Out:
    """The file object pymavlink's encoder writes packed frames into (held back in `held`
    while a burst is packed)."""

    def __init__(self, link: VehicleLink):
        self.link = link
        self.held: list[bytes] | None = None

    def write(self, buf: bytes) -> None:
        if self.held is not None:
            self.held.append(bytes(buf))
        else:
            self.link._write(bytes(buf))


def burst(links: list[VehicleLink], send: Callable[[VehicleLink], None]) -> None:
    """`send(link)` for every link, packed (encoded, signed) for all of them first and then
    written one right after another: the frames of a synchronised start leave within
    microseconds, so a busy machine rarely spreads them over the vehicles' steps."""
    outs = [lk.mav.file for lk in links]
    for lk, out in zip(links, outs):
        out.held = []
        try:
            send(lk)
        except BaseException:
            for o in outs:
                o.held = None
            raise
    for lk, out in zip(links, outs):
        frames, out.held = out.held or [], None
        for buf in frames:
            lk._write(buf)


class VehicleLink:
    """A connection to one vehicle (system `sysid`, autopilot component 1). Raises
    ValueError for a malformed address, LinkError for one that cannot be opened."""

    def __init__(self, url: str, *, sysid: int | None = None,
                 signing_key: bytes | None = None, name: str | None = None,
                 sock: socket.socket | None = None):
        """`sock`: a socket to use instead of opening one, a bound UDP socket for `udpin:`
        (its port is the one in `url`) or a memory_pair() end for `MEMORY`."""
        self.url = url
        self.expected_sysid = sysid
        self.sysid = sysid or 0
        self.compid = AUTOPILOT_COMPID
        self.name = name or (f"vehicle {sysid}" if sysid else url)
        self.peer: tuple[str, int] | None = None
        if url == MEMORY:
            if sock is None:
                raise ValueError(f"{url!r}: an in-memory link needs its memory_pair() socket")
            self.scheme = "memory"
        else:
            self.scheme, host, port = parse_url(url)  # ValueError: the address is malformed
        if sock is not None:
            sock.setblocking(False)
            self.sock = sock
        else:
            self.sock = self._open(host, port)
        self.mav = mavlink.MAVLink(_Out(self), srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self.mav.robust_parsing = True
        self.signed = signing_key is not None
        if signing_key is not None:  # sign everything sent; refuse unsigned packets
            s = self.mav.signing
            s.secret_key, s.sign_outgoing, s.link_id = signing_key, True, 0
            s.allow_unsigned_callback = None
            s.timestamp = signing_timestamp()
        self.heard = False
        self.rtt_samples: list[float] = []  # [s] measured by the mission protocol, kept here
        self.in_order_only = False  # a windowed download stalled: the vehicle answers in order
        self.rerequest_gaps: list[float] = []  # [s] the vehicle's re-request period, seen
        # by the mission protocol (kept here with the round trips: later transfers use both)
        self.last_heartbeat: Any = None
        self.dialect: Dialect = dialect_for(Autopilot.GENERIC)
        self.bad_signatures = 0
        self._pending: list[Any] = []  # received, not yet returned by poll()
        self.closed_by_peer = False  # a TCP vehicle hung up: nothing more will come
        # sees every message poll() returns: a re-plan uploads to a vehicle in flight from a
        # helper thread (gcs.replanning) and its telemetry must still reach the flight record
        self.tap: Callable[[Any], None] | None = None
        # message ids passed over before they are decoded (`message_ids`; set by a reader that
        # knows what it reads, gcs.fly for a flight); empty: every message is decoded
        self.unread: frozenset[int] = frozenset()

    def _open(self, host: str, port: int) -> socket.socket:
        kind = socket.SOCK_STREAM if self.scheme == "tcp" else socket.SOCK_DGRAM
        sock = socket.socket(socket.AF_INET, kind)
        try:
            try:  # room for telemetry bursts at high sim speedups
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECEIVE_BUFFER)
            except OSError:
                pass
            if self.scheme == "udpin":
                # no SO_REUSEADDR: two ground stations must not silently share one port
                sock.bind((host, port))
            elif self.scheme == "udpout":
                self.peer = (socket.gethostbyname(host), port)
            else:
                sock.settimeout(5.0)
                sock.connect((host, port))
            sock.setblocking(False)
        except OSError as e:
            sock.close()
            verb = "listen on" if self.scheme == "udpin" else "reach"
            raise LinkError(f"{self.name}: cannot {verb} {host}:{port}:"
                            f" {e.strerror or e}") from None
        return sock

    # --- addresses -------------------------------------------------------------------------
    @property
    def local_port(self) -> int | None:
        """The local port (for `udpin:HOST:0`, the ephemeral port the OS chose)."""
        if self.scheme == "memory":
            return None
        try:
            return int(self.sock.getsockname()[1])
        except OSError:
            return None

    def fileno(self) -> int:
        return self.sock.fileno()

    # --- receiving ---------------------------------------------------------------------
    def _read(self) -> list[Any]:
        """Messages of the data waiting on the socket (all senders), never blocking."""
        out: list[Any] = []
        for _ in range(64):  # bounded: a flood must not starve the caller
            try:
                if self.scheme == "tcp":
                    data, addr = self.sock.recv(MAX_DATAGRAM), None
                    if not data:  # the vehicle closed the connection
                        self.closed_by_peer = True
                        break
                elif self.scheme == "memory":
                    data, addr = self.sock.recv(MAX_DATAGRAM), None
                else:
                    data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as e:  # ICMP port unreachable surfaces here as ECONNREFUSED
                log.debug("%s: receive error %s", self.name, e)
                break
            if self.unread and self.scheme != "tcp" and not self.mav.buf_len():
                data = _without(data, self.unread)  # (whole frames only: nothing half parsed)
                if not data:
                    continue
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception as e:  # noqa: BLE001 - a hostile packet must not stop us
                log.debug("%s: undecodable packet: %s", self.name, e)
                continue
            good = [m for m in msgs if m.get_type() != "BAD_DATA"]
            for m in msgs:
                if m.get_type() == "BAD_DATA" and "signature" in str(
                        getattr(m, "reason", "")).lower():
                    self.bad_signatures += 1
            if good and addr is not None and self.scheme == "udpin" and (
                    not self.sysid or any(m.get_srcSystem() == self.sysid for m in good)):
                self.peer = addr
            out.extend(good)
        return out

    def poll(self) -> Any:
        """The next message already received from our vehicle, or None; never blocks."""
        while True:
            if not self._pending:
                self._pending = self._read()
                if not self._pending:
                    return None
            m = self._pending.pop(0)
            if self.sysid and m.get_srcSystem() != self.sysid:
                continue
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == self.compid:
                self.last_heartbeat = m
            if self.tap is not None:
                self.tap(m)
            return m

    def recv(self, timeout: float) -> Any:
        """Wait at most `timeout` seconds for the next message from our vehicle."""
        deadline = time.monotonic() + timeout
        while True:
            m = self.poll()
            if m is not None:
                return m
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            wait_readable([self], min(left, 0.05))

    def recv_type(self, message: str, timeout: float) -> Any:
        """The next `message` (e.g. "HOME_POSITION") from our vehicle within `timeout`
        seconds, or None; other messages are passed over."""
        deadline = time.monotonic() + timeout
        while (left := deadline - time.monotonic()) > 0:
            m = self.recv(left)
            if m is not None and m.get_type() == message:
                return m
        return None

    def wait_heartbeat(self, timeout: float, *, nominal: float | None = None) -> None:
        """Wait for the vehicle's first HEARTBEAT; learns its system id and autopilot (and so
        the dialect). Raises LinkError naming `nominal` seconds if given (the overall timeout
        this wait is part of) and the option that sets it."""
        deadline = time.monotonic() + timeout
        next_beat = 0.0
        while True:
            if self.peer is not None and time.monotonic() >= next_beat:
                self.send_heartbeat()  # a vehicle listening (udpout/tcp here) hears us first
                next_beat = time.monotonic() + 1.0
            m = self.poll()
            if m is None:
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                wait_readable([self], min(0.05, left))
                continue
            if m.get_type() != "HEARTBEAT" or m.get_srcComponent() != AUTOPILOT_COMPID:
                continue
            src = m.get_srcSystem()
            if self.expected_sysid and src != self.expected_sysid:
                log.debug("%s: ignoring heartbeat from system %d", self.name, src)
                continue
            self.sysid, self.heard, self.last_heartbeat = src, True, m
            self.dialect = dialect_for(m.autopilot)
            if self.name == self.url:
                self.name = f"vehicle {src}"
            return
        hint = ""
        if self.bad_signatures:
            hint = (f" (received {self.bad_signatures} packets with a bad signature: check"
                    " --signing-key)")
        raise LinkError(
            f"{self.name}: no HEARTBEAT on {self.url} within {nominal or timeout:g} s{hint}; is"
            " the vehicle running and sending to this address? (--timeout sets the wait)")

    # --- sending -------------------------------------------------------------------------
    def _write(self, buf: bytes) -> None:
        try:
            if self.scheme == "tcp":
                self.sock.sendall(buf)
            elif self.scheme == "memory":
                self.sock.send(buf)
            elif self.peer is not None:
                self.sock.sendto(buf, self.peer)
            else:
                log.debug("%s: nothing heard yet, cannot send", self.name)
        except OSError as e:  # a vehicle that went away: the protocol's timeouts tell
            log.debug("%s: send failed: %s", self.name, e)

    def send(self, message: str, **fields: Any) -> None:
        """Encode, sign and send `message` (e.g. "MISSION_COUNT") to our vehicle; target
        fields are filled in unless given."""
        names = getattr(mavlink, f"MAVLink_{message.lower()}_message").fieldnames
        if "target_system" in names:
            fields.setdefault("target_system", self.sysid)
        if "target_component" in names:
            fields.setdefault("target_component", self.compid)
        if self.signed:  # keep signing time with the wall clock (pymavlink only counts up)
            s = self.mav.signing
            s.timestamp = max(s.timestamp, signing_timestamp())
        self.mav.send(getattr(self.mav, f"{message.lower()}_encode")(**fields))

    def send_heartbeat(self) -> None:
        """Our own HEARTBEAT, as a ground station sends it (type GCS, autopilot INVALID)."""
        self.send("HEARTBEAT", type=MavType.GCS, autopilot=Autopilot.INVALID, base_mode=0,
                  custom_mode=0, system_status=4)  # MAV_STATE_ACTIVE

    def command_long(self, command: int, *params: float, confirmation: int = 0) -> None:
        p = [float(x) for x in params] + [0.0] * (7 - len(params))
        self.send("COMMAND_LONG", command=command, confirmation=confirmation,
                  param1=p[0], param2=p[1], param3=p[2], param4=p[3], param5=p[4],
                  param6=p[5], param7=p[6])

    def close(self) -> None:
        try:
            self.sock.close()
        except OSError:
            pass


def message_ids(names) -> frozenset[int]:
    """MAVLink message ids by name ("SYS_STATUS" -> 1), for `VehicleLink.unread`."""
    return frozenset(getattr(mavlink, f"MAVLINK_MSG_ID_{n}") for n in names)


def _without(data: bytes, ids: frozenset[int]) -> bytes:
    """A datagram without its MAVLink 2 frames of message ids `ids`, found from their headers
    alone (nothing decoded); one that is not a sequence of whole MAVLink 2 frames is kept as
    it is, for the decoder to judge."""
    kept, at, n = [], 0, len(data)
    dropped = False
    while at < n:
        if n - at < 12 or data[at] != 0xFD:
            return data
        end = at + 12 + data[at + 1] + (13 if data[at + 2] & 1 else 0)  # (1: signed)
        if end > n:
            return data
        if (data[at + 7] | data[at + 8] << 8 | data[at + 9] << 16) in ids:
            dropped = True
        else:
            kept.append(data[at:end])
        at = end
    return b"".join(kept) if dropped else data


def wait_readable(links: list[VehicleLink], timeout: float) -> None:
    """Block until one of the links' sockets has data (or `timeout` seconds pass)."""
    if any(lk._pending for lk in links):
        return
    open_links = [lk for lk in links if not lk.closed_by_peer]  # EOF reads ready forever
    if not open_links:
        time.sleep(max(0.0, timeout))
        return
    try:
        select.select([lk.fileno() for lk in open_links], [], [], max(0.0, timeout))
    except (OSError, ValueError):
        time.sleep(max(0.0, timeout))


def is_armed(heartbeat: Any) -> bool:
    return bool(heartbeat.base_mode & ModeFlag.SAFETY_ARMED)
