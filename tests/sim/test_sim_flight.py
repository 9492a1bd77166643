"""Flight: exact polylines at constant speed, takeoff, delay, land, RTL, end-of-mission hold,
synchronised start, and collisions (obstacles, thin walls, other vehicles), read back from
the flight log and the MAVLink stream."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from sim_harness import (
    ARENA,
    collect_sim_time,
    command,
    events,
    fly,
    hello,
    item,
    mavlink,
    mission_for,
    reached_until_complete,
    read_log,
    wait_msg,
)

import missions

SPEEDUP = "100"  # one vehicle flying: it keeps up at ~100x (and runs flat out where not)


@pytest.fixture
def arena(tmp_path):
    p = tmp_path / "arena.toml"
    p.write_text(ARENA)
    return p


def dist_to_polyline(p, pts):
    best = np.inf
    for a, b in itertools.pairwise(pts):
        a, b = np.asarray(a, float), np.asarray(b, float)
        t = np.clip((p - a) @ (b - a) / ((b - a) @ (b - a)), 0, 1)
        best = min(best, np.linalg.norm(p - (a + t * (b - a))))
    return best


def test_exact_polyline_and_timing(sim_factory):
    world = missions.load_map("map1")
    sim = sim_factory("--speedup", SPEEDUP, vehicles=1)
    conn = sim.conns[0]
    pts = [(2, 12, 2), (4, 12, 2), (4, 12, 3), (3, 13, 3.5)]
    fly(conn, mission_for(world, 1, pts, speed=5.0))
    done = wait_msg(conn, "STATUSTEXT", 20, cond=lambda m: m.text == "Mission complete")
    assert done is not None
    after = collect_sim_time(conn, 5.0)  # 5 s of sim time on (was: 2 s of wall time)
    assert {m.seq for m in after.get("MISSION_ITEM_REACHED", [])} <= {6}
    recs = read_log(sim)
    t0 = events(recs, 1, "mission_start")[0]["t"]
    t_end = events(recs, 1, "item_reached 6")[0]["t"]
    path = [world.vehicles[0].start, *pts]
    length = sum(np.linalg.norm(np.subtract(b, a)) for a, b in itertools.pairwise(path))
    assert t_end - t0 == pytest.approx(length * 10 / 5.0, abs=2e-3)  # 10 m/unit, 5 m/s
    assert [r["event"] for r in events(recs, 1, "item_reached")] == \
        [f"item_reached {k}" for k in (1, 3, 4, 5, 6)]  # not for DO_CHANGE_SPEED
    for r in recs:
        assert dist_to_polyline(np.array(r["xyz"]), path) < 1e-3
    moving = [r for r in recs if "event" not in r and t0 < r["t"] < t_end]
    steps = np.diff([r["xyz"] for r in moving], axis=0)
    speeds = np.linalg.norm(steps, axis=1) / 0.1
    # constant speed, corners included: a corner only shortens the chord slightly
    # (the log keeps 6 decimals: 1e-6 units per coordinate)
    assert np.all(speeds <= 0.5 + 5e-5) and np.median(speeds) == pytest.approx(0.5, abs=5e-5)
    assert recs[-1]["mode"] == "AUTO" and recs[-1]["armed"]  # holds at the last waypoint
    assert np.allclose(recs[-1]["xyz"], pts[-1], atol=1e-3)


def test_takeoff_climb_delay_and_land(sim_factory, arena):
    world = missions.load_map(str(arena))
    sim = sim_factory("--speedup", SPEEDUP, vehicles=1, map_name=str(arena))
    conn = sim.conns[0]
    land = item(0, mavlink.MAV_CMD_NAV_LAND)
    delay = item(0, mavlink.MAV_CMD_NAV_DELAY, p1=3.0, frame=mavlink.MAV_FRAME_MISSION)
    items = mission_for(world, 1, [], takeoff_alt=10.0, speed=5.0)  # climb 1 unit
    lat, lon, alt = missions.to_geodetic(world.geo, (3, 5, 3))
    items.append(item(3, 16, lat, lon, alt, frame=mavlink.MAV_FRAME_GLOBAL_INT))
    delay["seq"], land["seq"] = 4, 5
    items += [delay, land]
    fly(conn, items)
    assert wait_msg(conn, "STATUSTEXT", 30, cond=lambda m: m.text == "Mission complete")
    hb = wait_msg(conn, "HEARTBEAT", 3)
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    ext = wait_msg(conn, "EXTENDED_SYS_STATE", 3)
    assert ext.landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND
    recs = read_log(sim)
    t0 = events(recs, 1, "mission_start")[0]["t"]
    t_takeoff = events(recs, 1, "item_reached 1")[0]["t"]
    assert t_takeoff - t0 == pytest.approx(2.0, abs=1e-6)  # 10 m at 5 m/s, vertical
    t_wp = events(recs, 1, "item_reached 3")[0]["t"]
    assert t_wp - t_takeoff == pytest.approx(4.0, abs=2e-3)  # 2 units = 20 m
    t_delay = events(recs, 1, "item_reached 4")[0]["t"]
    assert t_delay - t_wp == pytest.approx(3.0, abs=1e-6)
    landed = events(recs, 1, "landed")[0]
    assert landed["xyz"][2] == pytest.approx(0.1, abs=1e-3)  # sphere resting on the floor
    assert landed["xyz"][:2] == pytest.approx([3, 5], abs=1e-3)
    assert landed["t"] - t_delay == pytest.approx((3 - 0.1 - 1e-4) * 10 / 0.5, abs=1e-3)  # LAND_SPEED
    assert not recs[-1]["armed"]


def test_rtl_and_guided_takeoff(sim_factory, arena):
    world = missions.load_map(str(arena))
    sim = sim_factory("--speedup", SPEEDUP, vehicles=1, map_name=str(arena))
    conn = sim.conns[0]
    hello(conn)
    assert command(conn, 22, 0, 0, 0, 0, 0, 0, 5) == mavlink.MAV_RESULT_FAILED  # disarmed
    rtl = item(0, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
    fly(conn, mission_for(world, 1, [(3, 7, 2)], extra=[rtl]))
    assert wait_msg(conn, "STATUSTEXT", 30, cond=lambda m: m.text == "Mission complete")
    recs = read_log(sim)
    last = recs[-1]
    assert last["xyz"] == pytest.approx([1, 5, 2], abs=1e-3) and not last["armed"]
    # ArduCopter's RTL: straight up to RTL_ALT (1500 cm = 1.5 units) above home, across at
    # that height, then down onto the pad at LAND_SPEED (15 m at 0.5 m/s = 30 s)
    t_rtl = events(recs, 1, "item_reached 3")[0]["t"]
    path = [r for r in recs if r["id"] == 1 and r["t"] > t_rtl and "event" not in r]
    assert max(r["xyz"][2] for r in path) == pytest.approx(3.5, abs=1e-6)
    for r in path:
        x, y, z = r["xyz"]
        on_climb = (x, y) == pytest.approx((3, 7), abs=1e-3)
        on_descent = (x, y) == pytest.approx((1, 5), abs=1e-6)
        assert on_climb or on_descent or z == pytest.approx(3.5, abs=1e-6), r
    landed = events(recs, 1, "landed")[0]["t"]
    at_top = max(r["t"] for r in path if r["xyz"][2] == pytest.approx(3.5, abs=1e-6))
    assert landed - at_top == pytest.approx(30.0, abs=0.11)


def test_synchronised_start_and_vehicle_collision(sim_factory, arena):
    world = missions.load_map(str(arena))
    sim = sim_factory("--speedup", "10", vehicles=3, map_name=str(arena))
    c = sim.conns
    # vehicles 1 and 2 fly head-on; vehicle 3 flies through a 1 cm wall at 50 m/s (tunnels
    # with a discrete check: 10 cm per step)
    fly(c[0], mission_for(world, 1, [(9, 5, 2)]), sysid=1, start=False)
    fly(c[1], mission_for(world, 2, [(1, 5, 2)]), sysid=2, start=False)
    fly(c[2], mission_for(world, 3, [(19, 15, 2)], speed=50.0), sysid=3, start=False)
    frames = [bytes(conn.mav.command_long_encode(i + 1, 1, 300, 0, 0, 0, 0, 0, 0, 0, 0)
                    .pack(conn.mav)) for i, conn in enumerate(c)]
    listen = sim.listen_ports()
    for i, (conn, frame) in enumerate(zip(c, frames, strict=True)):  # one tight burst
        conn.port.sendto(frame, ("127.0.0.1", listen[i + 1]))
    texts = {}
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and len(texts) < 3:
        for i, conn in enumerate(c):
            m = conn.recv_match(type="STATUSTEXT", blocking=False)
            if m is not None and m.severity == mavlink.MAV_SEVERITY_CRITICAL:
                texts[i + 1] = m.text
        time.sleep(0.01)
    assert texts == {1: "Collision with vehicle 2", 2: "Collision with vehicle 1",
                     3: "Collision with obstacle 1"}
    hb = wait_msg(c[2], "HEARTBEAT", 3)
    assert hb.system_status == mavlink.MAV_STATE_EMERGENCY
    assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert command(c[2], 400, 1, sysid=3) == mavlink.MAV_RESULT_FAILED  # crashed: no arming
    recs = read_log(sim)
    starts = [r["t"] for r in recs if r.get("event") == "mission_start"]
    # the burst landed in one physics step (or straddles two when the machine is loaded)
    assert len(starts) == 3 and max(starts) - min(starts) <= 0.02 + 1e-9
    hit1 = events(recs, 1, "collision vehicle 2")[0]
    hit2 = events(recs, 2, "collision vehicle 1")[0]
    # they meet when their centres are 2 * radius apart, both at 5 m/s from 8 units apart
    assert hit2["xyz"][0] - hit1["xyz"][0] == pytest.approx(0.2, abs=1e-6)
    assert hit1["xyz"][0] == pytest.approx(4.9, abs=1e-6)
    wall = events(recs, 3, "collision obstacle 1")[0]
    assert wall["xyz"][0] == pytest.approx(10 - 0.1, abs=1e-4)  # stopped touching the wall
    after = [r for r in recs if r["id"] == 3 and r["t"] > wall["t"]]
    assert after and all(r["xyz"] == wall["xyz"] and not r["armed"] for r in after)


def test_arming_rules(sim_factory):
    sim = sim_factory("--speedup", "10", vehicles=1)  # heartbeats at 10 Hz of wall time
    conn = sim.conns[0]
    hello(conn)
    assert command(conn, 300) == mavlink.MAV_RESULT_FAILED  # disarmed, no mission
    assert command(conn, 176, 1, 42) == mavlink.MAV_RESULT_FAILED  # no such mode
    assert command(conn, 400, 1) == mavlink.MAV_RESULT_ACCEPTED
    assert wait_msg(conn, "HEARTBEAT", 3,
                    cond=lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    # armed on the ground, AUTO needs a mission starting with NAV_TAKEOFF (ArduCopter)
    assert command(conn, 176, 1, 3) == mavlink.MAV_RESULT_FAILED
    assert command(conn, 176, 1, 4) == mavlink.MAV_RESULT_ACCEPTED
    assert wait_msg(conn, "HEARTBEAT", 3, cond=lambda m: m.custom_mode == 4)
    assert command(conn, 400, 0) == mavlink.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize("map_name, target, obstacle, radius", [
    ("rocks", (12, 6, 2), 1, 0.1),  # a convex hull (fcl.Convex)
    ("map2d", (4, 6, 1), 3, 0.01),  # a circle as a 64-sided prism, point vehicle
])
def test_collision_with_convex_obstacles(sim_factory, map_name, target, obstacle, radius):
    world = missions.load_map(map_name).embedded()
    sim = sim_factory("--speedup", SPEEDUP, vehicles=1, map_name=map_name)
    conn = sim.conns[0]
    fly(conn, mission_for(world, 1, [target], speed=10.0))
    m = wait_msg(conn, "STATUSTEXT", 15, cond=lambda m: m.severity == 2)
    assert m is not None and m.text == f"Collision with obstacle {obstacle}"
    recs = read_log(sim)
    hit = events(recs, 1, "collision")[0]
    assert hit["event"] == f"collision obstacle {obstacle}"
    # stopped where the sphere touches the solid: distance to it = the radius
    d = world.obstacles[obstacle - 1].distance(hit["xyz"])
    assert d == pytest.approx(radius, abs=2e-4)


def test_do_jump_repeats(sim_factory):
    world = missions.load_map("map1")
    sim = sim_factory("--speedup", SPEEDUP, vehicles=1)
    conn = sim.conns[0]
    jump = item(0, mavlink.MAV_CMD_DO_JUMP, p1=3, p2=2, frame=mavlink.MAV_FRAME_MISSION)
    fly(conn, mission_for(world, 1, [(2, 10.5, 2), (2.5, 10.5, 2)], speed=10.0, extra=[jump]))
    assert reached_until_complete(conn) == [1, 3, 4, 3, 4, 3, 4]  # the loop 3-4 flown once plus two repeats
