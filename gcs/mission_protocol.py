"""The MAVLink mission protocol, ground-station side: upload, download and clear as one state
machine per the mavlink.io mission protocol (services/mission.md), for missions, fences and
rally points alike.

Upload (the vehicle drives it): MISSION_COUNT -> the vehicle requests each item
(MISSION_REQUEST_INT, or the deprecated MISSION_REQUEST, both answered with MISSION_ITEM_INT)
-> the vehicle's MISSION_ACK. We re-send only what the spec has the ground side re-send:
MISSION_COUNT while no request has come, and one item per (re-)request received; never items
on a timer of our own (a strict vehicle such as MAVSDK's resets its re-request timer on every
item it receives, so streamed repeats would silence it).
Download (we drive it): MISSION_REQUEST_LIST -> MISSION_COUNT -> one MISSION_REQUEST_INT at a
time, re-sent when its item is overdue (vehicles that answer strictly in order ignore requests
beyond the next), or for a dialect that answers any request (ArduPilot) up to
`Dialect.download_window` at once, falling back to one at a time if that stalls -> we send
the final ACK. Clear: MISSION_CLEAR_ALL -> ACK.
A transfer gives up after `Timeouts.no_progress` seconds without progress (default 10 s, for
lossy radio links; `--transfer-timeout`). Every upload is followed by a download and an
item-by-item comparison (`upload_verified`); only the documented rounding is tolerated.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from gcs.link import VehicleLink
from gcs.mission_items import (
    Difference,
    MissionError,
    MissionItem,
    MissionResult,
    compare_items,
    result_of,
)
from missions.mavlink import MissionType

__all__ = ["Difference", "MissionClient", "MissionError", "MissionItem", "MissionResult",
           "Timeouts", "TransferStats", "UploadOutcome", "compare_items", "upload_all"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, kw_only=True)
class Timeouts:
    """Re-send timers (capped at the spec's defaults) and when to give up."""

    timeout: float = 1.5  # [s] most we wait for a reply to COUNT / REQUEST_LIST / CLEAR_ALL
    item_timeout: float = 0.25  # [s] most we wait for a requested item in a download
    no_progress: float = 10.0  # [s] a transfer without progress for this long fails
    silence: float = 3.0  # [s] a vehicle that requests nothing for this long mid-upload gave
    # up (vehicles re-request every 0.25-2 s: one that waits 2 s is not cut short)
    item_requests: int = 20  # download: requests for one item before starting over
    restarts: int = 10  # times a transfer starts over before it fails


@dataclass(kw_only=True)
class TransferStats:
    sent: int = 0  # messages we sent
    resends: int = 0  # of which re-sends after a timeout
    duration: float = 0.0  # [s] wall clock


WINDOW_TRIES = 4  # a windowed download falls back to one request at a time once an item
# was asked for this often in vain (a vehicle that answers only in order ignores the rest)


class _RoundTrip:
    """Measured round-trip time, so a re-send goes out as soon as a reply is overdue, never
    later than the spec's timeout. The median of recent samples is used: a reply that was
    really the vehicle's own re-request (after its timeout) would otherwise inflate it. Only
    exchanges we did not repeat are measured (Karn's rule). The samples live on the link, so
    every transfer with a vehicle profits from the earlier ones."""

    FLOOR = 0.05  # [s] never re-send faster than this (a re-request that overtakes a slow
    # answer, or arrives late itself, confuses strict vehicles)
    FACTOR = 4.0  # re-send after this many median round trips
    INITIAL = 0.5  # [s] first re-send before anything was measured
    KEEP = 9

    def __init__(self, samples: list[float]):
        self.samples = samples

    def sample(self, rtt: float) -> None:
        self.samples.append(rtt)
        del self.samples[: -self.KEEP]

    def rto(self, cap: float) -> float:
        if not self.samples:
            return min(cap, self.INITIAL)
        return min(cap, max(self.FLOOR, self.FACTOR * float(np.median(self.samples))))


class _Progress:
    """How far a transfer got over all its attempts (highest seq), and when it last grew."""

    def __init__(self) -> None:
        self.best, self.at = -1, time.monotonic()

    def reached(self, seq: int) -> None:
        if seq > self.best:
            self.best, self.at = seq, time.monotonic()


class MissionClient:
    """The mission protocol with one vehicle over its link (not thread-safe: one thread per
    vehicle). Raises MissionError naming the vehicle, the operation, the result by name and
    the option that helps."""

    def __init__(self, link: VehicleLink, timeouts: Timeouts | None = None):
        self.link = link
        self.timeouts = timeouts or Timeouts()
        self.stats = TransferStats()
        self.rtt = _RoundTrip(link.rtt_samples)
        self.rerequest_gaps = link.rerequest_gaps  # [s] from our item to its asking again
        self._cancelled = threading.Event()

    def cancel(self) -> None:
        """Stop the transfer in progress (from another thread) within about 50 ms: it raises
        MissionError(CANCELLED). A vehicle replaces its mission only when a transfer
        completes, so it keeps the previous one."""
        self._cancelled.set()

    @property
    def vehicle(self) -> str:
        return self.link.name

    def _send(self, message: str, *, resend: bool = False, **fields) -> float:
        self.stats.sent += 1
        self.stats.resends += resend
        self.link.send(message, **fields)
        return time.monotonic()

    def _recv(self, until: float, types: set[str], mission_type: int):
        """The next message of one of `types` for this mission type and for us, or None once
        the monotonic clock passes `until`."""
        while True:
            if self._cancelled.is_set():
                raise MissionError(MissionResult.CANCELLED, "transfer", self.vehicle)
            left = until - time.monotonic()
            m = self.link.recv(max(0.0, min(left, 0.05)))
            if m is None:
                if left <= 0.05:
                    return None
                continue
            if m.get_type() in types and getattr(m, "mission_type", 0) == mission_type:
                tgt = getattr(m, "target_system", 0)  # another ground station's: not ours
                if tgt in (0, self.link.mav.srcSystem):
                    return m

    def _timeout(self, operation: str, progress: _Progress, *,
                 item: int | None = None) -> MissionError | None:
        """The error to raise if the transfer made no progress for too long, else None."""
        if time.monotonic() - progress.at <= self.timeouts.no_progress:
            return None
        return MissionError(
            MissionResult.TIMEOUT, operation, self.vehicle, item=item,
            detail=f"no progress for {self.timeouts.no_progress:g} s (--transfer-timeout)")

    # --- upload ----------------------------------------------------------------------------
    def upload(self, items: list[MissionItem], mission_type: int = MissionType.MISSION) -> None:
        """Send `items` (renumbered 0..n-1). Raises MissionError; `ack_missing` is set when
        every item went out but the vehicle's final ACK never arrived (the mission may be
        complete: `upload_verified` then checks by download).

        A vehicle that stops requesting mid-transfer for `Timeouts.silence` has given up
        (MAVSDK's does after 5 unanswered re-requests): the transfer starts again with a new
        MISSION_COUNT, as long as some attempt still progresses within `no_progress`."""
        items = [replace(it, seq=k, mission_type=mission_type) for k, it in enumerate(items)]
        n = len(items)
        t0 = time.monotonic()
        to = self.timeouts
        wanted = {"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}
        progress = _Progress()  # highest seq requested in this attempt
        restarts = 0
        highest = -1  # highest seq requested in this attempt (-1: no request yet)
        sent_last = n == 0
        count_at = heard = self._send("MISSION_COUNT", count=n, mission_type=mission_type)
        repeated = False
        answered = 0.0  # when we last sent an item
        packets: dict[int, int] = {}  # item seq -> MAVLink sequence number of its last request
        try:
            while True:
                if highest < 0:  # nothing requested yet: MISSION_COUNT may have been lost
                    until = count_at + self.rtt.rto(to.timeout)
                elif sent_last and self.rerequest_gaps:  # its re-request of the last item
                    until = answered + self._ack_wait()  # would have come by now: ACK lost
                else:  # the vehicle drives: we only answer its requests (the last one too:
                    until = heard + to.silence  # a download now would cross its re-request)
                m = self._recv(min(until, progress.at + to.no_progress + 0.001), wanted,
                               mission_type)
                if m is None:
                    if err := self._timeout("upload", progress, item=max(progress.best, 0)):
                        raise err
                    if sent_last and n:  # the final ACK was lost, or never sent: verify
                        raise MissionError(
                            MissionResult.TIMEOUT, "upload", self.vehicle, item=n - 1,
                            ack_missing=True, detail="all items sent but no final ACK")
                    if time.monotonic() < until:
                        continue
                    if highest >= 0:  # the vehicle gave up: a new attempt
                        restarts += 1
                        if restarts > to.restarts:
                            raise MissionError(
                                MissionResult.TIMEOUT, "upload", self.vehicle, item=highest,
                                detail=f"the vehicle gave the transfer up {restarts} times:"
                                       " the link loses too much")
                        log.debug("%s: no request for %g s after item %d: starting the upload"
                                  " again", self.vehicle, to.silence, highest)
                        progress = _Progress()
                    count_at = heard = self._send("MISSION_COUNT", resend=True, count=n,
                                                  mission_type=mission_type)
                    highest, repeated = -1, True
                    continue
                if m.get_type() == "MISSION_ACK":
                    res = result_of(m.type)
                    if res == MissionResult.ACCEPTED:
                        if sent_last:
                            return
                        continue  # a stale ACK from an earlier transfer
                    if res == MissionResult.INVALID_SEQUENCE:
                        log.debug("%s: INVALID_SEQUENCE during upload (non-fatal)", self.vehicle)
                        continue
                    raise MissionError(res, "upload", self.vehicle,
                                       item=highest if highest >= 0 else None)
                seq = m.seq
                if not 0 <= seq < n:
                    log.debug("%s: ignoring request for item %d of %d", self.vehicle, seq, n)
                    continue
                heard = time.monotonic()
                # the same packet twice (a link that duplicates datagrams) is no re-request:
                # its gap (~0) would make a lost final ACK look due at once (`_ack_wait`)
                duplicate = packets.get(seq) == m.get_seq()
                packets[seq] = m.get_seq()
                if highest < 0 and not repeated:
                    self.rtt.sample(heard - count_at)
                elif 0 <= seq <= highest and answered and not duplicate:  # a re-request: the
                    self.rerequest_gaps.append(heard - answered)  # vehicle's timer
                    del self.rerequest_gaps[:-_RoundTrip.KEEP]
                progress.reached(seq)
                answered = self._send("MISSION_ITEM_INT", resend=seq <= highest,
                                      **items[seq].fields())
                highest = max(highest, seq)
                sent_last = sent_last or seq == n - 1
        finally:
            self.stats.duration += time.monotonic() - t0

    def _ack_wait(self) -> float:
        """[s] How long after sending the last item a missing final ACK means the ACK was
        lost: three of the vehicle's re-request periods (the median seen in this and earlier
        uploads: had the item been lost, a re-request would have come), at most `silence`.
        A wrong guess costs nothing: `upload_verified` then finds the old mission and uploads
        again."""
        return min(self.timeouts.silence,
                   max(self.rtt.rto(self.timeouts.timeout),
                       3 * float(np.median(self.rerequest_gaps))))

    # --- download --------------------------------------------------------------------------
    def _exchange(self, message: str, fields: dict, replies: set[str], cap: float,
                  mission_type: int, accept, *, progress: _Progress,
                  item: int | None = None):
        """Send `message`, re-sent whenever its reply is overdue, until `accept(reply)` gives
        a value (returned). A MISSION_ACK other than ACCEPTED/INVALID_SEQUENCE raises, and so
        does no progress for too long."""
        sent_at = self._send(message, **fields)
        repeated = False
        while True:
            m = self._recv(sent_at + self.rtt.rto(cap), replies | {"MISSION_ACK"}, mission_type)
            if m is None:
                if err := self._timeout("download", progress, item=item):
                    raise err
                sent_at, repeated = self._send(message, resend=True, **fields), True
                continue
            if m.get_type() == "MISSION_ACK":
                res = result_of(m.type)
                if res in (MissionResult.ACCEPTED, MissionResult.INVALID_SEQUENCE):
                    continue  # stale, from an earlier transfer
                raise MissionError(res, "download", self.vehicle, item=item)
            value = accept(m)
            if value is not None:
                if not repeated:
                    self.rtt.sample(time.monotonic() - sent_at)
                return value

    def download(self, mission_type: int = MissionType.MISSION) -> list[MissionItem]:
        """Read the vehicle's list, one request outstanding at a time. A strict vehicle
        (MAVSDK's) that gets a late copy of an old request goes back to that item and then
        ignores requests beyond its next one: so when a request times out after an earlier
        item came in, we ask for the item after that one. An item asked for
        `Timeouts.item_requests` times without an answer starts the download over."""
        t0 = time.monotonic()
        progress = _Progress()  # the highest item read in this attempt
        try:
            for _ in range(self.timeouts.restarts + 1):
                count = self._exchange(
                    "MISSION_REQUEST_LIST", {"mission_type": mission_type}, {"MISSION_COUNT"},
                    self.timeouts.timeout, mission_type, lambda m: int(m.count),
                    progress=progress)
                if (items := self._read_items(count, mission_type, progress)) is not None:
                    self._send("MISSION_ACK", type=MissionResult.ACCEPTED,
                               mission_type=mission_type)
                    return items
                log.debug("%s: an item unanswered %d times: starting the download again",
                          self.vehicle, self.timeouts.item_requests)
                progress = _Progress()
            raise MissionError(MissionResult.TIMEOUT, "download", self.vehicle,
                               detail=f"started over {self.timeouts.restarts} times: the"
                                      " link loses too much")
        finally:
            self.stats.duration += time.monotonic() - t0

    def _read_items(self, count: int, mission_type: int,
                    progress: _Progress) -> list[MissionItem] | None:
        """Items 0..count-1 in one download attempt (None: start over): with several requests
        outstanding where the dialect allows it, else (or once that stalls) one at a time."""
        window = self.link.dialect.download_window
        got: list[MissionItem] | None = []
        if window > 1 and not self.link.in_order_only:
            got = self._read_window(count, mission_type, progress, window)
            if got is None or len(got) < count:
                log.debug("%s: the windowed download stalled: one request at a time from now"
                          " on", self.vehicle)
                self.link.in_order_only = True
        return None if got is None else self._read_in_order(count, mission_type, progress, got)

    def _next_item(self, until: float, mission_type: int, progress: _Progress, item: int):
        """The next MISSION_ITEM(_INT) before `until`, or None (time is up, or a stale ACK
        from an earlier transfer came). Any other ACK raises, and so does no progress for too
        long."""
        m = self._recv(until, {"MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"}, mission_type)
        if m is None:
            if err := self._timeout("download", progress, item=item):
                raise err
            return None
        if m.get_type() == "MISSION_ACK":
            res = result_of(m.type)
            if res not in (MissionResult.ACCEPTED, MissionResult.INVALID_SEQUENCE):
                raise MissionError(res, "download", self.vehicle, item=item)
            return None
        return m

    def _read_window(self, count: int, mission_type: int, progress: _Progress,
                     window: int) -> list[MissionItem] | None:
        """Items 0..count-1 read with up to `window` requests outstanding, each re-sent when
        overdue. A vehicle that never answered out of order (it may answer only in order)
        and left an item unanswered WINDOW_TRIES times gets the run read so far returned, to
        go on one request at a time; any other item unanswered `item_requests` times: None
        (start over; the caller goes on one request at a time, for a vehicle that answers in
        order but went back to an item whose answer we lost)."""
        rto = self.rtt.rto(self.timeouts.item_timeout)
        held: dict[int, MissionItem] = {}
        asked: dict[int, tuple[float, int]] = {}  # seq not yet held -> (last sent, times)
        first = 0  # the lowest seq not held
        any_order = False  # an item came while an earlier one was missing
        while first < count:
            now = time.monotonic()
            for k in range(first, min(count, first + window)):
                if k in held:
                    continue
                at, times = asked.get(k, (0.0, 0))
                if times and now < at + rto:
                    continue
                if any_order and times >= self.timeouts.item_requests:
                    return None
                if not any_order and times >= WINDOW_TRIES:
                    return [held[j] for j in range(first)]
                asked[k] = (self._send("MISSION_REQUEST_INT", resend=times > 0, seq=k,
                                       mission_type=mission_type), times + 1)
            due = min(at for at, _ in asked.values()) + rto
            if (m := self._next_item(due, mission_type, progress, first)) is None:
                continue
            k = m.seq
            if first <= k < count and k not in held:
                any_order = any_order or k > first
                held[k] = MissionItem.from_message(m)
                at, times = asked.pop(k, (0.0, 0))
                if times == 1:
                    self.rtt.sample(time.monotonic() - at)
                while first in held:
                    progress.reached(first)
                    first += 1
        return [held[j] for j in range(count)]

    def _read_in_order(self, count: int, mission_type: int, progress: _Progress,
                       got: list[MissionItem]) -> list[MissionItem] | None:
        """Items len(got)..count-1, one request outstanding at a time."""
        to = self.timeouts
        behind = None  # an item before the one wanted, seen while waiting for it
        sends, repeated, sent_at = 0, False, 0.0
        while len(got) < count:
            k = len(got)
            if sends == 0 or time.monotonic() >= sent_at + self.rtt.rto(to.item_timeout):
                if sends >= to.item_requests:
                    return None
                if sends and behind is not None:  # the vehicle went back: walk on from there
                    del got[behind + 1:]
                    k, behind = behind + 1, None
                sent_at = self._send("MISSION_REQUEST_INT", resend=sends > 0, seq=k,
                                     mission_type=mission_type)
                repeated, sends = sends > 0, sends + 1
            m = self._next_item(sent_at + self.rtt.rto(to.item_timeout), mission_type,
                                progress, k)
            if m is None:
                continue
            if m.seq < k:
                behind = m.seq
            elif m.seq == k:
                got.append(MissionItem.from_message(m))
                if not repeated:
                    self.rtt.sample(time.monotonic() - sent_at)
                progress.reached(k)
                behind, sends = None, 0
        return got

    # --- clear -----------------------------------------------------------------------------
    def clear(self, mission_type: int = MissionType.MISSION) -> None:
        """MISSION_CLEAR_ALL, re-sent until the vehicle's ACK."""
        t0 = time.monotonic()
        try:
            progress = _Progress()
            sent_at = self._send("MISSION_CLEAR_ALL", mission_type=mission_type)
            while (m := self._recv(sent_at + self.rtt.rto(self.timeouts.timeout),
                                   {"MISSION_ACK"}, mission_type)) is None:
                if err := self._timeout("clear", progress):
                    raise err
                sent_at = self._send("MISSION_CLEAR_ALL", resend=True, mission_type=mission_type)
            if (res := result_of(m.type)) != MissionResult.ACCEPTED:
                raise MissionError(res, "clear", self.vehicle)
        finally:
            self.stats.duration += time.monotonic() - t0

    # --- upload, then prove it -------------------------------------------------------------
    def upload_verified(
        self, items: list[MissionItem], mission_type: int = MissionType.MISSION
    ) -> list[MissionItem]:
        """Upload, download and compare item by item (`items` as the vehicle's dialect stores
        them: see gcs.dialect). Returns the downloaded items; raises
        MissionError(MISMATCH, "verify", ...) if they differ beyond the rounding."""
        for attempt in range(self.timeouts.restarts + 1):
            try:
                self.upload(items, mission_type)
                unconfirmed = False
            except MissionError as e:
                if not e.ack_missing or attempt == self.timeouts.restarts:
                    raise
                log.info("%s: the final MISSION_ACK never arrived; checking by download",
                         self.vehicle)
                unconfirmed = True
            got = self.download(mission_type)
            diffs = self._differences(items, got, mission_type)
            if not (unconfirmed and diffs):
                break
            log.info("%s: the vehicle still has its old mission (our last item was lost, not"
                     " its ACK): uploading again", self.vehicle)
        if diffs:
            more = f" (+{len(diffs) - 3} more)" if len(diffs) > 3 else ""
            raise MissionError(MissionResult.MISMATCH, "verify", self.vehicle, item=diffs[0].seq,
                               detail="; ".join(map(str, diffs[:3])) + more)
        return got

    def _differences(self, items: list[MissionItem], got: list[MissionItem],
                     mission_type: int) -> list[Difference]:
        home = self.link.dialect.home_item and mission_type == MissionType.MISSION
        if any(it.float_position for it in got[1 if home else 0:]):
            log.warning("%s: the vehicle answered with float MISSION_ITEM: positions verified"
                        " only to float32 precision (~0.4 m)", self.vehicle)
        sent = [replace(it, seq=k, mission_type=mission_type) for k, it in enumerate(items)]
        return compare_items(sent, got, home_item=home)


@dataclass(kw_only=True)
class UploadOutcome:
    vehicle: str
    ok: bool
    error: MissionError | None = None
    items: int = 0
    stats: TransferStats | None = None
    finished: float = 0.0  # [s, time.monotonic()] the mission verified, or failed
    then: object = None  # what upload_all's `then` returned for this vehicle (ok only)


def upload_all(
    clients: list[MissionClient], missions: list[list[MissionItem]],
    then: Callable[[int, MissionClient], object] | None = None,
) -> list[UploadOutcome]:
    """Upload and verify every mission concurrently (one thread per vehicle); one vehicle's
    failure does not stop the others. `then(i, client)`, if given, runs in vehicle i's thread
    as soon as its own mission is verified (not when it failed), without waiting for the
    others' (e.g. its fence); its value is the outcome's `then`."""

    def one(i: int, client: MissionClient, items: list[MissionItem]) -> UploadOutcome:
        try:
            client.upload_verified(items)
        except MissionError as e:
            return UploadOutcome(vehicle=client.vehicle, ok=False, error=e, items=len(items),
                                 stats=client.stats, finished=time.monotonic())
        out = UploadOutcome(vehicle=client.vehicle, ok=True, items=len(items),
                            stats=client.stats, finished=time.monotonic())
        if then is not None:
            out.then = then(i, client)
        return out

    if not clients:
        return []
    with ThreadPoolExecutor(max_workers=len(clients)) as pool:
        return list(pool.map(one, range(len(clients)), clients, missions))
