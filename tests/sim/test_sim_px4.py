"""`sim serve --autopilot px4`: PX4's HEARTBEAT and custom modes, missions without a home
item, and MAVSDK's PX4-oriented Mission plugin (a peer we did not write) flying a mission."""

from __future__ import annotations

import time

from sim_harness import command, download, hello, item, mavlink, upload, wait_msg

import missions
from missions.mavlink import Px4AutoMode, Px4MainMode, px4_custom_mode

MAP1 = missions.load_map("map1")
AUTO_MISSION = px4_custom_mode(Px4MainMode.AUTO, Px4AutoMode.MISSION)
POSCTL = px4_custom_mode(Px4MainMode.POSCTL)


def waypoints(n: int, rel_alt: float = 10.0) -> list[tuple[float, float]]:
    """n (lat, lon) points 10 m apart going north of vehicle 1's start on map1."""
    pts = [missions.to_geodetic(MAP1.geo, (2.0, 10.0 + k, 2.0)) for k in range(n)]
    return [(lat, lon) for lat, lon, _ in pts]


def test_px4_heartbeat_modes_and_mission_numbering(sim_factory):
    sim = sim_factory("--autopilot", "px4", "--speedup", "40", vehicles=1)
    conn = sim.conns[0]
    hb = hello(conn)
    assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4
    assert hb.custom_mode == px4_custom_mode(Px4MainMode.MANUAL)
    assert hb.system_status == mavlink.MAV_STATE_STANDBY
    # seq 0 is the first real item: the download returns exactly what was uploaded
    items = [item(k, 16, lat, lon, 10.0) for k, (lat, lon) in enumerate(waypoints(3))]
    assert upload(conn, items) == mavlink.MAV_MISSION_ACCEPTED
    got = download(conn)
    assert [(m.seq, m.command, m.x, m.y, m.z) for m in got] == \
        [(i["seq"], i["command"], i["x"], i["y"], i["z"]) for i in items]
    # POSCTL (main mode 3, ArduCopter's AUTO number) is a manual mode: armed, it stays put
    assert command(conn, 176, 1, Px4MainMode.POSCTL) == mavlink.MAV_RESULT_ACCEPTED
    assert command(conn, 400, 1) == mavlink.MAV_RESULT_ACCEPTED
    hb = wait_msg(conn, "HEARTBEAT", 3, cond=lambda m: m.custom_mode == POSCTL)
    assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    p0 = wait_msg(conn, "GLOBAL_POSITION_INT", 3)
    wait_msg(conn, "HEARTBEAT", 3)
    p1 = wait_msg(conn, "GLOBAL_POSITION_INT", 3)
    assert (p1.lat, p1.lon, p1.relative_alt) == (p0.lat, p0.lon, p0.relative_alt)
    # AUTO.MISSION (param2 main 4, param3 sub 4): takes off by itself, flies seq 0, 1, 2
    assert command(conn, 176, 1, Px4MainMode.AUTO, Px4AutoMode.MISSION) == \
        mavlink.MAV_RESULT_ACCEPTED
    assert wait_msg(conn, "HEARTBEAT", 3, cond=lambda m: m.custom_mode == AUTO_MISSION)
    seen = []
    while True:
        m = wait_msg(conn, ["MISSION_ITEM_REACHED", "STATUSTEXT"], 10)
        assert m is not None
        if m.get_type() == "STATUSTEXT":
            if m.text == "Mission complete":
                break
            continue
        seen.append(m.seq)
    assert seen == [0, 1, 2]
    cur = wait_msg(conn, "MISSION_CURRENT", 3)
    assert cur.total == 3 and cur.mission_state == mavlink.MISSION_STATE_COMPLETE
    hb = wait_msg(conn, "HEARTBEAT", 3)
    assert hb.system_status == mavlink.MAV_STATE_ACTIVE  # still in the air, holding


def test_mavsdk_mission_plugin_flies_px4_personality(sim_factory, mavsdk_ground):
    from mavsdk import Autopilot
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan

    m, port = mavsdk_ground
    sim = sim_factory("--autopilot", "px4", "--speedup", "20", "--out-ports", str(port),
                      vehicles=1, explicit_ports=False, conns=[])
    system = m.first_autopilot(10.0)
    assert system is not None, "MAVSDK found no autopilot"
    deadline = time.monotonic() + 5  # MAVSDK says GENERIC until it has read a HEARTBEAT
    while system.autopilot_type() != Autopilot.PX4 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert system.autopilot_type() == Autopilot.PX4
    mission, action = Mission(system), Action(system)
    plan = MissionPlan([MissionItem(latitude_deg=lat, longitude_deg=lon, relative_altitude_m=10.0,
                                    speed_m_s=5.0, is_fly_through=True)
                        for lat, lon in waypoints(3)])
    mission.upload_mission(plan)
    got = mission.download_mission()
    assert [(round(i.latitude_deg, 6), round(i.longitude_deg, 6)) for i in got.mission_items] \
        == [(round(lat, 6), round(lon, 6)) for lat, lon in waypoints(3)]
    action.arm()
    mission.start_mission()
    deadline = time.monotonic() + 30
    while not mission.is_mission_finished():
        assert time.monotonic() < deadline, f"not finished: {mission.mission_progress()}"
        assert sim.alive()
        time.sleep(0.1)
    progress = mission.mission_progress()
    assert (progress.current, progress.total) == (3, 3)
