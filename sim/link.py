"""One vehicle's MAVLink 2 endpoint over UDP: the only module of `sim` that uses pymavlink.

A link owns one UDP socket bound on the host (ephemeral port). It sends to a fixed output
address (the ground station's `udpin:` port, like MAVProxy's 14550+10i outputs) and also to
whoever last sent it a valid packet, so a `udpout:` client that speaks first works too.
Each datagram is parsed on its own (a truncated frame never swallows the next datagram).
A link can also be given a connected datagram socket instead (one end of an in-memory pair,
for a ground station in the same process): it then sends everything there.
"""

from __future__ import annotations

import fcntl
import hashlib
import inspect
import logging
import os
import socket
import struct
import termios
import time
from collections.abc import Iterator
from dataclasses import dataclass
from functools import partial
from typing import Any

from missions.mavlink import signing_timestamp

from .faults import FaultyChannel

os.environ["MAVLINK20"] = "1"  # before pymavlink is imported anywhere in this process
from pymavlink.dialects.v20 import ardupilotmega as mavlink

log = logging.getLogger(__name__)

MAX_DATAGRAM = 65535
MAX_BATCH = 512  # datagrams taken from one socket per poll
_HEADER = struct.Struct("<BBBBBBBHB")  # MAVLink 2: magic, len, flags x2, seq, sys, comp, id
_CRC = struct.Struct("<H")
_INT = struct.Struct("i")


def _crc16(buf: bytes) -> int:
    """MAVLink's CRC-16/MCRF4XX (pymavlink's x25crc; fastcrc's function when installed)."""
    if mavlink.mcrf4xx is not None:
        return mavlink.mcrf4xx(buf, 0xFFFF)
    return mavlink.x25crc(buf).crc


def _frame(mav, msg_id: int, crc_extra: int, payload: bytes) -> bytes:
    """An unsigned MAVLink 2 frame as pymavlink's MAVLink_message._pack makes it: trailing
    zero bytes of the payload stripped (one kept), header, CRC with crc_extra."""
    payload = payload.rstrip(b"\0") or payload[:1]
    frame = _HEADER.pack(mavlink.PROTOCOL_MARKER_V2, len(payload), 0, 0, mav.seq,
                         mav.srcSystem, mav.srcComponent, msg_id & 0xFFFF, msg_id >> 16) + payload
    return frame + _CRC.pack(_crc16(frame[1:] + bytes((crc_extra,))))


def _pack_unsigned(msg, mav, crc_extra: int, payload: bytes, force_mavlink1: bool = False):
    """pymavlink's MAVLink_message._pack for an unsigned MAVLink 2 frame (_frame): the same
    bytes at a third of the cost (no header object, no version string parsed per message)."""
    if force_mavlink1 or mav.signing.sign_outgoing:
        return mavlink.MAVLink_message._pack(msg, mav, crc_extra, payload, force_mavlink1)
    return _frame(mav, msg._header.msgId, crc_extra, payload)  # not msg.id: a field of some


class _Packer:
    """One message type's payload in one struct.pack: its fields in wire order, the
    defaults of its extension fields; only for types without numeric arrays (pymavlink's
    pack spreads those over several values; they go through pymavlink)."""

    def __init__(self, cls):
        params = inspect.signature(cls.__init__).parameters.values()
        self.defaults = {p.name: p.default for p in params if p.default is not p.empty}
        self.order = tuple(cls.ordered_fieldnames)
        self.n = len(self.order)
        self.struct = cls.unpacker
        self.msg_id = cls.id  # the class attribute (an instance may have a field "id")
        self.crc_extra = cls.crc_extra

    @staticmethod
    def of(name: str) -> _Packer | None:
        p = _PACKERS.get(name, False)
        if p is False:
            cls = getattr(mavlink, f"MAVLink_{name}_message", None)
            flat = cls is not None and \
                len(cls.unpacker.unpack(bytes(cls.unpacker.size))) == len(cls.ordered_fieldnames)
            p = _PACKERS[name] = _Packer(cls) if flat else None
        return p

    def payload(self, fields: dict[str, Any]) -> bytes | None:
        """The packed payload; None if the fields are not exactly the type's (pymavlink then
        says what is wrong). A value out of its field's range raises struct.error."""
        if len(fields) != self.n:
            fields = {**self.defaults, **fields}
            if len(fields) != self.n:
                return None
        try:
            values = [fields[k] for k in self.order]
        except KeyError:
            return None
        return self.struct.pack(*values)


_PACKERS: dict[str, _Packer | None] = {}


