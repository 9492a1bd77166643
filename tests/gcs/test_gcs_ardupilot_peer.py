"""The client against a peer that makes ArduPilot's documented choices, which our simulator
does not: it requests items with the deprecated MISSION_REQUEST, answers downloads with the
float MISSION_ITEM, and puts its own home in item 0. A scripted vehicle over real UDP (and
TCP, where the vehicle listens as ArduPilot SITL does) with real pymavlink (not one of our
parts)."""

import contextlib
import os
import queue
import threading
import time

import pytest

os.environ["MAVLINK20"] = "1"
from gcs_simproc import map2_missions  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from gcs.link import VehicleLink  # noqa: E402
from gcs.mission_protocol import MissionClient, Timeouts, compare_items  # noqa: E402


def _ardupilot_like(url: str, stop: threading.Event, got: list, *,
                    in_order_from: int | None = None, listening: queue.Queue | None = None
                    ) -> None:
    """in_order_from=k: answer download requests only in order (as MAVSDK's vehicle does,
    going back on a request for an earlier item), and lose the first answer for item k.
    `listening`: gets the port a `tcpin:HOST:0` vehicle listens on."""
    v = mavutil.mavlink_connection(url, source_system=1, source_component=1,
                                   dialect="ardupilotmega")
    if listening is not None:
        listening.put(v.listen.getsockname()[1])
    mission, expected, count = [], 0, 0
    last_hb, next_out, dropped = 0.0, 0, False
    while not stop.is_set():
        if time.monotonic() - last_hb > 0.2:
            v.mav.heartbeat_send(2, 3, 1 | 128, 0, 3)
            last_hb = time.monotonic()
        m = v.recv_match(blocking=True, timeout=0.05)
        if m is None:
            continue
        t = m.get_type()
        if t == "MISSION_COUNT":
            mission, expected, count = [], 0, m.count
            v.mav.mission_request_send(255, 190, 0)  # the old, float-era request
        elif t == "MISSION_ITEM_INT" and m.seq == expected:
            mission.append(m)
            expected += 1
            if expected < count:
                v.mav.mission_request_send(255, 190, expected)
            else:
                v.mav.mission_ack_send(255, 190, 0)
                got.append(list(mission))
        elif t == "MISSION_REQUEST_LIST":
            v.mav.mission_count_send(255, 190, len(mission))
            next_out = 0
        elif t == "MISSION_REQUEST_INT":
            if in_order_from is not None:
                if m.seq > next_out:
                    continue  # "ahead": ignored
                next_out = m.seq + 1
                if m.seq == in_order_from and not dropped:
                    dropped = True  # as if the radio lost the answer
                    continue
            it = mission[m.seq]
            x, y, z = it.x / 1e7, it.y / 1e7, it.z
            if m.seq == 0:  # ArduPilot's own home, not what was uploaded
                x, y, z = x + 1e-5, y + 1e-5, z + 3.0
            v.mav.mission_item_send(255, 190, it.seq, it.frame, it.command, it.current,
                                    it.autocontinue, it.param1, it.param2, it.param3,
                                    it.param4, x, y, z)
    v.close()


@pytest.mark.parametrize("transport", ["udp", "tcp"])
def test_mission_request_and_float_items_are_handled(transport):
    items = map2_missions()[1].missions[0].items
    stop, got, listening = threading.Event(), [], queue.Queue()
    if transport == "udp":
        link = VehicleLink("udpin:127.0.0.1:0", sysid=1)
        url = f"udpout:127.0.0.1:{link.local_port}"
    else:  # the vehicle listens, as ArduPilot SITL does on TCP 5760 (here on a port it chose)
        url = "tcpin:127.0.0.1:0"
    peer = threading.Thread(target=_ardupilot_like, args=(url, stop, got),
                            kwargs={"listening": listening if transport == "tcp" else None})
    peer.start()
    if transport == "tcp":
        link = VehicleLink(f"tcp:127.0.0.1:{listening.get(timeout=10)}", sysid=1)
    try:
        link.wait_heartbeat(5)
        back = MissionClient(link).upload_verified(items)
        assert len(got) == 1 and len(got[0]) == len(items)
        assert compare_items(items, back) == []  # float lat/lon: within 1e-7 deg, home aside
        assert back[0].x != items[0].x  # the vehicle's home really was different
    finally:
        stop.set()
        peer.join()
        link.close()


@contextlib.contextmanager
def _scripted_vehicle(vehicle, *args, **kwargs):
    """(link, got): `vehicle(port, stop, got, *args, **kwargs)` in a thread, talking to a
    udpin link of ours on `port` whose first HEARTBEAT has been heard; `got` collects the
    missions it received in full. Stopped and closed on exit."""
    link = VehicleLink("udpin:127.0.0.1:0", sysid=1)
    stop, got = threading.Event(), []
    peer = threading.Thread(target=vehicle, args=(link.local_port, stop, got, *args),
                            kwargs=kwargs)
    peer.start()
    try:
        link.wait_heartbeat(5)
        yield link, got
    finally:
        stop.set()
        peer.join()
        link.close()


def test_a_download_window_falls_back_for_a_vehicle_that_answers_in_order():
    """An ArduPilot-dialect vehicle gets several download requests at once; one that answers
    only in order and loses an answer (so it goes back and ignores the rest) still gets its
    mission verified, then one request at a time."""
    items = map2_missions()[1].missions[0].items

    def in_order(port, stop, got):
        _ardupilot_like(f"udpout:127.0.0.1:{port}", stop, got, in_order_from=3)

    with _scripted_vehicle(in_order) as (link, got):
        assert link.dialect.download_window > 1 and not link.in_order_only
        # the window's requests beyond the item it went back to are ignored until the
        # download starts over: after item_requests re-sends of each (default 20, 1 s at the
        # 0.05 s floor of a loopback round trip), not the subject here
        back = MissionClient(link, Timeouts(item_requests=8)).upload_verified(items)
        assert compare_items(items, back) == []
        assert len(got) == 1  # uploaded once: only the download started over
        assert link.in_order_only


