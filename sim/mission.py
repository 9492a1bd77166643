"""The MAVLink mission protocol, vehicle side: upload, download, clear, for the mission, fence
and rally lists (mavlink.io "Mission Protocol", with ArduPilot's choices where the spec leaves
room).

Upload: MISSION_COUNT -> we send MISSION_REQUEST_INT(0..n-1) -> MISSION_ITEM_INT (or the float
MISSION_ITEM) -> MISSION_ACK. A lost request is repeated on a timer that adapts to the
link (as TCP's retransmission timer: REREQUEST_RTT_FACTOR x the smoothed time from a request to
its item, between REREQUEST_MIN and REREQUEST_INTERVAL); a stale or duplicate
item is answered with a request only if none was sent in the last STALE_ANSWER_GAP, so a
duplicating link does not multiply the traffic. The new list
replaces the old one only when the last item arrived and every item was valid, so a failed
or abandoned upload leaves the previous mission intact. Mission item 0 is home (ArduPilot):
it is stored as uploaded but a download returns the vehicle's current home in its place; an
empty mission downloads as count 1.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from missions.mavlink import BadItem, MissionItem, xy_scale

from . import limits
from .executor import MISSION_COMMANDS
from .protocol import POSITION_FRAMES, Cmd, Frame, MissionResult, MissionType

log = logging.getLogger(__name__)

CAPACITY = 10_000  # [items] per mission type, including item 0 (home)
REREQUEST_INTERVAL = 0.25  # [s wall] re-send MISSION_REQUEST_INT at the latest after this long
# without the awaited item (the spec's per-item timeout, 250 ms) ...
REREQUEST_MIN = 0.05  # [s wall] ... and at the earliest after this long (a fast link) ...
REREQUEST_RTT_FACTOR = 3.0  # ... with this many smoothed round trips in between
RTT_GAIN = 0.125  # weight of a new round-trip sample in the smoothed round trip (TCP's 1/8)
STALE_ANSWER_GAP = 0.2  # [s wall] a stale item is answered with a request only this long
# after the last request: duplicates (which come at once) never are, so they cannot multiply
IDLE_CANCEL = 8.0  # [s wall] an upload with no item for this long is cancelled (ArduPilot's
# default; `sim serve --idle-cancel`)

# navigation items with a position (checked against home); RTL and NAV_DELAY have none
NAV_COMMANDS = {Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_UNLIM, Cmd.NAV_LOITER_TIME, Cmd.NAV_LAND,
                Cmd.NAV_TAKEOFF, Cmd.NAV_SPLINE_WAYPOINT, Cmd.NAV_LOITER_TURNS}
POSITIONED_DO = {Cmd.DO_SET_ROI_LOCATION, Cmd.DO_SET_ROI, Cmd.DO_SET_HOME, Cmd.DO_LAND_START}
FENCE_COMMANDS = {5000, 5001, 5002, 5003, 5004}
RALLY_COMMANDS = {5100}
NAV_FRAMES = POSITION_FRAMES
DO_FRAMES = {Frame.MISSION, *POSITION_FRAMES}  # position-less items: any common frame


def item_from_message(msg: Any) -> MissionItem | MissionResult:
    """MISSION_ITEM_INT or MISSION_ITEM -> MissionItem (the core's conversion), or the result
    code that rejects it."""
    try:
        return MissionItem.from_message(msg)
    except BadItem as e:
        return e.result


_P1, _P2, _P3 = MissionResult.INVALID_PARAM1, MissionResult.INVALID_PARAM2, \
    MissionResult.INVALID_PARAM3
_hold = (lambda it: limits.hold_time(it.param1, "param1"), _P1)
PARAM_CHECKS = {  # per command: (check raising limits.Refused, the result that says so)
    Cmd.NAV_WAYPOINT: [_hold], Cmd.NAV_SPLINE_WAYPOINT: [_hold], Cmd.NAV_LOITER_TIME: [_hold],
    Cmd.NAV_DELAY: [_hold], Cmd.CONDITION_DELAY: [_hold],
    Cmd.NAV_LOITER_TURNS: [(lambda it: limits.whole(it.param1, "turns", 0, 255), _P1),
                           (lambda it: limits.in_range(it.param3, "radius", -255, 255), _P3)],
    Cmd.CONDITION_DISTANCE: [(lambda it: limits.in_range(it.param1, "distance", 0,
                                                         limits.MAX_RANGE), _P1)],
    Cmd.CONDITION_YAW: [(lambda it: limits.in_range(it.param1, "angle", -360, 360), _P1)],
    Cmd.DO_CHANGE_SPEED: [(lambda it: it.param2 == -1 or limits.speed(it.param2), _P2)],
    Cmd.DO_JUMP: [(lambda it: limits.whole(it.param1, "param1", 1, CAPACITY - 1), _P1),
                  (lambda it: limits.whole(it.param2, "param2", -1, 65535), _P2)],
    Cmd.DO_SET_HOME: [(lambda it: limits.whole(it.param1, "param1", 0, 1), _P1)],
    Cmd.DO_SET_SERVO: [(lambda it: limits.whole(it.param1, "servo", 1, 32), _P1),
                       (lambda it: limits.in_range(it.param2, "PWM", 0, 65535), _P2)],
    Cmd.DO_SET_RELAY: [(lambda it: limits.whole(it.param1, "relay", 0, 255), _P1),
                       (lambda it: limits.whole(it.param2, "state", 0, 2), _P2)],
}


def validate(item: MissionItem, mission_type: int, first: int = 1) -> MissionResult:
    """ACCEPTED, or the MAV_MISSION_RESULT that says what is wrong with this item (its
    parameters; positions against home are checked by the vehicle's `check_position`).
    `first`: seq of the first real item (1: seq 0 is home, ArduPilot; 0: PX4)."""
    if mission_type == MissionType.FENCE:
        return MissionResult.ACCEPTED if item.command in FENCE_COMMANDS else \
            MissionResult.UNSUPPORTED
    if mission_type == MissionType.RALLY:
        return MissionResult.ACCEPTED if item.command in RALLY_COMMANDS else \
            MissionResult.UNSUPPORTED
    if item.seq < first:
        return MissionResult.ACCEPTED  # home: replaced by the vehicle's own
    if item.command not in MISSION_COMMANDS:
        return MissionResult.UNSUPPORTED
    if item.command in NAV_COMMANDS:
        if item.frame not in NAV_FRAMES:
            return MissionResult.UNSUPPORTED_FRAME
    elif item.frame not in DO_FRAMES:
        return MissionResult.UNSUPPORTED_FRAME
    if item.command == Cmd.DO_SET_HOME and item.param1 == 0 and item.frame not in POSITION_FRAMES:
        return MissionResult.UNSUPPORTED_FRAME  # a new home needs a global position
    if item.command in NAV_COMMANDS or (item.command in POSITIONED_DO
                                        and item.frame in POSITION_FRAMES):
        if not -90e7 <= item.x <= 90e7:
            return MissionResult.INVALID_PARAM5_X
        if not -180e7 <= item.y <= 180e7:
            return MissionResult.INVALID_PARAM6_Y
        if not math.isfinite(item.z):
            return MissionResult.INVALID_PARAM7
    for check, result in PARAM_CHECKS.get(item.command, ()):
        try:
            check(item)
        except limits.Refused:
            return result
    return MissionResult.ACCEPTED


@dataclass(kw_only=True)
class _Upload:
    peer: tuple[int, int]  # (sysid, compid) of the uploader
    mission_type: int
    items: list[MissionItem]
    count: int
    last_rx: float
    last_request: float
    started: float  # [s wall] when its MISSION_COUNT came
    start: int = 0  # MISSION_WRITE_PARTIAL_LIST: the items replace seq start..count-1
    partial: bool = False
    srtt: float | None = None  # [s wall] smoothed time from a request to its item
    repeated: bool = False  # the awaited item was requested more than once

    @property
    def expected(self) -> int:
        return self.start + len(self.items)

    def rerequest_after(self) -> float:
        """[s wall] How long to wait for the awaited item before asking again: a few smoothed
        round trips (the spec's 250 ms until one was measured, and at most that). No backoff:
        a re-request is one small datagram, and a ground station answers a late duplicate
        of our request with an item we ignore."""
        if self.srtt is None:
            return REREQUEST_INTERVAL
        return min(REREQUEST_INTERVAL, max(REREQUEST_MIN, REREQUEST_RTT_FACTOR * self.srtt))

    def took(self, now: float) -> None:
        """The awaited item came: a round-trip sample unless its request was a repeat (which
        of the requests it answers is unknown: Karn's rule)."""
        if not self.repeated:
            sample = now - self.last_request
            self.srtt = sample if self.srtt is None else \
                (1 - RTT_GAIN) * self.srtt + RTT_GAIN * sample
        self.repeated = False


class MissionProtocol:
    """Mission transfer state of one vehicle. `send(name, **fields)` emits a message;
    `home_item()` gives item 0 for downloads (None: there is no home item, PX4);
    `on_replaced(mission_type)` is called after a list was replaced or cleared."""

    def __init__(self, *, send: Callable[..., None],
                 home_item: Callable[[], MissionItem] | None,
                 on_replaced: Callable[[int], None], capacity: int = CAPACITY,
                 check_position: Callable[[MissionItem], MissionResult] | None = None,
                 idle_cancel: float = IDLE_CANCEL):
        self.send, self.home_item, self.on_replaced = send, home_item, on_replaced
        self.idle_cancel = idle_cancel  # [s wall] see IDLE_CANCEL
        self.first = 1 if home_item is not None else 0  # no home item: PX4's numbering
        self.check_position = check_position
        self.capacity = capacity
        self.lists: dict[int, list[MissionItem]] = {t: [] for t in MissionType}
        self.upload: _Upload | None = None
        self._done: tuple[tuple[int, int], int, int] | None = None  # last finished upload

    @property
    def mission(self) -> list[MissionItem]:
        return self.lists[MissionType.MISSION]

    def count(self, mission_type: int) -> int:
        n = len(self.lists[mission_type])
        return max(n, self.first) if mission_type == MissionType.MISSION else n

    # --- dispatch ----------------------------------------------------------------------
    def handle(self, msg: Any, now: float) -> None:
        kind = msg.get_type()
        peer = (msg.get_srcSystem(), msg.get_srcComponent())
        mtype = getattr(msg, "mission_type", 0)
        if mtype not in self.lists:
            if kind not in ("MISSION_ACK", "MISSION_CURRENT", "MISSION_ITEM_REACHED"):
                self._ack(peer, MissionResult.UNSUPPORTED, mtype)  # e.g. a future type
            return
        if kind == "MISSION_COUNT":
            self._on_count(peer, msg.count, mtype, now)
        elif kind == "MISSION_WRITE_PARTIAL_LIST":
            self._on_partial(peer, msg.start_index, msg.end_index, mtype, now)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(peer, msg, mtype, now)
        elif kind == "MISSION_REQUEST_LIST":
            self.send("mission_count", target_system=peer[0], target_component=peer[1],
                      count=self.count(mtype), mission_type=mtype)
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._on_request(peer, msg.seq, mtype, as_int=kind == "MISSION_REQUEST_INT")
        elif kind == "MISSION_CLEAR_ALL":
            if self.upload is not None and self.upload.mission_type == mtype:
                self.upload = None
            self.lists[mtype] = []
            self._ack(peer, MissionResult.ACCEPTED, mtype)
            self.on_replaced(mtype)

    def tick(self, now: float) -> None:
        """Re-request the awaited item; cancel an upload idle for `idle_cancel` seconds."""
        up = self.upload
        if up is None:
            return
        if now - up.last_rx > self.idle_cancel:
            log.info("upload from %s cancelled: no item for %g s", up.peer, self.idle_cancel)
            self.upload = None
            self._ack(up.peer, MissionResult.OPERATION_CANCELLED, up.mission_type)
        elif now - up.last_request > up.rerequest_after():
            up.repeated = True
            self._request(up, now)

    # --- upload ------------------------------------------------------------------------
    def _on_count(self, peer, count: int, mtype: int, now: float) -> None:
        up = self.upload
        if up is not None and up.peer != peer:
            self._ack(peer, MissionResult.DENIED, mtype)  # one uploader at a time
            return
        if up is not None and (up.mission_type, up.count) == (mtype, count) and not up.partial:
            if not up.items:  # our first request was lost or is late: ask again (bounded)
                if now - up.last_request >= STALE_ANSWER_GAP:
                    self._request(up, now)
                return
            if now - up.started < REREQUEST_INTERVAL:
                return  # the same MISSION_COUNT again at once: a duplicate, not a restart
        self.upload = None
        if count == 0:
            self.lists[mtype] = []
            self._ack(peer, MissionResult.ACCEPTED, mtype)
            self.on_replaced(mtype)
            return
        if count > self.capacity:
            self._ack(peer, MissionResult.NO_SPACE, mtype)
            return
        self.upload = _Upload(peer=peer, mission_type=mtype, items=[], count=count,
                              last_rx=now, last_request=now, started=now)
        self._done = None
        self._request(self.upload, now)

    def _on_partial(self, peer, start: int, end: int, mtype: int, now: float) -> None:
        """MISSION_WRITE_PARTIAL_LIST: replace items start..end (end -1: to the last) of the
        stored list; ERROR for a range outside it (ArduPilot)."""
        n = len(self.lists[mtype])
        end = n - 1 if end == -1 else end
        if self.upload is not None and self.upload.peer != peer:
            self._ack(peer, MissionResult.DENIED, mtype)
            return
        if not 0 <= start <= end < n:
            self._ack(peer, MissionResult.ERROR, mtype)
            return
        self.upload = _Upload(peer=peer, mission_type=mtype, items=[], count=end + 1,
                              last_rx=now, last_request=now, started=now, start=start,
                              partial=True)
        self._done = None
        self._request(self.upload, now)

    def _on_item(self, peer, msg, mtype: int, now: float) -> None:
        up = self.upload
        if up is None:
            if self._done == (peer, mtype, msg.seq):  # our final ACK was lost: repeat it
                self._ack(peer, MissionResult.ACCEPTED, mtype)
            return
        if peer != up.peer:
            self._ack(peer, MissionResult.DENIED, mtype)
            return
        if mtype != up.mission_type:
            return
        up.last_rx = now
        if msg.seq < up.expected:  # a duplicate or a repeat: answered at a bounded rate only
            if now - up.last_request >= STALE_ANSWER_GAP:  # (a ground station re-sending
                self._request(up, now)  # after its timeout: our request was lost)
            return
        if msg.seq > up.expected:  # not aborting (ArduPilot); tick() re-requests
            self._ack(peer, MissionResult.INVALID_SEQUENCE, mtype)
            return
        item = item_from_message(msg)
        result = item if isinstance(item, MissionResult) else validate(item, mtype, self.first)
        if result == MissionResult.ACCEPTED and self.check_position is not None \
                and mtype == MissionType.MISSION and item.seq >= self.first \
                and (item.command in NAV_COMMANDS or item.command in POSITIONED_DO
                     and item.frame in POSITION_FRAMES and (item.x or item.y)):
            result = self.check_position(item)
        if result != MissionResult.ACCEPTED:
            log.info("upload from %s rejected at item %d: %s", peer, msg.seq, result.name)
            self.upload = None
            self._ack(peer, result, mtype)
            return
        up.took(now)
        up.items.append(item)
        if up.expected < up.count:
            self._request(up, now)
            return
        self.upload = None
        if up.partial:
            merged = list(self.lists[mtype])
            merged[up.start:up.count] = up.items
            self.lists[mtype] = merged
        else:
            self.lists[mtype] = up.items
        self._done = (peer, mtype, up.count - 1)
        self._ack(peer, MissionResult.ACCEPTED, mtype)
        self.on_replaced(mtype)

    def _request(self, up: _Upload, now: float) -> None:
        up.last_request = now
        self.send("mission_request_int", target_system=up.peer[0], target_component=up.peer[1],
                  seq=up.expected, mission_type=up.mission_type)

    # --- download ----------------------------------------------------------------------
    def _on_request(self, peer, seq: int, mtype: int, *, as_int: bool) -> None:
        items = self.lists[mtype]
        if not 0 <= seq < self.count(mtype):
            self._ack(peer, MissionResult.INVALID_SEQUENCE, mtype)
            return
        if mtype == MissionType.MISSION and seq == 0 and self.home_item is not None:
            item = self.home_item()
        else:
            item = items[seq]
        item = replace(item, seq=seq, mission_type=mtype)
        fields = {"target_system": peer[0], "target_component": peer[1], **item.fields()}
        if as_int:
            self.send("mission_item_int", **fields)
        else:
            k = xy_scale(item.frame)
            fields["x"], fields["y"] = item.x / k, item.y / k
            self.send("mission_item", **fields)

    def _ack(self, peer, result: MissionResult, mtype: int) -> None:
        self.send("mission_ack", target_system=peer[0], target_component=peer[1],
                  type=int(result), mission_type=mtype)