@dataclass(kw_only=True)
class LinkStats:
    datagrams_in: int = 0
    datagrams_out: int = 0
    messages_in: int = 0
    bad_data: int = 0  # datagrams or frames that did not parse (CRC, length, prefix, ...)
    unsigned_rejected: int = 0  # signing on: unsigned message refused
    bad_signature: int = 0  # signing on: signature does not match the key
    replayed: int = 0  # signing on: correct signature, timestamp not newer (replay, too old)
    send_errors: int = 0
    encode_errors: int = 0  # a message we could not pack (a field out of its type's range)
    handler_errors: int = 0  # exceptions while handling a message or a step (sim.server)


class _SigningMAVLink(mavlink.MAVLink):
    """pymavlink's MAVLink with a stricter signature check: the stream timestamp moves on
    only for correctly signed messages (pymavlink updates it before checking the hash, so
    one forged message with a huge timestamp would lock the real sender out), and replays
    are counted apart from wrong keys."""

    stats: LinkStats

    def check_signature(self, msgbuf, srcSystem, srcComponent) -> bool:
        s = self.signing
        link_id = msgbuf[-13]
        timestamp = int.from_bytes(bytes(msgbuf[-12:-6]), "little")
        digest = hashlib.sha256(s.secret_key + bytes(msgbuf[:-6])).digest()[:6]
        if digest != bytes(msgbuf[-6:]):
            self.stats.bad_signature += 1
            return False
        key = (link_id, srcSystem, srcComponent)
        last = s.stream_timestamps.get(key)
        if (last is not None and timestamp <= last) or \
                (last is None and timestamp + 6000 * 1000 < s.timestamp):  # > 1 min old
            self.stats.replayed += 1
            return False
        s.stream_timestamps[key] = timestamp
        s.timestamp = max(s.timestamp, timestamp)
        return True


class _Writer:
    """The file object pymavlink writes packed frames into."""

    def __init__(self, link: Link):
        self.link = link

    def write(self, buf: bytes) -> None:
        self.link._queue_out(bytes(buf))


