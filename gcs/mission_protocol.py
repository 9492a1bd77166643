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
beyond the next) -> we send the final ACK. Clear: MISSION_CLEAR_ALL -> ACK.
A transfer gives up after `Timeouts.no_progress` seconds without progress (default 10 s, for
lossy radio links; `--transfer-timeout`). Every upload is followed by a download and an
item-by-item comparison (`upload_verified`); only the documented rounding is tolerated.
"""

from __future__ import annotations

import logging
import time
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


@dataclass(kw_only=True)
class TransferStats:
    sent: int = 0  # messages we sent
    resends: int = 0  # of which re-sends after a timeout
    duration: float = 0.0  # [s] wall clock


class _RoundTrip:
    """Measured round-trip time, so a re-send goes out as soon as a reply is overdue, never
    later than the spec's timeout. The median of recent samples is used: a reply that was
    really the vehicle's own re-request (after its timeout) would otherwise inflate it. Only
    exchanges we did not repeat are measured (Karn's rule). The samples live on the link, so
    every transfer with a vehicle profits from the earlier ones."""

    FLOOR = 0.03  # [s] never re-send faster than this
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


class MissionClient:
    """The mission protocol with one vehicle over its link (not thread-safe: one thread per
    vehicle). Raises MissionError naming the vehicle, the operation, the result by name and
    the option that helps."""

    def __init__(self, link: VehicleLink, timeouts: Timeouts | None = None):
        self.link = link
        self.timeouts = timeouts or Timeouts()
        self.stats = TransferStats()
        self.rtt = _RoundTrip(link.rtt_samples)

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
            m = self.link.recv(max(0.0, until - time.monotonic()))
            if m is None:
                return None
            if m.get_type() in types and getattr(m, "mission_type", 0) == mission_type:
                tgt = getattr(m, "target_system", 0)  # another ground station's: not ours
                if tgt in (0, self.link.mav.srcSystem):
                    return m

    def _timeout(self, operation: str, since: float, *, item: int | None = None,
                 what: str = "", ack_missing: bool = False) -> MissionError | None:
        """The error to raise if nothing progressed since `since`, else None."""
        if time.monotonic() - since <= self.timeouts.no_progress:
            return None
        return MissionError(
            MissionResult.TIMEOUT, operation, self.vehicle, item=item, ack_missing=ack_missing,
            detail=f"no progress for {self.timeouts.no_progress:g} s (--transfer-timeout){what}")

    # --- upload ----------------------------------------------------------------------------
    def upload(self, items: list[MissionItem], mission_type: int = MissionType.MISSION) -> None:
        """Send `items` (renumbered 0..n-1). Raises MissionError; `ack_missing` is set when
        every item went out but the vehicle's final ACK never arrived (the mission may be
        complete: `upload_verified` then checks by download)."""
        items = [replace(it, seq=k, mission_type=mission_type) for k, it in enumerate(items)]
        n = len(items)
        t0 = time.monotonic()
        highest = -1  # highest seq requested so far (-1: no request yet)
        sent_last = n == 0
        wanted = {"MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"}
        count_at = self._send("MISSION_COUNT", count=n, mission_type=mission_type)
        progress = heard = count_at
        repeated = False
        try:
            while True:
                if highest < 0:  # nothing requested yet: MISSION_COUNT may have been lost
                    until = count_at + self.rtt.rto(self.timeouts.timeout)
                elif sent_last:  # a vehicle missing the last item re-requests it soon
                    until = heard + 2 * self.timeouts.timeout
                else:  # the vehicle drives: we only answer
                    until = progress + self.timeouts.no_progress + 0.01
                m = self._recv(until, wanted, mission_type)
                if m is None:
                    if sent_last and n:  # the final ACK was lost, or never sent: verify
                        raise MissionError(
                            MissionResult.TIMEOUT, "upload", self.vehicle, item=n - 1,
                            ack_missing=True, detail="all items sent but no final ACK")
                    err = self._timeout("upload", progress, item=highest if highest >= 0 else None)
                    if err:
                        raise err
                    if highest < 0:
                        count_at = self._send("MISSION_COUNT", resend=True, count=n,
                                              mission_type=mission_type)
                        repeated = True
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
                heard = time.monotonic()
                seq = m.seq
                if not 0 <= seq < n:
                    log.debug("%s: ignoring request for item %d of %d", self.vehicle, seq, n)
                    continue
                if seq > highest:
                    if highest < 0 and not repeated:
                        self.rtt.sample(time.monotonic() - count_at)
                    highest, progress = seq, time.monotonic()
                self._send("MISSION_ITEM_INT", resend=seq < highest, **items[seq].fields())
                sent_last = sent_last or seq == n - 1
        finally:
            self.stats.duration += time.monotonic() - t0

    # --- download --------------------------------------------------------------------------
    def _exchange(self, operation: str, message: str, fields: dict, replies: set[str],
                  cap: float, mission_type: int, accept, *, item: int | None = None):
        """Send `message` and re-send it whenever its reply is overdue until `accept(m)`
        returns a value for a reply; a MISSION_ACK other than ACCEPTED/INVALID_SEQUENCE
        raises. Gives up after the no-progress time."""
        start = sent_at = self._send(message, **fields)
        repeated = False
        while True:
            m = self._recv(sent_at + self.rtt.rto(cap), replies | {"MISSION_ACK"}, mission_type)
            if m is None:
                if err := self._timeout(operation, start, item=item):
                    raise err
                sent_at, repeated = self._send(message, resend=True, **fields), True
                continue
            if m.get_type() == "MISSION_ACK":
                res = result_of(m.type)
                if res in (MissionResult.ACCEPTED, MissionResult.INVALID_SEQUENCE):
                    continue  # stale, from an earlier transfer
                raise MissionError(res, operation, self.vehicle, item=item)
            value = accept(m)
            if value is not None:
                if not repeated:
                    self.rtt.sample(time.monotonic() - sent_at)
                return value

    def download(self, mission_type: int = MissionType.MISSION) -> list[MissionItem]:
        """Read the vehicle's list, one request outstanding at a time."""
        t0 = time.monotonic()
        to = self.timeouts
        try:
            count = self._exchange(
                "download", "MISSION_REQUEST_LIST", {"mission_type": mission_type},
                {"MISSION_COUNT"}, to.timeout, mission_type, lambda m: int(m.count))
            got = []
            for k in range(count):
                got.append(self._exchange(
                    "download", "MISSION_REQUEST_INT", {"seq": k, "mission_type": mission_type},
                    {"MISSION_ITEM_INT", "MISSION_ITEM"}, to.item_timeout, mission_type,
                    lambda m, k=k: MissionItem.from_message(m) if m.seq == k else None,
                    item=k))
            self._send("MISSION_ACK", type=MissionResult.ACCEPTED, mission_type=mission_type)
            return got
        finally:
            self.stats.duration += time.monotonic() - t0

    # --- clear -----------------------------------------------------------------------------
    def clear(self, mission_type: int = MissionType.MISSION) -> None:
        """MISSION_CLEAR_ALL, re-sent until the vehicle's ACK."""
        t0 = time.monotonic()
        try:
            start = sent_at = self._send("MISSION_CLEAR_ALL", mission_type=mission_type)
            while (m := self._recv(sent_at + self.rtt.rto(self.timeouts.timeout),
                                   {"MISSION_ACK"}, mission_type)) is None:
                if err := self._timeout("clear", start):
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
        try:
            self.upload(items, mission_type)
        except MissionError as e:
            if not e.ack_missing:
                raise
            log.warning("%s: the final MISSION_ACK never arrived; checking by download",
                        self.vehicle)
        got = self.download(mission_type)
        home = self.link.dialect.home_item and mission_type == MissionType.MISSION
        if any(it.float_position for it in got[1 if home else 0:]):
            log.warning("%s: the vehicle answered with float MISSION_ITEM: positions verified"
                        " only to float32 precision (~0.4 m)", self.vehicle)
        sent = [replace(it, seq=k, mission_type=mission_type) for k, it in enumerate(items)]
        diffs = compare_items(sent, got, home_item=home)
        if diffs:
            more = f" (+{len(diffs) - 3} more)" if len(diffs) > 3 else ""
            raise MissionError(MissionResult.MISMATCH, "verify", self.vehicle, item=diffs[0].seq,
                               detail="; ".join(map(str, diffs[:3])) + more)
        return got


@dataclass(kw_only=True)
class UploadOutcome:
    vehicle: str
    ok: bool
    error: MissionError | None = None
    items: int = 0
    stats: TransferStats | None = None


def upload_all(
    clients: list[MissionClient], missions: list[list[MissionItem]]
) -> list[UploadOutcome]:
    """Upload and verify every mission concurrently (one thread per vehicle); one vehicle's
    failure does not stop the others."""

    def one(client: MissionClient, items: list[MissionItem]) -> UploadOutcome:
        try:
            client.upload_verified(items)
            return UploadOutcome(vehicle=client.vehicle, ok=True, items=len(items),
                                 stats=client.stats)
        except MissionError as e:
            return UploadOutcome(vehicle=client.vehicle, ok=False, error=e, items=len(items),
                                 stats=client.stats)

    if not clients:
        return []
    with ThreadPoolExecutor(max_workers=len(clients)) as pool:
        return list(pool.map(one, clients, missions))