def _slow_rerequester(port: int, stop: threading.Event, got: list, lose: set[int], *,
                      wait_for: dict[int, float] | None = None, duplicated: bool = False,
                      counts: list | None = None, seen: list | None = None) -> None:
    """A vehicle that loses the items in `lose` once (every copy until it re-requests, or
    the transfer starts over) and re-requests only after 2 s of waiting (or wait_for[seq]
    s), the slow end of what vehicles do.
    `duplicated`: every request arrives twice, the same packet (a link that duplicates
    datagrams). `counts` gets every MISSION_COUNT's count, `seen` every item's seq as it
    came (the lost copies too)."""
    wait_for = wait_for or {}
    v = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1,
                                   source_component=1, dialect="ardupilotmega")
    mission, expected, count, asked_at, last_hb = [], 0, 0, 0.0, 0.0
    asked_again: set[int] = set()  # items in `lose` past their loss
    dropped: set[int] = set()

    def request(seq: int) -> None:
        buf = v.mav.mission_request_int_encode(255, 190, seq).pack(v.mav)
        for _ in range(2 if duplicated else 1):
            v.write(buf)

    while not stop.is_set():
        now = time.monotonic()
        if now - last_hb > 0.2:
            v.mav.heartbeat_send(2, 3, 1 | 128, 0, 3)
            last_hb = now
        if count and expected < count and now - asked_at > wait_for.get(expected, 2.0):
            request(expected)
            asked_at = now
            asked_again.add(expected)
        m = v.recv_match(blocking=True, timeout=0.05)
        if m is None:
            continue
        t = m.get_type()
        if t == "MISSION_ITEM_INT" and seen is not None:
            seen.append(m.seq)
        if t == "MISSION_COUNT":
            mission, expected, count = [], 0, m.count
            asked_again |= dropped
            if counts is not None:
                counts.append(m.count)
            request(0)
            asked_at = time.monotonic()
        elif t == "MISSION_ITEM_INT" and m.seq == expected:
            if m.seq in lose and m.seq not in asked_again:
                dropped.add(m.seq)  # as if the radio dropped it (every copy until asked
                continue  # again or the transfer started over: lost once)
            mission.append(m)
            expected += 1
            if expected < count:
                request(expected)
                asked_at = time.monotonic()
            else:
                v.mav.mission_ack_send(255, 190, 0)
                got.append(list(mission))
        elif t == "MISSION_REQUEST_LIST":
            v.mav.mission_count_send(255, 190, len(mission))
        elif t == "MISSION_REQUEST_INT" and m.seq < len(mission):
            it = mission[m.seq]
            v.mav.mission_item_int_send(255, 190, it.seq, it.frame, it.command, it.current,
                                        it.autocontinue, it.param1, it.param2, it.param3,
                                        it.param4, it.x, it.y, it.z)
    v.close()


def test_a_vehicle_that_re_requests_every_2_s_is_waited_for():
    items = map2_missions()[1].missions[0].items
    lose = {5, len(items) - 1}  # one mid-transfer, and the last item
    seen: list[int] = []
    with _scripted_vehicle(_slow_rerequester, lose, seen=seen) as (link, got):
        client = MissionClient(link)
        back = client.upload_verified(items)
        assert compare_items(items, back) == []
        assert len(got) == 1 and len(got[0]) == len(items)  # one transfer: never restarted
        # the two lost items were sent again once each, on the vehicle's re-request only
        # (counted where they arrived: the client's own count also has the verifying
        # download's re-sent requests, which a busy machine makes: 12-17 at load 10)
        assert sorted(seen) == sorted([*range(len(items)), *lose])
        assert client.stats.resends >= 2


def test_a_last_item_lost_and_re_requested_late_is_uploaded_again():
    """The final ACK is given up for after three of the vehicle's usual re-request periods;
    when it was our last item that got lost (and the vehicle is slower to ask for it than
    usual), the verifying download finds the vehicle without the new mission and the upload
    is done again, never reported as a mismatch."""
    items = map2_missions()[1].missions[0].items
    last = len(items) - 1
    with _scripted_vehicle(_slow_rerequester, {2, 5, 9, last},
                           wait_for={2: 0.1, 5: 0.1, 9: 0.1, last: 1.5}) as (link, got):
        client = MissionClient(link)
        back = client.upload_verified(items)
        assert compare_items(items, back) == []
        assert len(got) == 1 and len(got[0]) == len(items)
        assert client.stats.sent > 2 * len(items)  # it really was uploaded twice


def test_requests_the_link_duplicated_are_not_taken_for_re_requests():
    """A link that delivers every request twice (the same packet): the copy is not the
    vehicle's re-request timer, so when our last item is lost the final ACK is still waited
    for over three of the vehicle's re-request periods (a ~0 s period would give it up at
    once, cross the vehicle's re-request with a download and upload a second time)."""
    items = map2_missions()[1].missions[0].items
    last = len(items) - 1
    counts: list[int] = []
    with _scripted_vehicle(_slow_rerequester, {5, last}, wait_for={5: 0.3, last: 0.3},
                           duplicated=True, counts=counts) as (link, got):
        client = MissionClient(link)
        back = client.upload_verified(items)
        assert compare_items(items, back) == []
        assert len(got) == 1 and len(got[0]) == len(items)
        assert counts == [len(items)]  # one transfer: never given up, never sent again