class Link:
    """UDP socket + pymavlink encoder/decoder for one vehicle (system id `sysid`, comp 1)."""

    def __init__(self, *, sysid: int, host: str, out_addr: tuple[str, int],
                 tx: FaultyChannel, rx: FaultyChannel, signing_key: bytes | None = None,
                 signing_timestamp_min: int = 0,
                 streams: dict[tuple[int, int, int], int] | None = None,
                 sock: socket.socket | None = None):
        self.sysid = sysid
        self.out_addr = out_addr
        self.peer: tuple[str, int] | None = None
        self.tx, self.rx = tx, rx
        self.stats = LinkStats()
        self.silent = False  # a lost vehicle (sim.scenario): sends nothing, hears nothing
        self.connected = sock is not None  # a connected socket: no addresses
        if sock is None:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            sock.bind((host, 0))
        self.sock = sock
        self.sock.setblocking(False)
        self.mav = _SigningMAVLink(_Writer(self), srcSystem=sysid, srcComponent=1)
        self.mav.stats = self.stats
        self.mav.robust_parsing = True
        self.signed = signing_key is not None
        if signing_key is not None:
            s = self.mav.signing
            s.secret_key = signing_key
            s.sign_outgoing = True
            s.link_id = 0
            s.allow_unsigned_callback = None
            # the larger of the clock and the stored timestamp (sim.signing_state)
            s.timestamp = max(signing_timestamp(), signing_timestamp_min + 1)
            s.stream_timestamps.update(streams or {})
        self._now = time.monotonic()

    def signing_snapshot(self) -> tuple[int, dict[tuple[int, int, int], int]]:
        """(local signing timestamp, last timestamp of each stream) to store."""
        s = self.mav.signing
        return s.timestamp, dict(s.stream_timestamps)

    @property
    def address(self) -> tuple[str, int]:
        return self.sock.getsockname()

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()

    def unread(self) -> int:
        """[bytes, the kernel's accounting] sent on a connected in-memory socket and not yet
        read by the peer (SIOCOUTQ); 0 on UDP, whose peer's backlog is not known here."""
        if not self.connected:
            return 0
        return _INT.unpack(fcntl.ioctl(self.sock, termios.TIOCOUTQ, b"\0\0\0\0"))[0]

    # --- receive -----------------------------------------------------------------------
    def receive(self, now: float) -> Iterator[list[Any]]:
        """Drain the socket: for each datagram that is due now, the decoded, accepted
        messages in it. Read lazily, so a caller that stops (its time budget is spent)
        leaves the rest in the socket buffer, as a busy autopilot leaves its UART."""
        self._now = now
        for _ in range(MAX_BATCH):  # bounded: a flood must not starve the physics
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as e:  # e.g. ICMP port unreachable surfacing as ECONNREFUSED
                log.debug("sysid %d recv error %s", self.sysid, e)
                break
            self.stats.datagrams_in += 1
            if self.silent:
                continue
            for d, a in self.rx.push((data, addr), now):
                yield self._decode(d, a)
        for d, a in self.rx.pop_ready(now):
            yield self._decode(d, a)

    def _decode(self, data: bytes, addr: tuple[str, int]) -> list[Any]:
        mav = self.mav
        mav.buf, mav.buf_index = bytearray(), 0  # one datagram = one parse
        mav.expected_length = mavlink.HEADER_LEN_V1 + 2
        try:
            parsed = mav.parse_buffer(data) or []
        except Exception as e:  # noqa: BLE001 - hostile input must never stop a vehicle
            log.debug("sysid %d undecodable datagram: %s", self.sysid, e)
            self.stats.bad_data += 1
            return []
        out = []
        for m in parsed:
            kind = m.get_type()
            if kind == "BAD_DATA":
                reason = getattr(m, "reason", "")
                if reason == "Invalid signature":
                    raw = bytes(getattr(m, "data", b""))
                    if not (len(raw) > 2 and raw[0] == mavlink.PROTOCOL_MARKER_V2
                            and raw[2] & mavlink.MAVLINK_IFLAG_SIGNED):
                        self.stats.unsigned_rejected += 1  # signed ones: counted above
                else:
                    self.stats.bad_data += 1
                continue
            if kind == "UNKNOWN" or m.get_srcSystem() == self.sysid and m.get_srcComponent() == 1:
                continue  # unknown ids, or our own echo
            out.append(m)
        if out:
            self.peer = addr
            self.stats.messages_in += len(out)
        return out

    # --- send --------------------------------------------------------------------------
    def send(self, name: str, **fields: Any) -> None:
        """Send message `name` (e.g. "heartbeat") with pymavlink's field names."""
        if self.silent:
            return
        if self.signed:  # keep signing time with the wall clock (pymavlink only counts up),
            s = self.mav.signing  # or a ground station joining later rejects us as stale
            s.timestamp = max(s.timestamp, signing_timestamp())
        try:
            packer = None if self.signed else _Packer.of(name)
            payload = packer.payload(fields) if packer is not None else None
            if payload is None:  # signed, numeric arrays, or fields pymavlink must judge
                msg = getattr(self.mav, name + "_encode")(**fields)
                if not self.signed:
                    msg._pack = partial(_pack_unsigned, msg)
                self.mav.send(msg)
                return
            mav = self.mav  # what MAVLink.send does with the frame it packs
            buf = _frame(mav, packer.msg_id, packer.crc_extra, payload)
            self._queue_out(buf)
            mav.seq = (mav.seq + 1) % 256
            mav.total_packets_sent += 1
            mav.total_bytes_sent += len(buf)
        except (struct.error, OverflowError, ValueError, TypeError) as e:
            self.stats.encode_errors += 1  # never let one bad field stop the vehicle
            if self.stats.encode_errors <= 10 or self.stats.encode_errors % 1000 == 0:
                log.warning("sysid %d: cannot encode %s (%s; %d so far)", self.sysid, name, e,
                            self.stats.encode_errors)

    def _queue_out(self, buf: bytes) -> None:
        for d in self.tx.push(buf, self._now):
            self._sendto(d)

    def flush(self, now: float) -> None:
        """Release delayed outgoing datagrams that are due."""
        self._now = now
        for d in self.tx.pop_ready(now):
            self._sendto(d)

    def _sendto(self, buf: bytes) -> None:
        if self.connected:
            try:
                self.sock.send(buf)
                self.stats.datagrams_out += 1
            except OSError as e:  # a full in-memory channel drops, as a full UDP buffer
                self.stats.send_errors += 1
                log.debug("sysid %d send failed: %s", self.sysid, e)
            return
        targets = [self.out_addr]
        if self.peer is not None and self.peer != self.out_addr:
            targets.append(self.peer)
        for t in targets:
            try:
                self.sock.sendto(buf, t)
                self.stats.datagrams_out += 1
            except OSError as e:
                self.stats.send_errors += 1
                log.debug("sysid %d send to %s failed: %s", self.sysid, t, e)
