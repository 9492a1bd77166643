"""The mission protocol, vehicle side, over real UDP against the real `sim serve` (served in
this process, tests/sim/sim_harness.py)."""

from __future__ import annotations

from sim_harness import HOME, MAP1, WP, download, hello, item, mavlink, sample_items, upload, wait_msg

import missions


def test_upload_download_roundtrip_and_home_replacement(sim_factory):
    # 10x: MISSION_CURRENT (1 Hz of sim time) within 0.1 s
    conn = sim_factory("--speedup", "10", vehicles=1).conns[0]
    hello(conn)
    items = sample_items(8)
    items[0]["x"] += 12345  # a wrong home: the vehicle reports its own on download
    assert upload(conn, items) == mavlink.MAV_MISSION_ACCEPTED
    got = download(conn)
    assert len(got) == len(items)
    lat, lon = missions.to_int(*HOME[:2])
    assert (got[0].x, got[0].y) == (lat, lon) and abs(got[0].z - HOME[2]) < 1e-3
    for sent, back in zip(items[1:], got[1:], strict=True):
        for key in ("seq", "frame", "command", "x", "y", "param1", "param2"):
            assert getattr(back, key) == sent[key], key
        assert abs(back.z - sent["z"]) < 1e-4
    mc = wait_msg(conn, "MISSION_CURRENT", 3)
    assert mc.total == len(items) - 1


def test_bad_items_leave_previous_mission_intact(sim_factory):
    conn = sim_factory(vehicles=1).conns[0]
    hello(conn)
    good = sample_items(5)
    assert upload(conn, good) == mavlink.MAV_MISSION_ACCEPTED
    bad_frame = sample_items(7)
    bad_frame[4]["frame"] = mavlink.MAV_FRAME_BODY_FRD
    assert upload(conn, bad_frame) == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    bad_cmd = sample_items(7)
    bad_cmd[5]["command"] = mavlink.MAV_CMD_DO_FENCE_ENABLE
    assert upload(conn, bad_cmd) == mavlink.MAV_MISSION_UNSUPPORTED
    bad_lat = sample_items(7)
    bad_lat[3]["x"] = 95 * 10**7
    assert upload(conn, bad_lat) == mavlink.MAV_MISSION_INVALID_PARAM5_X
    assert [m.seq for m in download(conn)] == list(range(5))


def test_capacity_and_count_65535(sim_factory):
    conn = sim_factory(vehicles=1).conns[0]
    hello(conn)
    for count in (65535, 10001):
        conn.mav.mission_count_send(1, 1, count, 0)
        ack = wait_msg(conn, "MISSION_ACK", 3)
        assert ack.type == mavlink.MAV_MISSION_NO_SPACE
    big = sample_items(3)
    for k in range(3, 1000):
        lat, lon, alt = missions.to_geodetic(MAP1.geo, (1 + k * 0.001, 9, 2))
        big.append(item(k, WP, lat, lon, alt, frame=mavlink.MAV_FRAME_GLOBAL_INT))
    assert upload(conn, big) == mavlink.MAV_MISSION_ACCEPTED
    conn.mav.mission_request_list_send(1, 1, 0)
    assert wait_msg(conn, "MISSION_COUNT", 3).count == 1000


def test_sequence_errors_rerequests_and_second_uploader(sim_factory):
    conn = sim_factory(vehicles=1).conns[0]
    hello(conn)
    items = sample_items(5)
    conn.mav.mission_count_send(1, 1, len(items), 0)
    req = wait_msg(conn, "MISSION_REQUEST_INT", 3)
    assert req.seq == 0
    conn.mav.mission_item_int_send(1, 1, **items[3])  # out of order
    ack = wait_msg(conn, "MISSION_ACK", 3)
    assert ack.type == mavlink.MAV_MISSION_INVALID_SEQUENCE
    assert wait_msg(conn, "MISSION_REQUEST_INT", 3).seq == 0  # not aborted: asked again
    # a second ground station (other sysid) starting an upload meanwhile is DENIED
    other = mavlink.MAVLink(conn, srcSystem=254, srcComponent=190)
    other.mission_count_send(1, 1, 3, 0)
    ack = wait_msg(conn, "MISSION_ACK", 3, cond=lambda m: m.target_system == 254)
    assert ack.type == mavlink.MAV_MISSION_DENIED
    # silence: the vehicle re-requests the awaited item by itself
    assert wait_msg(conn, "MISSION_REQUEST_INT", 3, cond=lambda m: m.seq == 0) is not None
    for k in range(len(items)):
        conn.mav.mission_item_int_send(1, 1, **items[k])
        if k == 1:
            conn.mav.mission_item_int_send(1, 1, **items[k])  # a duplicate is harmless
    ack = wait_msg(conn, "MISSION_ACK", 3, cond=lambda m: m.target_system == 255)
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    assert len(download(conn)) == 5


def test_idle_upload_cancelled_after_8_s_by_default():
    """ArduPilot's 8 s, on the vehicle's own protocol state with the clock it is given."""
    from sim.mission import IDLE_CANCEL, MissionProtocol

    assert IDLE_CANCEL == 8.0
    gcs = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    count = gcs.mission_count_encode(1, 1, 9, 0)
    count.pack(gcs)  # gives it a header: sent by system 255
    sent = []
    vehicle = MissionProtocol(send=lambda name, **f: sent.append((name, f)), home_item=None,
                              on_replaced=lambda t: None)
    vehicle.handle(count, now=100.0)
    for now in (100.3, 104.0, 107.9):
        vehicle.tick(now)
    cancelled = mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert [f["seq"] for name, f in sent if name == "mission_request_int"] == [0, 0, 0, 0]
    assert not any(name == "mission_ack" for name, _ in sent)
    vehicle.tick(108.1)
    assert sent[-1] == ("mission_ack", {"target_system": 255, "target_component": 190,
                                        "type": cancelled, "mission_type": 0})
    assert vehicle.upload is None


def test_idle_upload_cancelled_and_clear(sim_factory):
    """The same over UDP with the idle limit shortened (`--idle-cancel`)."""
    conn = sim_factory("--idle-cancel", "1", vehicles=1).conns[0]
    hello(conn)
    assert upload(conn, sample_items(4)) == mavlink.MAV_MISSION_ACCEPTED
    conn.mav.mission_count_send(1, 1, 9, 0)
    conn.mav.mission_item_int_send(1, 1, **sample_items(4)[0])
    ack = wait_msg(conn, "MISSION_ACK", 5)
    assert ack.type == mavlink.MAV_MISSION_OPERATION_CANCELLED
    assert len(download(conn)) == 4  # the abandoned upload changed nothing
    conn.mav.mission_clear_all_send(1, 1, 0)
    assert wait_msg(conn, "MISSION_ACK", 3).type == mavlink.MAV_MISSION_ACCEPTED
    assert len(download(conn)) == 1  # only home, like ArduPilot


def test_fence_and_float_items(sim_factory):
    conn = sim_factory(vehicles=1).conns[0]
    hello(conn)
    fence = [item(k, mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, HOME[0] + 1e-4 * k,
                  HOME[1], 0, frame=mavlink.MAV_FRAME_GLOBAL, p1=3, mission_type=1)
             for k in range(3)]
    assert upload(conn, fence, mission_type=1) == mavlink.MAV_MISSION_ACCEPTED
    assert len(download(conn, mission_type=1)) == 3
    conn.mav.mission_request_list_send(1, 1, 0)
    assert wait_msg(conn, "MISSION_COUNT", 3, cond=lambda m: m.mission_type == 0).count == 1
    # the float MISSION_ITEM / MISSION_REQUEST pair works too
    items = sample_items(4)
    conn.mav.mission_count_send(1, 1, 4, 0)
    for _ in range(4):
        r = wait_msg(conn, "MISSION_REQUEST_INT", 3)
        it = dict(items[r.seq])
        it["x"], it["y"] = it["x"] / 1e7, it["y"] / 1e7
        conn.mav.mission_item_send(1, 1, **it)
    assert wait_msg(conn, "MISSION_ACK", 3).type == mavlink.MAV_MISSION_ACCEPTED
    conn.mav.mission_request_send(1, 1, 3, 0)
    m = wait_msg(conn, "MISSION_ITEM", 3)
    assert abs(m.x - items[3]["x"] / 1e7) < 1e-5  # float32 on the wire: ~2e-6 deg


def test_duplicating_link_is_not_amplified(sim_factory):
    """At 30 % duplication in both directions the upload succeeds and the vehicle sends at
    most about one request per item (duplicates and stale items are not answered); before,
    each duplicate item drew a new request and the traffic grew without bound."""
    sim = sim_factory("--duplicate", "0.3", "--seed", "5", vehicles=1)
    conn = sim.conns[0]
    hello(conn)
    items = sample_items(30)
    conn.mav.mission_count_send(1, 1, len(items), 0)
    requests, ack = 0, None
    while ack is None:
        m = wait_msg(conn, ["MISSION_REQUEST_INT", "MISSION_ACK"], 5)
        assert m is not None, "upload stalled"
        if m.get_type() == "MISSION_ACK":
            ack = m
            continue
        requests += 1
        conn.mav.mission_item_int_send(1, 1, **items[m.seq])  # answer every request
    assert ack.type == mavlink.MAV_MISSION_ACCEPTED
    # 30 requests, ~30 % of them duplicated on the way, a few timer re-requests at most
    assert requests <= 2 * len(items), requests
    assert [m.seq for m in download(conn)] == list(range(30))
